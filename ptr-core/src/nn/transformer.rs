//! Post-norm transformer encoder layer with the positional embedding added to queries and keys
//! (MTR's `transformer_encoder_layer.py`, `reference/mtr.md` section 2.3):
//! `x1 = LN1(src + Drop(MHA(q = src + pos, k = src + pos, v = src)))`,
//! `y = LN2(x1 + Drop(W2 Drop(act(W1 x1))))` (act = ReLU in MTR, GELU optional); global attention with a key padding mask, or local
//! attention over k-nearest-neighbour lists. Parameter paths follow PyTorch (`self_attn`,
//! `linear1`, `linear2`, `norm1`, `norm2`).

use super::attention::{MhaConfig, MultiHeadAttention};
use super::dropout::Dropout;
use super::layer_norm::{LayerNorm, LayerNormConfig};
use super::linear::{Linear, LinearConfig};
use crate::backend::Backend;
use crate::tensor::{BoolTensor, IntTensor, Tensor};
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EncoderLayerConfig {
    pub d_model: usize,
    pub n_heads: usize,
    pub d_ffn: usize,
    #[serde(default)]
    pub dropout: f64,
    /// Feed-forward activation (MTR: ReLU; GameFormer: GELU).
    #[serde(default)]
    pub activation: Activation,
}

/// Activation of the feed-forward block.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Activation {
    #[default]
    Relu,
    /// Erf form, PyTorch's default GELU.
    Gelu,
}

impl Activation {
    pub fn apply<B: Backend, const D: usize>(&self, x: &Tensor<B, D>) -> Tensor<B, D> {
        match self {
            Activation::Relu => x.relu(),
            Activation::Gelu => x.gelu(),
        }
    }
}

impl EncoderLayerConfig {
    pub fn new(d_model: usize, n_heads: usize, d_ffn: usize) -> Self {
        EncoderLayerConfig {
            d_model,
            n_heads,
            d_ffn,
            dropout: 0.0,
            activation: Activation::Relu,
        }
    }
    pub fn with_activation(mut self, activation: Activation) -> Self {
        self.activation = activation;
        self
    }
    pub fn with_dropout(mut self, p: f64) -> Self {
        self.dropout = p;
        self
    }
    pub fn init<B: Backend>(&self, device: &B::Device, rng: &mut StdRng) -> EncoderLayer<B> {
        let d = self.d_model;
        EncoderLayer {
            self_attn: MhaConfig::new(d, self.n_heads)
                .with_dropout(self.dropout)
                .init(device, rng),
            linear1: LinearConfig::new(d, self.d_ffn).init(device, rng),
            linear2: LinearConfig::new(self.d_ffn, d).init(device, rng),
            norm1: LayerNormConfig::new(d).init(device),
            norm2: LayerNormConfig::new(d).init(device),
            dropout: Dropout::new(self.dropout, rng),
            dropout1: Dropout::new(self.dropout, rng),
            dropout2: Dropout::new(self.dropout, rng),
            activation: self.activation,
        }
    }
}

#[derive(Clone, Debug)]
pub struct EncoderLayer<B: Backend> {
    pub self_attn: MultiHeadAttention<B>,
    pub linear1: Linear<B>,
    pub linear2: Linear<B>,
    pub norm1: LayerNorm<B>,
    pub norm2: LayerNorm<B>,
    /// Inside the feed-forward block.
    pub dropout: Dropout,
    /// On the attention output.
    pub dropout1: Dropout,
    /// On the feed-forward output.
    pub dropout2: Dropout,
    pub activation: Activation,
}

crate::impl_module!(EncoderLayer {
    self_attn,
    linear1,
    linear2,
    norm1,
    norm2,
    dropout,
    dropout1,
    dropout2
});

/// How tokens attend in an encoder layer.
pub enum Attend<'a, B: Backend> {
    /// Every token, `true` = padded key (excluded), `[b, n]`.
    Global(Option<&'a BoolTensor<B, 2>>),
    /// Each token's neighbour list `[b, n, k]` (`-1` = none; see `knn_neighbours`), and the token
    /// valid mask `[b, n]`: invalid tokens are zero in the output, as in MTR.
    Local(&'a IntTensor<B, 3>, &'a BoolTensor<B, 2>),
}

impl<B: Backend> EncoderLayer<B> {
    /// `src, pos [b, n, d]` -> `[b, n, d]`.
    #[track_caller]
    pub fn forward(
        &self,
        src: &Tensor<B, 3>,
        pos: Option<&Tensor<B, 3>>,
        attend: &Attend<'_, B>,
    ) -> Tensor<B, 3> {
        let qk = match pos {
            Some(p) => src.add(p),
            None => src.clone(),
        };
        let a = match attend {
            Attend::Global(kpm) => self.self_attn.forward(&qk, &qk, src, *kpm, false).0,
            Attend::Local(nb, _) => self.self_attn.forward_local(&qk, &qk, src, nb),
        };
        let x1 = self.norm1.forward(&src.add(&self.dropout1.forward(&a)));
        let ff = self.linear2.forward(
            &self
                .dropout
                .forward(&self.activation.apply(&self.linear1.forward(&x1))),
        );
        let y = self.norm2.forward(&x1.add(&self.dropout2.forward(&ff)));
        match attend {
            Attend::Local(_, valid) => {
                let [b, n] = valid.dims();
                y.mask_fill(&valid.not().reshape([b, n, 1]), 0.0)
            }
            Attend::Global(_) => y,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EncoderConfig {
    pub layer: EncoderLayerConfig,
    pub num_layers: usize,
}

impl EncoderConfig {
    pub fn init<B: Backend>(&self, device: &B::Device, rng: &mut StdRng) -> Encoder<B> {
        Encoder {
            layers: (0..self.num_layers)
                .map(|_| self.layer.init(device, rng))
                .collect(),
        }
    }
}

/// A stack of encoder layers (paths `layers.0.self_attn...`), each with the same positional
/// embedding and attention pattern.
#[derive(Clone, Debug)]
pub struct Encoder<B: Backend> {
    pub layers: Vec<EncoderLayer<B>>,
}

crate::impl_module!(Encoder { layers });

impl<B: Backend> Encoder<B> {
    #[track_caller]
    pub fn forward(
        &self,
        src: &Tensor<B, 3>,
        pos: Option<&Tensor<B, 3>>,
        attend: &Attend<'_, B>,
    ) -> Tensor<B, 3> {
        let mut x = src.clone();
        for l in &self.layers {
            x = l.forward(&x, pos, attend);
        }
        x
    }
}
