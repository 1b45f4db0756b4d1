//! Batched matmul with broadcast batch dims on `CpuFloat::gemm`. A batch that broadcasts the right
//! operand is folded into one tall GEMM (the Linear-layer case); otherwise small batches run in
//! parallel with sequential GEMMs and large ones one after another, each split over the pool.

use crate::element::CpuFloat;
use crate::strided::broadcast_strides;
use crate::tensor::CpuTensor;
use rayon::prelude::*;
use std::mem::MaybeUninit;

/// Below this many multiply-adds per GEMM, parallelise over the batch instead of inside the GEMM.
const SMALL_GEMM: usize = 1 << 18;

pub fn matmul<E: CpuFloat>(a: &CpuTensor<E>, b: &CpuTensor<E>, ta: bool, tb: bool) -> CpuTensor<E> {
    let r = a.shape.len();
    let (am, ak) = if ta {
        (a.shape[r - 1], a.shape[r - 2])
    } else {
        (a.shape[r - 2], a.shape[r - 1])
    };
    let (bk, bn) = if tb {
        (b.shape[r - 1], b.shape[r - 2])
    } else {
        (b.shape[r - 2], b.shape[r - 1])
    };
    debug_assert_eq!(ak, bk);
    let (m, k, n) = (am, ak, bn);
    let ab = &a.shape[..r - 2];
    let bb = &b.shape[..r - 2];
    let batch_shape = ptr_core::shape::broadcast_shapes(ab, bb)
        .expect("matmul: batch dims checked by the caller");
    let nb: usize = batch_shape.iter().product();
    let mut out_shape = batch_shape.clone();
    out_shape.push(m);
    out_shape.push(n);
    // Uninitialised: every GEMM below writes its whole block.
    let mut out: Vec<MaybeUninit<E>> = Vec::with_capacity(nb * m * n);
    out.resize_with(nb * m * n, MaybeUninit::uninit);
    if nb == 0 || m == 0 || n == 0 {
        return CpuTensor::new(Vec::new(), out_shape);
    }
    let b_batch: usize = bb.iter().product();
    let a_batch: usize = ab.iter().product();
    if b_batch == 1 && !ta && a_batch == nb {
        // [nb * m, k] @ [k, n]: one GEMM.
        E::gemm(&mut out, a.data(), b.data(), nb * m, n, k, false, tb, true);
        return CpuTensor::new(assume_init(out), out_shape);
    }
    let sa = broadcast_strides(ab, &batch_shape);
    let sb = broadcast_strides(bb, &batch_shape);
    let (a_mat, b_mat) = (m * k, k * n);
    let offsets: Vec<(usize, usize)> = (0..nb)
        .map(|i| {
            let mut rem = i;
            let (mut oa, mut ob) = (0, 0);
            for d in (0..batch_shape.len()).rev() {
                let idx = rem % batch_shape[d];
                rem /= batch_shape[d];
                oa += idx * sa[d];
                ob += idx * sb[d];
            }
            (oa * a_mat, ob * b_mat)
        })
        .collect();
    let (ad, bd) = (a.data(), b.data());
    if nb > 1 && m * n * k < SMALL_GEMM {
        out.par_chunks_mut(m * n)
            .zip(offsets.par_iter())
            .for_each(|(c, &(oa, ob))| {
                E::gemm(
                    c,
                    &ad[oa..oa + a_mat],
                    &bd[ob..ob + b_mat],
                    m,
                    n,
                    k,
                    ta,
                    tb,
                    false,
                );
            });
    } else {
        for (c, &(oa, ob)) in out.chunks_mut(m * n).zip(offsets.iter()) {
            E::gemm(
                c,
                &ad[oa..oa + a_mat],
                &bd[ob..ob + b_mat],
                m,
                n,
                k,
                ta,
                tb,
                true,
            );
        }
    }
    CpuTensor::new(assume_init(out), out_shape)
}

/// The output vector once every element has been written.
fn assume_init<E>(v: Vec<MaybeUninit<E>>) -> Vec<E> {
    let mut v = std::mem::ManuallyDrop::new(v);
    // SAFETY: same allocation, length and capacity; `MaybeUninit<E>` has `E`'s layout, and the
    // caller wrote every element (the GEMMs write their whole output).
    unsafe { Vec::from_raw_parts(v.as_mut_ptr().cast::<E>(), v.len(), v.capacity()) }
}
