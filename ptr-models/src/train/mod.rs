//! Training (DESIGN.md section 8): one generic trainer ([`Trainer`], over any [`TrainModel`] on
//! any autodiff backend and any [`BatchSource`]) with AdamW, MTR's step decay, global-norm
//! clipping, progress lines, a JSONL log of every scalar, periodic evaluation, atomic checkpoints
//! with exact resume, seeded determinism and a clear stop on a non-finite loss; and the MTR glue
//! (`mtr`: the model's training step, the shuffled prefetching loader, WOMD-metric evaluation).

pub mod checkpoint;
pub mod log;
pub mod mtr;
pub mod trainer;

pub use checkpoint::{latest_checkpoint, CheckpointError, TrainerState};
pub use log::JsonlLog;
pub use mtr::{evaluate_mtr, mtr_submission, predict_mtr, MtrEvaluation, MtrSource, SkippedScene};
pub use trainer::{
    BatchSource, LrGroup, StepOutcome, TrainError, TrainModel, Trainer, TrainerConfig,
};
