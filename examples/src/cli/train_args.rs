//! The command-line flags the training examples share (`train_mtr`; a `train_ptr` flattens them and
//! adds its own): where the data and the run live, the recipe (`--recipe NAME|FILE`, see
//! `ptr_models::train::recipe`) and the flags that override its fields, the model config.

use std::error::Error;
use std::path::PathBuf;

use ptr_models::models::mtr::MtrConfig;
use ptr_models::planning::{CommandStrategy, CommandVisibility, CommandsConfig, ComponentConfig};
use ptr_models::train::data::{run_data, stream_run_data, DataError, RunData};
use ptr_models::train::stream::StreamConfig;
use ptr_models::train::{Recipe, RecipeError, Schedule};

#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// WOMD training shards (glob); default: a synthetic dataset.
    #[arg(long)]
    pub data: Option<String>,
    /// Held-out shards (glob); default: the last 10 % of --data, or synthetic held-out scenes.
    #[arg(long)]
    pub val: Option<String>,
    /// Stream --data instead of decoding it into memory (`train::stream`: seeded shard order and
    /// shuffle buffer, worker threads, bad records skipped and counted); without --val the last
    /// shard is held out.
    #[arg(long, requires = "data")]
    pub stream: bool,
    /// With --stream: raw records held for shuffling.
    #[arg(long, default_value_t = 256)]
    pub shuffle_buffer: usize,
    /// With --stream: batches per epoch (default: one pass over the shards, counted at start).
    #[arg(long)]
    pub steps_per_epoch: Option<usize>,
    /// With --stream: decoding and featurising threads.
    #[arg(long, default_value_t = 2)]
    pub data_workers: usize,
    /// Model config: full, official-small, small, tiny or a JSON file (default: the recipe's).
    #[arg(long)]
    pub config: Option<String>,
    /// Training recipe: quick, cpu, mtr or a JSON file of `Recipe` (default: cpu; quick with
    /// --quick).
    #[arg(long, conflicts_with = "quick")]
    pub recipe: Option<String>,
    /// Continue from a checkpoint directory (or a run's --out).
    #[arg(long)]
    pub resume: Option<PathBuf>,
    #[arg(long, default_value = "target/train_mtr")]
    pub out: PathBuf,
    /// The `quick` recipe (tiny, 480 steps, about two minutes), ending with one JSON line of
    /// average metrics.
    #[arg(long)]
    pub quick: bool,
    #[arg(long)]
    pub epochs: Option<u64>,
    /// Sum the classification loss over the center agents as MTR's code does (default: mean).
    #[arg(long)]
    pub official_cls_sum: bool,
    /// Weight of the classification loss (MTR: 1).
    #[arg(long)]
    pub cls_weight: Option<f64>,
    /// Stop after this many optimizer steps (besides the time budget).
    #[arg(long)]
    pub max_steps: Option<u64>,
    /// Training time budget in seconds.
    #[arg(long)]
    pub max_seconds: Option<f64>,
    /// Synthetic training / held-out scenes.
    #[arg(long)]
    pub train_scenes: Option<usize>,
    #[arg(long)]
    pub val_scenes: Option<usize>,
    #[arg(long)]
    pub batch_size: Option<usize>,
    #[arg(long)]
    pub lr: Option<f64>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Map polylines per center agent (MTR: 768; quick 48, cpu 64: a CPU step several times
    /// cheaper than 256).
    #[arg(long)]
    pub polylines: Option<usize>,
    /// Linear learning-rate warm-up steps.
    #[arg(long)]
    pub warmup: Option<u64>,
    /// Cosine learning-rate decay over this many steps instead of the recipe's schedule.
    #[arg(long)]
    pub cosine_steps: Option<u64>,
    /// Evaluate on (up to 40 of) the held-out scenes every this many epochs (0: never); the
    /// headline metrics go to the JSONL log and stderr.
    #[arg(long)]
    pub eval_every: Option<u64>,
    /// Log the training scalars every this many steps (recipe: 10).
    #[arg(long)]
    pub log_every: Option<u64>,
    /// Also checkpoint every this many steps (0: at epoch ends and at the stop only; recipes
    /// quick and cpu: 0, mtr and ptr: 500). Resume with `--resume <out>`.
    #[arg(long)]
    pub checkpoint_every: Option<u64>,
    /// Write a picture of one held-out prediction here (default: <out>/prediction.png).
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Learning-rate factor of the trajectory regressors' output layers (see
    /// `train::mtr::mtr_output_lr_groups`; quick and cpu: 20, mtr: none).
    #[arg(long)]
    pub out_lr: Option<f64>,
    /// Also print the held-out metrics of the model and constant velocity per behaviour
    /// (stationary / straight / turning, Waymo's trajectory classifier) and object type.
    #[arg(long)]
    pub breakdown: bool,
    /// Add the high-level command component with this strategy: preset, onehot or mlp (paper
    /// Table V). Commands are visible in training by the paper's schedule (90 % falling to 10 %
    /// over the last 1/7 of the steps); the evaluation reports `model` with every command
    /// unknown and `model_commands_given` with each predicted agent's own command.
    #[arg(long)]
    pub commands: Option<String>,
    /// With --commands, the training visibility of the commands: `paper` (90 % falling to 10 %
    /// over the last 1/7 of the steps) or `always` (every command visible: the upper bound of
    /// what the commands can tell the model).
    #[arg(long, default_value = "paper", requires = "commands")]
    pub command_schedule: String,
    /// With --commands: keep the per-type intention points for every agent instead of the
    /// command-specific sets (the "command-specific clustering" ablation).
    #[arg(long, requires = "commands")]
    pub no_command_points: bool,
    /// With --commands: the standard deviation of the command embedding's initial rows.
    #[arg(long, requires = "commands")]
    pub command_embed_std: Option<f64>,
}

impl TrainArgs {
    /// The recipe named by `--recipe` (or `--quick`), with the flags that set its fields applied.
    pub fn recipe(&self) -> Result<Recipe, RecipeError> {
        let name = match (&self.recipe, self.quick) {
            (Some(r), _) => r.as_str(),
            (None, true) => "quick",
            (None, false) => "cpu",
        };
        let mut r = Recipe::named_or_file(name)?;
        fn set<T: Copy>(field: &mut T, flag: Option<T>) {
            if let Some(v) = flag {
                *field = v;
            }
        }
        set(&mut r.epochs, self.epochs);
        set(&mut r.train_scenes, self.train_scenes);
        set(&mut r.val_scenes, self.val_scenes);
        set(&mut r.batch_size, self.batch_size);
        set(&mut r.lr, self.lr);
        set(&mut r.polylines, self.polylines);
        set(&mut r.warmup_steps, self.warmup);
        set(&mut r.eval_every, self.eval_every);
        set(&mut r.log_every, self.log_every);
        set(&mut r.checkpoint_every, self.checkpoint_every);
        r.max_steps = self.max_steps.or(r.max_steps);
        r.max_seconds = self.max_seconds.or(r.max_seconds);
        r.output_lr_factor = self.out_lr.or(r.output_lr_factor);
        if let Some(steps) = self.cosine_steps {
            let min_factor = match r.schedule {
                Schedule::StepDecay { min_factor, .. } | Schedule::Cosine { min_factor, .. } => {
                    min_factor
                }
            };
            r.schedule = Schedule::Cosine { steps, min_factor };
        }
        r.check()?;
        Ok(r)
    }

    /// The run's scenes: `--data` / `--val`, or the recipe's numbers of synthetic scenes under
    /// `--out` (seed `--seed`).
    pub fn run_data(&self, recipe: &Recipe) -> Result<RunData, DataError> {
        let (train, val) = (recipe.train_scenes, recipe.val_scenes);
        let (data, held_out) = (self.data.as_deref(), self.val.as_deref());
        match (self.stream, data) {
            (true, Some(d)) => stream_run_data(d, held_out, train),
            _ => run_data(data, held_out, &self.out, train, val, self.seed),
        }
    }

    /// The stream of a `--stream` run over `shards` (the recipe's batch size, `--seed`).
    pub fn stream_config(&self, recipe: &Recipe, shards: Vec<PathBuf>) -> StreamConfig {
        StreamConfig {
            shards,
            batch_size: recipe.batch_size,
            shuffle_buffer: self.shuffle_buffer,
            seed: self.seed,
            workers: self.data_workers,
            prefetch: 2,
            batches_per_epoch: self.steps_per_epoch,
        }
    }

    /// With `--commands`: the command component added to `cfg` (its strategy, command points and
    /// embedding initialisation from the flags). Returns the training visibility schedule of
    /// `--command-schedule` (`train_run::FeatureSets::for_model` applies it to models with a
    /// command component).
    pub fn apply_commands(&self, cfg: &mut MtrConfig) -> Result<CommandVisibility, Box<dyn Error>> {
        let schedule = match self.command_schedule.as_str() {
            "paper" => CommandVisibility::paper(),
            "always" => CommandVisibility::always(),
            s => return Err(format!("--command-schedule {s}: expected paper or always").into()),
        };
        let Some(name) = &self.commands else {
            return Ok(schedule);
        };
        let strategy = CommandStrategy::from_name(name)
            .ok_or_else(|| format!("--commands {name}: expected preset, onehot or mlp"))?;
        let c = CommandsConfig {
            command_intention_points: !self.no_command_points,
            embed_init_std: self
                .command_embed_std
                .unwrap_or_else(CommandsConfig::default_embed_init_std),
            ..CommandsConfig::with_strategy(strategy)
        };
        // A config that already has a command component (PTR) gets the flags' one instead.
        cfg.components
            .0
            .retain(|x| !matches!(x, ComponentConfig::Commands(_)));
        cfg.components.0.insert(0, ComponentConfig::Commands(c));
        Ok(schedule)
    }

    /// The model config of `--config` (else the recipe's) with the loss flags applied.
    pub fn model_config(&self, recipe: &Recipe) -> Result<MtrConfig, Box<dyn Error>> {
        let name = self.config.as_deref().unwrap_or(&recipe.model);
        let mut cfg = MtrConfig::named_or_file(name).map_err(|e| format!("--config: {e}"))?;
        if self.official_cls_sum {
            cfg.loss.official_cls_sum = true;
        }
        if let Some(w) = self.cls_weight {
            cfg.loss.cls = w;
        }
        Ok(cfg)
    }
}
