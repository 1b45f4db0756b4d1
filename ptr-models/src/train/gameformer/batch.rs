//! GameFormer's batches (`train::gameformer`): collated open-loop planning samples of this
//! crate's pipeline (`features::planning_sample`), every agent's visible command, and the egos'
//! reachable lanes when the model has the lane component.

use ptr_core::prelude::*;
use ptr_core::record::HostTensor;
use rand::rngs::StdRng;
use rand::Rng;

use crate::features::commands::command_from_future;
use crate::features::gameformer_inputs::stack;
use crate::features::planning_sample::{future_states, PlanningConfig, PlanningSample};
use crate::features::reachable_lanes::{
    reachable_lanes_at, ReachableLaneConfig, ReachableLanes, LANE_FEATURE_DIM,
};
use crate::features::Command;
use crate::models::gameformer::planning::column_type;
use crate::models::gameformer::{DecodedAgents, GameFormerInput};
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
    (0..n)
        .map(|i| {
            if i == 0 {
                return s.ego_command;
            }
            let shown = rng.random::<f64>() < visible;
            let cur = s.neighbors.slice(&[i - 1, h - 1]);
            let ty = column_type(cur[c - 1] as f64, i);
            let fut = future_states(&s.gt_future_states, &s.gt_future_mask, i);
            let pose = (cur[0] as f64, cur[1] as f64, cur[2] as f64);
            command_from_future(&cfg.commands, ty, pose, &fut, !shown)
        })
        .collect()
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
