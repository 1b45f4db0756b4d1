//! MTR's losses (`reference/mtr.md` section 4; `mtr_decoder.py::get_decoder_loss`,
//! `get_dense_future_prediction_loss`, `loss_utils.nll_loss_gmm_direct`).
//!
//! Followed as in MTR's code:
//! - positive mode: the intention point nearest to the GT goal (last valid future xy), computed once
//!   and used for every layer (4.1);
//! - regression: the hard-clamped bivariate Gaussian NLL of the positive mode (log-std in
//!   [-1.609, 5], rho in [-0.5, 0.5], no log 2 pi), summed over the valid steps (4.2);
//! - velocity: L1 of the positive mode's (vx, vy), summed over valid steps (4.3), weight 0.5;
//! - classification: cross-entropy of the logits against the positive mode (4.4);
//! - decoder loss: the mean of the per-layer losses (deep supervision, 4.5); dense future loss on
//!   every (center agent, agent) pair with a valid future, averaged per center agent then over
//!   center agents (4.6); total = decoder + dense (4.7).
//!
//! Fixed (switchable through `MtrLossConfig`):
//! - MTR's code sums the classification loss over the center agents of the batch while it averages
//!   the regression terms, so the balance changes with the batch size. Default here: averaged;
//!   `official_cls_sum = true` reproduces the sum;
//! - center agents without any valid future step have no goal: MTR would still train their score
//!   towards the intention point nearest (0, 0); here they add no classification loss (their
//!   regression terms are 0 in both).

use std::collections::BTreeMap;

use ptr_core::nn::loss::{cross_entropy_per_sample, gaussian_nll_clamped};
use ptr_core::prelude::*;

use crate::models::mtr::{MtrLossConfig, MtrOutput, MtrTargets};

/// The total loss and every scalar for the log.
pub struct MtrLossOutput<B: Backend> {
    pub total: Tensor<B, 1>,
    pub scalars: BTreeMap<String, f64>,
}

/// Index of the intention point nearest to each goal (`points [b, k, 2]` row-major host data);
/// 0 where there is no goal.
pub fn positive_modes(goals: &[Option<[f32; 2]>], points: &[f32], k: usize) -> Vec<usize> {
    goals
        .iter()
        .enumerate()
        .map(|(i, g)| {
            let Some(g) = g else { return 0 };
            let p = &points[i * k * 2..(i + 1) * k * 2];
            let mut best = (f32::INFINITY, 0);
            for q in 0..k {
                let d = (p[2 * q] - g[0]).powi(2) + (p[2 * q + 1] - g[1]).powi(2);
                if d < best.0 {
                    best = (d, q);
                }
            }
            best.1
        })
        .collect()
}

/// Per-row `(nll [n], vel_l1 [n])` of trajectories `pred [n, t, 7]` against `gt [n, t, 4]` with
/// `mask [n, t]`.
fn reg_vel<B: Backend>(
    pred: &Tensor<B, 3>,
    gt: &Tensor<B, 3>,
    mask: &BoolTensor<B, 2>,
) -> (Tensor<B, 1>, Tensor<B, 1>) {
    let [n, t, _] = pred.dims();
    let nll = gaussian_nll_clamped(
        &pred.narrow(2, 0, 2),
        &pred.narrow(2, 2, 2),
        &pred.narrow(2, 4, 1).reshape([n, t]),
        &gt.narrow(2, 0, 2),
        mask,
    );
    let m: Tensor<B, 3> = mask.float().reshape([n, t, 1]);
    let vel = pred
        .narrow(2, 5, 2)
        .sub(&gt.narrow(2, 2, 2))
        .abs()
        .mul(&m)
        .sum_dim(2)
        .sum_dim(1)
        .reshape([n]);
    (nll, vel)
}

/// MTR's dense future loss (4.6).
pub fn dense_future_loss<B: Backend>(out: &MtrOutput<B>, targets: &MtrTargets<B>) -> Tensor<B, 1> {
    let [b, no, t, c] = out.dense_trajs.dims();
    let pred: Tensor<B, 3> = out.dense_trajs.reshape([b * no, t, c]);
    let gt: Tensor<B, 3> = targets.obj_future.reshape([b * no, t, 4]);
    let mask: BoolTensor<B, 2> = targets.obj_future_mask.reshape([b * no, t]);
    let (nll, vel) = reg_vel(&pred, &gt, &mask);
    let per: Tensor<B, 2> = nll.add(&vel).reshape([b, no]);
    let valid: Tensor<B, 2> = targets
        .obj_future_mask
        .float()
        .sum_dim(2)
        .greater_elem(0.0)
        .float()
        .reshape([b, no]);
    let num = per.mul(&valid).sum_dim(1);
    let den = valid.sum_dim(1).clamp_min(1.0);
    num.div(&den).mean()
}

/// The full MTR loss: decoder (mean over layers) + dense future (weighted).
pub fn mtr_loss<B: Backend>(
    out: &MtrOutput<B>,
    targets: &MtrTargets<B>,
    cfg: &MtrLossConfig,
) -> MtrLossOutput<B> {
    let [b, k, _] = out.intention_points.dims();
    let device = out.intention_points.device();
    let pos = positive_modes(&targets.goals, &out.intention_points.to_vec_f32(), k);
    let has_goal: Vec<f32> = targets
        .goals
        .iter()
        .map(|g| f32::from(g.is_some() as u8))
        .collect();
    let n_goal = has_goal.iter().sum::<f32>().max(1.0) as f64;
    let has_goal = Tensor::<B, 1>::from_vec(has_goal, [b], &device);
    let target = IntTensor::<B, 1>::from_vec(pos.iter().map(|&p| p as i64).collect(), [b], &device);
    let mut scalars = BTreeMap::new();
    let mut decoder = Tensor::<B, 1>::zeros([1], &device);
    let nl = out.layers.len();
    for (l, layer) in out.layers.iter().enumerate() {
        let [_, _, t, c] = layer.trajs.dims();
        let idx: Vec<i64> = pos
            .iter()
            .flat_map(|&p| std::iter::repeat_n(p as i64, t * c))
            .collect();
        let idx = IntTensor::<B, 4>::from_vec(idx, [b, 1, t, c], &device);
        let sel: Tensor<B, 3> = layer.trajs.gather(1, &idx).reshape([b, t, c]);
        let (reg, vel) = reg_vel(&sel, &targets.center_gt, &targets.center_gt_mask);
        let cls = cross_entropy_per_sample(&layer.scores, &target, 0.0).mul(&has_goal);
        let cls_term = if cfg.official_cls_sum {
            cls.sum()
        } else {
            cls.sum().div_scalar(n_goal)
        };
        let reg_m = reg.mean();
        let vel_m = vel.mean();
        let layer_loss = reg_m
            .mul_scalar(cfg.reg)
            .add(&vel_m.mul_scalar(cfg.vel))
            .add(&cls_term.mul_scalar(cfg.cls));
        scalars.insert(format!("layer{l}/reg"), reg_m.scalar_f64());
        scalars.insert(format!("layer{l}/vel"), vel_m.scalar_f64());
        scalars.insert(format!("layer{l}/cls"), cls.sum().scalar_f64() / n_goal);
        scalars.insert(format!("layer{l}/loss"), layer_loss.scalar_f64());
        decoder = decoder.add(&layer_loss);
    }
    let decoder = decoder.div_scalar(nl.max(1) as f64);
    let dense = dense_future_loss(out, targets);
    let total = decoder.add(&dense.mul_scalar(cfg.dense));
    scalars.insert("loss_decoder".into(), decoder.scalar_f64());
    scalars.insert("loss_dense".into(), dense.scalar_f64());
    scalars.insert("loss".into(), total.scalar_f64());
    MtrLossOutput { total, scalars }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positive_mode_is_the_intention_point_nearest_the_goal() {
        // Two agents, three points each.
        let pts = [
            0.0, 0.0, 10.0, 0.0, 0.0, 10.0, 5.0, 5.0, -5.0, 0.0, 20.0, 20.0,
        ];
        let goals = [Some([9.0, 1.0]), Some([-4.0, 1.0])];
        assert_eq!(positive_modes(&goals, &pts, 3), vec![1, 1]);
        assert_eq!(
            positive_modes(&[None, Some([19.0, 19.0])], &pts, 3),
            vec![0, 2]
        );
    }
}
