//! `ptr forward --model gameformer --config official` with the official seed-0 weights on the
//! fixture's inputs writes the fixture's `enc.*` / `dec.*` / `loss.*` / `metrics.*` / `test.*`
//! (`shared/data/gameformer/README.md` section 4). Tolerances: README 7's atol per tensor (4 to 15
//! times the official code's own f32 noise), rtol 1e-6 on the loss and metrics (README 7), the
//! selected plan within 2e-4 m (ptr-tests' `gameformer_official_loss.rs` says why), collision and
//! miss exact; argmax modes may differ only where the stored top-2 gap is a near-tie (<= 1e-5).
//! `ptr info --model gameformer` counts the official model's trainable values. Bad inputs (a
//! missing or mis-shaped tensor, weights without a config) are errors naming file and tensor.

use std::process::Command;

use ptr_core::record::{read_safetensors, write_safetensors, HostTensor, TensorFile};
use ptr_models::scenario::fixtures::require_fixture;

use crate::support::{ptr, tmpdir};

/// README 7's atol of the compared tensors (`{k}` = any level).
fn atol(name: &str) -> f64 {
    match name.rsplit('.').next().unwrap() {
        "encodings" | "fusion_layer0_out" | "content" | "interactions" => 2e-5,
        "scores" => 3e-6,
        "future_encoding" => 5e-4,
        "futures_pooled" | "interaction" => 5e-5,
        "query" => 1e-5,
        _ => 5e-5,
    }
}

fn max_dev(got: &HostTensor, want: &HostTensor) -> f64 {
    got.to_f64()
        .iter()
        .zip(want.to_f64())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

fn fails(args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_ptr"))
        .args(args)
        .output()
        .unwrap();
    assert!(!o.status.success(), "{args:?} must fail");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The fixture's `input.*` alone in `dir/inputs.safetensors`, so every output comes from the model.
fn inputs_only(want: &TensorFile, dir: &std::path::Path) -> std::path::PathBuf {
    let inputs = TensorFile {
        tensors: want
            .tensors
            .iter()
            .filter(|(k, _)| k.starts_with("input."))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect(),
        metadata: want.metadata.clone(),
    };
    let in_path = dir.join("inputs.safetensors");
    write_safetensors(&in_path, &inputs).unwrap();
    in_path
}

/// A training run's directory (the trainer's layout: `checkpoints/ckpt-*/{model.safetensors,
/// config.json, ...}`, here holding the official weights at step 0) is a `--weights` of its own:
/// no `--config`, and the outputs are the official ones.
#[test]
fn forward_gameformer_reads_a_training_run_directory() {
    use ptr_core::prelude::{AdamW, AdamWConfig};
    use ptr_models::models::gameformer::official::load_official_state_dict;
    use ptr_models::models::gameformer::GameFormerConfig;
    use ptr_models::train::checkpoint::{save_checkpoint, TrainerState};
    let (Some(weights), Some(scene)) = (
        require_fixture("gameformer/gf_seed0.safetensors"),
        require_fixture("gameformer/637f20cafde22ff8.safetensors"),
    ) else {
        return;
    };
    let tmp = tmpdir();
    let want = read_safetensors(&scene).unwrap();
    let in_path = inputs_only(&want, tmp.path());
    let cfg = GameFormerConfig::official();
    let mut m = cfg
        .init::<ptr_backend_cpu::CpuAutodiff<f32>>(&Default::default(), 0)
        .unwrap();
    load_official_state_dict(&mut m, &weights).unwrap();
    let run = tmp.path().join("run");
    save_checkpoint(
        &run.join("checkpoints"),
        &m,
        &AdamW::new(AdamWConfig::default()),
        &TrainerState::new(0),
        &serde_json::to_string(&cfg).unwrap(),
    )
    .unwrap();
    let out_path = tmp.path().join("out.safetensors");
    let arg = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let (r, i, o) = (arg(&run), arg(&in_path), arg(&out_path));
    ptr(&[
        "forward",
        "--model",
        "gameformer",
        "--weights",
        &r,
        "--inputs",
        &i,
        "--out",
        &o,
    ]);
    let got = read_safetensors(&out_path).unwrap();
    for key in [
        "enc.encodings",
        "dec.level4.interactions",
        "dec.level4.scores",
    ] {
        let d = max_dev(got.get(key).unwrap(), want.get(key).unwrap());
        assert!(d <= atol(key), "{key}: {d:.2e}");
    }
    // A directory that is no checkpoint names what is missing.
    let e = fails(&[
        "forward",
        "--model",
        "gameformer",
        "--weights",
        &arg(tmp.path()),
        "--inputs",
        &i,
        "--out",
        &o,
    ]);
    assert!(e.contains("no checkpoint"), "{e}");
}

#[test]
fn forward_gameformer_reproduces_the_official_outputs() {
    let (Some(weights), Some(scene)) = (
        require_fixture("gameformer/gf_seed0.safetensors"),
        require_fixture("gameformer/637f20cafde22ff8.safetensors"),
    ) else {
        return;
    };
    let tmp = tmpdir();
    let want = read_safetensors(&scene).unwrap();
    let in_path = inputs_only(&want, tmp.path());
    let out_path = tmp.path().join("out.safetensors");
    let (w, i, o) = (
        weights.to_str().unwrap(),
        in_path.to_str().unwrap(),
        out_path.to_str().unwrap(),
    );
    ptr(&[
        "forward",
        "--model",
        "gameformer",
        "--config",
        "official",
        "--weights",
        w,
        "--inputs",
        i,
        "--out",
        o,
    ]);
    let got = read_safetensors(&out_path).unwrap();
    let mut compared = 0;
    let mut worst = (0.0f64, String::new());
    for (key, wt) in want
        .tensors
        .iter()
        .filter(|(k, _)| k.starts_with("enc.") || k.starts_with("dec."))
    {
        let g = got
            .get(key)
            .unwrap_or_else(|| panic!("output lacks `{key}`"));
        assert_eq!(g.shape, wt.shape, "{key}: shape");
        let d = max_dev(g, wt);
        assert!(
            d <= atol(key),
            "{key}: max deviation {d:.2e} > {:.0e}",
            atol(key)
        );
        if d / atol(key) > worst.0 {
            worst = (d / atol(key), format!("{key} {d:.2e}"));
        }
        compared += 1;
    }
    eprintln!(
        "{compared} enc/dec tensors; largest deviation / atol: {:.2} ({})",
        worst.0, worst.1
    );
    assert!(compared >= 38, "only {compared} enc/dec tensors compared");
    let scalar = |f: &TensorFile, k: &str| f.get(k).unwrap_or_else(|| panic!("`{k}`")).to_f64()[0];
    for k in [
        "loss.total",
        "loss.level0.il",
        "loss.level4.il",
        "loss.level4.inter",
        "metrics.plannerADE",
        "metrics.plannerFDE",
        "metrics.predictorADE",
        "metrics.predictorFDE",
    ] {
        let (g, w) = (scalar(&got, k), scalar(&want, k));
        assert!((g - w).abs() <= 1e-6 * w.abs(), "{k}: {g} vs official {w}");
    }
    for k in ["test.collision", "test.miss"] {
        assert_eq!(
            got.get(k).unwrap().to_f64(),
            want.get(k).unwrap().to_f64(),
            "{k}"
        );
    }
    let (gm, wm, gap) = (
        got.get("test.best_mode").unwrap().to_i64(),
        want.get("test.best_mode").unwrap().to_i64(),
        want.get("test.best_mode_gap").unwrap().to_f64(),
    );
    for (j, ((a, b), g)) in gm.iter().zip(&wm).zip(&gap).enumerate() {
        assert!(
            a == b || *g <= 1e-5,
            "agent row {j}: mode {a} vs {b}, gap {g:.1e}"
        );
    }
    let d_plan = max_dev(
        got.get("test.plan").unwrap(),
        want.get("test.plan").unwrap(),
    );
    // Heading (column 2) follows the plan's step differences; the xy columns decide the 2e-4.
    let xy = |f: &TensorFile| {
        let v = f.get("test.plan").unwrap().to_f64();
        HostTensor::f64(
            vec![v.len() / 3, 2],
            v.chunks(3).flat_map(|c| [c[0], c[1]]).collect(),
        )
    };
    let d_xy = max_dev(&xy(&got), &xy(&want));
    assert!(
        d_xy <= 2e-4,
        "test.plan xy: {d_xy:.2e} (with heading {d_plan:.2e})"
    );

    // Bad inputs name the file and the tensor.
    let bad_input = |name: &str, edit: &dyn Fn(&mut TensorFile)| {
        let mut file = read_safetensors(&in_path).unwrap();
        edit(&mut file);
        let path = tmp.path().join(name);
        write_safetensors(&path, &file).unwrap();
        let p = path.to_str().unwrap();
        let args = ["forward", "--model", "gameformer", "--config", "official"];
        fails(&[&args[..], &["--weights", w, "--inputs", p, "--out", o]].concat())
    };
    let err = bad_input("missing.safetensors", &|f| {
        f.tensors.remove("input.neighbors");
    });
    assert!(
        err.contains("missing.safetensors") && err.contains("input.neighbors"),
        "{err}"
    );
    let err = bad_input("shaped.safetensors", &|f| {
        let lanes = f.tensors.get_mut("input.map_lanes").unwrap();
        let keep = lanes.numel() / 16 * 15;
        let mut shape = lanes.shape.clone();
        shape[4] = 15;
        let values = lanes.to_f64()[..keep].iter().map(|&v| v as f32).collect();
        *lanes = HostTensor::f32(shape, values);
    });
    assert!(
        err.contains("shaped.safetensors") && err.contains("input.map_lanes"),
        "{err}"
    );
    let err = fails(&[
        "forward",
        "--model",
        "gameformer",
        "--weights",
        w,
        "--inputs",
        i,
        "--out",
        o,
    ]);
    assert!(err.contains("--config"), "{err}");

    let info = ptr(&["info", "--model", "gameformer", "--config", "official"]);
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(v["params"], 15_063_277, "{v}");
}
