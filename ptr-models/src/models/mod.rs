//! Motion models built on `crate::layers` (DESIGN.md section 6): `mtr` (the baseline) and `ptr`
//! (MTR plus every planning component).

pub mod gameformer;
pub mod mtr;
pub mod ptr;
