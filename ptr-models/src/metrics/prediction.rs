//! The metrics-side prediction types (`motion_metrics.proto`: `SingleTrajectory`,
//! `JointTrajectories`, `MultimodalPrediction`, `ScenarioPredictions`) as plain Rust values.
//! `submission` converts the official submission protobuf into these
//! (`shared/reference/womd_metrics.md` section 3).

/// One object's predicted centres at the prediction rate (16 points at 2 Hz in the challenge).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SingleTrajectory {
    pub object_id: i32,
    pub center_x: Vec<f32>,
    pub center_y: Vec<f32>,
}

impl SingleTrajectory {
    pub fn new(object_id: i32, points: &[(f32, f32)]) -> Self {
        Self {
            object_id,
            center_x: points.iter().map(|p| p.0).collect(),
            center_y: points.iter().map(|p| p.1).collect(),
        }
    }
}

/// One hypothesis for a group of objects (one object for marginal prediction, two for joint).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointTrajectories {
    pub trajectories: Vec<SingleTrajectory>,
    pub confidence: f32,
}

/// The hypotheses for one object (marginal) or one group (joint); the unit of evaluation.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MultimodalPrediction {
    pub joint_predictions: Vec<JointTrajectories>,
}

/// All predictions for one scenario.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ScenarioPredictions {
    pub scenario_id: String,
    pub multi_modal_predictions: Vec<MultimodalPrediction>,
}

/// The challenge a submission is for: how many objects each joint trajectory must hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PredictionKind {
    /// Marginal prediction: one object per joint trajectory, one multimodal prediction per object.
    Motion,
    /// Interaction prediction: exactly one multimodal prediction whose joint trajectories hold 2 objects.
    Interaction,
}

impl PredictionKind {
    pub fn name(self) -> &'static str {
        match self {
            Self::Motion => "MOTION_PREDICTION",
            Self::Interaction => "INTERACTION_PREDICTION",
        }
    }
    pub fn agents_per_joint(self) -> usize {
        match self {
            Self::Motion => 1,
            Self::Interaction => 2,
        }
    }
}
