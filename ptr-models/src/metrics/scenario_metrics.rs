//! One scenario's predictions against its ground truth: the checks of `ValidateScenarioPredictions`
//! / `ValidateChallengePredictions` (the predicted objects must be exactly `tracks_to_predict`,
//! joint trajectories consistent, 16 points per trajectory) and then `ComputeMetricsForScenario`
//! (`shared/reference/womd_metrics.md` sections 1-3).
//!
//! Where upstream silently stops at an empty multimodal prediction, we return an error instead.

use std::collections::{BTreeMap, BTreeSet};

use super::config::MotionMetricsConfig;
use super::error::MetricsError;
use super::motion::{accumulate_prediction, BucketedStats, Hypothesis};
use super::prediction::{PredictionKind, ScenarioPredictions};
use crate::scenario::{Scenario, Track};

/// The tracks of `tracks_to_predict` by object id, each checked to have the full track length.
pub fn required_tracks<'a>(
    config: &MotionMetricsConfig,
    scenario: &'a Scenario,
) -> Result<BTreeMap<i32, &'a Track>, MetricsError> {
    let mut out = BTreeMap::new();
    for (entry, req) in scenario.tracks_to_predict.iter().enumerate() {
        let track = usize::try_from(req.track_index)
            .ok()
            .and_then(|i| scenario.tracks.get(i))
            .ok_or_else(|| MetricsError::TrackIndex {
                scenario_id: scenario.scenario_id.clone(),
                entry,
                track_index: req.track_index,
                num_tracks: scenario.tracks.len(),
            })?;
        if track.states.len() != config.track_length() {
            return Err(MetricsError::TrackLength {
                scenario_id: scenario.scenario_id.clone(),
                object_id: track.id,
                got: track.states.len(),
                expected: config.track_length(),
            });
        }
        out.insert(track.id, track);
    }
    Ok(out)
}

/// Checks `predictions` against `scenario`. With `kind`, also the challenge's shape rules
/// (objects per joint trajectory; one multimodal prediction for interaction submissions).
pub fn validate_predictions(
    config: &MotionMetricsConfig,
    scenario: &Scenario,
    predictions: &ScenarioPredictions,
    kind: Option<PredictionKind>,
) -> Result<(), MetricsError> {
    config.validate()?;
    let sid = || scenario.scenario_id.clone();
    let required = required_tracks(config, scenario)?;
    let n_points = config.num_prediction_steps();
    if kind == Some(PredictionKind::Interaction) && predictions.multi_modal_predictions.len() != 1 {
        return Err(MetricsError::JointPredictionCount {
            scenario_id: sid(),
            got: predictions.multi_modal_predictions.len(),
        });
    }
    let mut predicted = BTreeSet::new();
    for (p, mmp) in predictions.multi_modal_predictions.iter().enumerate() {
        if mmp.joint_predictions.is_empty() {
            return Err(MetricsError::EmptyPrediction {
                scenario_id: sid(),
                prediction: p,
            });
        }
        let ids_of = |j: usize| {
            let mut ids: Vec<i32> = mmp.joint_predictions[j]
                .trajectories
                .iter()
                .map(|t| t.object_id)
                .collect();
            ids.sort_unstable();
            ids
        };
        let expected = ids_of(0);
        if expected.is_empty() {
            return Err(MetricsError::EmptyPrediction {
                scenario_id: sid(),
                prediction: p,
            });
        }
        if let Some(w) = expected.windows(2).find(|w| w[0] == w[1]) {
            return Err(MetricsError::DuplicateObject {
                scenario_id: sid(),
                object_id: w[0],
            });
        }
        for (j, jt) in mmp.joint_predictions.iter().enumerate() {
            if let Some(kind) = kind {
                if jt.trajectories.len() != kind.agents_per_joint() {
                    return Err(MetricsError::AgentCount {
                        scenario_id: sid(),
                        prediction: p,
                        joint: j,
                        got: jt.trajectories.len(),
                        expected: kind.agents_per_joint(),
                        kind: kind.name(),
                    });
                }
            }
            let found = ids_of(j);
            if found != expected {
                return Err(MetricsError::InconsistentJoint {
                    scenario_id: sid(),
                    prediction: p,
                    joint: j,
                    found,
                    expected: expected.clone(),
                });
            }
            if !jt.confidence.is_finite() || jt.confidence < 0.0 {
                return Err(MetricsError::BadConfidence {
                    scenario_id: sid(),
                    prediction: p,
                    trajectory: j,
                    confidence: jt.confidence,
                });
            }
            for t in &jt.trajectories {
                for (field, values) in [("center_x", &t.center_x), ("center_y", &t.center_y)] {
                    if values.len() != n_points {
                        return Err(MetricsError::TrajectoryLength {
                            scenario_id: sid(),
                            object_id: t.object_id,
                            trajectory: j,
                            field,
                            got: values.len(),
                            expected: n_points,
                        });
                    }
                    if let Some(point) = values.iter().position(|v| !v.is_finite()) {
                        return Err(MetricsError::NonFinite {
                            scenario_id: sid(),
                            object_id: t.object_id,
                            trajectory: j,
                            field,
                            point,
                        });
                    }
                }
            }
        }
        for id in expected {
            if !predicted.insert(id) {
                return Err(MetricsError::DuplicateObject {
                    scenario_id: sid(),
                    object_id: id,
                });
            }
        }
    }
    if let Some(&id) = predicted.iter().find(|id| !required.contains_key(id)) {
        return Err(MetricsError::ExtraObject {
            scenario_id: sid(),
            object_id: id,
        });
    }
    if let Some(&id) = required.keys().find(|id| !predicted.contains(id)) {
        return Err(MetricsError::MissingObject {
            scenario_id: sid(),
            object_id: id,
        });
    }
    Ok(())
}

/// Validates, then computes the statistics of every multimodal prediction of one scenario.
pub fn compute_scenario_stats(
    config: &MotionMetricsConfig,
    scenario: &Scenario,
    predictions: &ScenarioPredictions,
    kind: Option<PredictionKind>,
) -> Result<BucketedStats, MetricsError> {
    validate_predictions(config, scenario, predictions, kind)?;
    let required = required_tracks(config, scenario)?;
    let mut stats = BucketedStats::default();
    for mmp in &predictions.multi_modal_predictions {
        let hyps: Vec<Hypothesis> = mmp
            .joint_predictions
            .iter()
            .map(|jt| Hypothesis {
                confidence: jt.confidence,
                agents: jt
                    .trajectories
                    .iter()
                    .map(|t| (required[&t.object_id], t))
                    .collect(),
            })
            .collect();
        accumulate_prediction(config, &scenario.tracks, &hyps, &mut stats);
    }
    Ok(stats)
}
