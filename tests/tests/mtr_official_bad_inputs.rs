//! Bad `input.*` files for `ptr forward` (`batch_from_official_tensors`): a missing tensor or a
//! tensor of the wrong shape is an error that names the file and the tensor, not a panic.

mod support;

use ptr_core::record::HostTensor;
use ptr_models::models::mtr::official::batch_from_official_tensors;
use std::path::Path;
use support::official as o;

#[test]
fn missing_or_misshaped_input_tensors_are_errors_naming_them() {
    let Some((_, f)) = o::fixtures() else { return };
    let path = Path::new("bad_inputs.safetensors");
    assert!(batch_from_official_tensors(&f, path).is_ok());

    let mut missing = f.clone();
    missing.tensors.remove("input.obj_trajs_mask");
    let e = batch_from_official_tensors(&missing, path)
        .map(|_| ())
        .expect_err("a missing tensor must be an error")
        .to_string();
    assert!(
        e.contains("bad_inputs.safetensors") && e.contains("input.obj_trajs_mask"),
        "{e}"
    );

    // `[b, no, 3]` with 2 coordinates instead of 3.
    let mut misshaped = f.clone();
    let mut shape = o::shape(&f, "input.obj_trajs_last_pos");
    *shape.last_mut().unwrap() = 2;
    let n = shape.iter().product();
    misshaped.tensors.insert(
        "input.obj_trajs_last_pos".into(),
        HostTensor::f32(shape, vec![0.0; n]),
    );
    let e = batch_from_official_tensors(&misshaped, path)
        .map(|_| ())
        .expect_err("a mis-shaped tensor must be an error")
        .to_string();
    assert!(
        e.contains("bad_inputs.safetensors") && e.contains("input.obj_trajs_last_pos"),
        "{e}"
    );
}
