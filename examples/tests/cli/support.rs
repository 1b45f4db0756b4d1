//! Helpers of the CLI tests: a fresh temporary directory, running the `ptr` binary, and small
//! synthetic shard sets.

#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

use ptr_models::scenario::{DatasetReader, Scenario};

/// A fresh empty directory of this test's own (removed when the guard drops), so tests running
/// in parallel in this binary never see each other's files.
pub fn tmpdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("temporary directory")
}

/// Runs `exe args`; panics with its stderr unless it exits with status 0.
pub fn run_ok(exe: &Path, args: &[&str]) -> Output {
    let out = Command::new(exe).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{} {args:?} exited with {:?}:\n{}",
        exe.display(),
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs the `ptr` binary with `args` (must succeed).
pub fn ptr(args: &[&str]) -> Output {
    run_ok(Path::new(env!("CARGO_BIN_EXE_ptr")), args)
}

/// `ptr synth` of `n` scenarios (seed `seed`, shards of 4) into `dir`; returns the shard glob.
pub fn synth(dir: &Path, n: usize, seed: u64) -> String {
    let d = dir.display().to_string();
    ptr(&[
        "synth",
        "--out",
        &d,
        "--scenarios",
        &n.to_string(),
        "--seed",
        &seed.to_string(),
        "--shard-size",
        "4",
    ]);
    format!("{d}/*")
}

/// Every scenario of the shards matching `glob`, read with the library.
pub fn read_all(glob: &str) -> Vec<Scenario> {
    DatasetReader::open(glob)
        .unwrap()
        .collect::<Result<Vec<_>, _>>()
        .unwrap()
}

/// The keys of a JSON object, sorted.
pub fn keys(v: &serde_json::Value) -> Vec<String> {
    let mut k: Vec<String> = v
        .as_object()
        .unwrap_or_else(|| panic!("not a JSON object: {v}"))
        .keys()
        .cloned()
        .collect();
    k.sort();
    k
}
