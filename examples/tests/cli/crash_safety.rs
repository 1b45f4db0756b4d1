//! Crash-safe training (issue 20), with `train_mtr` run as a child process the way a user runs it.
//!
//! - Kills: a run checkpointing every step is killed with SIGKILL at random moments (seeded), with
//!   a pause injected after each checkpoint file (`PTR_FAULT_CHECKPOINT_PAUSE_MS`) so that many
//!   kills land inside a checkpoint write. After every kill the newest checkpoint must load
//!   (weights, optimiser state, trainer state) and no half-written directory may be taken for
//!   one; the run is resumed from its `--out` until it finishes. Its log then holds every step
//!   once, with the losses of an uninterrupted run, and its final weights equal that run's bit
//!   for bit.
//! - Divergence: a learning rate of 1e30 makes the loss non-finite within a few steps; the run
//!   stops with one line naming the step, batch and scenario ids, exit status 1, and the newest
//!   checkpoint on disk loads (so holds only finite weights) and predates the bad step.
//! - A corrupt shard in the middle of a `--data` run (decoded into memory, and `--stream`): its
//!   bad records are skipped, counted and reported, and the run completes.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};

use crate::support::{run_ok, synth, tmpdir};
use crate::train_mtr::example_exe;
use ptr_core::record::read_safetensors;
use ptr_models::models::mtr::checkpoint_io::load_mtr_checkpoint;
use ptr_models::train::{latest_checkpoint, TrainerState};

type B = ptr_backend_cpu::CpuAutodiff<f32>;

const STEPS: u64 = 20;

/// A small run: 8 synthetic scenes in batches of 2 (4 steps an epoch, 5 epochs), evaluation after
/// epochs 2 and 4, a checkpoint and a log record every step.
fn args(out: &Path) -> Vec<String> {
    let steps = STEPS.to_string();
    [
        "--quick",
        "--train-scenes",
        "8",
        "--val-scenes",
        "2",
        "--batch-size",
        "2",
        "--max-steps",
        &steps,
        "--eval-every",
        "2",
        "--checkpoint-every",
        "1",
        "--log-every",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]
    .map(String::from)
    .to_vec()
}

/// The training records of a run's log by step; the timing scalars (which differ run to run)
/// left out. Panics on a step logged twice.
fn train_records(out: &Path) -> BTreeMap<u64, serde_json::Value> {
    let text = std::fs::read_to_string(out.join("train.jsonl")).unwrap();
    let mut by_step = BTreeMap::new();
    for line in text.lines() {
        let mut v: serde_json::Value = serde_json::from_str(line)
            .unwrap_or_else(|e| panic!("a torn log line was kept: {line:?}: {e}"));
        if v["kind"] != "train" {
            continue;
        }
        let step = v["step"].as_u64().unwrap();
        let m = v.as_object_mut().unwrap();
        m.remove("scenes_per_s");
        m.remove("seconds_per_step");
        assert!(
            by_step.insert(step, v).is_none(),
            "step {step} logged twice"
        );
    }
    by_step
}

/// The newest checkpoint of the run in `out` must load completely; returns its step.
fn check_latest_loads(out: &Path) -> Option<u64> {
    let ckpt = latest_checkpoint(out).ok()?;
    let name = ckpt.file_name().unwrap().to_str().unwrap().to_string();
    assert!(
        name.starts_with("ckpt-"),
        "{} taken for a checkpoint",
        ckpt.display()
    );
    let model = load_mtr_checkpoint::<B>(&ckpt, None).unwrap_or_else(|e| {
        panic!(
            "{}: the newest checkpoint does not load: {e}",
            ckpt.display()
        )
    });
    drop(model);
    ptr_core::optim::AdamW::<B>::load(ckpt.join("optim.safetensors"), &Default::default())
        .unwrap_or_else(|e| panic!("{}: optimiser state: {e}", ckpt.display()));
    let st: TrainerState = ptr_core::record::load_config(ckpt.join("trainer.json")).unwrap();
    Some(st.step)
}

/// A half-written checkpoint left behind by a kill (a temporary directory or file).
fn has_partial_write(out: &Path) -> bool {
    let Ok(rd) = std::fs::read_dir(out.join("checkpoints")) else {
        return false;
    };
    rd.filter_map(|e| e.ok())
        .any(|e| e.file_name().to_str().is_some_and(|n| n.contains(".tmp")))
}

fn latest_step_on_disk(out: &Path) -> Option<u64> {
    let s = std::fs::read_to_string(out.join("checkpoints/LATEST")).ok()?;
    s.trim().strip_prefix("ckpt-")?.parse().ok()
}

#[test]
fn killed_runs_resume_to_the_uninterrupted_result() {
    let exe = example_exe("train_mtr");
    let tmp = tmpdir();
    let reference = tmp.path().join("reference");
    run_ok(
        &exe,
        &args(&reference)
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    let want = train_records(&reference);
    assert_eq!(
        want.keys().copied().collect::<Vec<_>>(),
        (1..=STEPS).collect::<Vec<_>>()
    );

    let out = tmp.path().join("killed");
    let seed = 20;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let (mut kills, mut in_write, mut resumes) = (0, 0, 0);
    let deadline = Instant::now() + Duration::from_secs(600);
    loop {
        let mut a = args(&out);
        let resumed = latest_step_on_disk(&out).is_some();
        if resumed {
            a.push("--resume".into());
            a.push(out.to_str().unwrap().into());
            resumes += 1;
        }
        let mut child = Command::new(&exe)
            .args(&a)
            .env("PTR_FAULT_CHECKPOINT_PAUSE_MS", "30")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = child.stderr.take().unwrap();
        let err_text =
            std::thread::spawn(move || std::io::read_to_string(stderr).unwrap_or_default());
        // Kill a random moment after this session's first new checkpoint, until 8 kills.
        let before = latest_step_on_disk(&out);
        let mut killed = false;
        if kills < 8 && latest_step_on_disk(&out).is_none_or(|s| s + 3 < STEPS) {
            while Instant::now() < deadline {
                if child.try_wait().unwrap().is_some() {
                    break;
                }
                if latest_step_on_disk(&out) != before {
                    std::thread::sleep(Duration::from_millis(rng.random_range(0..250)));
                    killed = child.kill().is_ok();
                    break;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        let status = child.wait().unwrap();
        let err = err_text.join().unwrap();
        if killed && !status.success() {
            kills += 1;
            in_write += has_partial_write(&out) as u32;
            let step = check_latest_loads(&out).expect("a checkpoint after the first one");
            assert!((1..=STEPS).contains(&step));
            continue;
        }
        assert!(status.success(), "run failed:\n{err}");
        break;
    }
    assert!(Instant::now() < deadline, "the kill loop ran out of time");
    eprintln!("{kills} kills ({in_write} inside a checkpoint write), {resumes} resumes");
    assert!(kills >= 5, "only {kills} kills");
    assert!(in_write >= 1, "no kill landed inside a checkpoint write");
    assert_eq!(check_latest_loads(&out), Some(STEPS));
    let got = train_records(&out);
    assert_eq!(
        got, want,
        "the resumed run's losses differ from the uninterrupted run's"
    );
    let weights = |dir: &Path| {
        let ckpt = latest_checkpoint(dir).unwrap();
        read_safetensors(ckpt.join("model.safetensors"))
            .unwrap()
            .tensors
    };
    let (a, b) = (weights(&reference), weights(&out));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (k, t) in &a {
        assert_eq!(t.to_f64(), b[k].to_f64(), "final weights differ at {k}");
    }
}

#[test]
fn a_diverging_run_stops_naming_the_batch_and_keeps_a_good_checkpoint() {
    let exe = example_exe("train_mtr");
    let tmp = tmpdir();
    let out = tmp.path().join("diverge");
    let mut a = args(&out);
    a.extend([
        "--lr".to_string(),
        "1e30".to_string(),
        "--warmup".into(),
        "0".into(),
    ]);
    let o = Command::new(&exe).args(&a).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let last = err.lines().last().unwrap();
    assert!(last.starts_with("train_mtr: "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(last.contains("non-finite"), "{last}");
    // The batch's scenes by id: "2 scenes (k center agents): <id>, <id>".
    assert!(
        last.contains("batch") && last.contains(" scenes ("),
        "{last}"
    );
    // The bad step wrote nothing: the newest checkpoint loads and is older than it.
    let bad_step: u64 = last
        .split("(step ")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no step in {last}"));
    if let Some(step) = check_latest_loads(&out) {
        assert!(
            step <= bad_step,
            "checkpoint {step} after the bad step {bad_step}"
        );
    }
    let logged = train_records(&out);
    assert!(logged.keys().all(|&s| s <= bad_step), "{logged:?}");
}

/// Overwrites 64 bytes in the middle of `path`.
fn corrupt_middle(path: &Path) {
    let mut b = std::fs::read(path).unwrap();
    let mid = b.len() / 2;
    b[mid..mid + 64].fill(0xa5);
    std::fs::File::create(path).unwrap().write_all(&b).unwrap();
}

#[test]
fn a_corrupt_shard_in_the_middle_of_a_data_run_is_skipped_and_counted() {
    let exe = example_exe("train_mtr");
    let tmp = tmpdir();
    let data = tmp.path().join("data");
    let glob = synth(&data, 12, 3);
    let mut shards: Vec<PathBuf> = std::fs::read_dir(&data)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    shards.sort();
    assert_eq!(shards.len(), 3);
    corrupt_middle(&shards[1]);
    for stream in [false, true] {
        let out = tmp.path().join(format!("run-{stream}"));
        let mut a = vec![
            "--quick",
            "--data",
            &glob,
            "--max-steps",
            "3",
            "--eval-every",
            "0",
            "--batch-size",
            "2",
            "--log-every",
            "1",
        ];
        let o = out.to_str().unwrap();
        a.extend(["--out", o]);
        if stream {
            a.push("--stream");
        }
        let r = run_ok(&exe, &a);
        let err = String::from_utf8_lossy(&r.stderr);
        let name = shards[1].file_name().unwrap().to_str().unwrap();
        if stream {
            let n: u64 = err
                .lines()
                .find_map(|l| l.strip_prefix("stream: ")?.split(' ').next()?.parse().ok())
                .unwrap_or_else(|| panic!("no bad-record count:\n{err}"));
            assert!(n >= 1, "{err}");
        } else {
            let line = err
                .lines()
                .find(|l| l.contains("bad records skipped"))
                .unwrap_or_else(|| panic!("no bad-record note:\n{err}"));
            assert!(line.contains(name), "{line}");
        }
        assert!(std::fs::read_to_string(out.join("train.jsonl"))
            .unwrap()
            .contains("\"step\":3"));
    }
}
