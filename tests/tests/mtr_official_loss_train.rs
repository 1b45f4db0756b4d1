//! MTR's train-mode losses against the official `loss.*` (`shared/data/mtr/README.md` section 4.6):
//! one training-mode forward with every dropout at 0, so BatchNorm normalises with this single
//! scene's batch statistics (biased variance), then `get_loss()`. This checks that every BatchNorm
//! sees the same rows as MTR's (the PointNets only valid points / polylines, the dense future head
//! only valid agents, the query MLPs all B x 64 queries).
//!
//! Tolerance: the official f32 `loss.*` agree with f64 to <= 3.8e-5 relative (README 5: batch
//! statistics divide by small standard deviations); we allow 1e-4 relative, about 2.6 x that
//! (largest seen 6.0e-6, `loss_layer0_reg_gmm`). The losses are very sensitive to the BatchNorm
//! statistics: with the running statistics instead (eval mode) the total is 74,292 instead of
//! 184,154.

mod support;

use ptr_backend_cpu::CpuBackend;
use ptr_core::nn::Module;
use ptr_models::loss::mtr_loss;
use ptr_models::models::mtr::official::{batch_from_official_tensors, load_official_state_dict};
use ptr_models::models::mtr::{IntentionTable, Mtr, MtrConfig, MtrInput, MtrTargets};
use support::official as o;

#[test]
fn train_mode_losses_of_our_forward_match_get_loss() {
    let Some((w, f)) = o::fixtures() else { return };
    type F = CpuBackend<f32>;
    let mut cfg = MtrConfig::official_small();
    cfg.encoder.dropout = 0.0;
    cfg.decoder.dropout = 0.0;
    let points = o::intention_points(&f);
    let table = IntentionTable::from_points(&points, points.k).unwrap();
    let mut m: Mtr<F> = cfg.init(table, &Default::default(), 7);
    load_official_state_dict(&mut m, &w).expect("strict load");
    m.set_training(true);
    let batch = batch_from_official_tensors(&f, std::path::Path::new(o::SCENE)).unwrap();
    let d = Default::default();
    let out = m.forward(&MtrInput::<F>::from_batch(&batch, &d));
    let l = mtr_loss(&out, &MtrTargets::from_batch(&batch, &d), &m.config.loss);
    let mut worst: f64 = 0.0;
    for (ours, theirs, wgt) in o::LOSS_NAMES {
        let got = l.scalars[ours] * wgt;
        let h = f.get(&format!("loss.{theirs}")).unwrap();
        let want = h.to_f64()[0];
        let r = (got - want).abs() / want.abs();
        worst = worst.max(r);
        eprintln!("loss.{theirs}: ours {got:.6} official {want:.6} (rel {r:.2e})");
    }
    assert!(worst <= 1e-4, "worst relative deviation {worst:.2e}");
}
