//! Backward rule of the fused gather attention (`Backend::float_gather_attention`, MTR's local
//! and collected-map attention, `reference/mtr.md` section 2.3): the forward runs the inner
//! backend's kernel once and the rule calls its backward kernel, which recomputes the weights
//! from q, k and the index instead of keeping the gathered `[b, n, K, h, e]` tensors alive.
//! The dropout multiplier is a constant of the op (no gradient flows into a mask).

use super::ops_core::{track, tracked};
use super::AdTensor;
use crate::backend::Backend;

pub(crate) fn gather_attention<B: Backend>(
    q: AdTensor<B>,
    k: AdTensor<B>,
    v: AdTensor<B>,
    index: B::IntPrim,
    scale: f64,
    drop: Option<AdTensor<B>>,
) -> AdTensor<B> {
    let drop = drop.map(|d| d.inner);
    let Some(parents) = track(&[&q, &k, &v]) else {
        return AdTensor::untracked(B::float_gather_attention(
            q.inner, k.inner, v.inner, index, scale, drop,
        ));
    };
    let (qs, ks, vs, is) = (
        q.inner.clone(),
        k.inner.clone(),
        v.inner.clone(),
        index.clone(),
    );
    let ds = drop.clone();
    let y = B::float_gather_attention(q.inner, k.inner, v.inner, index, scale, drop);
    tracked("gather_attention", parents, y, move |g, needs| {
        let (dq, dk, dv) = B::float_gather_attention_backward(qs, ks, vs, is, scale, ds, g);
        vec![
            needs[0].then_some(dq),
            needs[1].then_some(dk),
            needs[2].then_some(dv),
        ]
    })
}
