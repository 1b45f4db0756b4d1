//! The full training sample of a scenario: MTR's features plus PTR's commands and reachable lanes,
//! with the teacher-student command masking (paper, "Training"): each center agent's true command is
//! visible with probability `command_visible_prob` and `Unknown` otherwise; the SDC keeps its command
//! when `sdc_keeps_command` (planning). The random draw comes from the caller's RNG, so a seeded loader
//! is deterministic.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::scenario::Scenario;

use super::array::Array;
use super::commands::{command_for_track, Command, CommandConfig};
use super::error::FeatureError;
use super::lane_graph::LaneGraph;
use super::mtr_sample::{build_mtr_sample, MtrFeatureConfig, MtrSample};
use super::reachable_lanes::{reachable_lanes, ReachableLaneConfig, LANE_FEATURE_DIM};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SampleConfig {
    pub mtr: MtrFeatureConfig,
    /// Compute commands (None: MTR only).
    pub commands: Option<CommandConfig>,
    /// Compute reachable lanes (None: off).
    pub reachable: Option<ReachableLaneConfig>,
    /// Filter each agent's reachable lanes by its (visible) command.
    pub filter_lanes_by_command: bool,
    pub command_visible_prob: f64,
    pub sdc_keeps_command: bool,
}

impl Default for SampleConfig {
    fn default() -> Self {
        Self {
            mtr: MtrFeatureConfig::default(),
            commands: None,
            reachable: None,
            filter_lanes_by_command: true,
            command_visible_prob: 1.0,
            sdc_keeps_command: true,
        }
    }
}

impl SampleConfig {
    /// The same features with commands on (the default rule when off), each visible with
    /// probability `visible` (the SDC always when `sdc_keeps_command`). Prediction evaluation:
    /// `(0.0, false)`, every command `Unknown` (pedestrians and cyclists stay `Vru`, which their
    /// type gives away); commands given: `(1.0, true)`.
    pub fn with_command_visibility(&self, visible: f64, sdc_keeps_command: bool) -> Self {
        SampleConfig {
            commands: Some(self.commands.clone().unwrap_or_default()),
            command_visible_prob: visible,
            sdc_keeps_command,
            ..self.clone()
        }
    }

    /// PTR's inputs: commands and reachable lanes with their defaults.
    pub fn ptr() -> Self {
        Self {
            commands: Some(CommandConfig::default()),
            reachable: Some(ReachableLaneConfig::default()),
            ..Self::default()
        }
    }
}

/// MTR sample plus (optionally) commands and reachable lanes.
pub fn build_sample<R: Rng>(
    scenario: &Scenario,
    cfg: &SampleConfig,
    rng: &mut R,
) -> Result<MtrSample, FeatureError> {
    let mut s = build_mtr_sample(scenario, &cfg.mtr)?;
    if let Some(cc) = &cfg.commands {
        s.center_commands = s
            .center_track_indices
            .iter()
            .map(|&t| {
                let visible = (cfg.sdc_keeps_command && t as i32 == scenario.sdc_track_index)
                    || cfg.command_visible_prob >= 1.0
                    || rng.random::<f64>() < cfg.command_visible_prob;
                command_for_track(cc, scenario, t, !visible)
            })
            .collect();
    }
    if let Some(rc) = &cfg.reachable {
        let graph = LaneGraph::new(scenario);
        let cc = cfg.commands.clone().unwrap_or_default();
        let per: Vec<_> = s
            .center_track_indices
            .iter()
            .enumerate()
            .map(|(ci, &t)| {
                let cmd = if cfg.filter_lanes_by_command {
                    s.center_commands.get(ci).copied()
                } else {
                    None
                };
                reachable_lanes(scenario, &graph, t, cmd, rc, &cc)
            })
            .collect();
        let nl = per.iter().map(|r| r.len()).max().unwrap_or(0);
        let (nc, p) = (per.len(), rc.points_per_polyline);
        let mut lanes = Array::zeros(&[nc, nl, p, LANE_FEATURE_DIM]);
        let mut mask = Array::zeros(&[nc, nl, p]);
        let mut center = Array::zeros(&[nc, nl, 3]);
        for (ci, r) in per.iter().enumerate() {
            for i in 0..r.len() {
                lanes
                    .slice_mut(&[ci, i])
                    .copy_from_slice(r.polylines.slice(&[i]));
                mask.slice_mut(&[ci, i]).copy_from_slice(r.mask.slice(&[i]));
                center
                    .slice_mut(&[ci, i])
                    .copy_from_slice(r.center.slice(&[i]));
            }
        }
        s.reachable_lanes = Some(lanes);
        s.reachable_lanes_mask = Some(mask);
        s.reachable_lanes_center = Some(center);
    }
    Ok(s)
}

/// Commands of all center agents as embedding indices (Unknown where not computed).
pub fn command_indices(s: &MtrSample) -> Vec<usize> {
    (0..s.num_center())
        .map(|i| {
            s.center_commands
                .get(i)
                .copied()
                .unwrap_or(Command::Unknown)
                .index()
        })
        .collect()
}
