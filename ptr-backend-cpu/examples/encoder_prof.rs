//! Profiling harness for the CPU backend: the bench's post-norm encoder layer (d 256, 8 heads,
//! FFN 1024) forward+backward in a loop, without the rest of the workspace, for `perf record`.
//! `cargo run --release -p ptr-backend-cpu --example encoder_prof -- [B N ITERS [fwd]]`

use ptr_backend_cpu::CpuBackend;
use ptr_core::autodiff::Autodiff;
use ptr_core::prelude::*;
use ptr_core::testing::lcg_values;
use std::time::Instant;

type Fwd = CpuBackend<f32>;
type Bwd = Autodiff<Fwd>;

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

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let arg = |i: usize, d: usize| a.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let (bs, n, iters) = (arg(1, 4), arg(2, 1024), arg(3, 5));
    let fwd_only = a.get(4).is_some_and(|s| s == "fwd");
    let (d, heads, ffn) = (256, 8, 1024);
    let mut times = Vec::new();
    if fwd_only {
        let layer = Layer::<Fwd>::new(d, ffn, heads);
        let src = rand_tensor::<Fwd, 3>([bs, n, d], 3, 1.0);
        for _ in 0..iters {
            let s = Instant::now();
            std::hint::black_box(layer.forward(&src));
            times.push(s.elapsed().as_secs_f64() * 1e3);
        }
    } else {
        let layer = Layer::<Bwd>::new(d, ffn, heads).require_grad();
        let src = rand_tensor::<Bwd, 3>([bs, n, d], 3, 1.0).require_grad();
        for _ in 0..iters {
            let s = Instant::now();
            let g = layer.forward(&src).sum().backward();
            std::hint::black_box(g.len());
            times.push(s.elapsed().as_secs_f64() * 1e3);
        }
    }
    println!(
        "B{bs} N{n} {}: {:?} ms",
        if fwd_only { "fwd" } else { "fwd+bwd" },
        times
            .iter()
            .map(|t| (t * 10.0).round() / 10.0)
            .collect::<Vec<_>>()
    );
}
