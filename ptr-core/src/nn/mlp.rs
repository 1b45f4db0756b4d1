//! MLP builder with MTR's semantics (`build_mlps`, `reference/mtr.md` section 2.1): every hidden
//! layer is `Linear(bias = false) -> BatchNorm1d -> ReLU` (or `Linear -> ReLU` without norm); with
//! `ret_before_act` the last layer is a plain `Linear` with bias. Parameter paths follow PyTorch's
//! `nn.Sequential` indices (`0.weight`, `1.running_mean`, `3.weight`, ...) so MTR checkpoints load.
//!
//! With a valid mask, padded rows are zeroed on input, ignored by the batch statistics and zero on
//! output, which equals MTR's "gather valid rows, MLP, scatter into zeros".

use super::batch_norm::{BatchNorm1d, BatchNormConfig};
use super::linear::{Linear, LinearConfig};
use super::module::{join_path, Module, ParamVisitor, ParamVisitorMut};
use crate::backend::Backend;
use crate::tensor::{BoolTensor, Tensor};
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MlpConfig {
    pub d_in: usize,
    /// Output width of each layer.
    pub channels: Vec<usize>,
    /// Hidden layers use BatchNorm (MTR's default); `false` is MTR's `without_norm`.
    #[serde(default = "yes")]
    pub norm: bool,
    /// The last layer is a plain Linear (no norm, no ReLU).
    #[serde(default = "yes")]
    pub ret_before_act: bool,
}

fn yes() -> bool {
    true
}

impl MlpConfig {
    /// `d_in -> channels[0] -> ... -> channels[last]` with BatchNorm and a plain last layer.
    pub fn new(d_in: usize, channels: &[usize]) -> Self {
        MlpConfig {
            d_in,
            channels: channels.to_vec(),
            norm: true,
            ret_before_act: true,
        }
    }
    pub fn with_norm(mut self, norm: bool) -> Self {
        self.norm = norm;
        self
    }
    pub fn with_ret_before_act(mut self, ret_before_act: bool) -> Self {
        self.ret_before_act = ret_before_act;
        self
    }

    pub fn init<B: Backend>(&self, device: &B::Device, rng: &mut StdRng) -> Mlp<B> {
        assert!(!self.channels.is_empty(), "MlpConfig: no layers");
        let n = self.channels.len();
        let mut d = self.d_in;
        let mut layers = Vec::with_capacity(n);
        for (i, &c) in self.channels.iter().enumerate() {
            let plain = i + 1 == n && self.ret_before_act;
            let bn = self.norm && !plain;
            let linear = LinearConfig::new(d, c).with_bias(!bn).init(device, rng);
            layers.push(MlpLayer {
                linear,
                norm: bn.then(|| BatchNormConfig::new(c).init(device)),
                relu: !plain,
            });
            d = c;
        }
        Mlp { layers }
    }
}

/// One `Linear [-> BatchNorm] [-> ReLU]` block.
#[derive(Clone, Debug)]
pub struct MlpLayer<B: Backend> {
    pub linear: Linear<B>,
    pub norm: Option<BatchNorm1d<B>>,
    pub relu: bool,
}

#[derive(Clone, Debug)]
pub struct Mlp<B: Backend> {
    pub layers: Vec<MlpLayer<B>>,
}

impl<B: Backend> MlpLayer<B> {
    /// Sequential indices this block occupies (Linear, then BatchNorm, then ReLU).
    fn width(&self) -> usize {
        1 + usize::from(self.norm.is_some()) + usize::from(self.relu)
    }
}

impl<B: Backend> Module<B> for Mlp<B> {
    fn visit<V: ParamVisitor<B>>(&self, prefix: &str, v: &mut V) {
        let mut idx = 0;
        for l in &self.layers {
            l.linear.visit(&join_path(prefix, &idx.to_string()), v);
            if let Some(n) = &l.norm {
                n.visit(&join_path(prefix, &(idx + 1).to_string()), v);
            }
            idx += l.width();
        }
    }
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V) {
        let mut idx = 0;
        for l in &mut self.layers {
            let w = l.width();
            l.linear.visit_mut(&join_path(prefix, &idx.to_string()), v);
            if let Some(n) = &mut l.norm {
                n.visit_mut(&join_path(prefix, &(idx + 1).to_string()), v);
            }
            idx += w;
        }
    }
}

impl<B: Backend> Mlp<B> {
    pub fn d_out(&self) -> usize {
        self.layers.last().map(|l| l.linear.d_out()).unwrap_or(0)
    }

    /// Applies the MLP over the last dim; batch statistics over all rows.
    #[track_caller]
    pub fn forward<const D: usize>(&self, x: &Tensor<B, D>) -> Tensor<B, D> {
        self.forward_masked(x, None)
    }

    /// Applies the MLP with a valid mask of `x`'s shape with a last dim of 1: invalid rows are
    /// ignored by BatchNorm and are zero in the output.
    #[track_caller]
    pub fn forward_masked<const D: usize>(
        &self,
        x: &Tensor<B, D>,
        valid: Option<&BoolTensor<B, D>>,
    ) -> Tensor<B, D> {
        let invalid = valid.map(|v| {
            let _ = super::batch_norm::rows("Mlp::forward_masked", x, Some(v));
            v.not()
        });
        let mut h = match &invalid {
            Some(m) => x.mask_fill(m, 0.0),
            None => x.clone(),
        };
        for l in &self.layers {
            h = l.linear.forward(&h);
            if let Some(n) = &l.norm {
                h = n.forward_masked(&h, valid);
            }
            if l.relu {
                h = h.relu();
            }
        }
        match &invalid {
            Some(m) => h.mask_fill(m, 0.0),
            None => h,
        }
    }
}
