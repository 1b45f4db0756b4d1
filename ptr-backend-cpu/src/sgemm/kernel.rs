//! The AVX-512 micro-kernel of the f32 GEMM: a `MR x NR` (12 x 32) tile of `C` kept in 24 zmm
//! registers while `kc` rank-1 updates stream through it, one broadcast `A` value and two
//! 16-lane `B` vectors per row and step (the register-blocked inner kernel of Goto and van de
//! Geijn's GEMM; the sizes follow from the 32 vector registers: 24 accumulators, 2 `B` vectors
//! and the broadcast).

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// Rows of the micro-tile (broadcast operand `A`).
pub const MR: usize = 12;
/// Columns of the micro-tile (two 16-lane vectors of `B`).
pub const NR: usize = 32;

/// Steps ahead of the kernel that the `B` panel is prefetched.
const B_LEAD: usize = 16;

/// Runs `body!(r)` for every row index `r` of the tile as a literal, so the accumulator array
/// is only ever indexed by constants and lives in registers (also at low optimisation levels).
macro_rules! each_row {
    ($body:ident) => {
        $body!(0);
        $body!(1);
        $body!(2);
        $body!(3);
        $body!(4);
        $body!(5);
        $body!(6);
        $body!(7);
        $body!(8);
        $body!(9);
        $body!(10);
        $body!(11);
    };
}

/// `C[..mr, ..nr] = alpha * A_panel @ B_panel` (`+= ...` when `accumulate`), over `kc` steps of
/// a packed `A` panel (`MR` floats per step) and a packed `B` panel (`NR` per step).
///
/// # Safety
/// The CPU supports AVX-512F; `a` holds `kc * MR` floats, `b` `kc * NR`; `c` points at an
/// `mr x nr` block (rows `ldc` apart) with `1 <= mr <= MR`, `nr <= NR`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub unsafe fn kernel_12x32(
    kc: usize,
    a: *const f32,
    b: *const f32,
    c: *mut f32,
    ldc: usize,
    mr: usize,
    nr: usize,
    alpha: f32,
    accumulate: bool,
) {
    // The tile of `C` is read only after the loop: start fetching it now so the misses overlap
    // the arithmetic instead of stalling the stores.
    for r in 0..mr {
        let row = c.wrapping_add(r * ldc) as *const i8;
        _mm_prefetch::<_MM_HINT_T0>(row);
        _mm_prefetch::<_MM_HINT_T0>(row.wrapping_add(64));
    }
    let mut acc = [[_mm512_setzero_ps(); 2]; MR];
    let mut b = b;
    macro_rules! update {
        ($r:literal, $av:expr, $b0:ident, $b1:ident) => {
            let ar = _mm512_set1_ps($av);
            acc[$r][0] = _mm512_fmadd_ps(ar, $b0, acc[$r][0]);
            acc[$r][1] = _mm512_fmadd_ps(ar, $b1, acc[$r][1]);
        };
    }
    let mut a = a;
    for _ in 0..kc {
        // SAFETY: `p < kc` keeps both panel pointers in bounds (see the contract).
        let (b0, b1) = unsafe { (_mm512_loadu_ps(b), _mm512_loadu_ps(b.add(16))) };
        // The `B` panel streams from L2; the hardware prefetcher alone left the kernel
        // ~10% short of its in-L1 speed (a 16-step lead measured best of 0 / 8 / 16).
        let ahead = b.wrapping_add(B_LEAD * NR) as *const i8;
        _mm_prefetch::<_MM_HINT_T0>(ahead);
        _mm_prefetch::<_MM_HINT_T0>(ahead.wrapping_add(64));
        macro_rules! step {
            ($r:literal) => {
                // SAFETY: row `$r < MR` of step `p`.
                update!($r, unsafe { *a.add($r) }, b0, b1);
            };
        }
        each_row!(step);
        // SAFETY: one past the step, at most one past the panel end.
        unsafe {
            a = a.add(MR);
            b = b.add(NR);
        }
    }
    let va = _mm512_set1_ps(alpha);
    // Full tiles store without masks: a merged masked-only store measured slower on the 256
    // product (bench matmul_256, 3 rounds).
    if nr == NR {
        macro_rules! store_full {
            ($r:literal) => {
                if $r < mr {
                    // SAFETY: row `$r < mr` of the block, 32 columns.
                    unsafe {
                        let row = c.add($r * ldc);
                        let (mut v0, mut v1) =
                            (_mm512_mul_ps(va, acc[$r][0]), _mm512_mul_ps(va, acc[$r][1]));
                        if accumulate {
                            v0 = _mm512_add_ps(v0, _mm512_loadu_ps(row));
                            v1 = _mm512_add_ps(v1, _mm512_loadu_ps(row.add(16)));
                        }
                        _mm512_storeu_ps(row, v0);
                        _mm512_storeu_ps(row.add(16), v1);
                    }
                }
            };
        }
        each_row!(store_full);
    } else {
        let lanes = |n: usize| -> __mmask16 { ((1u32 << n.min(16)) - 1) as __mmask16 };
        let (m0, m1) = (lanes(nr), lanes(nr.saturating_sub(16)));
        macro_rules! store_part {
            ($r:literal) => {
                if $r < mr {
                    // SAFETY: row `$r < mr`; the masks cover only the `nr` valid columns, and masked-off
                    // lanes neither load nor store (no fault past the block).
                    unsafe {
                        let row = c.add($r * ldc);
                        let (mut v0, mut v1) =
                            (_mm512_mul_ps(va, acc[$r][0]), _mm512_mul_ps(va, acc[$r][1]));
                        if accumulate {
                            v0 = _mm512_add_ps(v0, _mm512_maskz_loadu_ps(m0, row));
                            v1 = _mm512_add_ps(v1, _mm512_maskz_loadu_ps(m1, row.wrapping_add(16)));
                        }
                        _mm512_mask_storeu_ps(row, m0, v0);
                        _mm512_mask_storeu_ps(row.wrapping_add(16), m1, v1);
                    }
                }
            };
        }
        each_row!(store_part);
    }
}
