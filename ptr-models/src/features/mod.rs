//! Features: everything that turns a [`Scenario`](crate::scenario::Scenario) into model inputs and labels,
//! as plain `f32` arrays with shapes ([`Array`]); models convert them to tensors.
//!
//! - `mtr_sample`: MTR's agent-centric scene sample (`reference/mtr.md` 1), built on `frame` and
//!   `polylines`; matches the official pipeline's tensors on the real scenario (with the typo switch);
//! - `commands`: PTR's high-level commands;
//! - `lane_graph`, `reachable_lanes`: PTR's reachable-lane polylines;
//! - `sample`: MTR + commands + reachable lanes, with teacher-student command masking;
//! - `planning_sample`: the GameFormer/DIPP ego-centric planning sample (`reference/gameformer_dipp.md` 1),
//!   with `planning_official` the official GameFormer pipeline value for value (`PlanningConfig::official`)
//!   and `gameformer_inputs` every sample of a scenario under the GameFormer fixture's `input.*` names;
//! - `kmeans`, `intention_points`: intention points per type and per vehicle command;
//! - `batch`: padded collation and a deterministic, prefetching multi-threaded loader;
//! - `toy`: hand-made scenarios (a T junction) for tests and pictures.

pub mod array;
pub mod batch;
pub mod commands;
pub mod error;
pub mod frame;
pub mod gameformer_inputs;
pub mod intention_points;
pub mod kmeans;
pub mod lane_graph;
pub mod mtr_sample;
pub mod planning_official;
pub mod planning_sample;
pub mod polylines;
pub mod reachable_lanes;
pub mod sample;
pub mod toy;

pub use array::Array;
pub use batch::{collate, mtr_loader, LoaderConfig, MtrBatch, PrefetchLoader};
pub use commands::{Command, CommandConfig};
pub use error::FeatureError;
pub use intention_points::IntentionPoints;
pub use mtr_sample::{build_mtr_sample, build_mtr_sample_for, MtrFeatureConfig, MtrSample};
pub use planning_sample::{build_planning_sample, PlanningConfig, PlanningSample};
pub use reachable_lanes::{reachable_lanes, ReachableLaneConfig, ReachableLanes};
pub use sample::{build_sample, SampleConfig};
