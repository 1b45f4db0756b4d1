//! Where training stands at one optimiser step ([`TrainContext`]): what every loss term and the data
//! source see, so schedules over training (a loss switched on from some progress, a ramp, the
//! command-visibility curriculum) are functions of the context rather than state of their own, and a
//! resumed run sees exactly the contexts the uninterrupted run would have.

use super::trainer::step_seed;

/// The context of one optimiser step. Built by the trainer before each step (`TrainModel::train_loss`
/// receives it) and, for the first batch of a `BatchSource::batches` call, handed to the data source
/// ([`TrainContext::ahead`] gives the context of the later batches).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainContext {
    pub epoch: u64,
    /// The 0-based step being taken (the number of optimiser steps before it).
    pub step: u64,
    /// Steps the run will take when known: the smaller of `max_steps` and `epochs` times the
    /// batches per epoch (a time budget is not counted: it cannot be known in advance).
    pub total_steps: Option<u64>,
    /// `step / total_steps` clamped to [0, 1]; 0 when the total is unknown or 0.
    pub progress: f64,
    /// The step's seed, `step_seed(run_seed, step)` (the trainer reseeds the model's dropout with it).
    pub seed: u64,
    /// The run's seed (`TrainerConfig::seed`) `seed` derives from.
    pub run_seed: u64,
}

impl TrainContext {
    pub fn new(run_seed: u64, epoch: u64, step: u64, total_steps: Option<u64>) -> Self {
        let progress = match total_steps {
            Some(t) if t > 0 => (step as f64 / t as f64).clamp(0.0, 1.0),
            _ => 0.0,
        };
        TrainContext {
            epoch,
            step,
            total_steps,
            progress,
            seed: step_seed(run_seed, step),
            run_seed,
        }
    }

    /// The context `n` steps later in the same epoch (batch `start + n` of a `batches` call).
    pub fn ahead(&self, n: u64) -> Self {
        Self::new(self.run_seed, self.epoch, self.step + n, self.total_steps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_runs_from_zero_to_one_over_the_known_total() {
        let c = TrainContext::new(7, 0, 0, Some(480));
        assert_eq!(c.progress, 0.0);
        assert_eq!(c.seed, step_seed(7, 0));
        // Step 120 of 480: exactly a quarter (both are small integers, so the division is exact).
        let q = c.ahead(120);
        assert_eq!((q.step, q.epoch, q.progress), (120, 0, 0.25));
        assert_eq!(q.seed, step_seed(7, 120));
        assert_ne!(q.seed, c.seed);
        assert_eq!(c.ahead(480).progress, 1.0);
        // Past the total (a resumed run with a lowered budget): clamped.
        assert_eq!(c.ahead(1000).progress, 1.0);
        // Unknown or empty total: 0.
        assert_eq!(TrainContext::new(7, 3, 50, None).progress, 0.0);
        assert_eq!(TrainContext::new(7, 3, 50, Some(0)).progress, 0.0);
    }
}
