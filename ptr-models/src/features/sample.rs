//! The full training sample of a scenario: MTR's features plus PTR's commands and reachable lanes,
//! with the teacher-student command masking (paper, "Training"): each center agent's true command is
//! visible with probability `command_visible_prob` and `Unknown` otherwise; the SDC keeps its command
//! when `sdc_keeps_command` (planning). The random draw comes from the caller's RNG, so a seeded loader
//! is deterministic.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::planning::ComponentsConfig;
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

    /// The features a model with `components` reads: with the reachable-lanes component,
    /// reachable lanes on (this config's lane settings, else the defaults) and filtered by each
    /// agent's visible command as the component says. Commands are left as they are: the filter
    /// uses the command *after* the visibility draw, so with commands off or hidden (prediction
    /// evaluation) every reachable lane is kept, and no ground-truth route leaks through the
    /// lanes. Without the component: unchanged.
    pub fn for_components(&self, components: &ComponentsConfig) -> Self {
        match components.reachable_lanes() {
            None => self.clone(),
            Some(c) => SampleConfig {
                reachable: Some(self.reachable.clone().unwrap_or_default()),
                filter_lanes_by_command: c.filter_by_command,
                ..self.clone()
            },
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

#[cfg(test)]
mod tests {
    use rand::rngs::StdRng;
    use rand::SeedableRng;

    use super::*;
    use crate::features::toy::t_junction;
    use crate::planning::{ComponentConfig, ReachableLanesConfig};
    use crate::scenario::MapFeatureKind;

    /// The T junction with the SDC (track 0, center agent 0) ending its future heading west: a
    /// left turn by its own future. The lanes are raised by 3 m (the agents stay at z 0.5).
    fn left_turning_sdc() -> Scenario {
        let mut s = t_junction();
        let cur = s.current_time_index as usize;
        for st in &mut s.tracks[0].states[cur + 1..] {
            st.heading = std::f32::consts::PI;
        }
        for f in &mut s.map_features {
            if let Some(MapFeatureKind::Lane(l)) = &mut f.kind {
                l.polyline.iter_mut().for_each(|p| p.z += 3.0);
            }
        }
        s
    }

    fn lanes_component(filter_by_command: bool) -> ComponentsConfig {
        ComponentsConfig(vec![ComponentConfig::ReachableLanes(
            ReachableLanesConfig {
                filter_by_command,
                ..ReachableLanesConfig::default()
            },
        )])
    }

    /// Center agent 0's reachable-lane polylines in the sample (valid rows only) and its command.
    fn sdc_lanes(s: &Scenario, cfg: &SampleConfig) -> (Vec<Vec<f32>>, Command) {
        let mut rng = StdRng::seed_from_u64(0);
        let x = build_sample(s, cfg, &mut rng).unwrap();
        let (l, m) = (
            x.reachable_lanes.as_ref().expect("lanes on"),
            x.reachable_lanes_mask.as_ref().unwrap(),
        );
        let rows = (0..l.shape[1])
            .filter(|&i| m.slice(&[0, i]).iter().any(|&v| v > 0.0))
            .map(|i| l.slice(&[0, i]).to_vec())
            .collect();
        (rows, x.center_commands[0])
    }

    /// The lanes `reachable_lanes` gives agent 0 under `command` (the filter's own output).
    fn direct(s: &Scenario, command: Option<Command>) -> Vec<Vec<f32>> {
        let g = LaneGraph::new(s);
        let r = reachable_lanes(
            s,
            &g,
            0,
            command,
            &ReachableLaneConfig::default(),
            &CommandConfig::default(),
        );
        (0..r.len())
            .map(|i| r.polylines.slice(&[i]).to_vec())
            .collect()
    }

    #[test]
    fn for_components_filters_lanes_by_the_visible_command() {
        let s = left_turning_sdc();
        let base = SampleConfig {
            commands: Some(CommandConfig::default()),
            ..SampleConfig::default()
        };
        assert_eq!(base.for_components(&ComponentsConfig::default()), base);
        let cfg = base.for_components(&lanes_component(true));
        assert!(cfg.reachable.is_some() && cfg.filter_lanes_by_command);
        let (all, left) = (direct(&s, None), direct(&s, Some(Command::LeftTurn)));
        assert!(
            !left.is_empty() && left.len() < all.len(),
            "the left turn keeps {} of {} lanes",
            left.len(),
            all.len()
        );
        // Visible: only the left-turn route's lanes.
        let (got, cmd) = sdc_lanes(&s, &cfg);
        assert_eq!(cmd, Command::LeftTurn);
        let n = |v: &[Vec<f32>]| v.len();
        assert!(
            got == left,
            "visible LeftTurn: {} lanes, want the {} left-turn lanes",
            n(&got),
            n(&left)
        );
        // Hidden by the teacher-student draw (the SDC too): the filter sees Unknown, keeps all.
        let hidden = cfg.with_command_visibility(0.0, false);
        let (got, cmd) = sdc_lanes(&s, &hidden);
        assert_eq!(cmd, Command::Unknown);
        assert!(
            got == all,
            "hidden command: {} lanes, want all {}",
            n(&got),
            n(&all)
        );
        // The component without the filter: all lanes even with the command visible.
        let (got, cmd) = sdc_lanes(&s, &base.for_components(&lanes_component(false)));
        assert_eq!(cmd, Command::LeftTurn);
        assert!(
            got == all,
            "no filter: {} lanes, want all {}",
            n(&got),
            n(&all)
        );
    }

    /// Lane tokens sit at the lanes' elevation relative to the agent, like the map polyline
    /// centers over the same points (the encoder's k-NN is 3-D).
    #[test]
    fn lane_token_z_is_the_relative_elevation_like_map_centers() {
        let s = left_turning_sdc();
        let cfg = SampleConfig::default().for_components(&lanes_component(true));
        let x = build_sample(&s, &cfg, &mut StdRng::seed_from_u64(0)).unwrap();
        let (c, m) = (
            x.reachable_lanes_center.as_ref().unwrap(),
            x.reachable_lanes_mask.as_ref().unwrap(),
        );
        let mut n = 0;
        for i in 0..c.shape[1] {
            if m.slice(&[0, i]).iter().any(|&v| v > 0.0) {
                n += 1;
                assert!((c.get(&[0, i, 2]) - 2.5).abs() < 1e-5, "lane {i} z");
            }
        }
        assert!(n > 0);
        // Some map polyline (a lane piece) has the same center z.
        let mc = &x.map_polylines_center;
        assert!((0..mc.shape[1]).any(|i| (mc.get(&[0, i, 2]) - 2.5).abs() < 1e-5));
    }
}
