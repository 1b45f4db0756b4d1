//! Broken checkpoint directories (the trainer's layout, `train::checkpoint`) give errors naming the
//! file and the key or tensor, never a silently different model: a misspelt key in `config.json` or
//! `trainer.json`, a NaN or infinite weight in `model.safetensors`, a truncated weights file, and a
//! non-finite or misspelt entry in the optimiser state. Built on a `tiny` MTR (no fixtures needed).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ptr_backend_cpu::CpuAutodiff;
use ptr_core::optim::{AdamW, AdamWConfig};
use ptr_core::record::{
    read_safetensors, write_safetensors, HostData, HostTensor, RecordError, TensorFile,
};
use ptr_models::features::intention_points::IntentionPoints;
use ptr_models::models::mtr::checkpoint_io::{load_mtr_checkpoint, MtrCheckpointError};
use ptr_models::models::mtr::{IntentionTable, Mtr, MtrConfig};
use ptr_models::train::checkpoint::{load_checkpoint, save_checkpoint, TrainerState};

/// One backend for every model here: each extra instantiation of the MTR costs compile time.
type A = CpuAutodiff;

/// A fresh run directory of the test's own (removed when the guard drops) with one checkpoint of
/// a `tiny` MTR; returns the guard and the `ckpt-*` directory.
fn checkpoint() -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().expect("temporary directory");
    let dir = tmp.path();
    let cfg = MtrConfig::tiny();
    let model: Mtr<A> = cfg.init(IntentionTable::fan(16), &Default::default(), 3);
    let json = serde_json::to_string_pretty(&cfg).unwrap();
    let optim = AdamW::new(AdamWConfig::default());
    let ckpt = save_checkpoint(dir, &model, &optim, &TrainerState::new(1), &json).unwrap();
    (tmp, ckpt)
}

fn points() -> IntentionPoints {
    let t = IntentionTable::fan(16);
    let names = ["TYPE_VEHICLE", "TYPE_PEDESTRIAN", "TYPE_CYCLIST"];
    IntentionPoints {
        k: 16,
        per_type: names
            .iter()
            .zip(&t.sets)
            .map(|(n, s)| (n.to_string(), s.clone()))
            .collect(),
        per_vehicle_command: BTreeMap::new(),
    }
}

fn load_mtr(ckpt: &Path) -> Result<Mtr<A>, MtrCheckpointError> {
    load_mtr_checkpoint(ckpt, Some(&points()))
}

fn load_train(ckpt: &Path) -> Result<TrainerState, String> {
    let cfg = MtrConfig::tiny();
    let mut model: Mtr<A> = cfg.init(IntentionTable::fan(16), &Default::default(), 4);
    load_checkpoint(ckpt, &mut model, &Default::default())
        .map(|(_, st)| st)
        .map_err(|e| e.to_string())
}

/// Rewrites the JSON file `path` with `edit` applied.
fn edit_json(path: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(path, v.to_string()).unwrap();
}

fn rename_key(v: &mut serde_json::Value, from: &str, to: &str) {
    let o = v.as_object_mut().unwrap();
    let x = o.remove(from).unwrap();
    o.insert(to.into(), x);
}

#[test]
fn good_checkpoint_loads() {
    let (_tmp, ckpt) = checkpoint();
    assert_eq!(load_mtr(&ckpt).unwrap().config, MtrConfig::tiny());
    assert_eq!(load_train(&ckpt).unwrap(), TrainerState::new(1));
}

#[test]
fn misspelt_config_and_trainer_keys_are_errors() {
    let (_tmp, ckpt) = checkpoint();
    edit_json(&ckpt.join("config.json"), |v| {
        rename_key(&mut v["decoder"], "nms_dist_thresh", "nms_dist_thres")
    });
    let msg = load_mtr(&ckpt).map(|_| ()).unwrap_err().to_string();
    assert!(
        msg.contains("config.json") && msg.contains("unknown field `nms_dist_thres`"),
        "{msg}"
    );
    edit_json(&ckpt.join("trainer.json"), |v| {
        rename_key(v, "scenes_seen", "scene_seen")
    });
    let msg = load_train(&ckpt).unwrap_err();
    assert!(
        msg.contains("trainer.json") && msg.contains("unknown field `scene_seen`"),
        "{msg}"
    );
}

/// Replaces one value of tensor `key` in `path` with `value`.
fn poison(path: &Path, key: &str, value: f32) {
    let mut f = read_safetensors(path).unwrap();
    match &mut f.tensors.get_mut(key).unwrap().data {
        HostData::F32(v) => v[1] = value,
        other => panic!("{key}: {other:?}"),
    }
    write_safetensors(path, &f).unwrap();
}

#[test]
fn non_finite_weights_are_errors_naming_the_tensor() {
    let (_tmp, ckpt) = checkpoint();
    let weights = ckpt.join("model.safetensors");
    let key = read_safetensors(&weights)
        .unwrap()
        .tensors
        .keys()
        .find(|k| k.ends_with("weight"))
        .unwrap()
        .clone();
    for bad in [f32::NAN, f32::INFINITY] {
        poison(&weights, &key, bad);
        let e = load_mtr(&ckpt).map(|_| ()).unwrap_err();
        let msg = e.to_string();
        assert!(
            matches!(
                e,
                MtrCheckpointError::Record(RecordError::NonFinite { index: 1, .. })
            ),
            "{msg}"
        );
        assert!(
            msg.contains("model.safetensors") && msg.contains(&format!("`{key}`")),
            "{msg}"
        );
        // The trainer's resume path checks the same.
        assert!(load_train(&ckpt).unwrap_err().contains(&key));
    }
}

#[test]
fn truncated_weights_are_an_error_naming_file_and_tensor() {
    let (_tmp, ckpt) = checkpoint();
    let weights = ckpt.join("model.safetensors");
    let bytes = std::fs::read(&weights).unwrap();
    std::fs::write(&weights, &bytes[..bytes.len() - 10]).unwrap();
    let msg = load_mtr(&ckpt).map(|_| ()).unwrap_err().to_string();
    assert!(
        msg.contains("model.safetensors") && msg.contains("truncated") && msg.contains("tensor `"),
        "{msg}"
    );
}

#[test]
fn optimiser_state_is_checked() {
    let tmp = tempfile::tempdir().expect("temporary directory");
    let path = tmp.path().join("optim.safetensors");
    let write = |config: &str, moment: f32| {
        let mut f = TensorFile::default();
        f.metadata.insert("optimizer".into(), "adamw".into());
        f.metadata.insert("config".into(), config.into());
        f.metadata.insert("steps".into(), r#"{"w": 2}"#.into());
        f.tensors.insert(
            "exp_avg.w".into(),
            HostTensor::f32(vec![3], vec![0.1, 0.2, moment]),
        );
        f.tensors.insert(
            "exp_avg_sq.w".into(),
            HostTensor::f32(vec![3], vec![0.0; 3]),
        );
        write_safetensors(&path, &f).unwrap();
    };
    let good = serde_json::to_string(&AdamWConfig::default()).unwrap();
    write(&good, 0.3);
    AdamW::<A>::load(&path, &Default::default()).unwrap();

    write(&good, f32::NAN);
    let msg = AdamW::<A>::load(&path, &Default::default())
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("optim.safetensors") && msg.contains("`exp_avg.w`") && msg.contains("index 2"),
        "{msg}"
    );

    write(&good.replace("weight_decay", "weight_decy"), 0.3);
    let msg = AdamW::<A>::load(&path, &Default::default())
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("unknown field `weight_decy`"), "{msg}");
}
