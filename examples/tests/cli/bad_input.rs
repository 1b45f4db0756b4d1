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
    let file_cases: Vec<(&str, Vec<String>, &[Bad])> = vec![
        ("ptr", vec!["inspect".into(), "{F}".into()], &NOT_SCENARIOS),
        (
            "ptr",
            vec!["synth-stats".into(), "{F}".into()],
            &NOT_SCENARIOS,
        ),
        (
            "ptr",
            ["evaluate", "--scenarios", "{F}", "--baseline", "cv"]
                .map(String::from)
                .to_vec(),
            &NOT_SCENARIOS,
        ),
        (
            "ptr",
            vec![
                "evaluate".into(),
                "--scenarios".into(),
                good.clone(),
                "--submission".into(),
                "{F}".into(),
            ],
            &NOT_OTHER,
        ),
        (
            "ptr",
            vec![
                "evaluate".into(),
                "--scenarios".into(),
                good.clone(),
                "--checkpoint".into(),
                "{F}".into(),
            ],
            &NOT_OTHER,
        ),
        (
            "ptr",
            vec![
                "cluster".into(),
                "--scenarios".into(),
                "{F}".into(),
                "--out".into(),
                t("ip.json"),
                "--k".into(),
                "4".into(),
            ],
            &NOT_SCENARIOS,
        ),
        (
            "ptr",
            vec!["info".into(), "--config".into(), "{F}".into()],
            &NOT_OTHER,
        ),
        (
            "ptr",
            vec![
                "features".into(),
                "--scenario".into(),
                "{F}".into(),
                "--out".into(),
                t("feat.safetensors"),
            ],
            &NOT_SCENARIOS,
        ),
        (
            "ptr",
            vec![
                "forward".into(),
                "--config".into(),
                "tiny".into(),
                "--weights".into(),
                "{F}".into(),
                "--inputs".into(),
                "{F}".into(),
                "--out".into(),
                t("out.safetensors"),
            ],
            &NOT_OTHER,
        ),
        (
            "ptr",
            vec![
                "import-mtr".into(),
                "--state-dict".into(),
                "{F}".into(),
                "--config".into(),
                "official-small".into(),
                "--out".into(),
                t("imported"),
                "--intention-points".into(),
                ip.clone(),
            ],
            &NOT_OTHER,
        ),
        (
            "ptr",
            vec![
                "visualize".into(),
                "--scenario".into(),
                "{F}".into(),
                "--out".into(),
                t("v.png"),
            ],
            &NOT_SCENARIOS,
        ),
        (
            "ptr",
            vec![
                "visualize".into(),
                "--scenario".into(),
                good.clone(),
                "--out".into(),
                t("v2.png"),
                "--checkpoint".into(),
                "{F}".into(),
            ],
            &NOT_OTHER,
        ),
        (
            "ptr",
            vec![
                "synth".into(),
                "--out".into(),
                "{F}".into(),
                "--scenarios".into(),
                "1".into(),
            ],
            &[Bad::Empty, Bad::Png],
        ),
        (
            "train_mtr",
            vec![
                "--quick".into(),
                "--data".into(),
                "{F}".into(),
                "--out".into(),
                t("train-data"),
            ],
            &NOT_SCENARIOS,
        ),
        (
            "train_mtr",
            vec![
                "--quick".into(),
                "--config".into(),
                "{F}".into(),
                "--out".into(),
                t("train-config"),
            ],
            &NOT_OTHER,
        ),
        (
            "train_mtr",
            vec![
                "--recipe".into(),
                "{F}".into(),
                "--out".into(),
                t("train-recipe"),
            ],
            &[Bad::Missing, Bad::Empty, Bad::Directory, Bad::Png],
        ),
        (
            "train_mtr",
            vec![
                "--quick".into(),
                "--resume".into(),
                "{F}".into(),
                "--out".into(),
                t("train-resume"),
            ],
            &NOT_OTHER,
        ),
        (
            "train_ptr",
            vec![
                "--quick".into(),
                "--data".into(),
                "{F}".into(),
                "--out".into(),
                t("ptr-data"),
            ],
            &NOT_SCENARIOS,
        ),
        (
            "train_gameformer",
            vec![
                "--quick".into(),
                "--data".into(),
                "{F}".into(),
                "--out".into(),
                t("gf-data"),
            ],
            &NOT_SCENARIOS,
        ),
        (
            "ablate",
            [
                "--table", "iv", "--rows", "mtr", "--seeds", "1", "--budget", "1", "--data", "{F}",
            ]
            .map(String::from)
            .into_iter()
            .chain(["--out".into(), t("ablate-data")])
            .collect(),
            &NOT_SCENARIOS,
        ),
    ];
    let arg_cases: Vec<(&str, Vec<String>)> = vec![
        ("ablate", ["--table", "nope"].map(String::from).to_vec()),
        (
            "ablate",
            ["--table", "iv", "--rows", "nope", "--out", &t("ab")]
                .map(String::from)
                .to_vec(),
        ),
        (
            "train_gameformer",
            ["--quick", "--config", "nope", "--out", &t("gc")]
                .map(String::from)
                .to_vec(),
        ),
        (
            "train_ptr",
            ["--quick", "--lr", "nan", "--out", &t("pl")]
                .map(String::from)
                .to_vec(),
        ),
        ("ptr", vec!["inspect".into()]),
        ("ptr", vec!["no-such-subcommand".into()]),
        (
            "ptr",
            [
                "evaluate",
                "--scenarios",
                &good,
                "--baseline",
                "cv",
                "--submission",
                &sub,
            ]
            .map(String::from)
            .to_vec(),
        ),
        (
            "ptr",
            ["evaluate", "--scenarios", &good, "--baseline", "nope"]
                .map(String::from)
                .to_vec(),
        ),
        (
            "ptr",
            [
                "evaluate",
                "--scenarios",
                &good,
                "--submission",
                &sub,
                "--window",
                "8",
            ]
            .map(String::from)
            .to_vec(),
        ),
        (
            "ptr",
            [
                "evaluate",
                "--scenarios",
                &good,
                "--checkpoint",
                &t("a-directory"),
                "--window",
                "0",
            ]
            .map(String::from)
            .to_vec(),
        ),
        (
            "ptr",
            ["synth", "--out", &t("s"), "--scenarios", "-3"]
                .map(String::from)
                .to_vec(),
        ),
        (
            "ptr",
            ["synth", "--out", &t("s"), "--density", "-1"]
                .map(String::from)
                .to_vec(),
        ),
        (
            "ptr",
            [
                "cluster",
                "--scenarios",
                &good,
                "--out",
                &t("ip0.json"),
                "--k",
                "0",
            ]
            .map(String::from)
            .to_vec(),
        ),
        (
            "ptr",
            ["info", "--model", "nope"].map(String::from).to_vec(),
        ),
        (
            "ptr",
            ["info", "--config", "nope"].map(String::from).to_vec(),
        ),
        (
            "ptr",
            [
                "visualize",
                "--scenario",
                &good,
                "--out",
                &t("v3.png"),
                "--index",
                "999",
            ]
            .map(String::from)
            .to_vec(),
        ),
        (
            "ptr",
            [
                "visualize",
                "--scenario",
                &good,
                "--out",
                &t("v4.png"),
                "--agent",
                "999",
            ]
            .map(String::from)
            .to_vec(),
        ),
        (
            "ptr",
            [
                "visualize",
                "--scenario",
                &good,
                "--out",
                &t("v5.png"),
                "--size",
                "0",
            ]
            .map(String::from)
            .to_vec(),
        ),
        (
            "ptr",
            [
                "features",
                "--scenario",
                &good,
                "--out",
                &t("f.safetensors"),
                "--scenario-id",
                "nope",
            ]
            .map(String::from)
            .to_vec(),
        ),
        (
            "ptr",
            [
                "features",
                "--scenario",
                &good,
                "--out",
                &t("f2.safetensors"),
                "--polylines",
                "0",
            ]
            .map(String::from)
            .to_vec(),
        ),
        (
            "ptr",
            [
                "forward",
                "--backend",
                "nope",
                "--weights",
                &sub,
                "--inputs",
                &sub,
                "--out",
                &t("o.st"),
            ]
            .map(String::from)
            .to_vec(),
        ),
        (
            "train_mtr",
            ["--quick", "--recipe", "cpu"].map(String::from).to_vec(),
        ),
        (
            "train_mtr",
            ["--quick", "--commands", "nope", "--out", &t("tc")]
                .map(String::from)
                .to_vec(),
        ),
        (
            "train_mtr",
            ["--quick", "--batch-size", "0", "--out", &t("tb")]
                .map(String::from)
                .to_vec(),
        ),
        (
            "train_mtr",
            ["--quick", "--stream", "--out", &t("ts")]
                .map(String::from)
                .to_vec(),
        ),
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
