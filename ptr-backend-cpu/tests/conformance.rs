//! The backend conformance suite (ptr_core::testing::conformance) on the CPU backend, in f32 and
//! f64, plain and under Autodiff (which must not change any forward value).

mod f32_plain {
    ptr_core::backend_conformance_tests!(
        ptr_backend_cpu::CpuBackend<f32>,
        ptr_backend_cpu::CpuDevice
    );
}

mod f64_plain {
    ptr_core::backend_conformance_tests!(
        ptr_backend_cpu::CpuBackend<f64>,
        ptr_backend_cpu::CpuDevice
    );
}

mod f32_autodiff {
    ptr_core::backend_conformance_tests!(
        ptr_backend_cpu::CpuAutodiff<f32>,
        ptr_backend_cpu::CpuDevice
    );
}
