//! GEMM strategy comparison on faer (developer tool): faer's own threading vs a 2-way row split.
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use std::time::Instant;

fn med(mut f: impl FnMut()) -> f64 {
    for _ in 0..2 {
        f();
    }
    let mut t: Vec<f64> = (0..7)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(|a, b| a.partial_cmp(b).unwrap());
    t[3]
}

fn main() {
    for (m, k, n) in [
        (1024usize, 1024usize, 1024usize),
        (256, 256, 256),
        (4096, 256, 768),
        (4096, 1024, 256),
        (4096, 256, 1024),
    ] {
        let a: Vec<f32> = (0..m * k).map(|i| (i % 7) as f32 * 0.1).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i % 5) as f32 * 0.1).collect();
        let mut c = vec![0f32; m * n];
        let reps = (1usize << 31) / (m * n * k) + 1;
        let fl = 2.0 * (m * n * k) as f64 * reps as f64 / 1e9;
        let run = |c: &mut [f32], rows: std::ops::Range<usize>, p: Par| {
            let am = MatRef::from_row_major_slice(&a[rows.start * k..rows.end * k], rows.len(), k);
            let bm = MatRef::from_row_major_slice(&b, k, n);
            let cm = MatMut::from_row_major_slice_mut(c, rows.len(), n);
            matmul(cm, Accum::Replace, am, bm, 1.0, p);
        };
        let t_par = med(|| {
            for _ in 0..reps {
                run(&mut c, 0..m, Par::rayon(0))
            }
        });
        let t_seq = med(|| {
            for _ in 0..reps {
                run(&mut c, 0..m, Par::Seq)
            }
        });
        let t_split = med(|| {
            for _ in 0..reps {
                let (c0, c1) = c.split_at_mut(m / 2 * n);
                rayon::join(
                    || run(c0, 0..m / 2, Par::Seq),
                    || run(c1, m / 2..m, Par::Seq),
                );
            }
        });
        println!(
            "{m}x{k}x{n}: faer-par {:.0}  seq(1 thread) {:.0}  split2 {:.0} GFLOP/s",
            fl / t_par,
            fl / t_seq,
            fl / t_split
        );
    }
}
