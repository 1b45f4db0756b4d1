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
