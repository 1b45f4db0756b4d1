//! The collision loss as a planning component (paper eq. 1, "Collision Loss"; DESIGN.md section 6):
//!
//! `L_col = 1 / (B M) * sum_{b, m, o, t} rho_x * rho_y * w_t * 1(valid)`
//!
//! for every predicted mode `m` of each center agent `b` against every other agent `o`'s
//! ground-truth future, in the center agent's frame: `d = p_m(t) - p_o(t)`, per axis
//! `rho_a = softplus(beta * (s_a - |d_a|)) / beta` with `s_x` the half-length sum and `s_y` the
//! half-width sum plus `margin` (an axis-aligned box test: the other agent's heading is not used,
//! which over-estimates the overlap of a crossing agent, the conservative side), and
//! `w_t = exp(-t dt / tau)` (near-term safety first). Valid pairs: the other agent's future step
//! is valid and it is not the center agent itself. `M` is every decoder query; the term is
//! summed over decoder layers, like MTR's own losses.
//!
//! The paper gives the form but not beta, tau or the margin; the defaults are ours (DESIGN.md
//! section 6). Scoring against the other agents' predictions instead of their ground truth is not
//! built yet.

use std::marker::PhantomData;

use ptr_core::nn::{Module, ParamVisitor, ParamVisitorMut};
use ptr_core::prelude::*;
use serde::{Deserialize, Serialize};

use super::schedule::LossWeight;
use super::seams::{LossTerm, LossView, PlanningComponent};
use super::set::ComponentError;
use crate::train::TrainContext;

fn default_weight() -> LossWeight {
    LossWeight::constant(0.5)
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollisionConfig {
    /// Weight and schedule (paper: 0.5, on after the warm-up).
    #[serde(default = "default_weight")]
    pub weight: LossWeight,
    /// Softplus sharpness (1/m).
    #[serde(default = "CollisionConfig::default_beta")]
    pub beta: f64,
    /// Added to each half-extent sum (m).
    #[serde(default = "CollisionConfig::default_margin")]
    pub margin: f64,
    /// Time constant of the step weights (s).
    #[serde(default = "CollisionConfig::default_tau")]
    pub tau: f64,
}

impl Default for CollisionConfig {
    fn default() -> Self {
        CollisionConfig {
            weight: default_weight(),
            beta: Self::default_beta(),
            margin: Self::default_margin(),
            tau: Self::default_tau(),
        }
    }
}

impl CollisionConfig {
    fn default_beta() -> f64 {
        4.0
    }
    fn default_margin() -> f64 {
        0.2
    }
    fn default_tau() -> f64 {
        3.0
    }

    pub fn validate(&self) -> Result<(), ComponentError> {
        let bad = |field: &'static str, msg: String| ComponentError::Config {
            component: "collision",
            field,
            msg,
        };
        self.weight
            .validate("weight")
            .map_err(|m| bad("weight", m))?;
        for (field, v) in [("beta", self.beta), ("tau", self.tau)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(field, format!("{v} must be positive")));
            }
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err(bad("margin", format!("{} must be >= 0", self.margin)));
        }
        Ok(())
    }

    pub fn init<B: Backend>(&self) -> Result<CollisionLoss<B>, ComponentError> {
        self.validate()?;
        Ok(CollisionLoss {
            config: self.clone(),
            _backend: PhantomData,
        })
    }
}

/// The collision loss (no parameters).
#[derive(Clone, Debug)]
pub struct CollisionLoss<B: Backend> {
    pub config: CollisionConfig,
    _backend: PhantomData<fn() -> B>,
}

impl<B: Backend> Module<B> for CollisionLoss<B> {
    fn visit<V: ParamVisitor<B>>(&self, _: &str, _: &mut V) {}
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, _: &str, _: &mut V) {}
}

/// `sum_{m, o, t} rho_x rho_y w_t 1(valid) / (B M)` of predicted positions `[b, k, t, 2]`.
pub fn collision_loss<B: Backend>(
    positions: &Tensor<B, 4>,
    view: &LossView<'_, B>,
    cfg: &CollisionConfig,
) -> Tensor<B, 1> {
    let [b, k, t, _] = positions.dims();
    let [_, no, tf, _] = view.agents_future.dims();
    let t = t.min(tf);
    let device = positions.device();
    let p: Tensor<B, 5> = positions.narrow(2, 0, t).reshape([b, k, 1, t, 2]);
    let o: Tensor<B, 5> = view
        .agents_future
        .narrow(2, 0, t)
        .narrow(3, 0, 2)
        .reshape([b, 1, no, t, 2]);
    let d = p.sub(&o).abs();
    // Half-extent sums plus the margin, [b, 1, no, 1, 2] (length on x, width on y).
    let half = |s: Tensor<B, 3>| s.narrow(2, 0, 2).mul_scalar(0.5);
    let center: Tensor<B, 3> = half(view.center_size.clone().reshape([b, 1, 3]));
    let others = half(view.agents_size.clone());
    let s: Tensor<B, 5> = others
        .add(&center)
        .add_scalar(cfg.margin)
        .reshape([b, 1, no, 1, 2]);
    let beta = cfg.beta;
    let rho = s.sub(&d).mul_scalar(beta).softplus().div_scalar(beta);
    let overlap: Tensor<B, 4> = rho
        .narrow(4, 0, 1)
        .mul(&rho.narrow(4, 1, 1))
        .reshape([b, k, no, t]);
    // Valid pairs: the other agent's step is valid and it is not the center agent.
    let mut valid = view
        .agents_future_valid
        .float()
        .narrow(2, 0, t)
        .to_vec_f64();
    for (i, &a) in view.center.agent_index.iter().enumerate() {
        for s in 0..t {
            valid[(i * no + a) * t + s] = 0.0;
        }
    }
    let w: Vec<f64> = (0..t)
        .map(|s| (-((s + 1) as f64) * view.dt / cfg.tau).exp())
        .collect();
    let mut weights = valid;
    for (j, v) in weights.iter_mut().enumerate() {
        *v *= w[j % t];
    }
    let weights: Tensor<B, 4> = Tensor::from_vec(weights, [b, 1, no, t], &device);
    overlap
        .mul(&weights)
        .sum()
        .div_scalar((b * k).max(1) as f64)
}

impl<B: Backend> PlanningComponent<B> for CollisionLoss<B> {
    fn name(&self) -> &'static str {
        "collision"
    }

    fn losses(&self, view: &LossView<'_, B>, ctx: &TrainContext) -> Vec<LossTerm<B>> {
        let weight = self.config.weight.at(ctx.progress);
        // Off: the term is logged as 0 without being computed.
        let value = if weight == 0.0 {
            Tensor::zeros([1], &view.center_size.device())
        } else {
            let mut total: Option<Tensor<B, 1>> = None;
            for p in &view.positions {
                let l = collision_loss(p, view, &self.config);
                total = Some(match total {
                    Some(t) => t.add(&l),
                    None => l,
                });
            }
            total.unwrap_or_else(|| Tensor::zeros([1], &view.center_size.device()))
        };
        vec![LossTerm {
            name: "loss_collision".into(),
            value,
            weight,
        }]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::Command;
    use crate::planning::CenterAgents;
    use crate::scenario::ObjectType;
    use ptr_backend_cpu::CpuBackend;

    type B = CpuBackend<f64>;

    /// One center agent (4.5 x 2 m) with one mode at (x, 0) for 1 step, against one other agent
    /// (same size) at the origin: the loss is rho_x rho_y w_1 by hand.
    fn one_pair(x: f64, cfg: &CollisionConfig) -> f64 {
        let d = Default::default();
        let pos = Tensor::<B, 4>::from_vec(vec![x, 0.0], [1, 1, 1, 2], &d);
        // Agents: 0 is the center itself (excluded), 1 the other one.
        let fut =
            Tensor::<B, 4>::from_vec(vec![x, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [1, 2, 1, 4], &d);
        let valid = BoolTensor::<B, 3>::from_vec(vec![true, true], [1, 2, 1], &d);
        let sizes = Tensor::<B, 3>::from_vec(vec![4.5, 2.0, 1.5, 4.5, 2.0, 1.5], [1, 2, 3], &d);
        let gt = Tensor::<B, 3>::zeros([1, 1, 4], &d);
        let gt_valid = BoolTensor::<B, 2>::from_vec(vec![true], [1, 1], &d);
        let types = [ObjectType::Vehicle];
        let commands = [Command::Unknown];
        let view = LossView {
            positions: vec![pos.clone()],
            extra: vec![None],
            scores: vec![Tensor::zeros([1, 1], &d)],
            center_size: Tensor::from_vec(vec![4.5, 2.0, 1.5], [1, 3], &d),
            center_future: &gt,
            center_future_valid: &gt_valid,
            agents_future: &fut,
            agents_future_valid: &valid,
            agents_size: sizes,
            dt: 0.1,
            center: CenterAgents {
                types: &types,
                commands: &commands,
                agent_index: &[0],
            },
        };
        collision_loss(&pos, &view, cfg).scalar_f64()
    }

    #[test]
    fn matches_the_formula_and_vanishes_far_apart() {
        let cfg = CollisionConfig::default();
        let sp = |v: f64| (1.0 + (cfg.beta * v).exp()).ln() / cfg.beta;
        let w1 = (-0.1 / cfg.tau).exp();
        for x in [0.0, 2.0, 6.0] {
            // s_x = 4.5 + margin, s_y = 2 + margin, d = (x, 0).
            let want = sp(4.5 + cfg.margin - x) * sp(2.0 + cfg.margin) * w1;
            let got = one_pair(x, &cfg);
            assert!((got - want).abs() < 1e-12, "x {x}: {got} vs {want}");
        }
        assert!(one_pair(0.0, &cfg) > one_pair(2.0, &cfg));
        assert!(one_pair(30.0, &cfg) < 1e-30);
    }

    #[test]
    fn bad_config_names_the_field() {
        let cfg = CollisionConfig {
            tau: 0.0,
            ..CollisionConfig::default()
        };
        let e = cfg.init::<B>().unwrap_err().to_string();
        assert!(e.contains("collision") && e.contains("tau"), "{e}");
    }
}
