//! Runtime selection of wider vector instructions for hot row kernels. The crate is compiled for
//! baseline x86-64 (SSE2); `dispatch!` runs a `#[inline(always)]` kernel body through a wrapper
//! compiled with AVX-512 or AVX2+FMA when the CPU has them, so the same loops are vectorised
//! 16 or 8 lanes wide. The compiler clears the upper vector state (`vzeroupper`) when such a
//! wrapper returns, so the baseline code after it pays no transition penalty.

/// Which instruction set the running CPU offers for the wrappers.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Level {
    Avx512,
    Avx2,
    Baseline,
}

/// The best level the CPU supports (the feature checks are cached by std).
#[inline]
pub fn level() -> Level {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        let avx2 = has!("avx2") && has!("fma");
        // Every feature the AVX-512 wrapper enables (some AVX-512 CPUs lack VL/DQ).
        if avx2 && has!("avx512f") && has!("avx512vl") && has!("avx512dq") {
            return Level::Avx512;
        }
        if avx2 {
            return Level::Avx2;
        }
    }
    Level::Baseline
}

/// `dispatch!(kernel(args...))` calls the generic `#[inline(always)]` function `kernel` through a
/// wrapper compiled for the best available instruction set.
macro_rules! dispatch {
    ($f:ident ( $($arg:expr),* $(,)? )) => {{
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
            unsafe fn wide512<R>(f: impl FnOnce() -> R) -> R {
                f()
            }
            #[target_feature(enable = "avx2,fma")]
            unsafe fn wide256<R>(f: impl FnOnce() -> R) -> R {
                f()
            }
            match $crate::simd::level() {
                // SAFETY: the CPU supports the wrapper's features (checked by `level`).
                $crate::simd::Level::Avx512 => unsafe { wide512(|| $f($($arg),*)) },
                // SAFETY: as above.
                $crate::simd::Level::Avx2 => unsafe { wide256(|| $f($($arg),*)) },
                $crate::simd::Level::Baseline => $f($($arg),*),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            $f($($arg),*)
        }
    }};
}
pub(crate) use dispatch;
