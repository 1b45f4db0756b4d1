//! The backend conformance suite (ptr_core::testing::conformance) on the CPU backend, in f32 and
//! f64, plain and under Autodiff (which must not change any forward value). On the plain
//! backends, every fused attention call of the multi-block case must have run at least two query
//! blocks per head, so the accumulation of dk and dv across blocks is what the suite compares.
//! The checks that reach the `simd::dispatch!` row kernels run again at every level this CPU
//! supports, not only the detected one.

use ptr_backend_cpu::simd::{forced, Level};
use ptr_backend_cpu::{CpuBackend, CpuDevice};
use ptr_core::testing::conformance as c;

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

/// The checks that reach every dispatched kernel (elementwise maps, broadcast zips, mask fill,
/// strided gathers, the attention softmax and its backward) on serial and parallel-chunk sizes;
/// their references are f64 host computations, their tolerances the suite's.
fn dispatched_checks<B: ptr_core::backend::Backend<Device = CpuDevice>>() {
    let dev = CpuDevice;
    c::unary_ops::<B>(&dev);
    c::binary_ops_broadcast::<B>(&dev);
    c::scalar_ops_and_clamp::<B>(&dev);
    c::compare_where_mask::<B>(&dev);
    c::layout_ops::<B>(&dev);
    c::activations::<B>(&dev);
    c::softmax_family::<B>(&dev);
    c::attention_check::<B>(&dev);
}

/// Each row-kernel level this CPU supports, in f32 and f64: the AVX-512 wrappers are skipped with
/// the reason on a CPU without them (failed under `PTR_REQUIRE_AVX512=1`).
#[test]
fn row_kernels_at_every_supported_level() {
    let test = "row_kernels_at_every_supported_level";
    println!(
        "{test}: this CPU's detected level is {:?}",
        ptr_backend_cpu::simd::detected()
    );
    for level in [Level::Avx512, Level::Avx2, Level::Baseline] {
        let path = format!("the {level:?} row-kernel wrappers");
        if level == Level::Avx512 {
            if !ptr_backend_cpu::avx512_gate::runs(test, &path, level.supported()) {
                continue;
            }
        } else if !level.supported() {
            println!("{test}: skipped {path}: this CPU lacks AVX2+FMA");
            continue;
        } else {
            println!("{test}: running {path}");
        }
        let before = forced::calls(level);
        forced::with_level(level, || {
            dispatched_checks::<CpuBackend<f32>>();
            dispatched_checks::<CpuBackend<f64>>();
        });
        let ran = forced::calls(level) - before;
        assert!(ran > 0, "{path}: no dispatched call ran it");
        println!("{test}: {path}: {ran} dispatched calls agree with the f64 references");
    }
}
