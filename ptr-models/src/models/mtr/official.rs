//! Interop with the official MTR code (sshaoshuai/MTR; `shared/data/mtr/README.md` sections 3-4):
//!
//! - weights: an official `state_dict()` exported to safetensors loads into [`Mtr`] strictly
//!   through [`official_keymap`]. Our parameter paths are the PyTorch names (the encoder's packed
//!   `self_attn.in_proj_weight [3d, d]` is packed in ours too, and `build_mlps`' Sequential
//!   indices are [`ptr_core::nn::Mlp`]'s), so the only rule is dropping BatchNorm's
//!   `num_batches_tracked` counters; any other missing or unused key is an error;
//! - inputs: an [`MtrSample`] as the official `input.*` tensors (`create_scene_level_data` +
//!   `collate_batch` names, layout and dtypes: values and masks F32, indices and type codes I64),
//!   and back from such a file to an [`MtrBatch`] the model runs on.

use std::collections::BTreeMap;
use std::path::Path;

use ptr_core::prelude::*;
use ptr_core::record::{
    load_module, HostData, HostTensor, KeyMap, LoadOptions, LoadReport, RecordError, TensorFile,
};

use super::Mtr;
use crate::features::batch::MtrBatch;
use crate::features::{Array, Command, IntentionPoints, MtrSample};
use crate::scenario::ObjectType;

/// The key rules from an official MTR state_dict to our paths (see the module doc).
pub fn official_keymap() -> KeyMap {
    KeyMap::pytorch()
}

/// Loads an official MTR state_dict (safetensors, PyTorch names) into `model`, strictly: every
/// parameter and BatchNorm buffer must be present with the right shape and no key may be left over.
pub fn load_official_state_dict<B: Backend>(
    model: &mut Mtr<B>,
    path: &Path,
) -> Result<LoadReport, RecordError> {
    load_module(model, path, &official_keymap(), LoadOptions::strict())
}

#[derive(Debug, thiserror::Error)]
pub enum OfficialTensorError {
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error("{path}: tensor `{key}` is missing")]
    Missing { path: String, key: String },
    #[error("{path}: tensor `{key}` has shape {got:?}, expected {want}")]
    Shape {
        path: String,
        key: String,
        got: Vec<usize>,
        want: String,
    },
    #[error("{path}: tensor `{key}`: {msg}")]
    Value {
        path: String,
        key: String,
        msg: String,
    },
}

fn f32_tensor(a: &Array) -> HostTensor {
    HostTensor::f32(a.shape.clone(), a.data.clone())
}

fn i64_tensor(v: impl IntoIterator<Item = i64>) -> HostTensor {
    let data: Vec<i64> = v.into_iter().collect();
    HostTensor {
        shape: vec![data.len()],
        data: HostData::I64(data),
    }
}

/// The MTR type code of the official pipeline (`type_codes` of the fixture: 1 vehicle,
/// 2 pedestrian, 3 cyclist, 4 other, 0 unset), which is the proto enum number.
pub fn type_code(t: ObjectType) -> i64 {
    t as i64
}

/// A sample as the official `input.*` tensors (README 4.1), with the fixture's metadata
/// (`scenario_id`, `center_objects_type` and `obj_types` as JSON lists of type names,
/// `batch_sample_count`). One scene makes one batch, as `collate_batch([scene])`, so no padding.
pub fn sample_to_official_tensors(s: &MtrSample) -> TensorFile {
    let mut t = BTreeMap::new();
    let mut put = |k: &str, v: HostTensor| {
        t.insert(format!("input.{k}"), v);
    };
    put("obj_trajs", f32_tensor(&s.obj_trajs));
    put("obj_trajs_mask", f32_tensor(&s.obj_trajs_mask));
    put("obj_trajs_pos", f32_tensor(&s.obj_trajs_pos));
    put("obj_trajs_last_pos", f32_tensor(&s.obj_trajs_last_pos));
    put("map_polylines", f32_tensor(&s.map_polylines));
    put("map_polylines_mask", f32_tensor(&s.map_polylines_mask));
    put("map_polylines_center", f32_tensor(&s.map_polylines_center));
    put("center_objects_world", f32_tensor(&s.center_objects_world));
    put(
        "obj_trajs_future_state",
        f32_tensor(&s.obj_trajs_future_state),
    );
    put(
        "obj_trajs_future_mask",
        f32_tensor(&s.obj_trajs_future_mask),
    );
    put("center_gt_trajs", f32_tensor(&s.center_gt_trajs));
    put("center_gt_trajs_mask", f32_tensor(&s.center_gt_trajs_mask));
    put("center_gt_trajs_src", f32_tensor(&s.center_gt_trajs_src));
    put(
        "center_gt_final_valid_idx",
        i64_tensor(s.center_gt_final_valid_idx.iter().map(|&v| v as i64)),
    );
    put(
        "track_index_to_predict",
        i64_tensor(s.track_index_to_predict.iter().map(|&v| v as i64)),
    );
    put(
        "center_objects_type",
        i64_tensor(s.center_objects_type.iter().map(|&v| type_code(v))),
    );
    put(
        "obj_types",
        i64_tensor(s.obj_types.iter().map(|&v| type_code(v))),
    );
    put("obj_ids", i64_tensor(s.obj_ids.iter().map(|&v| v as i64)));
    put(
        "center_objects_id",
        i64_tensor(s.center_objects_id.iter().map(|&v| v as i64)),
    );
    let names = |v: &[ObjectType]| {
        serde_json::to_string(&v.iter().map(|t| t.proto_name()).collect::<Vec<_>>())
            .unwrap_or_default()
    };
    let mut metadata = BTreeMap::new();
    metadata.insert("scenario_id".into(), s.scenario_id.clone());
    metadata.insert("center_objects_type".into(), names(&s.center_objects_type));
    metadata.insert("obj_types".into(), names(&s.obj_types));
    metadata.insert(
        "batch_sample_count".into(),
        format!("[{}]", s.track_index_to_predict.len()),
    );
    metadata.insert(
        "source".into(),
        "ptr features (MTR inputs in the official input.* layout)".into(),
    );
    TensorFile {
        tensors: t,
        metadata,
    }
}

struct Reader<'a> {
    file: &'a TensorFile,
    path: String,
}

impl Reader<'_> {
    fn get(&self, key: &str) -> Result<&HostTensor, OfficialTensorError> {
        self.file
            .get(key)
            .ok_or_else(|| OfficialTensorError::Missing {
                path: self.path.clone(),
                key: key.into(),
            })
    }

    fn array(&self, key: &str, want: &[Option<usize>]) -> Result<Array, OfficialTensorError> {
        let t = self.get(key)?;
        if let Some(want) = crate::models::shape_mismatch(&t.shape, want) {
            return Err(OfficialTensorError::Shape {
                path: self.path.clone(),
                key: key.into(),
                got: t.shape.clone(),
                want,
            });
        }
        let data = t.to_f64().into_iter().map(|v| v as f32).collect();
        Ok(Array {
            data,
            shape: t.shape.clone(),
        })
    }

    fn indices(
        &self,
        key: &str,
        n: usize,
        below: usize,
    ) -> Result<Vec<usize>, OfficialTensorError> {
        let a = self.array(key, &[Some(n)])?;
        a.data
            .iter()
            .map(|&v| {
                if v >= 0.0 && v.fract() == 0.0 && (v as usize) < below {
                    Ok(v as usize)
                } else {
                    Err(OfficialTensorError::Value {
                        path: self.path.clone(),
                        key: key.into(),
                        msg: format!("{v} is not an index below {below}"),
                    })
                }
            })
            .collect()
    }
}

/// An [`MtrBatch`] from official `input.*` tensors (README 4.1; a file written by
/// [`sample_to_official_tensors`] or the fixture). Required: `obj_trajs`, `obj_trajs_mask`,
/// `obj_trajs_last_pos`, `map_polylines`, `map_polylines_mask`, `map_polylines_center`,
/// `track_index_to_predict`, `center_objects_type`. The labels (`obj_trajs_future_*`,
/// `center_gt_*`) and `center_objects_world` are optional: absent, they are zeros with masks 0
/// (no loss can be computed then). `source` names the file in errors.
pub fn batch_from_official_tensors(
    file: &TensorFile,
    source: &Path,
) -> Result<MtrBatch, OfficialTensorError> {
    let r = Reader {
        file,
        path: source.display().to_string(),
    };
    let obj_trajs = r.array("input.obj_trajs", &[None, None, None, None])?;
    let [b, no, th] = [obj_trajs.shape[0], obj_trajs.shape[1], obj_trajs.shape[2]];
    let obj_trajs_mask = r.array("input.obj_trajs_mask", &[Some(b), Some(no), Some(th)])?;
    let obj_trajs_last_pos = r.array("input.obj_trajs_last_pos", &[Some(b), Some(no), Some(3)])?;
    let map_polylines = r.array("input.map_polylines", &[Some(b), None, None, None])?;
    let [nm, np] = [map_polylines.shape[1], map_polylines.shape[2]];
    let map_polylines_mask = r.array("input.map_polylines_mask", &[Some(b), Some(nm), Some(np)])?;
    let map_polylines_center =
        r.array("input.map_polylines_center", &[Some(b), Some(nm), Some(3)])?;
    let track_index_to_predict = r.indices("input.track_index_to_predict", b, no)?;
    let center_objects_type = r
        .indices("input.center_objects_type", b, 5)?
        .into_iter()
        .map(|c| ObjectType::from_i32(c as i32).unwrap_or_default())
        .collect();
    let optional = |key: &str, want: &[Option<usize>], zeros: &[usize]| {
        if file.get(key).is_some() {
            r.array(key, want)
        } else {
            Ok(Array::zeros(zeros))
        }
    };
    let obj_trajs_pos = if file.get("input.obj_trajs_pos").is_some() {
        r.array(
            "input.obj_trajs_pos",
            &[Some(b), Some(no), Some(th), Some(3)],
        )?
    } else {
        let mut a = Array::zeros(&[b, no, th, 3]);
        let c = obj_trajs.shape[3];
        for (i, row) in obj_trajs.data.chunks_exact(c).enumerate() {
            a.data[3 * i..3 * i + 3].copy_from_slice(&row[..3]);
        }
        a
    };
    let obj_trajs_future_state = optional(
        "input.obj_trajs_future_state",
        &[Some(b), Some(no), None, Some(4)],
        &[b, no, 80, 4],
    )?;
    let nf = obj_trajs_future_state.shape[2];
    let obj_trajs_future_mask = optional(
        "input.obj_trajs_future_mask",
        &[Some(b), Some(no), Some(nf)],
        &[b, no, nf],
    )?;
    let center_gt_trajs = optional(
        "input.center_gt_trajs",
        &[Some(b), Some(nf), Some(4)],
        &[b, nf, 4],
    )?;
    let center_gt_trajs_mask =
        optional("input.center_gt_trajs_mask", &[Some(b), Some(nf)], &[b, nf])?;
    let center_gt_final_valid_idx = if file.get("input.center_gt_final_valid_idx").is_some() {
        r.indices("input.center_gt_final_valid_idx", b, nf.max(1))?
    } else {
        vec![0; b]
    };
    let center_objects_world =
        optional("input.center_objects_world", &[Some(b), Some(10)], &[b, 10])?;
    let center_objects_id = match file.get("input.center_objects_id") {
        Some(_) => r
            .array("input.center_objects_id", &[Some(b)])?
            .data
            .iter()
            .map(|&v| v as i32)
            .collect(),
        None => vec![0; b],
    };
    Ok(MtrBatch {
        batch_sample_count: vec![b],
        scenario_ids: vec![file
            .metadata
            .get("scenario_id")
            .cloned()
            .unwrap_or_default()],
        obj_trajs,
        obj_trajs_mask,
        obj_trajs_pos,
        obj_trajs_last_pos,
        obj_trajs_future_state,
        obj_trajs_future_mask,
        center_gt_trajs,
        center_gt_trajs_mask,
        center_gt_final_valid_idx,
        center_objects_world,
        center_objects_type,
        center_objects_id,
        track_index_to_predict,
        map_polylines,
        map_polylines_mask,
        map_polylines_center,
        center_commands: vec![Command::Unknown; b],
        reachable_lanes: None,
        reachable_lanes_mask: None,
        reachable_lanes_center: None,
    })
}

/// The intention points stored in an official tensor file (`const.intention_points.TYPE_*`, the
/// fixture's copy of `cluster_64_center_dict.pkl` cast to F32), if all three types are there.
pub fn intention_points_from_tensors(file: &TensorFile) -> Option<IntentionPoints> {
    let mut per_type = BTreeMap::new();
    let mut k = 0;
    for t in ["TYPE_VEHICLE", "TYPE_PEDESTRIAN", "TYPE_CYCLIST"] {
        let h = file.get(&format!("const.intention_points.{t}"))?;
        if h.shape.len() != 2 || h.shape[1] != 2 {
            return None;
        }
        k = h.shape[0];
        let v = h.to_f64();
        per_type.insert(
            t.to_string(),
            v.chunks_exact(2)
                .map(|p| [p[0] as f32, p[1] as f32])
                .collect(),
        );
    }
    Some(IntentionPoints {
        k,
        per_type,
        per_vehicle_command: BTreeMap::new(),
    })
}
