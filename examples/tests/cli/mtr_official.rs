//! The `ptr` binary end to end against the official MTR (`shared/data/mtr/README.md`):
//! `ptr features` on the real scenario, `ptr import-mtr` of the official weights, `ptr forward`
//! with the imported checkpoint: the fixture's predictions and eval-mode losses; `ptr visualize`
//! draws the imported checkpoint's predictions. Also `ptr forward` straight from the official
//! state_dict on the fixture's own inputs.
//!
//! Tolerances (per tensor, times README section 5's float32 noise; derivations in ptr-tests'
//! `mtr_official_forward.rs` and `mtr_official_e2e.rs`): 4 on the fixture's inputs; 16 from our
//! own features (1-ulp input differences and two KNN near-ties move the decoder by up to 7.2 times
//! the noise). Index tensors equal, NMS picks exact. Losses 1e-6 relative (seen 1.9e-7).

use std::path::Path;
use std::process::Command;

use ptr_core::record::{read_safetensors, TensorFile};
use ptr_models::scenario::fixtures::require_fixture;

const NOISE: &[(&str, f64)] = &[
    ("dec.pred_dense_trajs", 4.4e-6),
    ("dec.layer0.pred_scores", 5.3e-8),
    ("dec.layer1.pred_scores", 5.6e-8),
    ("dec.layer0.pred_trajs", 1.7e-7),
    ("dec.layer1.pred_trajs", 1.5e-7),
    ("out.pred_scores", 1.3e-9),
    ("out.pred_trajs", 1.4e-7),
];

fn ptr(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_ptr"))
        .args(args)
        .output()
        .expect("runs ptr");
    assert!(
        out.status.success(),
        "ptr {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn compare(got: &TensorFile, want: &TensorFile, factor: f64) {
    for &(name, noise) in NOISE {
        let (g, w) = (got.get(name).unwrap(), want.get(name).unwrap());
        assert_eq!(g.shape, w.shape, "{name}");
        let dev = g
            .to_f64()
            .iter()
            .zip(w.to_f64())
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        eprintln!("{name}: {dev:.3e} (tol {:.1e})", factor * noise);
        assert!(dev <= factor * noise, "{name}: {dev:.3e}");
    }
    for name in [
        "dec.layer0.map_collected_idxs",
        "dec.layer1.map_collected_idxs",
        "out.selected_idxs",
    ] {
        assert_eq!(
            got.get(name).unwrap().to_i64(),
            want.get(name).unwrap().to_i64(),
            "{name}"
        );
    }
    for (name, t) in got
        .tensors
        .iter()
        .filter(|(k, _)| k.starts_with("loss_evalbn."))
    {
        let (a, b) = (t.to_f64()[0], want.get(name).unwrap().to_f64()[0]);
        eprintln!("{name}: ours {a} official {b}");
        assert!((a - b).abs() <= 1e-6 * b.abs(), "{name}: {a} vs {b}");
    }
    assert!(got.get("loss_evalbn.total").is_some(), "losses written");
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn features_import_forward_reproduce_official_mtr() {
    let (Some(rec), Some(w), Some(scene)) = (
        require_fixture("womd/motion_data_one_scenario.tfrecord"),
        require_fixture("mtr/mtr_small_seed0.safetensors"),
        require_fixture("mtr/637f20cafde22ff8_small.safetensors"),
    ) else {
        return;
    };
    let want = read_safetensors(&scene).unwrap();
    let tmp = tempfile::tempdir().expect("temporary directory");
    let d = tmp.path();
    let (inputs, run, out) = (
        d.join("in.safetensors"),
        d.join("run"),
        d.join("out.safetensors"),
    );
    ptr(&[
        "features",
        "--scenario",
        s(&rec),
        "--out",
        s(&inputs),
        "--official-typo",
    ]);
    ptr(&[
        "import-mtr",
        "--state-dict",
        s(&w),
        "--config",
        "official-small",
        "--out",
        s(&run),
        "--intention-points-tensors",
        s(&scene),
    ]);
    ptr(&[
        "forward",
        "--model",
        "mtr",
        "--config",
        "official-small",
        "--weights",
        s(&run),
        "--inputs",
        s(&inputs),
        "--out",
        s(&out),
    ]);
    compare(&read_safetensors(&out).unwrap(), &want, 16.0);

    // The imported checkpoint draws like any other.
    let png = d.join("pred.png");
    ptr(&[
        "visualize",
        "--scenario",
        s(&rec),
        "--checkpoint",
        s(&run),
        "--official-typo",
        "--out",
        s(&png),
    ]);
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.len() > 1000 && bytes.starts_with(b"\x89PNG"), "a PNG");

    // Straight from the state_dict on the fixture's inputs (intention points from its const.*).
    ptr(&[
        "forward",
        "--model",
        "mtr",
        "--config",
        "official-small",
        "--weights",
        s(&w),
        "--inputs",
        s(&scene),
        "--out",
        s(&out),
    ]);
    compare(&read_safetensors(&out).unwrap(), &want, 4.0);

    // The PTR path with every component off is MTR: the same outputs from the same state_dict.
    let ptr_out = d.join("ptr_none.safetensors");
    let common = [
        "--config",
        "official-small",
        "--weights",
        s(&w),
        "--inputs",
        s(&scene),
    ];
    let args = [
        &["forward", "--model", "ptr", "--components", "none"][..],
        &common,
        &["--out", s(&ptr_out)],
    ];
    ptr(&args.concat());
    compare(&read_safetensors(&ptr_out).unwrap(), &want, 4.0);
    // With its components the official state_dict lacks their parameters: an error, not a model.
    let all = [
        &["forward", "--model", "ptr", "--components", "all"][..],
        &common,
        &["--out", s(&ptr_out)],
    ];
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ptr"))
        .args(all.concat())
        .output()
        .unwrap();
    assert!(
        !o.status.success(),
        "PTR with components from an MTR state_dict must fail"
    );
}
