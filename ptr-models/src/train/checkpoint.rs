//! Checkpoints: model weights and buffers (safetensors by parameter path), optimiser state
//! (AdamW moments and step counts) and trainer state (epoch, position in the epoch, step, seed;
//! every RNG of a run is derived from these, see `trainer.rs`) in one directory
//! `<dir>/ckpt-<step>/`. A checkpoint is written into a temporary directory that is renamed into
//! place, and the `LATEST` file naming it is replaced atomically afterwards, so a crash at any
//! moment leaves the previous checkpoint intact. The two newest checkpoints are kept.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ptr_core::nn::Module;
use ptr_core::prelude::*;
use ptr_core::record::{load_module, parse_config, save_module, write_atomic};
use serde::{Deserialize, Serialize};

/// Where a run stands; with the seed it determines every later batch and dropout mask. Read back
/// strictly (`trainer.json`: unknown keys are errors); only `evaluated_epochs` and
/// `skipped_scenes` may be absent (checkpoints written before they existed: none evaluated, none
/// counted).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainerState {
    pub epoch: u64,
    /// Batches of `epoch` already trained.
    pub batch_in_epoch: usize,
    /// Optimiser steps taken.
    pub step: u64,
    pub seed: u64,
    pub scenes_seen: u64,
    /// Epochs whose evaluation has run.
    #[serde(default)]
    pub evaluated_epochs: Vec<u64>,
    /// Scenes the data source dropped from training batches so far (could not be featurised).
    #[serde(default)]
    pub skipped_scenes: u64,
}

impl TrainerState {
    pub fn new(seed: u64) -> Self {
        TrainerState {
            epoch: 0,
            batch_in_epoch: 0,
            step: 0,
            seed,
            scenes_seen: 0,
            evaluated_epochs: Vec::new(),
            skipped_scenes: 0,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: trainer state: {source}")]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("{path}: no checkpoint (no LATEST file and no ckpt-* directory)")]
    Missing { path: PathBuf },
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes a checkpoint of `model`, `optim` and `state` (plus `config_json`, the model config)
/// under `dir`; returns its path.
pub fn save_checkpoint<B: AutodiffBackend, M: Module<B>>(
    dir: &Path,
    model: &M,
    optim: &AdamW<B>,
    state: &TrainerState,
    config_json: &str,
) -> Result<PathBuf, CheckpointError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let name = format!("ckpt-{:09}", state.step);
    let final_dir = dir.join(&name);
    let tmp = dir.join(format!(".{name}.tmp"));
    // Half-written checkpoints of a killed process (never taken for checkpoints: they are not
    // `ckpt-*`) are cleared here.
    for stale in entries(dir)? {
        if is_partial(&stale) {
            std::fs::remove_dir_all(&stale).map_err(io(&stale))?;
        } else if is_partial_latest(&stale) {
            std::fs::remove_file(&stale).map_err(io(&stale))?;
        }
    }
    std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
    let pause = fault_pause();
    let mut meta = BTreeMap::new();
    meta.insert("step".to_string(), state.step.to_string());
    // Refuses non-finite weights or moments (the load would refuse them anyway).
    save_module(model, tmp.join("model.safetensors"), meta)?;
    pause();
    optim.save(tmp.join("optim.safetensors"))?;
    pause();
    let st = serde_json::to_string_pretty(state).map_err(|source| CheckpointError::Json {
        path: tmp.clone(),
        source,
    })?;
    write_atomic(&tmp.join("trainer.json"), st.as_bytes())?;
    pause();
    write_atomic(&tmp.join("config.json"), config_json.as_bytes())?;
    pause();
    // The directory entries of the files must be durable before the rename publishes them.
    sync_dir(&tmp)?;
    if final_dir.exists() {
        std::fs::remove_dir_all(&final_dir).map_err(io(&final_dir))?;
    }
    std::fs::rename(&tmp, &final_dir).map_err(io(&final_dir))?;
    sync_dir(dir)?;
    pause();
    write_atomic(&dir.join("LATEST"), name.as_bytes())?;
    // Keep the two newest.
    let mut all: Vec<PathBuf> = entries(dir)?
        .into_iter()
        .filter(|p| is_checkpoint(p))
        .collect();
    all.sort();
    if all.len() > 2 {
        for old in &all[..all.len() - 2] {
            let _ = std::fs::remove_dir_all(old);
        }
    }
    Ok(final_dir)
}

/// The newest checkpoint under `dir` (by `LATEST`, else the highest complete `ckpt-*`), or `dir`
/// itself when it is a checkpoint directory; a run's `--out` directory stands for its
/// `checkpoints/`. A half-written checkpoint (`.ckpt-*.tmp`) is never returned.
pub fn latest_checkpoint(dir: &Path) -> Result<PathBuf, CheckpointError> {
    if dir.join("trainer.json").is_file() {
        return Ok(dir.to_path_buf());
    }
    let sub = dir.join("checkpoints");
    if !dir.join("LATEST").is_file() && sub.is_dir() {
        return latest_checkpoint(&sub);
    }
    if let Ok(name) = std::fs::read_to_string(dir.join("LATEST")) {
        let p = dir.join(name.trim());
        if is_checkpoint(&p) && is_complete(&p) {
            return Ok(p);
        }
    }
    let mut all: Vec<PathBuf> = entries(dir)?
        .into_iter()
        .filter(|p| is_checkpoint(p) && is_complete(p))
        .collect();
    all.sort();
    all.pop().ok_or_else(|| CheckpointError::Missing {
        path: dir.to_path_buf(),
    })
}

/// The files every checkpoint has (a renamed `ckpt-*` has all of them: they are written first).
const CHECKPOINT_FILES: [&str; 4] = [
    "model.safetensors",
    "optim.safetensors",
    "trainer.json",
    "config.json",
];

fn entries(dir: &Path) -> Result<Vec<PathBuf>, CheckpointError> {
    Ok(std::fs::read_dir(dir)
        .map_err(io(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect())
}

fn file_name(p: &Path) -> &str {
    p.file_name().and_then(|n| n.to_str()).unwrap_or("")
}

fn is_checkpoint(p: &Path) -> bool {
    p.is_dir() && file_name(p).starts_with("ckpt-")
}

fn is_partial(p: &Path) -> bool {
    let n = file_name(p);
    p.is_dir() && n.starts_with(".ckpt-") && n.ends_with(".tmp")
}

/// `write_atomic`'s temporary file of a `LATEST` that a kill interrupted.
fn is_partial_latest(p: &Path) -> bool {
    p.is_file() && file_name(p).starts_with("LATEST.tmp.")
}

fn is_complete(p: &Path) -> bool {
    CHECKPOINT_FILES.iter().all(|f| p.join(f).is_file())
}

/// Flushes a directory's entries (file creations, renames) to disk; a no-op where directories
/// cannot be opened for it.
fn sync_dir(dir: &Path) -> Result<(), CheckpointError> {
    match std::fs::File::open(dir) {
        Ok(f) => f.sync_all().or(Ok(())),
        Err(_) => Ok(()),
    }
}

/// Fault injection for the kill tests (`PTR_FAULT_CHECKPOINT_PAUSE_MS`): a pause after each file
/// of a checkpoint, so that a SIGKILL sent at a random moment often lands inside a write.
fn fault_pause() -> impl Fn() {
    let ms = std::env::var("PTR_FAULT_CHECKPOINT_PAUSE_MS")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
        .unwrap_or(0);
    move || {
        if ms > 0 {
            std::thread::sleep(std::time::Duration::from_millis(ms));
        }
    }
}

/// Loads a checkpoint into `model` (strictly: every key must match) and returns the optimiser and
/// trainer state. Call `require_grad` on the model afterwards.
pub fn load_checkpoint<B: AutodiffBackend, M: Module<B>>(
    ckpt: &Path,
    model: &mut M,
    device: &B::Device,
) -> Result<(AdamW<B>, TrainerState), CheckpointError> {
    load_module(
        model,
        ckpt.join("model.safetensors"),
        &KeyMap::default(),
        LoadOptions::strict(),
    )?;
    let optim = AdamW::load(ckpt.join("optim.safetensors"), device)?;
    let p = ckpt.join("trainer.json");
    let s = std::fs::read_to_string(&p).map_err(io(&p))?;
    let state = parse_config(&s, &p)?;
    Ok((optim, state))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(v: &serde_json::Value) -> Result<TrainerState, RecordError> {
        parse_config(&v.to_string(), Path::new("ckpt-000000012/trainer.json"))
    }

    #[test]
    fn trainer_state_is_read_strictly() {
        let mut st = TrainerState::new(5);
        st.step = 12;
        st.evaluated_epochs = vec![0];
        st.skipped_scenes = 3;
        let good = serde_json::to_value(&st).unwrap();
        assert_eq!(parse(&good).unwrap(), st);
        // Written before `evaluated_epochs` / `skipped_scenes` existed: none evaluated, none
        // counted.
        let mut old = good.clone();
        old.as_object_mut().unwrap().remove("evaluated_epochs");
        old.as_object_mut().unwrap().remove("skipped_scenes");
        let old = parse(&old).unwrap();
        assert!(old.evaluated_epochs.is_empty());
        assert_eq!(old.skipped_scenes, 0);

        // A misspelt optional key beside the right ones would otherwise be dropped silently.
        let mut typo = good.clone();
        typo["evaluated_epoch"] = serde_json::json!([1]);
        let msg = parse(&typo).unwrap_err().to_string();
        assert!(
            msg.contains("trainer.json") && msg.contains("unknown field `evaluated_epoch`"),
            "{msg}"
        );
        let mut wrong = good.clone();
        wrong["step"] = serde_json::json!(-3);
        let msg = parse(&wrong).unwrap_err().to_string();
        assert!(msg.contains("config key `step`"), "{msg}");
        let mut missing = good;
        missing.as_object_mut().unwrap().remove("seed");
        let msg = parse(&missing).unwrap_err().to_string();
        assert!(msg.contains("missing field `seed`"), "{msg}");
    }
}
