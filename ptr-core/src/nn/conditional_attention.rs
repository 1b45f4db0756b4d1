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
            cross_attn: ProjectedAttention::new(d, self.n_heads, self.dropout, device, rng),
            n_heads: self.n_heads,
        }
    }
}

/// Multi-head attention over already projected queries, keys and values, then the output
/// projection (path `out_proj`): the attention core of MTR's decoder layers, whose q/k/v
/// projections are separate Linear layers (`sa_qcontent_proj`, ...). Queries and keys may be
/// wider than values (the conditional concatenation).
#[derive(Clone, Debug)]
pub struct ProjectedAttention<B: Backend> {
    pub out_proj: Linear<B>,
    pub dropout: Dropout,
    pub n_heads: usize,
}

crate::impl_module!(ProjectedAttention { out_proj, dropout });

impl<B: Backend> ProjectedAttention<B> {
    /// A core of width `d` (out-projection `d -> d`, zero bias as PyTorch's MHA).
    pub fn new(
        d: usize,
        n_heads: usize,
        dropout: f64,
        device: &B::Device,
        rng: &mut StdRng,
    ) -> Self {
        let mut out_proj = LinearConfig::new(d, d).init(device, rng);
        out_proj.bias = Some(super::param::Param::new(Tensor::zeros([d], device)));
        ProjectedAttention {
            out_proj,
            dropout: Dropout::new(dropout, rng),
            n_heads,
        }
    }

    /// `q [b, nq, h * e]`, `k [b, nk, h * e]`, `v [b, nk, h * ev]` -> `[b, nq, d]`; `scale`
    /// defaults to `1/sqrt(e)`.
    #[track_caller]
    pub fn forward(
        &self,
        q: &Tensor<B, 3>,
        k: &Tensor<B, 3>,
        v: &Tensor<B, 3>,
        keys: CrossKeys<'_, B>,
        scale: Option<f64>,
    ) -> Tensor<B, 3> {
        let h = self.n_heads;
        let [b, nq, dq] = q.dims();
        let [bk, nk, dk] = k.dims();
        let [_, nv, dv] = v.dims();
        assert!(
            b == bk && dq == dk && nk == nv && dq.is_multiple_of(h) && dv.is_multiple_of(h),
            "ProjectedAttention: q {:?}, k {:?}, v {:?} with {h} heads",
            q.dims(),
            k.dims(),
            v.dims()
        );
        let (e, ev) = (dq / h, dv / h);
        let scale = scale.unwrap_or(1.0 / (e as f64).sqrt());
        let qh = q.reshape([b, nq, h, e]);
        let kh = k.reshape([b, nk, h, e]);
        let vh = v.reshape([b, nk, h, ev]);
        let ctx = match keys {
            CrossKeys::All(kpm) => {
                let p = |x: Tensor<B, 4>| x.permute([0, 2, 1, 3]);
                let (ctx, _) = attend(
                    &p(qh),
                    &p(kh),
                    &p(vh),
                    kpm,
                    &self.dropout,
                    false,
                    Some(scale),
                );
                merge_heads(&ctx)
            }
            CrossKeys::Indexed(idx) => {
                gather_attention(&qh, &kh, &vh, idx, scale, &self.dropout).reshape([b, nq, h * ev])
            }
        };
        self.out_proj.forward(&ctx)
    }
}

#[derive(Clone, Debug)]
pub struct ConditionalCrossAttention<B: Backend> {
    pub ca_qcontent_proj: Linear<B>,
    pub ca_qpos_proj: Option<Linear<B>>,
    pub ca_kcontent_proj: Linear<B>,
    pub ca_kpos_proj: Linear<B>,
    pub ca_v_proj: Linear<B>,
    pub ca_qpos_sine_proj: Linear<B>,
    pub cross_attn: ProjectedAttention<B>,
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
        let cat = |a: Tensor<B, 3>, b2: Tensor<B, 3>, n: usize| -> Tensor<B, 3> {
            let t: Tensor<B, 4> =
                Tensor::cat(&[a.reshape([b, n, h, e]), b2.reshape([b, n, h, e])], 3);
            t.reshape([b, n, 2 * d])
        };
        let qh = cat(q, qs, nq);
        let kh = cat(k, kp, nk);
        let scale = 1.0 / ((2 * e) as f64).sqrt();
        self.cross_attn.forward(&qh, &kh, &v, keys, Some(scale))
    }
}
