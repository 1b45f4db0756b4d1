//! MTR's losses against the official `get_loss()` (`shared/data/mtr/README.md` section 4.6):
//! evaluated on the stored eval-mode tensors (`dec.*`), our `mtr_loss` with `official-small`'s
//! loss config (CE summed over agents, weights 1 / 1 / 0.5) must give every `loss_evalbn.*` value.
//!
//! Tolerance: we compute in f64 from the stored f32 tensors, so ours is the exact value of those
//! inputs; the official f32 values agree with f64 to <= 1.2e-7 relative (README 5). We allow
//! 5e-7 relative. A wrong reduction (CE mean instead of sum: 4.16 vs 12.5 on a layer loss of 5e4,
//! 1.7e-4 relative), a missing 0.5 weight or a wrong positive mode moves them far more. The same
//! losses of our own f32 forward get 1e-6 relative (largest seen 1.9e-7; README 5:
//! `loss.*` vs f64 <= 3.8e-5 relative in train mode, where BN divides by batch statistics; in
//! eval mode the noise is smaller).

mod support;

use ptr_backend_cpu::CpuBackend;
use ptr_core::prelude::*;
use ptr_core::record::TensorFile;
use ptr_models::loss::mtr_loss;
use ptr_models::models::mtr::official::batch_from_official_tensors;
use ptr_models::models::mtr::{LayerPrediction, MtrConfig, MtrInput, MtrOutput, MtrTargets};
use support::official as o;

type B = CpuBackend<f64>;

fn t<const D: usize>(f: &TensorFile, k: &str) -> Tensor<B, D> {
    let h = f.get(k).unwrap_or_else(|| panic!("{k}"));
    let mut s = [0; D];
    s.copy_from_slice(&h.shape);
    Tensor::from_vec(h.to_f64(), s, &Default::default())
}

fn scalar(f: &TensorFile, k: &str) -> f64 {
    f.get(k).unwrap_or_else(|| panic!("{k}")).to_f64()[0]
}

fn check(scalars: &std::collections::BTreeMap<String, f64>, f: &TensorFile, rel: f64) {
    for (ours, theirs, w) in o::LOSS_NAMES {
        let got = scalars[ours] * w;
        let want = scalar(f, &format!("loss_evalbn.{theirs}"));
        let r = (got - want).abs() / want.abs();
        eprintln!(
            "loss_evalbn.{theirs}: ours {got:.6} official {want:.6} (rel {r:.2e}, tol {rel:.0e})"
        );
        assert!(r <= rel, "{theirs}: {got} vs {want}");
    }
}

fn targets(f: &TensorFile) -> MtrTargets<B> {
    let batch = batch_from_official_tensors(f, std::path::Path::new(o::SCENE)).unwrap();
    MtrTargets::from_batch(&batch, &Default::default())
}

#[test]
fn losses_of_stored_predictions_match_get_loss() {
    let Some((_, f)) = o::fixtures() else { return };
    let out = MtrOutput {
        layers: (0..o::decoder_layers(&f))
            .map(|l| LayerPrediction {
                scores: t(&f, &format!("dec.layer{l}.pred_scores")),
                trajs: t(&f, &format!("dec.layer{l}.pred_trajs")),
                extra: None,
            })
            .collect(),
        dense_trajs: t(&f, "dec.pred_dense_trajs"),
        obj_valid: t::<2>(&f, "enc.obj_valid_mask").greater_elem(0.5),
        intention_points: t(&f, "dec.intention_points"),
    };
    let l = mtr_loss(&out, &targets(&f), &MtrConfig::official_small().loss);
    check(&l.scalars, &f, 5e-7);
}

#[test]
fn losses_of_our_forward_match_get_loss() {
    let Some((w, f)) = o::fixtures() else { return };
    type F = CpuBackend<f32>;
    let mut m = o::official_model::<F>(&w, &f);
    ptr_core::nn::Module::set_training(&mut m, false);
    let batch = batch_from_official_tensors(&f, std::path::Path::new(o::SCENE)).unwrap();
    let d = Default::default();
    let out = m.forward(&MtrInput::<F>::from_batch(&batch, &d));
    let l = mtr_loss(&out, &MtrTargets::from_batch(&batch, &d), &m.config.loss);
    check(&l.scalars, &f, 1e-6);
}
