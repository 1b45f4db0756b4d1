//! Layout kernels, generic over the element type: permute, slice, slice_assign, cat, expand.

use crate::elementwise::gather_strided;
use crate::strided::{broadcast_strides, Plan};
use crate::tensor::CpuTensor;
use ptr_core::shape::strides;
use std::ops::Range;

pub trait Elem: Copy + Send + Sync + Default + 'static {}
impl<T: Copy + Send + Sync + Default + 'static> Elem for T {}

pub fn reshape<T: Elem>(x: CpuTensor<T>, shape: &[usize]) -> CpuTensor<T> {
    x.with_shape(shape.to_vec())
}

pub fn permute<T: Elem>(x: CpuTensor<T>, perm: &[usize]) -> CpuTensor<T> {
    if perm.iter().enumerate().all(|(i, &p)| i == p) {
        return x;
    }
    let st = strides(&x.shape);
    let shape: Vec<usize> = perm.iter().map(|&p| x.shape[p]).collect();
    let pst: Vec<usize> = perm.iter().map(|&p| st[p]).collect();
    CpuTensor::new(gather_strided(x.data(), &shape, pst, 0), shape)
}

pub fn slice<T: Elem>(x: CpuTensor<T>, ranges: &[Range<usize>]) -> CpuTensor<T> {
    let shape: Vec<usize> = ranges.iter().map(|r| r.end - r.start).collect();
    if shape == x.shape {
        return x;
    }
    let st = strides(&x.shape);
    let base: usize = ranges.iter().zip(&st).map(|(r, s)| r.start * s).sum();
    if shape.contains(&0) {
        return CpuTensor::new(Vec::new(), shape);
    }
    CpuTensor::new(gather_strided(x.data(), &shape, st, base), shape)
}

pub fn slice_assign<T: Elem>(
    x: CpuTensor<T>,
    ranges: &[Range<usize>],
    values: &CpuTensor<T>,
) -> CpuTensor<T> {
    let region: Vec<usize> = ranges.iter().map(|r| r.end - r.start).collect();
    let shape = x.shape.clone();
    let st = strides(&shape);
    let base: usize = ranges.iter().zip(&st).map(|(r, s)| r.start * s).sum();
    let mut data = x.into_vec();
    if region.iter().product::<usize>() == 0 {
        return CpuTensor::new(data, shape);
    }
    let plan = Plan::new(&region, [st], [base]);
    let v = values.data();
    plan.segments(0, v.len(), |pos, offs, len, s| {
        if s[0] == 1 {
            data[offs[0]..offs[0] + len].copy_from_slice(&v[pos..pos + len]);
        } else {
            for i in 0..len {
                data[offs[0] + i * s[0]] = v[pos + i];
            }
        }
    });
    CpuTensor::new(data, shape)
}

pub fn cat<T: Elem>(xs: Vec<CpuTensor<T>>, dim: usize) -> CpuTensor<T> {
    let mut shape = xs[0].shape.clone();
    shape[dim] = xs.iter().map(|t| t.shape[dim]).sum();
    let outer: usize = shape[..dim].iter().product();
    let inner: usize = shape[dim + 1..].iter().product();
    let row = shape[dim] * inner;
    let mut out = crate::alloc::filled(outer * row, T::default());
    let mut off = 0;
    for t in &xs {
        let chunk = t.shape[dim] * inner;
        let d = t.data();
        for o in 0..outer {
            out[o * row + off..o * row + off + chunk]
                .copy_from_slice(&d[o * chunk..(o + 1) * chunk]);
        }
        off += chunk;
    }
    CpuTensor::new(out, shape)
}

pub fn expand<T: Elem>(x: CpuTensor<T>, shape: &[usize]) -> CpuTensor<T> {
    if x.shape == shape {
        return x;
    }
    let st = broadcast_strides(&x.shape, shape);
    if shape.contains(&0) {
        return CpuTensor::new(Vec::new(), shape.to_vec());
    }
    CpuTensor::new(gather_strided(x.data(), shape, st, 0), shape.to_vec())
}
