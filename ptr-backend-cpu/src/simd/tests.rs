//! Every `dispatch!` level this CPU supports, not only the detected one, against the f64 host
//! references of the core's conformance suite: the checks below reach every dispatched kernel
//! (elementwise maps, broadcast zips, mask fill, strided gathers, the attention softmax and its
//! backward), in f32 and f64, on serial and on parallel-chunk sizes. Tolerances are the suite's.

use super::forced::{calls, with_level};
use super::Level;
use crate::{CpuBackend, CpuDevice};
use ptr_core::testing::conformance as c;

fn checks<B: ptr_core::backend::Backend<Device = CpuDevice>>() {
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

#[test]
fn row_kernels_at_every_supported_level() {
    let test = "row_kernels_at_every_supported_level";
    for level in [Level::Avx512, Level::Avx2, Level::Baseline] {
        let path = format!("the {level:?} row-kernel wrappers");
        if level == Level::Avx512 {
            if !crate::avx512_gate::runs(test, &path, level.supported()) {
                continue;
            }
        } else if !level.supported() {
            println!("{test}: skipped {path}: this CPU lacks AVX2+FMA");
            continue;
        } else {
            println!("{test}: running {path}");
        }
        let before = calls(level);
        with_level(level, || {
            checks::<CpuBackend<f32>>();
            checks::<CpuBackend<f64>>();
        });
        let ran = calls(level) - before;
        assert!(ran > 0, "{path}: no dispatched call ran it");
        println!("{test}: {path}: {ran} dispatched calls agree with the f64 references");
    }
}
