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
//! for other drivers. The tolerances are tight enough to catch a key-mapping mix-up: with the two
//! layers' motion heads swapped (README 3.1's head noise makes them differ), `swapped_heads_fail`
//! checks that the layer-0 trajectories and scores leave their tolerance by more than 10 times
//! (seen: 3e5 and 2.5e4 times). Index tensors (`map_collected_idxs`) must be equal. The query-specific part of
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

/// The comparison can fail: loading the official weights with `motion_reg_heads.0/1` and
/// `motion_cls_heads.0/1` swapped must push layer 0's trajectories and scores far outside the
/// tolerance.
#[test]
fn swapped_heads_fail() {
    use ptr_core::record::{read_safetensors, write_safetensors};
    let Some((w, f)) = o::fixtures() else { return };
    let mut sd = read_safetensors(&w).unwrap();
    let swapped: std::collections::BTreeMap<_, _> = std::mem::take(&mut sd.tensors)
        .into_iter()
        .map(|(k, v)| {
            let mut k2 = k.clone();
            for h in ["motion_reg_heads", "motion_cls_heads"] {
                for (a, b) in [(".0.", ".1."), (".1.", ".0.")] {
                    let from = format!("motion_decoder.{h}{a}");
                    if let Some(rest) = k.strip_prefix(&from) {
                        k2 = format!("motion_decoder.{h}{b}{rest}");
                    }
                }
            }
            (k2, v)
        })
        .collect();
    sd.tensors = swapped;
    let dir = tempfile::tempdir().expect("temporary directory");
    let p = dir.path().join("swapped-heads.safetensors");
    write_safetensors(&p, &sd).unwrap();
    let got = run::<CpuBackend<f32>>(&f, &p);
    for name in ["dec.layer0.pred_trajs", "dec.layer0.pred_scores"] {
        let noise = o::noise_of(name);
        let (dev, _) = o::max_dev(name, &got[name], f.get(name).unwrap());
        eprintln!(
            "{name} with swapped heads: {dev:.3e} = {:.0} x tolerance",
            dev / (FACTOR * noise)
        );
        assert!(dev > 10.0 * FACTOR * noise, "{name}: a swap must show");
    }
}
