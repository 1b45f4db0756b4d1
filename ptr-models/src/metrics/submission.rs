//! The official submission format, `MotionChallengeSubmission` (motion_submission.proto), as
//! hand-written `prost` messages (no protoc), its reading and writing, its conversion into the
//! metrics-side predictions (`ConvertChallengePredictions`), and the 10 Hz -> 2 Hz subsampling
//! (`shared/reference/womd_metrics.md` sections 1 and 3).
//!
//! Scalars are written proto3-style (defaults omitted); a proto2 reader sees the same values.

use std::path::{Path, PathBuf};

use super::prediction::{
    JointTrajectories, MultimodalPrediction, PredictionKind, ScenarioPredictions, SingleTrajectory,
};

/// `Trajectory`: predicted centres at 2 Hz (16 points, t = 0.5 s ... 8 s).
#[derive(Clone, PartialEq, prost::Message)]
pub struct Trajectory {
    #[prost(float, repeated, packed = "true", tag = "2")]
    pub center_x: Vec<f32>,
    #[prost(float, repeated, packed = "true", tag = "3")]
    pub center_y: Vec<f32>,
}

/// `ScoredTrajectory`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ScoredTrajectory {
    #[prost(message, optional, tag = "1")]
    pub trajectory: Option<Trajectory>,
    #[prost(float, tag = "2")]
    pub confidence: f32,
}

/// `SingleObjectPrediction`: the scored trajectories of one object.
#[derive(Clone, PartialEq, prost::Message)]
pub struct SingleObjectPrediction {
    #[prost(message, repeated, tag = "2")]
    pub trajectories: Vec<ScoredTrajectory>,
    #[prost(int32, tag = "1")]
    pub object_id: i32,
}

/// `PredictionSet`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct PredictionSet {
    #[prost(message, repeated, tag = "1")]
    pub predictions: Vec<SingleObjectPrediction>,
}

/// `ObjectTrajectory`: one object's part of a joint trajectory.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ObjectTrajectory {
    #[prost(int32, tag = "1")]
    pub object_id: i32,
    #[prost(message, optional, tag = "2")]
    pub trajectory: Option<Trajectory>,
}

/// `ScoredJointTrajectory`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ScoredJointTrajectory {
    #[prost(message, repeated, tag = "2")]
    pub trajectories: Vec<ObjectTrajectory>,
    #[prost(float, tag = "3")]
    pub confidence: f32,
}

/// `JointPrediction`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct JointPrediction {
    #[prost(message, repeated, tag = "1")]
    pub joint_trajectories: Vec<ScoredJointTrajectory>,
}

/// The `prediction_set` oneof of `ChallengeScenarioPredictions`.
#[derive(Clone, PartialEq, prost::Oneof)]
pub enum PredictionPayload {
    #[prost(message, tag = "2")]
    SinglePredictions(PredictionSet),
    #[prost(message, tag = "3")]
    JointPrediction(JointPrediction),
}

/// `ChallengeScenarioPredictions`: one scenario's predictions.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ChallengeScenarioPredictions {
    #[prost(string, tag = "1")]
    pub scenario_id: String,
    #[prost(oneof = "PredictionPayload", tags = "2, 3")]
    pub prediction: Option<PredictionPayload>,
}

/// `MotionChallengeSubmission.SubmissionType`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum SubmissionType {
    Unknown = 0,
    MotionPrediction = 1,
    InteractionPrediction = 2,
}

/// `MotionChallengeSubmission`: the file a challenge submission consists of.
#[derive(Clone, PartialEq, prost::Message)]
pub struct MotionChallengeSubmission {
    #[prost(message, repeated, tag = "1")]
    pub scenario_predictions: Vec<ChallengeScenarioPredictions>,
    #[prost(enumeration = "SubmissionType", tag = "2")]
    pub submission_type: i32,
    #[prost(string, tag = "3")]
    pub account_name: String,
    #[prost(string, tag = "4")]
    pub unique_method_name: String,
    #[prost(string, repeated, tag = "5")]
    pub authors: Vec<String>,
    #[prost(string, tag = "6")]
    pub affiliation: String,
    #[prost(string, tag = "7")]
    pub description: String,
    #[prost(string, tag = "8")]
    pub method_link: String,
    #[prost(bool, tag = "9")]
    pub uses_lidar_data: bool,
    #[prost(bool, tag = "10")]
    pub uses_camera_data: bool,
    #[prost(bool, tag = "11")]
    pub uses_public_model_pretraining: bool,
    #[prost(string, tag = "12")]
    pub num_model_parameters: String,
    #[prost(string, repeated, tag = "13")]
    pub public_model_names: Vec<String>,
}

/// Errors reading, writing or converting a submission.
#[derive(Debug, thiserror::Error)]
pub enum SubmissionError {
    #[error("{}: cannot read submission: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: cannot write submission: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not a MotionChallengeSubmission protobuf (corrupt or truncated): {source}", path.display())]
    Decode {
        path: PathBuf,
        source: prost::DecodeError,
    },
    #[error("{}: empty file (0 bytes), not a submission", path.display())]
    Empty { path: PathBuf },
    #[error("submission has unknown submission_type {0}")]
    UnknownType(i32),
    #[error("{}: submission_type {found} differs from the first file's {expected}", path.display())]
    TypeMismatch {
        path: PathBuf,
        expected: i32,
        found: i32,
    },
    #[error("scenario {scenario_id}: no predictions (neither single_predictions nor joint_prediction is set)")]
    NoPayload { scenario_id: String },
    #[error("scenario {scenario_id}: {found} predictions in a {expected} submission")]
    KindMismatch {
        scenario_id: String,
        expected: &'static str,
        found: &'static str,
    },
    #[error("scenario {scenario_id}: object {object_id}, trajectory {trajectory}: field trajectory is missing")]
    MissingTrajectory {
        scenario_id: String,
        object_id: i32,
        trajectory: usize,
    },
    #[error("object {object_id}, mode {mode}: a 10 Hz trajectory needs {expected} future points, got {got}")]
    FutureLength {
        object_id: i32,
        mode: usize,
        got: usize,
        expected: usize,
    },
}

/// Decodes a submission from bytes; `path` only names the source in errors.
pub fn decode_submission(
    bytes: &[u8],
    path: &Path,
) -> Result<MotionChallengeSubmission, SubmissionError> {
    use prost::Message;
    MotionChallengeSubmission::decode(bytes).map_err(|source| SubmissionError::Decode {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads a `.binproto` submission file.
pub fn read_submission(path: &Path) -> Result<MotionChallengeSubmission, SubmissionError> {
    let bytes = std::fs::read(path).map_err(|source| SubmissionError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    // Zero bytes decode as a valid, empty protobuf: surely a failed write, not a submission.
    if bytes.is_empty() {
        return Err(SubmissionError::Empty {
            path: path.to_path_buf(),
        });
    }
    decode_submission(&bytes, path)
}

/// Writes a submission as a `.binproto` file.
pub fn write_submission(
    path: &Path,
    submission: &MotionChallengeSubmission,
) -> Result<(), SubmissionError> {
    use prost::Message;
    std::fs::write(path, submission.encode_to_vec()).map_err(|source| SubmissionError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads the shards of one submission (the challenge's tarball holds several `.binproto` files)
/// and concatenates their scenario predictions; the metadata is the first file's. Shards must agree
/// on `submission_type`.
pub fn read_submissions(paths: &[PathBuf]) -> Result<MotionChallengeSubmission, SubmissionError> {
    let mut merged: Option<MotionChallengeSubmission> = None;
    for path in paths {
        let sub = read_submission(path)?;
        match &mut merged {
            None => merged = Some(sub),
            Some(m) => {
                if m.submission_type != sub.submission_type {
                    return Err(SubmissionError::TypeMismatch {
                        path: path.clone(),
                        expected: m.submission_type,
                        found: sub.submission_type,
                    });
                }
                m.scenario_predictions.extend(sub.scenario_predictions);
            }
        }
    }
    Ok(merged.unwrap_or_default())
}

fn kind_name(p: &PredictionPayload) -> PredictionKind {
    match p {
        PredictionPayload::SinglePredictions(_) => PredictionKind::Motion,
        PredictionPayload::JointPrediction(_) => PredictionKind::Interaction,
    }
}

impl MotionChallengeSubmission {
    /// The challenge this submission is for: its `submission_type`, or, when that is UNKNOWN, the
    /// kind of its first scenario's predictions (`None` for an empty submission).
    pub fn kind(&self) -> Result<Option<PredictionKind>, SubmissionError> {
        match SubmissionType::try_from(self.submission_type) {
            Ok(SubmissionType::MotionPrediction) => Ok(Some(PredictionKind::Motion)),
            Ok(SubmissionType::InteractionPrediction) => Ok(Some(PredictionKind::Interaction)),
            Ok(SubmissionType::Unknown) => Ok(self
                .scenario_predictions
                .iter()
                .find_map(|s| s.prediction.as_ref())
                .map(kind_name)),
            Err(_) => Err(SubmissionError::UnknownType(self.submission_type)),
        }
    }

    /// `ConvertChallengePredictions`: every scenario's predictions as metrics-side values. A
    /// `PredictionSet` gives one multimodal prediction per object (one hypothesis per scored
    /// trajectory); a `JointPrediction` gives one multimodal prediction.
    pub fn to_scenario_predictions(&self) -> Result<Vec<ScenarioPredictions>, SubmissionError> {
        let kind = self.kind()?;
        self.scenario_predictions
            .iter()
            .map(|s| convert_scenario(s, kind))
            .collect()
    }
}

fn trajectory_points(
    scenario_id: &str,
    object_id: i32,
    trajectory: usize,
    t: &Option<Trajectory>,
) -> Result<SingleTrajectory, SubmissionError> {
    let t = t
        .as_ref()
        .ok_or_else(|| SubmissionError::MissingTrajectory {
            scenario_id: scenario_id.to_string(),
            object_id,
            trajectory,
        })?;
    Ok(SingleTrajectory {
        object_id,
        center_x: t.center_x.clone(),
        center_y: t.center_y.clone(),
    })
}

fn convert_scenario(
    s: &ChallengeScenarioPredictions,
    kind: Option<PredictionKind>,
) -> Result<ScenarioPredictions, SubmissionError> {
    let sid = &s.scenario_id;
    let payload = s
        .prediction
        .as_ref()
        .ok_or_else(|| SubmissionError::NoPayload {
            scenario_id: sid.clone(),
        })?;
    if let Some(kind) = kind {
        if kind != kind_name(payload) {
            return Err(SubmissionError::KindMismatch {
                scenario_id: sid.clone(),
                expected: kind.name(),
                found: kind_name(payload).name(),
            });
        }
    }
    let multi_modal_predictions = match payload {
        PredictionPayload::SinglePredictions(set) => set
            .predictions
            .iter()
            .map(|p| {
                let joint_predictions = p
                    .trajectories
                    .iter()
                    .enumerate()
                    .map(|(j, st)| {
                        Ok(JointTrajectories {
                            trajectories: vec![trajectory_points(
                                sid,
                                p.object_id,
                                j,
                                &st.trajectory,
                            )?],
                            confidence: st.confidence,
                        })
                    })
                    .collect::<Result<_, SubmissionError>>()?;
                Ok(MultimodalPrediction { joint_predictions })
            })
            .collect::<Result<_, SubmissionError>>()?,
        PredictionPayload::JointPrediction(jp) => {
            let joint_predictions = jp
                .joint_trajectories
                .iter()
                .enumerate()
                .map(|(j, sj)| {
                    let trajectories = sj
                        .trajectories
                        .iter()
                        .map(|ot| trajectory_points(sid, ot.object_id, j, &ot.trajectory))
                        .collect::<Result<_, SubmissionError>>()?;
                    Ok(JointTrajectories {
                        trajectories,
                        confidence: sj.confidence,
                    })
                })
                .collect::<Result<_, SubmissionError>>()?;
            vec![MultimodalPrediction { joint_predictions }]
        }
    };
    Ok(ScenarioPredictions {
        scenario_id: sid.clone(),
        multi_modal_predictions,
    })
}

/// Future points at 10 Hz a model predicts (t = 0.1 s ... 8 s).
pub const FUTURE_STEPS_10HZ: usize = 80;
/// Points per submitted trajectory at 2 Hz.
pub const SUBMISSION_STEPS: usize = 16;

/// Subsamples an 80-point 10 Hz future (t = 0.1 ... 8.0 s) to the 16 points at 2 Hz
/// (t = 0.5 ... 8.0 s) the submission needs: indices 4, 9, ..., 79 (the tutorial's `[4::5]`).
pub fn subsample_to_2hz(
    object_id: i32,
    mode: usize,
    future_10hz: &[[f32; 2]],
) -> Result<Trajectory, SubmissionError> {
    if future_10hz.len() != FUTURE_STEPS_10HZ {
        return Err(SubmissionError::FutureLength {
            object_id,
            mode,
            got: future_10hz.len(),
            expected: FUTURE_STEPS_10HZ,
        });
    }
    let picked = future_10hz.iter().skip(4).step_by(5);
    Ok(Trajectory {
        center_x: picked.clone().map(|p| p[0]).collect(),
        center_y: picked.map(|p| p[1]).collect(),
    })
}

/// One object's modes at 10 Hz (confidence and 80 future points each) as a submission entry.
pub fn single_object_prediction_10hz(
    object_id: i32,
    modes: &[(f32, Vec<[f32; 2]>)],
) -> Result<SingleObjectPrediction, SubmissionError> {
    let trajectories = modes
        .iter()
        .enumerate()
        .map(|(m, (confidence, future))| {
            Ok(ScoredTrajectory {
                trajectory: Some(subsample_to_2hz(object_id, m, future)?),
                confidence: *confidence,
            })
        })
        .collect::<Result<_, SubmissionError>>()?;
    Ok(SingleObjectPrediction {
        trajectories,
        object_id,
    })
}

/// A joint prediction of several objects at 10 Hz: per mode, a confidence and each object's id with
/// its 80 future points.
pub fn joint_prediction_10hz(
    modes: &[(f32, Vec<(i32, Vec<[f32; 2]>)>)],
) -> Result<JointPrediction, SubmissionError> {
    let joint_trajectories = modes
        .iter()
        .enumerate()
        .map(|(m, (confidence, objects))| {
            let trajectories = objects
                .iter()
                .map(|(id, future)| {
                    Ok(ObjectTrajectory {
                        object_id: *id,
                        trajectory: Some(subsample_to_2hz(*id, m, future)?),
                    })
                })
                .collect::<Result<_, SubmissionError>>()?;
            Ok(ScoredJointTrajectory {
                trajectories,
                confidence: *confidence,
            })
        })
        .collect::<Result<_, SubmissionError>>()?;
    Ok(JointPrediction { joint_trajectories })
}
