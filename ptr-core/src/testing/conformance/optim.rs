//! Conformance of the optimiser primitives: `float_adamw_update` over three steps against an f64
//! host AdamW (PyTorch's formula, `optim::adamw`) and against the trait's composite, with shared
//! moments (the update must not write through a buffer that someone else holds); and
//! `float_sum_squares` against the host sum, on an empty and a multi-chunk tensor.

use super::{close, close_prim, host, rnd, ten};
use crate::backend::Backend;
use crate::optim::adamw::composite_update;
use crate::optim::AdamWHyper;
use crate::testing::reference::Host;

pub fn optimiser_check<B: Backend>(dev: &B::Device) {
    let n = 1000;
    let p0 = rnd(&[n], 401, -1.0, 1.0);
    let grads: Vec<Host> = (0..3).map(|s| rnd(&[n], 402 + s, -2.0, 2.0)).collect();
    let (mut hp, mut hm, mut hv) = (p0.data.clone(), vec![0.0; n], vec![0.0; n]);
    let mut p = ten::<B, 1>(&p0, dev).into_primitive();
    let mut m = ten::<B, 1>(&Host::new(vec![0.0; n], &[n]), dev).into_primitive();
    let mut v = m.clone();
    for (s, g) in grads.iter().enumerate() {
        let h = AdamWHyper {
            lr: 0.01,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.01,
            step: s as u64 + 1,
        };
        let (decay, step, bc2) = h.factors();
        for i in 0..n {
            hm[i] = h.beta1 * hm[i] + (1.0 - h.beta1) * g.data[i];
            hv[i] = h.beta2 * hv[i] + (1.0 - h.beta2) * g.data[i] * g.data[i];
            hp[i] = hp[i] * decay - step * hm[i] / (hv[i].sqrt() * bc2 + h.eps);
        }
        let gp = ten::<B, 1>(g, dev).into_primitive();
        // Keep a clone of the moments alive: a fused in-place update must copy, not overwrite.
        let (m_keep, v_keep) = (m.clone(), v.clone());
        let want = composite_update::<B>(p.clone(), gp.clone(), m.clone(), v.clone(), &h);
        let got = B::float_adamw_update(p, gp, m, v, &h);
        close_prim::<B>("adamw_update p vs composite", &got.0, &want.0);
        close_prim::<B>("adamw_update m vs composite", &got.1, &want.1);
        close_prim::<B>("adamw_update v vs composite", &got.2, &want.2);
        let as_host = |t: &B::FloatPrim| {
            host::<B, 1>(&crate::tensor::Tensor::<B, 1>::from_primitive(t.clone()))
        };
        close::<B>(
            "adamw_update p",
            &as_host(&got.0),
            &Host::new(hp.clone(), &[n]),
        );
        close::<B>(
            "adamw_update m",
            &as_host(&got.1),
            &Host::new(hm.clone(), &[n]),
        );
        close::<B>(
            "adamw_update v",
            &as_host(&got.2),
            &Host::new(hv.clone(), &[n]),
        );
        if s == 0 {
            let zeros = Host::new(vec![0.0; n], &[n]);
            close::<B>(
                "adamw_update left a shared m alone",
                &as_host(&m_keep),
                &zeros,
            );
            close::<B>(
                "adamw_update left a shared v alone",
                &as_host(&v_keep),
                &zeros,
            );
        }
        (p, m, v) = got;
    }
    for len in [0usize, 40_000] {
        let x = rnd(&[len], 410, -3.0, 3.0);
        let want: f64 = x.data.iter().map(|v| v * v).sum();
        let got = B::float_sum_squares(ten::<B, 1>(&x, dev).into_primitive());
        close::<B>(
            "sum_squares",
            &host::<B, 1>(&crate::tensor::Tensor::<B, 1>::from_primitive(got)),
            &Host::new(vec![want], &[1]),
        );
    }
}
