//! Motion models built on `crate::layers` (DESIGN.md section 6): `mtr` (the baseline), `ptr`
//! (MTR plus every planning component) and `gameformer` (the level-k planner, official config).

pub mod gameformer;
pub mod mtr;
pub mod ptr;
