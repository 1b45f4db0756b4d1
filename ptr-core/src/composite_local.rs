//! Composite (primitive-only) gather attention and its backward: the default implementation of
//! `Backend::float_gather_attention[_backward]` that backends without a fused kernel (wgpu)
//! inherit, and the reference the conformance suite compares fused kernels against. This is MTR's
//! local attention (`reference/mtr.md` section 2.3) and its decoder's attention over the
//! dynamically collected map polylines: query `i` of sample `s` attends to the rows
//! `index[s, i, :]` of its own sample's keys and values (`-1` = no key).
//!
//! It materialises the gathered keys and values `[b, n, K, h, e]`; a fused kernel avoids that.
//! Dropout on the weights is a given multiplier `drop [b, n, K, h]` (the scaled keep mask), so the
//! fused kernels need not draw random numbers and the caller's RNG stream decides the mask.

use crate::backend::{Backend, FloatPrim, IntPrim};
use crate::element::FloatElement;
use crate::ops::{BinaryOp, CmpOp, IntBinaryOp, ScalarOp};

/// Shapes `(b, n, kk, m, h, e, ev)` of a gather attention, checked.
#[track_caller]
pub fn gather_attention_dims<B: Backend>(
    q: &FloatPrim<B>,
    k: &FloatPrim<B>,
    v: &FloatPrim<B>,
    index: &IntPrim<B>,
) -> (usize, usize, usize, usize, usize, usize, usize) {
    let (qs, ks, vs, is) = (
        B::float_shape(q),
        B::float_shape(k),
        B::float_shape(v),
        B::int_shape(index),
    );
    let ok = qs.len() == 4
        && ks.len() == 4
        && vs.len() == 4
        && is.len() == 3
        && qs[0] == ks[0]
        && qs[0] == vs[0]
        && qs[0] == is[0]
        && qs[1] == is[1]
        && qs[2] == ks[2]
        && qs[2] == vs[2]
        && qs[3] == ks[3]
        && ks[1] == vs[1];
    assert!(
        ok,
        "gather_attention: q {qs:?}, k {ks:?}, v {vs:?}, index {is:?} are incompatible \
         (want q [b, n, h, e], k [b, m, h, e], v [b, m, h, ev], index [b, n, K])"
    );
    (qs[0], qs[1], is[2], ks[1], qs[2], qs[3], vs[3])
}

/// The gathered keys `[b, n, K, h, e]`, values `[b, n, K, h, ev]`, the weights `[b, n, K, h, 1]`
/// and the flat row of every `(b, n, K)` entry (`-1` mapped to the sample's row 0, weight 0).
struct Gathered<B: Backend> {
    kg: FloatPrim<B>,
    vg: FloatPrim<B>,
    w: FloatPrim<B>,
    rows: IntPrim<B>,
}

fn gather<B: Backend>(
    q: &FloatPrim<B>,
    k: FloatPrim<B>,
    v: FloatPrim<B>,
    index: IntPrim<B>,
    scale: f64,
) -> Gathered<B> {
    let (b, n, kk, m, h, e, ev) = gather_attention_dims::<B>(q, &k, &v, &index);
    let device = B::float_device(q);
    let missing = B::int_cmp_scalar(index.clone(), 0, CmpOp::Lt);
    let safe = B::int_where(
        missing.clone(),
        B::int_from_vec(vec![0; b * n * kk], &[b, n, kk], &device),
        index,
    );
    let offsets = B::int_reshape(
        B::int_scalar(
            B::int_from_vec((0..b as i64).collect(), &[b], &device),
            m as i64,
            IntBinaryOp::Mul,
        ),
        &[b, 1, 1],
    );
    let rows = B::int_reshape(
        B::int_binary(safe, offsets, IntBinaryOp::Add),
        &[b * n * kk],
    );
    let kg = B::float_reshape(
        B::float_index_select(B::float_reshape(k, &[b * m, h * e]), 0, rows.clone()),
        &[b, n, kk, h, e],
    );
    let vg = B::float_reshape(
        B::float_index_select(B::float_reshape(v, &[b * m, h * ev]), 0, rows.clone()),
        &[b, n, kk, h, ev],
    );
    let q5 = B::float_reshape(q.clone(), &[b, n, 1, h, e]);
    let scores = B::float_scalar(
        B::float_sum_dim(B::float_binary(q5, kg.clone(), BinaryOp::Mul), 4),
        B::FloatElem::from_f64_lossy(scale),
        ScalarOp::Mul,
    );
    let w = B::float_masked_softmax(scores, B::bool_reshape(missing, &[b, n, kk, 1, 1]), 2);
    Gathered { kg, vg, w, rows }
}

/// The weights times `drop [b, n, K, h]` (reshaped to the weights' `[b, n, K, h, 1]`), if given.
fn dropped<B: Backend>(w: FloatPrim<B>, drop: Option<FloatPrim<B>>) -> FloatPrim<B> {
    match drop {
        None => w,
        Some(d) => {
            let shape = B::float_shape(&w);
            let want = &shape[..4];
            assert_eq!(
                B::float_shape(&d),
                want,
                "gather_attention: drop mask {:?} is not [b, n, K, h] = {want:?}",
                B::float_shape(&d)
            );
            B::float_binary(w, B::float_reshape(d, &shape), BinaryOp::Mul)
        }
    }
}

/// `(softmax_K(scale * q . k[index]) * drop) . v[index]`: `q [b, n, h, e]`, `k [b, m, h, e]`,
/// `v [b, m, h, ev]`, `index [b, n, K]` local to each sample (`-1` = none), optional weight
/// multiplier `drop [b, n, K, h]` -> `[b, n, h, ev]`; a query without any key gives zeros.
pub fn gather_attention<B: Backend>(
    q: FloatPrim<B>,
    k: FloatPrim<B>,
    v: FloatPrim<B>,
    index: IntPrim<B>,
    scale: f64,
    drop: Option<FloatPrim<B>>,
) -> FloatPrim<B> {
    let (b, n, _, _, h, _, ev) = gather_attention_dims::<B>(&q, &k, &v, &index);
    let g = gather::<B>(&q, k, v, index, scale);
    let w = dropped::<B>(g.w, drop);
    let out = B::float_sum_dim(B::float_binary(w, g.vg, BinaryOp::Mul), 2);
    B::float_reshape(out, &[b, n, h, ev])
}

/// Gradients `(dq, dk, dv)` of [`gather_attention`] for the upstream gradient `g [b, n, h, ev]`:
/// with weights `w` and multiplier `d` (1 without `drop`), `dw_j = d_j g . v_j`,
/// `ds = w (dw - sum_j w_j dw_j) * scale`, `dq = sum_j ds_j k_j`, and `ds_j q`, `w_j d_j g`
/// scatter-added into the rows `index_j` of dk, dv.
pub fn gather_attention_backward<B: Backend>(
    q: FloatPrim<B>,
    k: FloatPrim<B>,
    v: FloatPrim<B>,
    index: IntPrim<B>,
    scale: f64,
    drop: Option<FloatPrim<B>>,
    g: FloatPrim<B>,
) -> (FloatPrim<B>, FloatPrim<B>, FloatPrim<B>) {
    let (b, n, kk, m, h, e, ev) = gather_attention_dims::<B>(&q, &k, &v, &index);
    let device = B::float_device(&q);
    let gt = gather::<B>(&q, k, v, index, scale);
    let g5 = B::float_reshape(g, &[b, n, 1, h, ev]);
    let dw = B::float_sum_dim(B::float_binary(g5.clone(), gt.vg, BinaryOp::Mul), 4);
    let dw = dropped::<B>(dw, drop.clone());
    let wd = dropped::<B>(gt.w.clone(), drop);
    let ds = B::float_scalar(
        B::float_softmax_backward(gt.w.clone(), dw, 2),
        B::FloatElem::from_f64_lossy(scale),
        ScalarOp::Mul,
    );
    let dq = B::float_reshape(
        B::float_sum_dim(B::float_binary(ds.clone(), gt.kg, BinaryOp::Mul), 2),
        &[b, n, h, e],
    );
    let q5 = B::float_reshape(q, &[b, n, 1, h, e]);
    let dkg = B::float_reshape(B::float_binary(ds, q5, BinaryOp::Mul), &[b * n * kk, h * e]);
    let dvg = B::float_reshape(
        B::float_binary(wd, g5, BinaryOp::Mul),
        &[b * n * kk, h * ev],
    );
    let scatter = |src: FloatPrim<B>, width: usize| {
        let idx = B::int_expand(
            B::int_reshape(gt.rows.clone(), &[b * n * kk, 1]),
            &[b * n * kk, width],
        );
        let zeros = B::float_full(&[b * m, width], B::FloatElem::from_f64_lossy(0.0), &device);
        B::float_scatter_add(zeros, 0, idx, src)
    };
    let dk = B::float_reshape(scatter(dkg, h * e), &[b, m, h, e]);
    let dv = B::float_reshape(scatter(dvg, h * ev), &[b, m, h, ev]);
    (dq, dk, dv)
}
