//! CPU-vs-wgpu parity of a post-norm transformer encoder layer (multi-head self-attention with a
//! key-padding mask, residual + layer norm, ReLU feed-forward, residual + layer norm), forward and
//! backward: `Autodiff<WgpuBackend>` against `Autodiff<CpuBackend<f32>>` on the same random inputs
//! and weights, written with plain tensor ops. Skips without an adapter unless `PTR_REQUIRE_WGPU=1`.
//!
//! Tolerances: both sides compute in f32 with different summation orders (tiled GEMM and
//! workgroup trees vs faer and sequential sums). With d = 64, ff = 128 and O(1) activations the
//! per-element differences are a few 1e-6 relative; layer norm divides by a std of O(1) and the
//! backward passes chain ~10 such ops, so we allow 2e-4 absolute + 2e-3 relative on outputs and
//! gradients, scaled per tensor by its max magnitude (`atol * max(1, max|ref|)`).

use ptr_backend_cpu::{CpuBackend, CpuDevice};
use ptr_backend_wgpu::{available_or_skip, WgpuBackend, WgpuDevice};
use ptr_core::autodiff::Autodiff;
use ptr_core::backend::Backend;
use ptr_core::tensor::{attention, layer_norm, BoolTensor, Mask, Tensor};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

const B: usize = 2;
const N: usize = 9;
const DM: usize = 64;
const H: usize = 4;
const FF: usize = 128;

/// Host copies of all inputs and weights.
struct HostParams {
    x: Vec<f32>,
    pad: Vec<bool>,
    mats: Vec<(Vec<f32>, [usize; 2])>,
    upstream: Vec<f32>,
}

fn host_params() -> HostParams {
    let mut r = StdRng::seed_from_u64(42);
    let mut v = |n: usize, s: f32| (0..n).map(|_| r.random_range(-s..s)).collect::<Vec<f32>>();
    let ws = 1.0 / (DM as f32).sqrt();
    let mats = vec![
        (v(DM * DM, ws), [DM, DM]), // wq
        (v(DM, 0.1), [1, DM]),      // bq
        (v(DM * DM, ws), [DM, DM]), // wk
        (v(DM, 0.1), [1, DM]),      // bk
        (v(DM * DM, ws), [DM, DM]), // wv
        (v(DM, 0.1), [1, DM]),      // bv
        (v(DM * DM, ws), [DM, DM]), // wo
        (v(DM, 0.1), [1, DM]),      // bo
        (v(DM * FF, ws), [DM, FF]), // w1
        (v(FF, 0.1), [1, FF]),      // b1
        (v(FF * DM, 1.0 / (FF as f32).sqrt()), [FF, DM]), // w2
        (v(DM, 0.1), [1, DM]),      // b2
        (v(DM, 0.2).iter().map(|g| 1.0 + g).collect(), [1, DM]), // ln1 gamma
        (v(DM, 0.1), [1, DM]),      // ln1 beta
        (v(DM, 0.2).iter().map(|g| 1.0 + g).collect(), [1, DM]), // ln2 gamma
        (v(DM, 0.1), [1, DM]),      // ln2 beta
    ];
    let x = v(B * N * DM, 1.0);
    let upstream = v(B * N * DM, 1.0);
    // Batch 1 pads its last three keys.
    let pad = (0..B * N).map(|i| i / N == 1 && i % N >= N - 3).collect();
    HostParams {
        x,
        pad,
        mats,
        upstream,
    }
}

/// Forward + backward of the layer on backend `A = Autodiff<Inner>`: returns the output and the
/// gradients of x and of every weight (in `mats` order), all as host f32.
fn run<I: Backend<FloatElem = f32>>(p: &HostParams, dev: &I::Device) -> (Vec<f32>, Vec<Vec<f32>>) {
    type A<I> = Autodiff<I>;
    let x = Tensor::<A<I>, 2>::from_vec(p.x.clone(), [B * N, DM], dev).require_grad();
    let w: Vec<Tensor<A<I>, 2>> = p
        .mats
        .iter()
        .map(|(d, s)| Tensor::from_vec(d.clone(), *s, dev).require_grad())
        .collect();
    let pad = BoolTensor::<A<I>, 2>::from_vec(p.pad.clone(), [B, N], dev);
    let lin = |t: &Tensor<A<I>, 2>, i: usize| t.matmul(&w[i]).add(&w[i + 1]);
    let heads = |t: Tensor<A<I>, 2>| {
        t.reshape([B, N, H, DM / H]).permute([0, 2, 1, 3])
    };
    let q = heads(lin(&x, 0));
    let k = heads(lin(&x, 2));
    let v = heads(lin(&x, 4));
    let att = attention(&q, &k, &v, Mask::KeyPadding(&pad), None)
        .permute([0, 2, 1, 3])
        .reshape([B * N, DM]);
    let o = lin(&att, 6);
    let ln = |t: &Tensor<A<I>, 2>, i: usize| {
        let g: Tensor<A<I>, 1> = w[i].reshape([DM]);
        let b: Tensor<A<I>, 1> = w[i + 1].reshape([DM]);
        layer_norm(t, Some(&g), Some(&b), 1e-5)
    };
    let x1 = ln(&x.add(&o), 12);
    let ff = lin(&lin(&x1, 8).relu(), 10);
    let y = ln(&x1.add(&ff), 14);
    let up = Tensor::<A<I>, 2>::from_vec(p.upstream.clone(), [B * N, DM], dev);
    let loss = y.mul(&up).sum();
    let grads = loss.backward();
    let mut gs = vec![x.grad(&grads).expect("grad of x").to_vec_f32()];
    for (i, t) in w.iter().enumerate() {
        gs.push(
            t.grad(&grads)
                .unwrap_or_else(|| panic!("grad of weight {i}"))
                .to_vec_f32(),
        );
    }
    (y.to_vec_f32(), gs)
}

#[track_caller]
fn assert_close(what: &str, got: &[f32], want: &[f32]) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let scale = want.iter().fold(1.0f32, |m, v| m.max(v.abs()));
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let tol = 2e-4 * scale + 2e-3 * w.abs();
        assert!(
            (g - w).abs() <= tol && g.is_finite(),
            "{what}[{i}]: wgpu {g} vs cpu {w} (tol {tol})"
        );
    }
}

#[test]
fn post_norm_encoder_layer_forward_backward_matches_cpu() {
    if !available_or_skip("encoder parity test") {
        return;
    }
    let p = host_params();
    let (y_gpu, g_gpu) = run::<WgpuBackend>(&p, &WgpuDevice);
    let (y_cpu, g_cpu) = run::<CpuBackend<f32>>(&p, &CpuDevice::default());
    assert_close("output", &y_gpu, &y_cpu);
    let names = [
        "x", "wq", "bq", "wk", "bk", "wv", "bv", "wo", "bo", "w1", "b1", "w2", "b2", "ln1.g",
        "ln1.b", "ln2.g", "ln2.b",
    ];
    for ((n, g), c) in names.iter().zip(&g_gpu).zip(&g_cpu) {
        assert_close(&format!("grad {n}"), g, c);
    }
    // Guard against a vacuous pass: the attention path must carry gradient.
    assert!(g_cpu[1].iter().any(|v| v.abs() > 1e-6), "wq got a gradient");
}
