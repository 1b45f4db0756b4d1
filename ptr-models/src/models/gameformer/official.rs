//! Strict load of an official GameFormer `state_dict()` (safetensors, PyTorch names; fixture
//! README section 3) into [`GameFormer`]. Our paths are the official names with two exceptions,
//! both checked rather than ignored:
//!
//! - the FutureEncoder is one module shared by all interaction levels; the file stores it once per
//!   level (`decoder.interaction_stage.{k}.future_encoder.*`). Copy 0 is loaded as
//!   `decoder.future_encoder.*`, and every other copy must equal it bit for bit (else the file is
//!   not a tied model: [`OfficialLoadError::Untied`]);
//! - the two I64 buffers `decoder.initial_stage.modal` / `.agent` are `arange(M)` / `arange(N)`
//!   (the official model indexes its embeddings with them); ours index rows directly, so they are
//!   checked and dropped ([`OfficialLoadError::IndexBuffer`]).
//!
//! Everything else goes through `load_tensors` strictly: a missing, mis-shaped or extra tensor is
//! `RecordError::Mismatch` naming it.

use std::collections::BTreeMap;
use std::path::Path;

use ptr_core::prelude::*;
use ptr_core::record::{load_tensors, read_safetensors, HostTensor, LoadReport};

use super::GameFormer;

const TIED: &str = "decoder.interaction_stage.";
const FUTURE: &str = ".future_encoder.";

#[derive(Debug, thiserror::Error)]
pub enum OfficialLoadError {
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error("{path}: `{key}` differs from `{first}`: the shared FutureEncoder must be stored identically for every level")]
    Untied {
        path: String,
        key: String,
        first: String,
    },
    #[error("{path}: `{key}` has no copy under interaction_stage.0 (`{first}`)")]
    UntiedMissing {
        path: String,
        key: String,
        first: String,
    },
    #[error("{path}: index buffer `{key}` is {got:?}, expected arange({n})")]
    IndexBuffer {
        path: String,
        key: String,
        got: Vec<i64>,
        n: usize,
    },
}

/// Our path of an official key, or `None` for the tied copies of levels >= 1.
fn our_key(key: &str) -> Option<String> {
    let Some(rest) = key.strip_prefix(TIED) else {
        return Some(key.to_string());
    };
    let Some((level, tail)) = rest.split_once(FUTURE) else {
        return Some(key.to_string());
    };
    (level == "0").then(|| format!("decoder.future_encoder.{tail}"))
}

/// The official state_dict's tensors mapped to our paths (tied copies and index buffers checked
/// and removed).
pub fn map_official(
    mut tensors: BTreeMap<String, HostTensor>,
    model_agents: usize,
    model_modes: usize,
    source: &Path,
) -> Result<BTreeMap<String, HostTensor>, OfficialLoadError> {
    let path = source.display().to_string();
    for (key, n) in [
        ("decoder.initial_stage.modal", model_modes),
        ("decoder.initial_stage.agent", model_agents),
    ] {
        if let Some(t) = tensors.remove(key) {
            let got = t.to_i64();
            if got != (0..n as i64).collect::<Vec<_>>() {
                return Err(OfficialLoadError::IndexBuffer {
                    path,
                    key: key.into(),
                    got,
                    n,
                });
            }
        }
    }
    let mut out = BTreeMap::new();
    let mut copies = Vec::new();
    for (k, v) in tensors {
        match our_key(&k) {
            Some(ours) => {
                out.insert(ours, v);
            }
            None => copies.push((k, v)),
        }
    }
    for (k, v) in copies {
        let tail = k.split_once(FUTURE).map_or("", |(_, t)| t);
        let first = format!("{TIED}0{FUTURE}{tail}");
        let Some(f) = out.get(&format!("decoder.future_encoder.{tail}")) else {
            return Err(OfficialLoadError::UntiedMissing {
                path,
                key: k,
                first,
            });
        };
        if f != &v {
            return Err(OfficialLoadError::Untied {
                path,
                key: k,
                first,
            });
        }
    }
    Ok(out)
}

/// Loads an official state_dict file into `model`, strictly (see the module doc).
pub fn load_official_state_dict<B: Backend>(
    model: &mut GameFormer<B>,
    path: &Path,
) -> Result<LoadReport, OfficialLoadError> {
    let file = read_safetensors(path)?;
    let tensors = map_official(
        file.tensors,
        model.config.agents(),
        model.config.modes,
        path,
    )?;
    Ok(load_tensors(model, &tensors, LoadOptions::strict(), path)?)
}
