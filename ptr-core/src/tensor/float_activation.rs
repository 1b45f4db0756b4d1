//! Float tensor activations and normalised exponentials (composite ops: fused where a backend
//! overrides them).

use super::{check, wrap, BoolTensor, Tensor};
use crate::backend::Backend;
use crate::element::FloatElement;

impl<B: Backend, const D: usize> Tensor<B, D> {
    pub fn relu(&self) -> Self {
        wrap(B::float_relu(self.prim.clone()))
    }
    /// GELU, erf form (PyTorch's default).
    pub fn gelu(&self) -> Self {
        wrap(B::float_gelu(self.prim.clone()))
    }
    pub fn elu(&self, alpha: f64) -> Self {
        wrap(B::float_elu(
            self.prim.clone(),
            B::FloatElem::from_f64_lossy(alpha),
        ))
    }
    pub fn sigmoid(&self) -> Self {
        wrap(B::float_sigmoid(self.prim.clone()))
    }
    pub fn tanh(&self) -> Self {
        wrap(B::float_tanh(self.prim.clone()))
    }
    /// `log(1 + exp(x))`.
    pub fn softplus(&self) -> Self {
        wrap(B::float_softplus(self.prim.clone()))
    }

    #[track_caller]
    pub fn softmax(&self, dim: usize) -> Self {
        check::dim("softmax", &self.shape(), dim);
        wrap(B::float_softmax(self.prim.clone(), dim))
    }

    #[track_caller]
    pub fn log_softmax(&self, dim: usize) -> Self {
        check::dim("log_softmax", &self.shape(), dim);
        wrap(B::float_log_softmax(self.prim.clone(), dim))
    }

    /// Softmax over entries where `mask` is false (`true` = excluded; broadcasts to this shape);
    /// excluded entries are 0 and fully excluded rows all 0.
    #[track_caller]
    pub fn masked_softmax(&self, mask: &BoolTensor<B, D>, dim: usize) -> Self {
        check::dim("masked_softmax", &self.shape(), dim);
        check::broadcast_to("masked_softmax", &mask.shape(), &self.shape());
        wrap(B::float_masked_softmax(
            self.prim.clone(),
            mask.prim.clone(),
            dim,
        ))
    }

    /// Max along `dim` over entries where `valid` (broadcasts to this shape); 0 where none is valid.
    #[track_caller]
    pub fn masked_max(&self, valid: &BoolTensor<B, D>, dim: usize) -> Self {
        check::dim("masked_max", &self.shape(), dim);
        check::broadcast_to("masked_max", &valid.shape(), &self.shape());
        wrap(B::float_masked_max(
            self.prim.clone(),
            valid.prim.clone(),
            dim,
        ))
    }
}
