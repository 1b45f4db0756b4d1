//! `ptr forward --model gameformer`: one eval-mode forward of GameFormer on `input.*` tensors
//! (`ptr features --model gameformer` or the official pipeline), written under the official
//! fixture's names (`shared/data/gameformer/README.md` sections 4.2-4.5):
//!
//! ```text
//! ptr forward --model gameformer --config official --weights gf_seed0.safetensors \
//!     --inputs gf_inputs.safetensors --out gf_outputs.safetensors
//! ptr forward --model gameformer --weights runs/gf --inputs I --out O   # our checkpoint directory
//! ```
//! `--weights` is an official state_dict (safetensors, PyTorch names, loaded strictly; needs
//! `--config`: `official` or a JSON file of a `GameFormerConfig`) or a checkpoint directory holding
//! `model.safetensors` + `model.json`, or a `train_gameformer` run directory (its newest
//! checkpoint; `<run>/gameformer`) — its own config; `--config`, if given, must equal it.
//! Written: every `enc.*` / `dec.level{k}.*` tensor of the trace, and, when the inputs carry
//! `input.gt_future_states`, the official `level_k_loss` (`loss.total`, `loss.level{k}.il` /
//! `.inter` / `.best_mode` / `.best_mode_gap`, `loss.results`), `motion_metrics` (`metrics.*`) and
//! the open-loop test metrics of every sample (`test.*`), as the fixture stores them.

use std::collections::BTreeMap;
use std::error::Error;
use std::path::Path;

use ptr_core::nn::Module;
use ptr_core::prelude::*;
use ptr_core::record::{load_config, HostData, HostTensor, TensorFile};
use ptr_models::models::gameformer::checkpoint_io::load_gameformer_checkpoint;
use ptr_models::models::gameformer::loss::{level_k_loss, motion_metrics};
use ptr_models::models::gameformer::official::load_official_state_dict;
use ptr_models::models::gameformer::open_loop::{open_loop_metrics, Dims};
use ptr_models::models::gameformer::trace::official_outputs;
use ptr_models::models::gameformer::{GameFormer, GameFormerConfig, GameFormerInput};

use super::forward::Args;

/// A named config (`official`, `lite`, `ptr-official`, `ptr-lite`: `GameFormerConfig::named`) or
/// a JSON file of a [`GameFormerConfig`] (strict: unknown keys are errors).
pub fn gameformer_config(name: &str) -> Result<GameFormerConfig, Box<dyn Error>> {
    if let Some(c) = GameFormerConfig::named(name) {
        return Ok(c);
    }
    let path = Path::new(name);
    if !path.is_file() {
        return Err(format!(
            "--config {name}: neither a name (official, lite, ptr-official, ptr-lite) nor a JSON file"
        )
        .into());
    }
    let cfg: GameFormerConfig = load_config(path)?;
    cfg.validate().map_err(|e| format!("{name}: {e}"))?;
    Ok(cfg)
}

/// The model of `--weights`: a checkpoint directory (its own config, which `want` must equal) or an
/// official state_dict file loaded strictly into `want`. A checkpoint directory is a
/// `save_gameformer` pair or a `train_gameformer` run (its newest checkpoint).
pub fn load_gameformer_weights<B: Backend>(
    weights: &Path,
    want: Option<&GameFormerConfig>,
) -> Result<GameFormer<B>, Box<dyn Error>> {
    let device = B::Device::default();
    if weights.is_dir() {
        let m = load_gameformer_checkpoint::<B>(weights, &device)?;
        if let Some(want) = want {
            if *want != m.config {
                return Err(format!(
                    "--config differs from the config of the checkpoint {}",
                    weights.display()
                )
                .into());
            }
        }
        return Ok(m);
    }
    let cfg = want.ok_or("--config is required with a weights file (e.g. --config official)")?;
    let mut m: GameFormer<B> = cfg.init(&device, 0)?;
    let report = load_official_state_dict(&mut m, weights)?;
    if !report.is_clean() {
        return Err(format!("{}: {report}", weights.display()).into());
    }
    Ok(m)
}

fn host<B: Backend, const D: usize>(t: &Tensor<B, D>) -> HostTensor {
    HostTensor::from_tensor(t)
}

fn ids(shape: Vec<usize>, v: impl IntoIterator<Item = usize>) -> HostTensor {
    HostTensor {
        shape,
        data: HostData::I64(v.into_iter().map(|i| i as i64).collect()),
    }
}

fn f32s(shape: Vec<usize>, v: impl IntoIterator<Item = f64>) -> HostTensor {
    HostTensor::f32(shape, v.into_iter().map(|x| x as f32).collect())
}

/// `input.gt_future_states` `[B, N, T, 5]` of the inputs, checked against the model, if present.
fn ground_truth<'a>(
    inputs: &'a TensorFile,
    source: &Path,
    b: usize,
    cfg: &GameFormerConfig,
) -> Result<Option<&'a HostTensor>, Box<dyn Error>> {
    let Some(gt) = inputs.get("input.gt_future_states") else {
        return Ok(None);
    };
    let want = [b, cfg.agents(), cfg.future_len, 5];
    if gt.shape != want {
        return Err(format!(
            "{}: tensor `input.gt_future_states` has shape {:?}, expected {want:?}",
            source.display(),
            gt.shape
        )
        .into());
    }
    Ok(Some(gt))
}

/// The loss, training metrics and open-loop test metrics under the fixture's names.
fn scored<B: Backend>(
    levels: &[ptr_models::models::gameformer::Level<B>],
    inputs: &TensorFile,
    gt: &HostTensor,
    device: &B::Device,
) -> BTreeMap<String, HostTensor> {
    let mut m = BTreeMap::new();
    let [b, n, t, c] = [gt.shape[0], gt.shape[1], gt.shape[2], gt.shape[3]];
    let gt_t: Tensor<B, 4> = gt.to_tensor(device);
    let loss = level_k_loss(levels, &gt_t, None);
    m.insert("loss.total".into(), f32s(vec![], [loss.total.scalar_f64()]));
    for (k, l) in loss.levels.iter().enumerate() {
        let name = |s: &str| format!("loss.level{k}.{s}");
        m.insert(name("il"), f32s(vec![], [l.il.scalar_f64()]));
        if let Some(i) = &l.inter {
            m.insert(name("inter"), f32s(vec![], [i.scalar_f64()]));
        }
        m.insert(name("best_mode"), ids(vec![b], l.best_mode.iter().copied()));
        m.insert(
            name("best_mode_gap"),
            f32s(vec![b], l.best_mode_gap.iter().copied()),
        );
    }
    m.insert("loss.results".into(), host(loss.results()));
    let gt_v = gt.to_f64();
    let mm = motion_metrics(&loss.results().to_vec_f64(), &gt_v, b, n, t, c);
    for (k, v) in [
        ("plannerADE", mm.planner_ade),
        ("plannerFDE", mm.planner_fde),
        ("predictorADE", mm.predictor_ade),
        ("predictorFDE", mm.predictor_fde),
    ] {
        m.insert(format!("metrics.{k}"), HostTensor::f64(vec![], vec![v]));
    }

    let last = levels.last().expect("level 0 is always decoded");
    let modes = last.scores.dims()[2];
    let traj = last.interactions.to_vec_f64();
    let scores = last.scores.to_vec_f64();
    let ego = inputs.get("input.ego").expect("read by the input").to_f64();
    let nbs = inputs
        .get("input.neighbors")
        .expect("read by the input")
        .to_f64();
    let hist = ego.len() / (b * 9);
    let dims = Dims { n, modes, t, hist };
    let per = |v: &[f64], s: usize, k: usize| v[s * k..(s + 1) * k].to_vec();
    let runs: Vec<_> = (0..b)
        .map(|s| {
            open_loop_metrics(
                &per(&traj, s, n * modes * t * 4),
                &per(&scores, s, n * modes),
                &per(&ego, s, hist * 9),
                &per(&nbs, s, (n - 1) * hist * 9),
                &per(&gt_v, s, n * t * c),
                dims,
            )
        })
        .collect();
    let flag = |f: fn(&_) -> bool| f32s(vec![b], runs.iter().map(|r| f(r) as u8 as f64));
    m.insert("test.collision".into(), flag(|r| r.collision));
    m.insert("test.miss".into(), flag(|r| r.miss));
    m.insert(
        "test.best_mode".into(),
        ids(vec![b, n], runs.iter().flat_map(|r| r.best_mode.clone())),
    );
    m.insert(
        "test.best_mode_gap".into(),
        f32s(
            vec![b, n],
            runs.iter().flat_map(|r| r.best_mode_gap.clone()),
        ),
    );
    m.insert(
        "test.plan".into(),
        f32s(vec![b, t, 3], runs.iter().flat_map(|r| r.plan.concat())),
    );
    m.insert(
        "test.plan_error".into(),
        f32s(vec![b, t], runs.iter().flat_map(|r| r.plan_error.clone())),
    );
    m.insert(
        "test.predictions".into(),
        f32s(
            vec![b, n - 1, t, 2],
            runs.iter()
                .flat_map(|r| r.predictions.iter().flat_map(|p| p.concat())),
        ),
    );
    m.insert(
        "test.pred_ADE".into(),
        HostTensor::f64(vec![b], runs.iter().map(|r| r.pred_ade).collect()),
    );
    m.insert(
        "test.pred_FDE".into(),
        HostTensor::f64(vec![b], runs.iter().map(|r| r.pred_fde).collect()),
    );
    m
}

/// The whole output file of `ptr forward --model gameformer`.
pub fn forward_gameformer<B: Backend>(
    args: &Args,
    inputs: &TensorFile,
) -> Result<TensorFile, Box<dyn Error>> {
    if !matches!(args.components.as_str(), "all" | "none") {
        return Err(format!(
            "--components {}: GameFormer takes no planning components here (none / all)",
            args.components
        )
        .into());
    }
    let want = args.config.as_deref().map(gameformer_config).transpose()?;
    let model = load_gameformer_weights::<B>(&args.weights, want.as_ref())?.eval();
    let device = B::Device::default();
    let input = GameFormerInput::<B>::from_tensors(inputs, &args.inputs, &device)?;
    let gt = ground_truth(inputs, &args.inputs, input.batch(), &model.config)?;
    let out = no_grad(|| model.try_forward(&input))
        .map_err(|e| format!("{}: {e}", args.inputs.display()))?;
    let mut tensors = official_outputs(&out);
    if let Some(gt) = gt {
        tensors.extend(no_grad(|| scored(&out.levels, inputs, gt, &device)));
    }
    let mut metadata = BTreeMap::new();
    metadata.insert("model".into(), "gameformer".into());
    metadata.insert(
        "config".into(),
        serde_json::to_string(&model.config).expect("config serialises"),
    );
    metadata.insert("weights".into(), args.weights.display().to_string());
    metadata.insert("backend".into(), args.backend.clone());
    for k in ["scenario_id", "timesteps"] {
        if let Some(v) = inputs.metadata.get(k) {
            metadata.insert(k.into(), v.clone());
        }
    }
    Ok(TensorFile { tensors, metadata })
}
