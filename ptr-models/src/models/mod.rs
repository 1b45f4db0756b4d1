//! Motion models built on `crate::layers` (DESIGN.md section 6): `mtr` (the baseline).

pub mod mtr;
