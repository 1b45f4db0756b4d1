//! One training run of an MTR-family model (MTR, or MTR with planning components such as PTR) as
//! the training examples run it: the feature configs its components read, the run's intention
//! points, the model, the trainer (fresh or resumed), periodic evaluation, and the evaluations a
//! trained model reports (prediction with every command Unknown, with commands given, planning).

use std::error::Error;
use std::path::Path;
use std::time::Instant;

use ptr_core::autodiff::AutodiffBackend;
use ptr_core::nn::Module;
use ptr_models::features::sample::SampleConfig;
use ptr_models::metrics::planning::PlanningReport;
use ptr_models::metrics::MotionMetricsReport;
use ptr_models::models::mtr::{Mtr, MtrConfig};
use ptr_models::planning::CommandVisibility;
use ptr_models::scenario::Scenario;
use ptr_models::train::intention::run_intention_table;
use ptr_models::train::mtr::mtr_stream;
use ptr_models::train::mtr_eval::MtrEvaluation;
use ptr_models::train::stream::StreamConfig;
use ptr_models::train::trainer::LrGroups;
use ptr_models::train::{evaluate_mtr, evaluate_planning, BoxError, MtrSource, Recipe, Trainer};

/// The training backend of the examples, chosen by cargo feature: the CPU backend by default,
/// wgpu with `--features wgpu` (autodiff on top of either).
#[cfg(not(feature = "wgpu"))]
pub type TrainBackend = ptr_backend_cpu::CpuAutodiff<f32>;
#[cfg(feature = "wgpu")]
pub type TrainBackend = ptr_core::autodiff::Autodiff<ptr_backend_wgpu::WgpuBackend>;

/// The feature configs of one model: what it trains on, what prediction evaluation gives it
/// (every command Unknown), what "commands given" gives it (each center agent's own command), and
/// the training visibility schedule of the commands (None: the model reads no commands).
#[derive(Clone, Debug)]
pub struct FeatureSets {
    pub train: SampleConfig,
    pub unknown: SampleConfig,
    pub given: SampleConfig,
    pub visibility: Option<CommandVisibility>,
}

impl FeatureSets {
    /// The sets for `cfg`'s components on top of `base`; `schedule` applies when `cfg` has a
    /// command component.
    pub fn for_model(cfg: &MtrConfig, base: &SampleConfig, schedule: CommandVisibility) -> Self {
        let base = base.for_components(&cfg.components);
        if cfg.components.commands().is_none() {
            return FeatureSets {
                train: base.clone(),
                unknown: base.clone(),
                given: base,
                visibility: None,
            };
        }
        let given = base.with_command_visibility(1.0, true);
        FeatureSets {
            train: given.clone(),
            unknown: base.with_command_visibility(0.0, false),
            given,
            visibility: Some(schedule),
        }
    }
}

/// A trained model and what its run reports.
pub struct TrainedRun<B: AutodiffBackend> {
    pub model: Mtr<B>,
    pub skipped_train_scenes: u64,
    /// Optimizer steps the model has taken (over every session of the run).
    pub steps: u64,
    /// Seconds this session trained (a resumed run counts only its own part).
    pub train_seconds: f64,
    pub summary: String,
}

/// One training run: the model config, the recipe and seed, the feature sets, where the run lives
/// (checkpoints, `train.jsonl`, the run's intention points) and where to resume from.
pub struct TrainJob<'a> {
    pub cfg: &'a MtrConfig,
    pub recipe: &'a Recipe,
    pub seed: u64,
    pub feats: &'a FeatureSets,
    pub out: &'a Path,
    pub resume: Option<&'a Path>,
    /// The trainer's own progress bar / lines (off when a caller shows its own progress).
    pub progress: bool,
    /// Stream the training shards instead of the in-memory scenes (`--stream`); the scenes given
    /// to [`train_model`] then only fit the intention points.
    pub stream: Option<StreamConfig>,
}

/// Trains `job.cfg` on `train` under `job.out`, resuming from `job.resume` when given; evaluates
/// on up to `recipe.eval_scenes` of `val` every `recipe.eval_every` epochs with every command
/// Unknown.
pub fn train_model<B: AutodiffBackend>(
    job: &TrainJob<'_>,
    train: &[Scenario],
    val: &[Scenario],
) -> Result<TrainedRun<B>, Box<dyn Error>> {
    let (cfg, recipe, seed, feats, out, resume) = (
        job.cfg, job.recipe, job.seed, job.feats, job.out, job.resume,
    );
    std::fs::create_dir_all(out)?;
    let k = cfg.decoder.num_intention_points;
    let ip = out.join("intention_points.json");
    let table = run_intention_table(&ip, resume.is_some(), train, &feats.train, k, seed)?;
    let device = Default::default();
    let model: Mtr<B> = cfg.try_init(table, &device, seed)?;
    let (name, params, r) = (&cfg.name, model.num_params(), &recipe.name);
    eprintln!("`{name}`: {params} parameters, recipe `{r}`");
    let mut tcfg = recipe.trainer_config(seed, Some(out.to_path_buf()), recipe.mtr_lr_groups(cfg));
    tcfg.progress = job.progress;
    if !tcfg.lr_multipliers.is_empty() {
        let g = LrGroups::<B>::snapshot(&tcfg.lr_multipliers, &model);
        eprintln!("lr groups: {:?}", g.paths());
    }
    let mut trainer = match resume {
        Some(dir) => Trainer::resume(model, tcfg, dir, &device)?,
        None => Trainer::new(model, tcfg)?,
    };
    let (t0, scenes0) = (Instant::now(), trainer.state.scenes_seen);
    let eval_set: Vec<_> = val.iter().take(recipe.eval_scenes).cloned().collect();
    let mut eval = |m: &Mtr<B>, _| -> Result<_, BoxError> {
        Ok(evaluate_mtr(m, &eval_set, &feats.unknown, 8)?.logged_metrics())
    };
    match &job.stream {
        Some(sc) => {
            let source = mtr_stream(feats.train.clone(), feats.visibility.clone(), sc.clone())?;
            let (n, shards) = (source.records(), sc.shards.len());
            eprintln!("streaming {n} records of {shards} shards");
            trainer.fit(&source, &mut eval)?;
            eprintln!("stream: {} bad records skipped", source.bad_records());
        }
        None => {
            let mut source = MtrSource::new(
                train.to_vec(),
                feats.train.clone(),
                recipe.loader_config(seed),
            );
            source.visibility = feats.visibility.clone();
            trainer.fit(&source, &mut eval)?;
        }
    }
    let scenes = trainer.state.scenes_seen - scenes0;
    let train_seconds = t0.elapsed().as_secs_f64();
    let summary = trainer.summary(scenes, train_seconds);
    Ok(TrainedRun {
        skipped_train_scenes: trainer.state.skipped_scenes,
        steps: trainer.state.step,
        train_seconds,
        model: trainer.model,
        summary,
    })
}

/// What a trained model reports on held-out scenes.
pub struct ModelReport {
    /// Every command Unknown (the prediction benchmark); its scored / skipped scenes.
    pub prediction: MtrEvaluation,
    /// Each predicted agent's own command given.
    pub prediction_commands_given: MotionMetricsReport,
    pub planning: PlanningReport,
    /// Planning views that could not be scored.
    pub planning_skipped: usize,
}

/// Evaluates `model` on `val` (prediction, prediction with commands given, planning).
pub fn evaluate_model<B: AutodiffBackend>(
    model: &Mtr<B>,
    val: &[Scenario],
    feats: &FeatureSets,
) -> Result<ModelReport, Box<dyn Error>> {
    let prediction = evaluate_mtr(model, val, &feats.unknown, 8)?;
    let given = evaluate_mtr(model, val, &feats.given, 8)?.report;
    let planning = evaluate_planning(model, val, &feats.given, 8)?;
    Ok(ModelReport {
        prediction,
        prediction_commands_given: given,
        planning: planning.report,
        planning_skipped: planning.skipped.len(),
    })
}
