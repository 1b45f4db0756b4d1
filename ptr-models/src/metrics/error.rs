//! Errors of the motion metrics: bad configurations and predictions that do not fit their scenario.
//! Every variant names the scenario and, where there is one, the object and the field.

/// An error from validating or evaluating predictions against a scenario.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    #[error("invalid metrics config: {0}")]
    InvalidConfig(String),
    #[error("scenario {scenario_id}: tracks_to_predict[{entry}] has track_index {track_index}, but the scenario has {num_tracks} tracks")]
    TrackIndex {
        scenario_id: String,
        entry: usize,
        track_index: i32,
        num_tracks: usize,
    },
    #[error("scenario {scenario_id}: track of object {object_id} (in tracks_to_predict) has {got} states, expected {expected}")]
    TrackLength {
        scenario_id: String,
        object_id: i32,
        got: usize,
        expected: usize,
    },
    #[error(
        "scenario {scenario_id}: object {object_id} is in tracks_to_predict but has no prediction"
    )]
    MissingObject { scenario_id: String, object_id: i32 },
    #[error(
        "scenario {scenario_id}: object {object_id} is predicted but is not in tracks_to_predict"
    )]
    ExtraObject { scenario_id: String, object_id: i32 },
    #[error("scenario {scenario_id}: object {object_id} is predicted more than once")]
    DuplicateObject { scenario_id: String, object_id: i32 },
    #[error("scenario {scenario_id}: prediction {prediction} has no trajectories")]
    EmptyPrediction {
        scenario_id: String,
        prediction: usize,
    },
    #[error("scenario {scenario_id}: prediction {prediction}, joint trajectory {joint}: joint predictions do not contain the same predicted objects (objects {found:?}, expected {expected:?})")]
    InconsistentJoint {
        scenario_id: String,
        prediction: usize,
        joint: usize,
        found: Vec<i32>,
        expected: Vec<i32>,
    },
    #[error("scenario {scenario_id}: prediction {prediction}, joint trajectory {joint} has {got} object trajectories, expected {expected} for a {kind} submission")]
    AgentCount {
        scenario_id: String,
        prediction: usize,
        joint: usize,
        got: usize,
        expected: usize,
        kind: &'static str,
    },
    #[error("scenario {scenario_id}: an interaction submission needs exactly 1 joint prediction per scenario, found {got}")]
    JointPredictionCount { scenario_id: String, got: usize },
    #[error("scenario {scenario_id}: object {object_id}, trajectory {trajectory}: field {field} has {got} points, expected {expected}")]
    TrajectoryLength {
        scenario_id: String,
        object_id: i32,
        trajectory: usize,
        field: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("scenario {scenario_id}: object {object_id}, trajectory {trajectory}: field {field} has a non-finite value at point {point}")]
    NonFinite {
        scenario_id: String,
        object_id: i32,
        trajectory: usize,
        field: &'static str,
        point: usize,
    },
    #[error("scenario {scenario_id}: prediction {prediction}, trajectory {trajectory}: confidence {confidence} must be finite and non-negative")]
    BadConfidence {
        scenario_id: String,
        prediction: usize,
        trajectory: usize,
        confidence: f32,
    },
}
