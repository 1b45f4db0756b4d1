//! Local (k-nearest-neighbour) attention, MTR's encoder attention (`reference/mtr.md` section
//! 2.3): neighbour lists by 3-D distance within each sample (padded tokens excluded, the token
//! itself included), and a gather-based attention over them whose cost is linear in the number of
//! tokens (`b * n * k * d`), instead of the `n^2` of dense attention.

use super::dropout::Dropout;
use crate::backend::Backend;
use crate::tensor::{BoolTensor, IntTensor, Tensor};

/// For every token of `pos [b, n, c]` (c = 3 in MTR), the indices `[b, n, k]` of its `k` nearest
/// valid tokens of the same sample by Euclidean distance over all `c` coordinates, nearest first
/// (ties: lower index first, so a valid token is its own first neighbour); `-1` where there are
/// fewer than `k` valid tokens, and a row of `-1` for an invalid token. The positions are read
/// to the host once and searched with a uniform grid ([`knn_grid`]), which is linear in the
/// number of tokens for road-scene layouts; distances are exact differences in f64 (MTR's CUDA
/// kernel also uses direct differences, not the `|a|^2 - 2ab + |b|^2` expansion).
#[track_caller]
pub fn knn_neighbours<B: Backend>(
    pos: &Tensor<B, 3>,
    valid: &BoolTensor<B, 2>,
    k: usize,
) -> IntTensor<B, 3> {
    let [b, n, c] = pos.dims();
    assert_eq!(
        valid.dims(),
        [b, n],
        "knn_neighbours: valid {:?} vs positions {:?}",
        valid.dims(),
        pos.dims()
    );
    let idx = knn_grid(&pos.to_vec_f64(), &valid.to_vec(), b, n, c, k);
    IntTensor::from_vec(idx, [b, n, k], &pos.device())
}

/// Host kernel of [`knn_neighbours`]: `pos` row-major `[b, n, c]`, `valid [b, n]`; returns
/// `[b, n, k]` indices local to each sample (`-1` = none). Tokens are bucketed on a square grid
/// over the first two coordinates with about `k / 2` tokens per cell; each query scans rings of
/// cells outwards until the ring's lower distance bound exceeds its current k-th distance.
pub fn knn_grid(pos: &[f64], valid: &[bool], b: usize, n: usize, c: usize, k: usize) -> Vec<i64> {
    assert!(
        pos.len() == b * n * c && valid.len() == b * n,
        "knn_grid: bad lengths"
    );
    let mut out = vec![-1i64; b * n * k];
    if k == 0 {
        return out;
    }
    let g2 = c.min(2);
    for s in 0..b {
        let p = |i: usize| &pos[(s * n + i) * c..(s * n + i + 1) * c];
        let members: Vec<usize> = (0..n).filter(|&i| valid[s * n + i]).collect();
        let m = members.len();
        if m == 0 {
            continue;
        }
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for &i in &members {
            for a in 0..g2 {
                lo[a] = lo[a].min(p(i)[a]);
                hi[a] = hi[a].max(p(i)[a]);
            }
        }
        let extent = (0..g2).map(|a| hi[a] - lo[a]).fold(0.0f64, f64::max);
        let cells = (m / (k / 2).max(1)).max(1);
        let g = if extent > 0.0 && extent.is_finite() {
            ((cells as f64).sqrt().ceil() as usize).clamp(1, 1024)
        } else {
            1
        };
        let cell = if g > 1 {
            extent / g as f64
        } else {
            f64::INFINITY
        };
        let coord = |x: f64, a: usize| -> usize {
            if g == 1 {
                0
            } else {
                (((x - lo[a]) / cell) as usize).min(g - 1)
            }
        };
        let cell_of = |i: usize| -> (usize, usize) {
            let q = p(i);
            let cx = coord(q[0], 0);
            let cy = if g2 > 1 { coord(q[1], 1) } else { 0 };
            (cx, cy)
        };
        let mut buckets: Vec<Vec<usize>> = vec![Vec::new(); g * g];
        for &i in &members {
            let (cx, cy) = cell_of(i);
            buckets[cy * g + cx].push(i);
        }
        let mut best: Vec<(f64, usize)> = Vec::with_capacity(k + 1);
        for &i in &members {
            best.clear();
            let (cx, cy) = cell_of(i);
            let qi = p(i);
            for r in 0..g {
                let (x0, x1) = (cx.saturating_sub(r), (cx + r).min(g - 1));
                let (y0, y1) = (cy.saturating_sub(r), (cy + r).min(g - 1));
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        let on_ring = x + r == cx || x == cx + r || y + r == cy || y == cy + r;
                        if !on_ring {
                            continue;
                        }
                        for &j in &buckets[y * g + x] {
                            let d: f64 = qi.iter().zip(p(j)).map(|(a, b)| (a - b) * (a - b)).sum();
                            let key = (d, j);
                            if best.len() == k && key >= best[k - 1] {
                                continue;
                            }
                            let at = best.partition_point(|e| *e < key);
                            best.insert(at, key);
                            best.truncate(k);
                        }
                    }
                }
                // Tokens in rings beyond r lie at least r cells away in x or y.
                let bound = r as f64 * cell;
                if best.len() == k && best[k - 1].0 <= bound * bound {
                    break;
                }
            }
            let row = &mut out[(s * n + i) * k..(s * n + i + 1) * k];
            for (slot, &(_, j)) in row.iter_mut().zip(&best) {
                *slot = j as i64;
            }
        }
    }
    out
}

/// Attention of each query `q [b, n, h, e]` over the keys/values `k [b, m, h, e]`,
/// `v [b, m, h, ev]` at rows `index [b, n, K]` of its own sample (`-1` = no key): returns
/// `[b, n, h, ev]`. Softmax over the K gathered keys of `scale * q.k`; a query with no key gives
/// zeros. One fused op (`float_gather_attention`, its own backward rule); with active dropout
/// (training, p > 0) the dropout's scaled keep mask `[b, n, K, h]` multiplies the weights
/// inside it, so training never materialises the gathered `[b, n, K, h, e]` keys and values.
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
    let [bv, mv, hv, _] = v.dims();
    let [bi, ni, kk] = index.dims();
    assert!(
        b == bk && b == bv && b == bi && n == ni && h == hk && h == hv && e == ek && m == mv,
        "gather_attention: q {:?}, k {:?}, v {:?}, index {:?} are incompatible",
        q.dims(),
        k.dims(),
        v.dims(),
        index.dims()
    );
    let drop: Option<Tensor<B, 4>> = dropout.keep_mask([b, n, kk, h], &q.device());
    Tensor::from_primitive(B::float_gather_attention(
        q.primitive().clone(),
        k.primitive().clone(),
        v.primitive().clone(),
        index.primitive().clone(),
        scale,
        drop.map(|d| d.into_primitive()),
    ))
}
