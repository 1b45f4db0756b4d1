//! The backend conformance suite (ptr_core::testing::conformance) on the CPU backend, in f32 and
//! f64, plain and under Autodiff (which must not change any forward value). On the plain
//! backends, every fused attention call of the multi-block case must have run at least two query
//! blocks per head, so the accumulation of dk and dv across blocks is what the suite compares.

/// Panics unless the fused call `call` just made on this thread ran >= 2 query blocks per head.
fn assert_multi_block(call: &str) {
    let run = ptr_backend_cpu::take_last_attention_blocks()
        .unwrap_or_else(|| panic!("attention {call}: the fused CPU kernel did not run"));
    assert_eq!(
        run.backward,
        call.starts_with("backward"),
        "attention {call}: the last fused call was {run:?}"
    );
    assert!(
        run.min_blocks_per_head >= 2,
        "attention {call}: {run:?}, the case must split every head's queries into >= 2 blocks"
    );
    println!("attention {call}: {run:?}");
}

mod f32_plain {
    ptr_core::backend_conformance_tests!(
        ptr_backend_cpu::CpuBackend<f32>,
        ptr_backend_cpu::CpuDevice,
        fused_attention_probe = crate::assert_multi_block
    );
}

mod f64_plain {
    ptr_core::backend_conformance_tests!(
        ptr_backend_cpu::CpuBackend<f64>,
        ptr_backend_cpu::CpuDevice,
        fused_attention_probe = crate::assert_multi_block
    );
}

mod f32_autodiff {
    ptr_core::backend_conformance_tests!(
        ptr_backend_cpu::CpuAutodiff<f32>,
        ptr_backend_cpu::CpuDevice
    );
}
