//! A post-norm transformer encoder layer written with plain tensor ops, generic over the backend:
//! multi-head self-attention with a key-padding mask, residual + layer norm, ReLU feed-forward,
//! residual + layer norm (PyTorch's `TransformerEncoderLayer(norm_first=False)` structure). Shared
//! by the CPU-vs-wgpu parity test and the wgpu bench example.

#![allow(dead_code)]

use ptr_core::backend::Backend;
use ptr_core::tensor::{attention, layer_norm, BoolTensor, Mask, Tensor};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// Layer sizes: batch, tokens, model width, heads, feed-forward width.
#[derive(Clone, Copy, Debug)]
pub struct Dims {
    pub b: usize,
    pub n: usize,
    pub d: usize,
    pub h: usize,
    pub ff: usize,
}

/// Host copies of the input, padding mask, weights (in `WEIGHT_NAMES` order) and the upstream
/// gradient used as the loss weights.
pub struct HostParams {
    pub dims: Dims,
    pub x: Vec<f32>,
    pub pad: Vec<bool>,
    pub mats: Vec<(Vec<f32>, [usize; 2])>,
    pub upstream: Vec<f32>,
}

pub const WEIGHT_NAMES: [&str; 16] = [
    "wq", "bq", "wk", "bk", "wv", "bv", "wo", "bo", "w1", "b1", "w2", "b2", "ln1.g", "ln1.b",
    "ln2.g", "ln2.b",
];

pub fn host_params(dims: Dims, seed: u64) -> HostParams {
    let Dims { b, n, d, ff, .. } = dims;
    let mut r = StdRng::seed_from_u64(seed);
    let mut v = |len: usize, s: f32| {
        (0..len)
            .map(|_| r.random_range(-s..s))
            .collect::<Vec<f32>>()
    };
    let ws = 1.0 / (d as f32).sqrt();
    let wf = 1.0 / (ff as f32).sqrt();
    let mut mats = Vec::new();
    for _ in 0..4 {
        mats.push((v(d * d, ws), [d, d]));
        mats.push((v(d, 0.1), [1, d]));
    }
    mats.push((v(d * ff, ws), [d, ff]));
    mats.push((v(ff, 0.1), [1, ff]));
    mats.push((v(ff * d, wf), [ff, d]));
    mats.push((v(d, 0.1), [1, d]));
    for _ in 0..2 {
        mats.push((v(d, 0.2).iter().map(|g| 1.0 + g).collect(), [1, d]));
        mats.push((v(d, 0.1), [1, d]));
    }
    let x = v(b * n * d, 1.0);
    let upstream = v(b * n * d, 1.0);
    // The last batch element pads its last third of keys.
    let pad = (0..b * n)
        .map(|i| b > 1 && i / n == b - 1 && i % n >= n - n / 3)
        .collect();
    HostParams {
        dims,
        x,
        pad,
        mats,
        upstream,
    }
}

/// The layer's tensors on one backend.
pub struct Inputs<B: Backend> {
    pub x: Tensor<B, 2>,
    pub w: Vec<Tensor<B, 2>>,
    pub pad: BoolTensor<B, 2>,
    pub up: Tensor<B, 2>,
}

pub fn inputs<B: Backend>(p: &HostParams, dev: &B::Device) -> Inputs<B> {
    let Dims { b, n, d, .. } = p.dims;
    Inputs {
        x: Tensor::from_vec(p.x.clone(), [b * n, d], dev),
        w: p.mats
            .iter()
            .map(|(m, s)| Tensor::from_vec(m.clone(), *s, dev))
            .collect(),
        pad: BoolTensor::from_vec(p.pad.clone(), [b, n], dev),
        up: Tensor::from_vec(p.upstream.clone(), [b * n, d], dev),
    }
}

/// The layer's output `[b * n, d]`.
pub fn forward<B: Backend>(dims: Dims, t: &Inputs<B>) -> Tensor<B, 2> {
    let Dims { b, n, d, h, .. } = dims;
    let w = &t.w;
    let lin = |x: &Tensor<B, 2>, i: usize| x.matmul(&w[i]).add(&w[i + 1]);
    let heads = |x: Tensor<B, 2>| x.reshape([b, n, h, d / h]).permute([0, 2, 1, 3]);
    let q = heads(lin(&t.x, 0));
    let k = heads(lin(&t.x, 2));
    let v = heads(lin(&t.x, 4));
    let att = attention(&q, &k, &v, Mask::KeyPadding(&t.pad), None)
        .permute([0, 2, 1, 3])
        .reshape([b * n, d]);
    let o = lin(&att, 6);
    let ln = |x: &Tensor<B, 2>, i: usize| {
        let g: Tensor<B, 1> = w[i].reshape([d]);
        let be: Tensor<B, 1> = w[i + 1].reshape([d]);
        layer_norm(x, Some(&g), Some(&be), 1e-5)
    };
    let x1 = ln(&t.x.add(&o), 12);
    let ff = lin(&lin(&x1, 8).relu(), 10);
    ln(&x1.add(&ff), 14)
}

/// The scalar loss `sum(y * upstream)`, whose gradient w.r.t. y is `upstream`.
pub fn loss<B: Backend>(y: &Tensor<B, 2>, t: &Inputs<B>) -> Tensor<B, 1> {
    y.mul(&t.up).sum()
}
