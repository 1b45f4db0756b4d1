//! `CpuFloat`: the float elements the CPU backend computes in (f32, f64), with the per-type kernels
//! that cannot be written generically: GEMM through faer and the error function.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use ptr_core::element::FloatElement;

/// A float element the CPU backend supports.
pub trait CpuFloat: FloatElement + std::ops::AddAssign {
    /// `dst[m, n] = op(a) @ op(b)`, all row-major; `a` is stored `[m, k]` (or `[k, m]` when
    /// `ta`), `b` `[k, n]` (or `[n, k]` when `tb`). `par` lets faer use the rayon pool.
    fn gemm(
        dst: &mut [Self],
        a: &[Self],
        b: &[Self],
        m: usize,
        n: usize,
        k: usize,
        ta: bool,
        tb: bool,
        par: bool,
    );
    /// Error function.
    fn erf(self) -> Self;
}

macro_rules! gemm_impl {
    ($t:ty) => {
        fn gemm(
            dst: &mut [$t],
            a: &[$t],
            b: &[$t],
            m: usize,
            n: usize,
            k: usize,
            ta: bool,
            tb: bool,
            par: bool,
        ) {
            if m == 0 || n == 0 {
                return;
            }
            if k == 0 {
                dst.iter_mut().for_each(|v| *v = 0.0);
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
            let p = if par { Par::rayon(0) } else { Par::Seq };
            matmul(c, Accum::Replace, a, b, 1.0, p);
            clear_upper_state(par);
        }
    };
}

/// faer's AVX/AVX-512 kernels can return with the upper halves of the vector registers dirty
/// (no `vzeroupper`). Code compiled for baseline x86-64 (legacy SSE encoding, as ours is) then
/// pays a state-transition penalty on every vector instruction on that thread: measured here, a
/// softmax over 32 M floats went from 0.4 s to 11 s after one parallel GEMM. Clearing the state on
/// the threads that ran the GEMM (all rayon workers after a parallel one) costs microseconds.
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

impl CpuFloat for f32 {
    gemm_impl!(f32);
    #[inline]
    fn erf(self) -> f32 {
        ptr_core::ops::erf_f64(self as f64) as f32
    }
}

impl CpuFloat for f64 {
    gemm_impl!(f64);
    #[inline]
    fn erf(self) -> f64 {
        ptr_core::ops::erf_f64(self)
    }
}
