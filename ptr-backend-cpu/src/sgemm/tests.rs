//! The AVX-512 GEMM against a plain f64 triple loop over shapes that hit every edge: tile
//! remainders in `m` and `n`, several `KC` and `NC` blocks, transposed operands, strided
//! (`ld` > width) operands, `alpha` and accumulation. Without AVX-512 each test prints why it
//! skips, or fails under `PTR_REQUIRE_AVX512=1` (`crate::avx512_gate`).

use super::{available, sgemm, Operand};

/// Whether `test` runs here (see `crate::avx512_gate::runs`).
#[track_caller]
fn runs(test: &str) -> bool {
    crate::avx512_gate::runs(test, "the AVX-512 sgemm", available())
}

fn lcg(seed: &mut u64) -> f32 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 40) as f32 / (1u64 << 24) as f32) - 0.5
}

fn check(m: usize, n: usize, k: usize, ta: bool, tb: bool, pad: usize, accumulate: bool) {
    check_parts(m, n, k, ta, tb, pad, accumulate, 1);
}

fn check_parts(
    m: usize,
    n: usize,
    k: usize,
    ta: bool,
    tb: bool,
    pad: usize,
    accumulate: bool,
    parts: usize,
) {
    let mut s = (m * 131 + n * 17 + k) as u64;
    let (lda, ldb, ldc) = (
        if ta { m } else { k } + pad,
        if tb { k } else { n } + pad,
        n + pad,
    );
    let a: Vec<f32> = (0..if ta { k } else { m } * lda)
        .map(|_| lcg(&mut s))
        .collect();
    let b: Vec<f32> = (0..if tb { n } else { k } * ldb)
        .map(|_| lcg(&mut s))
        .collect();
    let c0: Vec<f32> = (0..m * ldc).map(|_| lcg(&mut s)).collect();
    let mut c = c0.clone();
    let alpha = 0.75f32;
    let at = |i: usize, p: usize| if ta { a[p * lda + i] } else { a[i * lda + p] } as f64;
    let bt = |p: usize, j: usize| if tb { b[j * ldb + p] } else { b[p * ldb + j] } as f64;
    sgemm(
        m,
        n,
        k,
        alpha,
        Operand {
            data: &a,
            ld: lda,
            t: ta,
        },
        Operand {
            data: &b,
            ld: ldb,
            t: tb,
        },
        &mut c,
        ldc,
        accumulate,
        parts,
    );
    for i in 0..m {
        for j in 0..ldc {
            let got = c[i * ldc + j] as f64;
            if j >= n {
                assert_eq!(
                    got,
                    c0[i * ldc + j] as f64,
                    "padding column {j} of row {i} written"
                );
                continue;
            }
            let dot: f64 = (0..k).map(|p| at(i, p) * bt(p, j)).sum();
            let base = if accumulate {
                c0[i * ldc + j] as f64
            } else {
                0.0
            };
            let want = base + alpha as f64 * dot;
            // f32 accumulation of k products of |x| <= 0.5: error well under k * 2^-24 * 0.25.
            let tol = 1e-6 * (k as f64 + 1.0);
            assert!(
                (got - want).abs() <= tol,
                "m{m} n{n} k{k} ta{ta} tb{tb} pad{pad} acc{accumulate}: C[{i},{j}] = {got}, want {want}"
            );
        }
    }
}

#[test]
fn sgemm_matches_reference_on_edge_shapes() {
    if !runs("sgemm_matches_reference_on_edge_shapes") {
        return;
    }
    for &(m, n, k) in &[
        (1, 1, 1),
        (12, 32, 7),
        (13, 33, 5),
        (11, 31, 300),
        (25, 70, 513),
        (7, 1030, 3),
        (40, 17, 1),
    ] {
        for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
            for (pad, acc) in [(0, false), (3, true)] {
                check(m, n, k, ta, tb, pad, acc);
            }
        }
    }
}

#[test]
fn sgemm_k_zero_clears_or_keeps() {
    if !runs("sgemm_k_zero_clears_or_keeps") {
        return;
    }
    let (a, b) = ([0f32; 0], [0f32; 0]);
    let op = |data| Operand {
        data,
        ld: 3,
        t: false,
    };
    let mut c = vec![5f32; 6];
    sgemm(2, 3, 0, 1.0, op(&a), op(&b), &mut c, 3, true, 1);
    assert_eq!(c, vec![5.0; 6]);
    sgemm(2, 3, 0, 1.0, op(&a), op(&b), &mut c, 3, false, 1);
    assert_eq!(c, vec![0.0; 6]);
}

#[test]
fn sgemm_split_over_threads_matches_reference() {
    if !runs("sgemm_split_over_threads_matches_reference") {
        return;
    }
    for parts in [2, 3, 4] {
        for (ta, tb) in [(false, false), (true, true)] {
            check_parts(150, 97, 40, ta, tb, 2, parts == 3, parts);
            check_parts(30, 300, 40, ta, tb, 0, false, parts);
        }
    }
}

#[test]
fn split_grid_packs_the_least() {
    use super::parallel::grid;
    // Square: 2 x 2 packs each operand twice, 4 x 1 packs `B` four times.
    assert_eq!(grid(1024, 1024, 4), (2, 2));
    // Wide (the FFN weight gradient 256 x 1024): column blocks, each packing all of the small `A`.
    assert_eq!(grid(256, 1024, 4), (1, 4));
    // Tall (2048 tokens x 256 features): row blocks.
    assert_eq!(grid(2048, 256, 4), (4, 1));
    assert_eq!(grid(1024, 1024, 2), (2, 1));
    // A side too short for two tiles per block is not cut.
    assert_eq!(grid(20, 1000, 4), (1, 4));
    assert_eq!(grid(20, 40, 4), (1, 1));
    assert_eq!(grid(500, 500, 1), (1, 1));
}
