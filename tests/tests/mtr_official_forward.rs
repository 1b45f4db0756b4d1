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

use std::collections::BTreeMap;

use ptr_backend_cpu::CpuBackend;
use ptr_backend_wgpu::{available_or_skip, WgpuBackend};
use ptr_core::prelude::*;
use ptr_core::record::{HostTensor, TensorFile};
use ptr_models::models::mtr::official::batch_from_official_tensors;
use ptr_models::models::mtr::trace::official_outputs;
use ptr_models::models::mtr::MtrInput;
use support::official as o;

const FACTOR: f64 = 4.0;
const FACTOR_WGPU: f64 = 8.0;

/// README section 5: max |f32 - f64| of the official code per tensor.
pub const NOISE: &[(&str, f64)] = &[
    ("enc.obj_feature", 2.0e-6),
    ("enc.map_feature", 3.4e-6),
    ("enc.center_objects_feature", 5.8e-7),
    ("dec.intention_query", 6.3e-6),
    ("dec.obj_feature_fused", 6.8e-7),
    ("dec.pred_dense_trajs", 4.4e-6),
    ("dec.layer0.obj_query_feature", 1.3e-6),
    ("dec.layer1.obj_query_feature", 1.6e-6),
    ("dec.layer0.map_query_feature", 7.2e-7),
    ("dec.layer1.map_query_feature", 1.9e-6),
    ("dec.layer0.query_content", 3.5e-7),
    ("dec.layer1.query_content", 4.5e-7),
    ("dec.layer0.pred_scores", 5.3e-8),
    ("dec.layer1.pred_scores", 5.6e-8),
    ("dec.layer0.pred_trajs", 1.7e-7),
    ("dec.layer1.pred_trajs", 1.5e-7),
    ("out.pred_scores", 1.3e-9),
    ("out.pred_trajs", 1.4e-7),
];

/// Noise of `dec.layer1.pred_trajs` minus its mean over the queries (README 5).
const CENTERED_NOISE: f64 = 1.5e-7;

fn run<B: Backend>(f: &TensorFile, w: &std::path::Path) -> BTreeMap<String, HostTensor> {
    let m = o::official_model::<B>(w, f);
    let batch = batch_from_official_tensors(f, std::path::Path::new(o::SCENE)).unwrap();
    let input = MtrInput::<B>::from_batch(&batch, &B::Device::default());
    official_outputs(&m, &input)
}

/// `x [b, q, rest]` minus its mean over `q`.
fn centered(t: &HostTensor) -> HostTensor {
    let (b, q) = (t.shape[0], t.shape[1]);
    let rest: usize = t.shape[2..].iter().product();
    let v = t.to_f64();
    let mut out = v.clone();
    for i in 0..b {
        for r in 0..rest {
            let mean = (0..q).map(|j| v[(i * q + j) * rest + r]).sum::<f64>() / q as f64;
            for j in 0..q {
                out[(i * q + j) * rest + r] -= mean;
            }
        }
    }
    HostTensor::f64(t.shape.clone(), out)
}

/// The descending order of each agent's logits `[b, k]`, the top `n`.
fn top_by_logit(t: &HostTensor, n: usize) -> Vec<Vec<usize>> {
    let (b, k) = (t.shape[0], t.shape[1]);
    let v = t.to_f64();
    (0..b)
        .map(|i| {
            let row = &v[i * k..(i + 1) * k];
            let mut idx: Vec<usize> = (0..k).collect();
            idx.sort_by(|&a, &c| row[c].total_cmp(&row[a]));
            idx.truncate(n);
            idx
        })
        .collect()
}

/// Our picks are the stored logits' top 6, except that picks whose stored logits lie within
/// `tie` of each other may swap (and the 6th may be the 7th when those two are within `tie`).
fn assert_picks_are_top6(got: &HostTensor, logits: &HostTensor, tie: f64, exact: bool) {
    let want = top_by_logit(logits, 7);
    let (b, k) = (logits.shape[0], logits.shape[1]);
    let lv = logits.to_f64();
    let g = got.to_i64();
    for i in 0..b {
        let mine: Vec<usize> = g[i * 6..(i + 1) * 6].iter().map(|&v| v as usize).collect();
        if exact {
            assert_eq!(mine, want[i][..6], "agent {i}: NMS picks");
            continue;
        }
        for (r, &q) in mine.iter().enumerate() {
            let l = lv[i * k + q];
            let ref_l = lv[i * k + want[i][r]];
            assert!(
                (l - ref_l).abs() <= tie && want[i].contains(&q),
                "agent {i} pick {r}: query {q} (logit {l}) vs the stored order {:?}",
                want[i]
            );
        }
    }
}

fn check(got: &BTreeMap<String, HostTensor>, f: &TensorFile, factor: f64, exact_picks: bool) {
    for &(name, noise) in NOISE {
        o::assert_within(name, &got[name], f.get(name).unwrap(), factor * noise);
    }
    for l in 0..2 {
        let name = format!("dec.layer{l}.map_collected_idxs");
        assert_eq!(
            got[&name].to_i64(),
            f.get(&name).unwrap().to_i64(),
            "{name} differs"
        );
        eprintln!("{name}: equal");
    }
    o::assert_within(
        "dec.layer1.pred_trajs minus query mean",
        &centered(&got["dec.layer1.pred_trajs"]),
        &centered(f.get("dec.layer1.pred_trajs").unwrap()),
        factor * CENTERED_NOISE,
    );
    // NMS: README 6, no suppression happens, the picks are the logit order.
    let logits = f.get("dec.layer1.pred_scores").unwrap();
    assert_picks_are_top6(
        &got["out.selected_idxs"],
        logits,
        factor * 5.6e-8,
        exact_picks,
    );
    if exact_picks {
        assert_eq!(
            got["out.selected_idxs"].to_i64(),
            f.get("out.selected_idxs").unwrap().to_i64()
        );
    }
}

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
