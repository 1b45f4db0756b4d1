//! Optimisation: AdamW (PyTorch semantics, state save/load by parameter path), learning-rate
//! schedules and global-norm gradient clipping (DESIGN.md sections 3 and 8).

pub mod adamw;
pub mod clip;
pub mod schedule;

pub use adamw::{AdamState, AdamW, AdamWConfig, AdamWHyper};
pub use clip::clip_grad_norm;
pub use schedule::{ConstantLr, LambdaLr, LrSchedule, StepDecay};
