//! `impl Backend for WgpuBackend`: every primitive mapped to a kernel family (elementwise, layout,
//! reduce, index, matmul), and the fused overrides (softmax family, layer norm and their
//! backwards, single-kernel activations, strided `matmul_t`). Attention stays the core composite,
//! which on this backend is two strided GEMMs around one fused (masked) softmax kernel.

use crate::exprs;
use crate::kernels::{elementwise as ew, fused, index, layout, matmul, reduce};
use crate::tensor::{broadcast_shape, DType, GpuTensor};
use crate::WgpuDevice;
use ptr_core::backend::Backend;
use ptr_core::ops::{BinaryOp, BoolBinaryOp, CmpOp, IntBinaryOp, ScalarOp, UnaryOp};
use std::ops::Range;

/// The wgpu backend (f32 floats, i32 ints on the device; see the crate docs).
#[derive(Clone, Copy, Debug, Default)]
pub struct WgpuBackend;

fn unary_map(x: &GpuTensor, dtype: DType, expr: &str) -> GpuTensor {
    ew::map("unary", &[x], &x.shape.clone(), dtype, expr, [0, 0])
}

#[track_caller]
fn binary_map(op: &str, a: &GpuTensor, b: &GpuTensor, dtype: DType, expr: &str) -> GpuTensor {
    let shape = broadcast_shape(&[&a.shape, &b.shape], op);
    ew::map(op, &[a, b], &shape, dtype, expr, [0, 0])
}

fn scalar_map(x: &GpuTensor, dtype: DType, expr: &str, s0: u32, s1: u32) -> GpuTensor {
    ew::map("scalar", &[x], &x.shape.clone(), dtype, expr, [s0, s1])
}

#[track_caller]
fn select_map(cond: &GpuTensor, a: &GpuTensor, b: &GpuTensor) -> GpuTensor {
    let shape = broadcast_shape(&[&cond.shape, &a.shape, &b.shape], "where");
    ew::map(
        "where",
        &[cond, a, b],
        &shape,
        a.dtype,
        "select(c, b, a != 0u)",
        [0, 0],
    )
}

/// The device's i32 form of a host int; ints outside i32 are a documented limit of this backend.
#[track_caller]
fn to_i32(v: i64) -> i32 {
    i32::try_from(v).unwrap_or_else(|_| {
        panic!("ptr-backend-wgpu: int {v} outside the i32 range the GPU stores ints in")
    })
}

impl Backend for WgpuBackend {
    type Device = WgpuDevice;
    type FloatElem = f32;
    type FloatPrim = GpuTensor;
    type IntPrim = GpuTensor;
    type BoolPrim = GpuTensor;

    fn name() -> String {
        "wgpu-f32".to_string()
    }

    fn sync(_device: &WgpuDevice) {
        crate::context::ctx().wait();
    }

    // ---------------------------------------------------------------- float: creation and IO
    fn float_from_vec(data: Vec<f32>, shape: &[usize], _d: &WgpuDevice) -> GpuTensor {
        let words: Vec<u32> = data.iter().map(|v| v.to_bits()).collect();
        GpuTensor::from_words(&words, shape, DType::F32)
    }
    fn float_to_vec(x: &GpuTensor) -> Vec<f32> {
        x.words().into_iter().map(f32::from_bits).collect()
    }
    fn float_shape(x: &GpuTensor) -> Vec<usize> {
        x.shape.clone()
    }
    fn float_device(_x: &GpuTensor) -> WgpuDevice {
        WgpuDevice
    }
    fn float_full(shape: &[usize], value: f32, _d: &WgpuDevice) -> GpuTensor {
        ew::fill(shape, value.to_bits(), DType::F32)
    }

    // ---------------------------------------------------------------- float: elementwise
    fn float_unary(x: GpuTensor, op: UnaryOp) -> GpuTensor {
        unary_map(&x, DType::F32, exprs::unary(op))
    }
    fn float_binary(a: GpuTensor, b: GpuTensor, op: BinaryOp) -> GpuTensor {
        binary_map(op.name(), &a, &b, DType::F32, exprs::binary(op))
    }
    fn float_scalar(x: GpuTensor, s: f32, op: ScalarOp) -> GpuTensor {
        scalar_map(&x, DType::F32, exprs::scalar(op), s.to_bits(), 0)
    }
    fn float_clamp(x: GpuTensor, lo: f32, hi: f32) -> GpuTensor {
        let e = "fu(min(max(f(a), f(s0)), f(s1)))";
        scalar_map(&x, DType::F32, e, lo.to_bits(), hi.to_bits())
    }
    fn float_cmp(a: GpuTensor, b: GpuTensor, op: CmpOp) -> GpuTensor {
        binary_map("cmp", &a, &b, DType::Bool, &exprs::cmp(op, "f", "b"))
    }
    fn float_cmp_scalar(a: GpuTensor, s: f32, op: CmpOp) -> GpuTensor {
        scalar_map(&a, DType::Bool, &exprs::cmp(op, "f", "s0"), s.to_bits(), 0)
    }
    fn float_where(cond: GpuTensor, a: GpuTensor, b: GpuTensor) -> GpuTensor {
        select_map(&cond, &a, &b)
    }
    fn float_mask_fill(x: GpuTensor, mask: GpuTensor, value: f32) -> GpuTensor {
        let shape = x.shape.clone();
        ew::map(
            "mask_fill",
            &[&x, &mask],
            &shape,
            DType::F32,
            "select(a, s0, b != 0u)",
            [value.to_bits(), 0],
        )
    }

    // ---------------------------------------------------------------- float: linear algebra
    fn float_matmul(a: GpuTensor, b: GpuTensor) -> GpuTensor {
        matmul::matmul(&a, &b, false, false)
    }
    fn float_matmul_t(a: GpuTensor, b: GpuTensor, trans_a: bool, trans_b: bool) -> GpuTensor {
        matmul::matmul(&a, &b, trans_a, trans_b)
    }

    // ---------------------------------------------------------------- float: layout
    fn float_reshape(x: GpuTensor, shape: &[usize]) -> GpuTensor {
        x.reshaped(shape)
    }
    fn float_permute(x: GpuTensor, perm: &[usize]) -> GpuTensor {
        layout::permute(x, perm)
    }
    fn float_slice(x: GpuTensor, ranges: &[Range<usize>]) -> GpuTensor {
        layout::slice(x, ranges)
    }
    fn float_slice_assign(x: GpuTensor, ranges: &[Range<usize>], v: GpuTensor) -> GpuTensor {
        layout::slice_assign(x, ranges, v)
    }
    fn float_cat(xs: Vec<GpuTensor>, dim: usize) -> GpuTensor {
        layout::cat(xs, dim)
    }
    fn float_expand(x: GpuTensor, shape: &[usize]) -> GpuTensor {
        layout::expand(x, shape)
    }

    // ---------------------------------------------------------------- float: reductions
    fn float_sum_dim(x: GpuTensor, dim: usize) -> GpuTensor {
        reduce::sum_dim(&x, dim)
    }
    fn float_max_dim(x: GpuTensor, dim: usize) -> (GpuTensor, GpuTensor) {
        reduce::max_dim(&x, dim)
    }
    fn float_cumsum(x: GpuTensor, dim: usize) -> GpuTensor {
        reduce::cumsum(&x, dim)
    }

    // ---------------------------------------------------------------- float: indexing
    fn float_gather(x: GpuTensor, dim: usize, idx: GpuTensor) -> GpuTensor {
        index::gather(&x, dim, &idx)
    }
    fn float_scatter_add(x: GpuTensor, dim: usize, idx: GpuTensor, src: GpuTensor) -> GpuTensor {
        index::scatter_add(&x, dim, &idx, &src)
    }
    fn float_index_select(x: GpuTensor, dim: usize, idx: GpuTensor) -> GpuTensor {
        index::index_select(&x, dim, &idx)
    }
    fn float_sort(x: GpuTensor, dim: usize, descending: bool) -> (GpuTensor, GpuTensor) {
        index::sort(&x, dim, descending)
    }

    // ---------------------------------------------------------------- float: casts
    fn float_to_int(x: GpuTensor) -> GpuTensor {
        unary_map(&x, DType::I32, "iu(i32(f(a)))")
    }

    // ---------------------------------------------------------------- float: fused composites
    fn float_tanh(x: GpuTensor) -> GpuTensor {
        unary_map(&x, DType::F32, "fu(tanh_(f(a)))")
    }
    fn float_sigmoid(x: GpuTensor) -> GpuTensor {
        unary_map(&x, DType::F32, "fu(sigmoid_(f(a)))")
    }
    fn float_relu(x: GpuTensor) -> GpuTensor {
        unary_map(&x, DType::F32, "fu(select(f(a), 0.0, f(a) <= 0.0))")
    }
    fn float_gelu(x: GpuTensor) -> GpuTensor {
        unary_map(&x, DType::F32, "fu(gelu_(f(a)))")
    }
    fn float_softmax(x: GpuTensor, dim: usize) -> GpuTensor {
        fused::softmax(&x, dim)
    }
    fn float_softmax_backward(y: GpuTensor, g: GpuTensor, dim: usize) -> GpuTensor {
        fused::softmax_backward(&y, &g, dim)
    }
    fn float_log_softmax(x: GpuTensor, dim: usize) -> GpuTensor {
        fused::log_softmax(&x, dim)
    }
    fn float_masked_softmax(x: GpuTensor, mask: GpuTensor, dim: usize) -> GpuTensor {
        let mask = layout::expand(mask, &x.shape.clone());
        fused::masked_softmax(&x, &mask, dim)
    }
    fn float_layer_norm(
        x: GpuTensor,
        gamma: Option<GpuTensor>,
        beta: Option<GpuTensor>,
        eps: f64,
    ) -> GpuTensor {
        fused::layer_norm(&x, gamma.as_ref(), beta.as_ref(), eps)
    }
    fn float_layer_norm_backward(
        x: GpuTensor,
        gamma: Option<GpuTensor>,
        g: GpuTensor,
        eps: f64,
    ) -> (GpuTensor, Option<GpuTensor>, Option<GpuTensor>) {
        fused::layer_norm_backward(&x, gamma.as_ref(), &g, eps)
    }

    // ---------------------------------------------------------------- int
    fn int_from_vec(data: Vec<i64>, shape: &[usize], _d: &WgpuDevice) -> GpuTensor {
        let words: Vec<u32> = data.iter().map(|&v| to_i32(v) as u32).collect();
        GpuTensor::from_words(&words, shape, DType::I32)
    }
    fn int_to_vec(x: &GpuTensor) -> Vec<i64> {
        x.words().into_iter().map(|w| w as i32 as i64).collect()
    }
    fn int_shape(x: &GpuTensor) -> Vec<usize> {
        x.shape.clone()
    }
    fn int_device(_x: &GpuTensor) -> WgpuDevice {
        WgpuDevice
    }
    fn int_reshape(x: GpuTensor, shape: &[usize]) -> GpuTensor {
        x.reshaped(shape)
    }
    fn int_permute(x: GpuTensor, perm: &[usize]) -> GpuTensor {
        layout::permute(x, perm)
    }
    fn int_slice(x: GpuTensor, ranges: &[Range<usize>]) -> GpuTensor {
        layout::slice(x, ranges)
    }
    fn int_cat(xs: Vec<GpuTensor>, dim: usize) -> GpuTensor {
        layout::cat(xs, dim)
    }
    fn int_expand(x: GpuTensor, shape: &[usize]) -> GpuTensor {
        layout::expand(x, shape)
    }
    fn int_binary(a: GpuTensor, b: GpuTensor, op: IntBinaryOp) -> GpuTensor {
        binary_map(
            "int_binary",
            &a,
            &b,
            DType::I32,
            &exprs::int_binary(op, "b"),
        )
    }
    fn int_scalar(a: GpuTensor, s: i64, op: IntBinaryOp) -> GpuTensor {
        let s = to_i32(s) as u32;
        scalar_map(&a, DType::I32, &exprs::int_binary(op, "s0"), s, 0)
    }
    fn int_cmp(a: GpuTensor, b: GpuTensor, op: CmpOp) -> GpuTensor {
        binary_map("int_cmp", &a, &b, DType::Bool, &exprs::cmp(op, "i", "b"))
    }
    fn int_cmp_scalar(a: GpuTensor, s: i64, op: CmpOp) -> GpuTensor {
        // Out-of-range scalars compare correctly by clamping (every i32 lies strictly inside).
        let sc = s.clamp(i32::MIN as i64, i32::MAX as i64);
        if sc != s {
            let all = match op {
                CmpOp::Eq => false,
                CmpOp::Ne => true,
                CmpOp::Lt | CmpOp::Le => s > 0,
                CmpOp::Gt | CmpOp::Ge => s < 0,
            };
            return ew::fill(&a.shape.clone(), all as u32, DType::Bool);
        }
        scalar_map(
            &a,
            DType::Bool,
            &exprs::cmp(op, "i", "s0"),
            sc as i32 as u32,
            0,
        )
    }
    fn int_where(cond: GpuTensor, a: GpuTensor, b: GpuTensor) -> GpuTensor {
        select_map(&cond, &a, &b)
    }
    fn int_sum_dim(x: GpuTensor, dim: usize) -> GpuTensor {
        reduce::sum_dim(&x, dim)
    }
    fn int_cumsum(x: GpuTensor, dim: usize) -> GpuTensor {
        reduce::cumsum(&x, dim)
    }
    fn int_gather(x: GpuTensor, dim: usize, idx: GpuTensor) -> GpuTensor {
        index::gather(&x, dim, &idx)
    }
    fn int_index_select(x: GpuTensor, dim: usize, idx: GpuTensor) -> GpuTensor {
        index::index_select(&x, dim, &idx)
    }
    fn int_to_float(x: GpuTensor) -> GpuTensor {
        unary_map(&x, DType::F32, "fu(f32(i(a)))")
    }

    // ---------------------------------------------------------------- bool
    fn bool_from_vec(data: Vec<bool>, shape: &[usize], _d: &WgpuDevice) -> GpuTensor {
        let words: Vec<u32> = data.iter().map(|&v| v as u32).collect();
        GpuTensor::from_words(&words, shape, DType::Bool)
    }
    fn bool_to_vec(x: &GpuTensor) -> Vec<bool> {
        x.words().into_iter().map(|w| w != 0).collect()
    }
    fn bool_shape(x: &GpuTensor) -> Vec<usize> {
        x.shape.clone()
    }
    fn bool_device(_x: &GpuTensor) -> WgpuDevice {
        WgpuDevice
    }
    fn bool_reshape(x: GpuTensor, shape: &[usize]) -> GpuTensor {
        x.reshaped(shape)
    }
    fn bool_permute(x: GpuTensor, perm: &[usize]) -> GpuTensor {
        layout::permute(x, perm)
    }
    fn bool_slice(x: GpuTensor, ranges: &[Range<usize>]) -> GpuTensor {
        layout::slice(x, ranges)
    }
    fn bool_cat(xs: Vec<GpuTensor>, dim: usize) -> GpuTensor {
        layout::cat(xs, dim)
    }
    fn bool_expand(x: GpuTensor, shape: &[usize]) -> GpuTensor {
        layout::expand(x, shape)
    }
    fn bool_not(x: GpuTensor) -> GpuTensor {
        unary_map(&x, DType::Bool, "(1u - a)")
    }
    fn bool_binary(a: GpuTensor, b: GpuTensor, op: BoolBinaryOp) -> GpuTensor {
        binary_map("bool_binary", &a, &b, DType::Bool, exprs::bool_binary(op))
    }
    fn bool_to_int(x: GpuTensor) -> GpuTensor {
        // 0/1 words are already valid i32 0/1.
        x.retyped(DType::I32)
    }
    fn bool_to_float(x: GpuTensor) -> GpuTensor {
        unary_map(&x, DType::F32, "fu(f32(a))")
    }
}
