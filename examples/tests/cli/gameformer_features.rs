//! `ptr features --model gameformer` on the real scenario writes the official GameFormer pipeline's
//! `input.*` tensors (`shared/data/gameformer/README.md` section 4.1) bit for bit (ptr-tests'
//! `gameformer_features.rs` checks the library path and the rationale); an unknown model is an error
//! naming the flag.

use std::process::Command;

use ptr_core::record::read_safetensors;
use ptr_models::scenario::fixtures::require_fixture;

use crate::support::{ptr, tmpdir};

#[test]
fn features_gameformer_writes_the_fixture_inputs() {
    let (Some(rec), Some(scene)) = (
        require_fixture("womd/motion_data_one_scenario.tfrecord"),
        require_fixture("gameformer/637f20cafde22ff8.safetensors"),
    ) else {
        return;
    };
    let tmp = tmpdir();
    let out = tmp.path().join("gf.safetensors");
    let (rec_s, out_s) = (rec.to_str().unwrap(), out.to_str().unwrap());
    ptr(&[
        "features",
        "--model",
        "gameformer",
        "--scenario",
        rec_s,
        "--out",
        out_s,
    ]);
    let (got, want) = (
        read_safetensors(&out).unwrap(),
        read_safetensors(&scene).unwrap(),
    );
    let mut n = 0;
    for (key, w) in want.tensors.iter().filter(|(k, _)| k.starts_with("input.")) {
        if key == "input.ref_line" {
            assert!(got.get(key).is_none(), "ref_line is not built");
            continue;
        }
        let g = got
            .get(key)
            .unwrap_or_else(|| panic!("output lacks `{key}`"));
        assert_eq!(g.shape, w.shape, "{key}: shape");
        assert_eq!(g.to_f64(), w.to_f64(), "{key}: values");
        n += 1;
    }
    assert_eq!(n, 9, "input tensors compared");
    assert_eq!(
        got.metadata.get("timesteps"),
        want.metadata.get("timesteps")
    );

    let bad = Command::new(env!("CARGO_BIN_EXE_ptr"))
        .args([
            "features",
            "--model",
            "gamefromer",
            "--scenario",
            rec_s,
            "--out",
            out_s,
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        !bad.status.success() && err.contains("--model gamefromer"),
        "{err}"
    );
}
