//! LayerNorm over the last dim (PyTorch semantics: biased variance, affine weight 1 / bias 0 init).

use super::param::Param;
use crate::backend::Backend;
use crate::tensor::{layer_norm, Tensor};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LayerNormConfig {
    pub d: usize,
    #[serde(default = "default_eps")]
    pub eps: f64,
}

pub(crate) fn default_eps() -> f64 {
    1e-5
}

impl LayerNormConfig {
    pub fn new(d: usize) -> Self {
        LayerNormConfig { d, eps: 1e-5 }
    }
    pub fn init<B: Backend>(&self, device: &B::Device) -> LayerNorm<B> {
        LayerNorm {
            weight: Param::new(Tensor::ones([self.d], device)),
            bias: Param::new(Tensor::zeros([self.d], device)),
            eps: self.eps,
        }
    }
}

#[derive(Clone, Debug)]
pub struct LayerNorm<B: Backend> {
    pub weight: Param<B, 1>,
    pub bias: Param<B, 1>,
    pub eps: f64,
}

crate::impl_module!(LayerNorm { weight, bias });

impl<B: Backend> LayerNorm<B> {
    #[track_caller]
    pub fn forward<const D: usize>(&self, x: &Tensor<B, D>) -> Tensor<B, D> {
        layer_norm(x, Some(self.weight.val()), Some(self.bias.val()), self.eps)
    }
}
