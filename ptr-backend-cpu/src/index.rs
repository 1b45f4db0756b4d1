//! Indexing kernels: gather, scatter_add and index_select along a dim. Indices out of range panic
//! naming the op, the index and the dim size (they are programming errors).

use crate::strided::Plan;
use crate::tensor::CpuTensor;
use ptr_core::shape::strides;

#[track_caller]
fn check_index(op: &str, i: i64, n: usize) -> usize {
    if i < 0 || i as usize >= n {
        panic!("{op}: index {i} out of range for a dim of size {n}");
    }
    i as usize
}

/// Plan that walks `idx`'s shape reading `x` with `x`'s strides, `dim`'s stride set to 0
/// (the index supplies it).
fn plan_for<T>(x: &CpuTensor<T>, idx_shape: &[usize], dim: usize) -> (Plan<2>, usize) {
    let mut xs = strides(&x.shape);
    let dstride = xs[dim];
    xs[dim] = 0;
    (
        Plan::new(idx_shape, [xs, strides(idx_shape)], [0, 0]),
        dstride,
    )
}

pub fn gather<T: Copy + Default + Send + Sync>(
    x: &CpuTensor<T>,
    dim: usize,
    idx: &CpuTensor<i64>,
) -> CpuTensor<T> {
    let n = idx.numel();
    let mut out = crate::alloc::filled(n, T::default());
    if n > 0 {
        let (plan, ds) = plan_for(x, &idx.shape, dim);
        let (xd, id) = (x.data(), idx.data());
        let size = x.shape[dim];
        plan.segments(0, n, |pos, offs, len, st| {
            for i in 0..len {
                let j = check_index("gather", id[offs[1] + i * st[1]], size);
                out[pos + i] = xd[offs[0] + i * st[0] + j * ds];
            }
        });
    }
    CpuTensor::new(out, idx.shape.clone())
}

pub fn scatter_add<T: Copy + Default + Send + Sync + std::ops::AddAssign>(
    x: CpuTensor<T>,
    dim: usize,
    idx: &CpuTensor<i64>,
    src: &CpuTensor<T>,
) -> CpuTensor<T> {
    let shape = x.shape.clone();
    let n = idx.numel();
    let (plan, ds) = plan_for(&x, &idx.shape, dim);
    let size = shape[dim];
    let mut data = x.into_vec();
    if n > 0 {
        let (id, sd) = (idx.data(), src.data());
        plan.segments(0, n, |pos, offs, len, st| {
            for i in 0..len {
                let j = check_index("scatter_add", id[offs[1] + i * st[1]], size);
                data[offs[0] + i * st[0] + j * ds] += sd[pos + i];
            }
        });
    }
    CpuTensor::new(data, shape)
}

pub fn index_select<T: Copy + Default + Send + Sync>(
    x: &CpuTensor<T>,
    dim: usize,
    idx: &CpuTensor<i64>,
) -> CpuTensor<T> {
    let mut shape = x.shape.clone();
    let size = shape[dim];
    let k = idx.numel();
    shape[dim] = k;
    let outer: usize = shape[..dim].iter().product();
    let inner: usize = shape[dim + 1..].iter().product();
    let mut out = crate::alloc::filled(outer * k * inner, T::default());
    let xd = x.data();
    for o in 0..outer {
        for (j, &i) in idx.data().iter().enumerate() {
            let i = check_index("index_select", i, size);
            let src = &xd[(o * size + i) * inner..(o * size + i + 1) * inner];
            out[(o * k + j) * inner..(o * k + j + 1) * inner].copy_from_slice(src);
        }
    }
    CpuTensor::new(out, shape)
}
