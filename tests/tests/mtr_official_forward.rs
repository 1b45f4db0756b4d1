//! Eval-mode forward of `official-small` with the official weights (`mtr_small_seed0`) on the
//! official inputs of scenario 637f20cafde22ff8 against the official MTR's tensors
//! (`shared/data/mtr/README.md` sections 4-6), on the CPU backend and on wgpu.
//!
//! Tolerances: README section 5 gives, per tensor, the official code's own float32 noise (max
//! |f32 - f64|). Our float32 run has noise of the same size but from other summation orders and
//! other sin/exp implementations, so |ours - official| is up to about twice that noise; we allow
//! `FACTOR` = 4 times it on the CPU. The wgpu backend sums in other orders again (tiled GEMMs,
//! workgroup reductions) and its WGSL `sin`/`cos` may be less exact on the sine embeddings'
//! arguments of several hundred radians (README 5); on lavapipe every deviation was within 1.3
//! times the CPU's (all inside 4 times the noise), and we allow `FACTOR_WGPU` = 8 times the noise
//! for other drivers. A real error
//! (a wrong weight, a swapped head, a missing layer-0 term, a wrong sine order) moves these tensors
//! by 1e-3 or more. Index tensors (`map_collected_idxs`) must be equal. The query-specific part of
//! the last layer's trajectories (minus the mean over the 64 queries) is compared on its own,
//! 4 (CPU) / 8 (wgpu) times its noise of 1.5e-7 (README 5). The NMS picks are checked against the
//! stored logits: exactly on the CPU, and up to the near-tie swaps README section 6 describes on
//! wgpu.

mod support;

use ptr_backend_cpu::CpuBackend;
use ptr_backend_wgpu::{available_or_skip, WgpuBackend};
use support::official::{self as o, check, run, FACTOR, FACTOR_WGPU};

#[test]
fn cpu_forward_matches_official() {
    let Some((w, f)) = o::fixtures() else { return };
    let got = run::<CpuBackend<f32>>(&f, &w);
    check(&got, &f, FACTOR, true);
}

#[test]
fn wgpu_forward_matches_official() {
    let Some((w, f)) = o::fixtures() else { return };
    if !available_or_skip("official MTR forward on wgpu") {
        return;
    }
    let got = run::<WgpuBackend>(&f, &w);
    check(&got, &f, FACTOR_WGPU, false);
}
