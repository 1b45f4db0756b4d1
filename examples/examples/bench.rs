//! Performance benchmark (DESIGN.md section 11): prints ONE JSON object of timings.
//!
//! `cargo run --release -p ptr-examples --example bench [-- --only matmul|gemm|encoder|data|features|planning|gameformer|model]`
//!
//! Sections are listed in `SECTIONS`; each adds its keys to the shared JSON map, so other parts of
//! the project (data decode, features) add a section by appending a `(name, fn)` entry.
//! Timings are the median of 5 runs after 2 warm-ups. The encoder layer is PyTorch's post-norm
//! `TransformerEncoderLayer` (d 256, 8 heads, FFN 1024, ReLU, no dropout) written with plain tensor
//! ops: `x1 = LN1(src + MHA(src))`, `y = LN2(x1 + W2 relu(W1 x1))`; forward+backward is the
//! backward of `y.sum()` w.r.t. the input and every parameter. `examples/bench_reference.py` times
//! PyTorch on the same shapes.

/// The benchmarked backend, chosen by cargo feature: the CPU backend by default, wgpu with
/// `--features wgpu`.
#[cfg(not(feature = "wgpu"))]
type Fwd = ptr_backend_cpu::CpuBackend<f32>;
#[cfg(feature = "wgpu")]
type Fwd = ptr_backend_wgpu::WgpuBackend;
/// The same backend under autodiff, for forward+backward timings.
type Bwd = Autodiff<Fwd>;

/// Waits for queued device work so that GPU timings measure execution, not queueing.
fn sync() {
    Fwd::sync(&Default::default());
}
use ptr_core::prelude::*;
use ptr_core::testing::lcg_values;
use serde_json::{Map, Value};
use std::time::Instant;

type Section = (&'static str, fn(&mut Map<String, Value>));

const SECTIONS: &[Section] = &[
    ("matmul", bench_matmul),
    ("gemm", bench_gemm_shapes),
    ("encoder", bench_encoder),
    ("data", bench_data),
    ("features", bench_features),
    ("planning", bench_planning),
    ("gameformer", bench_gameformer),
    ("model", ptr_examples::bench_model::bench_model),
];

/// Inserts `(key, value)` pairs measured by a library bench function.
fn insert_all(out: &mut Map<String, Value>, pairs: Vec<(String, f64)>) {
    for (k, v) in pairs {
        out.insert(k, Value::from(v));
    }
}

/// WOMD decode and synthetic-world generation (`ptr_examples::bench_data`).
fn bench_data(out: &mut Map<String, Value>) {
    insert_all(out, ptr_examples::bench_data::bench_womd_decode());
    insert_all(out, ptr_examples::bench_data::bench_synth());
}

/// MTR featurisation of the shared real scenario (`ptr_examples::bench_features`).
fn bench_features(out: &mut Map<String, Value>) {
    insert_all(out, ptr_examples::bench_features::bench_mtr_features());
}

/// Tiny-MTR training throughput with and without reachable lanes
/// (`ptr_examples::bench_planning`).
fn bench_planning(out: &mut Map<String, Value>) {
    insert_all(
        out,
        ptr_examples::bench_planning::bench_planning_train::<Bwd>(),
    );
}

/// The official GameFormer's eval forward and training step at batch 4 on the fixture's real
/// scenario (`ptr_examples::bench_gameformer`).
fn bench_gameformer(out: &mut Map<String, Value>) {
    for (k, v) in ptr_examples::bench_gameformer::bench_gameformer::<Bwd>() {
        out.insert(k, v);
    }
}

const WARMUP: usize = 2;
const RUNS: usize = 5;

/// Median wall time in milliseconds of `RUNS` calls after `WARMUP` calls.
fn median_ms(mut f: impl FnMut()) -> f64 {
    for _ in 0..WARMUP {
        f();
    }
    let mut t: Vec<f64> = (0..RUNS)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(|a, b| a.partial_cmp(b).unwrap());
    t[RUNS / 2]
}

fn rand_tensor<B: Backend, const D: usize>(
    shape: [usize; D],
    seed: u64,
    scale: f64,
) -> Tensor<B, D> {
    let n = shape.iter().product();
    Tensor::from_vec(
        lcg_values(n, seed, -scale, scale),
        shape,
        &Default::default(),
    )
}

fn bench_matmul(out: &mut Map<String, Value>) {
    type B = Fwd;
    for n in [256usize, 1024] {
        let a = rand_tensor::<B, 2>([n, n], 1, 1.0);
        let b = rand_tensor::<B, 2>([n, n], 2, 1.0);
        // Repeat small products so one timed run lasts long enough to measure.
        let reps = if n <= 256 { 50 } else { 4 };
        let ms = median_ms(|| {
            for _ in 0..reps {
                std::hint::black_box(a.matmul(&b));
            }
            sync();
        }) / reps as f64;
        let gflops = 2.0 * (n as f64).powi(3) / (ms * 1e-3) / 1e9;
        out.insert(format!("matmul_{n}_gflops"), Value::from(round2(gflops)));
    }
}

/// The encoder layer's GEMMs at B8 N256 (2048 tokens): `(name, m, n, k, ta, tb)` with `A`
/// stored `[m, k]` (`[k, m]` when `ta`) and `B` `[k, n]` (`[n, k]` when `tb`): forward
/// `X @ W^T`, input gradient `dY @ W` and weight gradient `dY^T @ X`. Shared with
/// `bench_reference.py`.
const GEMM_SHAPES: &[(&str, usize, usize, usize, bool, bool)] = &[
    ("qkv_fwd", 2048, 768, 256, false, true),
    ("ffn2_fwd", 2048, 256, 1024, false, true),
    ("ffn1_dx", 2048, 256, 1024, false, false),
    ("qkv_dw", 768, 256, 2048, true, false),
    ("ffn2_dw", 256, 1024, 2048, true, false),
];

fn bench_gemm_shapes(out: &mut Map<String, Value>) {
    type B = Fwd;
    for &(name, m, n, k, ta, tb) in GEMM_SHAPES {
        let a = rand_tensor::<B, 2>(if ta { [k, m] } else { [m, k] }, 1, 1.0);
        let b = rand_tensor::<B, 2>(if tb { [n, k] } else { [k, n] }, 2, 1.0);
        let reps = 4;
        let ms = median_ms(|| {
            for _ in 0..reps {
                std::hint::black_box(a.matmul_t(&b, ta, tb));
            }
            sync();
        }) / reps as f64;
        let gflops = 2.0 * (m * n * k) as f64 / (ms * 1e-3) / 1e9;
        out.insert(format!("gemm_{name}_gflops"), Value::from(round2(gflops)));
    }
}

/// Parameters of one post-norm encoder layer (PyTorch layouts: Linear weight `[out, in]`).
struct Layer<B: Backend> {
    in_w: Tensor<B, 2>,
    in_b: Tensor<B, 1>,
    out_w: Tensor<B, 2>,
    out_b: Tensor<B, 1>,
    w1: Tensor<B, 2>,
    b1: Tensor<B, 1>,
    w2: Tensor<B, 2>,
    b2: Tensor<B, 1>,
    g1: Tensor<B, 1>,
    be1: Tensor<B, 1>,
    g2: Tensor<B, 1>,
    be2: Tensor<B, 1>,
    heads: usize,
}

impl<B: Backend> Layer<B> {
    fn new(d: usize, ffn: usize, heads: usize) -> Self {
        let s = |fan_in: usize| 1.0 / (fan_in as f64).sqrt();
        Layer {
            in_w: rand_tensor([3 * d, d], 10, s(d)),
            in_b: rand_tensor([3 * d], 11, 0.1),
            out_w: rand_tensor([d, d], 12, s(d)),
            out_b: rand_tensor([d], 13, 0.1),
            w1: rand_tensor([ffn, d], 14, s(d)),
            b1: rand_tensor([ffn], 15, 0.1),
            w2: rand_tensor([d, ffn], 16, s(ffn)),
            b2: rand_tensor([d], 17, 0.1),
            g1: Tensor::ones([d], &Default::default()),
            be1: Tensor::zeros([d], &Default::default()),
            g2: Tensor::ones([d], &Default::default()),
            be2: Tensor::zeros([d], &Default::default()),
            heads,
        }
    }

    /// `x [rows, in] @ W^T + b`.
    fn linear(x: &Tensor<B, 2>, w: &Tensor<B, 2>, b: &Tensor<B, 1>) -> Tensor<B, 2> {
        x.matmul_t(w, false, true) + b.unsqueeze::<2>()
    }

    fn forward(&self, src: &Tensor<B, 3>) -> Tensor<B, 3> {
        let [bs, n, d] = src.dims();
        let (h, dh) = (self.heads, d / self.heads);
        let x = src.reshape([bs * n, d]);
        let qkv = Self::linear(&x, &self.in_w, &self.in_b);
        let split = |i: usize| -> Tensor<B, 4> {
            qkv.narrow(1, i * d, d)
                .reshape([bs, n, h, dh])
                .permute([0, 2, 1, 3])
        };
        let (q, k, v) = (split(0), split(1), split(2));
        let a = attention(&q, &k, &v, Mask::None, None);
        let a = a.permute([0, 2, 1, 3]).reshape([bs * n, d]);
        let a = Self::linear(&a, &self.out_w, &self.out_b);
        let x1 = layer_norm(&(x + a), Some(&self.g1), Some(&self.be1), 1e-5);
        let f = Self::linear(
            &Self::linear(&x1, &self.w1, &self.b1).relu(),
            &self.w2,
            &self.b2,
        );
        let y = layer_norm(&(x1 + f), Some(&self.g2), Some(&self.be2), 1e-5);
        y.reshape([bs, n, d])
    }
}

impl<B: AutodiffBackend> Layer<B> {
    fn require_grad(self) -> Self {
        Layer {
            in_w: self.in_w.require_grad(),
            in_b: self.in_b.require_grad(),
            out_w: self.out_w.require_grad(),
            out_b: self.out_b.require_grad(),
            w1: self.w1.require_grad(),
            b1: self.b1.require_grad(),
            w2: self.w2.require_grad(),
            b2: self.b2.require_grad(),
            g1: self.g1.require_grad(),
            be1: self.be1.require_grad(),
            g2: self.g2.require_grad(),
            be2: self.be2.require_grad(),
            heads: self.heads,
        }
    }
}

/// Number of parameter tensors of a layer (for the gradient-count check).
const N_PARAMS: usize = 12;

fn bench_encoder(out: &mut Map<String, Value>) {
    let (d, heads, ffn) = (256, 8, 1024);
    for (bs, n) in [(8usize, 256usize), (4, 1024)] {
        let fwd_layer = Layer::<Fwd>::new(d, ffn, heads);
        let src = rand_tensor::<Fwd, 3>([bs, n, d], 3, 1.0);
        let fwd = median_ms(|| {
            std::hint::black_box(fwd_layer.forward(&src));
            sync();
        });
        out.insert(
            format!("encoder_layer_fwd_ms_B{bs}_N{n}_D{d}"),
            Value::from(round2(fwd)),
        );

        let layer = Layer::<Bwd>::new(d, ffn, heads).require_grad();
        let src = rand_tensor::<Bwd, 3>([bs, n, d], 3, 1.0).require_grad();
        let mut n_grads = 0;
        let fb = median_ms(|| {
            let grads = layer.forward(&src).sum().backward();
            n_grads = grads.len();
            sync();
        });
        assert_eq!(
            n_grads,
            N_PARAMS + 1,
            "every parameter and the input get a gradient"
        );
        out.insert(
            format!("encoder_layer_fwd_bwd_ms_B{bs}_N{n}_D{d}"),
            Value::from(round2(fb)),
        );
    }
}

fn round2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--model-child") {
        // One measurement of the `model` section in its own process (its peak RSS is the row's).
        match ptr_examples::bench_model::model_child::<Bwd>(&args[i + 1..]) {
            Ok(m) => println!("{}", Value::Object(m)),
            Err(e) => {
                eprintln!("bench --model-child: {e}");
                std::process::exit(2);
            }
        }
        return;
    }
    let only = args
        .iter()
        .position(|a| a == "--only")
        .and_then(|i| args.get(i + 1))
        .cloned();
    let mut out = Map::new();
    out.insert("backend".into(), Value::from(Fwd::name()));
    #[cfg(feature = "wgpu")]
    {
        if let Err(e) = ptr_backend_wgpu::try_init() {
            eprintln!("bench: {e}");
            std::process::exit(2);
        }
        out.insert(
            "adapter".into(),
            Value::from(ptr_backend_wgpu::adapter_name()),
        );
    }
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    out.insert("threads".into(), Value::from(threads));
    for (name, f) in SECTIONS {
        if only.as_deref().is_none_or(|o| o == *name) {
            f(&mut out);
        }
    }
    println!("{}", Value::Object(out));
}
