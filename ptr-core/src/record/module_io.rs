//! Save and load a module's parameters and buffers as safetensors keyed by parameter path, with a
//! report of missing keys, unexpected keys and shape mismatches. A load checks everything before it
//! changes anything, so a failed load leaves the module as it was. A NaN or infinite value in a
//! tensor the module takes is an error naming the file, the key and the index
//! (`RecordError::NonFinite`): such a weight makes every output that depends on it NaN.

use super::error::{LoadReport, RecordError};
use super::host::{read_safetensors, write_safetensors, HostTensor, TensorFile};
use super::keymap::KeyMap;
use crate::backend::Backend;
use crate::nn::{Buffer, Module, Param, ParamVisitor, ParamVisitorMut};
use std::collections::BTreeMap;
use std::path::Path;

/// Metadata key naming the format of files written here.
pub const FORMAT_KEY: &str = "ptr_format";

/// How strict a load is. Shape mismatches are always errors.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct LoadOptions {
    /// Accept module keys the record lacks (they keep their current values).
    pub allow_missing: bool,
    /// Accept record keys the module lacks (ignored).
    pub allow_unexpected: bool,
}

impl LoadOptions {
    pub fn strict() -> Self {
        LoadOptions::default()
    }
    pub fn lenient() -> Self {
        LoadOptions {
            allow_missing: true,
            allow_unexpected: true,
        }
    }
}

/// Every parameter and buffer of `module` as host tensors, keyed by path (exact copies in the
/// backend's precision).
pub fn module_to_tensors<B: Backend, M: Module<B>>(module: &M) -> BTreeMap<String, HostTensor> {
    struct Collect(BTreeMap<String, HostTensor>);
    impl<B: Backend> ParamVisitor<B> for Collect {
        fn param<const D: usize>(&mut self, path: &str, p: &Param<B, D>) {
            self.0
                .insert(path.to_string(), HostTensor::from_tensor(p.val()));
        }
        fn buffer<const D: usize>(&mut self, path: &str, b: &Buffer<B, D>) {
            self.0
                .insert(path.to_string(), HostTensor::from_tensor(&b.get()));
        }
    }
    let mut c = Collect(BTreeMap::new());
    module.visit("", &mut c);
    c.0
}

/// Saves `module` to a safetensors file (atomically), with `metadata` added to the header. A NaN
/// or infinite value is an error naming the tensor (`RecordError::NonFinite`) and nothing is
/// written: loading refuses such files, so writing one would only replace a good file with a
/// dead one.
pub fn save_module<B: Backend, M: Module<B>>(
    module: &M,
    path: impl AsRef<Path>,
    metadata: BTreeMap<String, String>,
) -> Result<(), RecordError> {
    let mut meta = metadata;
    meta.insert(FORMAT_KEY.into(), "ptr-module-v1".into());
    let file = TensorFile {
        tensors: module_to_tensors(module),
        metadata: meta,
    };
    check_finite(&file.tensors, path.as_ref())?;
    write_safetensors(path, &file)
}

/// Compares a record with the module's paths and shapes.
pub fn check_tensors<B: Backend, M: Module<B>>(
    module: &M,
    tensors: &BTreeMap<String, HostTensor>,
) -> LoadReport {
    struct Check<'a> {
        tensors: &'a BTreeMap<String, HostTensor>,
        report: LoadReport,
        seen: Vec<String>,
    }
    impl Check<'_> {
        fn one(&mut self, path: &str, shape: Vec<usize>) {
            self.seen.push(path.to_string());
            match self.tensors.get(path) {
                None => self.report.missing.push(path.to_string()),
                Some(t) if t.shape != shape => {
                    self.report
                        .shape_mismatches
                        .push((path.to_string(), shape, t.shape.clone()))
                }
                Some(_) => self.report.loaded += 1,
            }
        }
    }
    impl<B: Backend> ParamVisitor<B> for Check<'_> {
        fn param<const D: usize>(&mut self, path: &str, p: &Param<B, D>) {
            self.one(path, p.val().shape());
        }
        fn buffer<const D: usize>(&mut self, path: &str, b: &Buffer<B, D>) {
            self.one(path, b.get().shape());
        }
    }
    let mut c = Check {
        tensors,
        report: LoadReport::default(),
        seen: Vec::new(),
    };
    module.visit("", &mut c);
    let seen: std::collections::HashSet<&String> = c.seen.iter().collect();
    c.report.unexpected = tensors
        .keys()
        .filter(|k| !seen.contains(k))
        .cloned()
        .collect();
    c.report
}

/// Loads `tensors` (already key-mapped) into `module`; `source` names the record in errors.
pub fn load_tensors<B: Backend, M: Module<B>>(
    module: &mut M,
    tensors: &BTreeMap<String, HostTensor>,
    options: LoadOptions,
    source: &Path,
) -> Result<LoadReport, RecordError> {
    let report = check_tensors(module, tensors);
    let bad = !report.shape_mismatches.is_empty()
        || (!options.allow_missing && !report.missing.is_empty())
        || (!options.allow_unexpected && !report.unexpected.is_empty());
    if bad {
        return Err(RecordError::Mismatch {
            path: source.to_path_buf(),
            report,
        });
    }
    let taken = tensors
        .iter()
        .filter(|(k, _)| !report.unexpected.contains(k));
    check_finite(taken, source)?;
    struct Set<'a>(&'a BTreeMap<String, HostTensor>);
    impl<B: Backend> ParamVisitorMut<B> for Set<'_> {
        fn param<const D: usize>(&mut self, path: &str, p: &mut Param<B, D>) {
            if let Some(t) = self.0.get(path) {
                let dev = p.val().device();
                p.set(t.to_tensor(&dev));
            }
        }
        fn buffer<const D: usize>(&mut self, path: &str, b: &mut Buffer<B, D>) {
            if let Some(t) = self.0.get(path) {
                let dev = b.get().device();
                b.set(t.to_tensor(&dev));
            }
        }
    }
    module.visit_mut("", &mut Set(tensors));
    Ok(report)
}

/// The first NaN or infinite value among `tensors` as `RecordError::NonFinite`; `source` names the
/// record.
pub fn check_finite<'a>(
    tensors: impl IntoIterator<Item = (&'a String, &'a HostTensor)>,
    source: &Path,
) -> Result<(), RecordError> {
    for (key, t) in tensors {
        if let Some((index, value)) = t.first_non_finite() {
            return Err(RecordError::NonFinite {
                path: source.to_path_buf(),
                key: key.clone(),
                index,
                value,
            });
        }
    }
    Ok(())
}

/// Reads a safetensors file, applies `keymap` and loads the result into `module`. On an autodiff
/// backend, call `require_grad` on the module afterwards to train it.
pub fn load_module<B: Backend, M: Module<B>>(
    module: &mut M,
    path: impl AsRef<Path>,
    keymap: &KeyMap,
    options: LoadOptions,
) -> Result<LoadReport, RecordError> {
    let path = path.as_ref();
    let file = read_safetensors(path)?;
    let tensors = keymap.apply(file.tensors, path)?;
    load_tensors(module, &tensors, options, path)
}
