//! The collision loss as a planning component (paper eq. 1, "Collision Loss"; DESIGN.md section 6):
//!
//! `L_col = 1 / (B M) * sum_{b, m, o, t} rho_x * rho_y * w_t * 1(valid)`
//!
//! for every predicted mode `m` of each center agent `b` against every other agent `o`'s
//! ground-truth future, in the center agent's frame: `d = p_m(t) - p_o(t)`, per axis
//! `rho_a = softplus(beta * (s_a - |d_a|)) / beta`, and `w_t = exp(-t dt / tau)` (near-term
//! safety first). `s_a` is the sum of the two half-extents along axis `a` plus `margin`, the
//! other agent's box (length `l_o`, width `w_o`) projected with its heading `th_o(t)`:
//!
//! `s_x = l_c / 2 + |l_o / 2 cos th_o| + |w_o / 2 sin th_o| + margin`,
//! `s_y = w_c / 2 + |l_o / 2 sin th_o| + |w_o / 2 cos th_o| + margin`
//!
//! (the half-extents of the other box's axis-aligned bounding box in the center frame). The
//! center agent's own box stays aligned with its frame (its current heading): the predicted
//! positions carry no heading. `th_o(t)` comes from the other agent's ground-truth velocity,
//! `atan2(vy, vx)`, at the valid steps where its speed is at least `heading_min_speed`; below it
//! (a stopped or creeping agent, whose velocity direction is noise) the last such heading is held,
//! starting from its heading at the current step ([`future_headings`]). The sizes and the current
//! heading are those of the current step (an agent not observed then has size 0 in MTR's
//! features, so only the center's half-extents and the margin remain). Valid pairs: the other
//! agent's future step is valid and it is not the center agent itself. `M` is every decoder
//! query; the term is summed over decoder layers, like MTR's own losses.
//!
//! The paper gives the form but not beta, tau, the margin, nor how the heading enters; the
//! defaults are ours (DESIGN.md section 6). Scoring against the other agents' predictions instead
//! of their ground truth is not built yet.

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
    /// Below this speed (m/s) an agent's velocity gives no heading: the last one is held.
    #[serde(default = "CollisionConfig::default_heading_min_speed")]
    pub heading_min_speed: f64,
}

impl Default for CollisionConfig {
    fn default() -> Self {
        CollisionConfig {
            weight: default_weight(),
            beta: Self::default_beta(),
            margin: Self::default_margin(),
            tau: Self::default_tau(),
            heading_min_speed: Self::default_heading_min_speed(),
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
    /// A walking pace's third: below it, a position error of a few centimetres per 0.1 s step
    /// (WOMD's velocities are such differences) turns the velocity's direction by tens of degrees.
    fn default_heading_min_speed() -> f64 {
        0.5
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
        for (field, v) in [
            ("margin", self.margin),
            ("heading_min_speed", self.heading_min_speed),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(field, format!("{v} must be >= 0")));
            }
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

/// The other agents' headings `[b, no, t]` over the first `t` future steps (module docs): from
/// the ground-truth velocity of `future` `[b, no, tf, 4]` (`[x, y, vx, vy]`) where `valid`
/// `[b, no, tf]` is set and the speed is at least `min_speed`, else the last such heading,
/// starting from `current` `[b, no]`. Host values, row-major.
pub fn future_headings(
    future: &[f64],
    valid: &[f64],
    current: &[f64],
    [b, no, tf]: [usize; 3],
    t: usize,
    min_speed: f64,
) -> Vec<f64> {
    let mut out = Vec::with_capacity(b * no * t);
    for (a, &start) in current.iter().enumerate().take(b * no) {
        let mut h = start;
        for s in 0..t {
            let i = a * tf + s;
            let (vx, vy) = (future[i * 4 + 2], future[i * 4 + 3]);
            if valid[i] > 0.0 && vx.hypot(vy) >= min_speed {
                h = vy.atan2(vx);
            }
            out.push(h);
        }
    }
    out
}

/// What the loss needs of the other agents, the same for every decoder layer: their positions
/// `[b, 1, no, t, 2]`, the half-extent sums plus margin `s` `[b, 1, no, t, 2]` and the pair
/// weights `w_t 1(valid)` `[b, 1, no, t]`.
struct Others<B: Backend> {
    pos: Tensor<B, 5>,
    s: Tensor<B, 5>,
    weights: Tensor<B, 4>,
}

impl<B: Backend> Others<B> {
    fn new(view: &LossView<'_, B>, steps: usize, cfg: &CollisionConfig) -> Self {
        let [b, no, tf, _] = view.agents_future.dims();
        let t = steps.min(tf);
        let device = view.agents_future.device();
        let pos = view
            .agents_future
            .narrow(2, 0, t)
            .narrow(3, 0, 2)
            .reshape([b, 1, no, t, 2]);
        let valid_host = view.agents_future_valid.float().to_vec_f64();
        let heading = future_headings(
            &view.agents_future.to_vec_f64(),
            &valid_host,
            &view.agents_heading.to_vec_f64(),
            [b, no, tf],
            t,
            cfg.heading_min_speed,
        );
        let (cos, sin): (Vec<f64>, Vec<f64>) = heading
            .iter()
            .map(|h| (h.cos().abs(), h.sin().abs()))
            .unzip();
        let cos: Tensor<B, 4> = Tensor::from_vec(cos, [b, no, t, 1], &device);
        let sin: Tensor<B, 4> = Tensor::from_vec(sin, [b, no, t, 1], &device);
        let half: Tensor<B, 4> = view.agents_size.reshape([b, no, 1, 3]).mul_scalar(0.5);
        let (lo, wo) = (half.narrow(3, 0, 1), half.narrow(3, 1, 1));
        let projected = Tensor::cat(
            &[
                lo.mul(&cos).add(&wo.mul(&sin)),
                lo.mul(&sin).add(&wo.mul(&cos)),
            ],
            3,
        );
        let center: Tensor<B, 4> = view
            .center_size
            .narrow(1, 0, 2)
            .mul_scalar(0.5)
            .reshape([b, 1, 1, 2]);
        let s = projected
            .add(&center)
            .add_scalar(cfg.margin)
            .reshape([b, 1, no, t, 2]);
        // Valid pairs: the other agent's step is valid and it is not the center agent.
        let mut weights: Vec<f64> = valid_host
            .chunks(tf)
            .flat_map(|r| r[..t].to_vec())
            .collect();
        for (i, &a) in view.center.agent_index.iter().enumerate() {
            weights[(i * no + a) * t..(i * no + a + 1) * t].fill(0.0);
        }
        let w: Vec<f64> = (0..t)
            .map(|s| (-((s + 1) as f64) * view.dt / cfg.tau).exp())
            .collect();
        for (j, v) in weights.iter_mut().enumerate() {
            *v *= w[j % t];
        }
        Others {
            pos,
            s,
            weights: Tensor::from_vec(weights, [b, 1, no, t], &device),
        }
    }

    /// `sum_{m, o, t} rho_x rho_y w_t 1(valid) / (B M)` of predicted positions `[b, k, t', 2]`.
    fn loss(&self, positions: &Tensor<B, 4>, beta: f64) -> Tensor<B, 1> {
        let [b, k, _, _] = positions.dims();
        let [_, _, no, t, _] = self.pos.dims();
        let p: Tensor<B, 5> = positions.narrow(2, 0, t).reshape([b, k, 1, t, 2]);
        let d = p.sub(&self.pos).abs();
        let rho = self.s.sub(&d).mul_scalar(beta).softplus().div_scalar(beta);
        let overlap: Tensor<B, 4> = rho
            .narrow(4, 0, 1)
            .mul(&rho.narrow(4, 1, 1))
            .reshape([b, k, no, t]);
        overlap
            .mul(&self.weights)
            .sum()
            .div_scalar((b * k).max(1) as f64)
    }
}

/// `sum_{m, o, t} rho_x rho_y w_t 1(valid) / (B M)` of predicted positions `[b, k, t, 2]`.
pub fn collision_loss<B: Backend>(
    positions: &Tensor<B, 4>,
    view: &LossView<'_, B>,
    cfg: &CollisionConfig,
) -> Tensor<B, 1> {
    Others::new(view, positions.dims()[2], cfg).loss(positions, cfg.beta)
}

impl<B: Backend> PlanningComponent<B> for CollisionLoss<B> {
    fn name(&self) -> &'static str {
        "collision"
    }

    fn losses(&self, view: &LossView<'_, B>, ctx: &TrainContext) -> Vec<LossTerm<B>> {
        let weight = self.config.weight.at(ctx.progress);
        let device = view.center_size.device();
        // Off: the term is logged as 0 without being computed.
        let value = match view.positions.first() {
            Some(first) if weight != 0.0 => {
                // The other agents' terms once for every layer (the headings are host work).
                let others = Others::new(view, first.dims()[2], &self.config);
                view.positions
                    .iter()
                    .map(|p| others.loss(p, self.config.beta))
                    .reduce(|a, b| a.add(&b))
                    .unwrap_or_else(|| Tensor::zeros([1], &device))
            }
            _ => Tensor::zeros([1], &device),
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
    use ptr_core::autodiff::Autodiff;
    use ptr_core::testing::gradcheck::{check, Input};

    type B = CpuBackend<f64>;

    /// One center agent (4.5 x 2 m, agent 0, excluded from the pairs) and one other agent
    /// (agent 1) over `t` steps: the other's future `[x, y, vx, vy]` and validity per step, its
    /// length and width, its current heading.
    struct Pair {
        other: Vec<[f64; 4]>,
        valid: Vec<bool>,
        size: [f64; 2],
        heading: f64,
    }

    impl Pair {
        /// Standing at the origin with heading `heading`, valid, for `t` steps, 4.5 x 2 m.
        fn still(t: usize, heading: f64) -> Self {
            Pair {
                other: vec![[0.0; 4]; t],
                valid: vec![true; t],
                size: [4.5, 2.0],
                heading,
            }
        }

        /// The loss of predicted positions `[b = 1, k, t, 2]` against it (any backend).
        fn loss<Q: Backend>(&self, pos: &Tensor<Q, 4>, cfg: &CollisionConfig) -> Tensor<Q, 1> {
            let d = pos.device();
            let t = self.other.len();
            // The center agent's own row is anything: it must not count.
            let fut: Vec<f64> = [vec![0.0; 4 * t], self.other.concat()].concat();
            let fut = Tensor::<Q, 4>::from_vec(fut, [1, 2, t, 4], &d);
            let valid = BoolTensor::<Q, 3>::from_vec(
                [vec![true; t], self.valid.clone()].concat(),
                [1, 2, t],
                &d,
            );
            let sizes = vec![4.5, 2.0, 1.5, self.size[0], self.size[1], 1.5];
            let gt = Tensor::<Q, 3>::zeros([1, t, 4], &d);
            let gt_valid = BoolTensor::<Q, 2>::from_vec(vec![true; t], [1, t], &d);
            let types = [ObjectType::Vehicle];
            let commands = [Command::Unknown];
            let view = LossView {
                positions: vec![pos.clone()],
                extra: vec![None],
                scores: vec![Tensor::zeros([1, pos.dims()[1]], &d)],
                center_size: Tensor::from_vec(vec![4.5, 2.0, 1.5], [1, 3], &d),
                center_future: &gt,
                center_future_valid: &gt_valid,
                agents_future: &fut,
                agents_future_valid: &valid,
                agents_size: Tensor::from_vec(sizes, [1, 2, 3], &d),
                agents_heading: Tensor::from_vec(vec![0.0, self.heading], [1, 2], &d),
                dt: 0.1,
                center: CenterAgents {
                    types: &types,
                    commands: &commands,
                    agent_index: &[0],
                },
            };
            collision_loss(pos, &view, cfg)
        }

        /// The loss of one mode at `xy` on every step.
        fn at(&self, xy: [f64; 2], cfg: &CollisionConfig) -> f64 {
            let t = self.other.len();
            let pos = Tensor::<B, 4>::from_vec(xy.repeat(t), [1, 1, t, 2], &Default::default());
            self.loss(&pos, cfg).scalar_f64()
        }
    }

    fn softplus(cfg: &CollisionConfig, v: f64) -> f64 {
        (cfg.beta * v).exp().ln_1p() / cfg.beta
    }

    /// Same-size boxes, the other one along the center's axes: s_x = 4.5 + margin, s_y = 2 +
    /// margin. Overlapping (d_x 0, 2), touching (d_x 4.5: the edges meet, s_x - |d_x| = margin),
    /// 10 m apart (~1e-10, the softplus tail) and 30 m apart (< 1e-30), each rho_x rho_y w_1 by
    /// hand (1e-12 relative: a few f64 operations).
    #[test]
    fn overlapping_touching_and_apart_match_the_formula() {
        let cfg = CollisionConfig::default();
        let w1 = (-0.1 / cfg.tau).exp();
        let pair = Pair::still(1, 0.0);
        for x in [0.0, 2.0, 4.5, 10.0] {
            let want = softplus(&cfg, 4.5 + cfg.margin - x) * softplus(&cfg, 2.0 + cfg.margin) * w1;
            let got = pair.at([x, 0.0], &cfg);
            assert!((got - want).abs() <= 1e-12 * want, "x {x}: {got} vs {want}");
        }
        let touching = pair.at([4.5, 0.0], &cfg);
        let want = softplus(&cfg, cfg.margin) * softplus(&cfg, 2.0 + cfg.margin) * w1;
        assert!((touching - want).abs() < 1e-12, "{touching} vs {want}");
        assert!(pair.at([0.0, 0.0], &cfg) > pair.at([2.0, 0.0], &cfg));
        assert!(pair.at([10.0, 0.0], &cfg) < 1e-9);
        assert!(pair.at([0.0, 10.0], &cfg) < 1e-9);
        assert!(pair.at([30.0, 0.0], &cfg) < 1e-30);
    }

    /// The same overlap at step 1 and at step 3 (the other step invalid) weighs w_1 = e^(-0.1/tau)
    /// and w_3 = e^(-0.3/tau): the ratio is e^(-0.2/tau).
    #[test]
    fn later_steps_weigh_less() {
        let cfg = CollisionConfig::default();
        let mut early = Pair::still(3, 0.0);
        early.valid = vec![true, false, false];
        let mut late = Pair::still(3, 0.0);
        late.valid = vec![false, false, true];
        let ratio = late.at([1.0, 0.5], &cfg) / early.at([1.0, 0.5], &cfg);
        let want = (-0.2 / cfg.tau).exp();
        assert!((ratio - want).abs() < 1e-12, "{ratio} vs {want}");
    }

    /// A 4.5 x 2 m other agent driving along +y (velocity (0, 5): heading 90 degrees) projects
    /// its width on x and its length on y: s_x = 2.25 + 1 + margin, s_y = 1 + 2.25 + margin (by
    /// hand), so a mode 3 m ahead overlaps less than against an aligned box and one 2.5 m to the
    /// side overlaps where an aligned box would not. At 30 degrees: s_x = 2.25 + 2.25 cos 30 +
    /// 1 sin 30 + margin, s_y = 1 + 2.25 sin 30 + 1 cos 30 + margin.
    #[test]
    fn a_rotated_other_agent_projects_its_box() {
        let cfg = CollisionConfig::default();
        let w1 = (-0.1 / cfg.tau).exp();
        let m = cfg.margin;
        let rho = |sx: f64, sy: f64, [x, y]: [f64; 2]| {
            softplus(&cfg, sx - x.abs()) * softplus(&cfg, sy - y.abs()) * w1
        };
        let mut across = Pair::still(1, 0.0);
        across.other[0] = [0.0, 0.0, 0.0, 5.0];
        let aligned = Pair::still(1, 0.0);
        for xy in [[3.0, 0.0], [0.0, 2.5], [1.0, -1.0]] {
            let (got, want) = (across.at(xy, &cfg), rho(3.25 + m, 3.25 + m, xy));
            assert!(
                (got - want).abs() <= 1e-12 * want,
                "{xy:?}: {got} vs {want}"
            );
            let flat = rho(4.5 + m, 2.0 + m, xy);
            let got = aligned.at(xy, &cfg);
            assert!(
                (got - flat).abs() <= 1e-12 * flat,
                "{xy:?}: {got} vs {flat}"
            );
        }
        assert!(across.at([3.0, 0.0], &cfg) < aligned.at([3.0, 0.0], &cfg));
        assert!(across.at([0.0, 2.5], &cfg) > 2.0 * aligned.at([0.0, 2.5], &cfg));
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let mut oblique = Pair::still(1, 0.0);
        oblique.other[0] = [0.0, 0.0, 5.0 * c, 5.0 * s];
        let xy = [3.5, 1.5];
        let want = rho(2.25 + 2.25 * c + s + m, 1.0 + 2.25 * s + c + m, xy);
        let got = oblique.at(xy, &cfg);
        assert!((got - want).abs() <= 1e-12 * want, "{got} vs {want}");
        // A slow agent keeps its current heading (90 degrees here) whatever its velocity says.
        let mut slow = Pair::still(1, std::f64::consts::FRAC_PI_2);
        slow.other[0] = [0.0, 0.0, 0.3, 0.0];
        let got = slow.at([3.0, 0.0], &cfg);
        let want = rho(3.25 + m, 3.25 + m, [3.0, 0.0]);
        assert!((got - want).abs() <= 1e-12 * want, "slow: {got} vs {want}");
    }

    /// Headings from the velocity where the step is valid and fast enough, else the last one
    /// held, from the current heading.
    #[test]
    fn future_headings_hold_below_the_minimum_speed() {
        let h = std::f64::consts::FRAC_PI_2;
        // One agent, 5 steps: slow, fast along +y, slow, invalid and fast along -x, fast along x.
        let fut = [
            [0.0, 0.0, 0.2, 0.2],
            [0.0, 0.0, 0.0, 5.0],
            [0.0, 0.0, 0.3, -0.1],
            [0.0, 0.0, -5.0, 0.0],
            [0.0, 0.0, 3.0, 0.0],
        ]
        .concat();
        let valid = [1.0, 1.0, 1.0, 0.0, 1.0];
        let got = future_headings(&fut, &valid, &[0.3], [1, 1, 5], 5, 0.5);
        assert_eq!(got, vec![0.3, h, h, h, 0.0]);
        assert_eq!(
            future_headings(&fut, &valid, &[0.3], [1, 1, 5], 2, 0.5),
            vec![0.3, h]
        );
    }

    /// f64 central differences (ptr-core's gradcheck tolerances) of the loss w.r.t. the predicted
    /// positions of 2 modes over 3 steps against an oblique, moving other agent (one step
    /// invalid), away from the kinks of |d| (the positions never equal the other's).
    #[test]
    fn gradcheck_positions() {
        type AD = Autodiff<B>;
        let cfg = CollisionConfig::default();
        let pair = Pair {
            other: vec![
                [0.5, 0.2, 3.0, 2.0],
                [0.8, 0.4, 3.0, 2.5],
                [1.1, 0.7, 0.1, 0.1],
            ],
            valid: vec![true, false, true],
            size: [4.0, 1.8],
            heading: 0.4,
        };
        let inputs = [Input::random(&[12], 9, -3.0, 3.0)];
        let d = Default::default();
        check::<B>("collision_loss", &inputs, &d, |xs| {
            let pos: Tensor<AD, 4> = xs[0].reshape([1, 2, 3, 2]);
            pair.loss(&pos, &cfg)
        });
    }

    #[test]
    fn bad_config_names_the_field() {
        let cfg = CollisionConfig {
            tau: 0.0,
            ..CollisionConfig::default()
        };
        let e = cfg.init::<B>().unwrap_err().to_string();
        assert!(e.contains("collision") && e.contains("tau"), "{e}");
        let cfg = CollisionConfig {
            heading_min_speed: -1.0,
            ..CollisionConfig::default()
        };
        let e = cfg.init::<B>().unwrap_err().to_string();
        assert!(e.contains("heading_min_speed"), "{e}");
    }
}
