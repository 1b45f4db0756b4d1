//! Float tensor reductions (keepdim), indexing (gather, scatter_add, index_select), sorting,
//! top-k and cumsum.

use super::{check, wrap, wrap_int, IntTensor, Tensor};
use crate::backend::Backend;

impl<B: Backend, const D: usize> Tensor<B, D> {
    /// Sum of all elements, shape `[1]`.
    pub fn sum(&self) -> Tensor<B, 1> {
        wrap(B::float_sum(self.prim.clone()))
    }

    /// Mean of all elements, shape `[1]`.
    pub fn mean(&self) -> Tensor<B, 1> {
        let n = self.numel();
        self.sum().div_scalar(n as f64)
    }

    /// Sum along `dim` (kept with size 1).
    #[track_caller]
    pub fn sum_dim(&self, dim: usize) -> Self {
        check::dim("sum_dim", &self.shape(), dim);
        wrap(B::float_sum_dim(self.prim.clone(), dim))
    }

    /// Mean along `dim` (kept with size 1).
    #[track_caller]
    pub fn mean_dim(&self, dim: usize) -> Self {
        check::dim("mean_dim", &self.shape(), dim);
        wrap(B::float_mean_dim(self.prim.clone(), dim))
    }

    /// Biased variance along `dim` (kept).
    #[track_caller]
    pub fn var_dim(&self, dim: usize) -> Self {
        let c = self.sub(&self.mean_dim(dim));
        c.mul(&c).mean_dim(dim)
    }

    /// Max along `dim` (kept).
    #[track_caller]
    pub fn max_dim(&self, dim: usize) -> Self {
        self.max_dim_with_indices(dim).0
    }

    /// Max along `dim` (kept) and the index of the first maximum.
    #[track_caller]
    pub fn max_dim_with_indices(&self, dim: usize) -> (Self, IntTensor<B, D>) {
        let s = self.shape();
        check::dim("max_dim", &s, dim);
        assert!(s[dim] > 0, "max_dim: dim {dim} of shape {s:?} is empty");
        let (v, i) = B::float_max_dim(self.prim.clone(), dim);
        (wrap(v), wrap_int(i))
    }

    /// Min along `dim` (kept).
    #[track_caller]
    pub fn min_dim(&self, dim: usize) -> Self {
        self.neg().max_dim(dim).neg()
    }

    /// Min along `dim` (kept) and the index of the first minimum.
    #[track_caller]
    pub fn min_dim_with_indices(&self, dim: usize) -> (Self, IntTensor<B, D>) {
        let (v, i) = self.neg().max_dim_with_indices(dim);
        (v.neg(), i)
    }

    /// Index of the first max along `dim` (kept).
    #[track_caller]
    pub fn argmax(&self, dim: usize) -> IntTensor<B, D> {
        self.max_dim_with_indices(dim).1
    }

    /// Index of the first min along `dim` (kept).
    #[track_caller]
    pub fn argmin(&self, dim: usize) -> IntTensor<B, D> {
        self.min_dim_with_indices(dim).1
    }

    /// Max of all elements, shape `[1]`.
    pub fn max(&self) -> Tensor<B, 1> {
        self.reshape([self.numel()]).max_dim(0)
    }

    /// Min of all elements, shape `[1]`.
    pub fn min(&self) -> Tensor<B, 1> {
        self.reshape([self.numel()]).min_dim(0)
    }

    /// `out[..][j][..] = self[..][idx[..][j][..]][..]` along `dim`; output has idx's shape.
    #[track_caller]
    pub fn gather(&self, dim: usize, idx: &IntTensor<B, D>) -> Self {
        check::gather("gather", &self.shape(), dim, &idx.shape());
        wrap(B::float_gather(self.prim.clone(), dim, idx.prim.clone()))
    }

    /// A copy with `src` added at positions `idx` along `dim` (idx and src have the same shape).
    #[track_caller]
    pub fn scatter_add(&self, dim: usize, idx: &IntTensor<B, D>, src: &Self) -> Self {
        check::gather("scatter_add", &self.shape(), dim, &idx.shape());
        check::same_shape("scatter_add (index vs source)", &idx.shape(), &src.shape());
        wrap(B::float_scatter_add(
            self.prim.clone(),
            dim,
            idx.prim.clone(),
            src.prim.clone(),
        ))
    }

    /// Entries `idx` along `dim`.
    #[track_caller]
    pub fn index_select(&self, dim: usize, idx: &IntTensor<B, 1>) -> Self {
        check::dim("index_select", &self.shape(), dim);
        wrap(B::float_index_select(
            self.prim.clone(),
            dim,
            idx.prim.clone(),
        ))
    }

    /// Stable sort along `dim`, with source indices.
    #[track_caller]
    pub fn sort(&self, dim: usize, descending: bool) -> (Self, IntTensor<B, D>) {
        check::dim("sort", &self.shape(), dim);
        let (v, i) = B::float_sort(self.prim.clone(), dim, descending);
        (wrap(v), wrap_int(i))
    }

    /// Indices that sort along `dim`.
    #[track_caller]
    pub fn argsort(&self, dim: usize, descending: bool) -> IntTensor<B, D> {
        self.sort(dim, descending).1
    }

    /// The `k` largest (`largest`) or smallest along `dim`, best first, with indices.
    #[track_caller]
    pub fn topk(&self, k: usize, dim: usize, largest: bool) -> (Self, IntTensor<B, D>) {
        let s = self.shape();
        check::dim("topk", &s, dim);
        assert!(
            k <= s[dim],
            "topk: k = {k} exceeds dim {dim} of shape {s:?}"
        );
        let (v, i) = B::float_topk(self.prim.clone(), k, dim, largest);
        (wrap(v), wrap_int(i))
    }

    /// Cumulative sum along `dim`.
    #[track_caller]
    pub fn cumsum(&self, dim: usize) -> Self {
        check::dim("cumsum", &self.shape(), dim);
        wrap(B::float_cumsum(self.prim.clone(), dim))
    }
}
