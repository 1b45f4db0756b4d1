//! f32 GEMM for CPUs with AVX-512: the five-loop blocked algorithm of Goto and van de Geijn
//! ("Anatomy of high-performance matrix multiplication", 2008). A `KC x NC` block of `B` is
//! packed once and stays in L2 while `MR`-row panels of `A` (packed into L1) sweep it through
//! the register-blocked micro-kernel. It replaces faer for f32 where AVX-512 is present (faer
//! stays the f64 path and the fallback): on this project's 2-core Xeon faer reached about 0.6 x
//! of PyTorch's MKL GFLOP/s (issue 2's bench).
//!
//! Threading splits `C` into independent blocks, one sequential GEMM each (no barriers inside a
//! GEMM, so a descheduled thread delays only its own block).

mod kernel;
mod pack;
mod parallel;
mod transpose;

use kernel::{MR, NR};
use pack::View;
use std::cell::RefCell;
use std::mem::MaybeUninit;

/// Steps of the rank-`kc` update per packed block: `KC x NR` floats of one `B` panel (64 KiB,
/// streamed from L2) and `KC x MR` of the `A` panel (24 KiB, in L1). Each block is one pass of
/// read-modify-write over `C`, which on this machine comes from memory: 512 halves those passes
/// against 256 (matmul_1024 over 2 threads: ~178 -> ~227 GFLOP/s, 5 rounds, same minutes).
const KC: usize = 512;
/// Columns of a packed `B` block: `KC x NC` floats (1 MiB) stay in the 2 MiB L2.
const NC: usize = 512;
/// Cache-line alignment of the packing buffers, in floats.
const ALIGN: usize = 16;

/// Whether this CPU runs the AVX-512 GEMM (checked once by std's cached detection).
#[inline]
pub fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// An operand: row-major storage with leading dimension `ld`, used transposed when `t`.
#[derive(Clone, Copy)]
pub struct Operand<'a> {
    pub data: &'a [f32],
    pub ld: usize,
    pub t: bool,
}

impl Operand<'_> {
    /// Strides of the logical (post-transpose) matrix.
    fn view(self) -> View {
        let (rs, cs) = if self.t { (1, self.ld) } else { (self.ld, 1) };
        View {
            ptr: self.data.as_ptr(),
            rs,
            cs,
        }
    }

    /// Panics unless the logical `rows x cols` matrix fits the slice.
    #[track_caller]
    fn check(self, rows: usize, cols: usize, name: &str) {
        if rows == 0 || cols == 0 {
            return;
        }
        let (r, c) = if self.t { (cols, rows) } else { (rows, cols) };
        assert!(
            c <= self.ld && (r - 1) * self.ld + c <= self.data.len(),
            "sgemm: operand {name} of {rows}x{cols} (transposed: {}) does not fit {} floats with ld {}",
            self.t,
            self.data.len(),
            self.ld
        );
    }
}

thread_local! {
    /// Packing buffers of this thread: `B` block then `A` panel, grown on demand, reused.
    static BUFFERS: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// `C = alpha * op(A) @ op(B)` (`C += ...` when `accumulate`); `op(A)` is `m x k`, `op(B)`
/// `k x n`, `C` row-major `m x n` with rows `ldc` apart. `parts > 1` splits the product into
/// that many blocks run in parallel (`crate::team`); 1 runs it on the calling thread.
///
/// Panics when an operand does not fit its slice, or (a programming error) when called on a
/// CPU without AVX-512 (`available()` is false).
#[track_caller]
pub fn sgemm(
    m: usize,
    n: usize,
    k: usize,
    alpha: f32,
    a: Operand<'_>,
    b: Operand<'_>,
    c: &mut [f32],
    ldc: usize,
    accumulate: bool,
    parts: usize,
) {
    // SAFETY: `c` is initialised, so reading it when accumulating is sound.
    unsafe {
        sgemm_ptr(
            m,
            n,
            k,
            alpha,
            a,
            b,
            c.as_mut_ptr(),
            c.len(),
            ldc,
            accumulate,
            parts,
        )
    }
}

/// `C = op(A) @ op(B)` into uninitialised memory (`C` row-major `m x n`, contiguous): every
/// element is written and none read, which saves zeroing a fresh output.
#[track_caller]
pub fn sgemm_write(
    m: usize,
    n: usize,
    k: usize,
    a: Operand<'_>,
    b: Operand<'_>,
    c: &mut [MaybeUninit<f32>],
    parts: usize,
) {
    // SAFETY: with `accumulate = false` the GEMM only writes `C`.
    unsafe {
        sgemm_ptr(
            m,
            n,
            k,
            1.0,
            a,
            b,
            c.as_mut_ptr().cast(),
            c.len(),
            n,
            false,
            parts,
        )
    }
}

/// # Safety
/// `c` points at `c_len` writable floats, initialised when `accumulate`.
#[track_caller]
unsafe fn sgemm_ptr(
    m: usize,
    n: usize,
    k: usize,
    alpha: f32,
    a: Operand<'_>,
    b: Operand<'_>,
    c: *mut f32,
    c_len: usize,
    ldc: usize,
    accumulate: bool,
    parts: usize,
) {
    assert!(available(), "sgemm: this CPU has no AVX-512");
    if m == 0 || n == 0 {
        return;
    }
    a.check(m, k, "A");
    b.check(k, n, "B");
    assert!(
        n <= ldc && (m - 1) * ldc + n <= c_len,
        "sgemm: C of {m}x{n} does not fit {c_len} floats with ldc {ldc}"
    );
    if k == 0 {
        if !accumulate {
            for i in 0..m {
                // SAFETY: row `i` of `C` is inside the checked extent.
                unsafe { std::ptr::write_bytes(c.add(i * ldc), 0, n) };
            }
        }
        return;
    }
    let whole = parallel::Block {
        m,
        n,
        a: a.view(),
        b: b.view(),
        c,
        ldc,
    };
    parallel::split(whole, parts, &|blk| {
        // SAFETY: the operands were checked to cover their matrices, every block is a disjoint
        // part of them, and AVX-512 is present.
        unsafe {
            sgemm_raw(
                blk.m, blk.n, k, alpha, blk.a, blk.b, blk.c, blk.ldc, accumulate,
            )
        }
    });
}

/// The blocked loops over raw views.
///
/// # Safety
/// `a` covers `m x k`, `b` `k x n`, `c` an `m x n` row-major block with `ldc`; AVX-512 present;
/// `m, n, k > 0`.
unsafe fn sgemm_raw(
    m: usize,
    n: usize,
    k: usize,
    alpha: f32,
    a: View,
    b: View,
    c: *mut f32,
    ldc: usize,
    accumulate: bool,
) {
    let (kc_max, nc_max) = (KC, NC);
    BUFFERS.with_borrow_mut(|buf| {
        let b_len = nc_max.min(n).div_ceil(NR) * NR * kc_max.min(k);
        let need = b_len + kc_max * MR + 3 * ALIGN;
        if buf.len() < need {
            buf.resize(need, 0.0);
        }
        let skip = buf.as_ptr().align_offset(64).min(ALIGN);
        let (bbuf, abuf) = buf[skip..].split_at_mut(b_len + ALIGN);
        for jc in (0..n).step_by(nc_max) {
            let nc = nc_max.min(n - jc);
            for pc in (0..k).step_by(kc_max) {
                let kc = kc_max.min(k - pc);
                // SAFETY: the block lies inside `b`; `bbuf` holds every panel of it.
                unsafe { pack::pack_b(bbuf, b, pc, jc, kc, nc) };
                let acc = accumulate || pc > 0;
                for ic in (0..m).step_by(MR) {
                    let mr = MR.min(m - ic);
                    // SAFETY: the strip lies inside `a`; `abuf` holds a panel and its slack.
                    unsafe { pack::pack_a(abuf, a, ic, pc, mr, kc) };
                    for (panel, jr) in (0..nc).step_by(NR).enumerate() {
                        let nr = NR.min(nc - jr);
                        let b_ptr = bbuf.as_ptr().wrapping_add(panel * kc * NR);
                        let c_ptr = c.wrapping_add(ic * ldc + jc + jr);
                        // SAFETY: both panels hold `kc` steps; the `mr x nr` block of `C` at
                        // (ic, jc + jr) is inside `c`; AVX-512 is present (caller).
                        unsafe {
                            kernel::kernel_12x32(
                                kc,
                                abuf.as_ptr(),
                                b_ptr,
                                c_ptr,
                                ldc,
                                mr,
                                nr,
                                alpha,
                                acc,
                            )
                        };
                    }
                }
            }
        }
    });
}

#[cfg(test)]
mod tests;
