//! Reductions along one dim (keepdim): sum, max with argmax, cumsum. The tensor is viewed as
//! `[outer, size, inner]`; work is split over `outer` across threads when large.

use crate::elementwise::PAR_MIN;
use crate::tensor::CpuTensor;
use ptr_core::shape::split_at_dim;
use rayon::prelude::*;
use std::ops::AddAssign;

fn keep_shape(shape: &[usize], dim: usize) -> Vec<usize> {
    let mut s = shape.to_vec();
    s[dim] = 1;
    s
}

pub fn sum_dim<T: Copy + Default + Send + Sync + AddAssign>(
    x: &CpuTensor<T>,
    dim: usize,
) -> CpuTensor<T> {
    let (outer, size, inner) = split_at_dim(&x.shape, dim);
    let mut out = vec![T::default(); outer * inner];
    let xd = x.data();
    let work = |o: usize, dst: &mut [T]| {
        let src = &xd[o * size * inner..(o + 1) * size * inner];
        if inner == 1 {
            let mut acc = T::default();
            for &v in src {
                acc += v;
            }
            dst[0] = acc;
        } else {
            for k in 0..size {
                let row = &src[k * inner..(k + 1) * inner];
                for (d, &v) in dst.iter_mut().zip(row) {
                    *d += v;
                }
            }
        }
    };
    if inner > 0 {
        if xd.len() >= PAR_MIN && outer > 1 {
            out.par_chunks_mut(inner)
                .enumerate()
                .for_each(|(o, dst)| work(o, dst));
        } else {
            out.chunks_mut(inner)
                .enumerate()
                .for_each(|(o, dst)| work(o, dst));
        }
    }
    CpuTensor::new(out, keep_shape(&x.shape, dim))
}

/// Max along `dim` and the index of the first max (NaN propagates as the max, like PyTorch).
pub fn max_dim<T: Copy + Default + Send + Sync + PartialOrd>(
    x: &CpuTensor<T>,
    dim: usize,
) -> (CpuTensor<T>, CpuTensor<i64>) {
    let (outer, size, inner) = split_at_dim(&x.shape, dim);
    let mut vals = vec![T::default(); outer * inner];
    let mut idxs = vec![0i64; outer * inner];
    let xd = x.data();
    let work = |o: usize, (dv, di): (&mut [T], &mut [i64])| {
        let src = &xd[o * size * inner..(o + 1) * size * inner];
        dv.copy_from_slice(&src[..inner]);
        di.iter_mut().for_each(|i| *i = 0);
        for k in 1..size {
            let row = &src[k * inner..(k + 1) * inner];
            for j in 0..inner {
                let v = row[j];
                // `v != v` is NaN: the first NaN wins and stays.
                #[allow(clippy::eq_op)]
                let nan_cur = dv[j] != dv[j];
                #[allow(clippy::eq_op)]
                let nan_v = v != v;
                if !nan_cur && (v > dv[j] || nan_v) {
                    dv[j] = v;
                    di[j] = k as i64;
                }
            }
        }
    };
    if inner > 0 && size > 0 {
        if xd.len() >= PAR_MIN && outer > 1 {
            vals.par_chunks_mut(inner)
                .zip(idxs.par_chunks_mut(inner))
                .enumerate()
                .for_each(|(o, d)| work(o, d));
        } else {
            vals.chunks_mut(inner)
                .zip(idxs.chunks_mut(inner))
                .enumerate()
                .for_each(|(o, d)| work(o, d));
        }
    }
    let s = keep_shape(&x.shape, dim);
    (CpuTensor::new(vals, s.clone()), CpuTensor::new(idxs, s))
}

pub fn cumsum<T: Copy + Default + Send + Sync + AddAssign>(
    x: CpuTensor<T>,
    dim: usize,
) -> CpuTensor<T> {
    let (outer, size, inner) = split_at_dim(&x.shape, dim);
    let shape = x.shape.clone();
    let mut d = x.into_vec();
    if inner > 0 && size > 0 {
        let work = |block: &mut [T]| {
            for k in 1..size {
                let (prev, cur) = block.split_at_mut(k * inner);
                let prev = &prev[(k - 1) * inner..];
                for (c, &p) in cur[..inner].iter_mut().zip(prev) {
                    *c += p;
                }
            }
        };
        if d.len() >= PAR_MIN && outer > 1 {
            d.par_chunks_mut(size * inner).for_each(work);
        } else {
            d.chunks_mut(size * inner).for_each(work);
        }
    }
    CpuTensor::new(d, shape)
}
