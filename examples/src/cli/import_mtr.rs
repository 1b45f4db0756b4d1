//! `ptr import-mtr --state-dict F.safetensors --config C --out DIR`: an official MTR checkpoint
//! (its `model_state` state_dict exported to safetensors with PyTorch names) as a ptr-rs
//! checkpoint directory, the layout training writes (`DIR/intention_points.json`,
//! `DIR/checkpoints/ckpt-*/{model,optim}.safetensors, config.json, trainer.json`), which
//! `ptr forward`, `ptr evaluate --checkpoint` and training's resume then use like any other.
//!
//! The state_dict loads strictly (a missing or unused key is an error; BatchNorm's
//! `num_batches_tracked` counters are dropped). Official checkpoints come without intention points
//! (MTR reads `data/waymo/cluster_64_center_dict.pkl`): export its three (64, 2) arrays to our JSON
//! (`{"k": 64, "per_type": {"TYPE_VEHICLE": [[x, y], ...], "TYPE_PEDESTRIAN": ..., "TYPE_CYCLIST":
//! ...}}`) and pass `--intention-points FILE`, or pass a tensor file holding
//! `const.intention_points.TYPE_*` (the oracle fixture) with `--intention-points-tensors FILE`.
//!
//! Exporting from PyTorch (outside ptr-rs):
//! `safetensors.torch.save_file(torch.load(ckpt)["model_state"], "mtr.safetensors")`.

use std::error::Error;
use std::path::PathBuf;

use clap::Parser;
use ptr_backend_cpu::CpuAutodiff;
use ptr_core::record::read_safetensors;
use ptr_models::features::IntentionPoints;
use ptr_models::models::mtr::checkpoint_io::import_official_checkpoint;
use ptr_models::models::mtr::official::intention_points_from_tensors;

#[derive(Parser, Debug)]
pub struct Args {
    /// The official state_dict as safetensors.
    #[arg(long)]
    pub state_dict: PathBuf,
    /// Config name (full, official-small, ...) or JSON file the checkpoint was trained with.
    #[arg(long)]
    pub config: String,
    /// Output run directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Intention points in our JSON format.
    #[arg(long, required_unless_present = "intention_points_tensors")]
    pub intention_points: Option<PathBuf>,
    /// Or: a safetensors file with `const.intention_points.TYPE_*` (64, 2) tensors.
    #[arg(long, conflicts_with = "intention_points")]
    pub intention_points_tensors: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<(), Box<dyn Error>> {
    let cfg = super::forward::config(&args.config)?;
    let points = match (&args.intention_points, &args.intention_points_tensors) {
        (Some(p), _) => IntentionPoints::load(p)?,
        (None, Some(t)) => intention_points_from_tensors(&read_safetensors(t)?)
            .ok_or_else(|| format!("{}: no const.intention_points.TYPE_* tensors", t.display()))?,
        (None, None) => return Err("--intention-points or --intention-points-tensors".into()),
    };
    let ckpt =
        import_official_checkpoint::<CpuAutodiff>(&args.state_dict, &cfg, &points, &args.out)?;
    eprintln!(
        "imported {} ({} config, {} parameters) into {}",
        args.state_dict.display(),
        cfg.name,
        cfg.num_params(),
        ckpt.display()
    );
    Ok(())
}
