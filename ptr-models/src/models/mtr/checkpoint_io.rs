//! Official MTR checkpoints as ptr-rs checkpoint directories, and MTR models back from any
//! checkpoint directory (trained or imported).
//!
//! Layout (the trainer's, `train::checkpoint`): `<dir>/intention_points.json` (our JSON format,
//! `features::intention_points`), `<dir>/checkpoints/LATEST` and
//! `<dir>/checkpoints/ckpt-<step>/{model.safetensors, optim.safetensors, trainer.json,
//! config.json}`. An import writes step 0 with an empty optimiser state, so a training run can
//! also resume from it (fine-tuning an official checkpoint).
//!
//! An official checkpoint carries no intention points (MTR reads `cluster_64_center_dict.pkl` at
//! run time), so the caller gives them: export the pickle's three (64, 2) arrays to our JSON
//! (`{"k": 64, "per_type": {"TYPE_VEHICLE": [[x, y], ...], ...}}`).

use std::path::{Path, PathBuf};

use ptr_core::prelude::*;
use ptr_core::record::{load_module, LoadOptions, RecordError};

use super::official::load_official_state_dict;
use super::{IntentionTable, Mtr, MtrConfig, MtrError};
use crate::features::intention_points::{IntentionPoints, IntentionPointsError};
use crate::train::checkpoint::{latest_checkpoint, save_checkpoint, CheckpointError, TrainerState};

#[derive(Debug, thiserror::Error)]
pub enum MtrCheckpointError {
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    IntentionPoints(#[from] IntentionPointsError),
    #[error("{path}: {source}")]
    Intention { path: PathBuf, source: MtrError },
    #[error("{path}: model config: {msg}")]
    Config { path: PathBuf, msg: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// The intention points of a checkpoint directory: `<dir>/intention_points.json`, or, for a
/// `ckpt-*` directory, the one two levels up (`<run>/checkpoints/ckpt-*`).
pub fn checkpoint_intention_points(ckpt: &Path) -> Option<PathBuf> {
    [
        ckpt.join("intention_points.json"),
        ckpt.join("../../intention_points.json"),
    ]
    .into_iter()
    .find(|p| p.is_file())
}

/// Imports an official MTR state_dict (safetensors, PyTorch names; strict) built with `config`
/// into a new checkpoint directory `out`; returns the `ckpt-*` directory written.
pub fn import_official_checkpoint<B: AutodiffBackend>(
    state_dict: &Path,
    config: &MtrConfig,
    intention: &IntentionPoints,
    out: &Path,
) -> Result<PathBuf, MtrCheckpointError> {
    let k = config.decoder.num_intention_points;
    let ip_path = out.join("intention_points.json");
    let table = IntentionTable::from_points(intention, k).map_err(|source| {
        MtrCheckpointError::Intention {
            path: ip_path.clone(),
            source,
        }
    })?;
    let mut model: Mtr<B> = config.init(table, &B::Device::default(), 0);
    load_official_state_dict(&mut model, state_dict)?;
    std::fs::create_dir_all(out).map_err(|source| MtrCheckpointError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    intention.save(&ip_path)?;
    let config_json =
        serde_json::to_string_pretty(config).map_err(|e| MtrCheckpointError::Config {
            path: out.to_path_buf(),
            msg: e.to_string(),
        })?;
    let optim = AdamW::new(AdamWConfig::default());
    Ok(save_checkpoint(
        &out.join("checkpoints"),
        &model,
        &optim,
        &TrainerState::new(0),
        &config_json,
    )?)
}

/// An MTR model from a checkpoint directory (a run directory, its `checkpoints/`, or one
/// `ckpt-*`): the newest checkpoint's config (strict, `MtrConfig::load`, planning components
/// included) and weights (strict keys and shapes, finite values) and the run's intention points
/// (`intention` overrides them; the command component needs their `per_vehicle_command` sets).
pub fn load_mtr_checkpoint<B: Backend>(
    dir: &Path,
    intention: Option<&IntentionPoints>,
) -> Result<Mtr<B>, MtrCheckpointError> {
    let base = if dir.join("checkpoints").is_dir() {
        dir.join("checkpoints")
    } else {
        dir.to_path_buf()
    };
    let ckpt = latest_checkpoint(&base)?;
    let config = MtrConfig::load(&ckpt.join("config.json"))?;
    let (points, ip_path) = match intention {
        Some(p) => (p.clone(), PathBuf::from("--intention-points")),
        None => {
            let p = checkpoint_intention_points(&ckpt)
                .or_else(|| checkpoint_intention_points(dir))
                .ok_or_else(|| MtrCheckpointError::Io {
                    path: dir.join("intention_points.json"),
                    source: std::io::Error::new(
                        std::io::ErrorKind::NotFound,
                        "no intention_points.json in the run directory",
                    ),
                })?;
            (IntentionPoints::load(&p)?, p)
        }
    };
    let table = IntentionTable::from_points(&points, config.decoder.num_intention_points).map_err(
        |source| MtrCheckpointError::Intention {
            path: ip_path,
            source,
        },
    )?;
    // The config's planning components are built too (a checkpoint of MTR + components loads as
    // that model); a bad component config is an error naming the config file and the component.
    let config_path = ckpt.join("config.json");
    let mut model: Mtr<B> = config
        .try_init(table, &B::Device::default(), 0)
        .map_err(|source| MtrCheckpointError::Intention {
            path: config_path,
            source,
        })?;
    load_module(
        &mut model,
        ckpt.join("model.safetensors"),
        &KeyMap::default(),
        LoadOptions::strict(),
    )?;
    Ok(model)
}
