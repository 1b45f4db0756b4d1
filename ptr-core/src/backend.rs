//! The Backend trait: the small core of tensor primitives every backend implements, plus composite
//! ops as default methods built on those primitives (see `composite.rs`) that a backend may override
//! with a fused kernel. DESIGN.md sections 3 and 4.
//!
//! Conventions shared by every primitive:
//! - Shapes are row-major `&[usize]`; the rank of every input is checked by the tensor layer, so a
//!   primitive may assume valid shapes (it may still panic on invalid ones).
//! - Tensors are passed by value: a backend may reuse an input's buffer when it holds the only
//!   reference (copy-on-write), and callers clone (cheaply) what they need to keep.
//! - Binary ops broadcast NumPy-style between inputs of the same rank.
//! - Reductions along a dim keep that dim with size 1 (`keepdim = true`).
//! - Int tensors hold `i64`, bool tensors `bool`; indices are `i64` in `[0, size)`.

use crate::composite;
use crate::element::FloatElement;
use crate::ops::{BinaryOp, BoolBinaryOp, CmpOp, IntBinaryOp, ScalarOp, UnaryOp};
use num_traits::Zero as _;
use std::fmt::Debug;
use std::ops::Range;

/// Float tensor primitive of a backend.
pub type FloatPrim<B> = <B as Backend>::FloatPrim;
/// Int tensor primitive of a backend.
pub type IntPrim<B> = <B as Backend>::IntPrim;
/// Bool tensor primitive of a backend.
pub type BoolPrim<B> = <B as Backend>::BoolPrim;
/// Float element of a backend.
pub type FloatElem<B> = <B as Backend>::FloatElem;

/// Mask given to attention: which keys each query may see.
#[derive(Clone, Debug)]
pub enum AttnMask<B: Backend> {
    /// No mask.
    None,
    /// `[batch, n_keys]`, `true` = padded key, excluded (PyTorch's `key_padding_mask`).
    KeyPadding(B::BoolPrim),
    /// Added to the scores; any shape broadcastable to `[batch, heads, n_q, n_k]` at rank 4
    /// (use -inf or a large negative value to exclude).
    Additive(B::FloatPrim),
    /// Both a key-padding mask and an additive mask.
    Both(B::BoolPrim, B::FloatPrim),
}

/// A tensor backend: devices, primitive tensor types and the primitive ops over them.
pub trait Backend: Clone + Copy + Default + Debug + Send + Sync + 'static {
    /// Where tensors live (a unit struct on the CPU, an adapter handle on a GPU).
    type Device: Clone + Default + Debug + PartialEq + Send + Sync + 'static;
    /// Float element (f32 or f64).
    type FloatElem: FloatElement;
    /// Float tensor.
    type FloatPrim: Clone + Debug + Send + Sync + 'static;
    /// Int (i64) tensor.
    type IntPrim: Clone + Debug + Send + Sync + 'static;
    /// Bool tensor.
    type BoolPrim: Clone + Debug + Send + Sync + 'static;

    /// Backend name for reports ("cpu-f32", "autodiff<cpu-f32>", ...).
    fn name() -> String;

    /// Waits for queued work on `device` to finish (benchmarks); a no-op on synchronous backends.
    fn sync(_device: &Self::Device) {}

    // ---------------------------------------------------------------- float: creation and host IO
    /// A tensor from row-major host data; `data.len() == numel(shape)`.
    fn float_from_vec(
        data: Vec<Self::FloatElem>,
        shape: &[usize],
        device: &Self::Device,
    ) -> Self::FloatPrim;
    /// Row-major host copy of the data.
    fn float_to_vec(x: &Self::FloatPrim) -> Vec<Self::FloatElem>;
    fn float_shape(x: &Self::FloatPrim) -> Vec<usize>;
    fn float_device(x: &Self::FloatPrim) -> Self::Device;
    /// A tensor filled with `value`.
    fn float_full(
        shape: &[usize],
        value: Self::FloatElem,
        device: &Self::Device,
    ) -> Self::FloatPrim;
    /// The same values cut from any autodiff graph (identity on backends without autodiff).
    fn float_detach(x: Self::FloatPrim) -> Self::FloatPrim {
        x
    }

    // ---------------------------------------------------------------- float: elementwise
    fn float_unary(x: Self::FloatPrim, op: UnaryOp) -> Self::FloatPrim;
    /// Broadcasting binary op.
    fn float_binary(a: Self::FloatPrim, b: Self::FloatPrim, op: BinaryOp) -> Self::FloatPrim;
    fn float_scalar(x: Self::FloatPrim, s: Self::FloatElem, op: ScalarOp) -> Self::FloatPrim;
    /// Clamp to `[lo, hi]` (either may be infinite).
    fn float_clamp(x: Self::FloatPrim, lo: Self::FloatElem, hi: Self::FloatElem)
        -> Self::FloatPrim;
    /// Broadcasting comparison.
    fn float_cmp(a: Self::FloatPrim, b: Self::FloatPrim, op: CmpOp) -> Self::BoolPrim;
    fn float_cmp_scalar(a: Self::FloatPrim, s: Self::FloatElem, op: CmpOp) -> Self::BoolPrim;
    /// `cond ? a : b`, all three broadcast together.
    fn float_where(cond: Self::BoolPrim, a: Self::FloatPrim, b: Self::FloatPrim)
        -> Self::FloatPrim;
    /// `mask ? value : x`; `mask` broadcasts to `x`'s shape.
    fn float_mask_fill(
        x: Self::FloatPrim,
        mask: Self::BoolPrim,
        value: Self::FloatElem,
    ) -> Self::FloatPrim;

    // ---------------------------------------------------------------- float: linear algebra
    /// Batched matmul of rank >= 2 tensors of equal rank, batch dims broadcast:
    /// `[.., m, k] @ [.., k, n] -> [.., m, n]`.
    fn float_matmul(a: Self::FloatPrim, b: Self::FloatPrim) -> Self::FloatPrim;
    /// `op(a) @ op(b)` where `op` transposes the last two dims when its flag is set. Default: permute
    /// then matmul; backends with strided GEMM override it to skip the copies.
    fn float_matmul_t(
        a: Self::FloatPrim,
        b: Self::FloatPrim,
        trans_a: bool,
        trans_b: bool,
    ) -> Self::FloatPrim {
        composite::matmul_t::<Self>(a, b, trans_a, trans_b)
    }

    // ---------------------------------------------------------------- float: layout
    fn float_reshape(x: Self::FloatPrim, shape: &[usize]) -> Self::FloatPrim;
    /// Output dim `i` is input dim `perm[i]`.
    fn float_permute(x: Self::FloatPrim, perm: &[usize]) -> Self::FloatPrim;
    /// One range per dim (all dims given).
    fn float_slice(x: Self::FloatPrim, ranges: &[Range<usize>]) -> Self::FloatPrim;
    /// `x` with the region `ranges` replaced by `values` (whose shape is the region's).
    fn float_slice_assign(
        x: Self::FloatPrim,
        ranges: &[Range<usize>],
        values: Self::FloatPrim,
    ) -> Self::FloatPrim;
    /// Concatenation along `dim`; other dims equal.
    fn float_cat(xs: Vec<Self::FloatPrim>, dim: usize) -> Self::FloatPrim;
    /// Broadcast to `shape` (same rank; dims of size 1 repeat).
    fn float_expand(x: Self::FloatPrim, shape: &[usize]) -> Self::FloatPrim;

    // ---------------------------------------------------------------- float: reductions (keepdim)
    fn float_sum_dim(x: Self::FloatPrim, dim: usize) -> Self::FloatPrim;
    /// Max along `dim` and the index of the first maximum.
    fn float_max_dim(x: Self::FloatPrim, dim: usize) -> (Self::FloatPrim, Self::IntPrim);
    /// Mean along `dim`.
    fn float_mean_dim(x: Self::FloatPrim, dim: usize) -> Self::FloatPrim {
        composite::mean_dim::<Self>(x, dim)
    }
    /// Sum of all elements, shape `[1]`.
    fn float_sum(x: Self::FloatPrim) -> Self::FloatPrim {
        composite::sum_all::<Self>(x)
    }
    /// `x.cumsum(dim)`.
    fn float_cumsum(x: Self::FloatPrim, dim: usize) -> Self::FloatPrim;
    /// Sum of the squared elements, shape `[1]` (gradient clipping's norm, one pass, no
    /// `x * x` buffer on backends that override it).
    fn float_sum_squares(x: Self::FloatPrim) -> Self::FloatPrim {
        Self::float_sum(Self::float_binary(x.clone(), x, crate::ops::BinaryOp::Mul))
    }

    // ---------------------------------------------------------------- float: optimiser
    /// One AdamW update of a flat parameter `p [n]` with gradient `g [n]` and moments
    /// `m, v [n]` (`crate::optim::adamw` states the formula): returns the new `(p, m, v)`.
    /// Default: the composite of elementwise primitives; the CPU backend fuses it into one pass
    /// that updates the moments in place.
    fn float_adamw_update(
        p: Self::FloatPrim,
        g: Self::FloatPrim,
        m: Self::FloatPrim,
        v: Self::FloatPrim,
        h: &crate::optim::AdamWHyper,
    ) -> (Self::FloatPrim, Self::FloatPrim, Self::FloatPrim) {
        crate::optim::adamw::composite_update::<Self>(p, g, m, v, h)
    }

    // ---------------------------------------------------------------- float: indexing
    /// `out[i][j][k] = x[i][idx[i][j][k]][k]` (dim 1 shown); `idx` has x's rank, its other dims are
    /// <= x's; the output has idx's shape.
    fn float_gather(x: Self::FloatPrim, dim: usize, idx: Self::IntPrim) -> Self::FloatPrim;
    /// `x[i][idx[i][j][k]][k] += src[i][j][k]` (dim 1 shown); `idx` and `src` have the same shape.
    fn float_scatter_add(
        x: Self::FloatPrim,
        dim: usize,
        idx: Self::IntPrim,
        src: Self::FloatPrim,
    ) -> Self::FloatPrim;
    /// Rows `idx` (1-D) of `x` along `dim`.
    fn float_index_select(x: Self::FloatPrim, dim: usize, idx: Self::IntPrim) -> Self::FloatPrim;
    /// Stable sort along `dim`: values and their source indices.
    fn float_sort(
        x: Self::FloatPrim,
        dim: usize,
        descending: bool,
    ) -> (Self::FloatPrim, Self::IntPrim);
    /// The `k` largest (or smallest) along `dim`, sorted best first, with indices. Default: sort + slice.
    fn float_topk(
        x: Self::FloatPrim,
        k: usize,
        dim: usize,
        largest: bool,
    ) -> (Self::FloatPrim, Self::IntPrim) {
        composite::topk::<Self>(x, k, dim, largest)
    }

    // ---------------------------------------------------------------- float: casts
    /// Truncation toward zero.
    fn float_to_int(x: Self::FloatPrim) -> Self::IntPrim;
    /// `x != 0`.
    fn float_to_bool(x: Self::FloatPrim) -> Self::BoolPrim {
        let zero = Self::FloatElem::zero();
        Self::float_cmp_scalar(x, zero, CmpOp::Ne)
    }

    // ---------------------------------------------------------------- float: composites
    fn float_tanh(x: Self::FloatPrim) -> Self::FloatPrim {
        composite::tanh::<Self>(x)
    }
    fn float_sigmoid(x: Self::FloatPrim) -> Self::FloatPrim {
        composite::sigmoid::<Self>(x)
    }
    fn float_relu(x: Self::FloatPrim) -> Self::FloatPrim {
        composite::relu::<Self>(x)
    }
    /// GELU, erf form (PyTorch's default `approximate='none'`).
    fn float_gelu(x: Self::FloatPrim) -> Self::FloatPrim {
        composite::gelu::<Self>(x)
    }
    fn float_elu(x: Self::FloatPrim, alpha: Self::FloatElem) -> Self::FloatPrim {
        composite::elu::<Self>(x, alpha)
    }
    /// `log(1 + exp(x))`, stable.
    fn float_softplus(x: Self::FloatPrim) -> Self::FloatPrim {
        composite::softplus::<Self>(x)
    }
    fn float_softmax(x: Self::FloatPrim, dim: usize) -> Self::FloatPrim {
        composite::softmax::<Self>(x, dim)
    }
    /// Given `y = softmax(x, dim)` and upstream `g`, returns `dL/dx = y * (g - sum(g * y, dim))`.
    fn float_softmax_backward(
        y: Self::FloatPrim,
        g: Self::FloatPrim,
        dim: usize,
    ) -> Self::FloatPrim {
        composite::softmax_backward::<Self>(y, g, dim)
    }
    fn float_log_softmax(x: Self::FloatPrim, dim: usize) -> Self::FloatPrim {
        composite::log_softmax::<Self>(x, dim)
    }
    /// Softmax over the entries where `mask` is false (`mask` broadcasts to `x`; `true` = excluded);
    /// excluded entries get 0, and rows with every entry excluded are all 0 (not NaN as in PyTorch).
    fn float_masked_softmax(
        x: Self::FloatPrim,
        mask: Self::BoolPrim,
        dim: usize,
    ) -> Self::FloatPrim {
        composite::masked_softmax::<Self>(x, mask, dim)
    }
    /// Layer norm over the last dim with optional affine `gamma`, `beta` of shape `[last]`
    /// (biased variance, as PyTorch).
    fn float_layer_norm(
        x: Self::FloatPrim,
        gamma: Option<Self::FloatPrim>,
        beta: Option<Self::FloatPrim>,
        eps: f64,
    ) -> Self::FloatPrim {
        composite::layer_norm::<Self>(x, gamma, beta, eps)
    }
    /// Gradients of layer norm: `(dx, dgamma, dbeta)` (the last two `None` without gamma).
    fn float_layer_norm_backward(
        x: Self::FloatPrim,
        gamma: Option<Self::FloatPrim>,
        g: Self::FloatPrim,
        eps: f64,
    ) -> (
        Self::FloatPrim,
        Option<Self::FloatPrim>,
        Option<Self::FloatPrim>,
    ) {
        composite::layer_norm_backward::<Self>(x, gamma, g, eps)
    }
    /// Scaled dot-product attention `softmax(q k^T * scale + mask) v` over `[b, h, n, d]` tensors.
    /// Queries whose keys are all excluded give zeros.
    fn float_attention(
        q: Self::FloatPrim,
        k: Self::FloatPrim,
        v: Self::FloatPrim,
        mask: AttnMask<Self>,
        scale: f64,
    ) -> Self::FloatPrim {
        composite::attention::<Self>(q, k, v, mask, scale)
    }
    /// Gradients `(dq, dk, dv)` of [`Backend::float_attention`] given the upstream gradient `g` of
    /// its output (the additive mask is treated as a constant). Default: recomputes the weights
    /// with the composite ops.
    fn float_attention_backward(
        q: Self::FloatPrim,
        k: Self::FloatPrim,
        v: Self::FloatPrim,
        mask: AttnMask<Self>,
        scale: f64,
        g: Self::FloatPrim,
    ) -> (Self::FloatPrim, Self::FloatPrim, Self::FloatPrim) {
        composite::attention_backward::<Self>(q, k, v, mask, scale, g)
    }
    /// Max along `dim` over the entries where `valid` is true (`valid` broadcasts to `x`); 0 where
    /// none is valid (PointNet-style polyline pooling). Keepdim.
    fn float_masked_max(x: Self::FloatPrim, valid: Self::BoolPrim, dim: usize) -> Self::FloatPrim {
        composite::masked_max::<Self>(x, valid, dim)
    }
    /// The `k` nearest `points` `[b, m, c]` to each `query` `[b, n, c]` by Euclidean distance:
    /// `(squared distances [b, n, k], indices [b, n, k])`, nearest first. Invalid points (`valid`
    /// `[b, m]` false) rank last with distance +inf. Requires `k <= m`.
    fn float_knn(
        query: Self::FloatPrim,
        points: Self::FloatPrim,
        valid: Option<Self::BoolPrim>,
        k: usize,
    ) -> (Self::FloatPrim, Self::IntPrim) {
        composite::knn::<Self>(query, points, valid, k)
    }

    /// Gather attention (MTR's local and collected-map attention, `composite_local`):
    /// `softmax_K(scale * q . k[index]) . v[index]` with `q [b, n, h, e]`, `k [b, m, h, e]`,
    /// `v [b, m, h, ev]`, `index [b, n, K]` local to each sample (`-1` = none) -> `[b, n, h, ev]`;
    /// a query without keys gives zeros. `drop [b, n, K, h]`, when given, multiplies the weights
    /// after the softmax (dropout's scaled keep mask, drawn by the caller). Default: gathers the
    /// rows (materialising `[b, n, K, h, e]`).
    fn float_gather_attention(
        q: Self::FloatPrim,
        k: Self::FloatPrim,
        v: Self::FloatPrim,
        index: Self::IntPrim,
        scale: f64,
        drop: Option<Self::FloatPrim>,
    ) -> Self::FloatPrim {
        crate::composite_local::gather_attention::<Self>(q, k, v, index, scale, drop)
    }
    /// Gradients `(dq, dk, dv)` of [`Backend::float_gather_attention`] for upstream `g`.
    fn float_gather_attention_backward(
        q: Self::FloatPrim,
        k: Self::FloatPrim,
        v: Self::FloatPrim,
        index: Self::IntPrim,
        scale: f64,
        drop: Option<Self::FloatPrim>,
        g: Self::FloatPrim,
    ) -> (Self::FloatPrim, Self::FloatPrim, Self::FloatPrim) {
        crate::composite_local::gather_attention_backward::<Self>(q, k, v, index, scale, drop, g)
    }

    // ---------------------------------------------------------------- int
    fn int_from_vec(data: Vec<i64>, shape: &[usize], device: &Self::Device) -> Self::IntPrim;
    fn int_to_vec(x: &Self::IntPrim) -> Vec<i64>;
    fn int_shape(x: &Self::IntPrim) -> Vec<usize>;
    fn int_device(x: &Self::IntPrim) -> Self::Device;
    fn int_reshape(x: Self::IntPrim, shape: &[usize]) -> Self::IntPrim;
    fn int_permute(x: Self::IntPrim, perm: &[usize]) -> Self::IntPrim;
    fn int_slice(x: Self::IntPrim, ranges: &[Range<usize>]) -> Self::IntPrim;
    fn int_cat(xs: Vec<Self::IntPrim>, dim: usize) -> Self::IntPrim;
    fn int_expand(x: Self::IntPrim, shape: &[usize]) -> Self::IntPrim;
    fn int_binary(a: Self::IntPrim, b: Self::IntPrim, op: IntBinaryOp) -> Self::IntPrim;
    fn int_scalar(a: Self::IntPrim, s: i64, op: IntBinaryOp) -> Self::IntPrim;
    fn int_cmp(a: Self::IntPrim, b: Self::IntPrim, op: CmpOp) -> Self::BoolPrim;
    fn int_cmp_scalar(a: Self::IntPrim, s: i64, op: CmpOp) -> Self::BoolPrim;
    fn int_where(cond: Self::BoolPrim, a: Self::IntPrim, b: Self::IntPrim) -> Self::IntPrim;
    fn int_sum_dim(x: Self::IntPrim, dim: usize) -> Self::IntPrim;
    fn int_cumsum(x: Self::IntPrim, dim: usize) -> Self::IntPrim;
    fn int_gather(x: Self::IntPrim, dim: usize, idx: Self::IntPrim) -> Self::IntPrim;
    fn int_index_select(x: Self::IntPrim, dim: usize, idx: Self::IntPrim) -> Self::IntPrim;
    fn int_to_float(x: Self::IntPrim) -> Self::FloatPrim;
    /// `x != 0`.
    fn int_to_bool(x: Self::IntPrim) -> Self::BoolPrim {
        Self::int_cmp_scalar(x, 0, CmpOp::Ne)
    }

    // ---------------------------------------------------------------- bool
    fn bool_from_vec(data: Vec<bool>, shape: &[usize], device: &Self::Device) -> Self::BoolPrim;
    fn bool_to_vec(x: &Self::BoolPrim) -> Vec<bool>;
    fn bool_shape(x: &Self::BoolPrim) -> Vec<usize>;
    fn bool_device(x: &Self::BoolPrim) -> Self::Device;
    fn bool_reshape(x: Self::BoolPrim, shape: &[usize]) -> Self::BoolPrim;
    fn bool_permute(x: Self::BoolPrim, perm: &[usize]) -> Self::BoolPrim;
    fn bool_slice(x: Self::BoolPrim, ranges: &[Range<usize>]) -> Self::BoolPrim;
    fn bool_cat(xs: Vec<Self::BoolPrim>, dim: usize) -> Self::BoolPrim;
    fn bool_expand(x: Self::BoolPrim, shape: &[usize]) -> Self::BoolPrim;
    fn bool_not(x: Self::BoolPrim) -> Self::BoolPrim;
    fn bool_binary(a: Self::BoolPrim, b: Self::BoolPrim, op: BoolBinaryOp) -> Self::BoolPrim;
    /// 1 for true, 0 for false.
    fn bool_to_int(x: Self::BoolPrim) -> Self::IntPrim;
    /// 1.0 for true, 0.0 for false.
    fn bool_to_float(x: Self::BoolPrim) -> Self::FloatPrim;
}
