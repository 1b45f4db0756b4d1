//! Prediction with a trained MTR (eval mode, no graph) and its evaluation with the WOMD metrics:
//! the scenes it scored and the ones it had to leave out, a baseline scored on exactly the same
//! scenes, the headline numbers, and the per-behaviour breakdown (`metrics::table` prints them).

use std::collections::{BTreeMap, BTreeSet};

use ptr_core::prelude::*;
use rand::rngs::StdRng;
use rand::SeedableRng;

use super::device::module_device;
use super::source::SkippedScene;
use crate::features::batch::{collate, MtrBatch};
use crate::features::sample::{build_sample, SampleConfig};
use crate::metrics::baselines::Baseline;
use crate::metrics::config::MotionMetricsConfig;
use crate::metrics::evaluate::{evaluate_baseline, EvalError, SubmissionEvaluator};
use crate::metrics::submission::{
    ChallengeScenarioPredictions, MotionChallengeSubmission, SubmissionError, SubmissionType,
};
use crate::metrics::table::BehaviourGroup;
use crate::metrics::MotionMetricsReport;
use crate::models::mtr::inference::final_predictions;
use crate::models::mtr::{to_submission, to_world, FinalPrediction, Mtr, MtrHooks, MtrInput};
use crate::scenario::Scenario;

/// Why a prediction or evaluation run failed.
#[derive(Debug, thiserror::Error)]
pub enum MtrEvalError {
    #[error("predictions of scenes {}: {source}", scenes.join(", "))]
    Submission {
        scenes: Vec<String>,
        source: SubmissionError,
    },
    /// The metrics (their errors name the scenario).
    #[error(transparent)]
    Metrics(#[from] EvalError),
    /// The planning protocol (its errors name the scenario and step).
    #[error(transparent)]
    Planning(#[from] crate::metrics::planning::PlanningError),
    /// Reading the scenarios (a streamed evaluation; the error names the file and record).
    #[error(transparent)]
    Read(#[from] crate::scenario::ScenarioError),
}

/// The pictures' form of one batch's predictions on `scenario` (viz): per center agent found among
/// the scenario's tracks, its modes in the world frame with opacity by score relative to the best
/// mode (softmax scores over 64 queries are small). Agents not found are left out.
pub fn predicted_modes(
    batch: &MtrBatch,
    preds: &[FinalPrediction],
    scenario: &Scenario,
) -> Vec<crate::viz::PredictedModes> {
    let sd = batch.center_objects_world.shape[1];
    let mut out = Vec::new();
    for (i, p) in preds.iter().enumerate() {
        let st = &batch.center_objects_world.data[i * sd..(i + 1) * sd];
        let Some(track) = scenario
            .tracks
            .iter()
            .position(|t| t.id == batch.center_objects_id[i])
        else {
            continue;
        };
        let top = p
            .modes
            .iter()
            .map(|m| m.0)
            .fold(f32::MIN_POSITIVE, f32::max);
        out.push(crate::viz::PredictedModes {
            track_index: track,
            trajectories: p
                .modes
                .iter()
                .map(|(_, tr)| {
                    tr.iter()
                        .map(|&q| {
                            let w = to_world(q, st[0], st[1], st[6]);
                            (w[0] as f64, w[1] as f64)
                        })
                        .collect()
                })
                .collect(),
            scores: p.modes.iter().map(|m| m.0 / top).collect(),
        });
    }
    out
}

/// The batches of a prediction run with their final predictions.
pub type PredictedBatches = Vec<(MtrBatch, Vec<FinalPrediction>)>;

/// The model's predictions for `scenarios` (eval mode, no autodiff graph): per featurised batch the
/// batch and its final predictions (6 modes, agent frame), the submission entries (world frame),
/// and the scenes that could not be featurised (in input order, with the reason).
pub fn predict_mtr<B: Backend, H: MtrHooks<B>>(
    model: &Mtr<B, H>,
    scenarios: &[Scenario],
    sample: &SampleConfig,
    batch_size: usize,
) -> Result<
    (
        PredictedBatches,
        Vec<ChallengeScenarioPredictions>,
        Vec<SkippedScene>,
    ),
    MtrEvalError,
> {
    let mut m = model.clone();
    m.set_training(false);
    // The inputs the model's components read (reachable lanes).
    let sample = &sample.for_components(&m.config.components);
    let device = module_device(&m);
    let n_modes = m.config.decoder.num_motion_modes;
    let thresh = m.config.decoder.nms_dist_thresh;
    let mut rng = StdRng::seed_from_u64(0);
    let mut out = Vec::new();
    let mut entries = Vec::new();
    let mut skipped = Vec::new();
    for chunk in scenarios.chunks(batch_size.max(1)) {
        let samples: Vec<_> = chunk
            .iter()
            .filter_map(|s| match build_sample(s, sample, &mut rng) {
                Ok(x) => Some(x),
                Err(e) => {
                    skipped.push(SkippedScene {
                        scenario_id: s.scenario_id.clone(),
                        reason: e.to_string(),
                    });
                    None
                }
            })
            .collect();
        if samples.is_empty() {
            continue;
        }
        let batch = collate(&samples);
        let preds = no_grad(|| {
            let input = MtrInput::from_batch(&batch, &device);
            let o = m.forward(&input);
            final_predictions(&o, n_modes, thresh)
        });
        entries.extend(to_submission(&batch, &preds).map_err(|source| {
            MtrEvalError::Submission {
                scenes: batch.scenario_ids.clone(),
                source,
            }
        })?);
        out.push((batch, preds));
    }
    Ok((out, entries, skipped))
}

/// A submission of the model's predictions (motion prediction, as the official format).
pub fn mtr_submission(
    entries: Vec<ChallengeScenarioPredictions>,
    params: usize,
) -> MotionChallengeSubmission {
    MotionChallengeSubmission {
        scenario_predictions: entries,
        submission_type: SubmissionType::MotionPrediction as i32,
        unique_method_name: "ptr-rs MTR".into(),
        description: "MTR (Motion Transformer) reimplemented in ptr-rs".into(),
        num_model_parameters: params.to_string(),
        ..Default::default()
    }
}

/// What [`evaluate_mtr`] scored: the report, the ids of the scenes it covers (input order) and the
/// scenes left out because they could not be featurised, so that a caller comparing the model with
/// a baseline can check (or restrict the baseline to) the same scenes.
#[derive(Debug, Clone)]
pub struct MtrEvaluation {
    pub report: MotionMetricsReport,
    pub scored: Vec<String>,
    pub skipped: Vec<SkippedScene>,
}

impl MtrEvaluation {
    /// `baseline`'s WOMD metrics on exactly the scenes of `scenarios` this evaluation scored.
    pub fn baseline(
        &self,
        scenarios: &[Scenario],
        baseline: Baseline,
    ) -> Result<MotionMetricsReport, EvalError> {
        let ids: BTreeSet<&str> = self.scored.iter().map(String::as_str).collect();
        let scored = scenarios
            .iter()
            .filter(|s| ids.contains(s.scenario_id.as_str()))
            .cloned()
            .map(Ok);
        Ok(evaluate_baseline(scored, baseline, false, false)?.report)
    }

    /// What a periodic evaluation logs: the headline metrics and `skipped_scenes`.
    pub fn logged_metrics(&self) -> BTreeMap<String, f64> {
        let mut m = headline_metrics(&self.report);
        m.insert("skipped_scenes".into(), self.skipped.len() as f64);
        m
    }
}

/// WOMD motion metrics (challenge config) of the model on `scenarios`. A scene that cannot be
/// featurised is left out and listed in `skipped`; every other scene must have a prediction for
/// each of its tracks to predict (a missing scene or object is an error naming it).
pub fn evaluate_mtr<B: Backend, H: MtrHooks<B>>(
    model: &Mtr<B, H>,
    scenarios: &[Scenario],
    sample: &SampleConfig,
    batch_size: usize,
) -> Result<MtrEvaluation, MtrEvalError> {
    let (_, entries, skipped) = predict_mtr(model, scenarios, sample, batch_size)?;
    let left_out: BTreeSet<&str> = skipped.iter().map(|s| s.scenario_id.as_str()).collect();
    let sub = mtr_submission(entries, model.num_params());
    let mut ev = SubmissionEvaluator::new(MotionMetricsConfig::challenge(), &sub)?;
    let mut scored = Vec::new();
    for s in scenarios
        .iter()
        .filter(|s| !left_out.contains(s.scenario_id.as_str()))
    {
        ev.add_scenario(s)?;
        scored.push(s.scenario_id.clone());
    }
    let report = ev.finish(false)?;
    Ok(MtrEvaluation {
        report,
        scored,
        skipped,
    })
}

/// The headline numbers of a report: the `average` minADE, minFDE and miss rate, and the 8 s ones
/// (`*_15` breakdowns: the 15th 2 Hz step is 8 s) averaged over the object types present, as
/// `min_ade`, `min_fde`, `miss_rate`, `min_ade_8s`, `miss_rate_8s`.
pub fn headline_metrics(report: &MotionMetricsReport) -> BTreeMap<String, f64> {
    let mut m = BTreeMap::new();
    m.insert("min_ade".into(), report.average.min_ade);
    m.insert("min_fde".into(), report.average.min_fde);
    m.insert("miss_rate".into(), report.average.miss_rate);
    let at8: Vec<_> = report
        .breakdowns
        .iter()
        .filter(|(k, v)| k.ends_with("_15") && !v.is_empty())
        .map(|(_, v)| v)
        .collect();
    let n = at8.len().max(1) as f64;
    m.insert(
        "min_ade_8s".into(),
        at8.iter().map(|v| v.min_ade).sum::<f64>() / n,
    );
    m.insert(
        "miss_rate_8s".into(),
        at8.iter().map(|v| v.miss_rate).sum::<f64>() / n,
    );
    m
}

/// The behaviour group of a ground-truth track for the diagnostic breakdown: `stationary`,
/// `straight` (Waymo's STRAIGHT, STRAIGHT_LEFT, STRAIGHT_RIGHT) or `turning` (the turns and
/// U-turns), from Waymo's trajectory classifier (`metrics::classify_track`).
pub fn behaviour_group(scenario: &Scenario, track: usize) -> Option<&'static str> {
    use crate::metrics::TrajectoryType as T;
    let t = crate::metrics::classify_track(scenario.current_index(), scenario.tracks.get(track)?)?;
    Some(match t {
        T::Stationary => "stationary",
        T::Straight | T::StraightLeft | T::StraightRight => "straight",
        _ => "turning",
    })
}

/// `scenarios` split by the behaviour group of their tracks to predict: per group, copies of the
/// scenes that have such tracks, with `tracks_to_predict` restricted to them (the metrics then
/// cover only that group; `average` and the per-type breakdowns keep their meaning).
pub fn behaviour_subsets(scenarios: &[Scenario]) -> BTreeMap<&'static str, Vec<Scenario>> {
    let mut out: BTreeMap<&'static str, Vec<Scenario>> = BTreeMap::new();
    for group in ["stationary", "straight", "turning"] {
        let v: Vec<Scenario> = scenarios
            .iter()
            .filter_map(|s| {
                let mut c = s.clone();
                c.tracks_to_predict.retain(|r| {
                    usize::try_from(r.track_index)
                        .ok()
                        .and_then(|i| behaviour_group(s, i))
                        == Some(group)
                });
                (!c.tracks_to_predict.is_empty()).then_some(c)
            })
            .collect();
        out.insert(group, v);
    }
    out
}

/// Per behaviour group (`behaviour_subsets`, empty groups left out) the model's and constant
/// velocity's WOMD metrics (for `metrics::table::behaviour_table`).
pub fn behaviour_reports<B: Backend, H: MtrHooks<B>>(
    model: &Mtr<B, H>,
    scenarios: &[Scenario],
    sample: &SampleConfig,
) -> Result<Vec<BehaviourGroup>, MtrEvalError> {
    let mut out = Vec::new();
    for (group, scenes) in behaviour_subsets(scenarios) {
        if scenes.is_empty() {
            continue;
        }
        let ev = evaluate_mtr(model, &scenes, sample, 8)?;
        let baseline = ev.baseline(&scenes, Baseline::ConstantVelocity)?;
        out.push(BehaviourGroup {
            name: group.to_string(),
            scenes,
            model: ev.report,
            baseline,
        });
    }
    Ok(out)
}
