//! Linear layer `y = x W^T + b` with the weight stored `[out, in]` like PyTorch and PyTorch's
//! default init (kaiming-uniform weight, `U(-1/sqrt(in), 1/sqrt(in))` bias).

use super::init::{fan_in_bound, kaiming_uniform_linear, uniform};
use super::param::Param;
use crate::backend::Backend;
use crate::tensor::Tensor;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LinearConfig {
    pub d_in: usize,
    pub d_out: usize,
    #[serde(default = "yes")]
    pub bias: bool,
}

fn yes() -> bool {
    true
}

impl LinearConfig {
    pub fn new(d_in: usize, d_out: usize) -> Self {
        LinearConfig {
            d_in,
            d_out,
            bias: true,
        }
    }
    pub fn with_bias(mut self, bias: bool) -> Self {
        self.bias = bias;
        self
    }
    pub fn init<B: Backend>(&self, device: &B::Device, rng: &mut StdRng) -> Linear<B> {
        let weight = kaiming_uniform_linear(self.d_out, self.d_in, device, rng);
        let bias = self
            .bias
            .then(|| uniform([self.d_out], fan_in_bound(self.d_in), device, rng));
        Linear {
            weight: Param::new(weight),
            bias: bias.map(Param::new),
        }
    }
}

/// `weight [out, in]`, optional `bias [out]`.
#[derive(Clone, Debug)]
pub struct Linear<B: Backend> {
    pub weight: Param<B, 2>,
    pub bias: Option<Param<B, 1>>,
}

crate::impl_module!(Linear { weight, bias });

impl<B: Backend> Linear<B> {
    /// A layer from given tensors (weight `[out, in]`).
    pub fn from_tensors(weight: Tensor<B, 2>, bias: Option<Tensor<B, 1>>) -> Self {
        if let Some(b) = &bias {
            assert_eq!(
                b.dims()[0],
                weight.dims()[0],
                "Linear::from_tensors: bias {:?} vs weight {:?}",
                b.dims(),
                weight.dims()
            );
        }
        Linear {
            weight: Param::new(weight),
            bias: bias.map(Param::new),
        }
    }

    pub fn d_in(&self) -> usize {
        self.weight.dims()[1]
    }
    pub fn d_out(&self) -> usize {
        self.weight.dims()[0]
    }

    /// Applies the layer over the last dim of a tensor of any rank >= 1.
    #[track_caller]
    pub fn forward<const D: usize>(&self, x: &Tensor<B, D>) -> Tensor<B, D> {
        let s = x.dims();
        let d_in = self.d_in();
        assert!(
            D >= 1 && s[D - 1] == d_in,
            "Linear::forward: input {s:?} does not end in d_in = {d_in}"
        );
        let rows = s[..D - 1].iter().product::<usize>();
        let x2: Tensor<B, 2> = x.reshape([rows, d_in]);
        let mut y = x2.matmul_t(self.weight.val(), false, true);
        if let Some(b) = &self.bias {
            y = y + b.val().reshape([1, self.d_out()]);
        }
        let mut out = s;
        out[D - 1] = self.d_out();
        y.reshape(out)
    }
}
