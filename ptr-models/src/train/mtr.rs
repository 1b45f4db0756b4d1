//! MTR glue for the trainer: the training step of [`Mtr`] (forward, MTR loss, the components'
//! loss terms weighted as they say at the step's [`TrainContext`]), a shuffled, prefetching loader
//! over in-memory scenarios ([`MtrSource`], built on the features' `PrefetchLoader` with the same
//! per-batch RNG as `features::batch::mtr_loader` (`batch_rng`), plus a start offset for exact
//! resume; scenes that fail featurisation are dropped from their batch and reported), and MTR's
//! learning-rate groups. Prediction and evaluation: `mtr_eval.rs` (re-exported here).

use std::collections::BTreeMap;
use std::sync::Arc;

use ptr_core::prelude::*;

use super::context::TrainContext;
use super::device::module_device;
use super::source::{BatchSource, Loaded};
use super::trainer::TrainModel;
use crate::features::batch::{
    batch_rng, collate, epoch_batches, LoaderConfig, MtrBatch, PrefetchLoader,
};
use crate::features::sample::{build_sample, SampleConfig};
use crate::loss::mtr_loss;
use crate::models::mtr::hooks::loss_view;
use crate::models::mtr::{Mtr, MtrHooks, MtrInput, MtrTargets};
use crate::planning::{dynamics, CommandVisibility, ComponentConfig};
use crate::scenario::Scenario;

pub use super::mtr_eval::{
    behaviour_group, behaviour_reports, behaviour_subsets, evaluate_mtr, headline_metrics,
    mtr_submission, predict_mtr, predicted_modes, MtrEvalError, MtrEvaluation, PredictedBatches,
};
pub use super::source::SkippedScene;

impl<B: AutodiffBackend, H: MtrHooks<B>> TrainModel<B> for Mtr<B, H> {
    type Batch = MtrBatch;

    fn train_loss(
        &self,
        batch: &MtrBatch,
        ctx: &TrainContext,
    ) -> (Tensor<B, 1>, BTreeMap<String, f64>) {
        let device = module_device(self);
        let input = MtrInput::from_batch(batch, &device);
        let targets = MtrTargets::from_batch(batch, &device);
        let out = self.forward(&input);
        let mut l = mtr_loss(&out, &targets, &self.config.loss);
        let mut total = l.total;
        let view = loss_view(&input, &targets, &out);
        for term in self.extensions.losses(&view, ctx) {
            l.scalars.insert(term.name.clone(), term.value.scalar_f64());
            // A term scheduled off is left out of the total (not multiplied by 0: a NaN in a
            // term that is off must not stop training).
            if term.weight != 0.0 {
                total = total.add(&term.value.mul_scalar(term.weight));
            }
            l.scalars
                .insert(format!("{}/weight", term.name), term.weight);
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

/// A batch none of whose scenes could be featurised.
pub type MtrBatchError = super::source::EmptyBatchError;

/// Batches over in-memory scenarios: a seeded shuffle per epoch, featurised on worker threads.
/// Scenes that fail featurisation are dropped from their batch (listed in `Loaded::skipped`); a
/// batch with none left is an [`MtrBatchError`] naming its scenes.
pub struct MtrSource {
    pub scenarios: Arc<Vec<Scenario>>,
    pub sample: Arc<SampleConfig>,
    pub loader: LoaderConfig,
    /// The teacher-student command visibility over training progress (None: the sample
    /// config's fixed `command_visible_prob`). Needs `sample.commands`.
    pub visibility: Option<CommandVisibility>,
}

impl MtrSource {
    pub fn new(scenarios: Vec<Scenario>, sample: SampleConfig, loader: LoaderConfig) -> Self {
        MtrSource {
            scenarios: Arc::new(scenarios),
            sample: Arc::new(sample),
            loader,
            visibility: None,
        }
    }

    /// Commands visible with the schedule's probability at each batch's progress.
    pub fn with_visibility(mut self, visibility: CommandVisibility) -> Self {
        self.visibility = Some(visibility);
        self
    }

    /// The sample config of the batch served at `ctx` (the visibility at its progress).
    pub fn sample_at(&self, ctx: &TrainContext) -> Arc<SampleConfig> {
        match &self.visibility {
            None => self.sample.clone(),
            Some(v) => {
                let mut s = (*self.sample).clone();
                s.command_visible_prob = v.at(ctx.progress);
                s.sdc_keeps_command = v.sdc_keeps_command;
                Arc::new(s)
            }
        }
    }
}

/// MTR's batches streamed from TFRecord shards (`train::stream`): each batch's decoded scenes
/// featurised as [`MtrSource`] does (the sample config, with the command visibility at the batch's
/// progress; the same per-batch RNG), for datasets that do not fit in memory.
pub fn mtr_stream(
    sample: SampleConfig,
    visibility: Option<CommandVisibility>,
    stream: super::stream::StreamConfig,
) -> Result<super::stream::StreamSource<MtrBatch, MtrBatchError>, crate::scenario::ScenarioError> {
    let seed = stream.seed;
    let template = MtrSource {
        scenarios: Arc::new(Vec::new()),
        sample: Arc::new(sample),
        loader: LoaderConfig::default(),
        visibility,
    };
    super::stream::StreamSource::new(
        stream,
        Arc::new(move |scenes: &[Scenario], ctx: &TrainContext, (epoch, b)| {
            let idx: Vec<usize> = (0..scenes.len()).collect();
            make_batch(scenes, &template.sample_at(ctx), &idx, seed, epoch, b)
        }),
    )
}

/// The batch `b` of `epoch` (scenario indices `idx`), with the same RNG as
/// `features::batch::mtr_loader`.
fn make_batch(
    scenarios: &[Scenario],
    sample: &SampleConfig,
    idx: &[usize],
    seed: u64,
    epoch: u64,
    b: usize,
) -> Result<Loaded<MtrBatch>, MtrBatchError> {
    let mut rng = batch_rng(seed, epoch, b);
    let mut samples = Vec::new();
    let mut skipped = Vec::new();
    for &i in idx {
        match build_sample(&scenarios[i], sample, &mut rng) {
            Ok(s) => samples.push(s),
            Err(e) => skipped.push(SkippedScene {
                scenario_id: scenarios[i].scenario_id.clone(),
                reason: e.to_string(),
            }),
        }
    }
    if samples.is_empty() {
        return Err(MtrBatchError {
            epoch,
            batch: b,
            failures: skipped,
        });
    }
    Ok(Loaded::new(collate(&samples), skipped))
}

impl BatchSource<MtrBatch> for MtrSource {
    type Error = MtrBatchError;

    fn num_batches(&self, epoch: u64) -> usize {
        epoch_batches(self.scenarios.len(), &self.loader, epoch).len()
    }

    fn batches(
        &self,
        ctx: &TrainContext,
        start: usize,
    ) -> Box<dyn Iterator<Item = Result<Loaded<MtrBatch>, MtrBatchError>> + '_> {
        let epoch = ctx.epoch;
        let all = epoch_batches(self.scenarios.len(), &self.loader, epoch);
        let rest: Arc<Vec<Vec<usize>>> = Arc::new(all.into_iter().skip(start).collect());
        let n = rest.len();
        // Batch i of this call is served at step `ctx.step + i` (its visibility's progress).
        let samples: Vec<Arc<SampleConfig>> = (0..n)
            .map(|i| self.sample_at(&ctx.ahead(i as u64)))
            .collect();
        let (sc, seed) = (self.scenarios.clone(), self.loader.seed);
        Box::new(PrefetchLoader::new(
            n,
            self.loader.workers,
            self.loader.prefetch,
            move |i| make_batch(&sc, &samples[i], &rest[i], seed, epoch, start + i),
        ))
    }
}

/// Parameter groups ([`TrainerConfig::lr_multipliers`](super::TrainerConfig)) that train the
/// rows of the trajectory regressors' output layers that emit metres (the positions `mu_x, mu_y`
/// and velocities `vx, vy` of every step; not `log_std`, `rho`), in the last Linear of every
/// decoder layer's `motion_reg_heads` and of the `dense_future_head`, at `factor` times the
/// learning rate. The components' head channels follow the 7 of each step in the decoder heads
/// (list order, `planning::set`), so the period there is 7 plus their count, and the dynamics
/// speed channel (m/s) takes the factor too; the dense head has no extra channels.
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
    let group = |prefix: String, row_period: usize, rows: &[usize]| super::trainer::LrGroup {
        prefix,
        factor,
        row_period,
        rows: rows.to_vec(),
    };
    let metres = [0, 1, 5, 6];
    let (mut period, mut rows) = (7, metres.to_vec());
    for c in &cfg.components.0 {
        if let ComponentConfig::Dynamics(_) = c {
            rows.push(period + dynamics::SPEED_CHANNEL);
        }
        period += c.head_channels();
    }
    let mut g: Vec<_> = (0..cfg.decoder.num_decoder_layers)
        .map(|l| {
            group(
                format!("motion_decoder.motion_reg_heads.{l}.6."),
                period,
                &rows,
            )
        })
        .collect();
    g.push(group(
        "motion_decoder.dense_future_head.6.".into(),
        7,
        &metres,
    ));
    g
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::synth::{generate_dataset, SynthConfig};
    use crate::scenario::ObjectType;

    /// With the dynamics component the decoder heads' rows repeat every 9 (7 + yaw, speed) and
    /// the speed row takes the factor; the dense head keeps period 7. The periods divide the
    /// built model's output layers (a period of 7 on a 9-wide head would scale the wrong rows).
    #[test]
    fn lr_groups_follow_the_components_head_channels() {
        use crate::models::mtr::{IntentionTable, Mtr, MtrConfig};
        use crate::planning::{ComponentsConfig, DynamicsConfig};
        use ptr_backend_cpu::CpuBackend;
        let mut cfg = MtrConfig::tiny();
        cfg.components =
            ComponentsConfig(vec![ComponentConfig::Dynamics(DynamicsConfig::default())]);
        let groups = mtr_output_lr_groups(&cfg, 20.0);
        let m: Mtr<CpuBackend<f32>> = cfg.init(IntentionTable::fan(16), &Default::default(), 0);
        let shapes = m.param_shapes();
        let t = cfg.decoder.num_future_frames;
        for g in &groups {
            let dense = g.prefix.contains("dense");
            let (period, rows) = if dense {
                (7, vec![0, 1, 5, 6])
            } else {
                (9, vec![0, 1, 5, 6, 8])
            };
            assert_eq!((g.row_period, &g.rows), (period, &rows), "{}", g.prefix);
            let (_, dims) = shapes
                .iter()
                .find(|(p, _)| p.starts_with(&g.prefix) && p.ends_with("weight"))
                .unwrap_or_else(|| panic!("no weight under {}", g.prefix));
            if !dense {
                assert_eq!(dims[0], t * period, "{}", g.prefix);
            }
        }
        assert_eq!(
            mtr_output_lr_groups(&MtrConfig::tiny(), 20.0)[0].row_period,
            7
        );
    }

    /// A scene whose tracks to predict are all of a type MTR does not predict cannot be
    /// featurised: it is dropped from its batch and named, the other scene is batched; a batch of
    /// only such scenes is an error naming the batch and the scene.
    #[test]
    fn unfeaturisable_scenes_are_dropped_and_named() {
        let mut scenes = generate_dataset(&SynthConfig::default(), 2, 40);
        for r in scenes[1].tracks_to_predict.clone() {
            scenes[1].tracks[r.track_index as usize].object_type = ObjectType::Other;
        }
        let bad = scenes[1].scenario_id.clone();
        let sample = SampleConfig::default();
        let b = make_batch(&scenes, &sample, &[0, 1], 0, 0, 0).unwrap();
        assert_eq!(b.batch.scenario_ids, vec![scenes[0].scenario_id.clone()]);
        assert_eq!(b.skipped.len(), 1, "{:?}", b.skipped);
        assert_eq!(b.skipped[0].scenario_id, bad);
        let e = make_batch(&scenes, &sample, &[1], 0, 3, 7).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("batch 7") && msg.contains("epoch 3") && msg.contains(&bad),
            "{msg}"
        );
    }
}
