//! Fused attention fwd+bwd throughput on the bench's shapes (developer tool): GFLOP/s counted as
//! the GEMM work (forward 2 GEMMs, backward 5 incl. the recomputed scores).
use ptr_backend_cpu::CpuBackend;
use ptr_core::backend::{AttnMask, Backend};
use ptr_core::testing::lcg_values;
use std::time::Instant;

type B = CpuBackend<f32>;

fn main() {
    for (b, n) in [(8usize, 256usize), (4, 1024)] {
        let (h, d) = (8, 32);
        let t = |seed| {
            B::float_from_vec(
                lcg_values(b * h * n * d, seed, -1.0, 1.0)
                    .into_iter()
                    .map(|v| v as f32)
                    .collect(),
                &[b, h, n, d],
                &Default::default(),
            )
        };
        let (q, k, v, g) = (t(1), t(2), t(3), t(4));
        let mut best = (f64::MAX, f64::MAX);
        for _ in 0..6 {
            let s = Instant::now();
            let y = B::float_attention(q.clone(), k.clone(), v.clone(), AttnMask::None, 0.17);
            let f = s.elapsed().as_secs_f64();
            std::hint::black_box(y);
            let s = Instant::now();
            let r = B::float_attention_backward(
                q.clone(),
                k.clone(),
                v.clone(),
                AttnMask::None,
                0.17,
                g.clone(),
            );
            let bw = s.elapsed().as_secs_f64();
            std::hint::black_box(r);
            best = (best.0.min(f), best.1.min(bw));
        }
        let gf = 2.0 * (b * h * n * n * d) as f64 / 1e9;
        println!(
            "B{b} N{n}: fwd {:.1} ms ({:.0} GFLOP/s), bwd {:.1} ms ({:.0} GFLOP/s)",
            best.0 * 1e3,
            2.0 * gf / best.0,
            best.1 * 1e3,
            5.0 * gf / best.1
        );
    }
}
