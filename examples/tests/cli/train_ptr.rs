//! Runs `train_ptr --quick` with a small budget (12 training scenes, 3 steps per model, 4 held-out
//! scenes): exit status 0, the final JSON line's schema (`ptr`, `mtr`, `constant_velocity`, each
//! with `prediction`, `prediction_commands_given`, `planning`), constant velocity's prediction
//! metrics against the baseline evaluated here, MTR's two prediction entries equal (it reads no
//! commands), and the three plan pictures.

use crate::support::{keys, read_all, run_ok, tmpdir};
use crate::train_mtr::example_exe;
use ptr_models::metrics::baselines::Baseline;
use ptr_models::metrics::evaluate::evaluate_baseline;

#[test]
fn train_ptr_quick_reports_ptr_mtr_and_constant_velocity() {
    let tmp = tmpdir();
    let dir = tmp.path();
    let args = [
        "--quick",
        "--train-scenes",
        "12",
        "--val-scenes",
        "4",
        "--max-steps",
        "3",
        "--eval-every",
        "0",
        "--out",
        dir.to_str().unwrap(),
    ];
    let out = run_ok(&example_exe("train_ptr"), &args);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(keys(&v), ["constant_velocity", "mtr", "ptr"], "{v}");
    let prediction = [
        "map",
        "min_ade",
        "min_fde",
        "miss_rate",
        "overlap_rate",
        "soft_map",
    ];
    let planning = [
        "ade",
        "collision_rate",
        "fde",
        "miss_rate",
        "pe_1s",
        "pe_3s",
        "pe_5s",
    ];
    for m in ["ptr", "mtr", "constant_velocity"] {
        assert_eq!(keys(&v[m]["prediction"]), prediction, "{m}");
        assert_eq!(keys(&v[m]["prediction_commands_given"]), prediction, "{m}");
        assert_eq!(keys(&v[m]["planning"]), planning, "{m}");
        for k in planning {
            let x = v[m]["planning"][k].as_f64().unwrap();
            assert!(x.is_finite() && x >= 0.0, "{m} planning {k}: {x}");
        }
    }
    for m in ["ptr", "mtr"] {
        assert_eq!(v[m]["skipped_scenes"]["eval"].as_u64(), Some(0), "{v}");
    }
    assert_eq!(
        v["mtr"]["prediction"],
        v["mtr"]["prediction_commands_given"]
    );
    let val = read_all(&format!("{}/synth_val/*", dir.display()));
    assert_eq!(val.len(), 4);
    let cv = evaluate_baseline(
        val.into_iter().map(Ok),
        Baseline::ConstantVelocity,
        false,
        false,
    )
    .unwrap()
    .report;
    assert_eq!(
        v["constant_velocity"]["prediction"],
        serde_json::to_value(cv.average).unwrap()
    );
    for c in ["left", "straight", "right"] {
        let png = std::fs::read(dir.join(format!("ptr/plan_{c}.png"))).unwrap();
        assert!(
            png.starts_with(b"\x89PNG") && png.len() > 1000,
            "plan_{c}.png"
        );
    }
    for m in ["mtr", "ptr"] {
        assert!(dir.join(m).join("train.jsonl").exists(), "{m} log");
    }
}

/// The end-to-end check of issue 16 (`train_ptr --quick`, its full 480 steps per model, 40 of the
/// held-out scenes, seed 0): with the ego's command given, PTR's planning error at 5 s and its
/// planning miss rate are below MTR's and constant velocity's. Measured on two builds of the same
/// code (release; a dev-profile build, whose rounding makes another 480-step trajectory): pe_5s
/// PTR 7.08 / 7.98 m, MTR 8.56 / 8.56, CV 9.22; miss rate PTR 7.1 / 10.7 %, MTR 48.2 / 48.2, CV
/// 55.4; at half the budget (240 steps, seeds 0 and 1) the order held too (pe_5s 8.48 / 7.44 vs
/// MTR 10.30 / 9.32). PTR's *prediction* beating constant velocity is not asserted: at this
/// budget it depends on the rounding (minADE 0.98 vs 1.46 in release, 1.49 vs 1.46 in the dev
/// build). About 4-6 minutes on 2 cores.
#[test]
fn train_ptr_quick_plans_better_than_mtr_and_constant_velocity() {
    let tmp = tmpdir();
    let dir = tmp.path();
    let args = [
        "--quick",
        "--val-scenes",
        "40",
        "--max-seconds",
        "3000",
        "--eval-every",
        "0",
        "--out",
        dir.to_str().unwrap(),
    ];
    let out = run_ok(&example_exe("train_ptr"), &args);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let f = |m: &str, k: &str| v[m]["planning"][k].as_f64().unwrap();
    for k in ["pe_5s", "miss_rate"] {
        let p = f("ptr", k);
        for other in ["mtr", "constant_velocity"] {
            let o = f(other, k);
            assert!(p < o, "planning {k}: PTR {p} not below {other} {o}: {v}");
        }
    }
    let a = v["ptr"]["prediction"]["min_ade"].as_f64().unwrap();
    assert!(a.is_finite() && a > 0.0, "{v}");
}
