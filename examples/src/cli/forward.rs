//! `ptr forward`: one eval-mode forward of a model on given input tensors, outputs written under
//! the official MTR's tensor names (`shared/data/mtr/README.md` section 4):
//!
//! ```text
//! ptr forward --model mtr --config official-small --weights mtr_small_seed0.safetensors \
//!     --inputs inputs.safetensors --out outputs.safetensors
//! ptr forward --model mtr --weights runs/imported --inputs inputs.safetensors --out o.safetensors
//! ptr forward --model ptr --config official-small --components none --weights W --inputs I --out O
//! ptr forward --model gameformer --config official --weights gf_seed0.safetensors --inputs I --out O
//! ```
//! `--model gameformer` is `forward_gameformer` (GameFormer's inputs, outputs and names).
//! `--model ptr` takes the PTR config of `--config` (MTR plus every planning component);
//! `--components none|all|a,b` keeps none, all, or the listed ones of them (`none` is MTR, so an
//! official MTR state_dict reproduces the official outputs through the PTR path too).
//! `--weights` is an official state_dict as safetensors (PyTorch names, loaded strictly; needs
//! `--config`) or a checkpoint directory (`ptr import-mtr` or training; its own config). The inputs
//! are `input.*` tensors (`ptr features` or the official pipeline). Intention points: from
//! `--intention-points FILE` (our JSON), else the inputs' `const.intention_points.*`, else the
//! checkpoint's. Written: `enc.obj_feature`, `enc.map_feature`, `enc.center_objects_feature`,
//! `dec.*` (dense future, intention query, per layer `pred_trajs`, `pred_scores`,
//! `map_collected_idxs`, branch features), `out.pred_trajs`, `out.pred_scores`,
//! `out.selected_idxs`, and, when the inputs carry labels, the eval-mode losses `loss_evalbn.*`.

use std::collections::BTreeMap;
use std::error::Error;
use std::path::{Path, PathBuf};

use clap::Parser;
use ptr_core::prelude::*;
use ptr_core::record::{read_safetensors, write_safetensors, HostTensor, TensorFile};
use ptr_models::features::IntentionPoints;
use ptr_models::loss::mtr_loss;
use ptr_models::models::mtr::checkpoint_io::load_mtr_checkpoint;
use ptr_models::models::mtr::official::{
    batch_from_official_tensors, intention_points_from_tensors, load_official_state_dict,
};
use ptr_models::models::mtr::trace::official_outputs;
use ptr_models::models::mtr::{IntentionTable, Mtr, MtrConfig, MtrInput, MtrTargets};

use super::forward_gameformer::forward_gameformer;

#[derive(Parser, Debug)]
pub struct Args {
    /// Model family: mtr, ptr (MTR plus every planning component), or gameformer.
    #[arg(long, default_value = "mtr")]
    pub model: String,
    /// Config name (mtr / ptr: full, official-small, small, tiny; gameformer: official) or a JSON
    /// file; required with a weights file.
    #[arg(long)]
    pub config: Option<String>,
    /// Of the config's planning components keep `none`, `all` (default) or a comma list of names.
    #[arg(long, default_value = "all")]
    pub components: String,
    /// Official state_dict (.safetensors) or a checkpoint directory.
    #[arg(long)]
    pub weights: PathBuf,
    /// Input tensors (`input.*`).
    #[arg(long)]
    pub inputs: PathBuf,
    /// Output safetensors file.
    #[arg(long)]
    pub out: PathBuf,
    /// Intention points (our JSON format), overriding the inputs' and the checkpoint's.
    #[arg(long)]
    pub intention_points: Option<PathBuf>,
    /// cpu, or wgpu (binary built with `--features wgpu`).
    #[arg(long, default_value = "cpu")]
    pub backend: String,
}

/// A config by name or from a JSON file (strict: unknown keys are errors).
pub fn config(name: &str) -> Result<MtrConfig, Box<dyn Error>> {
    Ok(MtrConfig::named_or_file(name).map_err(|e| format!("--config: {e}"))?)
}

/// `cfg` with only the components `which` names: `none`, `all`, or a comma list.
pub fn select_components(mut cfg: MtrConfig, which: &str) -> Result<MtrConfig, Box<dyn Error>> {
    match which {
        "all" => {}
        "none" => cfg.components.0.clear(),
        list => {
            let want: Vec<&str> = list.split(',').map(str::trim).collect();
            let have: Vec<&str> = cfg.components.0.iter().map(|c| c.name()).collect();
            if let Some(bad) = want.iter().find(|w| !have.contains(w)) {
                return Err(format!(
                    "--components: `{bad}` is not a component of config `{}` (it has: {})",
                    cfg.name,
                    have.join(", ")
                )
                .into());
            }
            cfg.components.0.retain(|c| want.contains(&c.name()));
        }
    }
    Ok(cfg)
}

/// The model of `--weights` (file + `want`, the config it must have; or a checkpoint directory,
/// which holds its own config: `want`, if given, must equal it).
pub fn load_model<B: Backend>(
    weights: &Path,
    want: Option<&MtrConfig>,
    points: Option<&IntentionPoints>,
) -> Result<Mtr<B>, Box<dyn Error>> {
    if weights.is_dir() {
        let m = load_mtr_checkpoint::<B>(weights, points)?;
        if let Some(want) = want {
            if *want != m.config {
                return Err(format!(
                    "--config {} differs from the checkpoint's config `{}` ({})",
                    want.name,
                    m.config.name,
                    weights.display()
                )
                .into());
            }
        }
        return Ok(m);
    }
    let c = want.ok_or("--config is required with a weights file")?;
    let points = points.ok_or(
        "no intention points: give --intention-points (the inputs hold no const.intention_points.*)",
    )?;
    let table = IntentionTable::from_points(points, c.decoder.num_intention_points)?;
    let mut m: Mtr<B> = c.try_init(table, &B::Device::default(), 0)?;
    load_official_state_dict(&mut m, weights)?;
    Ok(m)
}

fn forward<B: Backend>(args: &Args, inputs: &TensorFile) -> Result<TensorFile, Box<dyn Error>> {
    let points = match &args.intention_points {
        Some(p) => Some(IntentionPoints::load(p)?),
        None => intention_points_from_tensors(inputs),
    };
    let want = match &args.config {
        Some(c) => Some(select_components(
            super::info::model_config(&args.model, c)?,
            &args.components,
        )?),
        None => None,
    };
    let model = load_model::<B>(&args.weights, want.as_ref(), points.as_ref())?;
    let batch = batch_from_official_tensors(inputs, &args.inputs)?;
    if model.config.components.reachable_lanes().is_some() && batch.reachable_lanes.is_none() {
        return Err(format!(
            "{}: the model has the reachable_lanes component but the inputs hold no reachable lanes (run it with --components none, or without reachable_lanes)",
            args.inputs.display()
        )
        .into());
    }
    let device = B::Device::default();
    let input = MtrInput::<B>::from_batch(&batch, &device);
    let mut tensors = official_outputs(&model, &input);
    if batch.center_gt_trajs_mask.data.iter().any(|&v| v != 0.0) {
        let mut m = model.clone();
        ptr_core::nn::Module::set_training(&mut m, false);
        let l = no_grad(|| {
            let out = m.forward(&input);
            mtr_loss(
                &out,
                &MtrTargets::from_batch(&batch, &device),
                &m.config.loss,
            )
            .scalars
        });
        for (ours, theirs) in [("loss", "total"), ("loss_dense", "loss_dense_prediction")] {
            tensors.insert(format!("loss_evalbn.{theirs}"), scalar(l[ours]));
        }
        for li in 0..m.config.decoder.num_decoder_layers {
            let g = |k: &str| l[&format!("layer{li}/{k}")];
            let p = format!("loss_evalbn.loss_layer{li}");
            tensors.insert(p.clone(), scalar(g("loss")));
            tensors.insert(format!("{p}_reg_gmm"), scalar(g("reg") * m.config.loss.reg));
            tensors.insert(format!("{p}_reg_vel"), scalar(g("vel") * m.config.loss.vel));
            tensors.insert(format!("{p}_cls"), scalar(g("cls")));
        }
    }
    let mut metadata = BTreeMap::new();
    metadata.insert("model".into(), format!("mtr/{}", model.config.name));
    metadata.insert("weights".into(), args.weights.display().to_string());
    metadata.insert("backend".into(), args.backend.clone());
    Ok(TensorFile { tensors, metadata })
}

fn scalar(v: f64) -> HostTensor {
    HostTensor::f32(vec![], vec![v as f32])
}

pub fn run(args: Args) -> Result<(), Box<dyn Error>> {
    let gameformer = match args.model.as_str() {
        "mtr" | "ptr" => false,
        "gameformer" => true,
        m => {
            return Err(format!("--model {m}: unknown model (known: mtr, ptr, gameformer)").into())
        }
    };
    let inputs = read_safetensors(&args.inputs)?;
    let file = match (args.backend.as_str(), gameformer) {
        ("cpu", false) => forward::<ptr_backend_cpu::CpuBackend<f32>>(&args, &inputs)?,
        ("cpu", true) => forward_gameformer::<ptr_backend_cpu::CpuBackend<f32>>(&args, &inputs)?,
        #[cfg(feature = "wgpu")]
        ("wgpu", false) => forward::<ptr_backend_wgpu::WgpuBackend>(&args, &inputs)?,
        #[cfg(feature = "wgpu")]
        ("wgpu", true) => forward_gameformer::<ptr_backend_wgpu::WgpuBackend>(&args, &inputs)?,
        (b, _) => return Err(format!("--backend {b}: not available in this build").into()),
    };
    write_safetensors(&args.out, &file)?;
    eprintln!(
        "wrote {} ({} tensors)",
        args.out.display(),
        file.tensors.len()
    );
    Ok(())
}
