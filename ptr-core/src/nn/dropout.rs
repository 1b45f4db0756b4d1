//! Dropout with its own seeded RNG (reproducible given the model seed, independent of the thread
//! count); the identity in eval mode.

use super::module::Mode;
use crate::backend::Backend;
use crate::tensor::Tensor;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::sync::Mutex;

/// splitmix64's increment (2^64 / golden ratio).
const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// splitmix64's finaliser: a bijective mix of 64 bits.
#[inline]
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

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
        Some(self.draw_mask(dims, device))
    }

    /// The scaled keep mask: one `u64` drawn from the layer's RNG per call seeds a counter-based
    /// hash (splitmix64's finaliser of `seed + i * golden`), whose top 24 bits decide element
    /// `i`. The result depends only on the seed and the shape, not on the thread count, and the
    /// elements are drawn in parallel: drawing each element from the RNG in turn cost 420 ms of
    /// the full MTR's training forward (36 M elements per step, ~12 ns each).
    fn draw_mask<B: Backend, const D: usize>(
        &self,
        dims: [usize; D],
        device: &B::Device,
    ) -> Tensor<B, D> {
        use rayon::prelude::*;
        let n: usize = dims.iter().product();
        let scale = (1.0 / (1.0 - self.p)) as f32;
        // keep iff bits >= threshold: P(keep) = 1 - ceil(p 2^24) / 2^24.
        let threshold = (self.p * (1u64 << 24) as f64).ceil() as u64;
        let seed: u64 = self.rng.lock().unwrap_or_else(|e| e.into_inner()).random();
        let mut keep = vec![0.0f32; n];
        const CHUNK: usize = 1 << 14;
        keep.par_chunks_mut(CHUNK).enumerate().for_each(|(c, out)| {
            for (j, x) in out.iter_mut().enumerate() {
                let i = (c * CHUNK + j) as u64;
                if mix64(seed.wrapping_add(i.wrapping_mul(GOLDEN))) >> 40 >= threshold {
                    *x = scale;
                }
            }
        });
        Tensor::from_vec(keep, dims, device)
    }

    pub fn forward<B: Backend, const D: usize>(&self, x: &Tensor<B, D>) -> Tensor<B, D> {
        if !self.is_active() {
            return x.clone();
        }
        if self.p >= 1.0 {
            return x.zeros_like();
        }
        x.mul(&self.draw_mask(x.dims(), &x.device()))
    }
}
