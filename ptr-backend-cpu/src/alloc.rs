//! Allocator tuning for tensor-sized buffers. With glibc's defaults, a freed buffer above the
//! (dynamic) mmap threshold goes back to the kernel, and so does free memory at the top of a heap
//! beyond the trim threshold; the next tensor of that size is then page-faulted and zeroed again
//! by the kernel. A transformer layer's forward+backward allocates and frees such buffers by the
//! dozen: measured on the bench's encoder layer (B8 N256), 17 k page faults and ~45 ms of kernel
//! time per step, 85% of which goes away when freed memory stays in the process. So, once per
//! process, the CPU backend raises the mmap threshold to glibc's maximum (32 MiB) and the trim
//! threshold to 1 GiB: memory freed by tensors is kept for reuse (as PyTorch's caching allocators
//! do) rather than returned. Set `PTR_CPU_MALLOC_TUNE=0` to keep the allocator's defaults.

use std::sync::Once;

static TUNE: Once = Once::new();

/// Applies the tuning on first use (a no-op off glibc or when disabled by the environment).
#[inline]
pub fn tune_once() {
    TUNE.call_once(tune);
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn tune() {
    if std::env::var("PTR_CPU_MALLOC_TUNE").is_ok_and(|v| v == "0") {
        return;
    }
    // From glibc's <malloc.h>.
    const M_TRIM_THRESHOLD: i32 = -1;
    const M_MMAP_THRESHOLD: i32 = -3;
    extern "C" {
        fn mallopt(param: i32, value: i32) -> i32;
    }
    // SAFETY: `mallopt` only changes allocator parameters; glibc accepts it at any time and
    // rejects (returns 0 for) out-of-range values, leaving the defaults.
    unsafe {
        mallopt(M_MMAP_THRESHOLD, 32 << 20);
        mallopt(M_TRIM_THRESHOLD, 1 << 30);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn tune() {}

/// `vec![value; n]`, filled by the rayon pool when large. A fresh output buffer is filled before
/// the (parallel) kernel that overwrites it; filling it on the calling thread alone was the
/// largest serial part of the encoder layer's step (the bench's profile: ~5% of all samples, all
/// on the main thread while the workers waited).
pub fn filled<T: Copy + Send + Sync>(n: usize, value: T) -> Vec<T> {
    use rayon::prelude::*;
    if n < crate::elementwise::PAR_MIN {
        return vec![value; n];
    }
    let mut out = Vec::with_capacity(n);
    out.spare_capacity_mut()[..n]
        .par_chunks_mut(crate::elementwise::CHUNK)
        .for_each(|c| {
            for x in c {
                x.write(value);
            }
        });
    // SAFETY: the first `n` elements were just written.
    unsafe { out.set_len(n) };
    out
}
