//! `ptr visualize --scenario FILE [--index I] [--agent TRACK_INDEX] --out OUT.png|OUT.svg`: a picture of
//! one scenario at its current step (map, agents, history, ground-truth futures); with `--agent`, the
//! view centres on that track and its reachable lanes are highlighted (optionally filtered by `--command`).
//! With `--checkpoint DIR` (an MTR checkpoint directory, trained or from `ptr import-mtr`) the model's
//! 6 modes of every center agent are drawn too (`--official-typo` for official checkpoints).

use std::error::Error;
use std::path::PathBuf;

use ptr_models::features::commands::{Command, CommandConfig};
use ptr_models::features::lane_graph::LaneGraph;
use ptr_models::features::reachable_lanes::{reachable_lanes, ReachableLaneConfig};
use ptr_models::features::{MtrFeatureConfig, SampleConfig};
use ptr_models::models::mtr::checkpoint_io::load_mtr_checkpoint;
use ptr_models::scenario::ScenarioReader;
use ptr_models::train::mtr::{predict_mtr, predicted_modes};
use ptr_models::viz::{build_scene, save, PredictedModes, SceneOptions};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// WOMD Scenario TFRecord file.
    #[arg(long)]
    pub scenario: PathBuf,
    /// Which scenario of the file (0-based).
    #[arg(long, default_value_t = 0)]
    pub index: usize,
    /// Track index whose reachable lanes are drawn; the view centres on it.
    #[arg(long)]
    pub agent: Option<usize>,
    /// Filter the agent's reachable lanes by a command (LEFT_TURN, STRAIGHT, RIGHT_TURN, STATIONARY).
    #[arg(long)]
    pub command: Option<String>,
    /// Half width of the view in metres.
    #[arg(long, default_value_t = 60.0)]
    pub radius: f64,
    /// Image size in pixels.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u32).range(16..=16384))]
    pub size: u32,
    /// Output picture, `.png` or `.svg`.
    #[arg(long)]
    pub out: PathBuf,
    /// Draw the predictions of this MTR checkpoint directory.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// With --checkpoint: MTR's pedestrian-flag typo in the inputs (official checkpoints).
    #[arg(long, requires = "checkpoint")]
    pub official_typo: bool,
}

/// The checkpoint's final modes of every center agent of `scenario`, world frame, opacity by
/// score relative to the agent's best mode.
fn predictions(
    ckpt: &std::path::Path,
    official_typo: bool,
    scenario: &ptr_models::scenario::Scenario,
) -> Result<Vec<PredictedModes>, Box<dyn Error>> {
    let model = load_mtr_checkpoint::<ptr_backend_cpu::CpuBackend<f32>>(ckpt, None)?;
    let sample = SampleConfig {
        mtr: MtrFeatureConfig {
            compat_official_typo: official_typo,
            ..MtrFeatureConfig::default()
        },
        ..SampleConfig::default()
    };
    let (batches, _, _) = predict_mtr(&model, std::slice::from_ref(scenario), &sample, 1)?;
    let (batch, preds) = batches
        .into_iter()
        .next()
        .ok_or("the scenario could not be featurised")?;
    Ok(predicted_modes(&batch, &preds, scenario))
}

pub fn run(a: Args) -> Result<(), Box<dyn Error>> {
    let scenario = ScenarioReader::open(&a.scenario)?
        .nth(a.index)
        .ok_or_else(|| format!("{}: no scenario at index {}", a.scenario.display(), a.index))??;
    let mut opts = SceneOptions {
        radius_m: a.radius,
        size_px: a.size,
        focus_track: a.agent,
        ..Default::default()
    };
    if let Some(t) = a.agent {
        if t >= scenario.tracks.len() {
            return Err(format!(
                "--agent {t}: the scenario has {} tracks",
                scenario.tracks.len()
            )
            .into());
        }
        let cmd = match &a.command {
            Some(c) => Some(
                Command::from_name(c).ok_or_else(|| format!("--command {c}: unknown command"))?,
            ),
            None => None,
        };
        let graph = LaneGraph::new(&scenario);
        let r = reachable_lanes(
            &scenario,
            &graph,
            t,
            cmd,
            &ReachableLaneConfig::default(),
            &CommandConfig::default(),
        );
        eprintln!(
            "track {t}: {} routes, {} reachable-lane polylines",
            r.routes.len(),
            r.len()
        );
        opts.reachable = r.world;
    }
    if let Some(ckpt) = &a.checkpoint {
        opts.predictions = predictions(ckpt, a.official_typo, &scenario)?;
        eprintln!("{} center agents predicted", opts.predictions.len());
    }
    let scene = build_scene(&scenario, &opts);
    save(&scene, &a.out)?;
    eprintln!("wrote {}", a.out.display());
    Ok(())
}
