//! MTR's final prediction (softmax, `batch_nms` at 2.5 m, 6 modes) against the official code
//! (`shared/data/mtr/README.md` sections 4.4, 4.5 and 6):
//! - on the stored `dec.layer1.*` tensors: the official picks `out.selected_idxs` exactly, the
//!   gathered trajectories bit for bit, the scores within 1 ulp of ~1/64 (2e-9: our softmax and
//!   torch's may round differently);
//! - on the synthetic `extra.nms_spread` (suppression changes the result) and `extra.nms_cluster`
//!   (fewer than 6 survivors, MTR's fallback) cases, whose inputs are already probabilities:
//!   indices, trajectories and scores exactly (selection copies values).

mod support;

use ptr_backend_cpu::CpuBackend;
use ptr_core::prelude::*;
use ptr_core::record::TensorFile;
use ptr_models::models::mtr::trace::final_from_layer;
use ptr_models::models::mtr::MtrConfig;
use support::official as o;

fn f32s(f: &TensorFile, k: &str) -> Vec<f32> {
    f.get(k)
        .unwrap_or_else(|| panic!("{k}"))
        .to_f64()
        .iter()
        .map(|&v| v as f32)
        .collect()
}

/// `final_from_layer` on trajectories `[b, k, t, c]` and probabilities `[b, k]`, keeping as many
/// modes as `out_idxs [b, modes]` holds, at `official-small`'s NMS distance (the yaml's 2.5 m,
/// checked against the fixture in `mtr_official_weights.rs`).
fn nms(
    f: &TensorFile,
    trajs: &str,
    probs: &[f32],
    out_idxs: &str,
) -> (Vec<f32>, Vec<f32>, Vec<i64>) {
    let &[b, k, t, c] = o::shape(f, trajs).as_slice() else {
        panic!("{trajs}: not [b, k, t, c]")
    };
    let modes = o::shape(f, out_idxs)[1];
    let dist = MtrConfig::official_small().decoder.nms_dist_thresh;
    final_from_layer(&f32s(f, trajs), probs, b, k, t, c, modes, dist as f32)
}

#[test]
fn nms_on_stored_layer1_gives_official_selection() {
    let Some((_, f)) = o::fixtures() else { return };
    let last = o::decoder_layers(&f) - 1;
    let scores = format!("dec.layer{last}.pred_scores");
    let &[b, k] = o::shape(&f, &scores).as_slice() else {
        panic!("{scores}: not [b, k]")
    };
    let probs =
        Tensor::<CpuBackend<f32>, 2>::from_vec(f32s(&f, &scores), [b, k], &Default::default())
            .softmax(1)
            .to_vec_f32();
    let trajs = format!("dec.layer{last}.pred_trajs");
    let (tr, sc, idx) = nms(&f, &trajs, &probs, "out.selected_idxs");
    assert_eq!(idx, f.get("out.selected_idxs").unwrap().to_i64());
    assert_eq!(tr, f32s(&f, "out.pred_trajs"));
    let want = f32s(&f, "out.pred_scores");
    let dev = sc
        .iter()
        .zip(&want)
        .fold(0f32, |m, (a, b)| m.max((a - b).abs()));
    eprintln!("out.pred_scores from stored logits: max dev {dev:.3e}");
    assert!(dev <= 2e-9, "scores {sc:?} vs {want:?}");
}

#[test]
fn nms_synthetic_cases_match_batch_nms() {
    let Some((_, f)) = o::fixtures() else { return };
    for case in ["nms_spread", "nms_cluster"] {
        let key = |s: &str| format!("extra.{case}.{s}");
        let shape = o::shape(&f, &key("pred_trajs"));
        let (b, k) = (shape[0], shape[1]);
        let modes = o::shape(&f, &key("out_idxs"))[1];
        let (tr, sc, idx) = nms(
            &f,
            &key("pred_trajs"),
            &f32s(&f, &key("pred_scores")),
            &key("out_idxs"),
        );
        assert_eq!(
            idx,
            f.get(&key("out_idxs")).unwrap().to_i64(),
            "{case}: indices"
        );
        assert_eq!(tr, f32s(&f, &key("out_trajs")), "{case}: trajectories");
        assert_eq!(sc, f32s(&f, &key("out_scores")), "{case}: scores");
        // The cases do what they are for: suppression changes a plain top `modes` (spread), and some
        // agent has duplicate-free picks only through the fallback (cluster).
        let probs = f32s(&f, &key("pred_scores"));
        let plain: Vec<i64> = (0..b)
            .flat_map(|i| {
                let row = &probs[i * k..(i + 1) * k];
                let mut o: Vec<usize> = (0..k).collect();
                o.sort_by(|&a, &c| row[c].total_cmp(&row[a]));
                o.into_iter().take(modes).map(|q| q as i64)
            })
            .collect();
        assert_ne!(
            idx, plain,
            "{case}: NMS should differ from a plain top {modes}"
        );
        eprintln!("{case}: {idx:?}");
    }
}
