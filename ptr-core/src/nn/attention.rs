//! Multi-head attention with PyTorch's parameter layout (`in_proj_weight [3d, d]` rows
//! `[Wq; Wk; Wv]`, `in_proj_bias [3d]`, `out_proj`), batch-first `[b, n, d]` tensors, an optional
//! key padding mask (`true` = padded key, excluded) and optional per-head attention weights.
//! `forward_local` runs the same layer over each token's k nearest neighbours (MTR's local
//! attention, `reference/mtr.md` section 2.3). Init as PyTorch: xavier-uniform in-projection,
//! zero biases, kaiming-uniform out-projection weight.

use super::dropout::Dropout;
use super::init::xavier_uniform;
use super::linear::{Linear, LinearConfig};
use super::local::gather_attention;
use super::param::Param;
use crate::backend::Backend;
use crate::tensor::{attention, BoolTensor, IntTensor, Mask, Tensor};
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MhaConfig {
    pub d_model: usize,
    pub n_heads: usize,
    /// Dropout on the attention weights (training only).
    #[serde(default)]
    pub dropout: f64,
}

impl MhaConfig {
    pub fn new(d_model: usize, n_heads: usize) -> Self {
        MhaConfig {
            d_model,
            n_heads,
            dropout: 0.0,
        }
    }
    pub fn with_dropout(mut self, p: f64) -> Self {
        self.dropout = p;
        self
    }
    #[track_caller]
    pub fn init<B: Backend>(&self, device: &B::Device, rng: &mut StdRng) -> MultiHeadAttention<B> {
        let d = self.d_model;
        assert!(
            self.n_heads > 0 && d.is_multiple_of(self.n_heads),
            "MhaConfig: d_model {d} not divisible by n_heads {}",
            self.n_heads
        );
        let w = xavier_uniform(3 * d, d, device, rng);
        let mut out_proj = LinearConfig::new(d, d).init(device, rng);
        out_proj.bias = Some(Param::new(Tensor::zeros([d], device)));
        MultiHeadAttention {
            in_proj_weight: Param::new(w),
            in_proj_bias: Param::new(Tensor::zeros([3 * d], device)),
            out_proj,
            dropout: Dropout::new(self.dropout, rng),
            n_heads: self.n_heads,
        }
    }
}

#[derive(Clone, Debug)]
pub struct MultiHeadAttention<B: Backend> {
    pub in_proj_weight: Param<B, 2>,
    pub in_proj_bias: Param<B, 1>,
    pub out_proj: Linear<B>,
    pub dropout: Dropout,
    pub n_heads: usize,
}

crate::impl_module!(MultiHeadAttention {
    in_proj_weight,
    in_proj_bias,
    out_proj,
    dropout
});

/// Splits `[b, n, h * e]` into heads `[b, h, n, e]`.
pub fn split_heads<B: Backend>(x: &Tensor<B, 3>, h: usize) -> Tensor<B, 4> {
    let [b, n, d] = x.dims();
    x.reshape([b, n, h, d / h]).permute([0, 2, 1, 3])
}

/// Merges heads `[b, h, n, e]` into `[b, n, h * e]`.
pub fn merge_heads<B: Backend>(x: &Tensor<B, 4>) -> Tensor<B, 3> {
    let [b, h, n, e] = x.dims();
    x.permute([0, 2, 1, 3]).reshape([b, n, h * e])
}

impl<B: Backend> MultiHeadAttention<B> {
    pub fn d_model(&self) -> usize {
        self.in_proj_weight.dims()[1]
    }
    pub fn head_dim(&self) -> usize {
        self.d_model() / self.n_heads
    }

    /// `x W_part^T + b_part` for part 0 (q), 1 (k) or 2 (v) of the packed projection.
    #[track_caller]
    pub fn project(&self, x: &Tensor<B, 3>, part: usize) -> Tensor<B, 3> {
        let d = self.d_model();
        let [b, n, dx] = x.dims();
        assert_eq!(
            dx,
            d,
            "MultiHeadAttention: input {:?} does not end in d_model {d}",
            x.dims()
        );
        let w = self.in_proj_weight.val().narrow(0, part * d, d);
        let bias = self.in_proj_bias.val().narrow(0, part * d, d);
        let y = x.reshape([b * n, d]).matmul_t(&w, false, true) + bias.reshape([1, d]);
        y.reshape([b, n, d])
    }

    /// Attention of `q [b, nq, d]` over `k, v [b, nk, d]`; `key_padding_mask [b, nk]` (`true` =
    /// padded). Returns the output `[b, nq, d]` and, when `need_weights`, the per-head weights
    /// `[b, h, nq, nk]` (after masking, before dropout). Queries whose keys are all padded give
    /// the out-projection bias (PyTorch gives NaN).
    #[track_caller]
    pub fn forward(
        &self,
        q: &Tensor<B, 3>,
        k: &Tensor<B, 3>,
        v: &Tensor<B, 3>,
        key_padding_mask: Option<&BoolTensor<B, 2>>,
        need_weights: bool,
    ) -> (Tensor<B, 3>, Option<Tensor<B, 4>>) {
        let h = self.n_heads;
        let qh = split_heads(&self.project(q, 0), h);
        let kh = split_heads(&self.project(k, 1), h);
        let vh = split_heads(&self.project(v, 2), h);
        let (ctx, weights) = attend(
            &qh,
            &kh,
            &vh,
            key_padding_mask,
            &self.dropout,
            need_weights,
            None,
        );
        (self.out_proj.forward(&merge_heads(&ctx)), weights)
    }

    /// Local attention: each query token `i` attends to the tokens `neighbours[b, i, :]` of the
    /// same sample (`-1` = none); `q_in, k_in, v_in [b, n, d]`. Linear in the number of tokens.
    #[track_caller]
    pub fn forward_local(
        &self,
        q_in: &Tensor<B, 3>,
        k_in: &Tensor<B, 3>,
        v_in: &Tensor<B, 3>,
        neighbours: &IntTensor<B, 3>,
    ) -> Tensor<B, 3> {
        let h = self.n_heads;
        let e = self.head_dim();
        let to_heads = |x: Tensor<B, 3>| {
            let [b, n, _] = x.dims();
            x.reshape([b, n, h, e])
        };
        let q = to_heads(self.project(q_in, 0));
        let k = to_heads(self.project(k_in, 1));
        let v = to_heads(self.project(v_in, 2));
        let ctx = gather_attention(
            &q,
            &k,
            &v,
            neighbours,
            1.0 / (e as f64).sqrt(),
            &self.dropout,
        );
        let [b, n, _, _] = ctx.dims();
        self.out_proj.forward(&ctx.reshape([b, n, h * e]))
    }
}

/// Scaled dot-product attention over heads `[b, h, n, e]` with an optional key padding mask and
/// dropout on the weights. The fused `attention` composite is used when no weights are needed and
/// dropout is off.
pub(crate) fn attend<B: Backend>(
    qh: &Tensor<B, 4>,
    kh: &Tensor<B, 4>,
    vh: &Tensor<B, 4>,
    key_padding_mask: Option<&BoolTensor<B, 2>>,
    dropout: &Dropout,
    need_weights: bool,
    scale: Option<f64>,
) -> (Tensor<B, 4>, Option<Tensor<B, 4>>) {
    let scale = scale.unwrap_or(1.0 / (qh.dims()[3] as f64).sqrt());
    if !need_weights && !dropout.is_active() {
        let mask = match key_padding_mask {
            Some(m) => Mask::KeyPadding(m),
            None => Mask::None,
        };
        return (attention(qh, kh, vh, mask, Some(scale)), None);
    }
    let scores = qh.matmul_t(kh, false, true).mul_scalar(scale);
    let weights = match key_padding_mask {
        Some(m) => {
            let [b, nk] = m.dims();
            scores.masked_softmax(&m.reshape([b, 1, 1, nk]), 3)
        }
        None => scores.softmax(3),
    };
    let ctx = dropout.forward(&weights).matmul(vh);
    (ctx, need_weights.then_some(weights))
}
