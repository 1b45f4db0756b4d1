//! Float tensor: creation, host transfer, elementwise math, comparisons, matmul and casts.

use super::{check, wrap, wrap_bool, wrap_int, BoolTensor, IntTensor, Tensor};
use crate::backend::Backend;
use crate::element::{convert_vec, FloatElement, ToFloatElement};
use crate::ops::{BinaryOp, CmpOp, ScalarOp, UnaryOp};
use rand::Rng;

impl<B: Backend, const D: usize> Tensor<B, D> {
    /// A tensor from row-major host data of any float or integer type (no copy when it already is
    /// `B::FloatElem`). Panics when `data.len()` does not match the shape.
    #[track_caller]
    pub fn from_vec<T: ToFloatElement>(
        data: Vec<T>,
        shape: [usize; D],
        device: &B::Device,
    ) -> Self {
        let n: usize = shape.iter().product();
        if data.len() != n {
            panic!(
                "Tensor::from_vec: {} values given for shape {shape:?} ({n} elements)",
                data.len()
            );
        }
        wrap(B::float_from_vec(convert_vec(data), &shape, device))
    }

    /// A tensor from a host slice.
    #[track_caller]
    pub fn from_slice<T: ToFloatElement>(
        data: &[T],
        shape: [usize; D],
        device: &B::Device,
    ) -> Self {
        Self::from_vec(data.to_vec(), shape, device)
    }

    pub fn full(shape: [usize; D], value: f64, device: &B::Device) -> Self {
        wrap(B::float_full(
            &shape,
            B::FloatElem::from_f64_lossy(value),
            device,
        ))
    }

    pub fn zeros(shape: [usize; D], device: &B::Device) -> Self {
        Self::full(shape, 0.0, device)
    }

    pub fn ones(shape: [usize; D], device: &B::Device) -> Self {
        Self::full(shape, 1.0, device)
    }

    pub fn zeros_like(&self) -> Self {
        Self::zeros(self.dims(), &self.device())
    }

    pub fn ones_like(&self) -> Self {
        Self::ones(self.dims(), &self.device())
    }

    /// Uniform samples in `[lo, hi)` drawn on the host from `rng` (seeded, reproducible).
    pub fn random_uniform<R: Rng + ?Sized>(
        shape: [usize; D],
        lo: f64,
        hi: f64,
        rng: &mut R,
        device: &B::Device,
    ) -> Self {
        let n: usize = shape.iter().product();
        let data: Vec<f64> = (0..n).map(|_| rng.random_range(lo..hi)).collect();
        Self::from_vec(data, shape, device)
    }

    /// Normal samples `N(mean, std^2)` drawn on the host from `rng` (Box-Muller).
    pub fn random_normal<R: Rng + ?Sized>(
        shape: [usize; D],
        mean: f64,
        std: f64,
        rng: &mut R,
        device: &B::Device,
    ) -> Self {
        let n: usize = shape.iter().product();
        let mut data = Vec::with_capacity(n);
        while data.len() < n {
            let u1: f64 = 1.0 - rng.random::<f64>();
            let u2: f64 = rng.random::<f64>();
            let r = (-2.0 * u1.ln()).sqrt();
            let t = 2.0 * std::f64::consts::PI * u2;
            data.push(mean + std * r * t.cos());
            if data.len() < n {
                data.push(mean + std * r * t.sin());
            }
        }
        Self::from_vec(data, shape, device)
    }

    pub fn device(&self) -> B::Device {
        B::float_device(&self.prim)
    }

    /// Row-major host copy.
    pub fn to_vec(&self) -> Vec<B::FloatElem> {
        B::float_to_vec(&self.prim)
    }

    /// Row-major host copy as f32.
    pub fn to_vec_f32(&self) -> Vec<f32> {
        self.to_vec()
            .into_iter()
            .map(|v| v.to_f64_lossy() as f32)
            .collect()
    }

    /// Row-major host copy as f64.
    pub fn to_vec_f64(&self) -> Vec<f64> {
        self.to_vec()
            .into_iter()
            .map(|v| v.to_f64_lossy())
            .collect()
    }

    /// The single value of a one-element tensor.
    #[track_caller]
    pub fn into_scalar(&self) -> B::FloatElem {
        let v = self.to_vec();
        if v.len() != 1 {
            panic!(
                "Tensor::into_scalar: tensor of shape {:?} has {} elements, expected 1",
                self.dims(),
                v.len()
            );
        }
        v[0]
    }

    /// The single value as f64.
    #[track_caller]
    pub fn scalar_f64(&self) -> f64 {
        self.into_scalar().to_f64_lossy()
    }

    // ------------------------------------------------------------------ elementwise
    pub fn unary(&self, op: UnaryOp) -> Self {
        wrap(B::float_unary(self.prim.clone(), op))
    }
    pub fn exp(&self) -> Self {
        self.unary(UnaryOp::Exp)
    }
    pub fn log(&self) -> Self {
        self.unary(UnaryOp::Log)
    }
    pub fn log1p(&self) -> Self {
        self.unary(UnaryOp::Log1p)
    }
    pub fn sqrt(&self) -> Self {
        self.unary(UnaryOp::Sqrt)
    }
    pub fn sin(&self) -> Self {
        self.unary(UnaryOp::Sin)
    }
    pub fn cos(&self) -> Self {
        self.unary(UnaryOp::Cos)
    }
    pub fn abs(&self) -> Self {
        self.unary(UnaryOp::Abs)
    }
    pub fn erf(&self) -> Self {
        self.unary(UnaryOp::Erf)
    }
    pub fn neg(&self) -> Self {
        self.unary(UnaryOp::Neg)
    }
    pub fn recip(&self) -> Self {
        self.unary(UnaryOp::Recip)
    }
    pub fn sign(&self) -> Self {
        self.unary(UnaryOp::Sign)
    }
    pub fn floor(&self) -> Self {
        self.unary(UnaryOp::Floor)
    }
    pub fn ceil(&self) -> Self {
        self.unary(UnaryOp::Ceil)
    }
    pub fn round(&self) -> Self {
        self.unary(UnaryOp::Round)
    }
    pub fn square(&self) -> Self {
        self.mul(self)
    }

    /// Broadcasting binary op (same rank; dims equal or 1).
    #[track_caller]
    pub fn binary(&self, other: &Self, op: BinaryOp) -> Self {
        check::broadcast(op.name(), &self.shape(), &other.shape());
        wrap(B::float_binary(self.prim.clone(), other.prim.clone(), op))
    }
    #[track_caller]
    pub fn add(&self, other: &Self) -> Self {
        self.binary(other, BinaryOp::Add)
    }
    #[track_caller]
    pub fn sub(&self, other: &Self) -> Self {
        self.binary(other, BinaryOp::Sub)
    }
    #[track_caller]
    pub fn mul(&self, other: &Self) -> Self {
        self.binary(other, BinaryOp::Mul)
    }
    #[track_caller]
    pub fn div(&self, other: &Self) -> Self {
        self.binary(other, BinaryOp::Div)
    }
    /// `self ^ other` elementwise.
    #[track_caller]
    pub fn powf(&self, other: &Self) -> Self {
        self.binary(other, BinaryOp::Pow)
    }
    /// `atan2(self, x)`: the angle of the point `(x, self)`, like `torch.atan2(self, x)`.
    #[track_caller]
    pub fn atan2(&self, x: &Self) -> Self {
        self.binary(x, BinaryOp::Atan2)
    }
    #[track_caller]
    pub fn maximum(&self, other: &Self) -> Self {
        self.binary(other, BinaryOp::Max)
    }
    #[track_caller]
    pub fn minimum(&self, other: &Self) -> Self {
        self.binary(other, BinaryOp::Min)
    }

    pub fn scalar_op(&self, s: f64, op: ScalarOp) -> Self {
        wrap(B::float_scalar(
            self.prim.clone(),
            B::FloatElem::from_f64_lossy(s),
            op,
        ))
    }
    pub fn add_scalar(&self, s: f64) -> Self {
        self.scalar_op(s, ScalarOp::Add)
    }
    pub fn sub_scalar(&self, s: f64) -> Self {
        self.scalar_op(s, ScalarOp::Sub)
    }
    pub fn mul_scalar(&self, s: f64) -> Self {
        self.scalar_op(s, ScalarOp::Mul)
    }
    pub fn div_scalar(&self, s: f64) -> Self {
        self.scalar_op(s, ScalarOp::Div)
    }
    /// `self ^ s`.
    pub fn powf_scalar(&self, s: f64) -> Self {
        self.scalar_op(s, ScalarOp::Pow)
    }
    /// `s - self`.
    pub fn rsub_scalar(&self, s: f64) -> Self {
        self.scalar_op(s, ScalarOp::RSub)
    }
    /// `s / self`.
    pub fn rdiv_scalar(&self, s: f64) -> Self {
        self.scalar_op(s, ScalarOp::RDiv)
    }

    /// Clamp to `[lo, hi]` (use infinities for one-sided clamps).
    pub fn clamp(&self, lo: f64, hi: f64) -> Self {
        wrap(B::float_clamp(
            self.prim.clone(),
            B::FloatElem::from_f64_lossy(lo),
            B::FloatElem::from_f64_lossy(hi),
        ))
    }
    pub fn clamp_min(&self, lo: f64) -> Self {
        self.clamp(lo, f64::INFINITY)
    }
    pub fn clamp_max(&self, hi: f64) -> Self {
        self.clamp(f64::NEG_INFINITY, hi)
    }

    // ------------------------------------------------------------------ comparisons and masks
    #[track_caller]
    pub fn cmp(&self, other: &Self, op: CmpOp) -> BoolTensor<B, D> {
        check::broadcast("cmp", &self.shape(), &other.shape());
        wrap_bool(B::float_cmp(self.prim.clone(), other.prim.clone(), op))
    }
    pub fn cmp_scalar(&self, s: f64, op: CmpOp) -> BoolTensor<B, D> {
        wrap_bool(B::float_cmp_scalar(
            self.prim.clone(),
            B::FloatElem::from_f64_lossy(s),
            op,
        ))
    }
    #[track_caller]
    pub fn greater(&self, other: &Self) -> BoolTensor<B, D> {
        self.cmp(other, CmpOp::Gt)
    }
    #[track_caller]
    pub fn greater_equal(&self, other: &Self) -> BoolTensor<B, D> {
        self.cmp(other, CmpOp::Ge)
    }
    #[track_caller]
    pub fn lower(&self, other: &Self) -> BoolTensor<B, D> {
        self.cmp(other, CmpOp::Lt)
    }
    #[track_caller]
    pub fn lower_equal(&self, other: &Self) -> BoolTensor<B, D> {
        self.cmp(other, CmpOp::Le)
    }
    #[track_caller]
    pub fn equal(&self, other: &Self) -> BoolTensor<B, D> {
        self.cmp(other, CmpOp::Eq)
    }
    pub fn greater_elem(&self, s: f64) -> BoolTensor<B, D> {
        self.cmp_scalar(s, CmpOp::Gt)
    }
    pub fn greater_equal_elem(&self, s: f64) -> BoolTensor<B, D> {
        self.cmp_scalar(s, CmpOp::Ge)
    }
    pub fn lower_elem(&self, s: f64) -> BoolTensor<B, D> {
        self.cmp_scalar(s, CmpOp::Lt)
    }
    pub fn lower_equal_elem(&self, s: f64) -> BoolTensor<B, D> {
        self.cmp_scalar(s, CmpOp::Le)
    }
    pub fn equal_elem(&self, s: f64) -> BoolTensor<B, D> {
        self.cmp_scalar(s, CmpOp::Eq)
    }
    /// Elements that are NaN.
    pub fn is_nan(&self) -> BoolTensor<B, D> {
        self.cmp(self, CmpOp::Ne)
    }

    /// `mask ? value : self`; `mask` broadcasts to this shape.
    #[track_caller]
    pub fn mask_fill(&self, mask: &BoolTensor<B, D>, value: f64) -> Self {
        check::broadcast_to("mask_fill", &mask.shape(), &self.shape());
        wrap(B::float_mask_fill(
            self.prim.clone(),
            mask.prim.clone(),
            B::FloatElem::from_f64_lossy(value),
        ))
    }

    /// `mask ? other : self`, all broadcast together.
    #[track_caller]
    pub fn mask_where(&self, mask: &BoolTensor<B, D>, other: &Self) -> Self {
        Self::where_cond(mask, other, self)
    }

    /// `cond ? a : b`, all three broadcast together.
    #[track_caller]
    pub fn where_cond(cond: &BoolTensor<B, D>, a: &Self, b: &Self) -> Self {
        let s = check::broadcast("where", &a.shape(), &b.shape());
        check::broadcast("where", &cond.shape(), &s);
        wrap(B::float_where(
            cond.prim.clone(),
            a.prim.clone(),
            b.prim.clone(),
        ))
    }

    // ------------------------------------------------------------------ linear algebra
    /// Batched matmul `[.., m, k] @ [.., k, n]`, batch dims broadcast.
    #[track_caller]
    pub fn matmul(&self, other: &Self) -> Self {
        check::matmul("matmul", &self.shape(), &other.shape());
        wrap(B::float_matmul(self.prim.clone(), other.prim.clone()))
    }

    /// `op(self) @ op(other)` with optional transposes of the last two dims (no copies on backends
    /// with strided GEMM).
    #[track_caller]
    pub fn matmul_t(&self, other: &Self, trans_self: bool, trans_other: bool) -> Self {
        let t = |mut s: Vec<usize>, f: bool| {
            let r = s.len();
            if f && r >= 2 {
                s.swap(r - 2, r - 1);
            }
            s
        };
        check::matmul(
            "matmul_t",
            &t(self.shape(), trans_self),
            &t(other.shape(), trans_other),
        );
        wrap(B::float_matmul_t(
            self.prim.clone(),
            other.prim.clone(),
            trans_self,
            trans_other,
        ))
    }

    // ------------------------------------------------------------------ casts
    /// Truncation toward zero.
    pub fn int(&self) -> IntTensor<B, D> {
        wrap_int(B::float_to_int(self.prim.clone()))
    }
    /// `self != 0`.
    pub fn bool(&self) -> BoolTensor<B, D> {
        wrap_bool(B::float_to_bool(self.prim.clone()))
    }
}
