//! Conformance of `float_gather_attention` and its backward (MTR's local attention,
//! `composite_local`): the backend's forward against an f64 host loop, and forward and backward
//! against the primitive composite, on indices with `-1` entries, repeated rows (the backward
//! must accumulate) and a query with no key at all (zeros, zero gradient), without and with a
//! dropout multiplier on the weights (zeros and 1 / (1 - p) entries). Tolerance: the
//! suite's `tolerance::<B::FloatElem>()` (a few ulps per op on values of order one).

use super::{close, close_prim, host, rnd, rounded, ten};
use crate::backend::Backend;
use crate::composite_local;
use crate::element::FloatElement as _;
use crate::tensor::{IntTensor, Tensor};
use crate::testing::reference::Host;

/// Host reference: `[b, n, h, ev]`; `drop [b, n, K, h]` multiplies the weights.
#[allow(clippy::too_many_arguments)]
fn reference(
    q: &Host,
    k: &Host,
    v: &Host,
    idx: &[i64],
    (b, n, kk, m, h, e, ev): (usize, usize, usize, usize, usize, usize, usize),
    scale: f64,
    drop: Option<&Host>,
) -> Host {
    let mut out = vec![0.0; b * n * h * ev];
    for s in 0..b {
        for i in 0..n {
            for hh in 0..h {
                let row = &idx[(s * n + i) * kk..(s * n + i + 1) * kk];
                let sc: Vec<Option<f64>> = row
                    .iter()
                    .map(|&j| {
                        (j >= 0).then(|| {
                            (0..e)
                                .map(|c| {
                                    q.data[((s * n + i) * h + hh) * e + c]
                                        * k.data[((s * m + j as usize) * h + hh) * e + c]
                                })
                                .sum::<f64>()
                                * scale
                        })
                    })
                    .collect();
                let mx = sc
                    .iter()
                    .flatten()
                    .copied()
                    .fold(f64::NEG_INFINITY, f64::max);
                if mx == f64::NEG_INFINITY {
                    continue;
                }
                let z: f64 = sc.iter().flatten().map(|x| (x - mx).exp()).sum();
                for (jj, (j, s_j)) in row.iter().zip(&sc).enumerate() {
                    let Some(x) = s_j else { continue };
                    let d = drop.map_or(1.0, |d| d.data[((s * n + i) * kk + jj) * h + hh]);
                    let w = (x - mx).exp() / z * d;
                    for c in 0..ev {
                        out[((s * n + i) * h + hh) * ev + c] +=
                            w * v.data[((s * m + *j as usize) * h + hh) * ev + c];
                    }
                }
            }
        }
    }
    Host::new(out, &[b, n, h, ev])
}

pub fn gather_attention_check<B: Backend>(dev: &B::Device) {
    let (b, n, kk, h) = (2, 3, 3, 2);
    // p = 0.5: every fourth weight dropped, the rest doubled.
    let drop: Vec<f64> = (0..b * n * kk * h)
        .map(|i| if i % 4 == 1 { 0.0 } else { 2.0 })
        .collect();
    check_with::<B>(dev, None);
    check_with::<B>(dev, Some(&Host::new(drop, &[b, n, kk, h])));
}

fn check_with<B: Backend>(dev: &B::Device, drop: Option<&Host>) {
    let (b, n, kk, m, h, e, ev) = (2, 3, 3, 4, 2, 3, 2);
    let qh = rounded::<B>(&rnd(&[b, n, h, e], 301, -1.5, 1.5));
    let kh = rounded::<B>(&rnd(&[b, m, h, e], 302, -1.5, 1.5));
    let vh = rounded::<B>(&rnd(&[b, m, h, ev], 303, -1.0, 1.0));
    let gh = rounded::<B>(&rnd(&[b, n, h, ev], 304, -1.0, 1.0));
    // Sample 0: a -1 entry, a repeated row, a query without keys; sample 1: a -1 and full rows.
    let idx: Vec<i64> = vec![0, 2, -1, 1, 1, 3, -1, -1, -1, 3, 0, 1, 2, -1, 0, 1, 2, 3];
    let q = ten::<B, 4>(&qh, dev);
    let k = ten::<B, 4>(&kh, dev);
    let v = ten::<B, 4>(&vh, dev);
    let g = ten::<B, 4>(&gh, dev);
    let index = IntTensor::<B, 3>::from_vec(idx.clone(), [b, n, kk], dev);
    let scale = 0.7;
    let p = |t: &Tensor<B, 4>| t.primitive().clone();
    let dp = || drop.map(|d| ten::<B, 4>(d, dev).into_primitive());
    let fused =
        B::float_gather_attention(p(&q), p(&k), p(&v), index.primitive().clone(), scale, dp());
    let want = reference(&qh, &kh, &vh, &idx, (b, n, kk, m, h, e, ev), scale, drop);
    close::<B>(
        "gather_attention",
        &host(&Tensor::<B, 4>::from_primitive(fused.clone())),
        &want,
    );
    let comp = composite_local::gather_attention::<B>(
        p(&q),
        p(&k),
        p(&v),
        index.primitive().clone(),
        scale,
        dp(),
    );
    close_prim::<B>("gather_attention composite", &fused, &comp);
    // The query without keys gives exact zeros.
    let out = B::float_to_vec(&fused);
    let row = (n - 1) * h * ev;
    assert!(
        out[row..row + h * ev]
            .iter()
            .all(|x| x.to_f64_lossy() == 0.0),
        "gather_attention: a query without keys must give zeros"
    );
    let (dq, dk, dv) = B::float_gather_attention_backward(
        p(&q),
        p(&k),
        p(&v),
        index.primitive().clone(),
        scale,
        dp(),
        p(&g),
    );
    let (cq, ck, cv) = composite_local::gather_attention_backward::<B>(
        p(&q),
        p(&k),
        p(&v),
        index.primitive().clone(),
        scale,
        dp(),
        p(&g),
    );
    close_prim::<B>("gather_attention_backward dq", &dq, &cq);
    close_prim::<B>("gather_attention_backward dk", &dk, &ck);
    close_prim::<B>("gather_attention_backward dv", &dv, &cv);
    // No gradient reaches the keyless query; key row 3 of sample 0 is used once, by query 1.
    let dqv = B::float_to_vec(&dq);
    let r = (n - 1) * h * e;
    assert!(
        dqv[r..r + h * e].iter().all(|x| x.to_f64_lossy() == 0.0),
        "gather_attention_backward: a query without keys must get zero gradient"
    );
}
