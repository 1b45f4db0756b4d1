//! A JSON-lines log: one object per line (`{"kind": "train", "step": 12, "loss": ...}`), appended
//! and flushed line by line so a crash loses at most the line being written. A resumed run first
//! cuts the log back to its checkpoint ([`JsonlLog::retain`]): the lines of steps the killed
//! session took after it (which the resumed run takes again) and a torn last line go.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

pub struct JsonlLog {
    path: PathBuf,
    file: File,
}

impl JsonlLog {
    /// Opens `path` for appending (created with its directory when absent).
    pub fn open(path: &Path) -> std::io::Result<Self> {
        if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d)?;
        }
        let file = OpenOptions::new().create(true).append(true).open(path)?;
        Ok(JsonlLog {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Rewrites the log at `path` (atomically) with only the records `keep` accepts; lines that
    /// are not JSON objects (a line torn by a kill) are dropped. Returns the records dropped.
    pub fn retain(
        path: &Path,
        keep: impl Fn(&serde_json::Map<String, serde_json::Value>) -> bool,
    ) -> std::io::Result<usize> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
            Err(e) => return Err(e),
        };
        let (mut out, mut dropped) = (String::new(), 0);
        for line in text.lines().filter(|l| !l.trim().is_empty()) {
            match serde_json::from_str::<serde_json::Value>(line) {
                Ok(serde_json::Value::Object(m)) if keep(&m) => {
                    out.push_str(line);
                    out.push('\n');
                }
                _ => dropped += 1,
            }
        }
        if dropped > 0 {
            ptr_core::record::write_atomic(path, out.as_bytes()).map_err(std::io::Error::other)?;
        }
        Ok(dropped)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes one record: `kind`, the integer fields, then every scalar (non-finite values as null).
    pub fn write(
        &mut self,
        kind: &str,
        ints: &[(&str, u64)],
        scalars: &BTreeMap<String, f64>,
    ) -> std::io::Result<()> {
        let mut m = serde_json::Map::new();
        m.insert("kind".into(), kind.into());
        for (k, v) in ints {
            m.insert((*k).into(), (*v).into());
        }
        for (k, v) in scalars {
            m.insert(
                k.clone(),
                serde_json::Number::from_f64(*v)
                    .map(serde_json::Value::Number)
                    .unwrap_or(serde_json::Value::Null),
            );
        }
        let line = serde_json::Value::Object(m).to_string();
        writeln!(self.file, "{line}")?;
        self.file.flush()
    }
}
