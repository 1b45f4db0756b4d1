//! Metrics and evaluation (DESIGN.md section 7).
//!
//! - WOMD motion metrics exactly as Waymo's evaluator (`shared/reference/womd_metrics.md`):
//!   `config` (time base, thresholds), `geometry` (boxes, angles), `classify` (trajectory types),
//!   `pr` (PR curve, AP), `motion` (the per-prediction metrics and their statistics),
//!   `scenario_metrics` (validation against a scenario), `report` (breakdowns and JSON).
//! - `prediction`: the metrics-side prediction types; `submission`: the official
//!   MotionChallengeSubmission protobuf, read and written.
//! - `planning`: the open-loop planning metrics of GameFormer/DIPP
//!   (`shared/reference/gameformer_dipp.md` section 2).
//! - `baselines`: constant-velocity and constant-turn-rate predictors.
//! - `table`: text tables of reports (a model against a baseline, per behaviour group).

pub mod baselines;
pub mod classify;
pub mod config;
pub mod error;
pub mod evaluate;
pub mod geometry;
pub mod motion;
pub mod planning;
pub mod pr;
pub mod prediction;
pub mod report;
pub mod scenario_metrics;
pub mod submission;
pub mod table;

pub use classify::{classify_track, TrajectoryType};
pub use config::{MotionMetricsConfig, StepConfig};
pub use error::MetricsError;
pub use motion::{BucketedStats, MetricsStats};
pub use prediction::{
    JointTrajectories, MultimodalPrediction, PredictionKind, ScenarioPredictions, SingleTrajectory,
};
pub use report::{BreakdownMetrics, MotionMetricsReport};
pub use scenario_metrics::{compute_scenario_stats, validate_predictions};
