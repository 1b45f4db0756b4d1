//! The seams through which later components (PTR's commands, reachable lanes, collision and
//! dynamics losses; DESIGN.md section 6) plug into MTR without forking it. A hook set is a module
//! (its parameters live under `extensions.` in the model's paths). [`NoHooks`] enables none, and
//! every default method returns "nothing", so `Mtr<B, NoHooks>` is exactly the base model: the
//! default code paths are the same expressions as without the seams (a test compares outputs).

use std::collections::BTreeMap;

use ptr_core::nn::{Module, ParamVisitor, ParamVisitorMut};
use ptr_core::prelude::*;

use super::encoder::{EncodedScene, TokenSet};
use super::input::{MtrInput, MtrTargets};
use super::MtrOutput;

/// What a query-initialisation hook returns: the static intention points `[b, k, 2]` (the first
/// dynamic query center and the source of the query position) and the initial query content
/// `[b, k, d]` (MTR: zeros).
pub struct QueryInit<B: Backend> {
    pub intention_points: Tensor<B, 3>,
    pub query_content: Tensor<B, 3>,
}

/// Inputs of an extra decoder branch at one layer.
pub struct BranchInput<'a, B: Backend> {
    pub layer: usize,
    /// `[b, k, d]` query content entering the layer.
    pub query_content: &'a Tensor<B, 3>,
    /// `[b, k, d]` static intention query (query position).
    pub intention_query: &'a Tensor<B, 3>,
    /// `[b, k, 2]` dynamic query center.
    pub dynamic_center: &'a Tensor<B, 3>,
    pub scene: &'a EncodedScene<B>,
}

/// Extension points of MTR. All methods have "off" defaults.
pub trait MtrHooks<B: Backend>: Module<B> + Clone + Send + Sync {
    /// Extra token sets that join the local-attention encoder after the agent and map tokens
    /// (features already at the encoder width, positions xyz, validity). Their encoded features
    /// come back in `EncodedScene::extra` in the same order.
    fn encoder_tokens(&self, _input: &MtrInput<B>) -> Vec<TokenSet<B>> {
        Vec::new()
    }

    /// Replaces MTR's query initialisation (`default`: the type's intention points and zero
    /// content).
    fn init_queries(
        &self,
        _input: &MtrInput<B>,
        _scene: &EncodedScene<B>,
        default: QueryInit<B>,
    ) -> QueryInit<B> {
        default
    }

    /// Width of the extra decoder branch's output, concatenated to the fusion MLP's input
    /// (0 = no branch). Fixed at model construction.
    fn extra_branch_width(&self) -> usize {
        0
    }

    /// The extra branch's output `[b, k, extra_branch_width]` at one decoder layer.
    fn extra_branch(&self, _x: &BranchInput<'_, B>) -> Option<Tensor<B, 3>> {
        None
    }

    /// Extra loss terms `(name, weighted scalar [1])`, added to the total.
    fn extra_losses(
        &self,
        _input: &MtrInput<B>,
        _targets: &MtrTargets<B>,
        _out: &MtrOutput<B>,
    ) -> BTreeMap<String, Tensor<B, 1>> {
        BTreeMap::new()
    }
}

/// No extension: the base MTR.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoHooks;

impl<B: Backend> Module<B> for NoHooks {
    fn visit<V: ParamVisitor<B>>(&self, _: &str, _: &mut V) {}
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, _: &str, _: &mut V) {}
}

impl<B: Backend> MtrHooks<B> for NoHooks {}
