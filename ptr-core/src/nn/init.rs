//! Seeded parameter initialisers with PyTorch's default formulas (torch.nn.init). Values are drawn
//! on the host from a `StdRng`, so a seed reproduces a model on every backend.

use crate::backend::Backend;
use crate::tensor::Tensor;
use rand::rngs::StdRng;

/// `U(-bound, bound)`.
pub fn uniform<B: Backend, const D: usize>(
    shape: [usize; D],
    bound: f64,
    device: &B::Device,
    rng: &mut StdRng,
) -> Tensor<B, D> {
    if bound == 0.0 {
        return Tensor::zeros(shape, device);
    }
    Tensor::random_uniform(shape, -bound, bound, rng, device)
}

/// PyTorch's default Linear weight init, `kaiming_uniform_(a = sqrt(5))`: `U(-1/sqrt(fan_in),
/// 1/sqrt(fan_in))` with `fan_in = shape[1]` for a `[out, in]` weight.
pub fn kaiming_uniform_linear<B: Backend>(
    d_out: usize,
    d_in: usize,
    device: &B::Device,
    rng: &mut StdRng,
) -> Tensor<B, 2> {
    uniform([d_out, d_in], fan_in_bound(d_in), device, rng)
}

/// `1/sqrt(fan_in)` (0 for an empty fan-in): the bound of PyTorch's Linear weight and bias init.
pub fn fan_in_bound(fan_in: usize) -> f64 {
    if fan_in == 0 {
        0.0
    } else {
        1.0 / (fan_in as f64).sqrt()
    }
}

/// `xavier_uniform_` of a `[fan_out, fan_in]` matrix: `U(-a, a)`, `a = sqrt(6 / (fan_in + fan_out))`.
pub fn xavier_uniform<B: Backend>(
    fan_out: usize,
    fan_in: usize,
    device: &B::Device,
    rng: &mut StdRng,
) -> Tensor<B, 2> {
    let a = (6.0 / (fan_in + fan_out).max(1) as f64).sqrt();
    uniform([fan_out, fan_in], a, device, rng)
}

/// `N(mean, std^2)` (PyTorch's Embedding init is `N(0, 1)`).
pub fn normal<B: Backend, const D: usize>(
    shape: [usize; D],
    mean: f64,
    std: f64,
    device: &B::Device,
    rng: &mut StdRng,
) -> Tensor<B, D> {
    Tensor::random_normal(shape, mean, std, rng, device)
}
