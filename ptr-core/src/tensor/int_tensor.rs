//! Int (i64) tensor ops: creation, host transfer, layout, arithmetic, comparisons, indexing, casts.

use super::float_layout::infer_shape;
use super::{check, wrap, wrap_bool, wrap_int, BoolTensor, IntTensor, Tensor};
use crate::backend::Backend;
use crate::ops::{CmpOp, IntBinaryOp};
use std::ops::Range;

impl<B: Backend, const D: usize> IntTensor<B, D> {
    #[track_caller]
    pub fn from_vec(data: Vec<i64>, shape: [usize; D], device: &B::Device) -> Self {
        let n: usize = shape.iter().product();
        if data.len() != n {
            panic!(
                "IntTensor::from_vec: {} values given for shape {shape:?} ({n} elements)",
                data.len()
            );
        }
        wrap_int(B::int_from_vec(data, &shape, device))
    }

    pub fn full(shape: [usize; D], value: i64, device: &B::Device) -> Self {
        let n: usize = shape.iter().product();
        Self::from_vec(vec![value; n], shape, device)
    }

    pub fn zeros(shape: [usize; D], device: &B::Device) -> Self {
        Self::full(shape, 0, device)
    }

    pub fn device(&self) -> B::Device {
        B::int_device(&self.prim)
    }

    pub fn to_vec(&self) -> Vec<i64> {
        B::int_to_vec(&self.prim)
    }

    #[track_caller]
    pub fn reshape<const D2: usize>(&self, shape: [usize; D2]) -> IntTensor<B, D2> {
        let from = self.shape();
        let shape = infer_shape("reshape", &from, shape);
        check::reshape("reshape", &from, &shape);
        wrap_int(B::int_reshape(self.prim.clone(), &shape))
    }

    #[track_caller]
    pub fn permute(&self, perm: [usize; D]) -> Self {
        check::permutation("permute", &self.shape(), &perm);
        wrap_int(B::int_permute(self.prim.clone(), &perm))
    }

    #[track_caller]
    pub fn unsqueeze_dim<const D2: usize>(&self, dim: usize) -> IntTensor<B, D2> {
        assert!(
            D2 == D + 1 && dim <= D,
            "unsqueeze_dim: dim {dim}, rank {D} -> {D2}"
        );
        let mut s = self.shape();
        s.insert(dim, 1);
        wrap_int(B::int_reshape(self.prim.clone(), &s))
    }

    #[track_caller]
    pub fn squeeze<const D2: usize>(&self, dim: usize) -> IntTensor<B, D2> {
        let mut s = self.shape();
        check::dim("squeeze", &s, dim);
        assert!(
            D2 + 1 == D && s[dim] == 1,
            "squeeze: dim {dim} of shape {s:?} must have size 1 (rank {D} -> {D2})"
        );
        s.remove(dim);
        wrap_int(B::int_reshape(self.prim.clone(), &s))
    }

    #[track_caller]
    pub fn slice(&self, ranges: &[Range<usize>]) -> Self {
        let r = check::ranges("slice", &self.shape(), ranges);
        wrap_int(B::int_slice(self.prim.clone(), &r))
    }

    #[track_caller]
    pub fn cat(tensors: &[Self], dim: usize) -> Self {
        let shapes: Vec<Vec<usize>> = tensors.iter().map(|t| t.shape()).collect();
        check::cat("cat", &shapes, dim);
        wrap_int(B::int_cat(
            tensors.iter().map(|t| t.prim.clone()).collect(),
            dim,
        ))
    }

    #[track_caller]
    pub fn expand(&self, shape: [usize; D]) -> Self {
        check::broadcast_to("expand", &self.shape(), &shape);
        wrap_int(B::int_expand(self.prim.clone(), &shape))
    }

    #[track_caller]
    pub fn binary(&self, other: &Self, op: IntBinaryOp) -> Self {
        check::broadcast("int binary", &self.shape(), &other.shape());
        wrap_int(B::int_binary(self.prim.clone(), other.prim.clone(), op))
    }
    #[track_caller]
    pub fn add(&self, other: &Self) -> Self {
        self.binary(other, IntBinaryOp::Add)
    }
    #[track_caller]
    pub fn sub(&self, other: &Self) -> Self {
        self.binary(other, IntBinaryOp::Sub)
    }
    #[track_caller]
    pub fn mul(&self, other: &Self) -> Self {
        self.binary(other, IntBinaryOp::Mul)
    }
    pub fn scalar_op(&self, s: i64, op: IntBinaryOp) -> Self {
        wrap_int(B::int_scalar(self.prim.clone(), s, op))
    }
    pub fn add_scalar(&self, s: i64) -> Self {
        self.scalar_op(s, IntBinaryOp::Add)
    }
    pub fn mul_scalar(&self, s: i64) -> Self {
        self.scalar_op(s, IntBinaryOp::Mul)
    }

    #[track_caller]
    pub fn cmp(&self, other: &Self, op: CmpOp) -> BoolTensor<B, D> {
        check::broadcast("int cmp", &self.shape(), &other.shape());
        wrap_bool(B::int_cmp(self.prim.clone(), other.prim.clone(), op))
    }
    pub fn cmp_scalar(&self, s: i64, op: CmpOp) -> BoolTensor<B, D> {
        wrap_bool(B::int_cmp_scalar(self.prim.clone(), s, op))
    }
    pub fn equal_elem(&self, s: i64) -> BoolTensor<B, D> {
        self.cmp_scalar(s, CmpOp::Eq)
    }
    #[track_caller]
    pub fn equal(&self, other: &Self) -> BoolTensor<B, D> {
        self.cmp(other, CmpOp::Eq)
    }

    /// `cond ? a : b`, broadcast together.
    #[track_caller]
    pub fn where_cond(cond: &BoolTensor<B, D>, a: &Self, b: &Self) -> Self {
        let s = check::broadcast("where", &a.shape(), &b.shape());
        check::broadcast("where", &cond.shape(), &s);
        wrap_int(B::int_where(
            cond.prim.clone(),
            a.prim.clone(),
            b.prim.clone(),
        ))
    }

    #[track_caller]
    pub fn sum_dim(&self, dim: usize) -> Self {
        check::dim("sum_dim", &self.shape(), dim);
        wrap_int(B::int_sum_dim(self.prim.clone(), dim))
    }

    #[track_caller]
    pub fn cumsum(&self, dim: usize) -> Self {
        check::dim("cumsum", &self.shape(), dim);
        wrap_int(B::int_cumsum(self.prim.clone(), dim))
    }

    #[track_caller]
    pub fn gather(&self, dim: usize, idx: &IntTensor<B, D>) -> Self {
        check::gather("gather", &self.shape(), dim, &idx.shape());
        wrap_int(B::int_gather(self.prim.clone(), dim, idx.prim.clone()))
    }

    #[track_caller]
    pub fn index_select(&self, dim: usize, idx: &IntTensor<B, 1>) -> Self {
        check::dim("index_select", &self.shape(), dim);
        wrap_int(B::int_index_select(
            self.prim.clone(),
            dim,
            idx.prim.clone(),
        ))
    }

    pub fn float(&self) -> Tensor<B, D> {
        wrap(B::int_to_float(self.prim.clone()))
    }

    pub fn bool(&self) -> BoolTensor<B, D> {
        wrap_bool(B::int_to_bool(self.prim.clone()))
    }
}

impl<B: Backend> IntTensor<B, 1> {
    /// `[start, start + 1, .., end - 1]`.
    pub fn arange(range: Range<i64>, device: &B::Device) -> Self {
        let v: Vec<i64> = range.collect();
        let n = v.len();
        Self::from_vec(v, [n], device)
    }
}
