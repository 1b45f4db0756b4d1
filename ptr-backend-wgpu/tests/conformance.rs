//! The core's backend conformance suite on the wgpu backend, and on `Autodiff<WgpuBackend>` (whose
//! values must be those of the inner backend). Each test first checks for an adapter: without one
//! it prints why it skips and returns, unless `PTR_REQUIRE_WGPU=1`, where it fails.

use ptr_backend_wgpu::{available_or_skip, WgpuBackend, WgpuDevice};

/// The device, or an early return from the calling test when no adapter is available.
macro_rules! wgpu_device_or_skip {
    () => {{
        if !available_or_skip("wgpu conformance test") {
            return;
        }
        WgpuDevice
    }};
}

ptr_core::backend_conformance_tests!(WgpuBackend, wgpu_device_or_skip!());

mod autodiff {
    use super::*;
    use ptr_core::autodiff::Autodiff;
    ptr_core::backend_conformance_tests!(Autodiff<WgpuBackend>, wgpu_device_or_skip!());
}
