//! Features: everything that turns a [`Scenario`](crate::scenario::Scenario) into model inputs and labels,
//! as plain `f32` arrays with shapes ([`Array`]); models convert them to tensors.
//!
//! - `mtr_sample`: MTR's agent-centric scene sample (`reference/mtr.md` 1), built on `frame` and `polylines`;
//! - `commands`: PTR's high-level commands;
//! - `lane_graph`, `reachable_lanes`: PTR's reachable-lane polylines;
//! - `planning_sample`: the GameFormer/DIPP ego-centric planning sample (`reference/gameformer_dipp.md` 1);
//! - `kmeans`, `intention_points`: intention points per type and per vehicle command;
//! - `batch`: padded collation and a deterministic, prefetching multi-threaded loader.

pub mod array;
pub mod batch;
pub mod commands;
pub mod error;
pub mod frame;
pub mod intention_points;
pub mod kmeans;
pub mod lane_graph;
pub mod mtr_sample;
pub mod polylines;
pub mod reachable_lanes;
pub mod sample;
pub mod toy;

pub use array::Array;
pub use commands::{Command, CommandConfig};
pub use error::FeatureError;
pub use mtr_sample::{build_mtr_sample, build_mtr_sample_for, MtrFeatureConfig, MtrSample};
