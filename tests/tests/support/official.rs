//! Helpers of the official-MTR parity tests (`shared/data/mtr/README.md`): the fixture files, the
//! model built from the official weights, and max-deviation comparisons.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::PathBuf;

use ptr_core::prelude::*;
use ptr_core::record::{read_safetensors, HostTensor, TensorFile};
use ptr_models::features::IntentionPoints;
use ptr_models::models::mtr::official::load_official_state_dict;
use ptr_models::models::mtr::{IntentionTable, Mtr, MtrConfig};
use ptr_models::scenario::fixtures::require_fixture;

pub const WEIGHTS: &str = "mtr/mtr_small_seed0.safetensors";
pub const SCENE: &str = "mtr/637f20cafde22ff8_small.safetensors";
pub const TFRECORD: &str = "womd/motion_data_one_scenario.tfrecord";

/// `(weights path, scenario tensors)`, or `None` (skipped) without the fixtures.
pub fn fixtures() -> Option<(PathBuf, TensorFile)> {
    let w = require_fixture(WEIGHTS)?;
    let s = require_fixture(SCENE)?;
    Some((w, read_safetensors(&s).expect("scenario fixture reads")))
}

/// The official intention points (`const.intention_points.TYPE_*`, 64 per type).
pub fn intention_points(f: &TensorFile) -> IntentionPoints {
    let mut per_type = BTreeMap::new();
    for t in ["TYPE_VEHICLE", "TYPE_PEDESTRIAN", "TYPE_CYCLIST"] {
        let h = f
            .get(&format!("const.intention_points.{t}"))
            .unwrap_or_else(|| panic!("const.intention_points.{t}"));
        let v = h.to_f64();
        per_type.insert(
            t.to_string(),
            v.chunks_exact(2)
                .map(|p| [p[0] as f32, p[1] as f32])
                .collect(),
        );
    }
    IntentionPoints {
        k: 64,
        per_type,
        per_vehicle_command: BTreeMap::new(),
    }
}

/// `official-small` with the fixture's weights (strict load) and intention points.
pub fn official_model<B: Backend>(weights: &std::path::Path, f: &TensorFile) -> Mtr<B> {
    let cfg = MtrConfig::official_small();
    let table = IntentionTable::from_points(&intention_points(f), 64).unwrap();
    // A different seed than the file's: every value must come from the file.
    let mut m: Mtr<B> = cfg.init(table, &B::Device::default(), 12345);
    load_official_state_dict(&mut m, weights).expect("strict load of the official state_dict");
    m
}

/// `max |got - want|` and `max |want|` of two tensors of the same shape.
#[track_caller]
pub fn max_dev(name: &str, got: &HostTensor, want: &HostTensor) -> (f64, f64) {
    assert_eq!(got.shape, want.shape, "{name}: shape");
    let (g, w) = (got.to_f64(), want.to_f64());
    let mut dev = 0.0f64;
    let mut scale = 0.0f64;
    for (a, b) in g.iter().zip(&w) {
        assert!(a.is_finite(), "{name}: non-finite value {a}");
        dev = dev.max((a - b).abs());
        scale = scale.max(b.abs());
    }
    (dev, scale)
}

/// Asserts `max |got - want| <= tol` and prints the deviation.
#[track_caller]
pub fn assert_within(name: &str, got: &HostTensor, want: &HostTensor, tol: f64) -> f64 {
    let (dev, scale) = max_dev(name, got, want);
    eprintln!(
        "{name}: max |ours - official| = {dev:.3e} (tol {tol:.1e}, max |official| {scale:.3})"
    );
    assert!(
        dev <= tol,
        "{name}: max deviation {dev:.3e} > tolerance {tol:.1e}"
    );
    dev
}
