//! What every fuzz target links: an allocator that aborts the process on any single allocation
//! over [`MAX_ALLOCATION`], so that a length field taken on trust (a 4 GB record, tensor or
//! string) is a crash the fuzzer reports instead of an allocation that succeeds lazily. It does
//! the job of libFuzzer's `-malloc_limit_mb` without a sanitizer's malloc hooks (the targets run
//! without one for speed: the code under test is safe Rust); `-rss_limit_mb` still bounds the
//! total.

use std::alloc::{GlobalAlloc, Layout, System};

/// 512 MiB: far beyond any record of the seed corpora (each under 1 MB) or the largest tensor of
/// the modules loaded, far below the machine's memory.
pub const MAX_ALLOCATION: usize = 512 << 20;

pub struct Limited;

fn check(size: usize) {
    if size > MAX_ALLOCATION {
        // No formatting machinery here (it would allocate): a fixed message, then abort.
        let msg = b"ptr-fuzz: single allocation over 512 MiB (a length taken on trust?)\n";
        // SAFETY: writing a static buffer to stderr.
        unsafe { libc_write(2, msg.as_ptr(), msg.len()) };
        std::process::abort();
    }
}

extern "C" {
    #[link_name = "write"]
    fn libc_write(fd: i32, buf: *const u8, count: usize) -> isize;
}

// SAFETY: forwards to the system allocator unchanged after a size check.
unsafe impl GlobalAlloc for Limited {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        check(layout.size());
        System.alloc(layout)
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        check(layout.size());
        System.alloc_zeroed(layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        check(new_size);
        System.realloc(ptr, layout, new_size)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static ALLOCATOR: Limited = Limited;
