//! The conditional cross-attention of MTR's decoder (DAB-DETR / Conditional-DETR style,
//! `reference/mtr.md` section 3.4): content and positional parts are projected separately and
//! concatenated per head, `q_h = [q_h | qs_h]`, `k_h = [k_h | kp_h]`, scale `1/sqrt(2 * head_dim)`,
//! values of width `d`. `q = Wqc tgt (+ Wqp query_pos)`, `k = Wkc mem (+ kp)`, `kp = Wkp mem_pos`,
//! `qs = Wqs query_sine_embed`, `v = Wv mem`; the `+` terms are used only with `use_query_pos`
//! (MTR: the first layer). Keys are either all memory tokens (with a key padding mask) or, per
//! query, the rows of an index list (MTR's map branch over collected polylines, `-1` = none).
//! Parameter paths follow MTR: `ca_qcontent_proj`, `ca_qpos_proj`, `ca_kcontent_proj`,
//! `ca_kpos_proj`, `ca_v_proj`, `ca_qpos_sine_proj`, `cross_attn.out_proj`.

use super::attention::{attend, merge_heads};
use super::dropout::Dropout;
use super::linear::{Linear, LinearConfig};
use super::local::gather_attention;
use crate::backend::Backend;
use crate::tensor::{BoolTensor, IntTensor, Tensor};
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConditionalCrossAttentionConfig {
    pub d_model: usize,
    pub n_heads: usize,
    #[serde(default)]
    pub dropout: f64,
    /// Add the projected query position to q and the key position to k (MTR's first layer).
    pub use_query_pos: bool,
}

impl ConditionalCrossAttentionConfig {
    pub fn new(d_model: usize, n_heads: usize, use_query_pos: bool) -> Self {
        ConditionalCrossAttentionConfig {
            d_model,
            n_heads,
            dropout: 0.0,
            use_query_pos,
        }
    }
    pub fn with_dropout(mut self, p: f64) -> Self {
        self.dropout = p;
        self
    }
    #[track_caller]
    pub fn init<B: Backend>(
        &self,
        device: &B::Device,
        rng: &mut StdRng,
    ) -> ConditionalCrossAttention<B> {
        let d = self.d_model;
        assert!(
            self.n_heads > 0 && d.is_multiple_of(self.n_heads),
            "ConditionalCrossAttentionConfig: d_model {d} not divisible by n_heads {}",
            self.n_heads
        );
        let lin = |rng: &mut StdRng| LinearConfig::new(d, d).init(device, rng);
        ConditionalCrossAttention {
            ca_qcontent_proj: lin(rng),
            ca_qpos_proj: if self.use_query_pos {
                Some(lin(rng))
            } else {
                None
            },
            ca_kcontent_proj: lin(rng),
            ca_kpos_proj: lin(rng),
            ca_v_proj: lin(rng),
            ca_qpos_sine_proj: lin(rng),
            cross_attn: CrossAttnOut {
                out_proj: lin(rng),
                dropout: Dropout::new(self.dropout, rng),
            },
            n_heads: self.n_heads,
        }
    }
}

/// The attention core's output projection (path `cross_attn.out_proj`) and weight dropout.
#[derive(Clone, Debug)]
pub struct CrossAttnOut<B: Backend> {
    pub out_proj: Linear<B>,
    pub dropout: Dropout,
}

crate::impl_module!(CrossAttnOut { out_proj, dropout });

#[derive(Clone, Debug)]
pub struct ConditionalCrossAttention<B: Backend> {
    pub ca_qcontent_proj: Linear<B>,
    pub ca_qpos_proj: Option<Linear<B>>,
    pub ca_kcontent_proj: Linear<B>,
    pub ca_kpos_proj: Linear<B>,
    pub ca_v_proj: Linear<B>,
    pub ca_qpos_sine_proj: Linear<B>,
    pub cross_attn: CrossAttnOut<B>,
    pub n_heads: usize,
}

crate::impl_module!(ConditionalCrossAttention {
    ca_qcontent_proj,
    ca_qpos_proj,
    ca_kcontent_proj,
    ca_kpos_proj,
    ca_v_proj,
    ca_qpos_sine_proj,
    cross_attn
});

/// Which keys each query sees.
pub enum CrossKeys<'a, B: Backend> {
    /// All memory tokens, `true` = padded (excluded), `[b, nk]`.
    All(Option<&'a BoolTensor<B, 2>>),
    /// Per query, rows of the memory `[b, nq, K]` (`-1` = none).
    Indexed(&'a IntTensor<B, 3>),
}

impl<B: Backend> ConditionalCrossAttention<B> {
    /// `tgt, query_sine_embed [b, nq, d]`, `query_pos [b, nq, d]` (required with
    /// `use_query_pos`), `memory, memory_pos [b, nk, d]` (`memory_pos` = sine embedding of the key
    /// positions). Returns `[b, nq, d]` (before residual and norm).
    #[track_caller]
    pub fn forward(
        &self,
        tgt: &Tensor<B, 3>,
        query_pos: Option<&Tensor<B, 3>>,
        query_sine_embed: &Tensor<B, 3>,
        memory: &Tensor<B, 3>,
        memory_pos: &Tensor<B, 3>,
        keys: CrossKeys<'_, B>,
    ) -> Tensor<B, 3> {
        let [b, nq, d] = tgt.dims();
        let [bm, nk, dm] = memory.dims();
        assert!(
            b == bm && d == dm && memory_pos.dims() == memory.dims(),
            "ConditionalCrossAttention: tgt {:?}, memory {:?}, memory_pos {:?}",
            tgt.dims(),
            memory.dims(),
            memory_pos.dims()
        );
        let h = self.n_heads;
        let e = d / h;
        let mut q = self.ca_qcontent_proj.forward(tgt);
        let mut k = self.ca_kcontent_proj.forward(memory);
        let v = self.ca_v_proj.forward(memory);
        let kp = self.ca_kpos_proj.forward(memory_pos);
        if let Some(qp) = &self.ca_qpos_proj {
            let pos = query_pos.expect("ConditionalCrossAttention: use_query_pos needs query_pos");
            q = q + qp.forward(pos);
            k = k + &kp;
        }
        let qs = self.ca_qpos_sine_proj.forward(query_sine_embed);
        let qh = Tensor::cat(&[q.reshape([b, nq, h, e]), qs.reshape([b, nq, h, e])], 3);
        let kh = Tensor::cat(&[k.reshape([b, nk, h, e]), kp.reshape([b, nk, h, e])], 3);
        let vh = v.reshape([b, nk, h, e]);
        let scale = 1.0 / ((2 * e) as f64).sqrt();
        let ctx = match keys {
            CrossKeys::All(kpm) => {
                let p = |x: Tensor<B, 4>| x.permute([0, 2, 1, 3]);
                let (ctx, _) = attend(
                    &p(qh),
                    &p(kh),
                    &p(vh),
                    kpm,
                    &self.cross_attn.dropout,
                    false,
                    Some(scale),
                );
                merge_heads(&ctx)
            }
            CrossKeys::Indexed(idx) => {
                gather_attention(&qh, &kh, &vh, idx, scale, &self.cross_attn.dropout)
                    .reshape([b, nq, d])
            }
        };
        self.cross_attn.out_proj.forward(&ctx)
    }
}
