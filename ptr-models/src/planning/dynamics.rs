//! The dynamics (kinematic consistency) loss as a planning component (paper eq. 2, "Dynamics
//! Loss"; DESIGN.md section 6).
//!
//! The regression head gains two channels per step (`head_channels() = 2`, after the model's own
//! channels): a yaw `theta_t` and a speed `v_t`, in the center agent's frame. Positions are
//! integrated from the agent's current pose (the origin, heading 0, in its own frame):
//!
//! `q_t = q_{t-1} + v_t dt (cos theta_t, sin theta_t)`, `q_0 = 0`, a cumulative sum over steps,
//!
//! and the loss is the mean squared distance between `q_t` and the directly predicted positions
//! `p_t`, over the valid future steps of each center agent (`center_future_valid`):
//!
//! `L_dyn = sum_{b, m, t} valid_bt |q_bmt - p_bmt|^2 / (M * sum_{b, t} valid_bt)`,
//!
//! i.e. averaged over batch, modes and valid steps (0 when no step is valid). The integration
//! runs over every step (invalid ones included: a predicted path is complete where the ground
//! truth is missing); only the comparison is masked. Like MTR's own losses and the collision
//! term, the value is summed over the decoder layers (each layer's head has its own yaw and speed
//! channels).
//!
//! Gradients: by default through both sides, the paper's "consistency" between the two
//! predictions (the positions are pulled towards a kinematically feasible path and the yaw and
//! speed towards the positions). `detach_positions: true` treats the positions as a fixed target,
//! so the term trains only the yaw and speed channels. Before its scheduled start the term is not
//! computed, so the yaw and speed channels get no gradient and start untrained when it switches
//! on: their path is then far from the positions, and with gradients through both the positions
//! feel that pull at once; a `ramp` on the weight eases it while the channels catch up (the
//! training recipe's choice, as the start).
//!
//! The raw head outputs are used as they are: the yaw is any real number, read through cos and
//! sin (periodic, no wrapping needed); the speed may take either sign, and (v, theta) and
//! (-v, theta + pi) integrate to the same path, so the loss only fixes the per-step displacement
//! `v dt (cos theta, sin theta)`. A reader of these channels as a heading should take
//! `theta + pi` and `|v|` where `v < 0` (a bounded speed, e.g. softplus, would forbid reversing
//! and give a stopped agent a vanishing gradient). The speed is in m/s of the frame (`dt` from
//! the loss view, WOMD 0.1 s).

use std::marker::PhantomData;

use ptr_core::nn::{Module, ParamVisitor, ParamVisitorMut};
use ptr_core::prelude::*;
use serde::{Deserialize, Serialize};

use super::schedule::LossWeight;
use super::seams::{LossTerm, LossView, PlanningComponent};
use super::set::ComponentError;
use crate::train::TrainContext;

/// Extra head channels per step: yaw, speed.
pub const HEAD_CHANNELS: usize = 2;
/// The speed's index among them (m/s: an output in metres per second, like the positions).
pub const SPEED_CHANNEL: usize = 1;

fn default_weight() -> LossWeight {
    LossWeight::constant(0.5)
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsConfig {
    /// Weight and schedule (paper: 0.5, on after the warm-up; the recipe sets `on_from`).
    #[serde(default = "default_weight")]
    pub weight: LossWeight,
    /// Compare against the positions cut from the graph (false: gradients through both).
    #[serde(default)]
    pub detach_positions: bool,
}

impl Default for DynamicsConfig {
    fn default() -> Self {
        DynamicsConfig {
            weight: default_weight(),
            detach_positions: false,
        }
    }
}

impl DynamicsConfig {
    pub fn validate(&self) -> Result<(), ComponentError> {
        self.weight
            .validate("weight")
            .map_err(|msg| ComponentError::Config {
                component: "dynamics",
                field: "weight",
                msg,
            })
    }

    pub fn init<B: Backend>(&self) -> Result<DynamicsLoss<B>, ComponentError> {
        self.validate()?;
        Ok(DynamicsLoss {
            config: self.clone(),
            _backend: PhantomData,
        })
    }
}

/// The dynamics loss (no parameters of its own; its two head channels live in the model's head).
#[derive(Clone, Debug)]
pub struct DynamicsLoss<B: Backend> {
    pub config: DynamicsConfig,
    _backend: PhantomData<fn() -> B>,
}

impl<B: Backend> Module<B> for DynamicsLoss<B> {
    fn visit<V: ParamVisitor<B>>(&self, _: &str, _: &mut V) {}
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, _: &str, _: &mut V) {}
}

/// Positions `[b, k, t, 2]` integrated from the origin by `yaw_speed` `[b, k, t, 2]` (channel 0
/// yaw, 1 speed): the cumulative sum of `v_t dt (cos theta_t, sin theta_t)` over steps.
pub fn integrate<B: Backend>(yaw_speed: &Tensor<B, 4>, dt: f64) -> Tensor<B, 4> {
    let yaw = yaw_speed.narrow(3, 0, 1);
    let step = yaw_speed.narrow(3, SPEED_CHANNEL, 1).mul_scalar(dt);
    Tensor::cat(&[step.mul(&yaw.cos()), step.mul(&yaw.sin())], 3).cumsum(2)
}

/// `L_dyn` of one layer (module docs): predicted `positions` and `yaw_speed` `[b, k, t, 2]`,
/// `valid` `[b, tf]` (the first `min(t, tf)` steps are compared).
pub fn dynamics_loss<B: Backend>(
    positions: &Tensor<B, 4>,
    yaw_speed: &Tensor<B, 4>,
    valid: &BoolTensor<B, 2>,
    dt: f64,
    detach_positions: bool,
) -> Tensor<B, 1> {
    let [b, k, t, _] = positions.dims();
    let t = t.min(valid.dims()[1]);
    let q = integrate(yaw_speed, dt).narrow(2, 0, t);
    let p = positions.narrow(2, 0, t);
    let p = if detach_positions { p.detach() } else { p };
    let mask: Tensor<B, 3> = valid.float().narrow(1, 0, t).reshape([b, 1, t]);
    let count = mask.sum().scalar_f64();
    let d = q.sub(&p);
    let sq: Tensor<B, 3> = d.mul(&d).sum_dim(3).reshape([b, k, t]);
    sq.mul(&mask).sum().div_scalar((k as f64 * count).max(1.0))
}

impl<B: Backend> PlanningComponent<B> for DynamicsLoss<B> {
    fn name(&self) -> &'static str {
        "dynamics"
    }

    fn head_channels(&self) -> usize {
        HEAD_CHANNELS
    }

    fn losses(&self, view: &LossView<'_, B>, ctx: &TrainContext) -> Vec<LossTerm<B>> {
        let weight = self.config.weight.at(ctx.progress);
        let device = view.center_size.device();
        // Off: logged as 0 without being computed (as the collision term).
        let value = if weight == 0.0 {
            Tensor::zeros([1], &device)
        } else {
            let mut total: Option<Tensor<B, 1>> = None;
            for (l, (p, e)) in view.positions.iter().zip(&view.extra).enumerate() {
                let e = e.as_ref().unwrap_or_else(|| {
                    panic!("dynamics: decoder layer {l} has no extra head channels")
                });
                let v = dynamics_loss(
                    p,
                    e,
                    view.center_future_valid,
                    view.dt,
                    self.config.detach_positions,
                );
                total = Some(match total {
                    Some(t) => t.add(&v),
                    None => v,
                });
            }
            total.unwrap_or_else(|| Tensor::zeros([1], &device))
        };
        vec![LossTerm {
            name: "loss_dynamics".into(),
            value,
            weight,
        }]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ptr_backend_cpu::CpuBackend;
    use ptr_core::autodiff::Autodiff;
    use ptr_core::testing::gradcheck::{check, Input};

    type B = CpuBackend<f64>;

    fn t4(v: Vec<f64>, s: [usize; 4]) -> Tensor<B, 4> {
        Tensor::from_vec(v, s, &Default::default())
    }
    fn mask(v: Vec<bool>, s: [usize; 2]) -> BoolTensor<B, 2> {
        BoolTensor::from_vec(v, s, &Default::default())
    }

    /// Constant speed 8 m/s at yaw 0.3 over 5 steps of 0.1 s: the integrated positions are
    /// (s 0.8 cos 0.3, s 0.8 sin 0.3) at step s = 1..5, exactly what the hand formula gives (1e-12:
    /// five f64 additions), and the loss against those positions is 0 (1e-24: squared residues).
    #[test]
    fn a_constant_path_integrates_exactly_and_costs_nothing() {
        let (yaw, v, dt, t) = (0.3f64, 8.0, 0.1, 5);
        let ys = t4([yaw, v].repeat(t), [1, 1, t, 2]);
        let got = integrate(&ys, dt).to_vec_f64();
        let want: Vec<f64> = (1..=t)
            .flat_map(|s| {
                let r = s as f64 * v * dt;
                [r * yaw.cos(), r * yaw.sin()]
            })
            .collect();
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!((g - w).abs() < 1e-12, "element {i}: {g} vs {w}");
        }
        let pos = t4(want, [1, 1, t, 2]);
        let l = dynamics_loss(&pos, &ys, &mask(vec![true; t], [1, t]), dt, false).scalar_f64();
        assert!(l.abs() < 1e-24, "loss {l}");
    }

    /// Two steps, yaw (0, pi/2), speed (10, 10), dt 0.1: q = (1, 0), (1, 1); positions (1, 0.5)
    /// and (0, 1) give squared distances 0.25 and 1. Two modes, the second on the path (0). All
    /// valid: (0.25 + 1) / (2 modes * 2 steps); step 2 invalid: 0.25 / (2 * 1).
    #[test]
    fn matches_a_hand_computed_case_and_ignores_invalid_steps() {
        let h = std::f64::consts::FRAC_PI_2;
        let ys = t4([0.0, 10.0, h, 10.0].repeat(2), [1, 2, 2, 2]);
        let pos = t4(vec![1.0, 0.5, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0], [1, 2, 2, 2]);
        let all = dynamics_loss(&pos, &ys, &mask(vec![true, true], [1, 2]), 0.1, false);
        assert!((all.scalar_f64() - 1.25 / 4.0).abs() < 1e-12, "{:?}", all);
        let first = dynamics_loss(&pos, &ys, &mask(vec![true, false], [1, 2]), 0.1, false);
        assert!(
            (first.scalar_f64() - 0.25 / 2.0).abs() < 1e-12,
            "{:?}",
            first
        );
        // A second agent with no valid step adds nothing to the sum nor to the count.
        let ys2 = t4([ys.to_vec_f64(), vec![0.0; 8]].concat(), [2, 2, 2, 2]);
        let pos2 = t4([pos.to_vec_f64(), vec![5.0; 8]].concat(), [2, 2, 2, 2]);
        let m2 = mask(vec![true, false, false, false], [2, 2]);
        let l = dynamics_loss(&pos2, &ys2, &m2, 0.1, false).scalar_f64();
        assert!((l - 0.25 / 2.0).abs() < 1e-12, "{l}");
        let none = dynamics_loss(&pos2, &ys2, &mask(vec![false; 4], [2, 2]), 0.1, false);
        assert_eq!(none.scalar_f64(), 0.0);
    }

    /// f64 central differences (ptr-core's gradcheck tolerances) of the loss w.r.t. positions,
    /// yaw and speed, with one invalid step per agent.
    #[test]
    fn gradcheck_positions_yaw_and_speed() {
        type AD = Autodiff<B>;
        let d = Default::default();
        let (b, k, t) = (2, 2, 3);
        let valid = vec![true, false, true, true, true, false];
        let inputs = [
            Input::random(&[b * k * t * 2], 1, -2.0, 2.0),
            Input::random(&[b * k * t], 2, -3.0, 3.0),
            Input::random(&[b * k * t], 3, -12.0, 12.0),
        ];
        check::<B>("dynamics_loss", &inputs, &d, move |xs| {
            let pos: Tensor<AD, 4> = xs[0].reshape([b, k, t, 2]);
            let yaw: Tensor<AD, 4> = xs[1].reshape([b, k, t, 1]);
            let speed: Tensor<AD, 4> = xs[2].reshape([b, k, t, 1]);
            let ys = Tensor::cat(&[yaw, speed], 3);
            let m = BoolTensor::<AD, 2>::from_vec(valid.clone(), [b, t], &d);
            let l = dynamics_loss(&pos, &ys, &m, 0.1, false);
            // A nonlinear read-out so the check also sees the loss's own scale.
            l.mul(&l).add(&l)
        });
    }

    /// `detach_positions`: the same value, no gradient to the positions, the same gradient to
    /// yaw and speed as without detaching (their path does not go through the positions).
    #[test]
    fn detached_positions_get_no_gradient() {
        type AD = Autodiff<B>;
        let d = Default::default();
        let leaf = |seed, lo, hi| {
            let v = Input::random(&[8], seed, lo, hi).values;
            Tensor::<AD, 4>::from_vec(v, [1, 1, 4, 2], &d).require_grad()
        };
        let (pos, ys) = (leaf(4, -2.0, 2.0), leaf(5, -3.0, 3.0));
        let m = BoolTensor::<AD, 2>::from_vec(vec![true; 4], [1, 4], &d);
        let run = |detach| {
            let l = dynamics_loss(&pos, &ys, &m, 0.1, detach);
            let g = l.backward();
            let gp = pos.grad(&g).map(|t| t.to_vec_f64());
            (l.scalar_f64(), gp, ys.grad(&g).unwrap().to_vec_f64())
        };
        let (l0, gp0, gy0) = run(false);
        let (l1, gp1, gy1) = run(true);
        assert_eq!(l0, l1);
        assert!(gp0.is_some_and(|g| g.iter().any(|&x| x != 0.0)));
        assert!(gp1.is_none_or(|g| g.iter().all(|&x| x == 0.0)), "detached");
        assert_eq!(gy0, gy1);
    }

    #[test]
    fn bad_config_names_the_field_and_unknown_fields_are_refused() {
        let cfg = DynamicsConfig {
            weight: LossWeight {
                weight: f64::INFINITY,
                on_from: 0.0,
                ramp: 0.0,
            },
            ..DynamicsConfig::default()
        };
        let e = cfg.init::<B>().unwrap_err().to_string();
        assert!(e.contains("dynamics") && e.contains("weight"), "{e}");
        let e = serde_json::from_str::<DynamicsConfig>(r#"{"wieght": {"weight": 1.0}}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("wieght"), "{e}");
        let c: DynamicsConfig = serde_json::from_str("{}").unwrap();
        assert_eq!(c, DynamicsConfig::default());
    }
}
