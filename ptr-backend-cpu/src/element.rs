//! `CpuFloat`: the float elements the CPU backend computes in (f32, f64), with the per-type kernels
//! that cannot be written generically: GEMM (whole-matrix, split across the rayon pool, and a
//! sequential strided form for fused kernels) through the crate's AVX-512 `sgemm` for f32 where
//! the CPU has it and through faer otherwise, a fast `exp` and the error function.

use crate::sgemm;
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use ptr_core::element::FloatElement;
use std::mem::MaybeUninit;

/// A float element the CPU backend supports.
pub trait CpuFloat: FloatElement + std::ops::AddAssign {
    /// `dst[m, n] = op(a) @ op(b)`, all row-major; `a` is stored `[m, k]` (or `[k, m]` when
    /// `ta`), `b` `[k, n]` (or `[n, k]` when `tb`). Every element of `dst` is written (it may
    /// start uninitialised). `par` splits the product over the rayon pool.
    fn gemm(
        dst: &mut [MaybeUninit<Self>],
        a: &[Self],
        b: &[Self],
        m: usize,
        n: usize,
        k: usize,
        ta: bool,
        tb: bool,
        par: bool,
    );
    /// Sequential GEMM on the calling thread over row-major strided blocks:
    /// `dst = alpha * op(a) @ op(b)` (`dst += ...` when `acc`), `op(a)` `[m, k]` (`a` stored
    /// `[m, k]`, or `[k, m]` when `ta`, rows `lda` apart), likewise `b` with `ldb`, `dst` rows `ldc`
    /// apart. Leaves the vector upper state clean.
    fn gemm_seq(
        dst: &mut [Self],
        ldc: usize,
        a: &[Self],
        lda: usize,
        ta: bool,
        b: &[Self],
        ldb: usize,
        tb: bool,
        m: usize,
        n: usize,
        k: usize,
        alpha: Self,
        acc: bool,
    );
    /// `exp` for the softmax kernels: f32 uses a branch-free polynomial (Cephes `expf`, about
    /// 1 ulp) that vectorises; f64 keeps the libm `exp` (gradcheck runs in f64).
    fn exp_fast(self) -> Self;
    /// Error function.
    fn erf(self) -> Self;
}

/// Below this many multiply-adds a GEMM stays on the calling thread.
const PAR_MIN_MNK: usize = 1 << 18;

/// Number of parallel parts for an `m x n x k` GEMM on `threads` threads: two per thread for
/// large products, so that work stealing evens out a thread slowed by other load.
fn gemm_parts(m: usize, n: usize, k: usize, threads: usize) -> usize {
    let mnk = m * n * k;
    if threads <= 1 || mnk < PAR_MIN_MNK {
        1
    } else if mnk >= 1 << 25 {
        2 * threads
    } else {
        threads
    }
}

/// faer's GEMM for one element type as free functions `$gemm` / `$seq` (same contracts as
/// `CpuFloat::gemm` / `gemm_seq`).
macro_rules! faer_gemm_fns {
    ($t:ty, $gemm:ident, $seq:ident) => {
        fn $gemm(
            dst: &mut [MaybeUninit<$t>],
            a: &[$t],
            b: &[$t],
            m: usize,
            n: usize,
            k: usize,
            ta: bool,
            tb: bool,
            par: bool,
        ) {
            // faer reads the destination: initialise it first.
            dst.iter_mut().for_each(|v| {
                v.write(0.0);
            });
            // SAFETY: every element was just initialised.
            let dst: &mut [$t] =
                unsafe { std::slice::from_raw_parts_mut(dst.as_mut_ptr().cast(), dst.len()) };
            if m == 0 || n == 0 || k == 0 {
                return;
            }
            let a: MatRef<'_, $t> = if ta {
                MatRef::from_row_major_slice(a, k, m).transpose()
            } else {
                MatRef::from_row_major_slice(a, m, k)
            };
            let b: MatRef<'_, $t> = if tb {
                MatRef::from_row_major_slice(b, n, k).transpose()
            } else {
                MatRef::from_row_major_slice(b, k, n)
            };
            let c = MatMut::from_row_major_slice_mut(dst, m, n);
            let parts = if par {
                gemm_parts(m, n, k, rayon::current_num_threads())
            } else {
                1
            };
            split_gemm(c, a, b, parts);
        }

        fn $seq(
            dst: &mut [$t],
            ldc: usize,
            a: &[$t],
            lda: usize,
            ta: bool,
            b: &[$t],
            ldb: usize,
            tb: bool,
            m: usize,
            n: usize,
            k: usize,
            alpha: $t,
            acc: bool,
        ) {
            if m == 0 || n == 0 {
                return;
            }
            // faer 0.24's `from_row_major_slice_with_stride_mut` builds a column-major view (row
            // stride 1); the transposed column-major form has the intended strides.
            let c = MatMut::from_column_major_slice_with_stride_mut(dst, n, m, ldc).transpose_mut();
            if k == 0 {
                if !acc {
                    let mut c = c;
                    c.fill(0.0);
                }
                return;
            }
            let a: MatRef<'_, $t> = if ta {
                MatRef::from_row_major_slice_with_stride(a, k, m, lda).transpose()
            } else {
                MatRef::from_row_major_slice_with_stride(a, m, k, lda)
            };
            let b: MatRef<'_, $t> = if tb {
                MatRef::from_row_major_slice_with_stride(b, n, k, ldb).transpose()
            } else {
                MatRef::from_row_major_slice_with_stride(b, k, n, ldb)
            };
            let accum = if acc { Accum::Add } else { Accum::Replace };
            matmul(c, accum, a, b, alpha, Par::Seq);
            clear_upper_state(false);
        }
    };
}

/// `c = a @ b` in `parts` sequential GEMMs over rayon tasks, splitting the larger dim of `c`
/// recursively. Faer's own threading synchronises its threads with spinning barriers inside each
/// GEMM, which stalls whenever one thread is descheduled; independent blocks do not.
fn split_gemm<T: faer::traits::ComplexField + Copy + Send + Sync>(
    c: MatMut<'_, T>,
    a: MatRef<'_, T>,
    b: MatRef<'_, T>,
    parts: usize,
) {
    let (m, n) = (c.nrows(), c.ncols());
    if parts <= 1 || (m < 64 && n < 64) {
        matmul(c, Accum::Replace, a, b, T::one_impl(), Par::Seq);
        clear_upper_state(false);
        return;
    }
    let p0 = parts / 2;
    // Split points on multiples of 32 rows/columns keep the micro-kernel tiles full.
    let cut = |len: usize| (((len * p0 / parts) + 16) / 32 * 32).clamp(1, len - 1);
    if m >= n {
        let mid = cut(m);
        let (c0, c1) = c.split_at_row_mut(mid);
        let (a0, a1) = a.split_at_row(mid);
        rayon::join(
            || split_gemm(c0, a0, b, p0),
            || split_gemm(c1, a1, b, parts - p0),
        );
    } else {
        let mid = cut(n);
        let (c0, c1) = c.split_at_col_mut(mid);
        let (b0, b1) = b.split_at_col(mid);
        rayon::join(
            || split_gemm(c0, a, b0, p0),
            || split_gemm(c1, a, b1, parts - p0),
        );
    }
}

/// faer's AVX/AVX-512 kernels can return with the upper halves of the vector registers dirty
/// (no `vzeroupper`). Code compiled for baseline x86-64 (legacy SSE encoding, as ours is) then
/// pays a state-transition penalty on every vector instruction on that thread: measured here, a
/// softmax over 32 M floats went from 0.4 s to 11 s after one parallel GEMM. Every GEMM here runs
/// sequentially on one thread and clears the state on that thread (`all_threads` = false), which
/// costs one instruction; `all_threads` also clears every rayon worker.
fn clear_upper_state(all_threads: bool) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx") {
            if all_threads {
                rayon::broadcast(|_| zeroupper_checked());
            }
            zeroupper_checked();
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = all_threads;
}

#[cfg(target_arch = "x86_64")]
fn zeroupper_checked() {
    #[target_feature(enable = "avx")]
    unsafe fn zeroupper() {
        std::arch::x86_64::_mm256_zeroupper();
    }
    // SAFETY: only called after `is_x86_feature_detected!("avx")` returned true.
    unsafe { zeroupper() }
}

faer_gemm_fns!(f32, faer_gemm_f32, faer_gemm_seq_f32);
faer_gemm_fns!(f64, faer_gemm_f64, faer_gemm_seq_f64);

/// The `CpuFloat` GEMM methods forwarding to the free functions `$gemm` / `$seq`.
macro_rules! gemm_methods {
    ($t:ty, $gemm:ident, $seq:ident) => {
        fn gemm(
            dst: &mut [MaybeUninit<$t>],
            a: &[$t],
            b: &[$t],
            m: usize,
            n: usize,
            k: usize,
            ta: bool,
            tb: bool,
            par: bool,
        ) {
            $gemm(dst, a, b, m, n, k, ta, tb, par)
        }
        fn gemm_seq(
            dst: &mut [$t],
            ldc: usize,
            a: &[$t],
            lda: usize,
            ta: bool,
            b: &[$t],
            ldb: usize,
            tb: bool,
            m: usize,
            n: usize,
            k: usize,
            alpha: $t,
            acc: bool,
        ) {
            $seq(dst, ldc, a, lda, ta, b, ldb, tb, m, n, k, alpha, acc)
        }
    };
}

/// Which f32 GEMM runs: the crate's AVX-512 `sgemm` where the CPU has it, faer elsewhere.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum F32Gemm {
    Sgemm,
    Faer,
}

/// The f32 GEMM path of this CPU (`CpuFloat::gemm` / `gemm_seq` for f32).
#[inline]
pub fn f32_gemm_path() -> F32Gemm {
    if sgemm::available() {
        F32Gemm::Sgemm
    } else {
        F32Gemm::Faer
    }
}

/// f32 GEMM on this CPU's path.
fn gemm_f32(
    dst: &mut [MaybeUninit<f32>],
    a: &[f32],
    b: &[f32],
    m: usize,
    n: usize,
    k: usize,
    ta: bool,
    tb: bool,
    par: bool,
) {
    match f32_gemm_path() {
        F32Gemm::Sgemm => sgemm_gemm_f32(dst, a, b, m, n, k, ta, tb, par),
        F32Gemm::Faer => faer_gemm_f32(dst, a, b, m, n, k, ta, tb, par),
    }
}

/// `CpuFloat::gemm` on the AVX-512 kernel (which the CPU must have).
fn sgemm_gemm_f32(
    dst: &mut [MaybeUninit<f32>],
    a: &[f32],
    b: &[f32],
    m: usize,
    n: usize,
    k: usize,
    ta: bool,
    tb: bool,
    par: bool,
) {
    let parts = if par {
        gemm_parts(m, n, k, rayon::current_num_threads())
    } else {
        1
    };
    let a = sgemm::Operand {
        data: a,
        ld: if ta { m } else { k },
        t: ta,
    };
    let b = sgemm::Operand {
        data: b,
        ld: if tb { k } else { n },
        t: tb,
    };
    sgemm::sgemm_write(m, n, k, a, b, dst, parts);
}

/// Sequential strided f32 GEMM on this CPU's path.
fn gemm_seq_f32(
    dst: &mut [f32],
    ldc: usize,
    a: &[f32],
    lda: usize,
    ta: bool,
    b: &[f32],
    ldb: usize,
    tb: bool,
    m: usize,
    n: usize,
    k: usize,
    alpha: f32,
    acc: bool,
) {
    match f32_gemm_path() {
        F32Gemm::Sgemm => sgemm_gemm_seq_f32(dst, ldc, a, lda, ta, b, ldb, tb, m, n, k, alpha, acc),
        F32Gemm::Faer => faer_gemm_seq_f32(dst, ldc, a, lda, ta, b, ldb, tb, m, n, k, alpha, acc),
    }
}

/// `CpuFloat::gemm_seq` on the AVX-512 kernel (which the CPU must have).
fn sgemm_gemm_seq_f32(
    dst: &mut [f32],
    ldc: usize,
    a: &[f32],
    lda: usize,
    ta: bool,
    b: &[f32],
    ldb: usize,
    tb: bool,
    m: usize,
    n: usize,
    k: usize,
    alpha: f32,
    acc: bool,
) {
    let a = sgemm::Operand {
        data: a,
        ld: lda,
        t: ta,
    };
    let b = sgemm::Operand {
        data: b,
        ld: ldb,
        t: tb,
    };
    sgemm::sgemm(m, n, k, alpha, a, b, dst, ldc, acc, 1);
}

impl CpuFloat for f32 {
    gemm_methods!(f32, gemm_f32, gemm_seq_f32);
    #[inline(always)]
    fn exp_fast(self) -> f32 {
        exp_f32(self)
    }
    /// musl's `erff` (< 1 ulp, a few rational terms): the f64 series of `erf_f64` rounded to f32
    /// is no more accurate and was 17 % of a GameFormer training step (GELU).
    #[inline]
    fn erf(self) -> f32 {
        libm::erff(self)
    }
}

impl CpuFloat for f64 {
    gemm_methods!(f64, faer_gemm_f64, faer_gemm_seq_f64);
    #[inline(always)]
    fn exp_fast(self) -> f64 {
        self.exp()
    }
    #[inline]
    fn erf(self) -> f64 {
        ptr_core::ops::erf_f64(self)
    }
}

/// `exp(x)` for f32 without libm: `x = n ln2 + r`, `|r| <= ln2 / 2`, a degree-7 polynomial for
/// `exp(r)` (Cephes `expf` coefficients) and `2^n` assembled in the exponent bits. Rounding uses
/// the 1.5 * 2^23 trick so the whole body is plain arithmetic and selects, which the compiler
/// vectorises. Underflow (x < -87.3, including -inf) gives 0, overflow +inf, NaN stays NaN.
#[inline(always)]
pub fn exp_f32(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    const MAGIC: f32 = 12_582_912.0; // 1.5 * 2^23
    const LO: f32 = -87.336_55; // ln(2^-126): smallest normal result
    const HI: f32 = 88.722_83;
    let xc = x.clamp(LO, HI);
    let t = xc * LOG2E + MAGIC;
    let nf = t - MAGIC;
    let n = (t.to_bits() as i32).wrapping_sub(MAGIC.to_bits() as i32);
    let r = xc - nf * LN2_HI - nf * LN2_LO;
    let mut p = 1.987_569_1e-4f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5;
    let e = p * r * r + r + 1.0;
    // n in [-126, 128]: 2^n as two factors so n = 128 (x near HI) does not overflow the bits.
    let n1 = n >> 1;
    let s1 = f32::from_bits(((n1 + 127) as u32) << 23);
    let s2 = f32::from_bits(((n - n1 + 127) as u32) << 23);
    let y = e * s1 * s2;
    let y = if x < LO { 0.0 } else { y };
    let y = if x > HI { f32::INFINITY } else { y };
    if x.is_nan() {
        x
    } else {
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The f32 erf is within 1 ulp (of the f32 result, floored at f32's smallest normal) of the
    /// f64 reference rounded to f32, over [-6, 6] in steps of 1/1024 and at +-0, +-inf and NaN.
    #[test]
    fn f32_erf_is_within_one_ulp_of_the_f64_reference() {
        for i in -6144..=6144 {
            let x = i as f32 / 1024.0;
            let want = ptr_core::ops::erf_f64(x as f64) as f32;
            let got = CpuFloat::erf(x);
            let ulp = (want.abs().max(f32::MIN_POSITIVE) * f32::EPSILON).max(f32::MIN_POSITIVE);
            assert!((got - want).abs() <= ulp, "erf({x}) = {got}, want {want}");
        }
        assert_eq!(CpuFloat::erf(0.0f32), 0.0);
        assert_eq!(CpuFloat::erf(f32::INFINITY), 1.0);
        assert_eq!(CpuFloat::erf(f32::NEG_INFINITY), -1.0);
        assert!(CpuFloat::erf(f32::NAN).is_nan());
    }

    /// Every f32 GEMM path this CPU has against an f64 triple loop, whole-matrix (serial and
    /// split over the pool) and sequential strided with `alpha` and accumulation: faer (the path
    /// of CPUs without AVX-512) always, the crate's AVX-512 sgemm where present (else skipped
    /// with the reason, or failed under `PTR_REQUIRE_AVX512=1`), and the dispatching
    /// `gemm_f32` / `gemm_seq_f32`, whose path is printed. Inputs in [-0.5, 0.5); tolerance
    /// `1e-6 (k + 1)`: f32 rounding of `k` products and partial sums of random sign stays under
    /// ~`2^-24 k^1.5 / 16` (4e-5 at k 513), while one wrong or missing product errs by ~0.1.
    #[test]
    fn f32_gemm_paths_match_f64_reference() {
        let test = "f32_gemm_paths_match_f64_reference";
        let path = f32_gemm_path();
        assert_eq!(path == F32Gemm::Sgemm, crate::sgemm::available());
        println!("{test}: this CPU's f32 GEMM path is {path:?}");
        check_gemm_path("faer", faer_gemm_f32, faer_gemm_seq_f32);
        if crate::avx512_gate::runs(test, "the AVX-512 sgemm", crate::sgemm::available()) {
            check_gemm_path("sgemm", sgemm_gemm_f32, sgemm_gemm_seq_f32);
        }
        check_gemm_path(&format!("dispatch ({path:?})"), gemm_f32, gemm_seq_f32);
    }

    type Gemm = fn(&mut [MaybeUninit<f32>], &[f32], &[f32], usize, usize, usize, bool, bool, bool);
    type GemmSeq = fn(
        &mut [f32],
        usize,
        &[f32],
        usize,
        bool,
        &[f32],
        usize,
        bool,
        usize,
        usize,
        usize,
        f32,
        bool,
    );

    /// `op(a) @ op(b)` in f64: `a` stored `[m, k]` (`[k, m]` when `ta`) with rows `lda` apart.
    fn reference(
        a: &[f32],
        lda: usize,
        ta: bool,
        b: &[f32],
        ldb: usize,
        tb: bool,
        (m, n, k): (usize, usize, usize),
    ) -> Vec<f64> {
        let at = |i: usize, p: usize| if ta { a[p * lda + i] } else { a[i * lda + p] } as f64;
        let bt = |p: usize, j: usize| if tb { b[j * ldb + p] } else { b[p * ldb + j] } as f64;
        (0..m * n)
            .map(|ij| (0..k).map(|p| at(ij / n, p) * bt(p, ij % n)).sum())
            .collect()
    }

    fn check_gemm_path(name: &str, gemm: Gemm, seq: GemmSeq) {
        let mut seed = 7u32;
        let mut rnd = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        };
        for &(m, n, k) in &[
            (1, 1, 1),
            (37, 70, 300),
            (130, 33, 65),
            (300, 260, 40),
            (13, 35, 513),
        ] {
            let tol = 1e-6 * (k as f64 + 1.0);
            for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
                let a: Vec<f32> = (0..m * k).map(|_| rnd()).collect();
                let b: Vec<f32> = (0..k * n).map(|_| rnd()).collect();
                let (lda, ldb) = (if ta { m } else { k }, if tb { k } else { n });
                let want = reference(&a, lda, ta, &b, ldb, tb, (m, n, k));
                for par in [false, true] {
                    let mut c = vec![MaybeUninit::uninit(); m * n];
                    gemm(&mut c, &a, &b, m, n, k, ta, tb, par);
                    for (i, (v, w)) in c.iter().zip(&want).enumerate() {
                        // SAFETY: the GEMM contract writes every element of `dst`.
                        let v = unsafe { v.assume_init() } as f64;
                        assert!(
                            (v - w).abs() <= tol,
                            "{name}: m{m} n{n} k{k} ta{ta} tb{tb} par{par} [{i}]: {v} vs {w}"
                        );
                    }
                }
                // Strided operands and output, alpha 0.5, accumulating onto c0.
                let (lda, ldb, ldc) = (lda + 3, ldb + 2, n + 5);
                let a2: Vec<f32> = (0..(if ta { k } else { m }) * lda).map(|_| rnd()).collect();
                let b2: Vec<f32> = (0..(if tb { n } else { k }) * ldb).map(|_| rnd()).collect();
                let c0: Vec<f32> = (0..m * ldc).map(|_| rnd()).collect();
                let want = reference(&a2, lda, ta, &b2, ldb, tb, (m, n, k));
                let mut c = c0.clone();
                seq(&mut c, ldc, &a2, lda, ta, &b2, ldb, tb, m, n, k, 0.5, true);
                for (i, (&v, &v0)) in c.iter().zip(&c0).enumerate() {
                    let (r, j) = (i / ldc, i % ldc);
                    let w = if j < n {
                        v0 as f64 + 0.5 * want[r * n + j]
                    } else {
                        v0 as f64
                    };
                    assert!(
                        (v as f64 - w).abs() <= tol,
                        "{name} seq: m{m} n{n} k{k} ta{ta} tb{tb} C[{r},{j}]: {v} vs {w}"
                    );
                }
            }
        }
        println!("f32 GEMM path {name}: matches the f64 reference");
    }

    #[test]
    fn exp_f32_matches_libm() {
        // Relative error bound 4 ulp (2.4e-7) over the normal range; the f64 exp is the reference.
        let mut worst = 0.0f64;
        let mut x = -87.0f32;
        while x < 88.5 {
            let want = (x as f64).exp();
            let got = exp_f32(x) as f64;
            worst = worst.max(((got - want) / want).abs());
            x += 0.0137;
        }
        assert!(worst < 2.4e-7, "worst relative error {worst}");
        assert_eq!(exp_f32(f32::NEG_INFINITY), 0.0);
        assert_eq!(exp_f32(-100.0), 0.0);
        assert_eq!(exp_f32(0.0), 1.0);
        assert_eq!(exp_f32(100.0), f32::INFINITY);
        assert!(exp_f32(f32::NAN).is_nan());
    }
}
