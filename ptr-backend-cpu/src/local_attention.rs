//! Fused gather attention (MTR's local attention and its decoder's attention over collected map
//! polylines, `reference/mtr.md` section 2.3; the composite is `ptr_core::composite_local`):
//! scores from q and the indexed rows of k, masked softmax and the weighted sum of the indexed
//! rows of v, per `(query, head)`, without materialising the gathered `[b, n, K, h, e]` keys and
//! values. The backward recomputes the weights and scatter-accumulates into dk / dv; to avoid
//! races, each work unit (a sample, or a slice of one sample's queries when there are fewer
//! samples than threads) accumulates into its own per-sample buffers, summed afterwards.
//! Dropout enters as a given multiplier `drop [b, n, K, h]` of the weights, so training takes the
//! same kernels as evaluation.

use crate::backend::CpuBackend;
use crate::element::CpuFloat;
use crate::tensor::CpuTensor;
use rayon::prelude::*;

/// Shapes `(b, n, kk, m, h, e, ev)`: the core's shape check, plus the index range (the kernel
/// reads rows by index, where the composite's gather would check them itself).
#[track_caller]
fn dims<E: CpuFloat>(
    q: &CpuTensor<E>,
    k: &CpuTensor<E>,
    v: &CpuTensor<E>,
    index: &CpuTensor<i64>,
) -> (usize, usize, usize, usize, usize, usize, usize) {
    let d = ptr_core::composite_local::gather_attention_dims::<CpuBackend<E>>(q, k, v, index);
    let m = d.3;
    if let Some(&bad) = index.data().iter().find(|&&i| i < -1 || i >= m as i64) {
        panic!("gather_attention: index {bad} out of range for {m} keys (-1 = none)");
    }
    d
}

/// The dropout multiplier's data, checked to be `[b, n, K, h]`.
#[track_caller]
fn drop_data<E: CpuFloat>(drop: Option<&CpuTensor<E>>, want: [usize; 4]) -> Option<&[E]> {
    drop.map(|d| {
        assert_eq!(
            d.shape, want,
            "gather_attention: drop mask {:?} is not [b, n, K, h] = {want:?}",
            d.shape
        );
        d.data()
    })
}

/// `a . b` with 8 independent partial sums, so that the compiler can keep them in one SIMD
/// register (a single running sum is a serial dependency chain it may not reorder). Head widths
/// are 32 or 64 here: 9 % of the full MTR's training step was this loop before.
#[inline]
fn dot<E: CpuFloat>(a: &[E], b: &[E]) -> E {
    let n = a.len().min(b.len());
    let split = n - n % 8;
    let mut acc = [E::zero(); 8];
    for (x, y) in a[..split].chunks_exact(8).zip(b[..split].chunks_exact(8)) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (&x, &y) in a[split..n].iter().zip(&b[split..n]) {
        s += x * y;
    }
    s
}

/// Masked-softmax weights `w[j]` of one `(query, head hh)` over its `K` indexed keys (0 for
/// `-1`); all 0 when no key is valid. `qh` is the query's head slice, `kd` all keys, `base` the
/// first key row of the query's sample.
#[allow(clippy::too_many_arguments)]
#[inline]
fn weights<E: CpuFloat>(
    idx: &[i64],
    qh: &[E],
    scale: E,
    kd: &[E],
    base: usize,
    h: usize,
    hh: usize,
    w: &mut [E],
) {
    let e = qh.len();
    let mut mx = E::neg_infinity();
    for (&i, wj) in idx.iter().zip(w.iter_mut()) {
        if i < 0 {
            continue;
        }
        let kr = ((base + i as usize) * h + hh) * e;
        *wj = dot(qh, &kd[kr..kr + e]) * scale;
        if *wj > mx {
            mx = *wj;
        }
    }
    if mx == E::neg_infinity() {
        w.iter_mut().for_each(|x| *x = E::zero());
        return;
    }
    let mut s = E::zero();
    for (&i, wj) in idx.iter().zip(w.iter_mut()) {
        *wj = if i < 0 { E::zero() } else { (*wj - mx).exp() };
        s += *wj;
    }
    let inv = E::one() / s;
    w.iter_mut().for_each(|x| *x = *x * inv);
}

/// Forward: `[b, n, h, ev]`.
pub fn gather_attention<E: CpuFloat>(
    q: &CpuTensor<E>,
    k: &CpuTensor<E>,
    v: &CpuTensor<E>,
    index: &CpuTensor<i64>,
    scale: f64,
    drop: Option<&CpuTensor<E>>,
) -> CpuTensor<E> {
    let (b, n, kk, m, h, e, ev) = dims(q, k, v, index);
    let dd = drop_data(drop, [b, n, kk, h]);
    let mut out = vec![E::zero(); b * n * h * ev];
    if out.is_empty() {
        return CpuTensor::new(out, vec![b, n, h, ev]);
    }
    let scale = E::from_f64_lossy(scale);
    let (qd, kd, vd, id) = (q.data(), k.data(), v.data(), index.data());
    out.par_chunks_mut(h * ev).enumerate().for_each_init(
        || vec![E::zero(); kk],
        |w, (r, o)| {
            let s = r / n;
            let idx = &id[r * kk..(r + 1) * kk];
            for hh in 0..h {
                let qh = &qd[(r * h + hh) * e..(r * h + hh + 1) * e];
                weights(idx, qh, scale, kd, s * m, h, hh, w);
                if let Some(dd) = dd {
                    for (j, wj) in w.iter_mut().enumerate() {
                        *wj = *wj * dd[(r * kk + j) * h + hh];
                    }
                }
                let oh = &mut o[hh * ev..(hh + 1) * ev];
                for (&i, &wj) in idx.iter().zip(w.iter()) {
                    if i < 0 || wj == E::zero() {
                        continue;
                    }
                    let vr = ((s * m + i as usize) * h + hh) * ev;
                    for (oo, &vv) in oh.iter_mut().zip(&vd[vr..vr + ev]) {
                        *oo += wj * vv;
                    }
                }
            }
        },
    );
    CpuTensor::new(out, vec![b, n, h, ev])
}

/// Backward: `(dq, dk, dv)` for upstream `g [b, n, h, ev]`.
pub fn gather_attention_backward<E: CpuFloat>(
    q: &CpuTensor<E>,
    k: &CpuTensor<E>,
    v: &CpuTensor<E>,
    index: &CpuTensor<i64>,
    scale: f64,
    drop: Option<&CpuTensor<E>>,
    g: &CpuTensor<E>,
) -> (CpuTensor<E>, CpuTensor<E>, CpuTensor<E>) {
    let (b, n, kk, m, h, e, ev) = dims(q, k, v, index);
    let dd = drop_data(drop, [b, n, kk, h]);
    assert_eq!(
        g.shape,
        vec![b, n, h, ev],
        "gather_attention_backward: upstream {:?} vs output [b, n, h, ev] = {:?}",
        g.shape,
        [b, n, h, ev]
    );
    let scale_e = E::from_f64_lossy(scale);
    let (qd, kd, vd, id, gd) = (q.data(), k.data(), v.data(), index.data(), g.data());
    // Work units: (sample, query range); more than one per sample only when samples are few.
    let threads = rayon::current_num_threads().max(1);
    let per = if b == 0 {
        1
    } else {
        (2 * threads).div_ceil(b).clamp(1, n.max(1))
    };
    let units: Vec<(usize, usize, usize)> = (0..b)
        .flat_map(|s| (0..per).map(move |c| (s, n * c / per, n * (c + 1) / per)))
        .filter(|&(_, a, z)| z > a)
        .collect();
    struct Part<E> {
        s: usize,
        r0: usize,
        dq: Vec<E>,
        dk: Vec<E>,
        dv: Vec<E>,
    }
    let parts: Vec<Part<E>> = units
        .par_iter()
        .map(|&(s, a, z)| {
            let mut dq = vec![E::zero(); (z - a) * h * e];
            let mut dk = vec![E::zero(); m * h * e];
            let mut dv = vec![E::zero(); m * h * ev];
            let mut w = vec![E::zero(); kk];
            let mut dw = vec![E::zero(); kk];
            for i in a..z {
                let r = s * n + i;
                let idx = &id[r * kk..(r + 1) * kk];
                for hh in 0..h {
                    let qo = (r * h + hh) * e;
                    let qh = &qd[qo..qo + e];
                    let krow = |j: usize| ((s * m + idx[j] as usize) * h + hh) * e;
                    weights(idx, qh, scale_e, kd, s * m, h, hh, &mut w);
                    let go = (r * h + hh) * ev;
                    let gh = &gd[go..go + ev];
                    let mut wdw = E::zero();
                    for (j, &ij) in idx.iter().enumerate() {
                        if ij < 0 || w[j] == E::zero() {
                            dw[j] = E::zero();
                            continue;
                        }
                        let vr = ((s * m + ij as usize) * h + hh) * ev;
                        // The weight that reached v is w_j d_j (d_j = 1 without dropout).
                        let dj = dd.map_or(E::one(), |dd| dd[(r * kk + j) * h + hh]);
                        dw[j] = dot(gh, &vd[vr..vr + ev]) * dj;
                        wdw += w[j] * dw[j];
                        // dv[row] += w_j d_j g
                        let wj = w[j] * dj;
                        let lr = (ij as usize * h + hh) * ev;
                        for (d, &gg) in dv[lr..lr + ev].iter_mut().zip(gh) {
                            *d += wj * gg;
                        }
                    }
                    let dqh = &mut dq[((i - a) * h + hh) * e..((i - a) * h + hh + 1) * e];
                    for (j, &ij) in idx.iter().enumerate() {
                        if ij < 0 || w[j] == E::zero() {
                            continue;
                        }
                        let ds = w[j] * (dw[j] - wdw) * scale_e;
                        let kr = krow(j);
                        for (d, &kv) in dqh.iter_mut().zip(&kd[kr..kr + e]) {
                            *d += ds * kv;
                        }
                        let lr = (ij as usize * h + hh) * e;
                        for (d, &qv) in dk[lr..lr + e].iter_mut().zip(qh) {
                            *d += ds * qv;
                        }
                    }
                }
            }
            Part {
                s,
                r0: s * n + a,
                dq,
                dk,
                dv,
            }
        })
        .collect();
    let mut dq = vec![E::zero(); b * n * h * e];
    let mut dk = vec![E::zero(); b * m * h * e];
    let mut dv = vec![E::zero(); b * m * h * ev];
    for p in parts {
        let o = p.r0 * h * e;
        dq[o..o + p.dq.len()].copy_from_slice(&p.dq);
        let ko = p.s * m * h * e;
        for (d, x) in dk[ko..ko + p.dk.len()].iter_mut().zip(&p.dk) {
            *d += *x;
        }
        let vo = p.s * m * h * ev;
        for (d, x) in dv[vo..vo + p.dv.len()].iter_mut().zip(&p.dv) {
            *d += *x;
        }
    }
    (
        CpuTensor::new(dq, vec![b, n, h, e]),
        CpuTensor::new(dk, vec![b, m, h, e]),
        CpuTensor::new(dv, vec![b, m, h, ev]),
    )
}
