//! GameFormer checkpoints: the weights as safetensors under our parameter paths
//! (`model.safetensors`) and the [`GameFormerConfig`] as JSON beside them (`model.json`,
//! `ptr_core::record::config_path`). Loading rebuilds the model from the config (checked) and
//! loads the weights strictly, so a config and weights that do not fit are an error naming the
//! tensor. (The official PyTorch state_dict loads through `official` instead.)
//!
//! A training run (`train_gameformer`, the trainer's layout `train::checkpoint`:
//! `<run>/checkpoints/ckpt-*/{model.safetensors, config.json, ...}`) loads through
//! [`load_gameformer_checkpoint`], which also takes a directory of [`save_gameformer`]'s pair.

use std::path::{Path, PathBuf};

use ptr_core::prelude::*;
use ptr_core::record::{config_path, load_config, load_module, save_with_config};

use super::{GameFormer, GameFormerConfig, GameFormerConfigError};
use crate::train::checkpoint::{latest_checkpoint, CheckpointError};

/// The file names of a [`save_gameformer`] directory.
const WEIGHTS: &str = "model.safetensors";

#[derive(Debug, thiserror::Error)]
pub enum GameFormerCheckpointError {
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("{path}: {source}")]
    Config {
        path: PathBuf,
        source: GameFormerConfigError,
    },
}

/// Saves `model` at `weights` and its config beside it.
pub fn save_gameformer<B: Backend>(
    model: &GameFormer<B>,
    weights: &Path,
) -> Result<(), RecordError> {
    save_with_config(model, &model.config, weights)
}

/// Loads a model saved by [`save_gameformer`] onto `device`.
pub fn load_gameformer<B: Backend>(
    weights: &Path,
    device: &B::Device,
) -> Result<GameFormer<B>, GameFormerCheckpointError> {
    load_files(weights, config_path(weights), device)
}

/// The model of config file `cfg_path` (strict), with the weights of `weights` (strict keys and
/// shapes).
fn load_files<B: Backend>(
    weights: &Path,
    cfg_path: PathBuf,
    device: &B::Device,
) -> Result<GameFormer<B>, GameFormerCheckpointError> {
    let cfg: GameFormerConfig = load_config(&cfg_path)?;
    let mut model = cfg
        .init(device, 0)
        .map_err(|source| GameFormerCheckpointError::Config {
            path: cfg_path,
            source,
        })?;
    load_module(&mut model, weights, &KeyMap::new(), LoadOptions::strict())?;
    Ok(model)
}

/// The weights and config files of a GameFormer checkpoint directory: a [`save_gameformer`]
/// directory (`model.safetensors` + `model.json`), or a run directory, its `checkpoints/` or one
/// `ckpt-*` of the trainer (the newest checkpoint's `model.safetensors` + `config.json`).
pub fn gameformer_checkpoint_files(dir: &Path) -> Result<(PathBuf, PathBuf), CheckpointError> {
    let weights = dir.join(WEIGHTS);
    if config_path(&weights).is_file() && weights.is_file() {
        let cfg = config_path(&weights);
        return Ok((weights, cfg));
    }
    let base = if dir.join("checkpoints").is_dir() {
        dir.join("checkpoints")
    } else {
        dir.to_path_buf()
    };
    let ckpt = latest_checkpoint(&base)?;
    Ok((ckpt.join(WEIGHTS), ckpt.join("config.json")))
}

/// Whether `dir` is a GameFormer checkpoint directory (its config reads as a
/// [`GameFormerConfig`]; an MTR / PTR run's does not).
pub fn is_gameformer_checkpoint(dir: &Path) -> bool {
    gameformer_checkpoint_files(dir)
        .is_ok_and(|(_, cfg)| load_config::<GameFormerConfig>(&cfg).is_ok())
}

/// A GameFormer (with its planning components) from a checkpoint directory
/// ([`gameformer_checkpoint_files`]): its config strictly, then its weights strictly (keys,
/// shapes), onto `device`.
pub fn load_gameformer_checkpoint<B: Backend>(
    dir: &Path,
    device: &B::Device,
) -> Result<GameFormer<B>, GameFormerCheckpointError> {
    let (weights, cfg_path) = gameformer_checkpoint_files(dir)?;
    load_files(&weights, cfg_path, device)
}
