//! Checks of a safetensors file's framing before the `safetensors` crate parses it, so that the
//! common ways a file is broken give an error naming the file and the tensor (the crate's own
//! errors, `MetadataIncompleteBuffer` or `TensorInvalidInfo`, name neither): a file shorter than
//! its header length says, a tensor whose bytes run past the end of the file (a truncated copy), a
//! tensor whose shape and dtype do not match its byte range, and a dtype this reader does not take
//! (anything but F32, F64, I64, I32, U8, BOOL: F16, BF16, F8 and the rest are rejected, not cast).
//! What the crate checks well (JSON syntax, gaps and overlaps, which name the tensor) is left to it.

use super::error::RecordError;
use serde_json::Value;
use std::path::Path;

/// Bytes of the little-endian u64 header length that opens a safetensors file.
const LEN_PREFIX: usize = 8;

/// Bytes per element of a dtype this reader takes (`host::parse_safetensors`), `None` otherwise.
fn dtype_size(dtype: &str) -> Option<usize> {
    Some(match dtype {
        "F64" | "I64" => 8,
        "F32" | "I32" => 4,
        "U8" | "BOOL" => 1,
        _ => return None,
    })
}

/// Checks the framing of `bytes` (a whole file); `path` names it in errors.
pub(crate) fn check_layout(bytes: &[u8], path: &Path) -> Result<(), RecordError> {
    let format = |msg: String| RecordError::Format {
        path: path.to_path_buf(),
        msg,
    };
    let Some(prefix) = bytes.get(..LEN_PREFIX) else {
        return Err(format(format!(
            "the file has {} bytes, fewer than the {LEN_PREFIX}-byte header length",
            bytes.len()
        )));
    };
    let header_len = u64::from_le_bytes(prefix.try_into().expect("8 bytes"));
    let after_prefix = (bytes.len() - LEN_PREFIX) as u64;
    if header_len > after_prefix {
        return Err(format(format!(
            "the header length says {header_len} bytes but only {after_prefix} follow it \
             (a truncated file, or not a safetensors file)"
        )));
    }
    let header_end = LEN_PREFIX + header_len as usize;
    let data_len = (bytes.len() - header_end) as u64;
    // A header that is not a JSON object is reported by the crate (with its JSON error).
    let Ok(Value::Object(entries)) =
        serde_json::from_slice::<Value>(&bytes[LEN_PREFIX..header_end])
    else {
        return Ok(());
    };
    // In data order, so that a truncated file names the first tensor it cuts.
    let mut tensors = Vec::with_capacity(entries.len());
    for (key, info) in entries.iter().filter(|(k, _)| *k != "__metadata__") {
        let Some(dtype) = info.get("dtype").and_then(Value::as_str) else {
            continue;
        };
        let Some(size) = dtype_size(dtype) else {
            return Err(RecordError::Dtype {
                path: path.to_path_buf(),
                key: key.clone(),
                dtype: dtype.to_string(),
            });
        };
        let shape = info.get("shape").and_then(as_u64s);
        let offsets = info.get("data_offsets").and_then(as_u64s);
        if let (Some(shape), Some(&[begin, end])) = (shape, offsets.as_deref()) {
            tensors.push((begin, end, key, dtype, size, shape));
        }
    }
    tensors.sort();
    for (begin, end, key, dtype, size, shape) in tensors {
        if end > data_len {
            return Err(format(format!(
                "tensor `{key}` needs bytes {begin}..{end} of the data section, which has only \
                 {data_len} (a truncated file)"
            )));
        }
        let want = shape.iter().try_fold(size as u64, |n, &d| n.checked_mul(d));
        if begin > end || want != Some(end - begin) {
            return Err(format(format!(
                "tensor `{key}`: shape {shape:?} of {dtype} needs {} bytes, its data offsets \
                 {begin}..{end} hold {}",
                want.map_or("more than 2^64".to_string(), |w| w.to_string()),
                end.saturating_sub(begin)
            )));
        }
    }
    Ok(())
}

fn as_u64s(v: &Value) -> Option<Vec<u64>> {
    v.as_array()?.iter().map(Value::as_u64).collect()
}

#[cfg(test)]
mod tests {
    use super::super::host::{parse_safetensors, to_safetensors_bytes, HostTensor, TensorFile};
    use super::*;

    fn path() -> &'static Path {
        Path::new("run/model.safetensors")
    }

    /// A valid file of two f32 tensors, `a.bias` (2 values) then `b.weight` (2 x 3).
    fn valid() -> Vec<u8> {
        let mut f = TensorFile::default();
        f.tensors
            .insert("a.bias".into(), HostTensor::f32(vec![2], vec![1.0, 2.0]));
        f.tensors.insert(
            "b.weight".into(),
            HostTensor::f32(vec![2, 3], (0..6).map(|i| i as f32).collect()),
        );
        to_safetensors_bytes(&f, path()).unwrap()
    }

    /// A file from a hand-written header and data section.
    fn raw(header: &str, data: &[u8]) -> Vec<u8> {
        let mut b = (header.len() as u64).to_le_bytes().to_vec();
        b.extend_from_slice(header.as_bytes());
        b.extend_from_slice(data);
        b
    }

    fn format_msg(bytes: &[u8]) -> String {
        match parse_safetensors(bytes, path()) {
            Err(e @ RecordError::Format { .. }) => {
                let msg = e.to_string();
                assert!(msg.starts_with("run/model.safetensors: "), "{msg}");
                msg
            }
            other => panic!("expected a format error, got {other:?}"),
        }
    }

    #[test]
    fn valid_file_passes() {
        let bytes = valid();
        check_layout(&bytes, path()).unwrap();
        let f = parse_safetensors(&bytes, path()).unwrap();
        assert_eq!(f.tensors["b.weight"].shape, [2, 3]);
    }

    #[test]
    fn truncated_file_names_the_first_tensor_cut() {
        let bytes = valid();
        // Drop the last value of `b.weight` (the last tensor in the data section).
        let msg = format_msg(&bytes[..bytes.len() - 4]);
        assert!(
            msg.contains("`b.weight`") && msg.contains("truncated"),
            "{msg}"
        );
        // Cut inside `a.bias`: both tensors are cut, the first in the data is named.
        let header_end = 8 + u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        let msg = format_msg(&bytes[..header_end + 4]);
        assert!(msg.contains("`a.bias`") && msg.contains("0..8"), "{msg}");
    }

    #[test]
    fn header_longer_than_the_file() {
        let mut bytes = valid();
        let n = bytes.len() as u64;
        bytes[..8].copy_from_slice(&(n + 100).to_le_bytes());
        let msg = format_msg(&bytes);
        assert!(msg.contains(&format!("says {} bytes", n + 100)), "{msg}");
        // A header cut short (the file ends inside it).
        let msg = format_msg(&valid()[..20]);
        assert!(msg.contains("header length says"), "{msg}");
        let msg = format_msg(&[1, 2, 3]);
        assert!(msg.contains("3 bytes"), "{msg}");
    }

    #[test]
    fn unsupported_dtype_names_the_tensor() {
        for dtype in ["F16", "BF16", "F8_E4M3", "C64", "NOT_A_DTYPE"] {
            let h = format!(r#"{{"w":{{"dtype":"{dtype}","shape":[2],"data_offsets":[0,4]}}}}"#);
            match parse_safetensors(&raw(&h, &[0; 4]), path()) {
                Err(RecordError::Dtype { key, dtype: d, .. }) => {
                    assert_eq!((key.as_str(), d.as_str()), ("w", dtype))
                }
                other => panic!("{dtype}: expected a dtype error, got {other:?}"),
            }
        }
    }

    #[test]
    fn offsets_that_do_not_match_the_shape_name_the_tensor() {
        // [3] f32 is 12 bytes; the offsets span 8 (and the file holds 8).
        let h = r#"{"x":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}}"#;
        let msg = format_msg(&raw(h, &[0; 8]));
        assert!(
            msg.contains("`x`") && msg.contains("needs 12 bytes"),
            "{msg}"
        );
        // Trailing bytes after the last tensor are left to the crate, and are an error too.
        let h = r#"{"x":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}}"#;
        format_msg(&raw(h, &[0; 12]));
    }

    #[test]
    fn first_non_finite_finds_nan_and_infinities() {
        let t = HostTensor::f32(vec![3], vec![0.0, f32::NAN, f32::INFINITY]);
        let (i, v) = t.first_non_finite().unwrap();
        assert!(i == 1 && v.is_nan());
        let t = HostTensor::f64(vec![2], vec![1.0, f64::NEG_INFINITY]);
        assert_eq!(t.first_non_finite(), Some((1, f64::NEG_INFINITY)));
        assert_eq!(
            HostTensor::f32(vec![2], vec![f32::MAX, -0.0]).first_non_finite(),
            None
        );
    }
}
