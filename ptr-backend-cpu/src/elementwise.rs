//! Elementwise kernels: maps (in place when the buffer is unshared) and broadcasting zips over one,
//! two or three operands. Large outputs are split across rayon threads; small ones stay serial
//! (below `PAR_MIN` elements the thread hand-off costs more than it saves). Each serial chunk runs
//! through `simd::dispatch!`, so the loops are vectorised with AVX-512/AVX2 where available.

use crate::simd;
use crate::strided::{broadcast_strides, Plan};
use crate::tensor::CpuTensor;
use rayon::prelude::*;

/// Outputs smaller than this run on the calling thread.
pub const PAR_MIN: usize = 1 << 15;
/// Chunk size of parallel elementwise work.
pub const CHUNK: usize = 1 << 13;

/// `f` over every element, reusing `x`'s buffer when it is the only reference.
pub fn map_same<T: Copy + Send + Sync + Default>(
    mut x: CpuTensor<T>,
    f: impl Fn(T) -> T + Sync + Send,
) -> CpuTensor<T> {
    if let Some(buf) = x.try_mut() {
        if buf.len() >= PAR_MIN {
            buf.par_chunks_mut(CHUNK)
                .for_each(|c| simd::dispatch!(map_in_place(c, &f)));
        } else {
            simd::dispatch!(map_in_place(buf, &f));
        }
        return x;
    }
    let shape = x.shape.clone();
    CpuTensor::new(map(x.data(), f), shape)
}

#[inline(always)]
fn map_in_place<T: Copy>(x: &mut [T], f: &impl Fn(T) -> T) {
    x.iter_mut().for_each(|v| *v = f(*v));
}

#[inline(always)]
fn map_into<T: Copy, O: Copy>(o: &mut [O], x: &[T], f: &impl Fn(T) -> O) {
    o.iter_mut().zip(x).for_each(|(o, &i)| *o = f(i));
}

/// `f` over every element into a new buffer.
pub fn map<T: Copy + Send + Sync, O: Copy + Send + Sync + Default>(
    x: &[T],
    f: impl Fn(T) -> O + Sync + Send,
) -> Vec<O> {
    let mut out = crate::alloc::filled(x.len(), O::default());
    if x.len() >= PAR_MIN {
        out.par_chunks_mut(CHUNK)
            .zip(x.par_chunks(CHUNK))
            .for_each(|(o, i)| simd::dispatch!(map_into(o, i, &f)));
    } else {
        simd::dispatch!(map_into(&mut out, x, &f));
    }
    out
}

/// Fills `out` (flat, contiguous, shape `plan.shape`) by segments, in parallel when large.
fn fill<O: Copy + Send + Sync, const N: usize>(
    out: &mut [O],
    plan: &Plan<N>,
    seg: impl Fn(&mut [O], [usize; N], [usize; N]) + Sync + Send,
) {
    let n = out.len();
    if n >= PAR_MIN {
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| simd::dispatch!(fill_chunk(chunk, c * CHUNK, plan, &seg)));
    } else {
        simd::dispatch!(fill_chunk(out, 0, plan, &seg));
    }
}

/// The segments of `out`, which holds the flat output range starting at `start`.
#[inline(always)]
fn fill_chunk<O, const N: usize>(
    out: &mut [O],
    start: usize,
    plan: &Plan<N>,
    seg: &impl Fn(&mut [O], [usize; N], [usize; N]),
) {
    plan.segments(start, start + out.len(), |pos, offs, len, st| {
        seg(&mut out[pos - start..pos - start + len], offs, st)
    });
}

#[inline(always)]
fn zip_row<A: Copy, B: Copy, O>(
    o: &mut [O],
    a: &[A],
    oa: usize,
    sa: usize,
    b: &[B],
    ob: usize,
    sb: usize,
    f: &impl Fn(A, B) -> O,
) {
    let n = o.len();
    match (sa, sb) {
        (1, 1) => {
            let (a, b) = (&a[oa..oa + n], &b[ob..ob + n]);
            for i in 0..n {
                o[i] = f(a[i], b[i]);
            }
        }
        (1, 0) => {
            let (a, bv) = (&a[oa..oa + n], b[ob]);
            for i in 0..n {
                o[i] = f(a[i], bv);
            }
        }
        (0, 1) => {
            let (av, b) = (a[oa], &b[ob..ob + n]);
            for i in 0..n {
                o[i] = f(av, b[i]);
            }
        }
        _ => {
            for (i, o) in o.iter_mut().enumerate() {
                *o = f(a[oa + i * sa], b[ob + i * sb]);
            }
        }
    }
}

/// Broadcasting `f(a, b)` into a new buffer of shape `out_shape`.
pub fn zip<A: Copy + Send + Sync, B: Copy + Send + Sync, O: Copy + Send + Sync + Default>(
    a: &CpuTensor<A>,
    b: &CpuTensor<B>,
    out_shape: &[usize],
    f: impl Fn(A, B) -> O + Sync + Send,
) -> CpuTensor<O> {
    let n: usize = out_shape.iter().product();
    let mut out = crate::alloc::filled(n, O::default());
    let plan = Plan::new(
        out_shape,
        [
            broadcast_strides(&a.shape, out_shape),
            broadcast_strides(&b.shape, out_shape),
        ],
        [0, 0],
    );
    let (ad, bd) = (a.data(), b.data());
    fill(&mut out, &plan, |o, offs, st| {
        zip_row(o, ad, offs[0], st[0], bd, offs[1], st[1], &f)
    });
    CpuTensor::new(out, out_shape.to_vec())
}

/// Broadcasting `f(a, b)` for same-typed inputs and output, writing into an unshared input buffer
/// of the output's shape when there is one.
pub fn zip_same<T: Copy + Send + Sync + Default>(
    mut a: CpuTensor<T>,
    mut b: CpuTensor<T>,
    out_shape: &[usize],
    f: impl Fn(T, T) -> T + Sync + Send,
) -> CpuTensor<T> {
    if a.shape == out_shape && b.shape == out_shape {
        if let Some(buf) = a.try_mut() {
            zip_into(buf, b.data(), &f);
            return a;
        }
        if let Some(buf) = b.try_mut() {
            zip_into(buf, a.data(), |y, x| f(x, y));
            return b;
        }
    }
    if a.shape == out_shape {
        if let Some(buf) = a.try_mut() {
            zip_broadcast_into(buf, out_shape, &b, &f);
            return a;
        }
    }
    if b.shape == out_shape {
        if let Some(buf) = b.try_mut() {
            zip_broadcast_into(buf, out_shape, &a, |y, x| f(x, y));
            return b;
        }
    }
    if a.shape == out_shape && b.numel() == 1 {
        let bv = b.data()[0];
        return map_same(a, move |x| f(x, bv));
    } else if b.shape == out_shape && a.numel() == 1 {
        let av = a.data()[0];
        return map_same(b, move |y| f(av, y));
    }
    zip(&a, &b, out_shape, f)
}

/// `dst[i] = f(dst[i], src'[i])` where `dst` has shape `shape` and `src` broadcasts to it (bias
/// rows, residual adds into an unshared buffer).
fn zip_broadcast_into<T: Copy + Send + Sync>(
    dst: &mut [T],
    shape: &[usize],
    src: &CpuTensor<T>,
    f: impl Fn(T, T) -> T + Sync + Send,
) {
    let plan = Plan::new(shape, [broadcast_strides(&src.shape, shape)], [0]);
    let sd = src.data();
    let seg = |o: &mut [T], offs: [usize; 1], st: [usize; 1]| {
        if st[0] == 1 {
            let s = &sd[offs[0]..offs[0] + o.len()];
            o.iter_mut().zip(s).for_each(|(d, &s)| *d = f(*d, s));
        } else if st[0] == 0 {
            let s = sd[offs[0]];
            o.iter_mut().for_each(|d| *d = f(*d, s));
        } else {
            for (i, d) in o.iter_mut().enumerate() {
                *d = f(*d, sd[offs[0] + i * st[0]]);
            }
        }
    };
    fill(dst, &plan, seg);
}

/// `dst[i] = f(dst[i], src[i])`.
fn zip_into<T: Copy + Send + Sync>(dst: &mut [T], src: &[T], f: impl Fn(T, T) -> T + Sync + Send) {
    if dst.len() >= PAR_MIN {
        dst.par_chunks_mut(CHUNK)
            .zip(src.par_chunks(CHUNK))
            .for_each(|(d, s)| simd::dispatch!(zip_into_serial(d, s, &f)));
    } else {
        simd::dispatch!(zip_into_serial(dst, src, &f));
    }
}

#[inline(always)]
fn zip_into_serial<T: Copy>(dst: &mut [T], src: &[T], f: &impl Fn(T, T) -> T) {
    dst.iter_mut().zip(src).for_each(|(d, &s)| *d = f(*d, s));
}

/// `x[i] = mask[i] ? value : x[i]` (same shapes).
pub fn mask_fill_in_place<T: Copy + Send + Sync>(x: &mut [T], mask: &[bool], value: T) {
    #[inline(always)]
    fn serial<T: Copy>(x: &mut [T], mask: &[bool], value: T) {
        x.iter_mut()
            .zip(mask)
            .for_each(|(v, &m)| *v = if m { value } else { *v });
    }
    if x.len() >= PAR_MIN {
        x.par_chunks_mut(CHUNK)
            .zip(mask.par_chunks(CHUNK))
            .for_each(|(x, m)| simd::dispatch!(serial(x, m, value)));
    } else {
        simd::dispatch!(serial(x, mask, value));
    }
}

/// Broadcasting `cond ? a : b`.
pub fn where3<T: Copy + Send + Sync + Default>(
    cond: &CpuTensor<bool>,
    a: &CpuTensor<T>,
    b: &CpuTensor<T>,
    out_shape: &[usize],
) -> CpuTensor<T> {
    let n: usize = out_shape.iter().product();
    let mut out = crate::alloc::filled(n, T::default());
    let plan = Plan::new(
        out_shape,
        [
            broadcast_strides(&cond.shape, out_shape),
            broadcast_strides(&a.shape, out_shape),
            broadcast_strides(&b.shape, out_shape),
        ],
        [0, 0, 0],
    );
    let (cd, ad, bd) = (cond.data(), a.data(), b.data());
    fill(&mut out, &plan, |o, offs, st| {
        for (i, o) in o.iter_mut().enumerate() {
            *o = if cd[offs[0] + i * st[0]] {
                ad[offs[1] + i * st[1]]
            } else {
                bd[offs[2] + i * st[2]]
            };
        }
    });
    CpuTensor::new(out, out_shape.to_vec())
}

/// A strided read of `x` into a new contiguous tensor of shape `shape` (permute, slice, expand).
pub fn gather_strided<T: Copy + Send + Sync + Default>(
    x: &[T],
    shape: &[usize],
    strides: Vec<usize>,
    base: usize,
) -> Vec<T> {
    let n: usize = shape.iter().product();
    let mut out = crate::alloc::filled(n, T::default());
    let plan = Plan::new(shape, [strides], [base]);
    fill(&mut out, &plan, |o, offs, st| {
        if st[0] == 1 {
            o.copy_from_slice(&x[offs[0]..offs[0] + o.len()]);
        } else {
            for (i, o) in o.iter_mut().enumerate() {
                *o = x[offs[0] + i * st[0]];
            }
        }
    });
    out
}
