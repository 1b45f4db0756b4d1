//! Training (DESIGN.md section 8): one generic trainer ([`Trainer`], over any [`TrainModel`] on
//! any autodiff backend and any [`BatchSource`]) with AdamW, MTR's step decay or a cosine
//! schedule, global-norm clipping, a progress bar, a JSONL log of every scalar (and its PNG plot),
//! periodic evaluation, atomic checkpoints with exact resume, seeded determinism, a clear stop on
//! a non-finite loss and counted skipped scenes; the [`TrainContext`] every loss term and the data
//! source see; named training recipes; and what a training example needs besides:
//!
//! - `context`, `source`, `trainer`, `progress`, `log`, `checkpoint`, `plot`: the generic trainer;
//! - `recipe`: named or file recipes (lr, warm-up, schedule, lr groups, batch, budgets);
//! - `data`: the run's scenes (shards or a cached synthetic world) and the held-out split;
//! - `stream`: batches streamed from TFRecord shards (shuffle buffer, worker threads, bad records
//!   skipped and counted) for datasets that do not fit in memory;
//! - `intention`: the run's intention points, fitted, saved and loaded;
//! - `mtr`, `mtr_eval`, `mtr_diagnostics`: MTR's training step and loader, prediction and WOMD
//!   evaluation, and the picture and probe of a trained model;
//! - `planning_eval`, `command_plans`: open-loop planning evaluation and the plans under each command;
//! - `gameformer`: GameFormer's (and PTR-GameFormer's) batches, training step and planning
//!   evaluation under the same protocol;
//! - `ablation`: the paper's ablation tables (rows, statistics over seeds, chart).

pub mod ablation;
pub mod checkpoint;
pub mod command_plans;
pub mod context;
pub mod data;
pub mod device;
pub mod gameformer;
pub mod intention;
pub mod log;
pub mod mtr;
pub mod mtr_diagnostics;
pub mod mtr_eval;
pub mod mtr_eval_stream;
mod pixel_font;
pub mod planning_eval;
pub mod plot;
mod progress;
pub mod recipe;
pub mod source;
pub mod stream;
pub mod trainer;

pub use checkpoint::{latest_checkpoint, CheckpointError, TrainerState};
pub use context::TrainContext;
pub use log::JsonlLog;
pub use mtr::{
    evaluate_mtr, mtr_submission, predict_mtr, MtrBatchError, MtrEvalError, MtrEvaluation,
    MtrSource,
};
pub use planning_eval::{evaluate_planning, PlanningEvaluation};
pub use plot::plot_log;
pub use recipe::{Recipe, RecipeError, Schedule};
pub use source::{BatchSource, Loaded, SkippedScene};
pub use trainer::{BoxError, LrGroup, StepOutcome, TrainError, TrainModel, Trainer, TrainerConfig};
