//! MTR glue for the trainer: the training step of [`Mtr`] (forward, MTR loss, hook losses), a
//! shuffled, prefetching loader over in-memory scenarios ([`MtrSource`], built on the features'
//! `PrefetchLoader` with the same per-batch seeding as `features::batch::mtr_loader`, plus a start
//! offset for exact resume), prediction (eval mode, no graph) and evaluation with the WOMD metrics
//! (which reports the scenes it scored and the ones it had to leave out).

use std::collections::BTreeMap;
use std::sync::Arc;

use ptr_core::prelude::*;
use rand::rngs::StdRng;
use rand::SeedableRng;

use super::trainer::{BatchSource, TrainModel};
use crate::features::batch::{collate, epoch_batches, LoaderConfig, MtrBatch, PrefetchLoader};
use crate::features::sample::{build_sample, SampleConfig};
use crate::loss::mtr_loss;
use crate::metrics::config::MotionMetricsConfig;
use crate::metrics::evaluate::SubmissionEvaluator;
use crate::metrics::submission::{
    ChallengeScenarioPredictions, MotionChallengeSubmission, SubmissionType,
};
use crate::metrics::MotionMetricsReport;
use crate::models::mtr::inference::final_predictions;
use crate::models::mtr::{
    to_submission, to_world, FinalPrediction, Mtr, MtrHooks, MtrInput, MtrTargets,
};
use crate::scenario::Scenario;

impl<B: AutodiffBackend, H: MtrHooks<B>> TrainModel<B> for Mtr<B, H> {
    type Batch = MtrBatch;

    fn train_loss(&self, batch: &MtrBatch) -> (Tensor<B, 1>, BTreeMap<String, f64>) {
        let device = B::Device::default();
        let input = MtrInput::from_batch(batch, &device);
        let targets = MtrTargets::from_batch(batch, &device);
        let out = self.forward(&input);
        let mut l = mtr_loss(&out, &targets, &self.config.loss);
        let mut total = l.total;
        for (name, t) in self.extensions.extra_losses(&input, &targets, &out) {
            l.scalars.insert(name, t.scalar_f64());
            total = total.add(&t);
        }
        l.scalars.insert("loss".into(), total.scalar_f64());
        l.scalars
            .insert("center_agents".into(), batch.num_center() as f64);
        (total, l.scalars)
    }

    fn reseed(&mut self, seed: u64) {
        Mtr::reseed(self, seed);
    }

    fn num_scenes(batch: &MtrBatch) -> usize {
        batch.batch_sample_count.len()
    }

    fn describe(batch: &MtrBatch) -> String {
        format!(
            "{} scenes ({} center agents): {}",
            batch.scenario_ids.len(),
            batch.num_center(),
            batch.scenario_ids.join(", ")
        )
    }

    fn config_json(&self) -> String {
        serde_json::to_string_pretty(&self.config).unwrap_or_default()
    }
}

/// Batches over in-memory scenarios: a seeded shuffle per epoch, featurised on worker threads.
/// Scenes that fail featurisation are skipped (counted in `skipped`); a batch with none left is an
/// error naming its scenes.
pub struct MtrSource {
    pub scenarios: Arc<Vec<Scenario>>,
    pub sample: Arc<SampleConfig>,
    pub loader: LoaderConfig,
}

impl MtrSource {
    pub fn new(scenarios: Vec<Scenario>, sample: SampleConfig, loader: LoaderConfig) -> Self {
        MtrSource {
            scenarios: Arc::new(scenarios),
            sample: Arc::new(sample),
            loader,
        }
    }
}

/// The batch `b` of `epoch`, exactly as `features::batch::mtr_loader` makes it.
fn make_batch(
    scenarios: &[Scenario],
    sample: &SampleConfig,
    idx: &[usize],
    seed: u64,
    epoch: u64,
    b: usize,
) -> Result<MtrBatch, String> {
    let mut rng = StdRng::seed_from_u64(
        seed.wrapping_add(epoch << 32)
            .wrapping_add(b as u64)
            .wrapping_mul(0x2545_F491_4F6C_DD1D),
    );
    let mut samples = Vec::new();
    let mut errs = Vec::new();
    for &i in idx {
        match build_sample(&scenarios[i], sample, &mut rng) {
            Ok(s) => samples.push(s),
            Err(e) => errs.push(e.to_string()),
        }
    }
    if samples.is_empty() {
        return Err(format!(
            "no scenario could be featurised: {}",
            errs.join("; ")
        ));
    }
    Ok(collate(&samples))
}

impl BatchSource<MtrBatch> for MtrSource {
    fn num_batches(&self, epoch: u64) -> usize {
        epoch_batches(self.scenarios.len(), &self.loader, epoch).len()
    }

    fn batches(
        &self,
        epoch: u64,
        start: usize,
    ) -> Box<dyn Iterator<Item = Result<MtrBatch, String>> + '_> {
        let all = epoch_batches(self.scenarios.len(), &self.loader, epoch);
        let rest: Arc<Vec<Vec<usize>>> = Arc::new(all.into_iter().skip(start).collect());
        let (sc, sa, seed) = (
            self.scenarios.clone(),
            self.sample.clone(),
            self.loader.seed,
        );
        let n = rest.len();
        Box::new(PrefetchLoader::new(
            n,
            self.loader.workers,
            self.loader.prefetch,
            move |i| make_batch(&sc, &sa, &rest[i], seed, epoch, start + i),
        ))
    }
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

/// A scene left out of a prediction run: its id and why it could not be featurised.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SkippedScene {
    pub scenario_id: String,
    pub reason: String,
}

impl std::fmt::Display for SkippedScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.scenario_id, self.reason)
    }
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
    String,
> {
    let mut m = model.clone();
    m.set_training(false);
    let device = B::Device::default();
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
        entries.extend(to_submission(&batch, &preds).map_err(|e| e.to_string())?);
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

/// WOMD motion metrics (challenge config) of the model on `scenarios`. A scene that cannot be
/// featurised is left out and listed in `skipped`; every other scene must have a prediction for
/// each of its tracks to predict (a missing scene or object is an error naming it).
pub fn evaluate_mtr<B: Backend, H: MtrHooks<B>>(
    model: &Mtr<B, H>,
    scenarios: &[Scenario],
    sample: &SampleConfig,
    batch_size: usize,
) -> Result<MtrEvaluation, String> {
    let (_, entries, skipped) = predict_mtr(model, scenarios, sample, batch_size)?;
    let left_out: std::collections::BTreeSet<&str> =
        skipped.iter().map(|s| s.scenario_id.as_str()).collect();
    let sub = mtr_submission(entries, model.num_params());
    let mut ev = SubmissionEvaluator::new(MotionMetricsConfig::challenge(), &sub)
        .map_err(|e| e.to_string())?;
    let mut scored = Vec::new();
    for s in scenarios
        .iter()
        .filter(|s| !left_out.contains(s.scenario_id.as_str()))
    {
        ev.add_scenario(s).map_err(|e| e.to_string())?;
        scored.push(s.scenario_id.clone());
    }
    let report = ev.finish(false).map_err(|e| e.to_string())?;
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

/// Parameter groups ([`TrainerConfig::lr_multipliers`](super::TrainerConfig)) that train the
/// rows of the trajectory regressors' output layers that emit metres (the positions `mu_x, mu_y`
/// and velocities `vx, vy` of every step; not `log_std`, `rho`), in the last Linear of every
/// decoder layer's `motion_reg_heads` and of the `dense_future_head`, at `factor` times the
/// learning rate.
///
/// Why: those rows emit up to ~90 m at 8 s from unit-scale features; under Adam a weight moves
/// about `lr` per step, so from PyTorch's default init the output scale takes thousands of steps
/// to grow (MTR trains for ~2 M steps). In a few-hundred-step CPU run the heads stay too small
/// and coarse (measured, `tiny`, 480 steps: minADE 2.03 -> 1.00 with factor 20). Model math
/// unchanged.
pub fn mtr_output_lr_groups(
    cfg: &crate::models::mtr::MtrConfig,
    factor: f64,
) -> Vec<super::trainer::LrGroup> {
    // `build_mlps` with BatchNorm: [Linear, BN, ReLU] per hidden layer, so the last Linear of a
    // 3-layer head is Sequential index 6; its outputs are [t, 7] row-major.
    let group = |prefix: String| super::trainer::LrGroup {
        prefix,
        factor,
        row_period: 7,
        rows: vec![0, 1, 5, 6],
    };
    let mut g: Vec<_> = (0..cfg.decoder.num_decoder_layers)
        .map(|l| group(format!("motion_decoder.motion_reg_heads.{l}.6.")))
        .collect();
    g.push(group("motion_decoder.dense_future_head.6.".into()));
    g
}
