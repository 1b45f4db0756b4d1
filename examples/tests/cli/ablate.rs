//! Runs the `ablate` example at a tiny budget (8 training scenes, 2 steps per run, 4 held-out
//! scenes): the table's files and schema, a rerun that skips finished runs and resumes one whose
//! result was lost (same metrics bit for bit), and a run that cannot start reported while the other
//! runs still finish.

use std::process::Command;

use crate::support::{keys, run_ok, tmpdir};
use crate::train_mtr::example_exe;

fn args<'a>(out: &'a str, rows: &'a str) -> Vec<&'a str> {
    vec![
        "--table",
        "v",
        "--seeds",
        "2",
        "--budget",
        "2",
        "--train-scenes",
        "8",
        "--val-scenes",
        "4",
        "--rows",
        rows,
        "--out",
        out,
    ]
}

fn table(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("table.json")).unwrap()).unwrap()
}

#[test]
fn ablate_writes_the_table_resumes_and_reports_failed_runs() {
    let exe = example_exe("ablate");
    let tmp = tmpdir();
    let dir = tmp.path().join("v");
    let d = dir.to_str().unwrap();
    run_ok(&exe, &args(d, "onehot,preset"));
    let t = table(&dir);
    assert_eq!(t["order"], serde_json::json!(["onehot", "preset"]), "{t}");
    for row in ["onehot", "preset"] {
        let r = &t["rows"][row];
        assert_eq!(r["seeds"], serde_json::json!([0, 1]), "{row}");
        for k in [
            "min_ade",
            "min_fde",
            "miss_rate",
            "overlap_rate",
            "map",
            "soft_map",
            "min_fde_8s",
            "map_8s",
            "planning_pe_5s",
            "planning_miss_rate",
        ] {
            let m = &r["metrics"][k];
            assert!(
                m["mean"].as_f64().is_some_and(f64::is_finite),
                "{row} {k}: {m}"
            );
            assert!(
                m["std"].as_f64().is_some_and(|s| s >= 0.0),
                "{row} {k}: {m}"
            );
            assert_eq!(m["n"], 2, "{row} {k}");
        }
        assert_eq!(
            keys(&r["paper"]),
            ["map", "min_ade", "min_fde", "miss_rate"],
            "{row}"
        );
    }
    assert_eq!(t["effects"]["preset"][0], "onehot");
    assert!(t["constant_velocity"]["min_ade"].as_f64().is_some());
    let md = std::fs::read_to_string(dir.join("table.md")).unwrap();
    assert!(
        md.contains("# Table V") && md.contains("| `preset` Preset | 2 |"),
        "{md}"
    );
    assert!(std::fs::metadata(dir.join("chart.png")).unwrap().len() > 1000);
    assert!(dir.join("synth_stats.json").exists());

    // Lose one run's result (its checkpoints stay): the rerun reads three results back and
    // resumes the fourth from its final checkpoint, giving the same metrics.
    let lost = dir.join("runs/preset/seed1/result.json");
    let before: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&lost).unwrap()).unwrap();
    std::fs::remove_file(&lost).unwrap();
    let out = run_ok(&exe, &args(d, "onehot,preset"));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.matches("finished earlier").count(), 3, "{err}");
    let after: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&lost).unwrap()).unwrap();
    assert_eq!(after["metrics"], before["metrics"]);
    let t_again = table(&dir);
    for row in ["onehot", "preset"] {
        for (k, m) in t["rows"][row]["metrics"].as_object().unwrap() {
            let (a, b) = (
                m["mean"].as_f64().unwrap(),
                t_again["rows"][row]["metrics"][k]["mean"].as_f64().unwrap(),
            );
            // Read back through JSON: equal up to the last bit of the float parsing.
            assert!(
                (a - b).abs() <= 1e-12 * a.abs().max(1.0),
                "{row} {k}: {a} vs {b}"
            );
        }
    }

    // A run whose directory cannot be made fails; the other seed still runs and the table
    // reports the failure.
    let dir2 = tmp.path().join("blocked");
    std::fs::create_dir_all(dir2.join("runs/mlp")).unwrap();
    std::fs::write(dir2.join("runs/mlp/seed0"), "not a directory").unwrap();
    let d2 = dir2.to_str().unwrap();
    let st = Command::new(&exe).args(args(d2, "mlp")).output().unwrap();
    assert!(
        !st.status.success(),
        "a failed run must make the exit status non-zero"
    );
    let t2 = table(&dir2);
    assert_eq!(t2["rows"]["mlp"]["seeds"], serde_json::json!([1]), "{t2}");
    assert_eq!(
        t2["rows"]["mlp"]["failed_seeds"],
        serde_json::json!([0]),
        "{t2}"
    );
    assert!(std::fs::read_to_string(dir2.join("table.md"))
        .unwrap()
        .contains("`mlp` seed 0:"));
}
