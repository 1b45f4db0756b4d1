//! `Param<B, D>` (a trainable tensor) and `Buffer<B, D>` (a persistent, non-trainable tensor such
//! as BatchNorm running statistics), plus the autodiff helpers that mark a module's parameters as
//! gradient leaves and read their gradients.

use super::module::{Module, ParamVisitor, ParamVisitorMut};
use crate::autodiff::{AutodiffBackend, Gradients, NodeId};
use crate::backend::Backend;
use crate::tensor::Tensor;
use std::sync::Mutex;

/// A trainable tensor. On an autodiff backend it is a gradient leaf once the module has been
/// passed through [`AutodiffModule::require_grad`] (the optimiser keeps it one after each step).
pub struct Param<B: Backend, const D: usize> {
    tensor: Tensor<B, D>,
}

impl<B: Backend, const D: usize> Clone for Param<B, D> {
    fn clone(&self) -> Self {
        Param {
            tensor: self.tensor.clone(),
        }
    }
}

impl<B: Backend, const D: usize> std::fmt::Debug for Param<B, D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Param{:?}", self.tensor.dims())
    }
}

impl<B: Backend, const D: usize> Param<B, D> {
    pub fn new(tensor: Tensor<B, D>) -> Self {
        Param { tensor }
    }
    /// The tensor (cheap to clone).
    pub fn val(&self) -> &Tensor<B, D> {
        &self.tensor
    }
    /// Replaces the tensor; panics when the shape changes (a programming error).
    #[track_caller]
    pub fn set(&mut self, tensor: Tensor<B, D>) {
        assert_eq!(
            tensor.dims(),
            self.tensor.dims(),
            "Param::set: new shape {:?} differs from {:?}",
            tensor.dims(),
            self.tensor.dims()
        );
        self.tensor = tensor;
    }
    pub fn dims(&self) -> [usize; D] {
        self.tensor.dims()
    }
}

impl<B: Backend, const D: usize> std::ops::Deref for Param<B, D> {
    type Target = Tensor<B, D>;
    fn deref(&self) -> &Tensor<B, D> {
        &self.tensor
    }
}

/// A persistent tensor updated by the forward pass (interior mutability, so `forward` takes
/// `&self`); always stored detached from any autodiff graph.
pub struct Buffer<B: Backend, const D: usize> {
    tensor: Mutex<Tensor<B, D>>,
}

impl<B: Backend, const D: usize> Clone for Buffer<B, D> {
    fn clone(&self) -> Self {
        Buffer::new(self.get())
    }
}

impl<B: Backend, const D: usize> std::fmt::Debug for Buffer<B, D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Buffer{:?}", self.get().dims())
    }
}

impl<B: Backend, const D: usize> Buffer<B, D> {
    pub fn new(tensor: Tensor<B, D>) -> Self {
        Buffer {
            tensor: Mutex::new(tensor.detach()),
        }
    }
    pub fn get(&self) -> Tensor<B, D> {
        self.tensor
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }
    /// Replaces the value (detached); panics when the shape changes.
    #[track_caller]
    pub fn set(&self, tensor: Tensor<B, D>) {
        let mut g = self.tensor.lock().unwrap_or_else(|e| e.into_inner());
        assert_eq!(
            tensor.dims(),
            g.dims(),
            "Buffer::set: new shape {:?} differs from {:?}",
            tensor.dims(),
            g.dims()
        );
        *g = tensor.detach();
    }
}

/// Autodiff helpers available on every module of an autodiff backend.
pub trait AutodiffModule<B: AutodiffBackend>: Module<B> {
    /// Marks every parameter as a gradient leaf (detached from any graph). Call it after init,
    /// load or `to_device`, before the first forward pass you want gradients of.
    fn require_grad(mut self) -> Self {
        struct Mark;
        impl<B: AutodiffBackend> ParamVisitorMut<B> for Mark {
            fn param<const D: usize>(&mut self, _: &str, p: &mut Param<B, D>) {
                let t = p.val().detach().require_grad();
                p.set(t);
            }
        }
        self.visit_mut("", &mut Mark);
        self
    }

    /// `(path, node id)` of every parameter that is a gradient leaf.
    fn param_ids(&self) -> Vec<(String, NodeId)> {
        struct Ids(Vec<(String, NodeId)>);
        impl<B: AutodiffBackend> ParamVisitor<B> for Ids {
            fn param<const D: usize>(&mut self, path: &str, p: &Param<B, D>) {
                if let Some(id) = p.val().node_id() {
                    self.0.push((path.to_string(), id));
                }
            }
        }
        let mut ids = Ids(Vec::new());
        self.visit("", &mut ids);
        ids.0
    }

    /// `(path, gradient as f64 host data)` of every parameter, `None` where it received none.
    fn grads_host(&self, grads: &Gradients<B::Inner>) -> Vec<(String, Option<Vec<f64>>)> {
        struct G<'a, B: AutodiffBackend>(&'a Gradients<B::Inner>, Vec<(String, Option<Vec<f64>>)>);
        impl<B: AutodiffBackend> ParamVisitor<B> for G<'_, B> {
            fn param<const D: usize>(&mut self, path: &str, p: &Param<B, D>) {
                let g = p.val().grad(self.0).map(|g| g.to_vec_f64());
                self.1.push((path.to_string(), g));
            }
        }
        let mut v = G::<B>(grads, Vec::new());
        self.visit("", &mut v);
        v.1
    }
}

impl<B: AutodiffBackend, M: Module<B>> AutodiffModule<B> for M {}
