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
            let par = if par { Par::rayon(0) } else { Par::Seq };
            matmul(c, Accum::Replace, a, b, 1.0, par);
        }
    };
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
