//! `ptr visualize --scenario FILE [--index I] [--agent TRACK_INDEX] --out OUT.png|OUT.svg`: a picture of
//! one scenario at its current step (map, agents, history, ground-truth futures); with `--agent`, the
//! view centres on that track and its reachable lanes are highlighted (optionally filtered by `--command`).

use std::error::Error;
use std::path::PathBuf;

use ptr_models::features::commands::{Command, CommandConfig};
use ptr_models::features::lane_graph::LaneGraph;
use ptr_models::features::reachable_lanes::{reachable_lanes, ReachableLaneConfig};
use ptr_models::scenario::ScenarioReader;
use ptr_models::viz::{build_scene, save, SceneOptions};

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
    #[arg(long, default_value_t = 1000)]
    pub size: u32,
    /// Output picture, `.png` or `.svg`.
    #[arg(long)]
    pub out: PathBuf,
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
    let scene = build_scene(&scenario, &opts);
    save(&scene, &a.out)?;
    eprintln!("wrote {}", a.out.display());
    Ok(())
}
