//! Composite ops built only on Backend primitives: the default implementations behind the
//! trait's default methods. A backend may override any of them with a fused kernel; these stay the
//! reference the conformance suite compares the overrides against. Under `Autodiff`, a composite
//! without its own rule differentiates through the primitives it calls.

use crate::backend::{AttnMask, Backend, BoolPrim, FloatPrim, IntPrim};
use crate::element::FloatElement;
use crate::ops::{BinaryOp, CmpOp, ScalarOp, UnaryOp};
use num_traits::Float;
use std::ops::Range;

#[inline]
fn el<B: Backend>(v: f64) -> B::FloatElem {
    B::FloatElem::from_f64_lossy(v)
}

fn scalar<B: Backend>(x: FloatPrim<B>, s: f64, op: ScalarOp) -> FloatPrim<B> {
    B::float_scalar(x, el::<B>(s), op)
}

/// `op(a) @ op(b)` by permuting the last two dims first.
pub fn matmul_t<B: Backend>(a: FloatPrim<B>, b: FloatPrim<B>, ta: bool, tb: bool) -> FloatPrim<B> {
    let a = if ta { transpose_last::<B>(a) } else { a };
    let b = if tb { transpose_last::<B>(b) } else { b };
    B::float_matmul(a, b)
}

/// Swaps the last two dims.
pub fn transpose_last<B: Backend>(x: FloatPrim<B>) -> FloatPrim<B> {
    let r = B::float_shape(&x).len();
    let mut perm: Vec<usize> = (0..r).collect();
    perm.swap(r - 2, r - 1);
    B::float_permute(x, &perm)
}

pub fn mean_dim<B: Backend>(x: FloatPrim<B>, dim: usize) -> FloatPrim<B> {
    let n = B::float_shape(&x)[dim];
    let s = B::float_sum_dim(x, dim);
    // Mean of an empty dim is NaN, as in PyTorch.
    scalar::<B>(s, n as f64, ScalarOp::Div)
}

pub fn sum_all<B: Backend>(x: FloatPrim<B>) -> FloatPrim<B> {
    let n = crate::shape::numel(&B::float_shape(&x));
    let flat = B::float_reshape(x, &[n]);
    B::float_sum_dim(flat, 0)
}

pub fn topk<B: Backend>(
    x: FloatPrim<B>,
    k: usize,
    dim: usize,
    largest: bool,
) -> (FloatPrim<B>, IntPrim<B>) {
    let shape = B::float_shape(&x);
    let (v, i) = B::float_sort(x, dim, largest);
    let ranges: Vec<Range<usize>> = shape
        .iter()
        .enumerate()
        .map(|(d, &s)| if d == dim { 0..k } else { 0..s })
        .collect();
    (B::float_slice(v, &ranges), B::int_slice(i, &ranges))
}

pub fn sigmoid<B: Backend>(x: FloatPrim<B>) -> FloatPrim<B> {
    // 1 / (1 + exp(-x)); exp overflow to +inf gives the correct limit 0.
    let e = B::float_unary(B::float_unary(x, UnaryOp::Neg), UnaryOp::Exp);
    scalar::<B>(scalar::<B>(e, 1.0, ScalarOp::Add), 1.0, ScalarOp::RDiv)
}

pub fn tanh<B: Backend>(x: FloatPrim<B>) -> FloatPrim<B> {
    // tanh(x) = 2 sigmoid(2x) - 1.
    let s = sigmoid::<B>(scalar::<B>(x, 2.0, ScalarOp::Mul));
    scalar::<B>(scalar::<B>(s, 2.0, ScalarOp::Mul), 1.0, ScalarOp::Sub)
}

pub fn relu<B: Backend>(x: FloatPrim<B>) -> FloatPrim<B> {
    B::float_clamp(x, el::<B>(0.0), B::FloatElem::infinity())
}

pub fn gelu<B: Backend>(x: FloatPrim<B>) -> FloatPrim<B> {
    // x * 0.5 * (1 + erf(x / sqrt 2)).
    let e = B::float_unary(
        scalar::<B>(x.clone(), std::f64::consts::FRAC_1_SQRT_2, ScalarOp::Mul),
        UnaryOp::Erf,
    );
    let phi = scalar::<B>(scalar::<B>(e, 1.0, ScalarOp::Add), 0.5, ScalarOp::Mul);
    B::float_binary(x, phi, BinaryOp::Mul)
}

pub fn elu<B: Backend>(x: FloatPrim<B>, alpha: B::FloatElem) -> FloatPrim<B> {
    // x > 0 ? x : alpha (exp(x) - 1); exp of the clamped value keeps the unused branch finite.
    let pos = B::float_cmp_scalar(x.clone(), el::<B>(0.0), CmpOp::Gt);
    let neg_part = B::float_clamp(x.clone(), B::FloatElem::neg_infinity(), el::<B>(0.0));
    let em1 = scalar::<B>(B::float_unary(neg_part, UnaryOp::Exp), 1.0, ScalarOp::Sub);
    let neg = B::float_scalar(em1, alpha, ScalarOp::Mul);
    B::float_where(pos, x, neg)
}

pub fn softplus<B: Backend>(x: FloatPrim<B>) -> FloatPrim<B> {
    // max(x, 0) + log1p(exp(-|x|)).
    let a = B::float_unary(B::float_unary(x.clone(), UnaryOp::Abs), UnaryOp::Neg);
    let l = B::float_unary(B::float_unary(a, UnaryOp::Exp), UnaryOp::Log1p);
    B::float_binary(relu::<B>(x), l, BinaryOp::Add)
}

pub fn softmax<B: Backend>(x: FloatPrim<B>, dim: usize) -> FloatPrim<B> {
    let (m, _) = B::float_max_dim(x.clone(), dim);
    let e = B::float_unary(B::float_binary(x, m, BinaryOp::Sub), UnaryOp::Exp);
    let s = B::float_sum_dim(e.clone(), dim);
    B::float_binary(e, s, BinaryOp::Div)
}

pub fn softmax_backward<B: Backend>(y: FloatPrim<B>, g: FloatPrim<B>, dim: usize) -> FloatPrim<B> {
    let gy = B::float_binary(g.clone(), y.clone(), BinaryOp::Mul);
    let s = B::float_sum_dim(gy, dim);
    B::float_binary(y, B::float_binary(g, s, BinaryOp::Sub), BinaryOp::Mul)
}

pub fn log_softmax<B: Backend>(x: FloatPrim<B>, dim: usize) -> FloatPrim<B> {
    let (m, _) = B::float_max_dim(x.clone(), dim);
    let z = B::float_binary(x, m, BinaryOp::Sub);
    let lse = B::float_unary(
        B::float_sum_dim(B::float_unary(z.clone(), UnaryOp::Exp), dim),
        UnaryOp::Log,
    );
    B::float_binary(z, lse, BinaryOp::Sub)
}

pub fn masked_softmax<B: Backend>(x: FloatPrim<B>, mask: BoolPrim<B>, dim: usize) -> FloatPrim<B> {
    let ninf = B::FloatElem::neg_infinity();
    let xf = B::float_mask_fill(x, mask, ninf);
    let (m, _) = B::float_max_dim(xf.clone(), dim);
    // Fully excluded rows: shift by 0 instead of -inf so exp gives 0, not NaN.
    let dead = B::float_cmp_scalar(m.clone(), ninf, CmpOp::Eq);
    let m = B::float_mask_fill(m, dead, el::<B>(0.0));
    let e = B::float_unary(B::float_binary(xf, m, BinaryOp::Sub), UnaryOp::Exp);
    let s = B::float_sum_dim(e.clone(), dim);
    let s = B::float_clamp(
        s,
        B::FloatElem::min_positive_value(),
        B::FloatElem::infinity(),
    );
    B::float_binary(e, s, BinaryOp::Div)
}

/// Mean and `1 / sqrt(var + eps)` over the last dim (keepdim).
fn ln_stats<B: Backend>(x: &FloatPrim<B>, eps: f64) -> (FloatPrim<B>, FloatPrim<B>) {
    let last = B::float_shape(x).len() - 1;
    let mu = mean_dim::<B>(x.clone(), last);
    let xc = B::float_binary(x.clone(), mu.clone(), BinaryOp::Sub);
    let var = mean_dim::<B>(B::float_binary(xc.clone(), xc, BinaryOp::Mul), last);
    let rstd = B::float_unary(
        B::float_unary(scalar::<B>(var, eps, ScalarOp::Add), UnaryOp::Sqrt),
        UnaryOp::Recip,
    );
    (mu, rstd)
}

/// Reshapes a `[d]` affine parameter to broadcast against `[.., d]` of rank `r`.
fn affine_view<B: Backend>(p: FloatPrim<B>, r: usize) -> FloatPrim<B> {
    let d = B::float_shape(&p)[0];
    let mut s = vec![1usize; r];
    s[r - 1] = d;
    B::float_reshape(p, &s)
}

pub fn layer_norm<B: Backend>(
    x: FloatPrim<B>,
    gamma: Option<FloatPrim<B>>,
    beta: Option<FloatPrim<B>>,
    eps: f64,
) -> FloatPrim<B> {
    let r = B::float_shape(&x).len();
    let (mu, rstd) = ln_stats::<B>(&x, eps);
    let mut y = B::float_binary(B::float_binary(x, mu, BinaryOp::Sub), rstd, BinaryOp::Mul);
    if let Some(g) = gamma {
        y = B::float_binary(y, affine_view::<B>(g, r), BinaryOp::Mul);
    }
    if let Some(b) = beta {
        y = B::float_binary(y, affine_view::<B>(b, r), BinaryOp::Add);
    }
    y
}

/// Sums a `[.., d]` tensor down to `[d]`.
fn sum_to_last<B: Backend>(x: FloatPrim<B>) -> FloatPrim<B> {
    let shape = B::float_shape(&x);
    let d = *shape.last().expect("rank >= 1");
    let rows = crate::shape::numel(&shape[..shape.len() - 1]);
    let x = B::float_reshape(x, &[rows, d]);
    B::float_reshape(B::float_sum_dim(x, 0), &[d])
}

pub fn layer_norm_backward<B: Backend>(
    x: FloatPrim<B>,
    gamma: Option<FloatPrim<B>>,
    g: FloatPrim<B>,
    eps: f64,
) -> (FloatPrim<B>, Option<FloatPrim<B>>, Option<FloatPrim<B>>) {
    let r = B::float_shape(&x).len();
    let last = r - 1;
    let (mu, rstd) = ln_stats::<B>(&x, eps);
    let xhat = B::float_binary(
        B::float_binary(x, mu, BinaryOp::Sub),
        rstd.clone(),
        BinaryOp::Mul,
    );
    let (dgamma, dbeta, dxhat) = match gamma {
        Some(gm) => {
            let dgamma = sum_to_last::<B>(B::float_binary(g.clone(), xhat.clone(), BinaryOp::Mul));
            let dbeta = sum_to_last::<B>(g.clone());
            let dxhat = B::float_binary(g, affine_view::<B>(gm, r), BinaryOp::Mul);
            (Some(dgamma), Some(dbeta), dxhat)
        }
        None => (None, None, g),
    };
    // dx = rstd * (dxhat - mean(dxhat) - xhat * mean(dxhat * xhat)).
    let m1 = mean_dim::<B>(dxhat.clone(), last);
    let m2 = mean_dim::<B>(
        B::float_binary(dxhat.clone(), xhat.clone(), BinaryOp::Mul),
        last,
    );
    let inner = B::float_binary(
        B::float_binary(dxhat, m1, BinaryOp::Sub),
        B::float_binary(xhat, m2, BinaryOp::Mul),
        BinaryOp::Sub,
    );
    (B::float_binary(inner, rstd, BinaryOp::Mul), dgamma, dbeta)
}

pub fn attention<B: Backend>(
    q: FloatPrim<B>,
    k: FloatPrim<B>,
    v: FloatPrim<B>,
    mask: AttnMask<B>,
    scale: f64,
) -> FloatPrim<B> {
    B::float_matmul(attention_weights::<B>(q, k, mask, scale), v)
}

/// `softmax(q k^T * scale + mask)` over the last dim, `[b, h, n_q, n_k]`.
pub fn attention_weights<B: Backend>(
    q: FloatPrim<B>,
    k: FloatPrim<B>,
    mask: AttnMask<B>,
    scale: f64,
) -> FloatPrim<B> {
    // Scaling q ([.., n_q, d]) instead of the scores ([.., n_q, n_k]) saves a pass over the
    // largest tensor of the op, forward and backward.
    let scores = B::float_matmul_t(scalar::<B>(q, scale, ScalarOp::Mul), k, false, true);
    let sshape = B::float_shape(&scores);
    let kp_to_mask = |kp: BoolPrim<B>| {
        let s = B::bool_shape(&kp);
        B::bool_reshape(kp, &[s[0], 1, 1, s[1]])
    };
    match mask {
        AttnMask::None => B::float_softmax(scores, 3),
        AttnMask::KeyPadding(kp) => B::float_masked_softmax(scores, kp_to_mask(kp), 3),
        AttnMask::Additive(add) => {
            let add = B::float_expand(add, &sshape);
            masked_softmax_additive::<B>(scores, add)
        }
        AttnMask::Both(kp, add) => {
            let add = B::float_expand(add, &sshape);
            let s = B::float_binary(scores, add, BinaryOp::Add);
            B::float_masked_softmax(s, kp_to_mask(kp), 3)
        }
    }
}

/// `(dq, dk, dv)` of `attention` for upstream `g`: with weights `p`, `dv = p^T g`,
/// `ds = p * (g v^T - rowsum(p * g v^T))` (masked entries have `p = 0`, so `ds = 0` there),
/// `dq = scale ds k`, `dk = scale ds^T q`.
pub fn attention_backward<B: Backend>(
    q: FloatPrim<B>,
    k: FloatPrim<B>,
    v: FloatPrim<B>,
    mask: AttnMask<B>,
    scale: f64,
    g: FloatPrim<B>,
) -> (FloatPrim<B>, FloatPrim<B>, FloatPrim<B>) {
    let p = attention_weights::<B>(q.clone(), k.clone(), mask, scale);
    let dv = B::float_matmul_t(p.clone(), g.clone(), true, false);
    let dp = B::float_matmul_t(g, v, false, true);
    let ds = B::float_softmax_backward(p, dp, 3);
    let dq = scalar::<B>(B::float_matmul(ds.clone(), k), scale, ScalarOp::Mul);
    let dk = scalar::<B>(B::float_matmul_t(ds, q, true, false), scale, ScalarOp::Mul);
    (dq, dk, dv)
}

/// Softmax of `scores + add` over the last dim where -inf entries of `add` are excluded and rows with
/// every entry excluded give zeros.
pub fn masked_softmax_additive<B: Backend>(
    scores: FloatPrim<B>,
    add: FloatPrim<B>,
) -> FloatPrim<B> {
    let r = B::float_shape(&scores).len();
    let s = B::float_binary(scores, add, BinaryOp::Add);
    let dead = B::float_cmp_scalar(s.clone(), B::FloatElem::neg_infinity(), CmpOp::Eq);
    B::float_masked_softmax(s, dead, r - 1)
}

pub fn masked_max<B: Backend>(x: FloatPrim<B>, valid: BoolPrim<B>, dim: usize) -> FloatPrim<B> {
    let shape = B::float_shape(&x);
    let valid = B::bool_expand(valid, &shape);
    let invalid = B::bool_not(valid.clone());
    let xf = B::float_mask_fill(x, invalid, B::FloatElem::neg_infinity());
    let (m, _) = B::float_max_dim(xf, dim);
    let any = B::int_cmp_scalar(B::int_sum_dim(B::bool_to_int(valid), dim), 0, CmpOp::Eq);
    B::float_mask_fill(m, any, el::<B>(0.0))
}

pub fn knn<B: Backend>(
    query: FloatPrim<B>,
    points: FloatPrim<B>,
    valid: Option<BoolPrim<B>>,
    k: usize,
) -> (FloatPrim<B>, IntPrim<B>) {
    // |q - p|^2 = |q|^2 - 2 q.p + |p|^2, clamped at 0 against rounding.
    let qq = B::float_sum_dim(
        B::float_binary(query.clone(), query.clone(), BinaryOp::Mul),
        2,
    );
    let pp = B::float_sum_dim(
        B::float_binary(points.clone(), points.clone(), BinaryOp::Mul),
        2,
    );
    let pp = transpose_last::<B>(pp);
    let qp = B::float_matmul_t(query, points, false, true);
    let d = B::float_binary(
        B::float_binary(qq, scalar::<B>(qp, -2.0, ScalarOp::Mul), BinaryOp::Add),
        pp,
        BinaryOp::Add,
    );
    let mut d = B::float_clamp(d, el::<B>(0.0), B::FloatElem::infinity());
    if let Some(valid) = valid {
        let s = B::bool_shape(&valid);
        let invalid = B::bool_not(B::bool_reshape(valid, &[s[0], 1, s[1]]));
        d = B::float_mask_fill(d, invalid, B::FloatElem::infinity());
    }
    B::float_topk(d, k, 2, false)
}

/// Sums `x` (shape `to` broadcast up) back down to shape `to`: the gradient of a broadcast.
pub fn sum_to_shape<B: Backend>(x: FloatPrim<B>, to: &[usize]) -> FloatPrim<B> {
    let from = B::float_shape(&x);
    if from == to {
        return x;
    }
    let mut x = x;
    for d in crate::shape::broadcast_dims(to, &from) {
        x = B::float_sum_dim(x, d);
    }
    x
}

/// `zeros(shape)` on `device`.
pub fn zeros<B: Backend>(shape: &[usize], device: &B::Device) -> FloatPrim<B> {
    B::float_full(shape, el::<B>(0.0), device)
}

/// Expands a 1-D index along `dim` to the full shape `shape` (for index_select's backward).
pub fn expand_index<B: Backend>(idx: IntPrim<B>, dim: usize, shape: &[usize]) -> IntPrim<B> {
    let mut s = vec![1usize; shape.len()];
    s[dim] = shape[dim];
    let idx = B::int_reshape(idx, &s);
    B::int_expand(idx, shape)
}
