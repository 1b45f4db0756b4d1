//! CPU-vs-wgpu parity of a post-norm transformer encoder layer (`common/encoder.rs`), forward and
//! backward: `Autodiff<WgpuBackend>` against `Autodiff<CpuBackend<f32>>` on the same random inputs
//! and weights. Skips without an adapter unless `PTR_REQUIRE_WGPU=1`.
//!
//! Tolerances: both sides compute in f32 with different summation orders (tiled GEMM and workgroup
//! trees vs faer and sequential sums), each op adding a few ulp (~1e-7 relative per term, ~1e-6
//! over the d = 64 / ff = 128 contractions). Layer norm divides by a std of O(1) and the backward
//! chains ~10 such ops, so we allow `2e-4 * max(1, max|ref|) + 2e-3 * |ref|` per element: two
//! orders above the expected differences, and far below what a wrong kernel produces (O(0.1)).

mod common;

use common::encoder::{forward, host_params, inputs, loss, Dims, HostParams, WEIGHT_NAMES};
use ptr_backend_cpu::{CpuBackend, CpuDevice};
use ptr_backend_wgpu::{available_or_skip, WgpuBackend, WgpuDevice};
use ptr_core::autodiff::Autodiff;
use ptr_core::backend::Backend;

const DIMS: Dims = Dims {
    b: 2,
    n: 9,
    d: 64,
    h: 4,
    ff: 128,
};

/// Output and gradients of x and of every weight, as host f32.
fn run<I: Backend<FloatElem = f32>>(p: &HostParams, dev: &I::Device) -> (Vec<f32>, Vec<Vec<f32>>) {
    let mut t = inputs::<Autodiff<I>>(p, dev);
    t.x = t.x.clone().require_grad();
    t.w = t.w.iter().map(|w| w.clone().require_grad()).collect();
    let y = forward(p.dims, &t);
    let grads = loss(&y, &t).backward();
    let mut gs = vec![t.x.grad(&grads).expect("grad of x").to_vec_f32()];
    for (w, name) in t.w.iter().zip(WEIGHT_NAMES) {
        let g = w
            .grad(&grads)
            .unwrap_or_else(|| panic!("no grad of {name}"));
        gs.push(g.to_vec_f32());
    }
    (y.to_vec_f32(), gs)
}

#[track_caller]
fn assert_close(what: &str, got: &[f32], want: &[f32]) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let scale = want.iter().fold(1.0f32, |m, v| m.max(v.abs()));
    let max_diff = got
        .iter()
        .zip(want)
        .fold(0.0f32, |m, (g, w)| m.max((g - w).abs()));
    eprintln!("{what}: max |wgpu - cpu| = {max_diff:.3e} (max |cpu| = {scale:.3e})");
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
    let p = host_params(DIMS, 42);
    let (y_gpu, g_gpu) = run::<WgpuBackend>(&p, &WgpuDevice);
    let (y_cpu, g_cpu) = run::<CpuBackend<f32>>(&p, &CpuDevice);
    assert_close("output", &y_gpu, &y_cpu);
    assert_close("grad x", &g_gpu[0], &g_cpu[0]);
    for (i, name) in WEIGHT_NAMES.iter().enumerate() {
        assert_close(&format!("grad {name}"), &g_gpu[i + 1], &g_cpu[i + 1]);
    }
    // Guard against a vacuous pass: the attention path must carry gradient.
    assert!(g_cpu[1].iter().any(|v| v.abs() > 1e-6), "wq got a gradient");
}
