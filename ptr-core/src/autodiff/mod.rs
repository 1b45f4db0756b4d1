//! Autodiff<B>: a backend decorator that records a graph of the float ops run on tracked tensors
//! and differentiates it, so every backend gets gradients without writing any (DESIGN.md section 3).
//! Backward rules live in `ops_*.rs`, one per primitive (and one per composite that brings its own,
//! fused, rule); the names are listed in `rules::BACKWARD_OPS`.

mod api;
mod graph;
mod ops_core;
mod ops_fused;
mod ops_local_attention;
pub mod rules;

pub use graph::{grad_enabled, live_nodes, no_grad, record_executed_rules, Gradients, NodeId};

use crate::backend::Backend;
use graph::NodeRef;
use std::marker::PhantomData;

/// The autodiff decorator over an inner backend `B`.
#[derive(Clone, Copy, Default, Debug)]
pub struct Autodiff<B: Backend> {
    _inner: PhantomData<B>,
}

/// Float tensor of `Autodiff<B>`: the inner tensor and, when tracked, its graph node.
pub struct AdTensor<B: Backend> {
    pub(crate) inner: B::FloatPrim,
    pub(crate) node: Option<NodeRef<B>>,
}

impl<B: Backend> Clone for AdTensor<B> {
    fn clone(&self) -> Self {
        AdTensor {
            inner: self.inner.clone(),
            node: self.node.clone(),
        }
    }
}

impl<B: Backend> std::fmt::Debug for AdTensor<B> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.node {
            Some(n) => write!(f, "AdTensor({:?}, node {} `{}`)", self.inner, n.id.0, n.op),
            None => write!(f, "AdTensor({:?}, untracked)", self.inner),
        }
    }
}

impl<B: Backend> AdTensor<B> {
    pub(crate) fn untracked(inner: B::FloatPrim) -> Self {
        AdTensor { inner, node: None }
    }

    /// A weak handle on this tensor's graph node (for leak tests): `None` when untracked.
    pub fn node_weak(&self) -> Option<std::sync::Weak<graph::Node<B>>> {
        self.node.as_ref().map(std::sync::Arc::downgrade)
    }

    /// The node id when tracked.
    pub fn node_id(&self) -> Option<NodeId> {
        self.node.as_ref().map(|n| n.id)
    }
}

/// Backends that record gradients. Generic training code bounds on this; model code on `Backend`.
pub trait AutodiffBackend: Backend {
    /// The backend that computes the values and gradients.
    type Inner: Backend<FloatElem = Self::FloatElem, Device = Self::Device>;

    /// Backpropagates from `x` (seeded with ones) and returns the leaves' gradients.
    fn ad_backward(x: &Self::FloatPrim) -> Gradients<Self::Inner>;
    fn ad_grad(
        x: &Self::FloatPrim,
        grads: &Gradients<Self::Inner>,
    ) -> Option<<Self::Inner as Backend>::FloatPrim>;
    fn ad_grad_remove(
        x: &Self::FloatPrim,
        grads: &mut Gradients<Self::Inner>,
    ) -> Option<<Self::Inner as Backend>::FloatPrim>;
    fn ad_inner(x: Self::FloatPrim) -> <Self::Inner as Backend>::FloatPrim;
    fn ad_from_inner(x: <Self::Inner as Backend>::FloatPrim) -> Self::FloatPrim;
    fn ad_int_inner(x: Self::IntPrim) -> <Self::Inner as Backend>::IntPrim;
    fn ad_int_from_inner(x: <Self::Inner as Backend>::IntPrim) -> Self::IntPrim;
    fn ad_bool_inner(x: Self::BoolPrim) -> <Self::Inner as Backend>::BoolPrim;
    fn ad_bool_from_inner(x: <Self::Inner as Backend>::BoolPrim) -> Self::BoolPrim;
    /// Marks `x` as a leaf that receives a gradient (a parameter). Detaches it from any graph.
    fn ad_require_grad(x: Self::FloatPrim) -> Self::FloatPrim;
    /// Whether `x` is a leaf that receives a gradient.
    fn ad_is_require_grad(x: &Self::FloatPrim) -> bool;
    /// Whether `x` is part of a graph (a leaf requiring grad or computed from one).
    fn ad_is_tracked(x: &Self::FloatPrim) -> bool;
    fn ad_node_id(x: &Self::FloatPrim) -> Option<NodeId>;
}
