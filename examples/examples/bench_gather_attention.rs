//! Times MTR's gather attention (`ptr_core::nn::gather_attention`, `reference/mtr.md` 2.3) on the
//! CPU backend, forward + backward under autodiff: the fused kernel
//! (`Backend::float_gather_attention`) against the primitive composite (`composite_local`), at the
//! shapes of the `small` config (encoder local attention: 16 neighbours; decoder map
//! cross-attention: 96 collected polylines) and the `full` one (384 collected polylines).
//! Prints one JSON object of milliseconds per call (median of `--reps`).
//!
//! `cargo run --release -p ptr-examples --example bench_gather_attention`

use clap::Parser;
use ptr_backend_cpu::CpuBackend;
use ptr_core::composite_local;
use ptr_core::prelude::*;
use std::time::Instant;

type A = Autodiff<CpuBackend<f32>>;

#[derive(Parser)]
struct Args {
    #[arg(long, default_value_t = 5)]
    reps: usize,
}

/// `(name, b, n, m, K, h, e, ev)`.
const CASES: &[(&str, usize, usize, usize, usize, usize, usize, usize)] = &[
    ("small_encoder_k16", 32, 112, 112, 16, 4, 16, 16),
    ("small_decoder_map_k96", 32, 64, 64, 96, 4, 64, 32),
    ("full_decoder_map_k384", 8, 64, 768, 384, 8, 64, 32),
];

fn lcg(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) as f64 / (1u64 << 31) as f64 - 0.5) as f32
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let a = Args::parse();
    let dev = Default::default();
    let mut out = serde_json::Map::new();
    for &(name, b, n, m, kk, h, e, ev) in CASES {
        let q = Tensor::<A, 4>::from_vec(lcg(b * n * h * e, 1), [b, n, h, e], &dev).require_grad();
        let k = Tensor::<A, 4>::from_vec(lcg(b * m * h * e, 2), [b, m, h, e], &dev).require_grad();
        let v =
            Tensor::<A, 4>::from_vec(lcg(b * m * h * ev, 3), [b, m, h, ev], &dev).require_grad();
        // Neighbours: a deterministic spread over the rows, the last one missing.
        let idx: Vec<i64> = (0..b * n * kk)
            .map(|i| {
                if i % kk == kk - 1 {
                    -1
                } else {
                    ((i * 7919) % m) as i64
                }
            })
            .collect();
        let index = IntTensor::<A, 3>::from_vec(idx, [b, n, kk], &dev);
        let scale = 1.0 / (e as f64).sqrt();
        let time = |fused: bool| {
            let runs: Vec<f64> = (0..a.reps)
                .map(|_| {
                    let t = Instant::now();
                    let p = |x: &Tensor<A, 4>| x.primitive().clone();
                    let y = if fused {
                        A::float_gather_attention(
                            p(&q),
                            p(&k),
                            p(&v),
                            index.primitive().clone(),
                            scale,
                            None,
                        )
                    } else {
                        composite_local::gather_attention::<A>(
                            p(&q),
                            p(&k),
                            p(&v),
                            index.primitive().clone(),
                            scale,
                            None,
                        )
                    };
                    let y = Tensor::<A, 4>::from_primitive(y);
                    let g = y.sum().backward();
                    assert!(q.grad(&g).is_some() && k.grad(&g).is_some());
                    t.elapsed().as_secs_f64() * 1e3
                })
                .collect();
            median(runs)
        };
        let (c, f) = (time(false), time(true));
        out.insert(
            name.into(),
            serde_json::json!({"composite_ms": c, "fused_ms": f, "speedup": c / f}),
        );
    }
    println!("{}", serde_json::Value::Object(out));
}
