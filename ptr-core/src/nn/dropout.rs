//! Dropout with its own seeded RNG (reproducible given the model seed); the identity in eval mode.

use super::module::Mode;
use crate::backend::Backend;
use crate::tensor::Tensor;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::sync::Mutex;

/// Zeroes each element with probability `p` in training and scales the rest by `1 / (1 - p)`.
#[derive(Debug)]
pub struct Dropout {
    pub p: f64,
    pub mode: Mode,
    rng: Mutex<StdRng>,
}

impl Clone for Dropout {
    fn clone(&self) -> Self {
        Dropout {
            p: self.p,
            mode: self.mode,
            rng: Mutex::new(self.rng.lock().unwrap_or_else(|e| e.into_inner()).clone()),
        }
    }
}

impl<B: Backend> crate::nn::Module<B> for Dropout {
    fn visit<V: crate::nn::ParamVisitor<B>>(&self, _: &str, _: &mut V) {}
    fn visit_mut<V: crate::nn::ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V) {
        v.dropout(prefix, self);
    }
}

impl Dropout {
    /// A dropout layer whose RNG is seeded from `rng`.
    #[track_caller]
    pub fn new(p: f64, rng: &mut StdRng) -> Self {
        assert!((0.0..=1.0).contains(&p), "Dropout: p = {p} not in [0, 1]");
        Dropout {
            p,
            mode: Mode::default(),
            rng: Mutex::new(StdRng::seed_from_u64(rng.random())),
        }
    }

    /// A fresh RNG drawn from `rng` (mode and p kept).
    pub fn reseed(&mut self, rng: &mut StdRng) {
        self.rng = Mutex::new(StdRng::seed_from_u64(rng.random()));
    }

    /// Whether this call would drop anything.
    pub fn is_active(&self) -> bool {
        self.mode.is_training() && self.p > 0.0
    }

    /// The multiplier `forward` would apply to a tensor of shape `dims` (kept elements
    /// `1 / (1 - p)`, dropped ones 0), drawn from the same RNG stream; `None` when inactive. For
    /// fused kernels that apply dropout inside (gather attention).
    pub fn keep_mask<B: Backend, const D: usize>(
        &self,
        dims: [usize; D],
        device: &B::Device,
    ) -> Option<Tensor<B, D>> {
        if !self.is_active() {
            return None;
        }
        if self.p >= 1.0 {
            return Some(Tensor::zeros(dims, device));
        }
        let mut rng = self.rng.lock().unwrap_or_else(|e| e.into_inner());
        let u: Tensor<B, D> = Tensor::random_uniform(dims, 0.0, 1.0, &mut *rng, device);
        Some(
            u.greater_equal_elem(self.p)
                .float()
                .mul_scalar(1.0 / (1.0 - self.p)),
        )
    }

    pub fn forward<B: Backend, const D: usize>(&self, x: &Tensor<B, D>) -> Tensor<B, D> {
        if !self.is_active() {
            return x.clone();
        }
        if self.p >= 1.0 {
            return x.zeros_like();
        }
        let mut rng = self.rng.lock().unwrap_or_else(|e| e.into_inner());
        let u: Tensor<B, D> = Tensor::random_uniform(x.dims(), 0.0, 1.0, &mut *rng, &x.device());
        let keep = u.greater_equal_elem(self.p).float();
        x.mul(&keep).mul_scalar(1.0 / (1.0 - self.p))
    }
}
