//! The model-neutral seams through which a planning component changes a query-based motion model
//! (DESIGN.md section 6, "The planning components"). Every method has an "off" default, so a
//! component implements only the seams it uses, and a model that enables none computes exactly
//! its base expressions.
//!
//! Where each seam enters a model (MTR's adapter: `models/mtr/hooks.rs`; any model with agent
//! tokens, a scene encoder and K decoder queries has the same places):
//! - [`PlanningComponent::agent_input_channels`]: extra per-step channels appended to every
//!   agent's history features before the agent encoder (early fusion; the encoder's input layer is
//!   built wider by their count);
//! - [`PlanningComponent::token_sets`]: extra token sets that join the scene encoder's attention
//!   beside the agent and map tokens; their encoded features come back to
//!   [`PlanningComponent::branch`];
//! - [`PlanningComponent::center_feature`]: rewrites the encoded feature `[b, d]` of each
//!   predicted (center) agent before the decoder reads it;
//! - [`PlanningComponent::init_queries`]: the decoder's initial query content `[b, k, d]` and
//!   static anchors `[b, k, 2]`;
//! - [`PlanningComponent::branch`]: an extra cross-attention branch per decoder layer (queries
//!   against a token set) whose output `[b, k, branch_width]` joins the query fusion;
//! - [`PlanningComponent::head_channels`]: extra per-step output channels of the regression head
//!   (yaw and speed for the dynamics loss), seen again in the [`LossView`];
//! - [`PlanningComponent::losses`]: extra loss terms over a [`LossView`] and the training context.

use ptr_core::nn::Module;
use ptr_core::prelude::*;
use rand::rngs::StdRng;

use crate::features::Command;
use crate::scenario::ObjectType;
use crate::train::TrainContext;

/// A set of encoder tokens: features `[b, n, d]`, positions `[b, n, 3]`, validity `[b, n]`.
#[derive(Clone, Debug)]
pub struct TokenSet<B: Backend> {
    pub feature: Tensor<B, 3>,
    pub pos: Tensor<B, 3>,
    pub valid: BoolTensor<B, 2>,
}

/// The predicted (center) agents of a batch, one per row `b`.
#[derive(Clone, Copy, Debug)]
pub struct CenterAgents<'a> {
    pub types: &'a [ObjectType],
    /// Each agent's visible command (`Unknown` when hidden).
    pub commands: &'a [Command],
    /// Each center agent's index among the batch row's agents (`no` axis).
    pub agent_index: &'a [usize],
}

/// What a component may read from the model's inputs (model-neutral).
#[derive(Clone, Copy, Debug)]
pub struct ComponentInputs<'a, B: Backend> {
    pub center: CenterAgents<'a>,
    /// Agents per row and history steps (the shape `[b, no, t]` of the agent histories).
    pub num_agents: usize,
    pub history_steps: usize,
    /// PTR's reachable lanes `[b, nl, p, c]`, mask `[b, nl, p]`, centers `[b, nl, 3]` when the
    /// batch has them.
    pub reachable_lanes: Option<(&'a Tensor<B, 4>, &'a BoolTensor<B, 3>, &'a Tensor<B, 3>)>,
    pub device: &'a B::Device,
}

/// The decoder's query initialisation: content `[b, k, d]` (MTR: zeros) and static anchors
/// `[b, k, 2]` (MTR: the type's intention points, agent frame).
#[derive(Clone, Debug)]
pub struct QueryInit<B: Backend> {
    pub content: Tensor<B, 3>,
    pub anchors: Tensor<B, 3>,
}

/// Inputs of an extra decoder branch at one layer.
pub struct BranchQuery<'a, B: Backend> {
    pub layer: usize,
    /// `[b, k, d]` query content entering the layer.
    pub content: &'a Tensor<B, 3>,
    /// `[b, k, d]` static query position (embedded anchors).
    pub query_pos: &'a Tensor<B, 3>,
    /// `[b, k, 2]` dynamic query center (the previous layer's endpoint).
    pub dynamic_center: &'a Tensor<B, 3>,
    /// This component's own token sets after the encoder (in the order `token_sets` gave them).
    pub tokens: &'a [TokenSet<B>],
    pub center: CenterAgents<'a>,
}

/// What an extra loss term sees: model-neutral tensors in each center agent's frame (the agent at
/// the origin heading along +x at the current step).
pub struct LossView<'a, B: Backend> {
    /// Per decoder layer: predicted positions `[b, k, t, 2]`.
    pub positions: Vec<Tensor<B, 4>>,
    /// Per decoder layer: this component's extra head channels `[b, k, t, e]` (None: it has none).
    pub extra: Vec<Option<Tensor<B, 4>>>,
    /// Per decoder layer: mode logits `[b, k]`.
    pub scores: Vec<Tensor<B, 2>>,
    /// `[b, 3]` length, width, height of each center agent.
    pub center_size: Tensor<B, 2>,
    /// `[b, t, 4]` `[x, y, vx, vy]` ground truth of the center agents, `[b, t]` validity.
    pub center_future: &'a Tensor<B, 3>,
    pub center_future_valid: &'a BoolTensor<B, 2>,
    /// `[b, no, t, 4]` every agent's ground-truth future (the center agent's own row included, at
    /// `center.agent_index`), `[b, no, t]` validity, `[b, no, 3]` sizes at the current step.
    pub agents_future: &'a Tensor<B, 4>,
    pub agents_future_valid: &'a BoolTensor<B, 3>,
    pub agents_size: Tensor<B, 3>,
    /// `[b, no]` every agent's heading at the current step (radians, center agent's frame; 0
    /// where the model's features have none).
    pub agents_heading: Tensor<B, 2>,
    /// Seconds between future steps (WOMD: 0.1).
    pub dt: f64,
    pub center: CenterAgents<'a>,
}

/// One extra loss term: its name in the logs, the unweighted value `[1]` and the weight it enters
/// the total with (its schedule at the current progress).
pub struct LossTerm<B: Backend> {
    pub name: String,
    pub value: Tensor<B, 1>,
    pub weight: f64,
}

/// A planning component: a module with its own config that changes a model through the seams.
pub trait PlanningComponent<B: Backend>: Module<B> + Clone + Send + Sync {
    /// The component's name (its config tag and its parameters' path segment).
    fn name(&self) -> &'static str;

    /// Extra channels per agent and history step appended before the agent encoder.
    fn agent_input_channels(&self) -> usize {
        0
    }
    /// `[b, no, t, agent_input_channels]` (called only when the count is not 0).
    fn agent_inputs(&self, inputs: &ComponentInputs<'_, B>) -> Option<Tensor<B, 4>> {
        let _ = inputs;
        None
    }

    /// How many token sets [`token_sets`](Self::token_sets) returns (fixed per component).
    fn num_token_sets(&self) -> usize {
        0
    }
    /// Token sets at the encoder width that join the scene encoder.
    fn token_sets(&self, inputs: &ComponentInputs<'_, B>) -> Vec<TokenSet<B>> {
        let _ = inputs;
        Vec::new()
    }

    /// The center agents' encoded features `[b, d]` as the decoder should read them.
    fn center_feature(&self, feature: Tensor<B, 2>, center: &CenterAgents<'_>) -> Tensor<B, 2> {
        let _ = center;
        feature
    }

    /// The decoder's initial queries (`init` holds the base model's, or the previous component's).
    fn init_queries(&self, init: QueryInit<B>, center: &CenterAgents<'_>) -> QueryInit<B> {
        let _ = center;
        init
    }

    /// Width of the extra decoder branch output (0: none). Fixed at construction.
    fn branch_width(&self) -> usize {
        0
    }
    /// `[b, k, branch_width]` at one decoder layer.
    fn branch(&self, query: &BranchQuery<'_, B>) -> Option<Tensor<B, 3>> {
        let _ = query;
        None
    }

    /// Extra per-step channels of the regression head (0: none). Fixed at construction.
    fn head_channels(&self) -> usize {
        0
    }

    /// Extra loss terms.
    fn losses(&self, view: &LossView<'_, B>, ctx: &TrainContext) -> Vec<LossTerm<B>> {
        let _ = (view, ctx);
        Vec::new()
    }

    /// Re-seeds every RNG of the component (dropout), in a fixed order.
    fn reseed(&mut self, rng: &mut StdRng) {
        let _ = rng;
    }
}
