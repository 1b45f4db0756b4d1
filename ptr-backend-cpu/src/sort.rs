//! Sorting and top-k along a dim: each lane (all dims but `dim` fixed) is sorted stably by value
//! with ties kept in index order; NaN sorts as the largest value (PyTorch's convention).

use crate::tensor::CpuTensor;
use ptr_core::shape::split_at_dim;
use std::cmp::Ordering;

fn cmp_nan_last<T: PartialOrd>(a: &T, b: &T) -> Ordering {
    match a.partial_cmp(b) {
        Some(o) => o,
        #[allow(clippy::eq_op)]
        None => {
            let an = a != a;
            let bn = b != b;
            an.cmp(&bn)
        }
    }
}

/// Sorted values and indices of the first `k` of each lane (all of it for a full sort).
pub fn sort_k<T: Copy + Default + PartialOrd>(
    x: &CpuTensor<T>,
    dim: usize,
    k: usize,
    descending: bool,
) -> (CpuTensor<T>, CpuTensor<i64>) {
    let (outer, size, inner) = split_at_dim(&x.shape, dim);
    let mut shape = x.shape.clone();
    shape[dim] = k;
    let mut vals = vec![T::default(); outer * k * inner];
    let mut idxs = vec![0i64; outer * k * inner];
    let xd = x.data();
    let mut lane: Vec<(T, usize)> = Vec::with_capacity(size);
    for o in 0..outer {
        for j in 0..inner {
            lane.clear();
            lane.extend((0..size).map(|s| (xd[(o * size + s) * inner + j], s)));
            let cmp = |a: &(T, usize), b: &(T, usize)| {
                let c = cmp_nan_last(&a.0, &b.0);
                let c = if descending { c.reverse() } else { c };
                c.then(a.1.cmp(&b.1))
            };
            if k < size && k > 0 {
                lane.select_nth_unstable_by(k - 1, cmp);
                lane[..k].sort_unstable_by(cmp);
            } else {
                lane.sort_unstable_by(cmp);
            }
            for (r, &(v, s)) in lane.iter().take(k).enumerate() {
                vals[(o * k + r) * inner + j] = v;
                idxs[(o * k + r) * inner + j] = s as i64;
            }
        }
    }
    (
        CpuTensor::new(vals, shape.clone()),
        CpuTensor::new(idxs, shape),
    )
}
