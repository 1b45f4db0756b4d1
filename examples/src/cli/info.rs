//! `ptr info --model mtr --config full`: facts about a model config as JSON (`{"params": N, ...}`),
//! computed from the layer shapes without allocating the model.

use std::error::Error;

use clap::Parser;
use ptr_models::models::mtr::MtrConfig;

#[derive(Parser, Debug)]
pub struct Args {
    /// Model family (mtr).
    #[arg(long, default_value = "mtr")]
    pub model: String,
    /// Config name (full, small, tiny) or a JSON file.
    #[arg(long, default_value = "full")]
    pub config: String,
}

pub fn run(args: Args) -> Result<(), Box<dyn Error>> {
    if args.model != "mtr" {
        return Err(format!("--model {}: unknown model (known: mtr)", args.model).into());
    }
    let cfg = MtrConfig::named_or_file(&args.config).map_err(|e| format!("--config: {e}"))?;
    println!(
        "{}",
        serde_json::json!({"model": "mtr", "config": cfg.name, "params": cfg.num_params()})
    );
    Ok(())
}
