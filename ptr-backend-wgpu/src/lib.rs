//! ptr-backend-wgpu: the [`Backend`](ptr_core::backend::Backend) on WGSL compute shaders, so every
//! model runs on any Vulkan / Metal / DX12 GPU (and on Mesa's lavapipe CPU driver, which is how CI
//! tests it). DESIGN.md section 4.
//!
//! - **Elements**: floats are f32 only (`FloatElem = f32`). Int tensors are stored as **i32** on the
//!   device (WGSL has no 64-bit ints): `int_from_vec` and int scalars outside `i32` panic, results
//!   wrap at 32 bits, and `int_to_vec` widens back to i64. Indices are therefore limited to < 2^31.
//!   Bool tensors are u32 0/1 words.
//! - **Layout**: tensors are contiguous row-major pooled buffers; layout ops are one strided copy
//!   kernel, elementwise ops one broadcast kernel family; each op gets a small info buffer of
//!   shapes/strides/scalars. Pipelines are cached by kernel + parameters, buffers pooled by
//!   power-of-two size class. Data is read back only by `*_to_vec`; `sync()` waits for the queue.
//! - **Device**: one process-wide context, created lazily and once on first use ([`WgpuDevice`]
//!   is a handle to it). Without an adapter every op panics with [`WgpuError::NoAdapter`], which says
//!   how to get one; call [`try_init`] first to handle that case.

mod backend;
mod context;
mod exprs;
mod kernels;
mod pool;
mod tensor;

pub use backend::WgpuBackend;
pub use context::WgpuError;
pub use tensor::{DType, GpuTensor};

/// Handle to the process-wide wgpu device (all handles are equal: there is one context).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct WgpuDevice;

/// Creates the wgpu context if needed; the error says how to get an adapter.
pub fn try_init() -> Result<(), WgpuError> {
    context::try_ctx().map(|_| ())
}

/// Whether an adapter and device are available.
pub fn is_available() -> bool {
    try_init().is_ok()
}

/// "name (backend, device type, driver)" of the adapter in use, or "unavailable: <reason>".
pub fn adapter_name() -> String {
    match context::try_ctx() {
        Ok(c) => {
            let a = &c.adapter;
            format!(
                "{} ({:?}, {:?}, {} {})",
                a.name, a.backend, a.device_type, a.driver, a.driver_info
            )
        }
        Err(e) => format!("unavailable: {e}"),
    }
}

/// Free buffers held by the pool: `(count, bytes)`.
pub fn pool_stats() -> (usize, u64) {
    match context::try_ctx() {
        Ok(c) => c.pool.stats(),
        Err(_) => (0, 0),
    }
}

/// Buffers the pool ever created in the size class holding `bytes` (tests of buffer reuse).
pub fn pool_created(bytes: u64) -> u64 {
    match context::try_ctx() {
        Ok(c) => c.pool.created(bytes, c.binding_limit),
        Err(_) => 0,
    }
}

/// For tests and examples: `true` when the GPU is usable. Without one it prints why `what` is
/// skipped and returns `false`, or panics when env `PTR_REQUIRE_WGPU=1` (CI on lavapipe).
#[track_caller]
pub fn available_or_skip(what: &str) -> bool {
    match try_init() {
        Ok(()) => true,
        Err(e) => {
            if std::env::var("PTR_REQUIRE_WGPU").as_deref() == Ok("1") {
                panic!("{what}: PTR_REQUIRE_WGPU=1 but {e}");
            }
            eprintln!("skipping {what}: {e}");
            false
        }
    }
}
