//! Float tensor layout ops: reshape, permute, slice, cat, expand and their conveniences.

use super::{check, wrap, Tensor};
use crate::backend::Backend;
use std::ops::Range;

impl<B: Backend, const D: usize> Tensor<B, D> {
    /// Reshape to rank `D2` with the same element count. One dim may be `usize::MAX` meaning
    /// "infer" (like -1 in PyTorch).
    #[track_caller]
    pub fn reshape<const D2: usize>(&self, shape: [usize; D2]) -> Tensor<B, D2> {
        let from = self.shape();
        let shape = infer_shape("reshape", &from, shape);
        check::reshape("reshape", &from, &shape);
        wrap(B::float_reshape(self.prim.clone(), &shape))
    }

    /// Output dim `i` is input dim `perm[i]`.
    #[track_caller]
    pub fn permute(&self, perm: [usize; D]) -> Self {
        check::permutation("permute", &self.shape(), &perm);
        wrap(B::float_permute(self.prim.clone(), &perm))
    }

    /// Swaps two dims.
    #[track_caller]
    pub fn swap_dims(&self, a: usize, b: usize) -> Self {
        let s = self.shape();
        check::dim("swap_dims", &s, a);
        check::dim("swap_dims", &s, b);
        let mut perm = [0usize; D];
        for (i, p) in perm.iter_mut().enumerate() {
            *p = i;
        }
        perm.swap(a, b);
        self.permute(perm)
    }

    /// Swaps the last two dims.
    #[track_caller]
    pub fn transpose(&self) -> Self {
        assert!(
            D >= 2,
            "transpose: needs rank >= 2, got shape {:?}",
            self.dims()
        );
        self.swap_dims(D - 2, D - 1)
    }

    /// Inserts a dim of size 1 at `dim` (`D2 == D + 1`).
    #[track_caller]
    pub fn unsqueeze_dim<const D2: usize>(&self, dim: usize) -> Tensor<B, D2> {
        assert!(
            D2 == D + 1,
            "unsqueeze_dim: output rank {D2} must be {}",
            D + 1
        );
        assert!(
            dim <= D,
            "unsqueeze_dim: dim {dim} out of range for shape {:?}",
            self.dims()
        );
        let mut s = self.shape();
        s.insert(dim, 1);
        wrap(B::float_reshape(self.prim.clone(), &s))
    }

    /// Prepends a dim of size 1 (`D2 == D + 1`).
    #[track_caller]
    pub fn unsqueeze<const D2: usize>(&self) -> Tensor<B, D2> {
        self.unsqueeze_dim(0)
    }

    /// Removes dim `dim`, which must have size 1 (`D2 == D - 1`).
    #[track_caller]
    pub fn squeeze<const D2: usize>(&self, dim: usize) -> Tensor<B, D2> {
        let mut s = self.shape();
        check::dim("squeeze", &s, dim);
        assert!(D2 + 1 == D, "squeeze: output rank {D2} must be {}", D - 1);
        assert!(
            s[dim] == 1,
            "squeeze: dim {dim} of shape {s:?} has size {}, expected 1",
            s[dim]
        );
        s.remove(dim);
        wrap(B::float_reshape(self.prim.clone(), &s))
    }

    /// Merges dims `start..=end` into one (`D2 == D - (end - start)`).
    #[track_caller]
    pub fn flatten<const D2: usize>(&self, start: usize, end: usize) -> Tensor<B, D2> {
        let s = self.shape();
        assert!(
            start <= end && end < D,
            "flatten: dims {start}..={end} invalid for shape {s:?}"
        );
        assert!(
            D2 == D - (end - start),
            "flatten: output rank {D2} must be {}",
            D - (end - start)
        );
        let mut out: Vec<usize> = s[..start].to_vec();
        out.push(s[start..=end].iter().product());
        out.extend_from_slice(&s[end + 1..]);
        wrap(B::float_reshape(self.prim.clone(), &out))
    }

    /// The region given by one range per leading dim (missing trailing dims are taken whole).
    #[track_caller]
    pub fn slice(&self, ranges: &[Range<usize>]) -> Self {
        let r = check::ranges("slice", &self.shape(), ranges);
        wrap(B::float_slice(self.prim.clone(), &r))
    }

    /// `len` entries from `start` along `dim`.
    #[track_caller]
    pub fn narrow(&self, dim: usize, start: usize, len: usize) -> Self {
        let s = self.shape();
        check::dim("narrow", &s, dim);
        let mut r: Vec<Range<usize>> = s.iter().map(|&n| 0..n).collect();
        r[dim] = start..start + len;
        self.slice(&r)
    }

    /// A copy with the region `ranges` replaced by `values`.
    #[track_caller]
    pub fn slice_assign(&self, ranges: &[Range<usize>], values: &Self) -> Self {
        let r = check::ranges("slice_assign", &self.shape(), ranges);
        let region: Vec<usize> = r.iter().map(|r| r.end - r.start).collect();
        check::same_shape("slice_assign (region vs values)", &region, &values.shape());
        wrap(B::float_slice_assign(
            self.prim.clone(),
            &r,
            values.prim.clone(),
        ))
    }

    /// Concatenation along `dim`.
    #[track_caller]
    pub fn cat(tensors: &[Self], dim: usize) -> Self {
        let shapes: Vec<Vec<usize>> = tensors.iter().map(|t| t.shape()).collect();
        check::cat("cat", &shapes, dim);
        wrap(B::float_cat(
            tensors.iter().map(|t| t.prim.clone()).collect(),
            dim,
        ))
    }

    /// Stacks along a new dim `dim` (`D2 == D + 1`).
    #[track_caller]
    pub fn stack<const D2: usize>(tensors: &[Self], dim: usize) -> Tensor<B, D2> {
        let parts: Vec<Tensor<B, D2>> = tensors.iter().map(|t| t.unsqueeze_dim(dim)).collect();
        Tensor::cat(&parts, dim)
    }

    /// Broadcast to `shape` (dims of size 1 repeat).
    #[track_caller]
    pub fn expand(&self, shape: [usize; D]) -> Self {
        check::broadcast_to("expand", &self.shape(), &shape);
        wrap(B::float_expand(self.prim.clone(), &shape))
    }

    /// Repeats the tensor `times` along `dim`.
    #[track_caller]
    pub fn repeat_dim(&self, dim: usize, times: usize) -> Self {
        let parts = vec![self.clone(); times];
        Self::cat(&parts, dim)
    }
}

/// Replaces a single `usize::MAX` entry by the size that keeps the element count.
#[track_caller]
pub(crate) fn infer_shape<const D2: usize>(
    op: &str,
    from: &[usize],
    shape: [usize; D2],
) -> Vec<usize> {
    let unknown: Vec<usize> = (0..D2).filter(|&i| shape[i] == usize::MAX).collect();
    let mut s = shape.to_vec();
    match unknown.len() {
        0 => {}
        1 => {
            let known: usize = s.iter().filter(|&&v| v != usize::MAX).product();
            let total: usize = from.iter().product();
            if known == 0 || !total.is_multiple_of(known) {
                panic!("{op}: cannot infer a dim reshaping {from:?} to {shape:?}");
            }
            s[unknown[0]] = total / known;
        }
        _ => panic!("{op}: more than one inferred dim in {shape:?}"),
    }
    s
}
