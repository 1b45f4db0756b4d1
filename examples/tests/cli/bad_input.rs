//! Bad input to the tools (issue 20): every `ptr` subcommand and the training examples, given a
//! missing file, an empty file, a directory, a file of the wrong kind (a PNG, a TFRecord where a
//! submission or weights belong, a submission where a TFRecord belongs) or arguments that do not
//! fit together, exits non-zero with a clear message and never a panic or a backtrace. A runtime
//! error is one line, `<tool>: <message>`, that names the file it is about; an argument error is
//! clap's `error: ...` report.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::support::{ptr, synth, tmpdir};
use crate::train_mtr::example_exe;

/// The kinds of bad file put into a file argument.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Bad {
    Missing,
    Empty,
    Directory,
    Png,
    /// A good TFRecord shard (wrong where a submission, weights or JSON belong).
    TfRecord,
    /// A good submission (wrong where a TFRecord belongs).
    Submission,
}

const NOT_SCENARIOS: [Bad; 5] = [
    Bad::Missing,
    Bad::Empty,
    Bad::Directory,
    Bad::Png,
    Bad::Submission,
];
const NOT_OTHER: [Bad; 5] = [
    Bad::Missing,
    Bad::Empty,
    Bad::Directory,
    Bad::Png,
    Bad::TfRecord,
];

struct Files {
    dir: PathBuf,
    good_tfrecord: String,
    submission: PathBuf,
}

impl Files {
    fn path(&self, bad: Bad) -> PathBuf {
        match bad {
            Bad::Missing => self.dir.join("no-such-file.bin"),
            Bad::Empty => self.dir.join("empty.bin"),
            Bad::Directory => self.dir.join("a-directory"),
            Bad::Png => self.dir.join("picture.png"),
            Bad::TfRecord => PathBuf::from(&self.good_tfrecord),
            Bad::Submission => self.submission.clone(),
        }
    }
}

fn setup(dir: &Path) -> Files {
    let glob = synth(&dir.join("data"), 2, 11);
    let good_tfrecord = std::fs::read_dir(dir.join("data"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path()
        .display()
        .to_string();
    let submission = dir.join("cv.binproto");
    let s = submission.to_str().unwrap();
    ptr(&[
        "evaluate",
        "--scenarios",
        &glob,
        "--baseline",
        "cv",
        "--write-submission",
        s,
    ]);
    std::fs::write(dir.join("empty.bin"), b"").unwrap();
    std::fs::create_dir_all(dir.join("a-directory")).unwrap();
    // A PNG's signature and IHDR chunk, then junk.
    let mut png = b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR\0\0\0\x10\0\0\0\x10\x08\x06\0\0\0".to_vec();
    png.extend(std::iter::repeat_n(0x5a, 200));
    std::fs::write(dir.join("picture.png"), png).unwrap();
    Files {
        dir: dir.to_path_buf(),
        good_tfrecord,
        submission,
    }
}

/// How a failing run must look; `Err` says what is wrong with it.
fn judge(tool: &str, out: &std::process::Output, names: Option<&str>) -> Result<(), String> {
    let err = String::from_utf8_lossy(&out.stderr);
    if out.status.success() {
        return Err("exited with status 0".into());
    }
    if out.status.code().is_none() {
        return Err(format!("killed by a signal: {:?}", out.status));
    }
    if err.contains("panicked") || err.contains("backtrace") || err.contains("RUST_BACKTRACE") {
        return Err(format!("panicked:\n{err}"));
    }
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    let Some(last) = lines.last() else {
        return Err("no message on stderr".into());
    };
    if err.starts_with("error: ") {
        return Ok(()); // clap's argument error report
    }
    if !last.starts_with(&format!("{tool}: ")) {
        return Err(format!("last line is not `{tool}: <message>`:\n{err}"));
    }
    if let Some(name) = names {
        if !last.contains(name) {
            return Err(format!("message does not name `{name}`: {last}"));
        }
    }
    Ok(())
}

fn argv(parts: &[&str]) -> Vec<String> {
    parts.iter().map(|p| p.to_string()).collect()
}

fn run(exe: &Path, args: &[String]) -> std::process::Output {
    Command::new(exe)
        .args(args)
        .env_remove("RUST_BACKTRACE")
        .output()
        .unwrap()
}

#[test]
fn every_subcommand_fails_cleanly_on_bad_files_and_arguments() {
    let tmp = tmpdir();
    let f = setup(tmp.path());
    let t = |name: &str| tmp.path().join(name).display().to_string();
    let good = f.good_tfrecord.clone();
    let sub = f.submission.display().to_string();
    let ip = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../ptr-models/src/features/intention_points_synthetic.json")
        .display()
        .to_string();
    // (tool, arguments with {F} for the bad file, the bad kinds)
    let (d, ipa) = (t("imported"), ip.as_str());
    #[rustfmt::skip]
    let file_cases: Vec<(&str, Vec<String>, &[Bad])> = vec![
        ("ptr", argv(&["inspect", "{F}"]), &NOT_SCENARIOS),
        ("ptr", argv(&["synth-stats", "{F}"]), &NOT_SCENARIOS),
        ("ptr", argv(&["evaluate", "--scenarios", "{F}", "--baseline", "cv"]), &NOT_SCENARIOS),
        ("ptr", argv(&["evaluate", "--scenarios", &good, "--submission", "{F}"]), &NOT_OTHER),
        ("ptr", argv(&["evaluate", "--scenarios", &good, "--checkpoint", "{F}"]), &NOT_OTHER),
        ("ptr", argv(&["cluster", "--scenarios", "{F}", "--out", &t("ip.json"), "--k", "4"]), &NOT_SCENARIOS),
        ("ptr", argv(&["info", "--config", "{F}"]), &NOT_OTHER),
        ("ptr", argv(&["features", "--scenario", "{F}", "--out", &t("feat.safetensors")]), &NOT_SCENARIOS),
        (
            "ptr",
            argv(&["forward", "--config", "tiny", "--weights", "{F}", "--inputs", "{F}", "--out", &t("o.st")]),
            &NOT_OTHER,
        ),
        (
            "ptr",
            argv(&["import-mtr", "--state-dict", "{F}", "--config", "official-small", "--out", &d, "--intention-points", ipa]),
            &NOT_OTHER,
        ),
        ("ptr", argv(&["visualize", "--scenario", "{F}", "--out", &t("v.png")]), &NOT_SCENARIOS),
        ("ptr", argv(&["visualize", "--scenario", &good, "--out", &t("v2.png"), "--checkpoint", "{F}"]), &NOT_OTHER),
        ("ptr", argv(&["synth", "--out", "{F}", "--scenarios", "1"]), &[Bad::Empty, Bad::Png]),
        ("train_mtr", argv(&["--quick", "--data", "{F}", "--out", &t("train-data")]), &NOT_SCENARIOS),
        ("train_mtr", argv(&["--quick", "--config", "{F}", "--out", &t("train-config")]), &NOT_OTHER),
        (
            "train_mtr",
            argv(&["--recipe", "{F}", "--out", &t("train-recipe")]),
            &[Bad::Missing, Bad::Empty, Bad::Directory, Bad::Png],
        ),
        ("train_mtr", argv(&["--quick", "--resume", "{F}", "--out", &t("train-resume")]), &NOT_OTHER),
        ("train_ptr", argv(&["--quick", "--data", "{F}", "--out", &t("ptr-data")]), &NOT_SCENARIOS),
        ("train_gameformer", argv(&["--quick", "--data", "{F}", "--out", &t("gf-data")]), &NOT_SCENARIOS),
        (
            "ablate",
            argv(&["--table", "iv", "--rows", "mtr", "--seeds", "1", "--budget", "1", "--data", "{F}", "--out", &t("ablate-data")]),
            &NOT_SCENARIOS,
        ),
    ];
    #[rustfmt::skip]
    let arg_cases: Vec<(&str, Vec<String>)> = vec![
        ("ablate", argv(&["--table", "nope"])),
        ("ablate", argv(&["--table", "iv", "--rows", "nope", "--out", &t("ab")])),
        ("train_gameformer", argv(&["--quick", "--config", "nope", "--out", &t("gc")])),
        ("train_ptr", argv(&["--quick", "--lr", "nan", "--out", &t("pl")])),
        ("ptr", argv(&["inspect"])),
        ("ptr", argv(&["no-such-subcommand"])),
        ("ptr", argv(&["evaluate", "--scenarios", &good, "--baseline", "cv", "--submission", &sub])),
        ("ptr", argv(&["evaluate", "--scenarios", &good, "--baseline", "nope"])),
        ("ptr", argv(&["evaluate", "--scenarios", &good, "--submission", &sub, "--window", "8"])),
        ("ptr", argv(&["evaluate", "--scenarios", &good, "--checkpoint", &t("a-directory"), "--window", "0"])),
        ("ptr", argv(&["synth", "--out", &t("s"), "--scenarios", "-3"])),
        ("ptr", argv(&["synth", "--out", &t("s"), "--density", "-1"])),
        ("ptr", argv(&["cluster", "--scenarios", &good, "--out", &t("ip0.json"), "--k", "0"])),
        ("ptr", argv(&["info", "--model", "nope"])),
        ("ptr", argv(&["info", "--config", "nope"])),
        ("ptr", argv(&["visualize", "--scenario", &good, "--out", &t("v3.png"), "--index", "999"])),
        ("ptr", argv(&["visualize", "--scenario", &good, "--out", &t("v4.png"), "--agent", "999"])),
        ("ptr", argv(&["visualize", "--scenario", &good, "--out", &t("v5.png"), "--size", "0"])),
        ("ptr", argv(&["features", "--scenario", &good, "--out", &t("f.st"), "--scenario-id", "nope"])),
        ("ptr", argv(&["features", "--scenario", &good, "--out", &t("f2.st"), "--polylines", "0"])),
        ("ptr", argv(&["forward", "--backend", "nope", "--weights", &sub, "--inputs", &sub, "--out", &t("o2.st")])),
        ("train_mtr", argv(&["--quick", "--recipe", "cpu"])),
        ("train_mtr", argv(&["--quick", "--commands", "nope", "--out", &t("tc")])),
        ("train_mtr", argv(&["--quick", "--batch-size", "0", "--out", &t("tb")])),
        ("train_mtr", argv(&["--quick", "--stream", "--out", &t("ts")])),
    ];
    let exe = |tool: &str| match tool {
        "ptr" => PathBuf::from(env!("CARGO_BIN_EXE_ptr")),
        other => example_exe(other),
    };
    let mut failures = Vec::new();
    let mut ran = 0;
    for (tool, template, kinds) in &file_cases {
        for &bad in kinds.iter() {
            let p = f.path(bad).display().to_string();
            let args: Vec<String> = template.iter().map(|a| a.replace("{F}", &p)).collect();
            let out = run(&exe(tool), &args);
            // The message must name the file (its name is enough: globs and parents vary).
            let name = Path::new(&p)
                .file_name()
                .unwrap()
                .to_str()
                .unwrap()
                .to_string();
            if let Err(why) = judge(tool, &out, Some(&name)) {
                failures.push(format!("{tool} {args:?} ({bad:?}): {why}"));
            }
            ran += 1;
        }
    }
    for (tool, args) in &arg_cases {
        let out = run(&exe(tool), args);
        if let Err(why) = judge(tool, &out, None) {
            failures.push(format!("{tool} {args:?}: {why}"));
        }
        ran += 1;
    }
    eprintln!("{ran} bad-input cases, {} failing", failures.len());
    assert!(
        failures.is_empty(),
        "{} of {ran} cases:\n{}",
        failures.len(),
        failures.join("\n")
    );
}
