//! Transposing pack for the GEMM operands whose panel runs lie along `k`: a row-major `A` strip
//! (`X @ W`) and a transposed `B` panel (`X @ W^T`, attention's `q k^T`). Up to 16 contiguous
//! runs are read 16 steps at a time into 16 vectors and transposed in registers (the 4-stage
//! unpack / shuffle network), so each step's values leave as one vector store.
//!
//! It replaced masked AVX-512 gathers (one load per lane, slow on Skylake-SP): on this project's
//! 2.0 GHz Skylake-class VM the gather pack of `A` took 11.8 % of matmul_1024's profile, the
//! transposing pack 5 %.

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// Writes steps `0 .. kc` of `runs <= 16` runs (run `r` is `src + r * ld`, contiguous along the
/// step) as 16-lane vectors `dst + p * stride` (lane `r` = run `r`, lanes past `runs` zero).
///
/// # Safety
/// The CPU supports AVX-512F; `src + r * ld + p` is readable for `r < runs`, `p < kc`;
/// `dst + p * stride + l` is writable for `p < kc`, `l < 16`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
pub unsafe fn transpose_runs(
    dst: *mut f32,
    stride: usize,
    src: *const f32,
    ld: usize,
    runs: usize,
    kc: usize,
) {
    debug_assert!(runs <= 16);
    let mut p = 0;
    while p < kc {
        let steps = 16.min(kc - p);
        let mask = ((1u32 << steps) - 1) as __mmask16;
        // Runs past `runs` load nothing (mask 0) and so stay zero.
        let mut r = [_mm512_setzero_ps(); 16];
        for (i, v) in r.iter_mut().enumerate() {
            let m = if i < runs { mask } else { 0 };
            // SAFETY: masked-off lanes are not accessed; the others are steps `p .. p + steps`
            // of a readable run.
            *v = unsafe { _mm512_maskz_loadu_ps(m, src.wrapping_add(i * ld + p)) };
            if i < runs {
                // Each run's line two blocks on: the runs sit pages apart, where the hardware
                // prefetcher does not follow, and the loads otherwise wait on up to 16 misses.
                _mm_prefetch::<_MM_HINT_T0>(src.wrapping_add(i * ld + p + 32) as *const i8);
            }
        }
        // Stage 1-2: within each 128-bit lane `j`, `u[4 g + c]` becomes step `4 j + c` of
        // runs `4 g .. 4 g + 4`.
        let mut u = [_mm512_setzero_ps(); 16];
        for g in 0..4 {
            let t0 = _mm512_unpacklo_ps(r[4 * g], r[4 * g + 1]);
            let t1 = _mm512_unpackhi_ps(r[4 * g], r[4 * g + 1]);
            let t2 = _mm512_unpacklo_ps(r[4 * g + 2], r[4 * g + 3]);
            let t3 = _mm512_unpackhi_ps(r[4 * g + 2], r[4 * g + 3]);
            u[4 * g] = _mm512_shuffle_ps::<0x44>(t0, t2);
            u[4 * g + 1] = _mm512_shuffle_ps::<0xEE>(t0, t2);
            u[4 * g + 2] = _mm512_shuffle_ps::<0x44>(t1, t3);
            u[4 * g + 3] = _mm512_shuffle_ps::<0xEE>(t1, t3);
        }
        // Stage 3-4: gather lane `j` of the four run groups into step `4 j + c`.
        let mut out = [_mm512_setzero_ps(); 16];
        for c in 0..4 {
            let (a, b, cc, d) = (u[c], u[4 + c], u[8 + c], u[12 + c]);
            let p02 = _mm512_shuffle_f32x4::<0x88>(a, b);
            let p13 = _mm512_shuffle_f32x4::<0xDD>(a, b);
            let r02 = _mm512_shuffle_f32x4::<0x88>(cc, d);
            let r13 = _mm512_shuffle_f32x4::<0xDD>(cc, d);
            out[c] = _mm512_shuffle_f32x4::<0x88>(p02, r02);
            out[8 + c] = _mm512_shuffle_f32x4::<0xDD>(p02, r02);
            out[4 + c] = _mm512_shuffle_f32x4::<0x88>(p13, r13);
            out[12 + c] = _mm512_shuffle_f32x4::<0xDD>(p13, r13);
        }
        // In step order: a store wider than `stride` spills into the next step, which the
        // next store then overwrites.
        for (s, v) in out.iter().enumerate() {
            if s < steps {
                // SAFETY: step `p + s < kc` (the contract).
                unsafe { _mm512_storeu_ps(dst.add((p + s) * stride), *v) };
            }
        }
        p += 16;
    }
}
