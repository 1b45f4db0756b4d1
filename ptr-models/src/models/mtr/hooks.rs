//! MTR's adapter to the model-neutral planning components (`crate::planning`, DESIGN.md section
//! 6): it maps MTR's inputs, encoded scene and outputs to the seams' types. Where each seam
//! enters MTR:
//! - agent input channels: appended after the mask channel of the agent histories, before the
//!   agent PointNet (`encoder.rs`; its input layer is built wider by their count);
//! - token sets: concatenated after the agent and map tokens in the local-attention encoder;
//! - center feature: `center_objects_feature` after the encoder, before `in_proj_center_obj`;
//! - query initialisation: the content `C^0` (zeros) and the static intention points of 3.3;
//! - branch: per decoder layer, concatenated after the map branch into the query fusion MLP;
//! - head channels: after the 7 GMM channels of each step in the regression heads;
//! - losses: added to MTR's loss by the training step (`train::mtr`).
//!
//! [`NoHooks`] enables nothing; `Components` with an empty list is the same model bit for bit.

use ptr_core::nn::{Module, ParamVisitor, ParamVisitorMut};
use ptr_core::prelude::*;

use super::input::{MtrInput, MtrTargets};
use super::MtrOutput;
use crate::planning::{CenterAgents, ComponentInputs, LossView, PlanningComponent};

/// What MTR accepts as its component set: any planning component (usually
/// `planning::Components`, built from `MtrConfig::components`).
pub trait MtrHooks<B: Backend>: PlanningComponent<B> {}

impl<B: Backend, T: PlanningComponent<B>> MtrHooks<B> for T {}

/// No component: the base MTR.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoHooks;

impl<B: Backend> Module<B> for NoHooks {
    fn visit<V: ParamVisitor<B>>(&self, _: &str, _: &mut V) {}
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, _: &str, _: &mut V) {}
}

impl<B: Backend> PlanningComponent<B> for NoHooks {
    fn name(&self) -> &'static str {
        "none"
    }
}

/// The center agents of an MTR batch.
pub fn center_agents<B: Backend>(input: &MtrInput<B>) -> CenterAgents<'_> {
    CenterAgents {
        types: &input.center_types,
        commands: &input.center_commands,
        agent_index: &input.track_index_to_predict,
    }
}

/// The seams' view of an MTR batch.
pub fn component_inputs<'a, B: Backend>(
    input: &'a MtrInput<B>,
    device: &'a B::Device,
) -> ComponentInputs<'a, B> {
    let [_, no, t, _] = input.obj_trajs.dims();
    ComponentInputs {
        center: center_agents(input),
        num_agents: no,
        history_steps: t,
        reachable_lanes: input.reachable.as_ref().map(|(l, m, c)| (l, m, c)),
        device,
    }
}

/// Every agent's length, width, height at the current (last history) step, `[b, no, 3]`
/// (`obj_trajs` channels 3..6, `features::mtr_sample`).
pub fn agent_sizes<B: Backend>(input: &MtrInput<B>) -> Tensor<B, 3> {
    let [b, no, t, _] = input.obj_trajs.dims();
    input
        .obj_trajs
        .narrow(2, t - 1, 1)
        .narrow(3, 3, 3)
        .reshape([b, no, 3])
}

/// Every agent's heading at the current (last history) step, `[b, no]`: `atan2(sin, cos)` of the
/// heading channels of `obj_trajs` (the 6th and 5th from the end, `features::mtr_sample`; both 0,
/// hence heading 0, where the agent is not valid at that step).
pub fn agent_headings<B: Backend>(input: &MtrInput<B>) -> Tensor<B, 2> {
    let [b, no, t, c] = input.obj_trajs.dims();
    let sc = input.obj_trajs.narrow(2, t - 1, 1).narrow(3, c - 6, 2);
    sc.narrow(3, 0, 1)
        .atan2(&sc.narrow(3, 1, 1))
        .reshape([b, no])
}

/// The loss view of an MTR forward: positions and extra head channels of every layer, the center
/// agents' and every agent's ground-truth futures in the center agent's frame (MTR's features
/// already are), sizes and headings, dt 0.1 s.
pub fn loss_view<'a, B: Backend>(
    input: &'a MtrInput<B>,
    targets: &'a MtrTargets<B>,
    out: &MtrOutput<B>,
) -> LossView<'a, B> {
    let sizes = agent_sizes(input);
    let b = input.num_center();
    let idx: Vec<i64> = input
        .track_index_to_predict
        .iter()
        .flat_map(|&i| std::iter::repeat_n(i as i64, 3))
        .collect();
    let idx = IntTensor::from_vec(idx, [b, 1, 3], &sizes.device());
    let center_size = sizes.gather(1, &idx).reshape([b, 3]);
    LossView {
        positions: out.layers.iter().map(|l| l.trajs.narrow(3, 0, 2)).collect(),
        extra: out.layers.iter().map(|l| l.extra.clone()).collect(),
        scores: out.layers.iter().map(|l| l.scores.clone()).collect(),
        center_size,
        center_future: &targets.center_gt,
        center_future_valid: &targets.center_gt_mask,
        agents_future: &targets.obj_future,
        agents_future_valid: &targets.obj_future_mask,
        agents_size: sizes,
        agents_heading: agent_headings(input),
        dt: 0.1,
        center: center_agents(input),
    }
}
