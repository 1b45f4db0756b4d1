//! GameFormer's decoder blocks (`reference/gameformer_dipp.md` sections 4.2-4.3; fixture README
//! section 8): the CrossTransformer (no residual from the query), the post-norm SelfTransformer,
//! the GMM head (means, log-sigmas and a score per mode) and the FutureEncoder that embeds the
//! previous level's trajectories. Paths are the official names (`cross_attention`, `norm_1`,
//! `ffn.0`, `ffn.3`, `gaussian.3`, `score.0`, `mlp.2`, `type_emb`).

use ptr_core::nn::{
    Dropout, Embedding, EmbeddingConfig, LayerNorm, LayerNormConfig, MhaConfig, MultiHeadAttention,
};
use ptr_core::prelude::*;
use rand::rngs::StdRng;

use super::seq::{Act, Seq};

/// `Linear(d, ffn) -> GELU -> Dropout -> Linear(ffn, d) -> Dropout` (Sequential indices 0 and 3).
#[derive(Clone, Debug)]
pub struct Ffn<B: Backend> {
    pub seq: Seq<B>,
    pub out_dropout: Dropout,
}

impl<B: Backend> Module<B> for Ffn<B> {
    fn visit<V: ParamVisitor<B>>(&self, prefix: &str, v: &mut V) {
        self.seq.visit(prefix, v);
    }
    fn visit_mut<V: ParamVisitorMut<B>>(&mut self, prefix: &str, v: &mut V) {
        self.seq.visit_mut(prefix, v);
        Module::<B>::visit_mut(
            &mut self.out_dropout,
            &ptr_core::nn::join_path(prefix, "4"),
            v,
        );
    }
}

impl<B: Backend> Ffn<B> {
    fn new(d: usize, ffn: usize, p: f64, device: &B::Device, rng: &mut StdRng) -> Self {
        Ffn {
            seq: Seq::new(&[d, ffn, d], Act::Gelu, Some(p), device, rng),
            out_dropout: Dropout::new(p, rng),
        }
    }
    pub fn forward<const D: usize>(&self, x: &Tensor<B, D>) -> Tensor<B, D> {
        self.out_dropout.forward(&self.seq.forward(x))
    }
}

/// Widths shared by the blocks.
#[derive(Clone, Copy, Debug)]
pub struct Widths {
    pub d: usize,
    pub heads: usize,
    pub ffn: usize,
    pub dropout: f64,
    /// The CrossTransformer adds its query to the attention output (the lite; README section 8:
    /// the official does not).
    pub query_residual: bool,
}

/// `a = LN1(MHA(q, kv, kv))`, `out = LN2(a + FFN(a))`: the query reaches the output only through
/// the attention weights (README section 8). With `query_residual` (the lite),
/// `a = LN1(q + MHA(q, kv, kv))`: with one context shared by every agent the attention weights
/// would be the only agent-specific path.
#[derive(Clone, Debug)]
pub struct CrossTransformer<B: Backend> {
    pub cross_attention: MultiHeadAttention<B>,
    pub norm_1: LayerNorm<B>,
    pub norm_2: LayerNorm<B>,
    pub ffn: Ffn<B>,
    pub query_residual: bool,
}

ptr_core::impl_module!(CrossTransformer {
    cross_attention,
    norm_1,
    norm_2,
    ffn
});

impl<B: Backend> CrossTransformer<B> {
    pub fn new(w: Widths, device: &B::Device, rng: &mut StdRng) -> Self {
        CrossTransformer {
            cross_attention: MhaConfig::new(w.d, w.heads)
                .with_dropout(w.dropout)
                .init(device, rng),
            norm_1: LayerNormConfig::new(w.d).init(device),
            norm_2: LayerNormConfig::new(w.d).init(device),
            ffn: Ffn::new(w.d, w.ffn, w.dropout, device, rng),
            query_residual: w.query_residual,
        }
    }

    /// `q [n, m, d]` over `kv [n, k, d]` with `mask [n, k]` (`true` = padded key).
    pub fn forward(
        &self,
        q: &Tensor<B, 3>,
        kv: &Tensor<B, 3>,
        mask: &BoolTensor<B, 2>,
    ) -> Tensor<B, 3> {
        let a = self.cross_attention.forward(q, kv, kv, Some(mask), false).0;
        let a = if self.query_residual { a.add(q) } else { a };
        let a = self.norm_1.forward(&a);
        self.norm_2.forward(&self.ffn.forward(&a).add(&a))
    }
}

/// `a = LN1(x + MHA(x, x, x))`, `out = LN2(a + FFN(a))`.
#[derive(Clone, Debug)]
pub struct SelfTransformer<B: Backend> {
    pub self_attention: MultiHeadAttention<B>,
    pub norm_1: LayerNorm<B>,
    pub norm_2: LayerNorm<B>,
    pub ffn: Ffn<B>,
}

ptr_core::impl_module!(SelfTransformer {
    self_attention,
    norm_1,
    norm_2,
    ffn
});

impl<B: Backend> SelfTransformer<B> {
    pub fn new(w: Widths, device: &B::Device, rng: &mut StdRng) -> Self {
        SelfTransformer {
            self_attention: MhaConfig::new(w.d, w.heads)
                .with_dropout(w.dropout)
                .init(device, rng),
            norm_1: LayerNormConfig::new(w.d).init(device),
            norm_2: LayerNormConfig::new(w.d).init(device),
            ffn: Ffn::new(w.d, w.ffn, w.dropout, device, rng),
        }
    }

    /// `x [n, k, d]`, `mask [n, k]`.
    pub fn forward(&self, x: &Tensor<B, 3>, mask: &BoolTensor<B, 2>) -> Tensor<B, 3> {
        let a = self.self_attention.forward(x, x, x, Some(mask), false).0;
        let a = self.norm_1.forward(&a.add(x));
        self.norm_2.forward(&self.ffn.forward(&a).add(&a))
    }
}

/// Per mode: `gaussian` `d -> 2d -> ELU -> Dropout -> T*(4+e)` (mu_x, mu_y, log_sig_x, log_sig_y
/// per step, then the planning components' `e` extra channels of the step, 0 in GameFormer) and
/// `score` `d -> d/4 -> ELU -> Dropout -> 1`.
#[derive(Clone, Debug)]
pub struct GmmPredictor<B: Backend> {
    pub gaussian: Seq<B>,
    pub score: Seq<B>,
}

ptr_core::impl_module!(GmmPredictor { gaussian, score });

impl<B: Backend> GmmPredictor<B> {
    pub fn new(
        w: Widths,
        future_len: usize,
        extra: usize,
        device: &B::Device,
        rng: &mut StdRng,
    ) -> Self {
        let p = Some(w.dropout);
        let out = future_len * (4 + extra);
        GmmPredictor {
            gaussian: Seq::new(&[w.d, 2 * w.d, out], Act::Elu, p, device, rng),
            score: Seq::new(&[w.d, w.d / 4, 1], Act::Elu, p, device, rng),
        }
    }

    /// `x [n, m, d]` -> (`[n, m, T * (4 + e)]`, scores `[n, m]`).
    pub fn forward(&self, x: &Tensor<B, 3>) -> (Tensor<B, 3>, Tensor<B, 2>) {
        let [n, m, _] = x.dims();
        (
            self.gaussian.forward(x),
            self.score.forward(x).reshape([n, m]),
        )
    }
}

/// Embeds the previous level's means (README section 8): per step `(x, y, theta, vx, vy, L, W, H)`
/// with `theta = atan2(dy, max(dx, 1e-3))` and `v = d/0.1` of the step differences from the current
/// position, the means detached; MLP `8 -> d/4 -> ReLU -> d`, max over the steps,
/// `+ type_emb[type at t]`. One instance serves every level.
#[derive(Clone, Debug)]
pub struct FutureEncoder<B: Backend> {
    pub mlp: Seq<B>,
    pub type_emb: Embedding<B>,
}

ptr_core::impl_module!(FutureEncoder { mlp, type_emb });

impl<B: Backend> FutureEncoder<B> {
    pub fn new(d: usize, device: &B::Device, rng: &mut StdRng) -> Self {
        FutureEncoder {
            mlp: Seq::new(&[8, d / 4, d], Act::Relu, None, device, rng),
            type_emb: EmbeddingConfig::new(4, d)
                .with_padding_idx(0)
                .init(device, rng),
        }
    }

    /// `xy [b, n, m, T, 2]` (means) and `current [b, n, 9]` -> `[b, n, m, d]`.
    pub fn forward(&self, xy: &Tensor<B, 5>, current: &Tensor<B, 3>) -> Tensor<B, 4> {
        let [b, n, m, t, _] = xy.dims();
        let xy = xy.detach();
        let cur: Tensor<B, 5> = current
            .narrow(2, 0, 2)
            .reshape([b, n, 1, 1, 2])
            .expand([b, n, m, 1, 2]);
        let path = Tensor::cat(&[cur, xy.clone()], 3);
        let dxy = path.narrow(3, 1, t).sub(&path.narrow(3, 0, t));
        let theta = dxy
            .narrow(4, 1, 1)
            .atan2(&dxy.narrow(4, 0, 1).clamp_min(1e-3));
        let v = dxy.div_scalar(0.1);
        let size: Tensor<B, 5> = current
            .narrow(2, 5, 3)
            .reshape([b, n, 1, 1, 3])
            .expand([b, n, m, t, 3]);
        let feat = Tensor::cat(&[xy, theta, v, size], 4).detach();
        let h = self.mlp.forward(&feat);
        let d = h.dims()[4];
        let pooled: Tensor<B, 4> = h.max_dim(3).reshape([b, n, m, d]);
        let ty: IntTensor<B, 2> = current.narrow(2, 8, 1).reshape([b, n]).int();
        let emb: Tensor<B, 3> = self.type_emb.forward(&ty);
        pooled + emb.reshape([b, n, 1, d])
    }
}
