//! Fused optimiser kernels: the AdamW update of one flat parameter in a single pass (the moments
//! updated in place when the optimiser holds the only reference), and the sum of squares of a
//! gradient for global-norm clipping without an `x * x` buffer. The composites they replace
//! (`ptr_core::optim::adamw::composite_update`, `sum(x * x)`) made ~14 full-size temporaries per
//! parameter per step: 0.3 s of the full MTR's step (65.8 M parameters) against the official
//! PyTorch's 0.17 s for clip + AdamW (issue 19). Arithmetic is in f64 per element, rounded once.

use crate::element::CpuFloat;
use crate::tensor::CpuTensor;
use ptr_core::optim::AdamWHyper;
use rayon::prelude::*;

/// Elements per rayon task.
const CHUNK: usize = 1 << 14;

/// A uniquely owned buffer of `t` (copied only when shared).
fn owned<E: CpuFloat>(t: CpuTensor<E>) -> (Vec<E>, Vec<usize>) {
    let shape = t.shape.clone();
    (t.into_vec(), shape)
}

/// `(p, m, v)` after one AdamW step (PyTorch's formula, `ptr_core::optim::adamw`).
#[track_caller]
pub fn adamw_update<E: CpuFloat>(
    p: CpuTensor<E>,
    g: &CpuTensor<E>,
    m: CpuTensor<E>,
    v: CpuTensor<E>,
    h: &AdamWHyper,
) -> (CpuTensor<E>, CpuTensor<E>, CpuTensor<E>) {
    let n = p.numel();
    assert!(
        g.numel() == n && m.numel() == n && v.numel() == n,
        "adamw_update: p {:?}, g {:?}, m {:?}, v {:?} differ in size",
        p.shape,
        g.shape,
        m.shape,
        v.shape
    );
    let (decay, step, bc2) = h.factors();
    let (b1, b2, eps) = (h.beta1, h.beta2, h.eps);
    let (mut pd, ps) = owned(p);
    let (mut md, ms) = owned(m);
    let (mut vd, vs) = owned(v);
    pd.par_chunks_mut(CHUNK)
        .zip(md.par_chunks_mut(CHUNK))
        .zip(vd.par_chunks_mut(CHUNK))
        .zip(g.data().par_chunks(CHUNK))
        .for_each(|(((pc, mc), vc), gc)| {
            for (((p, m), v), &g) in pc.iter_mut().zip(mc).zip(vc).zip(gc) {
                let g = g.to_f64_lossy();
                let mn = b1 * m.to_f64_lossy() + (1.0 - b1) * g;
                let vn = b2 * v.to_f64_lossy() + (1.0 - b2) * g * g;
                let mn_e = E::from_f64_lossy(mn);
                let vn_e = E::from_f64_lossy(vn);
                // The stored (rounded) moments, as the composite would use them.
                let denom = vn_e.to_f64_lossy().sqrt() * bc2 + eps;
                let pn = p.to_f64_lossy() * decay - step * mn_e.to_f64_lossy() / denom;
                *m = mn_e;
                *v = vn_e;
                *p = E::from_f64_lossy(pn);
            }
        });
    (
        CpuTensor::new(pd, ps),
        CpuTensor::new(md, ms),
        CpuTensor::new(vd, vs),
    )
}

/// `sum(x^2)` as a `[1]` tensor, accumulated in f64 per chunk.
pub fn sum_squares<E: CpuFloat>(x: &CpuTensor<E>) -> CpuTensor<E> {
    let s: f64 = x
        .data()
        .par_chunks(CHUNK)
        .map(|c| {
            c.iter()
                .map(|&v| {
                    let v = v.to_f64_lossy();
                    v * v
                })
                .sum::<f64>()
        })
        .sum();
    CpuTensor::new(vec![E::from_f64_lossy(s)], vec![1])
}
