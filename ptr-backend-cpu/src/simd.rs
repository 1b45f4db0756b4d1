//! Runtime selection of wider vector instructions for hot row kernels. The crate is compiled for
//! baseline x86-64 (SSE2); `dispatch!` runs a `#[inline(always)]` kernel body through a wrapper
//! compiled with AVX-512 or AVX2+FMA when the CPU has them, so the same loops are vectorised
//! 16 or 8 lanes wide. The compiler clears the upper vector state (`vzeroupper`) when such a
//! wrapper returns, so the baseline code after it pays no transition penalty.
//!
//! Tests can force a level for every thread and count the calls it received (`forced`), so every
//! level the CPU supports is tested, not only the one `detected` picks.

/// Which instruction set the running CPU offers for the wrappers.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Level {
    Avx512,
    Avx2,
    Baseline,
}

impl Level {
    /// Whether the running CPU can execute this level's wrapper.
    pub fn supported(self) -> bool {
        match self {
            Level::Baseline => true,
            Level::Avx2 => detected() != Level::Baseline,
            Level::Avx512 => detected() == Level::Avx512,
        }
    }
}

/// The level `dispatch!` runs: the forced one if any (counted), else the detected one.
#[inline]
pub fn level() -> Level {
    match forced::get() {
        Some(l) => {
            forced::count(l);
            l
        }
        None => detected(),
    }
}

/// The best level the CPU supports (the feature checks are cached by std).
#[inline]
pub fn detected() -> Level {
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
                // SAFETY: the CPU supports the wrapper's features (`level` returns the detected
                // level, or one `forced::with_level` checked with `supported`).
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

/// Test control of `dispatch!`: a level forced for every thread (so rayon workers follow) and the
/// number of calls it received while forced. Unforced, `level` pays one relaxed atomic load.
pub mod forced {
    use super::Level;
    use std::sync::atomic::{AtomicU8, AtomicUsize, Ordering};
    use std::sync::Mutex;

    const LEVELS: [Level; 3] = [Level::Avx512, Level::Avx2, Level::Baseline];
    /// 0: none forced, else 1 + the index in `LEVELS`.
    static FORCED: AtomicU8 = AtomicU8::new(0);
    static CALLS: [AtomicUsize; 3] = [const { AtomicUsize::new(0) }; 3];
    /// One forcing test at a time.
    static LOCK: Mutex<()> = Mutex::new(());

    fn index(l: Level) -> usize {
        LEVELS.iter().position(|&x| x == l).unwrap()
    }

    /// The forced level, if any.
    #[inline]
    pub fn get() -> Option<Level> {
        match FORCED.load(Ordering::Relaxed) {
            0 => None,
            i => Some(LEVELS[i as usize - 1]),
        }
    }

    pub(crate) fn count(l: Level) {
        CALLS[index(l)].fetch_add(1, Ordering::Relaxed);
    }

    /// Dispatched calls that ran `l`'s wrapper while it was forced (by any caller so far).
    pub fn calls(l: Level) -> usize {
        CALLS[index(l)].load(Ordering::Relaxed)
    }

    /// Runs `f` with every `dispatch!` (on any thread) taking `level`, which the CPU must
    /// support (panics otherwise). Callers are serialised; other work running meanwhile in the
    /// process takes the level too, which changes no result.
    pub fn with_level<R>(level: Level, f: impl FnOnce() -> R) -> R {
        assert!(level.supported(), "forcing {level:?}, which this CPU lacks");
        let _lock = LOCK.lock().unwrap_or_else(|e| e.into_inner());
        struct Reset;
        impl Drop for Reset {
            fn drop(&mut self) {
                FORCED.store(0, Ordering::Relaxed);
            }
        }
        let _reset = Reset;
        FORCED.store(1 + index(level) as u8, Ordering::Relaxed);
        f()
    }
}
