//! GameFormer glue for the trainer (DESIGN.md sections 6 and 8; `reference/gameformer_dipp.md`
//! section 4): batches of open-loop planning samples (`features::planning_sample`, this crate's
//! own pipeline, not the official one with its quirks) at a random current step of each scene
//! ([`GameFormerSource`]), the training step (forward, the official `level_k_loss`, the planning
//! components' terms on the ego's plan), and the open-loop planning evaluation under the same
//! protocol and metrics as MTR / PTR (`train::planning_eval`), so all of them fill one table.
//!
//! Commands (teacher-student masking, paper "Learning Process"): the ego always sees its own
//! command (the planning task); each neighbour's own command (from its logged future, in its own
//! frame) is visible with the schedule's probability at the batch's progress. Evaluation shows
//! the ego's command and hides the neighbours' (the planning protocol).

use std::collections::BTreeMap;
use std::sync::Arc;

use ptr_core::prelude::*;
use ptr_core::record::HostTensor;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::context::TrainContext;
use super::device::module_device;
use super::planning_eval::{planning_views, PlanningEvaluation};
use super::source::{BatchSource, Loaded, SkippedScene};
use super::trainer::TrainModel;
use crate::features::batch::{batch_rng, epoch_batches, LoaderConfig, PrefetchLoader};
use crate::features::commands::{command_from_future, FutureState};
use crate::features::planning_sample::{build_planning_sample, PlanningConfig, PlanningSample};
use crate::features::reachable_lanes::{
    reachable_lanes_at, ReachableLaneConfig, ReachableLanes, LANE_FEATURE_DIM,
};
use crate::features::Command;
use crate::metrics::planning::{
    evaluate_instance, scenario_instance, select_agents, PlanningAccumulator, PLAN_STEPS,
};
use crate::models::gameformer::loss::level_k_loss;
use crate::models::gameformer::planning::{column_type, ego_loss_view, EgoTargets};
use crate::models::gameformer::{DecodedAgents, GameFormer, GameFormerInput, GameFormerOutput};
use crate::planning::{CommandVisibility, PlanningComponent};
use crate::scenario::Scenario;

/// Collated planning samples (host tensors; `N` agents = ego + neighbours).
#[derive(Clone, Debug)]
pub struct GameFormerBatch {
    /// `"{scenario id}@{t}"` per sample.
    pub ids: Vec<String>,
    pub ego: HostTensor,
    pub neighbors: HostTensor,
    pub map_lanes: HostTensor,
    pub map_crosswalks: HostTensor,
    /// `[B, N, T, 5]` and its validity `[B, N, T]` (1 / 0).
    pub gt: HostTensor,
    pub gt_valid: HostTensor,
    /// `B * N` visible commands (row `b * N + i`).
    pub commands: Vec<Command>,
    /// `B * N` agent types.
    pub types: Vec<crate::scenario::ObjectType>,
    /// The egos' reachable lanes, when the model has the lane component.
    pub lanes: Option<EgoLanes>,
}

/// The egos' reachable lanes of a batch, padded to the most lanes of a sample (at least 1):
/// `[B, Nl, P, 9]`, mask `[B, Nl, P]` (1 / 0), centers `[B, Nl, 3]`, ego frame.
#[derive(Clone, Debug)]
pub struct EgoLanes {
    pub polylines: HostTensor,
    pub mask: HostTensor,
    pub center: HostTensor,
}

impl EgoLanes {
    pub fn stack(lanes: &[ReachableLanes]) -> Self {
        let nl = lanes.iter().map(|l| l.len()).max().unwrap_or(0).max(1);
        let p = lanes.first().map_or(1, |l| l.polylines.shape[1]);
        let c = LANE_FEATURE_DIM;
        let (mut poly, mut mask, mut center) = (Vec::new(), Vec::new(), Vec::new());
        for l in lanes {
            let pad = nl - l.len();
            poly.extend(
                l.polylines
                    .data
                    .iter()
                    .copied()
                    .chain(std::iter::repeat_n(0.0, pad * p * c)),
            );
            mask.extend(
                l.mask
                    .data
                    .iter()
                    .copied()
                    .chain(std::iter::repeat_n(0.0, pad * p)),
            );
            center.extend(
                l.center
                    .data
                    .iter()
                    .copied()
                    .chain(std::iter::repeat_n(0.0, pad * 3)),
            );
        }
        let b = lanes.len();
        EgoLanes {
            polylines: HostTensor::f32(vec![b, nl, p, c], poly),
            mask: HostTensor::f32(vec![b, nl, p], mask),
            center: HostTensor::f32(vec![b, nl, 3], center),
        }
    }
}

/// What the lane component needs of the features: the lane search and whether the ego's
/// command filters its lanes.
#[derive(Clone, Debug, PartialEq)]
pub struct LaneFeatures {
    pub search: ReachableLaneConfig,
    pub filter_by_command: bool,
}

impl LaneFeatures {
    /// The lane features `cfg`'s components read (None: no lane component).
    pub fn for_model(cfg: &crate::models::gameformer::GameFormerConfig) -> Option<Self> {
        cfg.components.reachable_lanes().map(|r| LaneFeatures {
            search: ReachableLaneConfig::default(),
            filter_by_command: r.filter_by_command,
        })
    }

    /// The ego's reachable lanes at the sample's step (filtered by its command, which the ego
    /// always sees).
    pub fn ego_lanes(
        &self,
        scenario: &Scenario,
        s: &PlanningSample,
        cfg: &PlanningConfig,
    ) -> ReachableLanes {
        let graph = crate::features::lane_graph::LaneGraph::new(scenario);
        let sdc = s.track_indices[0].unwrap_or(0);
        let cmd = self.filter_by_command.then_some(s.ego_command);
        reachable_lanes_at(
            scenario,
            s.timestep,
            &graph,
            sdc,
            cmd,
            &self.search,
            &cfg.commands,
        )
    }
}

impl GameFormerBatch {
    pub fn len(&self) -> usize {
        self.ids.len()
    }
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// The model's input tensors on `device`.
    pub fn input<B: Backend>(&self, device: &B::Device) -> GameFormerInput<B> {
        GameFormerInput {
            ego: self.ego.to_tensor(device),
            neighbors: self.neighbors.to_tensor(device),
            map_lanes: self.map_lanes.to_tensor(device),
            map_crosswalks: self.map_crosswalks.to_tensor(device),
            reachable_lanes: self.lanes.as_ref().map(|l| {
                let mask: Tensor<B, 3> = l.mask.to_tensor(device);
                (
                    l.polylines.to_tensor(device),
                    mask.greater_elem(0.5),
                    l.center.to_tensor(device),
                )
            }),
        }
    }

    /// The decoded agents' types and visible commands.
    pub fn agents(&self) -> DecodedAgents {
        let n = self.gt.shape[1];
        DecodedAgents::new(self.types.clone(), self.commands.clone(), n)
    }
}

/// Each agent's command from its own logged future (in its own current pose; `features::commands`):
/// the ego's always, a neighbour's with probability `visible` (else Unknown).
pub fn sample_commands(
    s: &PlanningSample,
    cfg: &PlanningConfig,
    visible: f64,
    rng: &mut StdRng,
) -> Vec<Command> {
    let n = s.gt_future_states.shape[0];
    let (h, c) = (s.ego.shape[0], s.ego.shape[1]);
    let f = s.gt_future_states.shape[1];
    (0..n)
        .map(|i| {
            if i == 0 {
                return s.ego_command;
            }
            let shown = rng.random::<f64>() < visible;
            let cur = s.neighbors.slice(&[i - 1, h - 1]);
            let ty = column_type(cur[c - 1] as f64, i);
            let fut: Vec<FutureState> = (0..f)
                .map(|k| {
                    let g = s.gt_future_states.slice(&[i, k]);
                    FutureState {
                        x: g[0] as f64,
                        y: g[1] as f64,
                        heading: g[2] as f64,
                        vx: g[3] as f64,
                        vy: g[4] as f64,
                        valid: s.gt_future_mask.get(&[i, k]) > 0.0,
                    }
                })
                .collect();
            let pose = (cur[0] as f64, cur[1] as f64, cur[2] as f64);
            command_from_future(&cfg.commands, ty, pose, &fut, !shown)
        })
        .collect()
}

fn stack(
    samples: &[PlanningSample],
    f: impl Fn(&PlanningSample) -> &crate::features::array::Array,
) -> HostTensor {
    let mut shape = vec![samples.len()];
    shape.extend_from_slice(&f(&samples[0]).shape);
    HostTensor::f32(
        shape,
        samples
            .iter()
            .flat_map(|s| f(s).data.iter().copied())
            .collect(),
    )
}

/// Type columns outside GameFormer's 4-row type embedding (WOMD `Other` = 4) become 0 (unset).
fn clamp_types(t: &mut HostTensor) {
    if let ptr_core::record::HostData::F32(v) = &mut t.data {
        for row in v.chunks_exact_mut(9) {
            if !(0.0..4.0).contains(&row[8]) {
                row[8] = 0.0;
            }
        }
    }
}

/// Stacks samples (non-empty) with their commands (`B * N`) and the egos' lanes.
pub fn collate_planning(
    samples: &[PlanningSample],
    commands: Vec<Command>,
    lanes: Option<&[ReachableLanes]>,
) -> GameFormerBatch {
    let mut neighbors = stack(samples, |s| &s.neighbors);
    clamp_types(&mut neighbors);
    let n = samples[0].gt_future_states.shape[0];
    let h = samples[0].ego.shape[0];
    let types = samples
        .iter()
        .flat_map(|s| {
            (0..n).map(move |i| match i {
                0 => column_type(0.0, 0),
                _ => column_type(s.neighbors.slice(&[i - 1, h - 1])[8] as f64, i),
            })
        })
        .collect();
    GameFormerBatch {
        ids: samples
            .iter()
            .map(|s| format!("{}@{}", s.scenario_id, s.timestep))
            .collect(),
        ego: stack(samples, |s| &s.ego),
        neighbors,
        map_lanes: stack(samples, |s| &s.map_lanes),
        map_crosswalks: stack(samples, |s| &s.map_crosswalks),
        gt: stack(samples, |s| &s.gt_future_states),
        gt_valid: stack(samples, |s| &s.gt_future_mask),
        commands,
        types,
        lanes: lanes.map(EgoLanes::stack),
    }
}

/// The training loss of GameFormer (and PTR-GameFormer): `level_k_loss` plus the components'
/// terms on the ego's plan, each weighted by its schedule (a term scheduled off is left out).
pub fn gameformer_loss<B: Backend>(
    model: &GameFormer<B>,
    batch: &GameFormerBatch,
    ctx: &TrainContext,
) -> (Tensor<B, 1>, BTreeMap<String, f64>, GameFormerOutput<B>) {
    let device = module_device(model);
    let input = batch.input::<B>(&device);
    let agents = batch.agents();
    let out = model.forward_agents(&input, Some(&agents));
    let gt: Tensor<B, 4> = batch.gt.to_tensor(&device);
    let l = level_k_loss(&out.levels, &gt, None);
    let mut scalars = BTreeMap::new();
    for (k, lv) in l.levels.iter().enumerate() {
        scalars.insert(format!("level{k}/imitation"), lv.il.scalar_f64());
        if let Some(i) = &lv.inter {
            scalars.insert(format!("level{k}/interaction"), i.scalar_f64());
        }
    }
    scalars.insert("level_k_loss".into(), l.total.scalar_f64());
    let mut total = l.total;
    if !model.components.is_empty() {
        let valid: Tensor<B, 3> = batch.gt_valid.to_tensor(&device);
        let n = batch.gt.shape[1];
        let egos = batch.commands.iter().step_by(n).copied().collect();
        let targets = EgoTargets::new(&gt, &valid.greater_elem(0.5), egos);
        let view = ego_loss_view(&out, &targets);
        for term in model.components.losses(&view, ctx) {
            scalars.insert(term.name.clone(), term.value.scalar_f64());
            scalars.insert(format!("{}/weight", term.name), term.weight);
            if term.weight != 0.0 {
                total = total.add(&term.value.mul_scalar(term.weight));
            }
        }
    }
    scalars.insert("loss".into(), total.scalar_f64());
    (total, scalars, out)
}

impl<B: AutodiffBackend> TrainModel<B> for GameFormer<B> {
    type Batch = GameFormerBatch;

    fn train_loss(
        &self,
        batch: &GameFormerBatch,
        ctx: &TrainContext,
    ) -> (Tensor<B, 1>, BTreeMap<String, f64>) {
        let (total, scalars, _) = gameformer_loss(self, batch, ctx);
        (total, scalars)
    }

    fn reseed(&mut self, seed: u64) {
        GameFormer::reseed(self, seed);
    }

    fn num_scenes(batch: &GameFormerBatch) -> usize {
        batch.len()
    }

    fn describe(batch: &GameFormerBatch) -> String {
        format!("{} samples: {}", batch.len(), batch.ids.join(", "))
    }

    fn config_json(&self) -> String {
        serde_json::to_string_pretty(&self.config).unwrap_or_default()
    }
}

/// A batch none of whose scenes gave a planning sample.
#[derive(Debug, thiserror::Error)]
#[error("no scene of batch {batch} (epoch {epoch}) gave a planning sample: {}", list(.failures))]
pub struct GameFormerBatchError {
    pub epoch: u64,
    pub batch: usize,
    pub failures: Vec<SkippedScene>,
}

fn list(v: &[SkippedScene]) -> String {
    v.iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>()
        .join("; ")
}

/// Batches over in-memory scenarios: a seeded shuffle per epoch, one sample per scene at a
/// current step drawn from the scene's valid range (`history - 1 ..= len - 1 - future`), built on
/// worker threads; scenes without a sample are dropped from their batch and listed.
pub struct GameFormerSource {
    pub scenarios: Arc<Vec<Scenario>>,
    pub sample: Arc<PlanningConfig>,
    pub loader: LoaderConfig,
    /// The neighbours' command visibility over training (None: every command Unknown but the
    /// ego's).
    pub visibility: Option<CommandVisibility>,
    /// The egos' reachable lanes (the lane component's input).
    pub lanes: Option<LaneFeatures>,
}

/// The batch `b` of `epoch` (scenes `idx`) with neighbour commands visible with probability
/// `visible`.
pub fn make_planning_batch(
    scenarios: &[Scenario],
    (cfg, lane_cfg): (&PlanningConfig, Option<&LaneFeatures>),
    idx: &[usize],
    visible: f64,
    seed: u64,
    (epoch, b): (u64, usize),
) -> Result<Loaded<GameFormerBatch>, GameFormerBatchError> {
    let mut rng = batch_rng(seed, epoch, b);
    let (mut samples, mut commands, mut skipped) = (Vec::new(), Vec::new(), Vec::new());
    let mut lanes = Vec::new();
    for &i in idx {
        let s = &scenarios[i];
        let len = s.tracks.first().map_or(0, |t| t.states.len());
        let lo = cfg.history.saturating_sub(1);
        let built = if len < cfg.history + cfg.future {
            Err(format!(
                "{len} steps, a planning sample needs {} history and {} future steps",
                cfg.history, cfg.future
            ))
        } else {
            let t = rng.random_range(lo..len - cfg.future);
            build_planning_sample(s, t, cfg).map_err(|e| e.to_string())
        };
        match built {
            Ok(x) => {
                commands.extend(sample_commands(&x, cfg, visible, &mut rng));
                if let Some(l) = lane_cfg {
                    lanes.push(l.ego_lanes(s, &x, cfg));
                }
                samples.push(x);
            }
            Err(reason) => skipped.push(SkippedScene {
                scenario_id: s.scenario_id.clone(),
                reason,
            }),
        }
    }
    if samples.is_empty() {
        return Err(GameFormerBatchError {
            epoch,
            batch: b,
            failures: skipped,
        });
    }
    Ok(Loaded {
        batch: collate_planning(&samples, commands, lane_cfg.map(|_| &lanes[..])),
        skipped,
    })
}

impl BatchSource<GameFormerBatch> for GameFormerSource {
    type Error = GameFormerBatchError;

    fn num_batches(&self, epoch: u64) -> usize {
        epoch_batches(self.scenarios.len(), &self.loader, epoch).len()
    }

    fn batches(
        &self,
        ctx: &TrainContext,
        start: usize,
    ) -> Box<dyn Iterator<Item = Result<Loaded<GameFormerBatch>, GameFormerBatchError>> + '_> {
        let epoch = ctx.epoch;
        let all = epoch_batches(self.scenarios.len(), &self.loader, epoch);
        let rest: Arc<Vec<Vec<usize>>> = Arc::new(all.into_iter().skip(start).collect());
        let visible: Vec<f64> = (0..rest.len())
            .map(|i| {
                self.visibility
                    .as_ref()
                    .map_or(0.0, |v| v.visible.at(ctx.ahead(i as u64).progress))
            })
            .collect();
        let (sc, cfg, seed) = (
            self.scenarios.clone(),
            self.sample.clone(),
            self.loader.seed,
        );
        let lanes = self.lanes.clone();
        Box::new(PrefetchLoader::new(
            rest.len(),
            self.loader.workers,
            self.loader.prefetch,
            move |i| {
                let feats = (&*cfg, lanes.as_ref());
                make_planning_batch(&sc, feats, &rest[i], visible[i], seed, (epoch, start + i))
            },
        ))
    }
}

/// The best-scored mode's first `PLAN_STEPS` means of agent `i` of sample `b` at the last level
/// (`traj [B, N, M, T, 4]`, `scores [B, N, M]` as host vectors).
fn best_mean(
    traj: &[f64],
    scores: &[f64],
    [n, m, t]: [usize; 3],
    b: usize,
    i: usize,
) -> Vec<[f64; 2]> {
    let row = &scores[(b * n + i) * m..(b * n + i + 1) * m];
    let (k, _) = crate::models::gameformer::loss::best_and_gap(row, false);
    let base = ((b * n + i) * m + k) * t * 4;
    (0..t.min(PLAN_STEPS))
        .map(|s| [traj[base + s * 4], traj[base + s * 4 + 1]])
        .collect()
}

/// The open-loop planning metrics of `model` on `scenarios` under the protocol of
/// `train::planning_eval` (the SDC with its command, the neighbours' commands hidden; the plan is
/// the ego's best-scored mode at the last level, each neighbour's prediction its best-scored mode).
pub fn evaluate_gameformer_planning<B: Backend>(
    model: &GameFormer<B>,
    scenarios: &[Scenario],
    batch_size: usize,
) -> PlanningEvaluation {
    let mut m = model.clone();
    m.set_training(false);
    let device = module_device(&m);
    let cfg = PlanningConfig::default();
    let lane_cfg = LaneFeatures::for_model(&m.config);
    let (views, mut skipped) = planning_views(scenarios);
    let mut acc = PlanningAccumulator::default();
    let mut rng = StdRng::seed_from_u64(0);
    for chunk in views.chunks(batch_size.max(1)) {
        let (mut samples, mut commands, mut kept) = (Vec::new(), Vec::new(), Vec::new());
        let mut lanes = Vec::new();
        for (si, t, view) in chunk {
            match build_planning_sample(&scenarios[*si], *t, &cfg) {
                Ok(s) => {
                    commands.extend(sample_commands(&s, &cfg, 0.0, &mut rng));
                    if let Some(l) = &lane_cfg {
                        lanes.push(l.ego_lanes(&scenarios[*si], &s, &cfg));
                    }
                    samples.push(s);
                    kept.push((*si, *t, view.scenario_id.clone()));
                }
                Err(e) => skipped.push(SkippedScene {
                    scenario_id: view.scenario_id.clone(),
                    reason: e.to_string(),
                }),
            }
        }
        if samples.is_empty() {
            continue;
        }
        let batch = collate_planning(&samples, commands, lane_cfg.as_ref().map(|_| &lanes[..]));
        let out = no_grad(|| m.forward_agents(&batch.input::<B>(&device), Some(&batch.agents())));
        let last = out.levels.last().expect("level 0 exists");
        let [_, n, modes, t, _] = last.interactions.dims();
        let traj = last.interactions.to_vec_f64();
        let scores = last.scores.to_vec_f64();
        for (b, ((si, step, id), s)) in kept.iter().zip(&samples).enumerate() {
            let scene = &scenarios[*si];
            let result = select_agents(scene, *step).and_then(|(_, frame, neighbours)| {
                let [ox, oy, oh] = s.origin;
                let (c, sn) = (oh.cos(), oh.sin());
                let to_frame =
                    |p: [f64; 2]| frame.point(ox + c * p[0] - sn * p[1], oy + sn * p[0] + c * p[1]);
                let plan = best_mean(&traj, &scores, [n, modes, t], b, 0)
                    .into_iter()
                    .map(to_frame)
                    .collect();
                let preds = neighbours
                    .iter()
                    .map(|tr| {
                        s.track_indices
                            .iter()
                            .position(|r| *r == Some(*tr))
                            .filter(|&i| i > 0 && i < n)
                            .map_or_else(Vec::new, |i| {
                                best_mean(&traj, &scores, [n, modes, t], b, i)
                                    .into_iter()
                                    .map(to_frame)
                                    .collect()
                            })
                    })
                    .collect();
                scenario_instance(scene, *step, plan, Some(preds))
                    .and_then(|inst| evaluate_instance(&inst))
            });
            match result {
                Ok(x) => acc.add(&x),
                Err(e) => skipped.push(SkippedScene {
                    scenario_id: id.clone(),
                    reason: e.to_string(),
                }),
            }
        }
    }
    PlanningEvaluation {
        report: acc.report(),
        skipped,
    }
}

/// Writes `<stem>_level{k}.png` for every decoding level of the planning view of `scene` at step
/// `t`: the ego's modes (its plan the best-scored) and every decoded neighbour's modes at that
/// level, world frame; the ego sees its command, the neighbours none. Returns the files written.
pub fn draw_gameformer_levels<B: Backend>(
    model: &GameFormer<B>,
    scene: &Scenario,
    t: usize,
    stem: &std::path::Path,
) -> Result<Vec<std::path::PathBuf>, super::mtr_diagnostics::DrawError> {
    use crate::viz::{build_scene, PredictedModes, SceneOptions};
    let not = |reason: String| super::mtr_diagnostics::DrawError::NotFeaturised {
        scenario_id: scene.scenario_id.clone(),
        reason,
    };
    let view = super::planning_eval::planning_view(scene, t).map_err(|e| not(e.to_string()))?;
    let cfg = PlanningConfig::default();
    let s = build_planning_sample(&view, t, &cfg).map_err(|e| not(e.to_string()))?;
    let commands = sample_commands(&s, &cfg, 0.0, &mut StdRng::seed_from_u64(0));
    let lanes = LaneFeatures::for_model(&model.config).map(|l| vec![l.ego_lanes(scene, &s, &cfg)]);
    let batch = collate_planning(std::slice::from_ref(&s), commands, lanes.as_deref());
    let mut m = model.clone();
    m.set_training(false);
    let device = module_device(&m);
    let out = no_grad(|| m.forward_agents(&batch.input::<B>(&device), Some(&batch.agents())));
    let [ox, oy, oh] = s.origin;
    let (c, sn) = (oh.cos(), oh.sin());
    let mut written = Vec::new();
    for (k, level) in out.levels.iter().enumerate() {
        let [_, n, modes, steps, _] = level.interactions.dims();
        let traj = level.interactions.to_vec_f64();
        let scores = level.scores.to_vec_f32();
        let predictions = (0..n)
            .filter_map(|i| {
                let track = s.track_indices.get(i).copied().flatten()?;
                let trajectories = (0..modes)
                    .map(|j| {
                        let base = (i * modes + j) * steps * 4;
                        (0..steps)
                            .map(|q| {
                                let (x, y) = (traj[base + q * 4], traj[base + q * 4 + 1]);
                                (ox + c * x - sn * y, oy + sn * x + c * y)
                            })
                            .collect()
                    })
                    .collect();
                Some(PredictedModes {
                    track_index: track,
                    trajectories,
                    scores: scores[i * modes..(i + 1) * modes].to_vec(),
                })
            })
            .collect();
        let opts = SceneOptions {
            focus_track: s.track_indices[0],
            predictions,
            ..SceneOptions::default()
        };
        let path = std::path::PathBuf::from(format!("{}_level{k}.png", stem.display()));
        crate::viz::save(&build_scene(&view, &opts), &path)?;
        written.push(path);
    }
    Ok(written)
}

/// Learning-rate groups that train the rows of every level's GMM head output layer
/// (`gaussian.3`) that emit metres, `mu_x` and `mu_y` of each step (and the dynamics component's
/// speed channel), at `factor` times the learning rate: the same short-run measure, for the same
/// reason, as `train::mtr::mtr_output_lr_groups` (the means are tens of metres from unit-scale
/// features, and under Adam a weight moves about `lr` per step). The period of the rows is
/// `4 + e` with the components' `e` extra channels.
pub fn gameformer_output_lr_groups(
    cfg: &crate::models::gameformer::GameFormerConfig,
    factor: f64,
) -> Vec<super::trainer::LrGroup> {
    use crate::planning::{dynamics, ComponentConfig};
    let (mut period, mut rows) = (4, vec![0, 1]);
    for c in &cfg.components.0 {
        if let ComponentConfig::Dynamics(_) = c {
            rows.push(period + dynamics::SPEED_CHANNEL);
        }
        period += c.head_channels();
    }
    let group = |prefix: String| super::trainer::LrGroup {
        prefix,
        factor,
        row_period: period,
        rows: rows.clone(),
    };
    std::iter::once("decoder.initial_stage.predictor.gaussian.3.".to_string())
        .chain(
            (0..cfg.levels).map(|k| format!("decoder.interaction_stage.{k}.decoder.gaussian.3.")),
        )
        .map(group)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::gameformer::planning::ptr_gameformer;
    use crate::models::gameformer::GameFormerConfig;
    use crate::train::trainer::LrGroups;
    use ptr_backend_cpu::CpuAutodiff;
    use ptr_core::nn::Module;

    /// The groups name every level's GMM output layer of the built model (weight and bias), and
    /// their row period divides its rows: `4` per step without components, `4 + 2` with the
    /// dynamics channels, whose speed row (5) takes the factor beside `mu_x`, `mu_y`.
    #[test]
    fn output_lr_groups_match_every_level_head() {
        for cfg in [
            GameFormerConfig::lite(),
            ptr_gameformer(GameFormerConfig::lite()),
        ] {
            let groups = gameformer_output_lr_groups(&cfg, 20.0);
            let m: GameFormer<CpuAutodiff<f32>> = cfg.init(&Default::default(), 0).unwrap();
            let snap = LrGroups::snapshot(&groups, &m);
            assert_eq!(
                snap.paths().len(),
                2 * (cfg.levels + 1),
                "{:?}",
                snap.paths()
            );
            let dyn_on = !cfg.components.is_empty();
            let (period, rows) = if dyn_on {
                (6, vec![0, 1, 5])
            } else {
                (4, vec![0, 1])
            };
            for g in &groups {
                assert_eq!((g.row_period, &g.rows), (period, &rows));
            }
            for (p, dims) in m.param_shapes() {
                if p.contains("gaussian.3.") {
                    assert_eq!(dims[0], cfg.future_len * period, "{p}");
                }
            }
        }
    }

    /// A scene too short for a planning sample is dropped from its batch and named; a batch of
    /// only such scenes is an error naming the batch and the scene. Batches are deterministic in
    /// (seed, epoch, batch), the ego's command is always visible, and the egos' lanes come with
    /// the samples when the model reads them.
    #[test]
    fn batches_drop_short_scenes_and_repeat_exactly() {
        use crate::scenario::synth::{generate_dataset, SynthConfig};
        let mut scenes = generate_dataset(&SynthConfig::default(), 2, 40);
        for t in &mut scenes[1].tracks {
            t.states.truncate(30);
        }
        let cfg = PlanningConfig::default();
        let lanes = LaneFeatures::for_model(&ptr_gameformer(GameFormerConfig::lite())).unwrap();
        let feats = (&cfg, Some(&lanes));
        let b = make_planning_batch(&scenes, feats, &[0, 1], 1.0, 0, (0, 0)).unwrap();
        assert_eq!(b.batch.len(), 1);
        let l = b.batch.lanes.as_ref().expect("the egos' lanes");
        assert_eq!(
            (l.polylines.shape[0], l.polylines.shape[3]),
            (1, LANE_FEATURE_DIM)
        );
        assert_eq!(b.skipped[0].scenario_id, scenes[1].scenario_id);
        let again = make_planning_batch(&scenes, feats, &[0, 1], 1.0, 0, (0, 0)).unwrap();
        assert_eq!(b.batch.ids, again.batch.ids);
        assert_eq!(b.batch.gt, again.batch.gt);
        assert_ne!(b.batch.commands[0], Command::Unknown);
        let e = make_planning_batch(&scenes, (&cfg, None), &[1], 1.0, 0, (3, 7)).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("batch 7") && msg.contains("epoch 3"), "{msg}");
        assert!(msg.contains(&scenes[1].scenario_id), "{msg}");
    }
}
