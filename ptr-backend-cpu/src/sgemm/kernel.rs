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

/// `C[..mr, ..nr] = alpha * A @ B_panel` (`+= ...` when `accumulate`), with `A` either a packed
/// panel (`DIRECT = false`: `kc * MR` floats, `MR` per step) or read in place from row-major
/// storage (`DIRECT = true`: `mr` rows `lda` apart, `kc` contiguous floats each), which saves
/// packing `A` when its rows are contiguous (the common `X @ W^T` and `dY @ W` products).
///
/// # Safety
/// The CPU supports AVX-512F; `a` is as above; `b` holds `kc * NR` floats (`NR` per step); `c`
/// points at an `mr x nr` block (rows `ldc` apart) with `1 <= mr <= MR`, `nr <= NR`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub unsafe fn kernel_12x32<const DIRECT: bool>(
    kc: usize,
    a: *const f32,
    lda: usize,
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
    if DIRECT {
        // Rows past `mr` re-read the last row; their sums are never stored.
        let rows: [*const f32; MR] = std::array::from_fn(|r| a.wrapping_add(r.min(mr - 1) * lda));
        for p in 0..kc {
            // SAFETY: step `p < kc` of the `B` panel.
            let (b0, b1) = unsafe { (_mm512_loadu_ps(b), _mm512_loadu_ps(b.add(16))) };
            macro_rules! step {
                ($r:literal) => {
                    // SAFETY: element `p < kc` of a row of `A` inside the block.
                    update!($r, unsafe { *rows[$r].add(p) }, b0, b1);
                };
            }
            each_row!(step);
            // SAFETY: at most one past the panel end.
            b = unsafe { b.add(NR) };
        }
    } else {
        let mut a = a;
        for _ in 0..kc {
            // SAFETY: `p < kc` keeps both panel pointers in bounds (see the contract).
            let (b0, b1) = unsafe { (_mm512_loadu_ps(b), _mm512_loadu_ps(b.add(16))) };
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

/// Packs one `NR`-column panel of a transposed `B` (column `j` of the panel is the contiguous
/// run `src + j * ld`, `w <= NR` columns) into `kc` steps of `NR` floats, zero-padding columns
/// past `w`: two 16-lane gathers per step instead of 32 strided scalar moves. Used for
/// `X @ W^T` and attention's `q k^T`, where `B` arrives transposed.
///
/// # Safety
/// The CPU supports AVX-512F; `src + j * ld + p` is readable for `j < w`, `p < kc`; `dst`
/// holds `kc * NR` floats; `31 * ld` fits an `i32`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub unsafe fn pack_b_panel_transposed(
    dst: *mut f32,
    src: *const f32,
    ld: usize,
    kc: usize,
    w: usize,
) {
    let ld = ld as i32;
    let lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    let idx0 = _mm512_mullo_epi32(lane, _mm512_set1_epi32(ld));
    let idx1 = _mm512_add_epi32(idx0, _mm512_set1_epi32(16 * ld));
    let lanes = |n: usize| -> __mmask16 { ((1u32 << n.min(16)) - 1) as __mmask16 };
    let (m0, m1) = (lanes(w), lanes(w.saturating_sub(16)));
    let zero = _mm512_setzero_ps();
    for p in 0..kc {
        // SAFETY: masked lanes cover only the `w` readable columns; `dst` holds `kc` steps.
        unsafe {
            let base = src.wrapping_add(p);
            let v0 = _mm512_mask_i32gather_ps::<4>(zero, m0, idx0, base);
            let v1 = _mm512_mask_i32gather_ps::<4>(zero, m1, idx1, base);
            _mm512_storeu_ps(dst.add(p * NR), v0);
            _mm512_storeu_ps(dst.add(p * NR + 16), v1);
        }
    }
}
