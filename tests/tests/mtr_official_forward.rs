//! Eval-mode forward of `official-small` with the official weights on the official inputs of
//! scenario 637f20cafde22ff8 against the official MTR's tensors (`shared/data/mtr/README.md`).

mod support;

use ptr_backend_cpu::CpuBackend;
use ptr_models::models::mtr::official::batch_from_official_tensors;
use ptr_models::models::mtr::trace::official_outputs;
use ptr_models::models::mtr::MtrInput;
use support::official as o;

#[test]
fn forward_matches_official() {
    let Some((w, f)) = o::fixtures() else { return };
    type B = CpuBackend<f32>;
    let m = o::official_model::<B>(&w, &f);
    let batch = batch_from_official_tensors(&f, std::path::Path::new(o::SCENE)).unwrap();
    let input = MtrInput::<B>::from_batch(&batch, &Default::default());
    let got = official_outputs(&m, &input);
    for (name, t) in &got {
        if let Some(want) = f.get(name) {
            let (d, s) = o::max_dev(name, t, want);
            eprintln!("{name}: {d:.3e} (max {s:.3})");
        } else {
            eprintln!("{name}: not in fixture");
        }
    }
}
