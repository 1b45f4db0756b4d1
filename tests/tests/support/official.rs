//! Helpers of the official-MTR parity tests (`shared/data/mtr/README.md`): the fixture files, the
//! model built from the official weights, and max-deviation comparisons.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::PathBuf;

use ptr_core::prelude::*;
use ptr_core::record::{read_safetensors, HostTensor, TensorFile};
use ptr_models::features::IntentionPoints;
use ptr_models::models::mtr::official::{batch_from_official_tensors, load_official_state_dict};
use ptr_models::models::mtr::trace::official_outputs;
use ptr_models::models::mtr::{IntentionTable, Mtr, MtrConfig, MtrInput};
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

/// The official intention points (`const.intention_points.TYPE_*`, each `[k, 2]`; k = 64 here).
pub fn intention_points(f: &TensorFile) -> IntentionPoints {
    let mut per_type = BTreeMap::new();
    let mut k = None;
    for t in ["TYPE_VEHICLE", "TYPE_PEDESTRIAN", "TYPE_CYCLIST"] {
        let key = format!("const.intention_points.{t}");
        let h = f
            .get(&key)
            .unwrap_or_else(|| panic!("scenario fixture lacks `{key}`"));
        let &[n, 2] = h.shape.as_slice() else {
            panic!("{key}: shape {:?} is not [k, 2]", h.shape)
        };
        assert!(
            k.is_none_or(|k| k == n),
            "{key}: {n} points, the other types {k:?}"
        );
        k = Some(n);
        let v = h.to_f64();
        per_type.insert(
            t.to_string(),
            v.chunks_exact(2)
                .map(|p| [p[0] as f32, p[1] as f32])
                .collect(),
        );
    }
    IntentionPoints {
        k: k.expect("three types"),
        per_type,
        per_vehicle_command: BTreeMap::new(),
    }
}

/// `official-small` with the fixture's weights (strict load) and intention points.
pub fn official_model<B: Backend>(weights: &std::path::Path, f: &TensorFile) -> Mtr<B> {
    let cfg = MtrConfig::official_small();
    let points = intention_points(f);
    let table = IntentionTable::from_points(&points, points.k).unwrap();
    // A different seed than the file's: every value must come from the file.
    let mut m: Mtr<B> = cfg.init(table, &B::Device::default(), 12345);
    load_official_state_dict(&mut m, weights).expect("strict load of the official state_dict");
    m
}

/// The number of decoder layers the scenario fixture holds (`dec.layer{l}.pred_trajs`, l = 0, 1, ..).
pub fn decoder_layers(f: &TensorFile) -> usize {
    let n = (0..)
        .take_while(|l| f.get(&format!("dec.layer{l}.pred_trajs")).is_some())
        .count();
    assert!(n > 0, "scenario fixture lacks `dec.layer0.pred_trajs`");
    n
}

/// Shape of tensor `key` of a fixture; panics naming the key when absent.
#[track_caller]
pub fn shape(f: &TensorFile, key: &str) -> Vec<usize> {
    f.get(key)
        .unwrap_or_else(|| panic!("fixture lacks `{key}`"))
        .shape
        .clone()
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

pub const FACTOR: f64 = 4.0;
pub const FACTOR_WGPU: f64 = 8.0;

/// README section 5: max |f32 - f64| of the official code per tensor.
pub const NOISE: &[(&str, f64)] = &[
    ("enc.obj_feature", 2.0e-6),
    ("enc.map_feature", 3.4e-6),
    ("enc.center_objects_feature", 5.8e-7),
    ("dec.intention_query", 6.3e-6),
    ("dec.obj_feature_fused", 6.8e-7),
    ("dec.pred_dense_trajs", 4.4e-6),
    ("dec.layer0.obj_query_feature", 1.3e-6),
    ("dec.layer1.obj_query_feature", 1.6e-6),
    ("dec.layer0.map_query_feature", 7.2e-7),
    ("dec.layer1.map_query_feature", 1.9e-6),
    ("dec.layer0.query_content", 3.5e-7),
    ("dec.layer1.query_content", 4.5e-7),
    ("dec.layer0.pred_scores", 5.3e-8),
    ("dec.layer1.pred_scores", 5.6e-8),
    ("dec.layer0.pred_trajs", 1.7e-7),
    ("dec.layer1.pred_trajs", 1.5e-7),
    ("out.pred_scores", 1.3e-9),
    ("out.pred_trajs", 1.4e-7),
];

/// README 5's noise of tensor `name` (one of `NOISE`).
#[track_caller]
pub fn noise_of(name: &str) -> f64 {
    NOISE
        .iter()
        .find(|(n, _)| *n == name)
        .unwrap_or_else(|| panic!("no README-5 noise level for `{name}`"))
        .1
}

/// Noise of the last layer's (`dec.layer1`) `pred_trajs` minus its mean over the queries (README 5).
pub const CENTERED_NOISE: f64 = 1.5e-7;

/// Our forward (official weights) on the fixture's own inputs.
pub fn run<B: Backend>(f: &TensorFile, w: &std::path::Path) -> BTreeMap<String, HostTensor> {
    let m = official_model::<B>(w, f);
    let batch = batch_from_official_tensors(f, std::path::Path::new(SCENE)).unwrap();
    let input = MtrInput::<B>::from_batch(&batch, &B::Device::default());
    official_outputs(&m, &input)
}

/// `x [b, q, rest]` minus its mean over `q`.
fn centered(t: &HostTensor) -> HostTensor {
    let (b, q) = (t.shape[0], t.shape[1]);
    let rest: usize = t.shape[2..].iter().product();
    let v = t.to_f64();
    let mut out = v.clone();
    for i in 0..b {
        for r in 0..rest {
            let mean = (0..q).map(|j| v[(i * q + j) * rest + r]).sum::<f64>() / q as f64;
            for j in 0..q {
                out[(i * q + j) * rest + r] -= mean;
            }
        }
    }
    HostTensor::f64(t.shape.clone(), out)
}

/// The descending order of each agent's logits `[b, k]`, the top `n`.
fn top_by_logit(t: &HostTensor, n: usize) -> Vec<Vec<usize>> {
    let (b, k) = (t.shape[0], t.shape[1]);
    let v = t.to_f64();
    (0..b)
        .map(|i| {
            let row = &v[i * k..(i + 1) * k];
            let mut idx: Vec<usize> = (0..k).collect();
            idx.sort_by(|&a, &c| row[c].total_cmp(&row[a]));
            idx.truncate(n);
            idx
        })
        .collect()
}

/// Our picks `[b, modes]` are the stored logits' top `modes` (6 here), except that picks whose
/// stored logits lie within `tie` of each other may swap (and the last may be the next one when
/// those two are within `tie`).
fn assert_picks_are_top(got: &HostTensor, logits: &HostTensor, tie: f64, exact: bool) {
    let modes = got.shape[1];
    let want = top_by_logit(logits, modes + 1);
    let (b, k) = (logits.shape[0], logits.shape[1]);
    let lv = logits.to_f64();
    let g = got.to_i64();
    for i in 0..b {
        let mine: Vec<usize> = g[i * modes..(i + 1) * modes]
            .iter()
            .map(|&v| v as usize)
            .collect();
        if exact {
            assert_eq!(mine, want[i][..modes], "agent {i}: NMS picks");
            continue;
        }
        for (r, &q) in mine.iter().enumerate() {
            let l = lv[i * k + q];
            let ref_l = lv[i * k + want[i][r]];
            assert!(
                (l - ref_l).abs() <= tie && want[i].contains(&q),
                "agent {i} pick {r}: query {q} (logit {l}) vs the stored order {:?}",
                want[i]
            );
        }
    }
}

/// Asserts every compared tensor is within `factor` times its README-5 noise (see the forward
/// test's doc), the index tensors equal, and the NMS picks the stored logits' top modes.
pub fn check(got: &BTreeMap<String, HostTensor>, f: &TensorFile, factor: f64, exact_picks: bool) {
    for &(name, noise) in NOISE.iter().filter(|(n, _)| n.starts_with("enc.")) {
        assert_within(name, &got[name], f.get(name).unwrap(), factor * noise);
    }
    check_decoder(got, f, factor, exact_picks);
}

/// The decoder and output part of [`check`] (every `dec.*` / `out.*` tensor of `NOISE`, indices,
/// the query-specific part of the last layer, NMS picks).
pub fn check_decoder(
    got: &BTreeMap<String, HostTensor>,
    f: &TensorFile,
    factor: f64,
    exact_picks: bool,
) {
    for &(name, noise) in NOISE.iter().filter(|(n, _)| !n.starts_with("enc.")) {
        assert_within(name, &got[name], f.get(name).unwrap(), factor * noise);
    }
    let last = decoder_layers(f) - 1;
    for l in 0..=last {
        let name = format!("dec.layer{l}.map_collected_idxs");
        assert_eq!(
            got[&name].to_i64(),
            f.get(&name).unwrap().to_i64(),
            "{name} differs"
        );
        eprintln!("{name}: equal");
    }
    let trajs = format!("dec.layer{last}.pred_trajs");
    assert_within(
        &format!("{trajs} minus query mean"),
        &centered(&got[&trajs]),
        &centered(f.get(&trajs).unwrap()),
        factor * CENTERED_NOISE,
    );
    // NMS: README 6, no suppression happens, the picks are the logit order.
    let scores = format!("dec.layer{last}.pred_scores");
    let logit_noise = noise_of(&scores);
    assert_picks_are_top(
        &got["out.selected_idxs"],
        f.get(&scores).unwrap(),
        factor * logit_noise,
        exact_picks,
    );
    let same = got["out.selected_idxs"].to_i64() == f.get("out.selected_idxs").unwrap().to_i64();
    eprintln!("out.selected_idxs: equal to the official picks: {same}");
    if exact_picks {
        assert_eq!(
            got["out.selected_idxs"].to_i64(),
            f.get("out.selected_idxs").unwrap().to_i64()
        );
    }
}

/// Our loss scalars and the official MTR's `get_loss` names (under `loss.` / `loss_evalbn.`),
/// with the factor that turns ours into theirs: MTR logs the velocity term with its weight 0.5
/// applied.
pub const LOSS_NAMES: [(&str, &str, f64); 10] = [
    ("loss", "total", 1.0),
    ("loss_dense", "loss_dense_prediction", 1.0),
    ("layer0/loss", "loss_layer0", 1.0),
    ("layer1/loss", "loss_layer1", 1.0),
    ("layer0/reg", "loss_layer0_reg_gmm", 1.0),
    ("layer1/reg", "loss_layer1_reg_gmm", 1.0),
    ("layer0/vel", "loss_layer0_reg_vel", 0.5),
    ("layer1/vel", "loss_layer1_reg_vel", 0.5),
    ("layer0/cls", "loss_layer0_cls", 1.0),
    ("layer1/cls", "loss_layer1_cls", 1.0),
];
