//! MTR's motion-decoder layer (`reference/mtr.md` section 3.4, `transformer_decoder_layer.py`,
//! DAB-DETR style), post-norm throughout:
//!
//! 1. query self-attention: `q = Wqc tgt + Wqp pos`, `k = Wkc tgt + Wkp pos`, `v = Wv tgt`, 8 heads,
//!    `out_proj`, residual, `norm1`;
//! 2. conditional cross-attention: `q = Wqc2 tgt (+ Wqp2 pos on the first layer)`,
//!    `k = Wkc2 mem (+ kp on the first layer)`, `kp = Wkp2 mem_pos`, `qs = Wqs sine(center)`; per
//!    head `[q_h | qs_h] . [k_h | kp_h]` with scale `1/sqrt(2 * head_dim)`, values `Wv2 mem`,
//!    `cross_attn.out_proj`, residual, `norm2`. Keys are all memory tokens with a padding mask (agent
//!    branch) or an index list per query (map branch, `-1` = none);
//! 3. FFN `linear2(ReLU(linear1 x))`, residual, `norm3`.
//!
//! Every layer owns `ca_qpos_proj` (as in MTR, whose parameter count includes it), even though only
//! the first layer uses it. Parameter names are the official state_dict names.

use ptr_core::nn::{
    gather_attention, CrossKeys, Dropout, LayerNorm, LayerNormConfig, Linear, LinearConfig, Param,
};
use ptr_core::prelude::*;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

/// An attention core's output projection (path `<name>.out_proj`) and its weight dropout; the
/// q/k/v projections live in the layer (DAB-DETR's MultiheadAttention without in-projection).
#[derive(Clone, Debug)]
pub struct CrossAttnOut<B: Backend> {
    pub out_proj: Linear<B>,
    pub dropout: Dropout,
}

ptr_core::impl_module!(CrossAttnOut { out_proj, dropout });

/// Which keys each query attends to in the cross-attention (re-export of `ptr_core::nn::CrossKeys`).
pub type DecoderKeys<'a, B> = CrossKeys<'a, B>;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DecoderLayerConfig {
    pub d_model: usize,
    pub n_heads: usize,
    pub d_ffn: usize,
    #[serde(default)]
    pub dropout: f64,
}

impl DecoderLayerConfig {
    /// MTR's layer: FFN `4 * d_model`.
    pub fn new(d_model: usize, n_heads: usize, dropout: f64) -> Self {
        DecoderLayerConfig {
            d_model,
            n_heads,
            d_ffn: 4 * d_model,
            dropout,
        }
    }

    /// Number of parameters of one layer (13 `d x d` linears, the FFN, 3 layer norms).
    pub fn num_params(&self) -> usize {
        let d = self.d_model;
        13 * (d * d + d) + (d * self.d_ffn + self.d_ffn) + (self.d_ffn * d + d) + 3 * 2 * d
    }

    #[track_caller]
    pub fn init<B: Backend>(&self, device: &B::Device, rng: &mut StdRng) -> DecoderLayer<B> {
        let d = self.d_model;
        assert!(
            self.n_heads > 0 && d.is_multiple_of(self.n_heads),
            "DecoderLayerConfig: d_model {d} not divisible by n_heads {}",
            self.n_heads
        );
        let mut lin = |i: usize, o: usize| LinearConfig::new(i, o).init::<B>(device, rng);
        let sa_qcontent_proj = lin(d, d);
        let sa_qpos_proj = lin(d, d);
        let sa_kcontent_proj = lin(d, d);
        let sa_kpos_proj = lin(d, d);
        let sa_v_proj = lin(d, d);
        let sa_out = lin(d, d);
        let ca_qcontent_proj = lin(d, d);
        let ca_qpos_proj = lin(d, d);
        let ca_kcontent_proj = lin(d, d);
        let ca_kpos_proj = lin(d, d);
        let ca_v_proj = lin(d, d);
        let ca_qpos_sine_proj = lin(d, d);
        let ca_out = lin(d, d);
        let linear1 = lin(d, self.d_ffn);
        let linear2 = lin(self.d_ffn, d);
        // PyTorch's MultiheadAttention zeroes the out-projection bias.
        let zero_bias = |mut l: Linear<B>| {
            l.bias = Some(Param::new(Tensor::zeros([d], device)));
            l
        };
        let p = self.dropout;
        DecoderLayer {
            sa_qcontent_proj,
            sa_qpos_proj,
            sa_kcontent_proj,
            sa_kpos_proj,
            sa_v_proj,
            self_attn: CrossAttnOut {
                out_proj: zero_bias(sa_out),
                dropout: Dropout::new(p, rng),
            },
            norm1: LayerNormConfig::new(d).init(device),
            ca_qcontent_proj,
            ca_qpos_proj,
            ca_kcontent_proj,
            ca_kpos_proj,
            ca_v_proj,
            ca_qpos_sine_proj,
            cross_attn: CrossAttnOut {
                out_proj: zero_bias(ca_out),
                dropout: Dropout::new(p, rng),
            },
            norm2: LayerNormConfig::new(d).init(device),
            linear1,
            linear2,
            norm3: LayerNormConfig::new(d).init(device),
            dropout: Dropout::new(p, rng),
            dropout1: Dropout::new(p, rng),
            dropout2: Dropout::new(p, rng),
            dropout3: Dropout::new(p, rng),
            n_heads: self.n_heads,
        }
    }
}

#[derive(Clone, Debug)]
pub struct DecoderLayer<B: Backend> {
    pub sa_qcontent_proj: Linear<B>,
    pub sa_qpos_proj: Linear<B>,
    pub sa_kcontent_proj: Linear<B>,
    pub sa_kpos_proj: Linear<B>,
    pub sa_v_proj: Linear<B>,
    pub self_attn: CrossAttnOut<B>,
    pub norm1: LayerNorm<B>,
    pub ca_qcontent_proj: Linear<B>,
    pub ca_qpos_proj: Linear<B>,
    pub ca_kcontent_proj: Linear<B>,
    pub ca_kpos_proj: Linear<B>,
    pub ca_v_proj: Linear<B>,
    pub ca_qpos_sine_proj: Linear<B>,
    pub cross_attn: CrossAttnOut<B>,
    pub norm2: LayerNorm<B>,
    pub linear1: Linear<B>,
    pub linear2: Linear<B>,
    pub norm3: LayerNorm<B>,
    pub dropout: Dropout,
    pub dropout1: Dropout,
    pub dropout2: Dropout,
    pub dropout3: Dropout,
    pub n_heads: usize,
}

ptr_core::impl_module!(DecoderLayer {
    sa_qcontent_proj,
    sa_qpos_proj,
    sa_kcontent_proj,
    sa_kpos_proj,
    sa_v_proj,
    self_attn,
    norm1,
    ca_qcontent_proj,
    ca_qpos_proj,
    ca_kcontent_proj,
    ca_kpos_proj,
    ca_v_proj,
    ca_qpos_sine_proj,
    cross_attn,
    norm2,
    linear1,
    linear2,
    norm3,
    dropout,
    dropout1,
    dropout2,
    dropout3
});

/// `[b, n, h * e]` -> `[b, h, n, e]`.
fn heads<B: Backend>(x: &Tensor<B, 3>, h: usize) -> Tensor<B, 4> {
    let [b, n, d] = x.dims();
    x.reshape([b, n, h, d / h]).permute([0, 2, 1, 3])
}

/// `[b, h, n, e]` -> `[b, n, h * e]`.
fn merge<B: Backend>(x: &Tensor<B, 4>) -> Tensor<B, 3> {
    let [b, h, n, e] = x.dims();
    x.permute([0, 2, 1, 3]).reshape([b, n, h * e])
}

/// Dense attention over heads with an optional key padding mask (`true` = padded) and dropout on
/// the weights (the fused kernel when dropout is off).
fn attend<B: Backend>(
    q: &Tensor<B, 4>,
    k: &Tensor<B, 4>,
    v: &Tensor<B, 4>,
    kpm: Option<&BoolTensor<B, 2>>,
    scale: f64,
    dropout: &Dropout,
) -> Tensor<B, 4> {
    if !dropout.is_active() {
        let mask = match kpm {
            Some(m) => Mask::KeyPadding(m),
            None => Mask::None,
        };
        return attention(q, k, v, mask, Some(scale));
    }
    let scores = q.matmul_t(k, false, true).mul_scalar(scale);
    let w = match kpm {
        Some(m) => {
            let [b, nk] = m.dims();
            scores.masked_softmax(&m.reshape([b, 1, 1, nk]), 3)
        }
        None => scores.softmax(3),
    };
    dropout.forward(&w).matmul(v)
}

impl<B: Backend> DecoderLayer<B> {
    pub fn d_model(&self) -> usize {
        self.norm1.weight.dims()[0]
    }

    /// `tgt, query_pos, query_sine_embed [b, nq, d]`; `memory, memory_pos [b, nk, d]`
    /// (`memory_pos` = sine embedding of the key positions); `is_first` adds the query position
    /// and key position to the cross-attention's content terms. Returns the new `tgt`.
    #[track_caller]
    pub fn forward(
        &self,
        tgt: &Tensor<B, 3>,
        query_pos: &Tensor<B, 3>,
        query_sine_embed: &Tensor<B, 3>,
        memory: &Tensor<B, 3>,
        memory_pos: &Tensor<B, 3>,
        keys: DecoderKeys<'_, B>,
        is_first: bool,
    ) -> Tensor<B, 3> {
        let [b, nq, d] = tgt.dims();
        let [bm, nk, dm] = memory.dims();
        assert!(
            b == bm
                && d == dm
                && d == self.d_model()
                && query_pos.dims() == tgt.dims()
                && query_sine_embed.dims() == tgt.dims()
                && memory_pos.dims() == memory.dims(),
            "DecoderLayer::forward: tgt {:?}, query_pos {:?}, sine {:?}, memory {:?}, memory_pos {:?} (d_model {})",
            tgt.dims(),
            query_pos.dims(),
            query_sine_embed.dims(),
            memory.dims(),
            memory_pos.dims(),
            self.d_model()
        );
        let h = self.n_heads;
        let e = d / h;
        // 1. self-attention among the queries.
        let q = self.sa_qcontent_proj.forward(tgt) + self.sa_qpos_proj.forward(query_pos);
        let k = self.sa_kcontent_proj.forward(tgt) + self.sa_kpos_proj.forward(query_pos);
        let v = self.sa_v_proj.forward(tgt);
        let sa = attend(
            &heads(&q, h),
            &heads(&k, h),
            &heads(&v, h),
            None,
            1.0 / (e as f64).sqrt(),
            &self.self_attn.dropout,
        );
        let sa = self.self_attn.out_proj.forward(&merge(&sa));
        let x = self.norm1.forward(&tgt.add(&self.dropout1.forward(&sa)));

        // 2. conditional cross-attention.
        let mut qc = self.ca_qcontent_proj.forward(&x);
        let mut kc = self.ca_kcontent_proj.forward(memory);
        let vv = self.ca_v_proj.forward(memory);
        let kp = self.ca_kpos_proj.forward(memory_pos);
        if is_first {
            qc = qc + self.ca_qpos_proj.forward(query_pos);
            kc = kc + &kp;
        }
        let qs = self.ca_qpos_sine_proj.forward(query_sine_embed);
        let qh = Tensor::cat(&[qc.reshape([b, nq, h, e]), qs.reshape([b, nq, h, e])], 3);
        let kh = Tensor::cat(&[kc.reshape([b, nk, h, e]), kp.reshape([b, nk, h, e])], 3);
        let vh = vv.reshape([b, nk, h, e]);
        let scale = 1.0 / ((2 * e) as f64).sqrt();
        let ctx = match keys {
            CrossKeys::All(kpm) => {
                let p = |t: Tensor<B, 4>| t.permute([0, 2, 1, 3]);
                merge(&attend(
                    &p(qh),
                    &p(kh),
                    &p(vh),
                    kpm,
                    scale,
                    &self.cross_attn.dropout,
                ))
            }
            CrossKeys::Indexed(idx) => {
                gather_attention(&qh, &kh, &vh, idx, scale, &self.cross_attn.dropout)
                    .reshape([b, nq, d])
            }
        };
        let ca = self.cross_attn.out_proj.forward(&ctx);
        let x = self.norm2.forward(&x.add(&self.dropout2.forward(&ca)));

        // 3. feed-forward.
        let ff = self
            .linear2
            .forward(&self.dropout.forward(&self.linear1.forward(&x).relu()));
        self.norm3.forward(&x.add(&self.dropout3.forward(&ff)))
    }

    /// Re-seeds every dropout of the layer from `rng` (exact resume; see `models::mtr`).
    pub fn reseed(&mut self, rng: &mut StdRng) {
        for dr in [
            &mut self.self_attn.dropout,
            &mut self.cross_attn.dropout,
            &mut self.dropout,
            &mut self.dropout1,
            &mut self.dropout2,
            &mut self.dropout3,
        ] {
            reseed_dropout(dr, rng);
        }
    }
}

/// Replaces a dropout's RNG by one seeded from `rng`, keeping `p` and the mode.
pub fn reseed_dropout(d: &mut Dropout, rng: &mut StdRng) {
    let mode = d.mode;
    *d = Dropout::new(d.p, rng);
    d.mode = mode;
}
