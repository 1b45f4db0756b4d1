//! The user-facing autodiff API: `AutodiffBackend for Autodiff<B>` and the tensor methods
//! `require_grad`, `backward`, `grad`, `inner`, `from_inner`, `detach`.

use super::graph::{run_backward, Node};
use super::{AdTensor, Autodiff, AutodiffBackend, Gradients, NodeId};
use crate::backend::Backend;
use crate::element::FloatElement;
use crate::tensor::{BoolTensor, IntTensor, Tensor};

impl<B: Backend> AutodiffBackend for Autodiff<B> {
    type Inner = B;

    fn ad_backward(x: &AdTensor<B>) -> Gradients<B> {
        let node = x.node.as_ref().unwrap_or_else(|| {
            panic!("backward: the tensor is not tracked (no input required grad, or it was computed under no_grad)")
        });
        let seed = B::float_full(
            &B::float_shape(&x.inner),
            B::FloatElem::from_f64_lossy(1.0),
            &B::float_device(&x.inner),
        );
        run_backward(node, seed)
    }
    fn ad_grad(x: &AdTensor<B>, grads: &Gradients<B>) -> Option<B::FloatPrim> {
        x.node.as_ref().and_then(|n| grads.map.get(&n.id).cloned())
    }
    fn ad_grad_remove(x: &AdTensor<B>, grads: &mut Gradients<B>) -> Option<B::FloatPrim> {
        x.node.as_ref().and_then(|n| grads.map.remove(&n.id))
    }
    fn ad_inner(x: AdTensor<B>) -> B::FloatPrim {
        x.inner
    }
    fn ad_from_inner(x: B::FloatPrim) -> AdTensor<B> {
        AdTensor::untracked(x)
    }
    fn ad_int_inner(x: B::IntPrim) -> B::IntPrim {
        x
    }
    fn ad_int_from_inner(x: B::IntPrim) -> B::IntPrim {
        x
    }
    fn ad_bool_inner(x: B::BoolPrim) -> B::BoolPrim {
        x
    }
    fn ad_bool_from_inner(x: B::BoolPrim) -> B::BoolPrim {
        x
    }
    fn ad_require_grad(x: AdTensor<B>) -> AdTensor<B> {
        AdTensor {
            inner: x.inner,
            node: Some(Node::leaf()),
        }
    }
    fn ad_is_require_grad(x: &AdTensor<B>) -> bool {
        x.node.as_ref().is_some_and(|n| n.is_leaf())
    }
    fn ad_is_tracked(x: &AdTensor<B>) -> bool {
        x.node.is_some()
    }
    fn ad_node_id(x: &AdTensor<B>) -> Option<NodeId> {
        x.node.as_ref().map(|n| n.id)
    }
}

impl<B: Backend, const D: usize> Tensor<B, D> {
    /// The same values cut from the autodiff graph (a no-op without autodiff).
    pub fn detach(&self) -> Self {
        Tensor::from_primitive(B::float_detach(self.prim.clone()))
    }
}

impl<B: AutodiffBackend, const D: usize> Tensor<B, D> {
    /// Marks this tensor as a leaf that receives a gradient (a parameter); returns the marked tensor.
    pub fn require_grad(self) -> Self {
        Tensor::from_primitive(B::ad_require_grad(self.prim))
    }

    /// Whether this is a leaf that receives a gradient.
    pub fn is_require_grad(&self) -> bool {
        B::ad_is_require_grad(&self.prim)
    }

    /// Whether this tensor is part of a graph.
    pub fn is_tracked(&self) -> bool {
        B::ad_is_tracked(&self.prim)
    }

    /// The graph node id (stable for a leaf as long as it lives).
    pub fn node_id(&self) -> Option<NodeId> {
        B::ad_node_id(&self.prim)
    }

    /// Backpropagates from this tensor (seeded with ones, i.e. the gradient of `self.sum()`).
    /// Walks (and frees) the graph once.
    #[track_caller]
    pub fn backward(&self) -> Gradients<B::Inner> {
        B::ad_backward(&self.prim)
    }

    /// This leaf's gradient in `grads`, if it received one.
    pub fn grad(&self, grads: &Gradients<B::Inner>) -> Option<Tensor<B::Inner, D>> {
        B::ad_grad(&self.prim, grads).map(Tensor::from_primitive)
    }

    /// Takes this leaf's gradient out of `grads`.
    pub fn grad_remove(&self, grads: &mut Gradients<B::Inner>) -> Option<Tensor<B::Inner, D>> {
        B::ad_grad_remove(&self.prim, grads).map(Tensor::from_primitive)
    }

    /// The inner-backend tensor (untracked).
    pub fn inner(&self) -> Tensor<B::Inner, D> {
        Tensor::from_primitive(B::ad_inner(self.prim.clone()))
    }

    /// Wraps an inner-backend tensor (untracked).
    pub fn from_inner(x: Tensor<B::Inner, D>) -> Self {
        Tensor::from_primitive(B::ad_from_inner(x.into_primitive()))
    }
}

impl<B: AutodiffBackend, const D: usize> IntTensor<B, D> {
    pub fn inner(&self) -> IntTensor<B::Inner, D> {
        IntTensor::from_primitive(B::ad_int_inner(self.prim.clone()))
    }
    pub fn from_inner(x: IntTensor<B::Inner, D>) -> Self {
        IntTensor::from_primitive(B::ad_int_from_inner(x.into_primitive()))
    }
}

impl<B: AutodiffBackend, const D: usize> BoolTensor<B, D> {
    pub fn inner(&self) -> BoolTensor<B::Inner, D> {
        BoolTensor::from_primitive(B::ad_bool_inner(self.prim.clone()))
    }
    pub fn from_inner(x: BoolTensor<B::Inner, D>) -> Self {
        BoolTensor::from_primitive(B::ad_bool_from_inner(x.into_primitive()))
    }
}
