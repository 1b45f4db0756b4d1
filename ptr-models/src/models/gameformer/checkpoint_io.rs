//! GameFormer checkpoints: the weights as safetensors under our parameter paths
//! (`model.safetensors`) and the [`GameFormerConfig`] as JSON beside them (`model.json`,
//! `ptr_core::record::config_path`). Loading rebuilds the model from the config (checked) and
//! loads the weights strictly, so a config and weights that do not fit are an error naming the
//! tensor. (The official PyTorch state_dict loads through `official` instead.)

use std::path::{Path, PathBuf};

use ptr_core::prelude::*;
use ptr_core::record::{config_path, load_config, load_module, save_with_config};

use super::{GameFormer, GameFormerConfig, GameFormerConfigError};

#[derive(Debug, thiserror::Error)]
pub enum GameFormerCheckpointError {
    #[error(transparent)]
    Record(#[from] RecordError),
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
    let cfg_path = config_path(weights);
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
