//! Runs the `ptr` binary: `inspect` on the shared real scenario prints its official summary;
//! `inspect` on a missing file fails with a message naming it.

use std::process::Command;

#[test]
fn ptr_inspect_prints_the_official_summary() {
    let Some(rec) =
        ptr_models::scenario::fixtures::require_fixture("womd/motion_data_one_scenario.tfrecord")
    else {
        return;
    };
    let sum = ptr_models::scenario::fixtures::fixture("womd/motion_data_one_scenario.summary.json")
        .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_ptr"))
        .arg("inspect")
        .arg(&rec)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let want: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sum).unwrap()).unwrap();
    assert_eq!(got, want);
}

#[test]
fn ptr_inspect_missing_file_fails_cleanly() {
    let out = Command::new(env!("CARGO_BIN_EXE_ptr"))
        .args(["inspect", "/nonexistent/x.tfrecord"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/x.tfrecord"));
}
