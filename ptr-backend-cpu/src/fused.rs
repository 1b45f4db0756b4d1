//! Fused row kernels: softmax (plain, masked, log), its backward, and layer norm forward and
//! backward. Each reads its input once per pass and writes its output once, instead of the five
//! to eight full-tensor passes of the composite versions. Autodiff pairs each with its own rule.

use crate::element::CpuFloat;
use crate::elementwise::PAR_MIN;
use crate::tensor::CpuTensor;
use ptr_core::shape::split_at_dim;
use rayon::prelude::*;

/// Applies `f(lane_in..., lane_out)` to every lane along `dim` of contiguous tensors; lanes with
/// `inner == 1` are contiguous rows, others are gathered into scratch buffers.
fn lanes<E: CpuFloat>(
    shape: &[usize],
    dim: usize,
    inputs: &[&[E]],
    out: &mut [E],
    f: impl Fn(&[&[E]], &mut [E]) + Sync + Send,
) {
    let (outer, size, inner) = split_at_dim(shape, dim);
    if size == 0 || outer * inner == 0 {
        return;
    }
    if inner == 1 {
        let run = |(r, o): (usize, &mut [E])| {
            let ins: Vec<&[E]> = inputs
                .iter()
                .map(|x| &x[r * size..(r + 1) * size])
                .collect();
            f(&ins, o);
        };
        if out.len() >= PAR_MIN {
            out.par_chunks_mut(size).enumerate().for_each(run);
        } else {
            out.chunks_mut(size).enumerate().for_each(run);
        }
        return;
    }
    let mut bufs: Vec<Vec<E>> = inputs.iter().map(|_| vec![E::zero(); size]).collect();
    let mut ob = crate::alloc::filled(size, E::zero());
    for o in 0..outer {
        for j in 0..inner {
            for (b, x) in bufs.iter_mut().zip(inputs) {
                for s in 0..size {
                    b[s] = x[(o * size + s) * inner + j];
                }
            }
            let ins: Vec<&[E]> = bufs.iter().map(|b| b.as_slice()).collect();
            f(&ins, &mut ob);
            for s in 0..size {
                out[(o * size + s) * inner + j] = ob[s];
            }
        }
    }
}

fn softmax_row<E: CpuFloat>(x: &[E], y: &mut [E]) {
    let m = x.iter().copied().fold(E::neg_infinity(), E::max);
    let mut s = E::zero();
    for (o, &v) in y.iter_mut().zip(x) {
        *o = (v - m).exp();
        s += *o;
    }
    let inv = E::one() / s;
    y.iter_mut().for_each(|v| *v = *v * inv);
}

pub fn softmax<E: CpuFloat>(x: &CpuTensor<E>, dim: usize) -> CpuTensor<E> {
    let mut out = crate::alloc::filled(x.numel(), E::zero());
    lanes(&x.shape, dim, &[x.data()], &mut out, |i, o| {
        softmax_row(i[0], o)
    });
    CpuTensor::new(out, x.shape.clone())
}

pub fn log_softmax<E: CpuFloat>(x: &CpuTensor<E>, dim: usize) -> CpuTensor<E> {
    let mut out = crate::alloc::filled(x.numel(), E::zero());
    lanes(&x.shape, dim, &[x.data()], &mut out, |i, o| {
        let x = i[0];
        let m = x.iter().copied().fold(E::neg_infinity(), E::max);
        let s: E = x.iter().map(|&v| (v - m).exp()).sum();
        let lse = m + s.ln();
        o.iter_mut().zip(x).for_each(|(o, &v)| *o = v - lse);
    });
    CpuTensor::new(out, x.shape.clone())
}

/// Softmax over entries where `mask` (as 0/1 floats, full shape) is 0; excluded entries and fully
/// excluded lanes give 0.
pub fn masked_softmax<E: CpuFloat>(x: &CpuTensor<E>, mask: &[E], dim: usize) -> CpuTensor<E> {
    let mut out = crate::alloc::filled(x.numel(), E::zero());
    lanes(&x.shape, dim, &[x.data(), mask], &mut out, |i, o| {
        let (x, m) = (i[0], i[1]);
        let mut mx = E::neg_infinity();
        for (&v, &k) in x.iter().zip(m) {
            if k == E::zero() && v > mx {
                mx = v;
            }
        }
        if mx == E::neg_infinity() {
            o.iter_mut().for_each(|v| *v = E::zero());
            return;
        }
        let mut s = E::zero();
        for ((o, &v), &k) in o.iter_mut().zip(x).zip(m) {
            *o = if k == E::zero() {
                (v - mx).exp()
            } else {
                E::zero()
            };
            s += *o;
        }
        let inv = if s > E::zero() {
            E::one() / s
        } else {
            E::zero()
        };
        o.iter_mut().for_each(|v| *v = *v * inv);
    });
    CpuTensor::new(out, x.shape.clone())
}

/// `y * (g - sum(g * y))` along `dim`.
pub fn softmax_backward<E: CpuFloat>(
    y: &CpuTensor<E>,
    g: &CpuTensor<E>,
    dim: usize,
) -> CpuTensor<E> {
    let mut out = crate::alloc::filled(y.numel(), E::zero());
    lanes(&y.shape, dim, &[y.data(), g.data()], &mut out, |i, o| {
        let (y, g) = (i[0], i[1]);
        let s: E = y.iter().zip(g).map(|(&a, &b)| a * b).sum();
        for ((o, &y), &g) in o.iter_mut().zip(y).zip(g) {
            *o = y * (g - s);
        }
    });
    CpuTensor::new(out, y.shape.clone())
}

/// Mean and 1/sqrt(var + eps) of a row (two passes, biased variance).
#[inline]
fn row_stats<E: CpuFloat>(x: &[E], eps: E) -> (E, E) {
    let n = E::from_f64_lossy(x.len() as f64);
    let mu = x.iter().copied().sum::<E>() / n;
    let var = x.iter().map(|&v| (v - mu) * (v - mu)).sum::<E>() / n;
    (mu, E::one() / (var + eps).sqrt())
}

pub fn layer_norm<E: CpuFloat>(
    x: &CpuTensor<E>,
    gamma: Option<&[E]>,
    beta: Option<&[E]>,
    eps: f64,
) -> CpuTensor<E> {
    let d = *x.shape.last().expect("layer_norm: rank >= 1");
    let mut out = crate::alloc::filled(x.numel(), E::zero());
    if d == 0 {
        return CpuTensor::new(out, x.shape.clone());
    }
    let eps = E::from_f64_lossy(eps);
    let xd = x.data();
    let run = |(r, o): (usize, &mut [E])| {
        let row = &xd[r * d..(r + 1) * d];
        let (mu, rstd) = row_stats(row, eps);
        for j in 0..d {
            let mut v = (row[j] - mu) * rstd;
            if let Some(g) = gamma {
                v = v * g[j];
            }
            if let Some(b) = beta {
                v += b[j];
            }
            o[j] = v;
        }
    };
    if out.len() >= PAR_MIN {
        out.par_chunks_mut(d).enumerate().for_each(run);
    } else {
        out.chunks_mut(d).enumerate().for_each(run);
    }
    CpuTensor::new(out, x.shape.clone())
}

/// `(dx, dgamma, dbeta)` of layer norm; dgamma/dbeta are summed over rows with per-thread partials.
pub fn layer_norm_backward<E: CpuFloat>(
    x: &CpuTensor<E>,
    gamma: Option<&[E]>,
    g: &CpuTensor<E>,
    eps: f64,
) -> (CpuTensor<E>, Option<Vec<E>>, Option<Vec<E>>) {
    let d = *x.shape.last().expect("layer_norm: rank >= 1");
    let mut dx = crate::alloc::filled(x.numel(), E::zero());
    if d == 0 {
        let z = gamma.map(|_| Vec::new());
        return (CpuTensor::new(dx, x.shape.clone()), z.clone(), z);
    }
    let eps = E::from_f64_lossy(eps);
    let (xd, gd) = (x.data(), g.data());
    let inv_d = E::one() / E::from_f64_lossy(d as f64);
    // One task per block of rows; each returns its dgamma and dbeta partial sums.
    let block = (PAR_MIN / d).max(1);
    let partials: Vec<(Vec<E>, Vec<E>)> = dx
        .par_chunks_mut(block * d)
        .enumerate()
        .map(|(bi, dxb)| {
            let mut dg = vec![E::zero(); if gamma.is_some() { d } else { 0 }];
            let mut db = vec![E::zero(); if gamma.is_some() { d } else { 0 }];
            let mut xhat = vec![E::zero(); d];
            let mut dxhat = vec![E::zero(); d];
            for (ri, o) in dxb.chunks_mut(d).enumerate() {
                let r = bi * block + ri;
                let row = &xd[r * d..(r + 1) * d];
                let gr = &gd[r * d..(r + 1) * d];
                let (mu, rstd) = row_stats(row, eps);
                let (mut m1, mut m2) = (E::zero(), E::zero());
                for j in 0..d {
                    xhat[j] = (row[j] - mu) * rstd;
                    dxhat[j] = match gamma {
                        Some(gm) => {
                            dg[j] += gr[j] * xhat[j];
                            db[j] += gr[j];
                            gr[j] * gm[j]
                        }
                        None => gr[j],
                    };
                    m1 += dxhat[j];
                    m2 += dxhat[j] * xhat[j];
                }
                m1 = m1 * inv_d;
                m2 = m2 * inv_d;
                for j in 0..d {
                    o[j] = rstd * (dxhat[j] - m1 - xhat[j] * m2);
                }
            }
            (dg, db)
        })
        .collect();
    let (dgamma, dbeta) = if gamma.is_some() {
        let mut dg = vec![E::zero(); d];
        let mut db = vec![E::zero(); d];
        for (pg, pb) in partials {
            for j in 0..d {
                dg[j] += pg[j];
                db[j] += pb[j];
            }
        }
        (Some(dg), Some(db))
    } else {
        (None, None)
    };
    (CpuTensor::new(dx, x.shape.clone()), dgamma, dbeta)
}
