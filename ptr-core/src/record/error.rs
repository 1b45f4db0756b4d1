//! Errors of the record layer, naming the file, the key and what was wrong.

use std::fmt;
use std::path::PathBuf;

/// What a load found wrong (or, on success, what it loaded).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoadReport {
    /// Keys the module has and the record lacks.
    pub missing: Vec<String>,
    /// Keys the record has and the module lacks.
    pub unexpected: Vec<String>,
    /// `(key, module shape, record shape)`.
    pub shape_mismatches: Vec<(String, Vec<usize>, Vec<usize>)>,
    /// Number of tensors loaded.
    pub loaded: usize,
}

impl LoadReport {
    pub fn is_clean(&self) -> bool {
        self.missing.is_empty() && self.unexpected.is_empty() && self.shape_mismatches.is_empty()
    }
}

impl fmt::Display for LoadReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = Vec::new();
        if !self.missing.is_empty() {
            parts.push(format!("missing keys: {}", self.missing.join(", ")));
        }
        if !self.unexpected.is_empty() {
            parts.push(format!("unexpected keys: {}", self.unexpected.join(", ")));
        }
        if !self.shape_mismatches.is_empty() {
            let s: Vec<String> = self
                .shape_mismatches
                .iter()
                .map(|(k, want, got)| format!("{k} (module {want:?}, record {got:?})"))
                .collect();
            parts.push(format!("shape mismatches: {}", s.join(", ")));
        }
        if parts.is_empty() {
            write!(f, "{} tensors loaded", self.loaded)
        } else {
            write!(f, "{}", parts.join("; "))
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a valid safetensors file: {msg}")]
    Format { path: PathBuf, msg: String },
    #[error("{path}: tensor `{key}` has unsupported dtype {dtype}")]
    Dtype {
        path: PathBuf,
        key: String,
        dtype: String,
    },
    /// A weight, buffer or optimiser moment that is NaN or infinite: an error, not a warning,
    /// because every output that depends on it would be NaN and training cannot recover from it.
    #[error("{path}: tensor `{key}` has a non-finite value {value} at flat index {index}")]
    NonFinite {
        path: PathBuf,
        key: String,
        index: usize,
        value: f64,
    },
    #[error("{path}: record does not match the module: {report}")]
    Mismatch { path: PathBuf, report: LoadReport },
    #[error("{path}: key mapping failed at `{key}`: {msg}")]
    KeyMap {
        path: PathBuf,
        key: String,
        msg: String,
    },
    #[error("{path}: {msg}")]
    Json { path: PathBuf, msg: String },
    /// A config (or JSON metadata) that does not parse as its struct; `key` is the path of the
    /// value that failed (`encoder.d_model`, `layers[1]`) or `(top level)`.
    #[error("{path}: config key `{key}`: {msg}")]
    Config {
        path: PathBuf,
        key: String,
        msg: String,
    },
    #[error("{path}: optimiser state `{key}`: {msg}")]
    Optim {
        path: PathBuf,
        key: String,
        msg: String,
    },
}
