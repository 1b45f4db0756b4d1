//! Multi-input composites as free functions: layer norm, scaled dot-product attention, k-NN.

use super::{check, wrap, wrap_int, BoolTensor, IntTensor, Tensor};
use crate::backend::{AttnMask, Backend};

/// Layer norm over the last dim with optional affine parameters of shape `[last]`.
#[track_caller]
pub fn layer_norm<B: Backend, const D: usize>(
    x: &Tensor<B, D>,
    gamma: Option<&Tensor<B, 1>>,
    beta: Option<&Tensor<B, 1>>,
    eps: f64,
) -> Tensor<B, D> {
    let s = x.shape();
    let last = *s.last().expect("layer_norm: rank 0 tensor");
    for p in [gamma, beta].into_iter().flatten() {
        check::same_shape(
            "layer_norm (affine parameter vs last dim)",
            &p.shape(),
            &[last],
        );
    }
    wrap(B::float_layer_norm(
        x.prim.clone(),
        gamma.map(|g| g.prim.clone()),
        beta.map(|b| b.prim.clone()),
        eps,
    ))
}

/// Attention masks at the tensor level (see [`AttnMask`]).
pub enum Mask<'a, B: Backend> {
    None,
    /// `[b, n_k]`, true = padded key (excluded).
    KeyPadding(&'a BoolTensor<B, 2>),
    /// Added to the `[b, h, n_q, n_k]` scores (broadcast); -inf excludes.
    Additive(&'a Tensor<B, 4>),
    Both(&'a BoolTensor<B, 2>, &'a Tensor<B, 4>),
}

/// Scaled dot-product attention `softmax(q k^T * scale + mask) v`, with `q [b, h, n_q, d]`,
/// `k [b, h, n_k, d]`, `v [b, h, n_k, d_v]`; `scale` defaults to `1/sqrt(d)` when `None`.
/// Queries that see no key give zeros.
#[track_caller]
pub fn attention<B: Backend>(
    q: &Tensor<B, 4>,
    k: &Tensor<B, 4>,
    v: &Tensor<B, 4>,
    mask: Mask<'_, B>,
    scale: Option<f64>,
) -> Tensor<B, 4> {
    let (qs, ks, vs) = (q.dims(), k.dims(), v.dims());
    let ok = qs[0] == ks[0]
        && ks[0] == vs[0]
        && qs[1] == ks[1]
        && ks[1] == vs[1]
        && qs[3] == ks[3]
        && ks[2] == vs[2];
    assert!(ok, "attention: q {qs:?}, k {ks:?}, v {vs:?} are incompatible (need [b,h,nq,d], [b,h,nk,d], [b,h,nk,dv])");
    let kp_check = |m: &BoolTensor<B, 2>| {
        check::same_shape(
            "attention (key padding mask vs [b, n_k])",
            &m.shape(),
            &[ks[0], ks[2]],
        );
    };
    let add_check = |a: &Tensor<B, 4>| {
        check::broadcast_to(
            "attention (additive mask)",
            &a.shape(),
            &[qs[0], qs[1], qs[2], ks[2]],
        );
    };
    let m = match mask {
        Mask::None => AttnMask::None,
        Mask::KeyPadding(kp) => {
            kp_check(kp);
            AttnMask::KeyPadding(kp.prim.clone())
        }
        Mask::Additive(a) => {
            add_check(a);
            AttnMask::Additive(a.prim.clone())
        }
        Mask::Both(kp, a) => {
            kp_check(kp);
            add_check(a);
            AttnMask::Both(kp.prim.clone(), a.prim.clone())
        }
    };
    let scale = scale.unwrap_or(1.0 / (qs[3] as f64).sqrt());
    wrap(B::float_attention(
        q.prim.clone(),
        k.prim.clone(),
        v.prim.clone(),
        m,
        scale,
    ))
}

/// The `k` nearest `points [b, m, c]` to each `query [b, n, c]`: (squared distances, indices),
/// nearest first; invalid points (`valid [b, m]` false) rank last at +inf.
#[track_caller]
pub fn knn<B: Backend>(
    query: &Tensor<B, 3>,
    points: &Tensor<B, 3>,
    valid: Option<&BoolTensor<B, 2>>,
    k: usize,
) -> (Tensor<B, 3>, IntTensor<B, 3>) {
    let (qs, ps) = (query.dims(), points.dims());
    assert!(
        qs[0] == ps[0] && qs[2] == ps[2],
        "knn: query {qs:?} and points {ps:?} differ in batch or channels"
    );
    assert!(
        k <= ps[1],
        "knn: k = {k} exceeds the {} points of shape {ps:?}",
        ps[1]
    );
    if let Some(v) = valid {
        check::same_shape("knn (valid mask vs [b, m])", &v.shape(), &[ps[0], ps[1]]);
    }
    let (d, i) = B::float_knn(
        query.prim.clone(),
        points.prim.clone(),
        valid.map(|v| v.prim.clone()),
        k,
    );
    (wrap(d), wrap_int(i))
}
