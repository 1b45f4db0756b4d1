//! Host tensors and safetensors files: read, and write atomically (temp file, fsync, rename).

use super::error::RecordError;
use super::layout::check_layout;
use crate::backend::Backend;
use crate::element::FloatElement;
use crate::tensor::Tensor;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Element data on the host.
#[derive(Clone, Debug, PartialEq)]
pub enum HostData {
    F32(Vec<f32>),
    F64(Vec<f64>),
    I64(Vec<i64>),
}

/// A tensor on the host: row-major data and its shape.
#[derive(Clone, Debug, PartialEq)]
pub struct HostTensor {
    pub shape: Vec<usize>,
    pub data: HostData,
}

impl HostTensor {
    pub fn f32(shape: Vec<usize>, data: Vec<f32>) -> Self {
        HostTensor {
            shape,
            data: HostData::F32(data),
        }
    }
    pub fn f64(shape: Vec<usize>, data: Vec<f64>) -> Self {
        HostTensor {
            shape,
            data: HostData::F64(data),
        }
    }

    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }

    /// A copy in the backend's own precision (exact: f32 backends store f32, f64 store f64).
    pub fn from_tensor<B: Backend, const D: usize>(t: &Tensor<B, D>) -> Self {
        let shape = t.shape();
        if <B::FloatElem as FloatElement>::NAME == "f64" {
            HostTensor::f64(shape, t.to_vec_f64())
        } else {
            HostTensor::f32(shape, t.to_vec_f32())
        }
    }

    /// The flat index and value of the first NaN or infinite element (`None` for integer data).
    pub fn first_non_finite(&self) -> Option<(usize, f64)> {
        fn find<T: Copy + Into<f64>>(v: &[T]) -> Option<(usize, f64)> {
            v.iter()
                .map(|&x| x.into())
                .enumerate()
                .find(|(_, x): &(usize, f64)| !x.is_finite())
        }
        match &self.data {
            HostData::F32(v) => find(v),
            HostData::F64(v) => find(v),
            HostData::I64(_) => None,
        }
    }

    /// The values as f64.
    pub fn to_f64(&self) -> Vec<f64> {
        match &self.data {
            HostData::F32(v) => v.iter().map(|&x| x as f64).collect(),
            HostData::F64(v) => v.clone(),
            HostData::I64(v) => v.iter().map(|&x| x as f64).collect(),
        }
    }

    /// The values as i64 (floats truncated).
    pub fn to_i64(&self) -> Vec<i64> {
        match &self.data {
            HostData::F32(v) => v.iter().map(|&x| x as i64).collect(),
            HostData::F64(v) => v.iter().map(|&x| x as i64).collect(),
            HostData::I64(v) => v.clone(),
        }
    }

    /// A backend tensor of rank `D` (no conversion loss when the precisions agree). Panics when
    /// the rank differs (check shapes first; the loaders do).
    #[track_caller]
    pub fn to_tensor<B: Backend, const D: usize>(&self, device: &B::Device) -> Tensor<B, D> {
        assert_eq!(
            self.shape.len(),
            D,
            "HostTensor::to_tensor: shape {:?} is not rank {D}",
            self.shape
        );
        let mut s = [0usize; D];
        s.copy_from_slice(&self.shape);
        match &self.data {
            HostData::F32(v) => Tensor::from_vec(v.clone(), s, device),
            HostData::F64(v) => Tensor::from_vec(v.clone(), s, device),
            HostData::I64(v) => Tensor::from_vec(v.clone(), s, device),
        }
    }

    /// This tensor transposed over its two dims (rank 2 only).
    pub fn transposed(&self) -> Option<Self> {
        let [r, c] = match self.shape[..] {
            [r, c] => [r, c],
            _ => return None,
        };
        fn t<T: Copy>(v: &[T], r: usize, c: usize) -> Vec<T> {
            let mut out = Vec::with_capacity(v.len());
            for j in 0..c {
                for i in 0..r {
                    out.push(v[i * c + j]);
                }
            }
            out
        }
        let data = match &self.data {
            HostData::F32(v) => HostData::F32(t(v, r, c)),
            HostData::F64(v) => HostData::F64(t(v, r, c)),
            HostData::I64(v) => HostData::I64(t(v, r, c)),
        };
        Some(HostTensor {
            shape: vec![c, r],
            data,
        })
    }

    /// Splits along dim 0 into `n` equal parts.
    pub fn split0(&self, n: usize) -> Option<Vec<Self>> {
        let d0 = *self.shape.first()?;
        if n == 0 || d0 % n != 0 {
            return None;
        }
        let rows = d0 / n;
        let per = self.numel() / n;
        let mut shape = self.shape.clone();
        shape[0] = rows;
        fn chunks<T: Clone>(v: &[T], per: usize) -> Vec<Vec<T>> {
            v.chunks(per.max(1)).map(|c| c.to_vec()).collect()
        }
        let parts: Vec<HostData> = match &self.data {
            HostData::F32(v) => chunks(v, per).into_iter().map(HostData::F32).collect(),
            HostData::F64(v) => chunks(v, per).into_iter().map(HostData::F64).collect(),
            HostData::I64(v) => chunks(v, per).into_iter().map(HostData::I64).collect(),
        };
        Some(
            parts
                .into_iter()
                .map(|data| HostTensor {
                    shape: shape.clone(),
                    data,
                })
                .collect(),
        )
    }

    /// Concatenates along dim 0 (same trailing shape and dtype).
    pub fn cat0(parts: &[HostTensor]) -> Option<Self> {
        let first = parts.first()?;
        let tail = &first.shape[1..];
        let mut d0 = 0;
        for p in parts {
            if p.shape.is_empty() || &p.shape[1..] != tail {
                return None;
            }
            d0 += p.shape[0];
        }
        let data = match &first.data {
            HostData::F32(_) => HostData::F32(
                parts
                    .iter()
                    .map(|p| match &p.data {
                        HostData::F32(v) => Some(v.clone()),
                        _ => None,
                    })
                    .collect::<Option<Vec<_>>>()?
                    .concat(),
            ),
            HostData::F64(_) | HostData::I64(_) => {
                HostData::F64(parts.iter().flat_map(|p| p.to_f64()).collect::<Vec<f64>>())
            }
        };
        let mut shape = first.shape.clone();
        shape[0] = d0;
        Some(HostTensor { shape, data })
    }

    fn dtype(&self) -> Dtype {
        match self.data {
            HostData::F32(_) => Dtype::F32,
            HostData::F64(_) => Dtype::F64,
            HostData::I64(_) => Dtype::I64,
        }
    }

    fn bytes(&self) -> Vec<u8> {
        match &self.data {
            HostData::F32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            HostData::F64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            HostData::I64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        }
    }
}

/// The contents of a safetensors file: tensors by key and the string metadata.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TensorFile {
    pub tensors: BTreeMap<String, HostTensor>,
    pub metadata: BTreeMap<String, String>,
}

impl TensorFile {
    /// The tensor at `key`, or `None`.
    pub fn get(&self, key: &str) -> Option<&HostTensor> {
        self.tensors.get(key)
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RecordError + '_ {
    move |source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Reads a safetensors file: F32 and F64 as they are, I64/I32/BOOL/U8 as I64; any other dtype is an
/// error naming the tensor (`RecordError::Dtype`), and so are a truncated file and a header longer
/// than the file (`record::layout`). Values are not checked here (inputs may hold NaN on purpose);
/// loading weights into a module rejects non-finite ones (`module_io::load_tensors`).
pub fn read_safetensors(path: impl AsRef<Path>) -> Result<TensorFile, RecordError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    parse_safetensors(&bytes, path)
}

/// Parses safetensors bytes; `path` only names the source in errors.
pub fn parse_safetensors(bytes: &[u8], path: &Path) -> Result<TensorFile, RecordError> {
    let fmt = |e: safetensors::SafeTensorError| RecordError::Format {
        path: path.to_path_buf(),
        msg: e.to_string(),
    };
    check_layout(bytes, path)?;
    let (_, meta) = SafeTensors::read_metadata(bytes).map_err(fmt)?;
    let st = SafeTensors::deserialize(bytes).map_err(fmt)?;
    let mut out = TensorFile::default();
    if let Some(m) = meta.metadata() {
        out.metadata = m.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    }
    for (key, view) in st.tensors() {
        let shape = view.shape().to_vec();
        let raw = view.data();
        let data = match view.dtype() {
            Dtype::F32 => HostData::F32(
                raw.chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
            ),
            Dtype::F64 => HostData::F64(
                raw.chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().expect("8-byte chunk")))
                    .collect(),
            ),
            Dtype::I64 => HostData::I64(
                raw.chunks_exact(8)
                    .map(|c| i64::from_le_bytes(c.try_into().expect("8-byte chunk")))
                    .collect(),
            ),
            Dtype::I32 => HostData::I64(
                raw.chunks_exact(4)
                    .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as i64)
                    .collect(),
            ),
            Dtype::BOOL | Dtype::U8 => HostData::I64(raw.iter().map(|&b| b as i64).collect()),
            other => {
                return Err(RecordError::Dtype {
                    path: path.to_path_buf(),
                    key,
                    dtype: format!("{other:?}"),
                })
            }
        };
        out.tensors.insert(key, HostTensor { shape, data });
    }
    Ok(out)
}

/// Serialises to safetensors bytes.
pub fn to_safetensors_bytes(file: &TensorFile, path: &Path) -> Result<Vec<u8>, RecordError> {
    let bytes: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = file
        .tensors
        .iter()
        .map(|(k, t)| (k.clone(), t.dtype(), t.shape.clone(), t.bytes()))
        .collect();
    let fmt = |e: safetensors::SafeTensorError| RecordError::Format {
        path: path.to_path_buf(),
        msg: e.to_string(),
    };
    let mut views = Vec::with_capacity(bytes.len());
    for (k, dt, shape, data) in &bytes {
        views.push((
            k.clone(),
            TensorView::new(*dt, shape.clone(), data).map_err(fmt)?,
        ));
    }
    let meta: Option<HashMap<String, String>> = if file.metadata.is_empty() {
        None
    } else {
        Some(file.metadata.clone().into_iter().collect())
    };
    safetensors::serialize(views, meta).map_err(fmt)
}

/// Writes a safetensors file atomically.
pub fn write_safetensors(path: impl AsRef<Path>, file: &TensorFile) -> Result<(), RecordError> {
    let path = path.as_ref();
    let bytes = to_safetensors_bytes(file, path)?;
    write_atomic(path, &bytes)
}

/// Writes `bytes` to `path` through a temporary file in the same directory, fsync and rename, so a
/// crash leaves either the old file or the new one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RecordError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    }
    let tmp = tmp_path(path);
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res.map_err(io_err(path))
}

fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(format!(".tmp.{}", std::process::id()));
    path.with_file_name(name)
}
