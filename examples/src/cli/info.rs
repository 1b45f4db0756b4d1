//! `ptr info --model mtr|ptr|gameformer --config NAME|FILE`: facts about a model config as JSON
//! (`{"model", "config", "params", "base_params", "components"}`). The base MTR's count comes from
//! the layer shapes without allocating the model; a config with planning components (every PTR
//! config) is built once on the CPU, since components also widen base layers (agent input,
//! fusion, head), and its parameters are counted.

use std::error::Error;

use clap::Parser;
use ptr_core::nn::Module;
use ptr_models::models::mtr::{IntentionTable, Mtr, MtrConfig};
use ptr_models::models::ptr as ptr_model;

#[derive(Parser, Debug)]
pub struct Args {
    /// Model family: mtr, ptr (MTR plus every planning component), or gameformer.
    #[arg(long, default_value = "mtr")]
    pub model: String,
    /// Config name (full, small, tiny; mtr also official-small; gameformer official, which `full`
    /// also names, lite, ptr-official, ptr-lite) or a JSON file.
    #[arg(long, default_value = "full")]
    pub config: String,
}

/// The config `--model` / `--config` name (shared with `ptr forward`).
pub fn model_config(model: &str, config: &str) -> Result<MtrConfig, Box<dyn Error>> {
    let cfg = match model {
        "mtr" => MtrConfig::named_or_file(config),
        "ptr" => ptr_model::named_or_file(config),
        m => {
            return Err(format!("--model {m}: unknown model (known: mtr, ptr, gameformer)").into())
        }
    };
    Ok(cfg.map_err(|e| format!("--config: {e}"))?)
}

/// The parameters of `cfg` with its components (built on the CPU when it has any).
pub fn count_params(cfg: &MtrConfig) -> Result<usize, Box<dyn Error>> {
    if cfg.components.is_empty() {
        return Ok(cfg.num_params());
    }
    // Any table of the right size will do: the counts do not depend on the points.
    let mut table = IntentionTable::fan(cfg.decoder.num_intention_points);
    table.vehicle_commands = Some(std::array::from_fn(|_| table.sets[0].clone()));
    let device = Default::default();
    let model: Mtr<ptr_backend_cpu::CpuBackend<f32>> = cfg.try_init(table, &device, 0)?;
    Ok(model.num_params())
}

pub fn run(args: Args) -> Result<(), Box<dyn Error>> {
    if args.model == "gameformer" {
        return gameformer_info(&args);
    }
    let cfg = model_config(&args.model, &args.config)?;
    let names: Vec<&str> = cfg.components.0.iter().map(|c| c.name()).collect();
    println!(
        "{}",
        serde_json::json!({
            "model": args.model,
            "config": cfg.name,
            "params": count_params(&cfg)?,
            "base_params": cfg.num_params(),
            "components": names,
        })
    );
    Ok(())
}

/// GameFormer's config (a name of `GameFormerConfig::named` or a JSON file), built on the CPU and
/// counted.
fn gameformer_info(args: &Args) -> Result<(), Box<dyn Error>> {
    let name = if args.config == "full" {
        "official"
    } else {
        &args.config
    };
    let cfg = super::forward_gameformer::gameformer_config(name)?;
    let model = cfg.init::<ptr_backend_cpu::CpuBackend<f32>>(&Default::default(), 0)?;
    let base = ptr_models::models::gameformer::GameFormerConfig {
        components: Default::default(),
        ..cfg.clone()
    }
    .init::<ptr_backend_cpu::CpuBackend<f32>>(&Default::default(), 0)?;
    println!(
        "{}",
        serde_json::json!({
            "model": "gameformer",
            "config": name,
            "params": model.num_params(),
            "base_params": base.num_params(),
            "components": model.components.names(),
            "shared_fusion": cfg.shared_fusion,
        })
    );
    Ok(())
}
