//! Learning-rate schedules: step decay (MTR's `lambdaLR`, `reference/mtr.md` section 5.1) and a
//! general lambda schedule, both queried by epoch (fractional epochs allowed, so a trainer can step
//! per iteration).

use serde::{Deserialize, Serialize};

/// A learning rate as a function of training progress.
pub trait LrSchedule {
    fn lr(&self, epoch: f64) -> f64;
}

/// `base * max(gamma^(number of milestones <= epoch), min_factor)`. MTR: base 1e-4, milestones
/// 22, 24, 26, 28, gamma 0.5, min factor 0.01 (its `LR_CLIP / LR`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepDecay {
    pub base_lr: f64,
    pub milestones: Vec<f64>,
    pub gamma: f64,
    #[serde(default)]
    pub min_factor: f64,
}

impl StepDecay {
    /// MTR's schedule for a base learning rate.
    pub fn mtr(base_lr: f64) -> Self {
        StepDecay {
            base_lr,
            milestones: vec![22.0, 24.0, 26.0, 28.0],
            gamma: 0.5,
            min_factor: 0.01,
        }
    }
}

impl LrSchedule for StepDecay {
    fn lr(&self, epoch: f64) -> f64 {
        let k = self.milestones.iter().filter(|&&m| epoch >= m).count();
        self.base_lr * self.gamma.powi(k as i32).max(self.min_factor)
    }
}

/// `base * f(epoch)` (PyTorch's `LambdaLR`).
pub struct LambdaLr<F: Fn(f64) -> f64> {
    pub base_lr: f64,
    pub f: F,
}

impl<F: Fn(f64) -> f64> LrSchedule for LambdaLr<F> {
    fn lr(&self, epoch: f64) -> f64 {
        self.base_lr * (self.f)(epoch)
    }
}

/// A constant learning rate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConstantLr(pub f64);

impl LrSchedule for ConstantLr {
    fn lr(&self, _: f64) -> f64 {
        self.0
    }
}
