//! Backward rules of the composites that `Autodiff` runs fused on the inner backend (DESIGN.md's
//! rule for fused ops: a fused op either has its own backward rule or is not used when its inputs
//! are tracked). Each forward calls the inner backend's (possibly fused) kernel once.

use super::graph::grad_enabled;
use super::ops_core::{add, el, mul, sc, sub, track, tracked, P};
use super::{AdTensor, Autodiff};
use crate::backend::{AttnMask, Backend};
use crate::composite;
use crate::ops::{BinaryOp, CmpOp, ScalarOp, UnaryOp};

/// Runs an elementwise fused op `f` with a rule `rule(x, y, g)`.
fn pointwise<B: Backend>(
    name: &'static str,
    x: AdTensor<B>,
    f: impl FnOnce(P<B>) -> P<B>,
    rule: impl FnOnce(P<B>, P<B>, P<B>) -> P<B> + Send + 'static,
) -> AdTensor<B> {
    let Some(parents) = track(&[&x]) else {
        return AdTensor::untracked(f(x.inner));
    };
    let xs = x.inner.clone();
    let y = f(x.inner);
    let ys = y.clone();
    tracked(name, parents, y, move |g, _| vec![Some(rule(xs, ys, g))])
}

pub(crate) fn tanh<B: Backend>(x: AdTensor<B>) -> AdTensor<B> {
    pointwise("tanh", x, B::float_tanh, |_, y, g| {
        // g (1 - y^2)
        let y2 = mul::<B>(y.clone(), y);
        mul::<B>(g, sc::<B>(y2, 1.0, ScalarOp::RSub))
    })
}

pub(crate) fn sigmoid<B: Backend>(x: AdTensor<B>) -> AdTensor<B> {
    pointwise("sigmoid", x, B::float_sigmoid, |_, y, g| {
        let d = mul::<B>(y.clone(), sc::<B>(y, 1.0, ScalarOp::RSub));
        mul::<B>(g, d)
    })
}

pub(crate) fn relu<B: Backend>(x: AdTensor<B>) -> AdTensor<B> {
    pointwise("relu", x, B::float_relu, |x, _, g| {
        B::float_mask_fill(
            g,
            B::float_cmp_scalar(x, el::<B>(0.0), CmpOp::Le),
            el::<B>(0.0),
        )
    })
}

pub(crate) fn gelu<B: Backend>(x: AdTensor<B>) -> AdTensor<B> {
    pointwise("gelu", x, B::float_gelu, |x, _, g| {
        // d/dx x Phi(x) = Phi(x) + x phi(x).
        let cdf = sc::<B>(
            sc::<B>(
                B::float_unary(
                    sc::<B>(x.clone(), std::f64::consts::FRAC_1_SQRT_2, ScalarOp::Mul),
                    UnaryOp::Erf,
                ),
                1.0,
                ScalarOp::Add,
            ),
            0.5,
            ScalarOp::Mul,
        );
        let x2 = mul::<B>(x.clone(), x.clone());
        let pdf = sc::<B>(
            B::float_unary(sc::<B>(x2, -0.5, ScalarOp::Mul), UnaryOp::Exp),
            1.0 / (2.0 * std::f64::consts::PI).sqrt(),
            ScalarOp::Mul,
        );
        mul::<B>(g, add::<B>(cdf, mul::<B>(x, pdf)))
    })
}

pub(crate) fn elu<B: Backend>(x: AdTensor<B>, alpha: B::FloatElem) -> AdTensor<B> {
    pointwise(
        "elu",
        x,
        move |x| B::float_elu(x, alpha),
        move |x, y, g| {
            // x > 0: g; else g (y + alpha).
            let pos = B::float_cmp_scalar(x, el::<B>(0.0), CmpOp::Gt);
            let neg_d = B::float_scalar(y, alpha, ScalarOp::Add);
            let d = B::float_where(
                pos,
                B::float_full(&B::float_shape(&g), el::<B>(1.0), &B::float_device(&g)),
                neg_d,
            );
            mul::<B>(g, d)
        },
    )
}

pub(crate) fn softplus<B: Backend>(x: AdTensor<B>) -> AdTensor<B> {
    pointwise("softplus", x, B::float_softplus, |x, _, g| {
        mul::<B>(g, B::float_sigmoid(x))
    })
}

pub(crate) fn softmax<B: Backend>(x: AdTensor<B>, dim: usize) -> AdTensor<B> {
    let Some(parents) = track(&[&x]) else {
        return AdTensor::untracked(B::float_softmax(x.inner, dim));
    };
    let y = B::float_softmax(x.inner, dim);
    let ys = y.clone();
    tracked("softmax", parents, y, move |g, _| {
        vec![Some(B::float_softmax_backward(ys, g, dim))]
    })
}

pub(crate) fn masked_softmax<B: Backend>(
    x: AdTensor<B>,
    mask: B::BoolPrim,
    dim: usize,
) -> AdTensor<B> {
    let Some(parents) = track(&[&x]) else {
        return AdTensor::untracked(B::float_masked_softmax(x.inner, mask, dim));
    };
    let y = B::float_masked_softmax(x.inner, mask, dim);
    let ys = y.clone();
    // Excluded entries have y = 0, so the softmax rule gives them zero gradient.
    tracked("masked_softmax", parents, y, move |g, _| {
        vec![Some(B::float_softmax_backward(ys, g, dim))]
    })
}

pub(crate) fn log_softmax<B: Backend>(x: AdTensor<B>, dim: usize) -> AdTensor<B> {
    let Some(parents) = track(&[&x]) else {
        return AdTensor::untracked(B::float_log_softmax(x.inner, dim));
    };
    let y = B::float_log_softmax(x.inner, dim);
    let ys = y.clone();
    tracked("log_softmax", parents, y, move |g, _| {
        // g - softmax * sum(g)
        let s = B::float_sum_dim(g.clone(), dim);
        let p = B::float_unary(ys, UnaryOp::Exp);
        vec![Some(sub::<B>(g, B::float_binary(p, s, BinaryOp::Mul)))]
    })
}

pub(crate) fn layer_norm<B: Backend>(
    x: AdTensor<B>,
    gamma: Option<AdTensor<B>>,
    beta: Option<AdTensor<B>>,
    eps: f64,
) -> AdTensor<B> {
    let none = AdTensor::<B>::untracked(x.inner.clone());
    let parents = track(&[
        &x,
        gamma.as_ref().unwrap_or(&none),
        beta.as_ref().unwrap_or(&none),
    ]);
    let parents = parents.map(|mut p| {
        // The placeholders carry x's node: drop it where the parameter is absent.
        if gamma.is_none() {
            p[1] = None;
        }
        if beta.is_none() {
            p[2] = None;
        }
        p
    });
    let gi = gamma.map(|g| g.inner);
    let bi = beta.map(|b| b.inner);
    let Some(parents) = parents.filter(|p| p.iter().any(|n| n.is_some())) else {
        return AdTensor::untracked(B::float_layer_norm(x.inner, gi, bi, eps));
    };
    let xs = x.inner.clone();
    let gs = gi.clone();
    let has_beta = bi.is_some();
    let y = B::float_layer_norm(x.inner, gi, bi, eps);
    tracked("layer_norm", parents, y, move |g, needs| {
        let (dx, dgamma, dbeta) = B::float_layer_norm_backward(xs, gs, g.clone(), eps);
        // Without gamma, dbeta is the plain row sum of g.
        let dbeta = match (dbeta, has_beta && needs[2]) {
            (Some(d), true) => Some(d),
            (None, true) => {
                let shape = B::float_shape(&g);
                let d = shape[shape.len() - 1];
                let rows = g_rows(&shape);
                Some(B::float_reshape(
                    B::float_sum_dim(B::float_reshape(g, &[rows, d]), 0),
                    &[d],
                ))
            }
            _ => None,
        };
        vec![needs[0].then_some(dx), dgamma.filter(|_| needs[1]), dbeta]
    })
}

fn g_rows(shape: &[usize]) -> usize {
    shape[..shape.len() - 1].iter().product()
}

/// Scaled dot-product attention: forward and backward on the inner backend's (possibly fused)
/// kernels. A tracked additive mask needs its own gradient, so that case differentiates through
/// the composite's primitives instead.
pub(crate) fn attention<B: Backend>(
    q: AdTensor<B>,
    k: AdTensor<B>,
    v: AdTensor<B>,
    mask: AttnMask<Autodiff<B>>,
    scale: f64,
) -> AdTensor<B> {
    if grad_enabled()
        && matches!(&mask, AttnMask::Additive(a) | AttnMask::Both(_, a) if a.node.is_some())
    {
        return composite::attention::<Autodiff<B>>(q, k, v, mask, scale);
    }
    let m: AttnMask<B> = match mask {
        AttnMask::None => AttnMask::None,
        AttnMask::KeyPadding(kp) => AttnMask::KeyPadding(kp),
        AttnMask::Additive(a) => AttnMask::Additive(a.inner),
        AttnMask::Both(kp, a) => AttnMask::Both(kp, a.inner),
    };
    let Some(parents) = track(&[&q, &k, &v]) else {
        return AdTensor::untracked(B::float_attention(q.inner, k.inner, v.inner, m, scale));
    };
    let (qs, ks, vs, ms) = (q.inner.clone(), k.inner.clone(), v.inner.clone(), m.clone());
    let y = B::float_attention(q.inner, k.inner, v.inner, m, scale);
    tracked("attention", parents, y, move |g, needs| {
        let (dq, dk, dv) = B::float_attention_backward(qs, ks, vs, ms, scale, g);
        vec![
            needs[0].then_some(dq),
            needs[1].then_some(dk),
            needs[2].then_some(dv),
        ]
    })
}
