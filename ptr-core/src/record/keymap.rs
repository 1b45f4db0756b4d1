//! Key-mapping hooks that turn a foreign state dict (e.g. a PyTorch checkpoint converted to
//! safetensors) into our parameter paths: select / rename / drop by prefix or suffix (no regexes),
//! transpose, and split or pack a fused in-projection. Rules run in order, each over the whole map.

use super::error::RecordError;
use super::host::HostTensor;
use std::collections::BTreeMap;
use std::path::Path;

/// One rewriting rule.
#[derive(Clone, Debug, PartialEq)]
pub enum KeyRule {
    /// Keep only keys starting with the prefix, and strip it.
    SelectPrefix(String),
    /// Replace a leading `from` by `to` (other keys unchanged).
    RenamePrefix { from: String, to: String },
    /// Replace a trailing `from` by `to` (other keys unchanged).
    RenameSuffix { from: String, to: String },
    /// Rename one exact key.
    Rename { from: String, to: String },
    /// Drop keys starting with the prefix.
    DropPrefix(String),
    /// Drop keys ending with the suffix (e.g. `num_batches_tracked`).
    DropSuffix(String),
    /// Transpose the 2-D tensors whose key ends with the suffix.
    Transpose(String),
    /// Split keys ending with `suffix` into `into.len()` equal parts along dim 0, stored under the
    /// key with the suffix replaced by `into[i]` (packed `in_proj_weight` -> q/k/v weights).
    Split { suffix: String, into: Vec<String> },
    /// The inverse of `Split`: for each prefix having every `parts[i]` suffix, concatenate them along
    /// dim 0 under `prefix + into`.
    Pack { parts: Vec<String>, into: String },
}

/// An ordered list of rules.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct KeyMap {
    pub rules: Vec<KeyRule>,
}

impl KeyMap {
    /// No rules: keys are used as they are.
    pub fn new() -> Self {
        KeyMap::default()
    }
    /// PyTorch conventions: drops BatchNorm's `num_batches_tracked` counters. Our parameter
    /// names already follow PyTorch (`weight [out, in]`, `in_proj_weight`, `running_mean`).
    pub fn pytorch() -> Self {
        KeyMap::new().drop_suffix("num_batches_tracked")
    }
    pub fn rule(mut self, r: KeyRule) -> Self {
        self.rules.push(r);
        self
    }
    pub fn select_prefix(self, p: &str) -> Self {
        self.rule(KeyRule::SelectPrefix(p.into()))
    }
    pub fn rename_prefix(self, from: &str, to: &str) -> Self {
        self.rule(KeyRule::RenamePrefix {
            from: from.into(),
            to: to.into(),
        })
    }
    pub fn rename_suffix(self, from: &str, to: &str) -> Self {
        self.rule(KeyRule::RenameSuffix {
            from: from.into(),
            to: to.into(),
        })
    }
    pub fn rename(self, from: &str, to: &str) -> Self {
        self.rule(KeyRule::Rename {
            from: from.into(),
            to: to.into(),
        })
    }
    pub fn drop_prefix(self, p: &str) -> Self {
        self.rule(KeyRule::DropPrefix(p.into()))
    }
    pub fn drop_suffix(self, s: &str) -> Self {
        self.rule(KeyRule::DropSuffix(s.into()))
    }
    pub fn transpose(self, suffix: &str) -> Self {
        self.rule(KeyRule::Transpose(suffix.into()))
    }
    /// Splits PyTorch's packed `in_proj_weight`/`in_proj_bias` into
    /// `q_proj.weight, k_proj.weight, v_proj.weight` (and biases).
    pub fn split_in_proj(self) -> Self {
        let names = |s: &str| {
            ["q_proj", "k_proj", "v_proj"]
                .iter()
                .map(|p| format!("{p}.{s}"))
                .collect::<Vec<_>>()
        };
        self.rule(KeyRule::Split {
            suffix: "in_proj_weight".into(),
            into: names("weight"),
        })
        .rule(KeyRule::Split {
            suffix: "in_proj_bias".into(),
            into: names("bias"),
        })
    }
    /// Packs separate `q_proj/k_proj/v_proj` weights and biases into `in_proj_weight`/`in_proj_bias`.
    pub fn pack_in_proj(self) -> Self {
        let names = |s: &str| {
            ["q_proj", "k_proj", "v_proj"]
                .iter()
                .map(|p| format!("{p}.{s}"))
                .collect::<Vec<_>>()
        };
        self.rule(KeyRule::Pack {
            parts: names("weight"),
            into: "in_proj_weight".into(),
        })
        .rule(KeyRule::Pack {
            parts: names("bias"),
            into: "in_proj_bias".into(),
        })
    }

    /// Applies the rules; `source` names the file in errors.
    pub fn apply(
        &self,
        mut map: BTreeMap<String, HostTensor>,
        source: &Path,
    ) -> Result<BTreeMap<String, HostTensor>, RecordError> {
        let err = |key: &str, msg: String| RecordError::KeyMap {
            path: source.to_path_buf(),
            key: key.to_string(),
            msg,
        };
        for rule in &self.rules {
            map = match rule {
                KeyRule::SelectPrefix(p) => map
                    .into_iter()
                    .filter_map(|(k, v)| k.strip_prefix(p.as_str()).map(|s| (s.to_string(), v)))
                    .collect(),
                KeyRule::RenamePrefix { from, to } => map
                    .into_iter()
                    .map(|(k, v)| match k.strip_prefix(from.as_str()) {
                        Some(rest) => (format!("{to}{rest}"), v),
                        None => (k, v),
                    })
                    .collect(),
                KeyRule::RenameSuffix { from, to } => map
                    .into_iter()
                    .map(|(k, v)| match k.strip_suffix(from.as_str()) {
                        Some(rest) => (format!("{rest}{to}"), v),
                        None => (k, v),
                    })
                    .collect(),
                KeyRule::Rename { from, to } => map
                    .into_iter()
                    .map(|(k, v)| if &k == from { (to.clone(), v) } else { (k, v) })
                    .collect(),
                KeyRule::DropPrefix(p) => map
                    .into_iter()
                    .filter(|(k, _)| !k.starts_with(p.as_str()))
                    .collect(),
                KeyRule::DropSuffix(s) => map
                    .into_iter()
                    .filter(|(k, _)| !k.ends_with(s.as_str()))
                    .collect(),
                KeyRule::Transpose(s) => {
                    let mut out = BTreeMap::new();
                    for (k, v) in map {
                        if k.ends_with(s.as_str()) {
                            let t = v.transposed().ok_or_else(|| {
                                err(&k, format!("cannot transpose shape {:?}", v.shape))
                            })?;
                            out.insert(k, t);
                        } else {
                            out.insert(k, v);
                        }
                    }
                    out
                }
                KeyRule::Split { suffix, into } => {
                    let mut out = BTreeMap::new();
                    for (k, v) in map {
                        match k.strip_suffix(suffix.as_str()) {
                            Some(stem) => {
                                let parts = v.split0(into.len()).ok_or_else(|| {
                                    err(
                                        &k,
                                        format!(
                                            "cannot split shape {:?} into {} parts",
                                            v.shape,
                                            into.len()
                                        ),
                                    )
                                })?;
                                for (name, p) in into.iter().zip(parts) {
                                    out.insert(format!("{stem}{name}"), p);
                                }
                            }
                            None => {
                                out.insert(k, v);
                            }
                        }
                    }
                    out
                }
                KeyRule::Pack { parts, into } => {
                    let first = &parts[0];
                    let stems: Vec<String> = map
                        .keys()
                        .filter_map(|k| k.strip_suffix(first.as_str()).map(str::to_string))
                        .filter(|stem| {
                            parts
                                .iter()
                                .all(|p| map.contains_key(&format!("{stem}{p}")))
                        })
                        .collect();
                    for stem in stems {
                        let pieces: Vec<HostTensor> = parts
                            .iter()
                            .filter_map(|p| map.remove(&format!("{stem}{p}")))
                            .collect();
                        let key = format!("{stem}{into}");
                        let packed = HostTensor::cat0(&pieces)
                            .ok_or_else(|| err(&key, "parts have different shapes".to_string()))?;
                        map.insert(key, packed);
                    }
                    map
                }
            };
        }
        Ok(map)
    }
}
