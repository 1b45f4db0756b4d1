//! Quick wgpu timings (an indication, not the project benchmark, which is `examples/bench.rs` of
//! ptr-examples): square matmul GFLOP/s and a post-norm encoder layer's forward and backward ms.
//! Prints one JSON object. `cargo run -p ptr-backend-wgpu --example wgpu_bench [--quick]`.

#[path = "../tests/common/encoder.rs"]
mod encoder;

use encoder::{forward, host_params, inputs, loss, Dims};
use ptr_backend_wgpu::{adapter_name, try_init, WgpuBackend as W, WgpuDevice};
use ptr_core::autodiff::Autodiff;
use ptr_core::backend::Backend;
use std::time::Instant;

/// Median seconds of `reps` runs of `f` after one warm-up (each run ends with `sync`).
fn time(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    W::sync(&WgpuDevice);
    let mut ts: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            W::sync(&WgpuDevice);
            t.elapsed().as_secs_f64()
        })
        .collect();
    ts.sort_by(f64::total_cmp);
    ts[ts.len() / 2]
}

fn main() {
    if let Err(e) = try_init() {
        eprintln!("{e}");
        std::process::exit(2);
    }
    let quick = std::env::args().any(|a| a == "--quick");
    let mut fields = vec![format!("\"adapter\": {:?}", adapter_name())];
    for n in [256usize, 1024] {
        let a = W::float_full(&[n, n], 0.5, &WgpuDevice);
        let b = W::float_full(&[n, n], 0.25, &WgpuDevice);
        let reps = if n <= 256 { 10 } else { 3 };
        let s = time(reps, || {
            let _ = W::float_matmul(a.clone(), b.clone());
        });
        let gflops = 2.0 * (n as f64).powi(3) / s / 1e9;
        fields.push(format!("\"matmul_{n}_gflops\": {gflops:.2}"));
    }
    let dims = if quick {
        Dims {
            b: 2,
            n: 32,
            d: 64,
            h: 4,
            ff: 128,
        }
    } else {
        Dims {
            b: 4,
            n: 128,
            d: 256,
            h: 8,
            ff: 1024,
        }
    };
    let p = host_params(dims, 7);
    let t = inputs::<W>(&p, &WgpuDevice);
    let fwd = time(5, || {
        let _ = forward(dims, &t);
    });
    let mut ta = inputs::<Autodiff<W>>(&p, &WgpuDevice);
    ta.x = ta.x.clone().require_grad();
    ta.w = ta.w.iter().map(|w| w.clone().require_grad()).collect();
    let fwd_bwd = time(5, || {
        let y = forward(dims, &ta);
        let _ = loss(&y, &ta).backward();
    });
    fields.push(format!("\"encoder_dims\": \"{dims:?}\""));
    fields.push(format!("\"encoder_fwd_ms\": {:.2}", fwd * 1e3));
    fields.push(format!("\"encoder_fwd_bwd_ms\": {:.2}", fwd_bwd * 1e3));
    println!("{{{}}}", fields.join(", "));
}
