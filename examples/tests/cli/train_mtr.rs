//! Runs the README's main job, `train_mtr --quick`, with a small budget (8 training scenes, 4
//! steps, 6 held-out scenes; the same code path as the full `--quick` run, which takes minutes):
//! exit status 0, the final JSON line's schema, and its constant-velocity metrics against the
//! baseline evaluated here on the held-out shards the run wrote. Also the run's step log, the
//! skipped-scene counts and the plot of the log.
//!
//! The example binary is built by `cargo test` next to this test's directory
//! (`target/<profile>/examples/train_mtr`); run alone (`--test cli`), cargo does not
//! build examples, so the test builds it with the same cargo and profile.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::support::{keys, read_all, run_ok, tmpdir};
use ptr_models::metrics::baselines::Baseline;
use ptr_models::metrics::evaluate::evaluate_baseline;
use ptr_models::train::mtr::headline_metrics;

fn train_mtr_exe() -> PathBuf {
    example_exe("train_mtr")
}

/// `target/<profile>/examples/<name>`, building it when absent.
pub fn example_exe(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    // target/<profile>/deps/cli-<hash>
    let profile_dir = exe.parent().and_then(Path::parent).unwrap();
    let path = profile_dir
        .join("examples")
        .join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    if !path.exists() {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let target_dir = profile_dir.parent().unwrap();
        let mut cmd = Command::new(cargo);
        cmd.args(["build", "-p", "ptr-examples", "--example", name])
            .arg("--target-dir")
            .arg(target_dir)
            .current_dir(env!("CARGO_MANIFEST_DIR"));
        if profile_dir.file_name().is_some_and(|n| n == "release") {
            cmd.arg("--release");
        }
        let st = cmd.status().unwrap();
        assert!(st.success(), "building the {name} example failed");
    }
    assert!(path.exists(), "no example binary at {}", path.display());
    path
}

#[test]
fn train_mtr_quick_prints_the_metrics_of_model_and_baseline() {
    let tmp = tmpdir();
    let dir = tmp.path();
    let out = run_ok(
        &train_mtr_exe(),
        &[
            "--quick",
            "--train-scenes",
            "8",
            "--val-scenes",
            "6",
            "--max-steps",
            "4",
            "--eval-every",
            "0",
            "--out",
            dir.to_str().unwrap(),
        ],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last = stdout.lines().last().expect("no output");
    let v: serde_json::Value = serde_json::from_str(last).unwrap();
    let metrics = [
        "map",
        "min_ade",
        "min_fde",
        "miss_rate",
        "overlap_rate",
        "soft_map",
    ];
    let headline = [
        "min_ade",
        "min_ade_8s",
        "min_fde",
        "miss_rate",
        "miss_rate_8s",
    ];
    assert_eq!(
        keys(&v),
        ["constant_velocity", "headline", "model", "skipped_scenes"]
    );
    assert_eq!(keys(&v["skipped_scenes"]), ["eval", "train"]);
    // Constant velocity below is evaluated on all 6 held-out scenes and must equal the run's,
    // which is scored on the scenes the model was scored on: none may have been skipped.
    assert_eq!(v["skipped_scenes"]["eval"].as_u64(), Some(0), "{v}");
    assert_eq!(keys(&v["model"]), metrics);
    assert_eq!(keys(&v["constant_velocity"]), metrics);
    assert_eq!(keys(&v["headline"]), ["constant_velocity", "model"]);
    assert_eq!(keys(&v["headline"]["model"]), headline);
    assert_eq!(keys(&v["headline"]["constant_velocity"]), headline);
    for m in metrics {
        let x = v["model"][m].as_f64().unwrap();
        assert!(x.is_finite() && x >= 0.0, "model {m}: {x}");
    }
    // Constant velocity on the held-out shards the run wrote, evaluated here.
    let val = read_all(&format!("{}/synth_val/*", dir.display()));
    assert_eq!(val.len(), 6);
    let cv = evaluate_baseline(
        val.into_iter().map(Ok),
        Baseline::ConstantVelocity,
        false,
        false,
    )
    .unwrap()
    .report;
    let want = serde_json::to_value(cv.average).unwrap();
    assert_eq!(v["constant_velocity"], want);
    let h = headline_metrics(&cv);
    for k in headline {
        assert_eq!(
            v["headline"]["constant_velocity"][k].as_f64(),
            Some(h[k]),
            "{k}"
        );
    }
    // Four optimizer steps, logged.
    let log = std::fs::read_to_string(dir.join("train.jsonl")).unwrap();
    let steps: Vec<u64> = log
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|e| e.get("loss").is_some())
        .filter_map(|e| e["step"].as_u64())
        .collect();
    assert_eq!(steps.last(), Some(&4), "{log}");
    // The training count in the JSON is the log's last (cumulative) one.
    let last_train = log
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .rfind(|e| e["kind"] == "train")
        .unwrap();
    assert_eq!(
        v["skipped_scenes"]["train"].as_f64(),
        last_train["skipped_scenes"].as_f64(),
        "{log}"
    );
    // The plot of the log beside it: a PNG, one 320 x 200 panel per plotted scalar, 4 per row.
    let png = std::fs::read(dir.join("train.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let width = u32::from_be_bytes(png[16..20].try_into().unwrap());
    assert_eq!(
        width,
        4 * 320,
        "more than 4 panels expected (loss terms of every layer)"
    );
}
