//! Packing of the GEMM operands into the micro-kernel's layouts (Goto and van de Geijn): a block
//! of `B` into `NR`-column panels stored step-major, a strip of `A` into one `MR`-row panel
//! stored step-major, both zero-padded to full panels so the kernel never branches on edges.
//! Operands are read through (row stride, column stride) pairs, so transposed inputs need no copy.

use super::kernel::{MR, NR};
use super::transpose::transpose_runs;

/// Rows ahead of the copy that `pack_b` prefetches.
const B_ROWS_AHEAD: usize = 2;

/// Starts fetching the cache line at `ptr` into L1 (a hint: never faults).
#[inline(always)]
fn prefetch(ptr: *const f32) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch is a hint that does not access memory architecturally.
    unsafe {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        _mm_prefetch::<_MM_HINT_T0>(ptr.cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = ptr;
}

/// A strided read-only matrix: element `(i, j)` at `ptr + i * rs + j * cs`.
#[derive(Clone, Copy)]
pub struct View {
    pub ptr: *const f32,
    pub rs: usize,
    pub cs: usize,
}

impl View {
    /// # Safety
    /// `(i, j)` is inside the matrix the view was made for.
    #[inline(always)]
    unsafe fn at(self, i: usize, j: usize) -> f32 {
        // SAFETY: the caller's contract.
        unsafe { *self.ptr.add(i * self.rs + j * self.cs) }
    }
}

/// Packs `B[p0 .. p0 + kc, j0 .. j0 + nc]` into `ceil(nc / NR)` panels of `kc x NR`.
///
/// # Safety
/// The block lies inside `b`; `dst` holds `ceil(nc / NR) * kc * NR` floats.
pub unsafe fn pack_b(dst: &mut [f32], b: View, p0: usize, j0: usize, kc: usize, nc: usize) {
    if b.cs == 1 {
        // Row by row: each row of the block is one contiguous read (rows sit a page or more
        // apart, so a panel-by-panel walk would start a new page, unprefetched, every step).
        let full = nc / NR;
        for p in 0..kc {
            // SAFETY: `nc` contiguous columns of row `p0 + p` are inside the block.
            let src = unsafe { std::slice::from_raw_parts(b.ptr.add((p0 + p) * b.rs + j0), nc) };
            // The row a few steps on starts on another page, where the hardware prefetcher
            // does not follow: fetch it while this one is copied.
            let ahead = b.ptr.wrapping_add((p0 + p + B_ROWS_AHEAD) * b.rs + j0);
            for panel in 0..full {
                if p + B_ROWS_AHEAD < kc {
                    prefetch(ahead.wrapping_add(panel * NR));
                    prefetch(ahead.wrapping_add(panel * NR + 16));
                }
                let at = panel * kc * NR + p * NR;
                let row: &mut [f32; NR] = (&mut dst[at..at + NR]).try_into().expect("NR floats");
                *row = src[panel * NR..(panel + 1) * NR]
                    .try_into()
                    .expect("NR floats");
            }
            let w = nc - full * NR;
            if w > 0 {
                let at = full * kc * NR + p * NR;
                dst[at..at + w].copy_from_slice(&src[full * NR..]);
                dst[at + w..at + NR].fill(0.0);
            }
        }
        return;
    }
    for (panel, out) in dst
        .chunks_exact_mut(kc * NR)
        .take(nc.div_ceil(NR))
        .enumerate()
    {
        let jp = j0 + panel * NR;
        let w = NR.min(j0 + nc - jp);
        if b.rs == 1 {
            // SAFETY: columns `jp .. jp + w` of rows `p0 .. p0 + kc` are inside the block (each
            // a contiguous run), `out` holds `kc` steps of `NR`, and the sgemm entry points run
            // only where AVX-512 is present.
            unsafe {
                let src = b.ptr.add(jp * b.cs + p0);
                let out = out.as_mut_ptr();
                transpose_runs(out, NR, src, b.cs, w.min(16), kc);
                transpose_runs(
                    out.add(16),
                    NR,
                    src.wrapping_add(16 * b.cs),
                    b.cs,
                    w.saturating_sub(16),
                    kc,
                );
            }
        } else {
            if w < NR {
                out.fill(0.0);
            }
            for jj in 0..w {
                for p in 0..kc {
                    // SAFETY: inside the block.
                    out[p * NR + jj] = unsafe { b.at(p0 + p, jp + jj) };
                }
            }
        }
    }
}

/// Packs `A[i0 .. i0 + mr, p0 .. p0 + kc]` into one `kc x MR` panel (rows past `mr` zero).
///
/// # Safety
/// The strip lies inside `a`; `dst` holds `kc * MR + 4` floats (slack for the transposing
/// path's 16-lane stores).
pub unsafe fn pack_a(dst: &mut [f32], a: View, i0: usize, p0: usize, mr: usize, kc: usize) {
    if a.cs == 1 {
        assert!(
            dst.len() >= kc * MR + 4,
            "pack_a: slack for the 16-lane stores"
        );
        // SAFETY: rows `i0 .. i0 + mr` (contiguous runs), columns `p0 .. p0 + kc` are inside
        // the strip; the 16-lane stores of `MR`-float steps fit the slack; the sgemm entry
        // points run only where AVX-512 is present.
        unsafe {
            transpose_runs(
                dst.as_mut_ptr(),
                MR,
                a.ptr.add(i0 * a.rs + p0),
                a.rs,
                mr,
                kc,
            )
        };
        return;
    }
    let dst = &mut dst[..kc * MR];
    if a.rs == 1 {
        for (p, step) in dst.chunks_exact_mut(MR).enumerate() {
            // SAFETY: `mr` contiguous rows of column `p0 + p` are inside the strip.
            let src = unsafe { std::slice::from_raw_parts(a.ptr.add((p0 + p) * a.cs + i0), mr) };
            if mr == MR {
                // A fixed-size copy compiles to a few vector moves instead of a `memcpy` call.
                let step: &mut [f32; MR] = step.try_into().expect("MR floats per step");
                *step = src.try_into().expect("MR floats per step");
            } else {
                step[..mr].copy_from_slice(src);
                step[mr..].fill(0.0);
            }
        }
    } else {
        if mr < MR {
            dst.fill(0.0);
        }
        for r in 0..mr {
            for p in 0..kc {
                // SAFETY: inside the strip.
                dst[p * MR + r] = unsafe { a.at(i0 + r, p0 + p) };
            }
        }
    }
}
