//! Helpers of the official-GameFormer parity tests (`shared/data/gameformer/README.md`): the
//! fixture files, the model with the official weights, the README section 7 noise table and
//! max-deviation comparisons.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ptr_core::prelude::*;
use ptr_core::record::{load_tensors, read_safetensors, HostTensor, TensorFile};
use ptr_models::models::gameformer::official::{load_official_state_dict, map_official};
use ptr_models::models::gameformer::{GameFormer, GameFormerConfig, GameFormerInput};
use ptr_models::scenario::fixtures::require_fixture;

pub const WEIGHTS: &str = "gameformer/gf_seed0.safetensors";
pub const SCENE: &str = "gameformer/637f20cafde22ff8.safetensors";

/// `(weights path, scenario tensors)`, or `None` (skipped) without the fixtures.
pub fn fixtures() -> Option<(PathBuf, TensorFile)> {
    let w = require_fixture(WEIGHTS)?;
    let s = require_fixture(SCENE)?;
    Some((w, read_safetensors(&s).expect("scenario fixture reads")))
}

/// The official config with the fixture's weights (strict load), in eval mode. Built from another
/// seed than the file's, so every value must come from the file.
pub fn official_model<B: Backend>(weights: &Path) -> GameFormer<B> {
    let mut m: GameFormer<B> = GameFormerConfig::official()
        .init(&B::Device::default(), 12345)
        .expect("official config builds");
    let report = load_official_state_dict(&mut m, weights).expect("strict load of gf_seed0");
    assert!(report.is_clean(), "{report}");
    m.eval()
}

/// The official config with the given (already official-named) tensors, strictly.
pub fn model_from_tensors<B: Backend>(tensors: BTreeMap<String, HostTensor>) -> GameFormer<B> {
    let mut m: GameFormer<B> = GameFormerConfig::official()
        .init(&B::Device::default(), 12345)
        .expect("official config builds");
    let mapped = map_official(tensors, 11, 6, Path::new(WEIGHTS)).expect("tied weights");
    load_tensors(&mut m, &mapped, LoadOptions::strict(), Path::new(WEIGHTS)).expect("strict load");
    m.eval()
}

/// The fixture's `input.*` as the model's input.
pub fn input<B: Backend>(f: &TensorFile) -> GameFormerInput<B> {
    GameFormerInput::from_tensors(f, Path::new(SCENE), &B::Device::default())
        .expect("fixture inputs read")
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

/// Asserts `max |got - want| <= tol` and prints the deviation and its ratio to the noise.
#[track_caller]
pub fn assert_within(name: &str, got: &HostTensor, want: &HostTensor, noise: f64, tol: f64) -> f64 {
    let (dev, scale) = max_dev(name, got, want);
    eprintln!(
        "{name}: max |ours - official| = {dev:.3e} ({:.1} x noise {noise:.1e}; tol {tol:.1e}; max |official| {scale:.3})",
        dev / noise
    );
    assert!(
        dev <= tol,
        "{name}: max deviation {dev:.3e} > tolerance {tol:.1e}"
    );
    dev
}

/// README section 7: per tensor (`{k}` = any level), the official code's max |f32 - f64| and the
/// README's suggested atol (4 to 15 times that noise).
pub const NOISE: &[(&str, f64, f64)] = &[
    ("enc.ego_lstm_out", 8.5e-8, 1e-6),
    ("enc.actor_lstm_out", 1.3e-7, 1e-6),
    ("enc.encoded_actors", 1.7e-7, 2e-6),
    ("enc.lane_points.b0a0", 6.9e-6, 5e-5),
    ("enc.lanes_segmented", 8.1e-6, 5e-5),
    ("enc.crosswalk_points.b0a0", 1.4e-6, 3e-5),
    ("enc.crosswalks_segmented", 4.2e-6, 3e-5),
    ("enc.fusion_layer0_out", 2.4e-6, 2e-5),
    ("enc.encodings", 2.0e-6, 2e-5),
    ("dec.level0.query", 1.3e-6, 1e-5),
    ("content", 2.3e-6, 2e-5),
    ("interactions", 1.5e-6, 2e-5),
    ("scores", 4.3e-7, 3e-6),
    ("dec.level1.future_encoding", 7.2e-6, 5e-4),
    ("dec.level2.future_encoding", 2.2e-5, 5e-4),
    ("dec.level3.future_encoding", 1.6e-5, 5e-4),
    ("dec.level4.future_encoding", 3.5e-5, 5e-4),
    ("futures_pooled", 9.2e-7, 5e-5),
    ("interaction", 2.8e-6, 5e-5),
];

/// README 7's `(noise, atol)` of a tensor name (exact name, or its `dec.level{k}.` suffix).
#[track_caller]
pub fn noise_of(name: &str) -> (f64, f64) {
    let suffix = name.rsplit('.').next().unwrap_or(name);
    NOISE
        .iter()
        .find(|(n, _, _)| *n == name)
        .or_else(|| NOISE.iter().find(|(n, _, _)| *n == suffix))
        .map(|&(_, a, b)| (a, b))
        .unwrap_or_else(|| panic!("no README-7 noise level for `{name}`"))
}

/// README 7: the mode-specific part of the trajectories (minus the mean over modes) has noise
/// <= 1.4e-6 and a suggested atol of 1e-5; the mode-centred scores 3e-6 as the raw ones.
pub const CENTERED: (f64, f64) = (1.4e-6, 1e-5);

/// `x [b, n, m, rest..]` minus its mean over the modes (dim 2).
pub fn mode_centred(t: &HostTensor) -> HostTensor {
    let outer = t.shape[0] * t.shape[1];
    let m = t.shape[2];
    let rest: usize = t.shape[3..].iter().product();
    let v = t.to_f64();
    let mut out = v.clone();
    for o in 0..outer {
        for r in 0..rest {
            let at = |j: usize| (o * m + j) * rest + r;
            let mean = (0..m).map(|j| v[at(j)]).sum::<f64>() / m as f64;
            for j in 0..m {
                out[at(j)] -= mean;
            }
        }
    }
    HostTensor::f64(t.shape.clone(), out)
}

/// The `enc.*` and `dec.*` names of the fixture.
pub fn compared_names(f: &TensorFile) -> Vec<String> {
    f.tensors
        .keys()
        .filter(|k| k.starts_with("enc.") || k.starts_with("dec."))
        .cloned()
        .collect()
}

/// The fixture cut to its first `k` samples: every tensor whose leading dim is the batch
/// (`input.ego`'s) keeps its first `k` rows (the eval forward treats samples independently).
pub fn first_samples(f: &TensorFile, k: usize) -> TensorFile {
    use ptr_core::record::HostData;
    let b = f.get("input.ego").expect("input.ego").shape[0];
    let cut = |t: &HostTensor| -> HostTensor {
        if t.shape.first() != Some(&b) {
            return t.clone();
        }
        let per: usize = t.shape[1..].iter().product();
        let n = k * per;
        let mut shape = t.shape.clone();
        shape[0] = k;
        let data = match &t.data {
            HostData::F32(v) => HostData::F32(v[..n].to_vec()),
            HostData::F64(v) => HostData::F64(v[..n].to_vec()),
            HostData::I64(v) => HostData::I64(v[..n].to_vec()),
        };
        HostTensor { shape, data }
    };
    TensorFile {
        tensors: f.tensors.iter().map(|(n, t)| (n.clone(), cut(t))).collect(),
        metadata: f.metadata.clone(),
    }
}
