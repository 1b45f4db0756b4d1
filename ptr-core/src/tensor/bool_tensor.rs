//! Bool tensor ops: creation, host transfer, layout, logic, casts.

use super::float_layout::infer_shape;
use super::{check, wrap, wrap_bool, wrap_int, BoolTensor, IntTensor, Tensor};
use crate::backend::Backend;
use crate::ops::BoolBinaryOp;
use std::ops::Range;

impl<B: Backend, const D: usize> BoolTensor<B, D> {
    #[track_caller]
    pub fn from_vec(data: Vec<bool>, shape: [usize; D], device: &B::Device) -> Self {
        let n: usize = shape.iter().product();
        if data.len() != n {
            panic!(
                "BoolTensor::from_vec: {} values given for shape {shape:?} ({n} elements)",
                data.len()
            );
        }
        wrap_bool(B::bool_from_vec(data, &shape, device))
    }

    pub fn full(shape: [usize; D], value: bool, device: &B::Device) -> Self {
        let n: usize = shape.iter().product();
        Self::from_vec(vec![value; n], shape, device)
    }

    pub fn device(&self) -> B::Device {
        B::bool_device(&self.prim)
    }

    pub fn to_vec(&self) -> Vec<bool> {
        B::bool_to_vec(&self.prim)
    }

    #[track_caller]
    pub fn reshape<const D2: usize>(&self, shape: [usize; D2]) -> BoolTensor<B, D2> {
        let from = self.shape();
        let shape = infer_shape("reshape", &from, shape);
        check::reshape("reshape", &from, &shape);
        wrap_bool(B::bool_reshape(self.prim.clone(), &shape))
    }

    #[track_caller]
    pub fn permute(&self, perm: [usize; D]) -> Self {
        check::permutation("permute", &self.shape(), &perm);
        wrap_bool(B::bool_permute(self.prim.clone(), &perm))
    }

    #[track_caller]
    pub fn unsqueeze_dim<const D2: usize>(&self, dim: usize) -> BoolTensor<B, D2> {
        assert!(
            D2 == D + 1 && dim <= D,
            "unsqueeze_dim: dim {dim}, rank {D} -> {D2}"
        );
        let mut s = self.shape();
        s.insert(dim, 1);
        wrap_bool(B::bool_reshape(self.prim.clone(), &s))
    }

    #[track_caller]
    pub fn slice(&self, ranges: &[Range<usize>]) -> Self {
        let r = check::ranges("slice", &self.shape(), ranges);
        wrap_bool(B::bool_slice(self.prim.clone(), &r))
    }

    #[track_caller]
    pub fn cat(tensors: &[Self], dim: usize) -> Self {
        let shapes: Vec<Vec<usize>> = tensors.iter().map(|t| t.shape()).collect();
        check::cat("cat", &shapes, dim);
        wrap_bool(B::bool_cat(
            tensors.iter().map(|t| t.prim.clone()).collect(),
            dim,
        ))
    }

    #[track_caller]
    pub fn expand(&self, shape: [usize; D]) -> Self {
        check::broadcast_to("expand", &self.shape(), &shape);
        wrap_bool(B::bool_expand(self.prim.clone(), &shape))
    }

    pub fn not(&self) -> Self {
        wrap_bool(B::bool_not(self.prim.clone()))
    }

    #[track_caller]
    pub fn binary(&self, other: &Self, op: BoolBinaryOp) -> Self {
        check::broadcast("bool binary", &self.shape(), &other.shape());
        wrap_bool(B::bool_binary(self.prim.clone(), other.prim.clone(), op))
    }
    #[track_caller]
    pub fn and(&self, other: &Self) -> Self {
        self.binary(other, BoolBinaryOp::And)
    }
    #[track_caller]
    pub fn or(&self, other: &Self) -> Self {
        self.binary(other, BoolBinaryOp::Or)
    }

    pub fn int(&self) -> IntTensor<B, D> {
        wrap_int(B::bool_to_int(self.prim.clone()))
    }

    pub fn float(&self) -> Tensor<B, D> {
        wrap(B::bool_to_float(self.prim.clone()))
    }

    /// Whether any element is true.
    pub fn any(&self) -> bool {
        self.to_vec().into_iter().any(|b| b)
    }

    /// Whether every element is true.
    pub fn all(&self) -> bool {
        self.to_vec().into_iter().all(|b| b)
    }
}
