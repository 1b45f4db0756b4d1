//! The generic trainer (DESIGN.md section 8; MTR's `OPTIMIZATION`, `reference/mtr.md` 5.1):
//! AdamW (lr 1e-4, weight decay 0.01), step decay by epoch (0.5 at epochs 22, 24, 26, 28, floor
//! 0.01), global-norm clipping (1000), a progress bar on stderr (or a progress line every
//! `log_every` steps when stderr is not a terminal; `progress.rs`) with the loss, learning rate and
//! scenes/s, a JSONL log of every scalar, evaluation every `eval_every` epochs, atomic checkpoints
//! and exact resume. Each step's [`TrainContext`] (epoch, step, progress over the run, step seed)
//! reaches the model's loss and the data source. Scenes a source drops from a batch are counted
//! (`skipped_scenes` in the log and the trainer state, which a checkpoint keeps).
//!
//! Determinism: the batch order of an epoch comes from `(seed, epoch)` (the loader), and before
//! each step every dropout RNG of the model is re-seeded from `(seed, step)`, so nothing random
//! depends on history that a checkpoint would not hold. A run resumed from the checkpoint at step
//! `s` therefore produces the same losses as the uninterrupted run from step `s` on (tested).
//!
//! A non-finite loss or gradient norm stops training with [`TrainError::NonFinite`], naming the
//! epoch, the batch and its contents; nothing is written for that step, so the last checkpoint on
//! disk is the last good state.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use ptr_core::nn::AutodiffModule;
use ptr_core::optim::StepDecay;
use ptr_core::prelude::*;
use serde::{Deserialize, Serialize};

use super::checkpoint::{
    latest_checkpoint, load_checkpoint, save_checkpoint, CheckpointError, TrainerState,
};
use super::context::TrainContext;
use super::log::JsonlLog;
use super::progress::{Progress, StepReport};
use super::source::BatchSource;

/// A model the trainer can train on backend `B` with batches of type `Batch`.
pub trait TrainModel<B: AutodiffBackend>: AutodiffModule<B> + Clone {
    type Batch: Send + 'static;
    /// The training loss of a batch (tracked) and the scalars to log; `ctx` says where training
    /// stands (for loss weights scheduled over progress).
    fn train_loss(
        &self,
        batch: &Self::Batch,
        ctx: &TrainContext,
    ) -> (Tensor<B, 1>, BTreeMap<String, f64>);
    /// Re-seeds every RNG the forward pass uses (dropout).
    fn reseed(&mut self, seed: u64);
    /// Scenes in a batch (throughput).
    fn num_scenes(batch: &Self::Batch) -> usize;
    /// A short description of a batch for error messages (e.g. its scenario ids).
    fn describe(batch: &Self::Batch) -> String;
    /// The model config as JSON (saved in checkpoints).
    fn config_json(&self) -> String;
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainerConfig {
    pub epochs: u64,
    pub lr: f64,
    pub weight_decay: f64,
    /// Step decay: `lr * max(gamma^(milestones passed), min_factor)` by epoch.
    pub lr_milestones: Vec<f64>,
    pub lr_gamma: f64,
    pub lr_min_factor: f64,
    pub grad_clip: f64,
    /// Linear learning-rate warm-up over the first this many steps (0: none, as MTR).
    pub warmup_steps: u64,
    /// Cosine decay from `lr` to `lr * lr_min_factor` over this many steps (counted from step 0,
    /// warm-up included), replacing the step decay by epoch (None: MTR's step decay). For short
    /// CPU runs, where an epoch-based schedule never fires.
    pub cosine_steps: Option<u64>,
    pub seed: u64,
    /// Progress line and JSONL record every this many steps.
    pub log_every: u64,
    /// Evaluate after every this many epochs (0: never).
    pub eval_every: u64,
    /// Checkpoint every this many steps besides every epoch end (0: only at epoch ends).
    pub checkpoint_every: u64,
    pub max_steps: Option<u64>,
    pub max_seconds: Option<f64>,
    /// Checkpoints under `out_dir/checkpoints`, log at `out_dir/train.jsonl` (None: neither).
    pub out_dir: Option<PathBuf>,
    /// Print progress lines.
    pub progress: bool,
    /// Parameter groups: a parameter whose path starts with a group's prefix (the first match)
    /// trains at `factor` times the learning rate (PyTorch's per-group `lr`; none: every
    /// parameter at `lr`, as MTR). See [`LrGroups`].
    pub lr_multipliers: Vec<LrGroup>,
}

impl Default for TrainerConfig {
    /// MTR's optimisation settings.
    fn default() -> Self {
        let s = StepDecay::mtr(1e-4);
        TrainerConfig {
            epochs: 30,
            lr: s.base_lr,
            weight_decay: 0.01,
            lr_milestones: s.milestones,
            lr_gamma: s.gamma,
            lr_min_factor: s.min_factor,
            grad_clip: 1000.0,
            warmup_steps: 0,
            cosine_steps: None,
            seed: 0,
            log_every: 10,
            eval_every: 0,
            checkpoint_every: 0,
            max_steps: None,
            max_seconds: None,
            out_dir: None,
            progress: true,
            lr_multipliers: Vec::new(),
        }
    }
}

impl TrainerConfig {
    pub fn lr_at(&self, epoch: u64) -> f64 {
        StepDecay {
            base_lr: self.lr,
            milestones: self.lr_milestones.clone(),
            gamma: self.lr_gamma,
            min_factor: self.lr_min_factor,
        }
        .lr(epoch as f64)
    }

    /// The learning rate of step `step` (0-based) in `epoch`: the cosine schedule when set, else
    /// the step decay by epoch, times the linear warm-up factor.
    pub fn lr_at_step(&self, epoch: u64, step: u64) -> f64 {
        let base = match self.cosine_steps {
            Some(n) if n > 0 => {
                let f = (step as f64 / n as f64).min(1.0);
                let lo = self.lr_min_factor;
                self.lr * (lo + (1.0 - lo) * 0.5 * (1.0 + (std::f64::consts::PI * f).cos()))
            }
            _ => self.lr_at(epoch),
        };
        if step < self.warmup_steps {
            base * (step + 1) as f64 / self.warmup_steps as f64
        } else {
            base
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("non-finite {what} ({value}) at epoch {epoch}, batch {batch} (step {step}): {batch_desc}; the last good checkpoint is kept")]
    NonFinite {
        what: &'static str,
        value: f64,
        epoch: u64,
        batch: usize,
        step: u64,
        batch_desc: String,
    },
    /// The data source could not make a batch (its error names the scenes).
    #[error("epoch {epoch}, batch {batch}: {source}")]
    Data {
        epoch: u64,
        batch: usize,
        source: BoxError,
    },
    /// The source served no batch of an epoch it said has some (e.g. every shard unreadable).
    #[error("epoch {epoch}: the data source served no batch")]
    NoBatches { epoch: u64 },
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("evaluation after epoch {epoch}: {source}")]
    Eval { epoch: u64, source: BoxError },
    #[error("log {path}: {source}")]
    Log {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Why `fit` returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepOutcome {
    /// All epochs done.
    Finished,
    /// `max_steps` or `max_seconds` reached.
    Limit,
}

/// Seed of step `step`'s RNGs.
pub fn step_seed(seed: u64, step: u64) -> u64 {
    let mut z = seed ^ step.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One parameter group of [`TrainerConfig::lr_multipliers`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LrGroup {
    /// Parameters whose path starts with this (the first matching group applies).
    pub prefix: String,
    pub factor: f64,
    /// Only the output rows `r` (weight rows, bias entries) with `r % row_period` in `rows` get
    /// the factor; 0: every element.
    #[serde(default)]
    pub row_period: usize,
    #[serde(default)]
    pub rows: Vec<usize>,
}

impl LrGroup {
    pub fn new(prefix: impl Into<String>, factor: f64) -> Self {
        LrGroup {
            prefix: prefix.into(),
            factor,
            row_period: 0,
            rows: Vec::new(),
        }
    }

    /// Per-element factors of a parameter of `dims` (`[out]` bias or `[out, in]` weight).
    fn factors(&self, dims: &[usize]) -> Option<Vec<f32>> {
        if self.row_period == 0 {
            return None;
        }
        let out = dims.first().copied().unwrap_or(1);
        let inner: usize = dims.iter().skip(1).product();
        let mut v = Vec::with_capacity(out * inner);
        for r in 0..out {
            let f = if self.rows.contains(&(r % self.row_period)) {
                self.factor as f32
            } else {
                1.0
            };
            v.extend(std::iter::repeat_n(f, inner));
        }
        Some(v)
    }
}

/// Per-group learning rates on top of [`AdamW`]: AdamW's update of a parameter is proportional
/// to `lr` (Adam's normalised step and the decoupled weight decay alike), so training a group at
/// `factor * lr` is `w_old + factor * (w_adamw - w_old)`. The values before the step are kept
/// for the matching parameters only (small output layers in practice).
pub struct LrGroups<B: AutodiffBackend> {
    old: Vec<Saved<B>>,
}

struct Saved<B: AutodiffBackend> {
    path: String,
    factor: f64,
    /// Per-element factors (row-selective groups).
    factors: Option<Tensor<B::Inner, 1>>,
    value: Tensor<B::Inner, 1>,
}

struct Snapshot<'a, B: AutodiffBackend> {
    groups: &'a [LrGroup],
    old: Vec<Saved<B>>,
}

impl<B: AutodiffBackend> ParamVisitor<B> for Snapshot<'_, B> {
    fn param<const D: usize>(&mut self, path: &str, p: &Param<B, D>) {
        let Some(g) = self
            .groups
            .iter()
            .find(|g| path.starts_with(g.prefix.as_str()))
            .filter(|g| g.factor != 1.0)
        else {
            return;
        };
        let n = p.val().numel();
        let value = p.val().inner().reshape([n]);
        let factors = g
            .factors(&p.dims())
            .map(|f| Tensor::from_vec(f, [n], &value.device()));
        self.old.push(Saved {
            path: path.to_string(),
            factor: g.factor,
            factors,
            value,
        });
    }
}

struct Apply<'a, B: AutodiffBackend> {
    old: &'a [Saved<B>],
    next: usize,
}

impl<B: AutodiffBackend> ParamVisitorMut<B> for Apply<'_, B> {
    fn param<const D: usize>(&mut self, path: &str, p: &mut Param<B, D>) {
        let Some(s) = self.old.get(self.next) else {
            return;
        };
        if s.path != path {
            return;
        }
        self.next += 1;
        let dims = p.dims();
        let n = p.val().numel();
        let delta = p.val().inner().reshape([n]).sub(&s.value);
        let delta = match &s.factors {
            Some(f) => delta.mul(f),
            None => delta.mul_scalar(s.factor),
        };
        let w = s.value.add(&delta);
        p.set(Tensor::from_inner(w.reshape(dims)).require_grad());
    }
}

impl<B: AutodiffBackend> LrGroups<B> {
    /// The values of `model`'s parameters in a group with a factor other than 1.
    pub fn snapshot<M: Module<B>>(groups: &[LrGroup], model: &M) -> Self {
        let mut v = Snapshot {
            groups,
            old: Vec::new(),
        };
        if !groups.is_empty() {
            model.visit("", &mut v);
        }
        LrGroups { old: v.old }
    }

    /// The paths of the parameters in a group (factor other than 1).
    pub fn paths(&self) -> Vec<&str> {
        self.old.iter().map(|o| o.path.as_str()).collect()
    }

    /// After the optimiser step: scales each group's update by its factor.
    pub fn apply<M: Module<B>>(&self, model: &mut M) {
        if self.old.is_empty() {
            return;
        }
        let mut v = Apply {
            old: &self.old,
            next: 0,
        };
        model.visit_mut("", &mut v);
        assert_eq!(
            v.next,
            self.old.len(),
            "LrGroups::apply: the model's parameters changed since the snapshot"
        );
    }
}

/// The error of a data source or an evaluation callback, kept whole (`source()` reaches it).
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// Evaluation callback: the model and the epoch just finished; returns metrics to log.
pub type EvalFn<'a, M> = dyn FnMut(&M, u64) -> Result<BTreeMap<String, f64>, BoxError> + 'a;

/// Skipped scenes named one by one on the progress display per session; later ones are only
/// counted (in the log and `TrainerState::skipped_scenes`), so a bad scene seen every epoch does
/// not flood the output.
const SKIPPED_SHOWN: usize = 10;

pub struct Trainer<B: AutodiffBackend, M: TrainModel<B>> {
    pub model: M,
    pub optim: AdamW<B>,
    pub state: TrainerState,
    pub config: TrainerConfig,
    /// `(step, loss)` of every step of this session.
    pub losses: Vec<(u64, f64)>,
    /// The last evaluation's metrics.
    pub last_eval: BTreeMap<String, f64>,
    log: Option<JsonlLog>,
}

/// Whether a log record was written by the run up to the checkpoint `state`: every record of an
/// earlier step, the training record of its own step, and the evaluation of its own step when
/// the checkpoint counts that evaluation as done.
fn logged_before(r: &serde_json::Map<String, serde_json::Value>, state: &TrainerState) -> bool {
    let int = |k: &str| r.get(k).and_then(|v| v.as_u64());
    match (int("step"), r.get("kind").and_then(|v| v.as_str())) {
        (Some(s), _) if s < state.step => true,
        (Some(s), Some("train")) => s == state.step,
        (Some(s), Some("eval")) => {
            s == state.step && int("epoch").is_some_and(|e| state.evaluated_epochs.contains(&e))
        }
        _ => false,
    }
}

impl<B: AutodiffBackend, M: TrainModel<B>> Trainer<B, M> {
    pub fn new(model: M, config: TrainerConfig) -> Result<Self, TrainError> {
        let optim = AdamW::new(AdamWConfig {
            weight_decay: config.weight_decay,
            ..AdamWConfig::default()
        });
        let state = TrainerState::new(config.seed);
        Self::assemble(model.require_grad(), optim, state, config)
    }

    /// Continues from the newest checkpoint under `dir` (or the checkpoint `dir`): `model` must be
    /// built from the same config; its weights, the optimiser and the trainer state are replaced.
    pub fn resume(
        mut model: M,
        config: TrainerConfig,
        dir: &std::path::Path,
        device: &B::Device,
    ) -> Result<Self, TrainError> {
        let ckpt = latest_checkpoint(dir)?;
        let (optim, state) = load_checkpoint(&ckpt, &mut model, device)?;
        if let Some(d) = &config.out_dir {
            let p = d.join("train.jsonl");
            JsonlLog::retain(&p, |r| logged_before(r, &state))
                .map_err(|source| TrainError::Log { path: p, source })?;
        }
        Self::assemble(model.require_grad(), optim, state, config)
    }

    fn assemble(
        model: M,
        optim: AdamW<B>,
        state: TrainerState,
        config: TrainerConfig,
    ) -> Result<Self, TrainError> {
        let log = match &config.out_dir {
            Some(d) => {
                let p = d.join("train.jsonl");
                Some(JsonlLog::open(&p).map_err(|source| TrainError::Log { path: p, source })?)
            }
            None => None,
        };
        Ok(Trainer {
            model,
            optim,
            state,
            config,
            losses: Vec::new(),
            last_eval: BTreeMap::new(),
            log,
        })
    }

    fn write_log(&mut self, kind: &str, scalars: &BTreeMap<String, f64>) -> Result<(), TrainError> {
        let ints = [
            ("step", self.state.step),
            ("epoch", self.state.epoch),
            ("batch", self.state.batch_in_epoch as u64),
        ];
        if let Some(l) = &mut self.log {
            l.write(kind, &ints, scalars)
                .map_err(|source| TrainError::Log {
                    path: l.path().to_path_buf(),
                    source,
                })?;
        }
        Ok(())
    }

    /// One line on this session's training: steps, `scenes` in `seconds`, throughput, first and
    /// last loss.
    pub fn summary(&self, scenes: u64, seconds: f64) -> String {
        let loss = |l: Option<&(u64, f64)>| l.map(|l| l.1).unwrap_or(f64::NAN);
        format!(
            "trained {} steps ({scenes} scenes) in {seconds:.1} s: {:.2} scenes/s; first loss {:.3}, last loss {:.3}",
            self.losses.len(),
            scenes as f64 / seconds.max(1e-9),
            loss(self.losses.first()),
            loss(self.losses.last()),
        )
    }

    /// Writes a checkpoint now (no-op without `out_dir`).
    pub fn checkpoint(&self) -> Result<Option<PathBuf>, TrainError> {
        match &self.config.out_dir {
            Some(d) => Ok(Some(save_checkpoint(
                &d.join("checkpoints"),
                &self.model,
                &self.optim,
                &self.state,
                &self.model.config_json(),
            )?)),
            None => Ok(None),
        }
    }

    /// Steps this run takes when known: the smaller of `max_steps` and `epochs` times the batches
    /// per epoch (the first epoch's count: a source's epochs differ at most by a dropped last batch).
    pub fn total_steps<S: BatchSource<M::Batch>>(&self, data: &S) -> Option<u64> {
        let by_epochs = self.config.epochs.checked_mul(data.num_batches(0) as u64);
        match (self.config.max_steps, by_epochs) {
            (Some(m), Some(e)) => Some(m.min(e)),
            (m, e) => m.or(e),
        }
    }

    /// Trains until all epochs are done or a limit is hit.
    pub fn fit<S: BatchSource<M::Batch>>(
        &mut self,
        data: &S,
        eval: &mut EvalFn<'_, M>,
    ) -> Result<StepOutcome, TrainError> {
        let total = self.total_steps(data);
        let progress = Progress::new(self.config.progress, total, self.state.step);
        let outcome = self.run(data, eval, total, &progress);
        progress.finish();
        outcome
    }

    fn run<S: BatchSource<M::Batch>>(
        &mut self,
        data: &S,
        eval: &mut EvalFn<'_, M>,
        total: Option<u64>,
        progress: &Progress,
    ) -> Result<StepOutcome, TrainError> {
        let start = Instant::now();
        let mut window = (Instant::now(), 0usize, 0u64);
        let mut stop = false;
        let mut shown = 0usize;
        while self.state.epoch < self.config.epochs {
            // A run resumed at (or past) its step limit trains no further step.
            if self.config.max_steps.is_some_and(|m| self.state.step >= m) {
                return Ok(StepOutcome::Limit);
            }
            let epoch = self.state.epoch;
            let nb = data.num_batches(epoch);
            let first = self.state.batch_in_epoch;
            let first_ctx = TrainContext::new(self.state.seed, epoch, self.state.step, total);
            let mut next = first;
            let mut served = 0u64;
            for item in data.batches(&first_ctx, first) {
                let bi = next;
                let loaded = item.map_err(|e| TrainError::Data {
                    epoch,
                    batch: bi,
                    source: Box::new(e),
                })?;
                next += loaded.span.max(1);
                let batch = loaded.batch;
                for s in &loaded.skipped {
                    if shown < SKIPPED_SHOWN {
                        progress.line(&format!(
                            "epoch {epoch}, batch {bi}: scene skipped (could not be featurised) {s}"
                        ));
                    }
                    shown += 1;
                }
                if shown > SKIPPED_SHOWN && shown - loaded.skipped.len() <= SKIPPED_SHOWN {
                    progress.line("further skipped scenes are only counted (skipped_scenes)");
                }
                let ctx = TrainContext::new(self.state.seed, epoch, self.state.step, total);
                self.model.reseed(ctx.seed);
                let (loss, mut scalars) = self.model.train_loss(&batch, &ctx);
                let value = loss.scalar_f64();
                let non_finite = |what, value| TrainError::NonFinite {
                    what,
                    value,
                    epoch,
                    batch: bi,
                    step: self.state.step,
                    batch_desc: M::describe(&batch),
                };
                if !value.is_finite() {
                    return Err(non_finite("loss", value));
                }
                let mut grads = loss.backward();
                let norm = clip_grad_norm(&self.model, &mut grads, self.config.grad_clip);
                if !norm.is_finite() {
                    return Err(non_finite("gradient norm", norm));
                }
                let lr = self.config.lr_at_step(epoch, self.state.step);
                let groups = LrGroups::snapshot(&self.config.lr_multipliers, &self.model);
                self.optim.step(lr, &mut self.model, &grads);
                groups.apply(&mut self.model);
                drop(grads);
                let scenes = M::num_scenes(&batch);
                self.state.step += 1;
                self.state.batch_in_epoch = next;
                served += 1;
                self.state.scenes_seen += scenes as u64;
                self.state.skipped_scenes += loaded.skipped.len() as u64;
                self.losses.push((self.state.step, value));
                progress.tick(self.state.step);
                window.1 += scenes;
                window.2 += 1;
                let every = self.config.log_every.max(1);
                if self.state.step.is_multiple_of(every) || next >= nb {
                    let dt = window.0.elapsed().as_secs_f64().max(1e-9);
                    let sps = window.1 as f64 / dt;
                    scalars.insert("lr".into(), lr);
                    scalars.insert("grad_norm".into(), norm);
                    scalars.insert("scenes_per_s".into(), sps);
                    scalars.insert("seconds_per_step".into(), dt / window.2.max(1) as f64);
                    scalars.insert("skipped_scenes".into(), self.state.skipped_scenes as f64);
                    self.write_log("train", &scalars)?;
                    progress.report(&StepReport {
                        epoch,
                        batch: bi + 1,
                        num_batches: nb,
                        step: self.state.step,
                        loss: value,
                        lr,
                        grad_norm: norm,
                        scenes_per_s: sps,
                    });
                    window = (Instant::now(), 0, 0);
                }
                if self.config.checkpoint_every > 0
                    && self.state.step.is_multiple_of(self.config.checkpoint_every)
                {
                    self.checkpoint()?;
                }
                let hit_steps = self.config.max_steps.is_some_and(|m| self.state.step >= m);
                let hit_time = self
                    .config
                    .max_seconds
                    .is_some_and(|s| start.elapsed().as_secs_f64() >= s);
                if hit_steps || hit_time {
                    stop = true;
                    break;
                }
            }
            // A source that ran out before `nb` batches (a stream whose shards lost records to
            // corruption) ends its epoch there; one that served nothing at all would loop.
            if !stop && served == 0 && self.state.batch_in_epoch < nb {
                return Err(TrainError::NoBatches { epoch });
            }
            if self.state.batch_in_epoch >= nb || !stop {
                self.state.epoch += 1;
                self.state.batch_in_epoch = 0;
                let e = self.state.epoch;
                if self.config.eval_every > 0
                    && (e.is_multiple_of(self.config.eval_every) || e == self.config.epochs)
                {
                    self.last_eval = eval(&self.model, e)
                        .map_err(|source| TrainError::Eval { epoch: e, source })?;
                    self.state.evaluated_epochs.push(e);
                    let m = self.last_eval.clone();
                    self.write_log("eval", &m)?;
                    progress.line(&format!(
                        "eval after epoch {e}: {}",
                        serde_json::to_string(&m).unwrap_or_default()
                    ));
                }
                self.checkpoint()?;
            } else if stop {
                self.checkpoint()?;
            }
            if stop {
                return Ok(StepOutcome::Limit);
            }
        }
        Ok(StepOutcome::Finished)
    }
}
