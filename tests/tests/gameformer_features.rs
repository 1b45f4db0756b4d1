//! GameFormer's open-loop inputs from the Scenario (`PlanningConfig::official()`, stacked by
//! `gameformer_input_tensors`) against the official pipeline's `input.*` tensors of the GameFormer
//! fixture (`shared/data/gameformer/README.md` sections 4.1, 5 and 8): every sample (t = 10, 15,
//! .., 40) of the shared real scenario.
//!
//! Tolerance: none, every value bit for bit. The official pipeline is replicated operation by
//! operation (f32 rounding in world coordinates, f64 rotation without FMA, f32 heading wrap, numpy's
//! float32 SIMD cos/sin for the velocities), and the README reports the same bit-exactness for an
//! independent rebuild. On a platform whose libm `sin`/`cos`/`atan2` rounded differently a position
//! could move by one f32 ulp; the message names tensor, sample, row and column.

use ptr_core::record::{read_safetensors, HostData, HostTensor, TensorFile};
use ptr_models::features::gameformer_inputs::gameformer_input_tensors;
use ptr_models::features::planning_sample::{build_planning_sample, PlanningConfig};
use ptr_models::scenario::fixtures::require_fixture;
use ptr_models::scenario::{read_scenarios, Scenario};

const SCENE: &str = "gameformer/637f20cafde22ff8.safetensors";
const TFRECORD: &str = "womd/motion_data_one_scenario.tfrecord";

/// The fixture and the scenario, or `None` (skipped) without the fixtures.
fn fixtures() -> Option<(TensorFile, Scenario)> {
    let f = require_fixture(SCENE)?;
    let rec = require_fixture(TFRECORD)?;
    let file = read_safetensors(&f).unwrap_or_else(|e| panic!("{e}"));
    let scen = read_scenarios(&rec)
        .unwrap_or_else(|e| panic!("{e}"))
        .remove(0);
    Some((file, scen))
}

/// Elements of `ours` that are not bit-equal to fixture tensor `key` (last dim `cols`), with the
/// first one described.
fn mismatches(key: &str, ours: &[f64], want: &HostTensor) -> (usize, Option<String>) {
    let w = want.to_f64();
    assert_eq!(
        w.len(),
        ours.len(),
        "{key}: {} values, ours {}",
        w.len(),
        ours.len()
    );
    let cols = *want.shape.last().unwrap_or(&1);
    let per_sample = w.len() / want.shape[0].max(1);
    let mut n = 0;
    let mut first = None;
    for (i, (&a, &b)) in ours.iter().zip(&w).enumerate() {
        if a.to_bits() != b.to_bits() && !(a == 0.0 && b == 0.0) {
            n += 1;
            first.get_or_insert_with(|| {
                format!(
                    "sample {} row {} col {}: ours {a}, official {b}",
                    i / per_sample,
                    (i % per_sample) / cols,
                    i % cols
                )
            });
        }
    }
    (n, first)
}

fn values(t: &HostTensor) -> Vec<f64> {
    match &t.data {
        HostData::F32(v) => v.iter().map(|&x| x as f64).collect(),
        _ => t.to_f64(),
    }
}

#[test]
fn official_inputs_equal_fixture_bit_for_bit() {
    let Some((file, scen)) = fixtures() else {
        return;
    };
    let ours = gameformer_input_tensors(&scen).unwrap_or_else(|e| panic!("{e}"));
    let mut checked = 0;
    for (key, want) in file.tensors.iter().filter(|(k, _)| k.starts_with("input.")) {
        if key == "input.ref_line" {
            continue; // not built: the model ignores it
        }
        let got = ours
            .get(key)
            .unwrap_or_else(|| panic!("ours lacks `{key}`"));
        assert_eq!(got.shape, want.shape, "{key}: shape");
        assert_eq!(
            std::mem::discriminant(&got.data),
            std::mem::discriminant(&want.data),
            "{key}: dtype"
        );
        let (n, first) = mismatches(key, &values(got), want);
        let nonzero = values(want).iter().filter(|v| **v != 0.0).count();
        eprintln!(
            "{key}: {} values ({nonzero} non-zero), {n} differ",
            want.numel()
        );
        assert_eq!(
            n,
            0,
            "{key}: {n} values differ; first: {}",
            first.unwrap_or_default()
        );
        checked += 1;
    }
    assert_eq!(checked, 9, "input tensors compared");
    for k in [
        "scenario_id",
        "timesteps",
        "sdc_track_index",
        "sdc_object_id",
        "neighbor_object_type",
    ] {
        assert_eq!(ours.metadata.get(k), file.metadata.get(k), "metadata `{k}`");
    }
}

/// The comparison can fail: this crate's own variant (no official quirks: masks instead of the zero
/// sentinel, its own lane search and crosswalk resampling, f64 frame) differs from the fixture.
#[test]
fn non_official_features_differ_from_fixture() {
    let Some((file, scen)) = fixtures() else {
        return;
    };
    let s = build_planning_sample(&scen, 10, &PlanningConfig::default()).unwrap();
    let lanes = file.get("input.map_lanes").expect("input.map_lanes");
    let per = lanes.numel() / lanes.shape[0];
    let want = HostTensor::f32(
        lanes.shape[1..].to_vec(),
        lanes.to_f64()[..per].iter().map(|&v| v as f32).collect(),
    );
    let ours: Vec<f64> = s.map_lanes.data.iter().map(|&v| v as f64).collect();
    let (n, first) = mismatches("input.map_lanes[0]", &ours, &want);
    eprintln!("non-official lanes at t = 10: {n} of {per} differ; first: {first:?}");
    assert!(n > 0, "the non-official lanes equal the official ones");
}
