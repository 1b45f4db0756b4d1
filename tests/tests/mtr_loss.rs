//! MTR's loss against a hand-computed case: one center agent, 2 queries, 2 future steps, one
//! decoder layer, one other agent for the dense loss.

use ptr_backend_cpu::CpuBackend;
use ptr_core::prelude::*;
use ptr_models::loss::mtr_loss;
use ptr_models::models::mtr::{LayerPrediction, MtrLossConfig, MtrOutput, MtrTargets};

type B = CpuBackend<f64>;

#[test]
fn mtr_loss_matches_hand_computation() {
    let d = Default::default();
    // GT: (1, 0) then (2, 0), velocity (10, 0) both steps; goal (2, 0).
    let gt = Tensor::<B, 3>::from_vec(
        vec![1.0, 0.0, 10.0, 0.0, 2.0, 0.0, 10.0, 0.0],
        [1, 2, 4],
        &d,
    );
    // Intention points (0, 0) and (3, 0): the positive mode is 1 (goal (2, 0) is nearer to 3).
    let points = Tensor::<B, 3>::from_vec(vec![0.0, 0.0, 3.0, 0.0], [1, 2, 2], &d);
    // Query 1 predicts (1, 1), (2, 2) with log-std 0 (sigma 1), rho 0, velocity (9, 1).
    // nll_t = 0 + 0 + 0.5 * (dx^2 + dy^2): 0.5 * 1 + 0.5 * 4 = 2.5; vel L1 = (1 + 1) * 2 = 4.
    let mut t = vec![0.0; 2 * 2 * 7];
    let q1 = [
        [1.0, 1.0, 0.0, 0.0, 0.0, 9.0, 1.0],
        [2.0, 2.0, 0.0, 0.0, 0.0, 9.0, 1.0],
    ];
    for (s, row) in q1.iter().enumerate() {
        t[(2 + s) * 7..(3 + s) * 7].copy_from_slice(row);
    }
    let trajs = Tensor::<B, 4>::from_vec(t, [1, 2, 2, 7], &d);
    // Logits (0, ln 3): p(1) = 3/4, CE = -ln(3/4).
    let scores = Tensor::<B, 2>::from_vec(vec![0.0, 3f64.ln()], [1, 2], &d);
    // Dense: the other agent (j = 0) predicts exactly its GT with sigma 1 and zero velocity
    // error: nll 0 per step, so the dense loss is 0; agent j = 1 has no valid future (ignored).
    let mut dense = vec![0.0; 2 * 2 * 7];
    dense[0..7].copy_from_slice(&[5.0, 5.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    dense[7..14].copy_from_slice(&[6.0, 5.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let obj_future = Tensor::<B, 4>::from_vec(
        vec![
            5.0, 5.0, 1.0, 0.0, 6.0, 5.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        ],
        [1, 2, 2, 4],
        &d,
    );
    let out = MtrOutput {
        layers: vec![LayerPrediction {
            scores,
            trajs,
            extra: None,
        }],
        dense_trajs: Tensor::from_vec(dense, [1, 2, 2, 7], &d),
        obj_valid: BoolTensor::from_vec(vec![true, false], [1, 2], &d),
        intention_points: points,
    };
    let targets = MtrTargets {
        center_gt: gt,
        center_gt_mask: BoolTensor::from_vec(vec![true, true], [1, 2], &d),
        goals: vec![Some([2.0, 0.0])],
        obj_future,
        obj_future_mask: BoolTensor::from_vec(vec![true, true, false, false], [1, 2, 2], &d),
    };
    let l = mtr_loss(&out, &targets, &MtrLossConfig::default());
    let want = 2.5 + 0.5 * 4.0 - (0.75f64).ln();
    assert!((l.scalars["layer0/reg"] - 2.5).abs() < 1e-12);
    assert!((l.scalars["layer0/vel"] - 4.0).abs() < 1e-12);
    assert!((l.scalars["loss_dense"]).abs() < 1e-12);
    assert!(
        (l.total.scalar_f64() - want).abs() < 1e-12,
        "{} vs {want}",
        l.total.scalar_f64()
    );
}
