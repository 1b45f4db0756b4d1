#!/usr/bin/env python3
"""PyTorch reference timings for examples/examples/bench.rs (developer tool, not a test dependency).

Same shapes and protocol as the Rust bench: 2 threads, f32, median of 5 runs after 2 warm-ups;
matmul n x n; post-norm TransformerEncoderLayer (d 256, 8 heads, FFN 1024, ReLU, no dropout),
forward and forward+backward of y.sum() w.r.t. the input and all parameters.
Usage: python3 examples/bench_reference.py [--only matmul|gemm|encoder]   (pip install torch)
"""
import json
import sys
import time

import torch

torch.set_num_threads(2)
WARMUP, RUNS = 2, 5


def median_ms(f):
    for _ in range(WARMUP):
        f()
    ts = []
    for _ in range(RUNS):
        s = time.perf_counter()
        f()
        ts.append((time.perf_counter() - s) * 1e3)
    return sorted(ts)[RUNS // 2]


def bench_matmul(out):
    for n in (256, 1024):
        a, b = torch.randn(n, n), torch.randn(n, n)
        reps = 50 if n <= 256 else 4

        def run():
            for _ in range(reps):
                torch.mm(a, b)

        ms = median_ms(run) / reps
        out[f"matmul_{n}_gflops"] = round(2 * n**3 / (ms * 1e-3) / 1e9, 2)


GEMM_SHAPES = [  # bench.rs GEMM_SHAPES: (name, m, n, k, ta, tb)
    ("qkv_fwd", 2048, 768, 256, False, True),
    ("ffn2_fwd", 2048, 256, 1024, False, True),
    ("ffn1_dx", 2048, 256, 1024, False, False),
    ("qkv_dw", 768, 256, 2048, True, False),
    ("ffn2_dw", 256, 1024, 2048, True, False),
]


def bench_gemm_shapes(out):
    for name, m, n, k, ta, tb in GEMM_SHAPES:
        a = torch.randn(k, m).t() if ta else torch.randn(m, k)
        b = torch.randn(n, k).t() if tb else torch.randn(k, n)
        reps = 4

        def run():
            for _ in range(reps):
                torch.mm(a, b)

        ms = median_ms(run) / reps
        out[f"gemm_{name}_gflops"] = round(2 * m * n * k / (ms * 1e-3) / 1e9, 2)


def bench_encoder(out):
    d, h, ffn = 256, 8, 1024
    for bs, n in ((8, 256), (4, 1024)):
        layer = torch.nn.TransformerEncoderLayer(d, h, ffn, dropout=0.0, activation="relu", batch_first=True)
        src = torch.randn(bs, n, d)
        with torch.no_grad():
            layer.eval()
            out[f"encoder_layer_fwd_ms_B{bs}_N{n}_D{d}"] = round(median_ms(lambda: layer(src)), 2)
        layer.train()
        srcg = src.clone().requires_grad_(True)

        def fb():
            layer.zero_grad(set_to_none=True)
            srcg.grad = None
            layer(srcg).sum().backward()

        out[f"encoder_layer_fwd_bwd_ms_B{bs}_N{n}_D{d}"] = round(median_ms(fb), 2)


SECTIONS = [("matmul", bench_matmul), ("gemm", bench_gemm_shapes), ("encoder", bench_encoder)]

if __name__ == "__main__":
    only = sys.argv[sys.argv.index("--only") + 1] if "--only" in sys.argv else None
    out = {"backend": f"torch-{torch.__version__}", "threads": torch.get_num_threads()}
    for name, f in SECTIONS:
        if only is None or only == name:
            f(out)
    print(json.dumps(out))
