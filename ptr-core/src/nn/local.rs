//! Local (k-nearest-neighbour) attention, MTR's encoder attention (`reference/mtr.md` section
//! 2.3): neighbour lists by 3-D distance within each sample (padded tokens excluded, the token
//! itself included), and a gather-based attention over them whose cost is linear in the number of
//! tokens (`b * n * k * d`), instead of the `n^2` of dense attention.

use super::dropout::Dropout;
use crate::backend::Backend;
use crate::tensor::{knn, BoolTensor, IntTensor, Tensor};

/// For every token of `pos [b, n, c]` (c = 3 in MTR), the indices `[b, n, k]` of its `k` nearest
/// valid tokens of the same sample, nearest first (itself first when valid); `-1` where there are
/// fewer than `k` valid tokens, and a row of `-1` for an invalid token. Ties keep the lower index.
#[track_caller]
pub fn knn_neighbours<B: Backend>(
    pos: &Tensor<B, 3>,
    valid: &BoolTensor<B, 2>,
    k: usize,
) -> IntTensor<B, 3> {
    let [b, n, _] = pos.dims();
    assert_eq!(
        valid.dims(),
        [b, n],
        "knn_neighbours: valid {:?} vs positions {:?}",
        valid.dims(),
        pos.dims()
    );
    let device = pos.device();
    let kk = k.min(n);
    let pos = pos.detach();
    let (d2, idx) = knn(&pos, &pos, Some(valid), kk);
    let dead = d2
        .equal_elem(f64::INFINITY)
        .or(&valid.not().reshape([b, n, 1]).expand([b, n, kk]));
    let idx = IntTensor::where_cond(&dead, &IntTensor::full([b, n, kk], -1, &device), &idx);
    if kk == k {
        idx
    } else {
        IntTensor::cat(&[idx, IntTensor::full([b, n, k - kk], -1, &device)], 2)
    }
}

/// Attention of each query `q [b, n, h, e]` over the keys/values `k [b, m, h, e]`,
/// `v [b, m, h, ev]` at rows `index [b, n, K]` of its own sample (`-1` = no key): returns
/// `[b, n, h, ev]`. Softmax over the K gathered keys of `scale * q.k`; a query with no key gives
/// zeros. Dropout (training) on the weights.
#[track_caller]
pub fn gather_attention<B: Backend>(
    q: &Tensor<B, 4>,
    k: &Tensor<B, 4>,
    v: &Tensor<B, 4>,
    index: &IntTensor<B, 3>,
    scale: f64,
    dropout: &Dropout,
) -> Tensor<B, 4> {
    let [b, n, h, e] = q.dims();
    let [bk, m, hk, ek] = k.dims();
    let [bv, mv, hv, ev] = v.dims();
    let [bi, ni, kk] = index.dims();
    assert!(
        b == bk && b == bv && b == bi && n == ni && h == hk && h == hv && e == ek && m == mv,
        "gather_attention: q {:?}, k {:?}, v {:?}, index {:?} are incompatible",
        q.dims(),
        k.dims(),
        v.dims(),
        index.dims()
    );
    let device = q.device();
    let missing = index.cmp_scalar(0, crate::ops::CmpOp::Lt);
    let safe = IntTensor::where_cond(&missing, &IntTensor::zeros([b, n, kk], &device), index);
    let offsets: IntTensor<B, 3> = IntTensor::arange(0..b as i64, &device)
        .mul_scalar(m as i64)
        .reshape([b, 1, 1]);
    let rows: IntTensor<B, 1> = safe.add(&offsets).reshape([b * n * kk]);
    let kg: Tensor<B, 5> = k
        .reshape([b * m, h * e])
        .index_select(0, &rows)
        .reshape([b, n, kk, h, e]);
    let vg: Tensor<B, 5> = v
        .reshape([b * m, h * ev])
        .index_select(0, &rows)
        .reshape([b, n, kk, h, ev]);
    let scores = q
        .reshape([b, n, 1, h, e])
        .mul(&kg)
        .sum_dim(4)
        .mul_scalar(scale);
    let w = scores.masked_softmax(&missing.reshape([b, n, kk, 1, 1]), 2);
    let w = dropout.forward(&w);
    w.mul(&vg).sum_dim(2).reshape([b, n, h, ev])
}
