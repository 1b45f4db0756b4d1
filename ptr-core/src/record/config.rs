//! Model configs as serde structs saved as JSON beside the weights (`model.safetensors` ->
//! `model.json`), written atomically.

use super::error::RecordError;
use super::host::write_atomic;
use super::keymap::KeyMap;
use super::module_io::{load_module, save_module, LoadOptions};
use crate::backend::Backend;
use crate::nn::Module;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Where the config of a weights file lives: the same path with a `.json` extension.
pub fn config_path(weights: &Path) -> PathBuf {
    weights.with_extension("json")
}

/// Writes `config` as pretty JSON (atomically).
pub fn save_config<C: Serialize>(config: &C, path: impl AsRef<Path>) -> Result<(), RecordError> {
    let path = path.as_ref();
    let json = serde_json::to_string_pretty(config).map_err(|e| RecordError::Json {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })?;
    write_atomic(path, json.as_bytes())
}

/// Reads a JSON config.
pub fn load_config<C: DeserializeOwned>(path: impl AsRef<Path>) -> Result<C, RecordError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| RecordError::Json {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })
}

/// Saves the weights at `weights` and the config beside them (`config_path(weights)`).
pub fn save_with_config<B: Backend, M: Module<B>, C: Serialize>(
    module: &M,
    config: &C,
    weights: impl AsRef<Path>,
) -> Result<(), RecordError> {
    let weights = weights.as_ref();
    save_config(config, config_path(weights))?;
    save_module(module, weights, BTreeMap::new())
}

/// Reads the config beside `weights`, builds the module with `build`, and loads the weights
/// strictly.
pub fn load_with_config<B: Backend, M: Module<B>, C: DeserializeOwned>(
    weights: impl AsRef<Path>,
    build: impl FnOnce(&C) -> M,
) -> Result<(C, M), RecordError> {
    let weights = weights.as_ref();
    let config: C = load_config(config_path(weights))?;
    let mut module = build(&config);
    load_module(&mut module, weights, &KeyMap::new(), LoadOptions::strict())?;
    Ok((config, module))
}
