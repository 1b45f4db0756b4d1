//! `impl Backend for CpuBackend<E>`: thin generic glue from the trait to the kernels; the heavy
//! loops live in the kernel modules. Fused overrides: tanh, sigmoid, relu, gelu, elu, softplus,
//! softmax (+ backward), log_softmax, masked softmax, layer norm (+ backward), scaled dot-product
//! attention (+ backward, `attention.rs`), strided matmul_t, top-k by partial selection, gather
//! attention (+ backward, `local_attention.rs`).

use crate::attention::Attn;
use crate::element::CpuFloat;
use crate::elementwise::{map, map_same, where3, zip, zip_same};
use crate::strided::broadcast_strides;
use crate::tensor::CpuTensor;
use crate::{fused, index, layout, local_attention, matmul, optim, reduce, sort};
use ptr_core::backend::{AttnMask, Backend};
use ptr_core::ops::{BinaryOp, BoolBinaryOp, CmpOp, IntBinaryOp, ScalarOp, UnaryOp};
use ptr_core::shape::broadcast_shapes;
use std::marker::PhantomData;
use std::ops::Range;

/// The CPU device (one per process; threads come from the rayon pool).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CpuDevice;

/// The CPU backend over float element `E` (f32 by default, f64 for gradcheck).
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuBackend<E: CpuFloat = f32> {
    _e: PhantomData<E>,
}

#[track_caller]
fn bshape(op: &str, a: &[usize], b: &[usize]) -> Vec<usize> {
    broadcast_shapes(a, b)
        .unwrap_or_else(|| panic!("{op}: shapes {a:?} and {b:?} cannot be broadcast"))
}

#[inline]
fn unary_fn<E: CpuFloat>(op: UnaryOp) -> fn(E) -> E {
    match op {
        UnaryOp::Neg => |x: E| -x,
        UnaryOp::Exp => |x: E| x.exp(),
        UnaryOp::Log => |x: E| x.ln(),
        UnaryOp::Log1p => |x: E| x.ln_1p(),
        UnaryOp::Sqrt => |x: E| x.sqrt(),
        UnaryOp::Sin => |x: E| x.sin(),
        UnaryOp::Cos => |x: E| x.cos(),
        UnaryOp::Abs => |x: E| x.abs(),
        UnaryOp::Erf => |x: E| x.erf(),
        UnaryOp::Recip => |x: E| x.recip(),
        UnaryOp::Sign => |x: E| {
            if x > E::zero() {
                E::one()
            } else if x < E::zero() {
                -E::one()
            } else {
                E::zero()
            }
        },
        UnaryOp::Floor => |x: E| x.floor(),
        UnaryOp::Ceil => |x: E| x.ceil(),
        UnaryOp::Round => |x: E| x.round(),
    }
}

#[inline]
fn binary_fn<E: CpuFloat>(op: BinaryOp) -> fn(E, E) -> E {
    match op {
        BinaryOp::Add => |a: E, b: E| a + b,
        BinaryOp::Sub => |a: E, b: E| a - b,
        BinaryOp::Mul => |a: E, b: E| a * b,
        BinaryOp::Div => |a: E, b: E| a / b,
        BinaryOp::Pow => |a: E, b: E| a.powf(b),
        BinaryOp::Atan2 => |a: E, b: E| a.atan2(b),
        BinaryOp::Max => |a: E, b: E| if a >= b || a.is_nan() { a } else { b },
        BinaryOp::Min => |a: E, b: E| if a <= b || a.is_nan() { a } else { b },
    }
}

fn gamma_slice<E: CpuFloat>(g: &Option<CpuTensor<E>>) -> Option<&[E]> {
    g.as_ref().map(|t| t.data())
}

/// The mask parts of an attention call: key padding `[b, nk]` and the additive mask broadcast to
/// the scores' shape (its data and strides).
type AttnMaskParts<E> = (Option<CpuTensor<bool>>, Option<(CpuTensor<E>, [usize; 4])>);

fn attn_mask_parts<E: CpuFloat>(
    mask: AttnMask<CpuBackend<E>>,
    scores: [usize; 4],
) -> AttnMaskParts<E> {
    let add = |a: CpuTensor<E>| {
        let st = broadcast_strides(&a.shape, &scores);
        (a, [st[0], st[1], st[2], st[3]])
    };
    match mask {
        AttnMask::None => (None, None),
        AttnMask::KeyPadding(kp) => (Some(kp), None),
        AttnMask::Additive(a) => (None, Some(add(a))),
        AttnMask::Both(kp, a) => (Some(kp), Some(add(a))),
    }
}

/// Runs `f` on the fused attention kernel's arguments, or returns `None` for the degenerate shapes
/// (empty head dims) that the composite handles.
fn with_attn<E: CpuFloat, R>(
    q: &CpuTensor<E>,
    k: &CpuTensor<E>,
    v: &CpuTensor<E>,
    mask: AttnMask<CpuBackend<E>>,
    scale: f64,
    f: impl FnOnce(&Attn<'_, E>) -> R,
) -> R {
    let (b, h, nq, d) = (q.shape[0], q.shape[1], q.shape[2], q.shape[3]);
    let (nk, dv) = (k.shape[2], v.shape[3]);
    let (kp, add) = attn_mask_parts(mask, [b, h, nq, nk]);
    let args = Attn {
        q: q.data(),
        k: k.data(),
        v: v.data(),
        b,
        h,
        nq,
        nk,
        d,
        dv,
        key_padding: kp.as_ref().map(|t| t.data()),
        additive: add.as_ref().map(|(t, st)| (t.data(), *st)),
        scale: E::from_f64_lossy(scale),
    };
    f(&args)
}

impl<E: CpuFloat> Backend for CpuBackend<E> {
    type Device = CpuDevice;
    type FloatElem = E;
    type FloatPrim = CpuTensor<E>;
    type IntPrim = CpuTensor<i64>;
    type BoolPrim = CpuTensor<bool>;

    fn name() -> String {
        format!("cpu-{}", E::NAME)
    }

    fn float_from_vec(data: Vec<E>, shape: &[usize], _: &CpuDevice) -> CpuTensor<E> {
        CpuTensor::new(data, shape.to_vec())
    }
    fn float_to_vec(x: &CpuTensor<E>) -> Vec<E> {
        x.data().to_vec()
    }
    fn float_shape(x: &CpuTensor<E>) -> Vec<usize> {
        x.shape.clone()
    }
    fn float_device(_: &CpuTensor<E>) -> CpuDevice {
        CpuDevice
    }
    fn float_full(shape: &[usize], value: E, _: &CpuDevice) -> CpuTensor<E> {
        CpuTensor::new(
            crate::alloc::filled(shape.iter().product(), value),
            shape.to_vec(),
        )
    }

    fn float_unary(x: CpuTensor<E>, op: UnaryOp) -> CpuTensor<E> {
        // The common ops get their own closure so the loop inlines and vectorises; the rest go
        // through a function pointer.
        match op {
            UnaryOp::Neg => map_same(x, |v: E| -v),
            UnaryOp::Abs => map_same(x, |v: E| v.abs()),
            UnaryOp::Sqrt => map_same(x, |v: E| v.sqrt()),
            UnaryOp::Recip => map_same(x, |v: E| v.recip()),
            _ => map_same(x, unary_fn::<E>(op)),
        }
    }
    fn float_binary(a: CpuTensor<E>, b: CpuTensor<E>, op: BinaryOp) -> CpuTensor<E> {
        let s = bshape(op.name(), &a.shape, &b.shape);
        match op {
            BinaryOp::Add => zip_same(a, b, &s, |x: E, y: E| x + y),
            BinaryOp::Sub => zip_same(a, b, &s, |x: E, y: E| x - y),
            BinaryOp::Mul => zip_same(a, b, &s, |x: E, y: E| x * y),
            BinaryOp::Div => zip_same(a, b, &s, |x: E, y: E| x / y),
            _ => zip_same(a, b, &s, binary_fn::<E>(op)),
        }
    }
    fn float_scalar(x: CpuTensor<E>, s: E, op: ScalarOp) -> CpuTensor<E> {
        match op {
            ScalarOp::Add => map_same(x, move |v| v + s),
            ScalarOp::Sub => map_same(x, move |v| v - s),
            ScalarOp::RSub => map_same(x, move |v| s - v),
            ScalarOp::Mul => map_same(x, move |v| v * s),
            ScalarOp::Div => map_same(x, move |v| v / s),
            ScalarOp::RDiv => map_same(x, move |v| s / v),
            ScalarOp::Pow => {
                if s == E::from_f64_lossy(2.0) {
                    map_same(x, |v| v * v)
                } else {
                    map_same(x, move |v| v.powf(s))
                }
            }
        }
    }
    fn float_clamp(x: CpuTensor<E>, lo: E, hi: E) -> CpuTensor<E> {
        map_same(x, move |v| {
            if v < lo {
                lo
            } else if v > hi {
                hi
            } else {
                v
            }
        })
    }
    fn float_cmp(a: CpuTensor<E>, b: CpuTensor<E>, op: CmpOp) -> CpuTensor<bool> {
        let s = bshape("cmp", &a.shape, &b.shape);
        zip(&a, &b, &s, move |x, y| op.apply(x, y))
    }
    fn float_cmp_scalar(a: CpuTensor<E>, s: E, op: CmpOp) -> CpuTensor<bool> {
        CpuTensor::new(map(a.data(), move |x| op.apply(x, s)), a.shape.clone())
    }
    fn float_where(cond: CpuTensor<bool>, a: CpuTensor<E>, b: CpuTensor<E>) -> CpuTensor<E> {
        let s = bshape("where", &bshape("where", &a.shape, &b.shape), &cond.shape);
        where3(&cond, &a, &b, &s)
    }
    fn float_mask_fill(x: CpuTensor<E>, mask: CpuTensor<bool>, value: E) -> CpuTensor<E> {
        let s = x.shape.clone();
        let mut x = x;
        if mask.shape == s {
            if let Some(buf) = x.try_mut() {
                crate::elementwise::mask_fill_in_place(buf, mask.data(), value);
                return x;
            }
        }
        zip(&x, &mask, &s, move |v, m| if m { value } else { v })
    }

    fn float_matmul(a: CpuTensor<E>, b: CpuTensor<E>) -> CpuTensor<E> {
        matmul::matmul(&a, &b, false, false)
    }
    fn float_matmul_t(a: CpuTensor<E>, b: CpuTensor<E>, ta: bool, tb: bool) -> CpuTensor<E> {
        matmul::matmul(&a, &b, ta, tb)
    }

    fn float_reshape(x: CpuTensor<E>, shape: &[usize]) -> CpuTensor<E> {
        layout::reshape(x, shape)
    }
    fn float_permute(x: CpuTensor<E>, perm: &[usize]) -> CpuTensor<E> {
        layout::permute(x, perm)
    }
    fn float_slice(x: CpuTensor<E>, ranges: &[Range<usize>]) -> CpuTensor<E> {
        layout::slice(x, ranges)
    }
    fn float_slice_assign(
        x: CpuTensor<E>,
        ranges: &[Range<usize>],
        values: CpuTensor<E>,
    ) -> CpuTensor<E> {
        layout::slice_assign(x, ranges, &values)
    }
    fn float_cat(xs: Vec<CpuTensor<E>>, dim: usize) -> CpuTensor<E> {
        layout::cat(xs, dim)
    }
    fn float_expand(x: CpuTensor<E>, shape: &[usize]) -> CpuTensor<E> {
        layout::expand(x, shape)
    }

    fn float_sum_dim(x: CpuTensor<E>, dim: usize) -> CpuTensor<E> {
        reduce::sum_dim(&x, dim)
    }
    fn float_max_dim(x: CpuTensor<E>, dim: usize) -> (CpuTensor<E>, CpuTensor<i64>) {
        reduce::max_dim(&x, dim)
    }
    fn float_cumsum(x: CpuTensor<E>, dim: usize) -> CpuTensor<E> {
        reduce::cumsum(x, dim)
    }

    fn float_gather(x: CpuTensor<E>, dim: usize, idx: CpuTensor<i64>) -> CpuTensor<E> {
        index::gather(&x, dim, &idx)
    }
    fn float_scatter_add(
        x: CpuTensor<E>,
        dim: usize,
        idx: CpuTensor<i64>,
        src: CpuTensor<E>,
    ) -> CpuTensor<E> {
        index::scatter_add(x, dim, &idx, &src)
    }
    fn float_index_select(x: CpuTensor<E>, dim: usize, idx: CpuTensor<i64>) -> CpuTensor<E> {
        index::index_select(&x, dim, &idx)
    }
    fn float_sort(x: CpuTensor<E>, dim: usize, descending: bool) -> (CpuTensor<E>, CpuTensor<i64>) {
        let n = x.shape[dim];
        sort::sort_k(&x, dim, n, descending)
    }
    fn float_topk(
        x: CpuTensor<E>,
        k: usize,
        dim: usize,
        largest: bool,
    ) -> (CpuTensor<E>, CpuTensor<i64>) {
        sort::sort_k(&x, dim, k, largest)
    }

    fn float_to_int(x: CpuTensor<E>) -> CpuTensor<i64> {
        CpuTensor::new(
            map(x.data(), |v: E| v.to_i64().unwrap_or(0)),
            x.shape.clone(),
        )
    }

    // ------------------------------------------------------------------ fused composites
    fn float_tanh(x: CpuTensor<E>) -> CpuTensor<E> {
        map_same(x, |v: E| v.tanh())
    }
    fn float_sigmoid(x: CpuTensor<E>) -> CpuTensor<E> {
        map_same(x, |v: E| E::one() / (E::one() + (-v).exp()))
    }
    fn float_relu(x: CpuTensor<E>) -> CpuTensor<E> {
        map_same(x, |v: E| if v > E::zero() { v } else { E::zero() })
    }
    fn float_gelu(x: CpuTensor<E>) -> CpuTensor<E> {
        let c = E::from_f64_lossy(std::f64::consts::FRAC_1_SQRT_2);
        let h = E::from_f64_lossy(0.5);
        map_same(x, move |v: E| v * h * (E::one() + (v * c).erf()))
    }
    fn float_elu(x: CpuTensor<E>, alpha: E) -> CpuTensor<E> {
        map_same(
            x,
            move |v: E| if v > E::zero() { v } else { alpha * v.exp_m1() },
        )
    }
    fn float_softplus(x: CpuTensor<E>) -> CpuTensor<E> {
        map_same(x, |v: E| v.max(E::zero()) + (-v.abs()).exp().ln_1p())
    }
    fn float_softmax(x: CpuTensor<E>, dim: usize) -> CpuTensor<E> {
        fused::softmax(&x, dim)
    }
    fn float_softmax_backward(y: CpuTensor<E>, g: CpuTensor<E>, dim: usize) -> CpuTensor<E> {
        fused::softmax_backward(&y, &g, dim)
    }
    fn float_log_softmax(x: CpuTensor<E>, dim: usize) -> CpuTensor<E> {
        fused::log_softmax(&x, dim)
    }
    fn float_masked_softmax(x: CpuTensor<E>, mask: CpuTensor<bool>, dim: usize) -> CpuTensor<E> {
        let m = layout::expand(mask, &x.shape);
        let mf = map(m.data(), |b| if b { E::one() } else { E::zero() });
        fused::masked_softmax(&x, &mf, dim)
    }
    fn float_sum_squares(x: CpuTensor<E>) -> CpuTensor<E> {
        optim::sum_squares(&x)
    }
    fn float_adamw_update(
        p: CpuTensor<E>,
        g: CpuTensor<E>,
        m: CpuTensor<E>,
        v: CpuTensor<E>,
        h: &ptr_core::optim::AdamWHyper,
    ) -> (CpuTensor<E>, CpuTensor<E>, CpuTensor<E>) {
        optim::adamw_update(p, &g, m, v, h)
    }
    fn float_gather_attention(
        q: CpuTensor<E>,
        k: CpuTensor<E>,
        v: CpuTensor<E>,
        index: CpuTensor<i64>,
        scale: f64,
        drop: Option<CpuTensor<E>>,
    ) -> CpuTensor<E> {
        local_attention::gather_attention(&q, &k, &v, &index, scale, drop.as_ref())
    }
    fn float_gather_attention_backward(
        q: CpuTensor<E>,
        k: CpuTensor<E>,
        v: CpuTensor<E>,
        index: CpuTensor<i64>,
        scale: f64,
        drop: Option<CpuTensor<E>>,
        g: CpuTensor<E>,
    ) -> (CpuTensor<E>, CpuTensor<E>, CpuTensor<E>) {
        local_attention::gather_attention_backward(&q, &k, &v, &index, scale, drop.as_ref(), &g)
    }
    fn float_attention(
        q: CpuTensor<E>,
        k: CpuTensor<E>,
        v: CpuTensor<E>,
        mask: AttnMask<Self>,
        scale: f64,
    ) -> CpuTensor<E> {
        if q.shape[3] == 0 || v.shape[3] == 0 {
            return ptr_core::composite::attention::<Self>(q, k, v, mask, scale);
        }
        let shape = vec![q.shape[0], q.shape[1], q.shape[2], v.shape[3]];
        let out = with_attn(&q, &k, &v, mask, scale, |a| a.forward());
        CpuTensor::new(out, shape)
    }
    fn float_attention_backward(
        q: CpuTensor<E>,
        k: CpuTensor<E>,
        v: CpuTensor<E>,
        mask: AttnMask<Self>,
        scale: f64,
        g: CpuTensor<E>,
    ) -> (CpuTensor<E>, CpuTensor<E>, CpuTensor<E>) {
        if q.shape[3] == 0 || v.shape[3] == 0 {
            return ptr_core::composite::attention_backward::<Self>(q, k, v, mask, scale, g);
        }
        let (dq, dk, dv) = with_attn(&q, &k, &v, mask, scale, |a| a.backward(g.data()));
        (
            CpuTensor::new(dq, q.shape.clone()),
            CpuTensor::new(dk, k.shape.clone()),
            CpuTensor::new(dv, v.shape.clone()),
        )
    }
    fn float_layer_norm(
        x: CpuTensor<E>,
        gamma: Option<CpuTensor<E>>,
        beta: Option<CpuTensor<E>>,
        eps: f64,
    ) -> CpuTensor<E> {
        fused::layer_norm(&x, gamma_slice(&gamma), gamma_slice(&beta), eps)
    }
    fn float_layer_norm_backward(
        x: CpuTensor<E>,
        gamma: Option<CpuTensor<E>>,
        g: CpuTensor<E>,
        eps: f64,
    ) -> (CpuTensor<E>, Option<CpuTensor<E>>, Option<CpuTensor<E>>) {
        let (dx, dg, db) = fused::layer_norm_backward(&x, gamma_slice(&gamma), &g, eps);
        let d = *x.shape.last().unwrap_or(&0);
        (
            dx,
            dg.map(|v| CpuTensor::new(v, vec![d])),
            db.map(|v| CpuTensor::new(v, vec![d])),
        )
    }

    // ------------------------------------------------------------------ int
    fn int_from_vec(data: Vec<i64>, shape: &[usize], _: &CpuDevice) -> CpuTensor<i64> {
        CpuTensor::new(data, shape.to_vec())
    }
    fn int_to_vec(x: &CpuTensor<i64>) -> Vec<i64> {
        x.data().to_vec()
    }
    fn int_shape(x: &CpuTensor<i64>) -> Vec<usize> {
        x.shape.clone()
    }
    fn int_device(_: &CpuTensor<i64>) -> CpuDevice {
        CpuDevice
    }
    fn int_reshape(x: CpuTensor<i64>, shape: &[usize]) -> CpuTensor<i64> {
        layout::reshape(x, shape)
    }
    fn int_permute(x: CpuTensor<i64>, perm: &[usize]) -> CpuTensor<i64> {
        layout::permute(x, perm)
    }
    fn int_slice(x: CpuTensor<i64>, ranges: &[Range<usize>]) -> CpuTensor<i64> {
        layout::slice(x, ranges)
    }
    fn int_cat(xs: Vec<CpuTensor<i64>>, dim: usize) -> CpuTensor<i64> {
        layout::cat(xs, dim)
    }
    fn int_expand(x: CpuTensor<i64>, shape: &[usize]) -> CpuTensor<i64> {
        layout::expand(x, shape)
    }
    fn int_binary(a: CpuTensor<i64>, b: CpuTensor<i64>, op: IntBinaryOp) -> CpuTensor<i64> {
        let s = bshape("int binary", &a.shape, &b.shape);
        zip_same(a, b, &s, move |x, y| op.apply(x, y))
    }
    fn int_scalar(a: CpuTensor<i64>, s: i64, op: IntBinaryOp) -> CpuTensor<i64> {
        map_same(a, move |x| op.apply(x, s))
    }
    fn int_cmp(a: CpuTensor<i64>, b: CpuTensor<i64>, op: CmpOp) -> CpuTensor<bool> {
        let s = bshape("int cmp", &a.shape, &b.shape);
        zip(&a, &b, &s, move |x, y| op.apply(x, y))
    }
    fn int_cmp_scalar(a: CpuTensor<i64>, s: i64, op: CmpOp) -> CpuTensor<bool> {
        CpuTensor::new(map(a.data(), move |x| op.apply(x, s)), a.shape.clone())
    }
    fn int_where(cond: CpuTensor<bool>, a: CpuTensor<i64>, b: CpuTensor<i64>) -> CpuTensor<i64> {
        let s = bshape("where", &bshape("where", &a.shape, &b.shape), &cond.shape);
        where3(&cond, &a, &b, &s)
    }
    fn int_sum_dim(x: CpuTensor<i64>, dim: usize) -> CpuTensor<i64> {
        reduce::sum_dim(&x, dim)
    }
    fn int_cumsum(x: CpuTensor<i64>, dim: usize) -> CpuTensor<i64> {
        reduce::cumsum(x, dim)
    }
    fn int_gather(x: CpuTensor<i64>, dim: usize, idx: CpuTensor<i64>) -> CpuTensor<i64> {
        index::gather(&x, dim, &idx)
    }
    fn int_index_select(x: CpuTensor<i64>, dim: usize, idx: CpuTensor<i64>) -> CpuTensor<i64> {
        index::index_select(&x, dim, &idx)
    }
    fn int_to_float(x: CpuTensor<i64>) -> CpuTensor<E> {
        CpuTensor::new(
            map(x.data(), |v: i64| E::from_f64_lossy(v as f64)),
            x.shape.clone(),
        )
    }

    // ------------------------------------------------------------------ bool
    fn bool_from_vec(data: Vec<bool>, shape: &[usize], _: &CpuDevice) -> CpuTensor<bool> {
        CpuTensor::new(data, shape.to_vec())
    }
    fn bool_to_vec(x: &CpuTensor<bool>) -> Vec<bool> {
        x.data().to_vec()
    }
    fn bool_shape(x: &CpuTensor<bool>) -> Vec<usize> {
        x.shape.clone()
    }
    fn bool_device(_: &CpuTensor<bool>) -> CpuDevice {
        CpuDevice
    }
    fn bool_reshape(x: CpuTensor<bool>, shape: &[usize]) -> CpuTensor<bool> {
        layout::reshape(x, shape)
    }
    fn bool_permute(x: CpuTensor<bool>, perm: &[usize]) -> CpuTensor<bool> {
        layout::permute(x, perm)
    }
    fn bool_slice(x: CpuTensor<bool>, ranges: &[Range<usize>]) -> CpuTensor<bool> {
        layout::slice(x, ranges)
    }
    fn bool_cat(xs: Vec<CpuTensor<bool>>, dim: usize) -> CpuTensor<bool> {
        layout::cat(xs, dim)
    }
    fn bool_expand(x: CpuTensor<bool>, shape: &[usize]) -> CpuTensor<bool> {
        layout::expand(x, shape)
    }
    fn bool_not(x: CpuTensor<bool>) -> CpuTensor<bool> {
        map_same(x, |b| !b)
    }
    fn bool_binary(a: CpuTensor<bool>, b: CpuTensor<bool>, op: BoolBinaryOp) -> CpuTensor<bool> {
        let s = bshape("bool binary", &a.shape, &b.shape);
        zip_same(a, b, &s, move |x, y| op.apply(x, y))
    }
    fn bool_to_int(x: CpuTensor<bool>) -> CpuTensor<i64> {
        CpuTensor::new(map(x.data(), |b| b as i64), x.shape.clone())
    }
    fn bool_to_float(x: CpuTensor<bool>) -> CpuTensor<E> {
        CpuTensor::new(
            map(x.data(), |b| if b { E::one() } else { E::zero() }),
            x.shape.clone(),
        )
    }
}
