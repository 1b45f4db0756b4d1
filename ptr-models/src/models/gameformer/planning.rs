//! PTR's planning components on GameFormer (DESIGN.md section 6, "The planning components"; the
//! paper's claim that its modifications are architecture-agnostic): GameFormer's adapter to the
//! component layer's seams (`planning::seams`), the PTR-GameFormer config, and the loss view of the
//! ego's plan. The components are the same structs MTR uses; only this adapter is GameFormer's.
//!
//! Where each seam enters GameFormer:
//! - **commands** (`init_queries`, `center_feature`): GameFormer has learned mode embeddings, not
//!   intention points, so there are no command-specific anchors (`command_intention_points` is
//!   off). With the Preset strategy, agent i's level-0 queries are
//!   `own_i + mode_m + agent_i + e_{c_i}`: the command embedding shifts all M mode queries of the
//!   agent alike, and the modes stay distinguished by the shared mode embeddings, so the
//!   command-specific modes are the learned modes conditioned on the command through every
//!   level's attention (each level's query is the previous level's content). With Mlp the own
//!   actor token is fused with `e_c` before it forms the queries. OneHot (early fusion into the
//!   agent LSTM inputs) is not wired (a config error).
//! - **collision** and **dynamics** (`losses`): on the ego's trajectories (the plan) at every
//!   level 0..=K, in the ego frame (the agent frame of the ego, so the components' "center agent"
//!   frame); the other agents are the decoded neighbours with their logged futures. Dynamics
//!   reads 2 extra channels (yaw, speed) per step from every level's GMM head.
//! - **reachable lanes** (`token_sets`, `branch`): the ego's reachable lanes (filtered by its
//!   command) are encoded by the component's PointNet and join the fusion pass after the map
//!   tokens (every agent's context, or the lite's one shared context); at every level the
//!   component's lane cross-attention reads them for the ego's M queries (around the previous
//!   level's ego endpoints), and a per-level projection `decoder.branch_proj.{k}` adds its output
//!   to the ego's queries before the CrossTransformer (GameFormer has no fusion MLP to join).
//! - The curriculum (loss weights over training progress) and the command-masking schedule are
//!   the components' and the data's, unchanged: the ego keeps its command, the neighbours' own
//!   commands are visible with the scheduled probability (`train::gameformer`).

use ptr_core::prelude::*;

use super::config::GameFormerConfig;
use super::GameFormerOutput;
use crate::features::Command;
use crate::planning::{CenterAgents, ComponentConfig, LossView};
use crate::scenario::ObjectType;

/// `base` with every PTR component (module docs): Preset commands without command points,
/// reachable lanes, the collision and dynamics losses at the paper's weight 0.5 from 10/35 of
/// training on (as `models::ptr`).
pub fn ptr_gameformer(base: GameFormerConfig) -> GameFormerConfig {
    let mut components = crate::models::ptr::ptr_components();
    for c in &mut components.0 {
        if let ComponentConfig::Commands(x) = c {
            x.command_intention_points = false;
        }
    }
    GameFormerConfig { components, ..base }
}

/// The decoded agents of a batch, row `b * N + i` = agent i (0: the ego) of sample b: their types
/// and visible commands.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedAgents {
    pub types: Vec<ObjectType>,
    pub commands: Vec<Command>,
    agent_index: Vec<usize>,
    per_sample: usize,
}

/// The WOMD type of a GameFormer type column (`input.*[..., 8]`); row 0 (the ego, column 0) is a
/// vehicle.
pub fn column_type(value: f64, agent: usize) -> ObjectType {
    match (agent, value as i32) {
        (0, _) => ObjectType::Vehicle,
        (_, t) => ObjectType::from_i32(t).unwrap_or(ObjectType::Unset),
    }
}

impl DecodedAgents {
    /// `types` and `commands` of `B * N` rows (`n` agents per sample).
    pub fn new(types: Vec<ObjectType>, commands: Vec<Command>, n: usize) -> Self {
        assert_eq!(types.len(), commands.len(), "one command per decoded agent");
        let agent_index = (0..types.len()).map(|r| r % n.max(1)).collect();
        DecodedAgents {
            types,
            commands,
            agent_index,
            per_sample: n,
        }
    }

    /// Types from the inputs' last history step (`n` agents), every command Unknown.
    pub fn from_input<B: Backend>(input: &super::GameFormerInput<B>, n: usize) -> Self {
        let [b, t, c] = input.ego.dims();
        let nb = input.neighbors.dims()[1];
        let host = input.neighbors.to_vec_f64();
        let types: Vec<ObjectType> = (0..b * n)
            .map(|r| match r % n {
                0 => ObjectType::Vehicle,
                i => column_type(host[(((r / n) * nb + i - 1) * t + t - 1) * c + 8], i),
            })
            .collect();
        let commands = vec![Command::Unknown; types.len()];
        Self::new(types, commands, n)
    }

    /// The ego rows only (one per sample, agent index 0): the view of the ego's components
    /// (reachable lanes and their decoder branch).
    pub fn egos(&self) -> Self {
        let n = self.per_sample.max(1);
        DecodedAgents {
            types: self.types.iter().step_by(n).copied().collect(),
            commands: self.commands.iter().step_by(n).copied().collect(),
            agent_index: vec![0; self.types.len().div_ceil(n)],
            per_sample: 1,
        }
    }

    /// The seams' view of every decoded agent.
    pub fn center(&self) -> CenterAgents<'_> {
        CenterAgents {
            types: &self.types,
            commands: &self.commands,
            agent_index: &self.agent_index,
        }
    }
}

/// The ego's ground truth for the component losses, in the ego frame: `[B, T, 4]` and `[B, N, T,
/// 4]` (`x, y, vx, vy`) with validity.
pub struct EgoTargets<B: Backend> {
    pub ego_future: Tensor<B, 3>,
    pub ego_valid: BoolTensor<B, 2>,
    pub agents_future: Tensor<B, 4>,
    pub agents_valid: BoolTensor<B, 3>,
    /// The ego rows of a batch: types, commands, and agent index 0.
    types: Vec<ObjectType>,
    commands: Vec<Command>,
    zeros: Vec<usize>,
}

impl<B: Backend> EgoTargets<B> {
    /// From `gt [B, N, T, 5]` (`x, y, heading, vx, vy`), `valid [B, N, T]` and the egos' visible
    /// commands.
    pub fn new(gt: &Tensor<B, 4>, valid: &BoolTensor<B, 3>, commands: Vec<Command>) -> Self {
        let [b, n, t, _] = gt.dims();
        assert_eq!(commands.len(), b, "one command per ego");
        let agents_future = Tensor::cat(&[gt.narrow(3, 0, 2), gt.narrow(3, 3, 2)], 3);
        EgoTargets {
            ego_future: agents_future.narrow(1, 0, 1).reshape([b, t, 4]),
            ego_valid: valid.slice(&[0..b, 0..1, 0..t]).reshape([b, t]),
            agents_future,
            agents_valid: valid.slice(&[0..b, 0..n, 0..t]),
            types: vec![ObjectType::Vehicle; b],
            commands,
            zeros: vec![0; b],
        }
    }
}

/// The loss view of the ego's plan at every level (module docs): positions `[B, M, T, 2]`, extra
/// channels, scores, the ego's size and the agents' sizes and headings from the current states.
pub fn ego_loss_view<'a, B: Backend>(
    out: &GameFormerOutput<B>,
    targets: &'a EgoTargets<B>,
) -> LossView<'a, B> {
    let cur = &out.encoded.current;
    let b = cur.dims()[0];
    let n = targets.agents_future.dims()[1];
    let agents = cur.narrow(1, 0, n);
    let ego = |t: &Tensor<B, 5>| -> Tensor<B, 4> {
        let [_, _, m, s, e] = t.dims();
        t.narrow(1, 0, 1).reshape([b, m, s, e])
    };
    LossView {
        positions: out
            .levels
            .iter()
            .map(|l| ego(&l.interactions.narrow(4, 0, 2)))
            .collect(),
        extra: out
            .levels
            .iter()
            .map(|l| l.extra.as_ref().map(ego))
            .collect(),
        scores: out
            .levels
            .iter()
            .map(|l| {
                let m = l.scores.dims()[2];
                l.scores.narrow(1, 0, 1).reshape([b, m])
            })
            .collect(),
        center_size: agents.narrow(1, 0, 1).narrow(2, 5, 3).reshape([b, 3]),
        center_future: &targets.ego_future,
        center_future_valid: &targets.ego_valid,
        agents_future: &targets.agents_future,
        agents_future_valid: &targets.agents_valid,
        agents_size: agents.narrow(2, 5, 3),
        agents_heading: agents.narrow(2, 2, 1).reshape([b, n]),
        dt: 0.1,
        center: CenterAgents {
            types: &targets.types,
            commands: &targets.commands,
            agent_index: &targets.zeros,
        },
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::features::planning_sample::{build_planning_sample, PlanningConfig};
    use crate::models::gameformer::GameFormer;
    use crate::planning::{CommandsConfig, ComponentsConfig, ReachableLanesConfig};
    use crate::scenario::synth::{generate, SynthConfig};
    use crate::train::gameformer::{
        collate_planning, gameformer_loss, GameFormerBatch, LaneFeatures,
    };
    use crate::train::TrainContext;
    use ptr_backend_cpu::CpuBackend;
    use ptr_core::autodiff::Autodiff;
    use ptr_core::nn::{AutodiffModule, Module, Param, ParamVisitor, ParamVisitorMut};

    type B = CpuBackend<f32>;

    /// A small lite-shaped GameFormer (shared fusion) and the features it reads.
    pub(crate) fn small() -> (GameFormerConfig, PlanningConfig) {
        let cfg = GameFormerConfig {
            d_model: 32,
            n_heads: 4,
            d_ffn: 64,
            encoder_layers: 1,
            levels: 1,
            modes: 3,
            neighbors: 3,
            future_len: 20,
            map_points: 20,
            segment: 10,
            dropout: 0.0,
            shared_fusion: true,
            query_residual: true,
            kinematic_anchor: true,
            components: ComponentsConfig::default(),
        };
        let feats = PlanningConfig {
            num_neighbors: 3,
            future: 20,
            lanes_per_agent: 2,
            lane_points: 20,
            crosswalks_per_agent: 1,
            crosswalk_points: 20,
            ..PlanningConfig::default()
        };
        (cfg, feats)
    }

    /// Two samples of synthetic scenes with the ego's `command` (the neighbours' Unknown).
    pub(crate) fn batch(feats: &PlanningConfig, command: Command) -> GameFormerBatch {
        batch_with_lanes(feats, command, None)
    }

    /// [`batch`] with the egos' reachable lanes under the ego's `command` when `lanes` is given.
    pub(crate) fn batch_with_lanes(
        feats: &PlanningConfig,
        command: Command,
        lanes: Option<&LaneFeatures>,
    ) -> GameFormerBatch {
        let scenes: Vec<_> = (0..2).map(|i| generate(&SynthConfig::light(), i)).collect();
        let mut samples: Vec<_> = scenes
            .iter()
            .map(|s| build_planning_sample(s, 12, feats).unwrap())
            .collect();
        for s in &mut samples {
            s.ego_command = command;
        }
        let lanes: Option<Vec<_>> = lanes.map(|l| {
            scenes
                .iter()
                .zip(&samples)
                .map(|(sc, s)| l.ego_lanes(sc, s, feats))
                .collect()
        });
        let n = feats.num_neighbors + 1;
        let commands = (0..2 * n)
            .map(|r| {
                if r % n == 0 {
                    command
                } else {
                    Command::Unknown
                }
            })
            .collect();
        collate_planning(&samples, commands, lanes.as_deref())
    }

    fn params<Bk: Backend, M: Module<Bk>>(m: &M) -> Vec<(String, Vec<f64>)> {
        struct P(Vec<(String, Vec<f64>)>);
        impl<Bk: Backend> ParamVisitor<Bk> for P {
            fn param<const D: usize>(&mut self, path: &str, p: &Param<Bk, D>) {
                self.0.push((path.into(), p.val().to_vec_f64()));
            }
        }
        let mut v = P(Vec::new());
        m.visit("", &mut v);
        v.0
    }

    fn zero_components<Bk: Backend, M: Module<Bk>>(m: &mut M) {
        struct Z;
        impl<Bk: Backend> ParamVisitorMut<Bk> for Z {
            fn param<const D: usize>(&mut self, path: &str, p: &mut Param<Bk, D>) {
                if path.starts_with("components.") {
                    let z = p.val().zeros_like();
                    p.set(z);
                }
            }
        }
        m.visit_mut("", &mut Z);
    }

    fn commands_only(cfg: &GameFormerConfig) -> GameFormerConfig {
        GameFormerConfig {
            components: ComponentsConfig(vec![ComponentConfig::Commands(CommandsConfig {
                command_intention_points: false,
                ..CommandsConfig::default()
            })]),
            ..cfg.clone()
        }
    }

    fn levels(m: &GameFormer<B>, b: &GameFormerBatch) -> Vec<(Vec<f32>, Vec<f32>)> {
        let out = m.forward_agents(&b.input::<B>(&Default::default()), Some(&b.agents()));
        out.levels
            .iter()
            .map(|l| (l.interactions.to_vec_f32(), l.scores.to_vec_f32()))
            .collect()
    }

    /// Components off is GameFormer bit for bit: a component's parameters are drawn after the
    /// base model's (the same seed gives the same GameFormer weights), and with the command
    /// embedding zeroed the adapter's query path (expand, fold, add) gives every level's
    /// trajectories and scores exactly as the model without components.
    #[test]
    fn a_zeroed_command_component_is_gameformer_bit_for_bit() {
        let (cfg, feats) = small();
        let base: GameFormer<B> = cfg.init(&Default::default(), 3).unwrap();
        let mut cmd: GameFormer<B> = commands_only(&cfg).init(&Default::default(), 3).unwrap();
        let (pb, pc) = (params(&base), params(&cmd));
        assert_eq!(pc.len(), pb.len() + 1, "one command embedding more");
        assert!(pb.iter().all(|p| pc.contains(p)), "base weights differ");
        zero_components(&mut cmd);
        let b = batch(&feats, Command::LeftTurn);
        assert_eq!(levels(&base, &b), levels(&cmd, &b));
        // Not vacuous: the untouched component changes the output.
        let live: GameFormer<B> = commands_only(&cfg).init(&Default::default(), 3).unwrap();
        assert_ne!(levels(&base, &b), levels(&live, &b));
    }

    /// The ego's command reaches only the ego's queries: at level 0 (no interaction yet) the
    /// neighbours' rows are bit-identical under two ego commands and the ego's rows differ; from
    /// level 1 on the neighbours react to the ego's changed future.
    #[test]
    fn the_ego_command_conditions_the_ego_queries_only() {
        let (cfg, feats) = small();
        let m: GameFormer<B> = commands_only(&cfg).init(&Default::default(), 1).unwrap();
        let (l, r) = (
            levels(&m, &batch(&feats, Command::LeftTurn)),
            levels(&m, &batch(&feats, Command::RightTurn)),
        );
        let n = cfg.agents();
        let per_agent = l[0].0.len() / (2 * n);
        for (row, (a, b)) in l[0]
            .0
            .chunks(per_agent)
            .zip(r[0].0.chunks(per_agent))
            .enumerate()
        {
            if row % n == 0 {
                assert_ne!(a, b, "ego row {row} ignores its command");
            } else {
                assert_eq!(a, b, "neighbour row {row} sees the ego's command");
            }
        }
        assert_ne!(l[1], r[1], "level 1 does not react");
    }

    /// The reachable-lane component on the lite: the ego's lanes under two commands differ, and
    /// so do the ego's level-0 trajectories, while the neighbours' level-0 rows do not move only
    /// if their context lacks the lanes: in the shared pass every agent reads them, so they move
    /// too. The lane PointNet and the branch projections get gradients from the level-k loss.
    #[test]
    fn reachable_lanes_join_the_context_and_the_ego_queries_and_train() {
        type A = Autodiff<CpuBackend<f64>>;
        let (cfg, feats) = small();
        let with = GameFormerConfig {
            components: ComponentsConfig(vec![ComponentConfig::ReachableLanes(
                ReachableLanesConfig::default(),
            )]),
            ..cfg.clone()
        };
        let lanes = LaneFeatures::for_model(&with).expect("a lane component");
        let (left, right) = (
            batch_with_lanes(&feats, Command::LeftTurn, Some(&lanes)),
            batch_with_lanes(&feats, Command::RightTurn, Some(&lanes)),
        );
        let (ll, rl) = (left.lanes.as_ref().unwrap(), right.lanes.as_ref().unwrap());
        assert_ne!(ll.mask, rl.mask, "the command filter keeps the same lanes");
        let m: GameFormer<B> = with.init(&Default::default(), 4).unwrap();
        let base: GameFormer<B> = cfg.init(&Default::default(), 4).unwrap();
        assert!(
            params(&base).iter().all(|p| params(&m).contains(p)),
            "base weights differ"
        );
        let k = m.encoder.forward_with(
            &left.input::<B>(&Default::default()),
            &m.components,
            Some(&left.agents()),
        );
        assert_eq!(k.component_tokens.len(), 1);
        assert_eq!(k.component_tokens[0].feature.dims()[1], ll.mask.shape[1]);
        let (a, b) = (levels(&m, &left), levels(&m, &right));
        let per_agent = a[0].0.len() / (2 * cfg.agents());
        assert_ne!(
            a[0].0[..per_agent],
            b[0].0[..per_agent],
            "the ego ignores its lanes"
        );
        let t: GameFormer<A> = with.init(&Default::default(), 4).unwrap().require_grad();
        let out = t.forward_agents(&left.input::<A>(&Default::default()), Some(&left.agents()));
        let gt: Tensor<A, 4> = left.gt.to_tensor(&Default::default());
        let grads = crate::models::gameformer::loss::level_k_loss(&out.levels, &gt, None)
            .total
            .backward();
        let mut got = Vec::new();
        struct G<'a>(
            &'a ptr_core::autodiff::Gradients<CpuBackend<f64>>,
            &'a mut Vec<String>,
        );
        impl ParamVisitor<A> for G<'_> {
            fn param<const D: usize>(&mut self, path: &str, p: &Param<A, D>) {
                let g = p.val().grad(self.0).map(|g| g.to_vec_f64());
                if g.is_some_and(|g| g.iter().any(|v| *v != 0.0)) {
                    self.1.push(path.to_string());
                }
            }
        }
        t.visit("", &mut G(&grads, &mut got));
        for want in [
            "components.reachable_lanes.polyline_encoder",
            "decoder.branch_proj.0",
            "decoder.branch_proj.1",
        ] {
            assert!(
                got.iter().any(|p| p.starts_with(want)),
                "no gradient under {want}"
            );
        }
    }

    /// Every PTR component on GameFormer: off before the curriculum start (the total is the
    /// level-k loss), on after it at weight 0.5 each (the total is the weighted sum), finite, and
    /// the dynamics term trains the extra head channels (their output rows get a gradient).
    #[test]
    fn collision_and_dynamics_follow_the_curriculum_and_train() {
        type A = Autodiff<CpuBackend<f64>>;
        let (cfg, feats) = small();
        let ptr = ptr_gameformer(cfg.clone());
        let m: GameFormer<A> = ptr.init(&Default::default(), 2).unwrap().require_grad();
        let lanes = LaneFeatures::for_model(&ptr);
        let b = batch_with_lanes(&feats, Command::Straight, lanes.as_ref());
        let early = TrainContext::new(0, 0, 0, Some(100));
        let (total, s, _) = gameformer_loss(&m, &b, &early);
        assert_eq!(s["loss_collision/weight"], 0.0);
        assert_eq!(total.scalar_f64(), s["level_k_loss"]);
        let late = TrainContext::new(0, 0, 90, Some(100));
        let (total, s, _) = gameformer_loss(&m, &b, &late);
        let (col, dy) = (s["loss_collision"], s["loss_dynamics"]);
        assert!(col.is_finite() && dy.is_finite() && dy > 0.0, "{s:?}");
        assert_eq!(
            (s["loss_collision/weight"], s["loss_dynamics/weight"]),
            (0.5, 0.5)
        );
        let want = s["level_k_loss"] + 0.5 * col + 0.5 * dy;
        assert!(
            (total.scalar_f64() - want).abs() <= 1e-9 * want.abs(),
            "{s:?}"
        );
        let grads = total.backward();
        let w = &m.decoder.initial_stage.predictor.gaussian.layers[1]
            .1
            .weight;
        let g = w
            .val()
            .grad(&grads)
            .expect("head weight gradient")
            .to_vec_f64();
        let (rows, cols) = (w.val().dims()[0], w.val().dims()[1]);
        let period = 4 + crate::planning::dynamics::HEAD_CHANNELS;
        assert_eq!(rows, cfg.future_len * period);
        let extra: f64 = (0..rows)
            .filter(|r| r % period >= 4)
            .flat_map(|r| g[r * cols..(r + 1) * cols].iter().map(|v| v.abs()))
            .sum();
        assert!(extra > 0.0, "the dynamics channels get no gradient");
    }

    /// The lite's one fusion pass is every agent's context: the same `[K', d]` for each agent,
    /// `K' = A + N (S_l + S_c)` tokens.
    #[test]
    fn the_lite_shares_one_fusion_pass() {
        let (cfg, feats) = small();
        let m: GameFormer<B> = cfg.init(&Default::default(), 0).unwrap();
        let b = batch(&feats, Command::Unknown);
        let enc = m.encoder.forward(&b.input::<B>(&Default::default()));
        let [bs, n, k, d] = enc.encodings.dims();
        let seg = |pts: usize| pts / cfg.segment;
        assert_eq!(k, n + n * (2 * seg(20) + seg(20)));
        let v = enc.encodings.to_vec_f32();
        for s in 0..bs {
            let first = &v[s * n * k * d..(s * n + 1) * k * d];
            for i in 1..n {
                let row = &v[(s * n + i) * k * d..(s * n + i + 1) * k * d];
                assert_eq!(row, first, "sample {s} agent {i}");
            }
        }
    }

    /// Dropout masks follow the seed: the same seed twice gives the same training-mode output,
    /// another seed another one (exact resume reseeds every step).
    #[test]
    fn reseeding_fixes_the_dropout_masks() {
        let (mut cfg, feats) = small();
        cfg.dropout = 0.3;
        let mut m: GameFormer<B> = cfg.init(&Default::default(), 0).unwrap();
        let b = batch(&feats, Command::Unknown);
        m.reseed(5);
        let a = levels(&m, &b);
        m.reseed(5);
        assert_eq!(a, levels(&m, &b));
        m.reseed(6);
        assert_ne!(a, levels(&m, &b));
    }

    #[test]
    fn configs_name_their_components_and_refuse_what_is_not_wired() {
        let lite = GameFormerConfig::named("ptr-lite").unwrap();
        assert_eq!(lite.components.0.len(), 4);
        lite.validate().unwrap();
        assert!(GameFormerConfig::named("ptr-ptr-lite").is_none());
        let mut bad = GameFormerConfig::lite();
        bad.components = ComponentsConfig(vec![ComponentConfig::Commands(CommandsConfig {
            command_intention_points: false,
            ..CommandsConfig::with_strategy(crate::planning::CommandStrategy::OneHot)
        })]);
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("one_hot"), "{e}");
        // MTR's command points do not exist here: an error naming the field.
        bad.components = crate::models::ptr::ptr_components();
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("command_intention_points"), "{e}");
        let m: GameFormer<B> = GameFormerConfig::lite()
            .init(&Default::default(), 0)
            .unwrap();
        assert_eq!(m.num_params(), LITE_PARAMS);
    }

    /// Trainable values of [`GameFormerConfig::lite`].
    const LITE_PARAMS: usize = 2_154_075;
}

#[cfg(test)]
mod overfit {
    use super::tests::{batch, small};
    use super::*;
    use crate::train::gameformer::{gameformer_loss, gameformer_output_lr_groups};
    use crate::train::trainer::LrGroups;
    use crate::train::TrainContext;
    use ptr_backend_cpu::CpuBackend;
    use ptr_core::autodiff::Autodiff;
    use ptr_core::nn::AutodiffModule;
    use ptr_core::optim::{AdamW, AdamWConfig};

    /// The ego's best mode at the last level over 20 steps: its final-point error to the logged
    /// future of sample 0.
    fn ego_min_fde<Bk: Backend>(out: &GameFormerOutput<Bk>, gt: &[f64]) -> f64 {
        let l = out.levels.last().expect("a level");
        let [_, _, m, t, _] = l.interactions.dims();
        let tr = l.interactions.to_vec_f64();
        let g = (t - 1) * 5;
        (0..m)
            .map(|k| {
                let i = (k * t + t - 1) * 4;
                (tr[i] - gt[g]).hypot(tr[i + 1] - gt[g + 1])
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Trainability of the whole path (features, model, level-k loss, backward, AdamW with the
    /// output lr groups): on one batch, the ego's 2 s endpoint (4.6 m off in the untrained model,
    /// whose means start at the constant-velocity rollout: the lite's kinematic anchor; without it
    /// about 10 m) is learnt to under 0.5 m in 150 steps (measured 0.03 m; 0.12 m without the
    /// anchor, and 7.1 m without the groups: the heads' scale).
    #[test]
    fn one_batch_is_learnt_with_the_output_lr_groups() {
        type A = Autodiff<CpuBackend<f32>>;
        let (cfg, feats) = small();
        let mut m: super::super::GameFormer<A> =
            cfg.init(&Default::default(), 2).unwrap().require_grad();
        let b = batch(&feats, Command::Straight);
        let gt = b.gt.to_f64();
        let mut opt = AdamW::new(AdamWConfig::default());
        let groups = gameformer_output_lr_groups(&cfg, 20.0);
        let ctx = TrainContext::new(0, 0, 0, Some(150));
        let (_, _, out) = gameformer_loss(&m, &b, &ctx);
        let start = ego_min_fde(&out, &gt);
        for _ in 0..150 {
            let (total, _, _) = gameformer_loss(&m, &b, &ctx);
            let grads = total.backward();
            let snap = LrGroups::snapshot(&groups, &m);
            opt.step(1e-3, &mut m, &grads);
            snap.apply(&mut m);
        }
        let (_, _, out) = gameformer_loss(&m, &b, &ctx);
        let end = ego_min_fde(&out, &gt);
        assert!(
            start > 2.0 && end < 0.5,
            "ego min FDE {start:.2} -> {end:.2} m"
        );
    }
}
