//! The ego's plan under each command (the paper's figure 1): one picture per command (left,
//! straight, right) of a planning view of a scene, with the SDC's reachable lanes filtered by that
//! command and the SDC's modes predicted with that command given (the neighbours' commands
//! Unknown), the best-scored mode drawn strongest.

use std::path::{Path, PathBuf};

use ptr_core::prelude::*;
use rand::rngs::StdRng;
use rand::SeedableRng;

use super::device::module_device;
use super::mtr_diagnostics::DrawError;
use super::planning_eval::planning_view;
use crate::features::batch::collate;
use crate::features::lane_graph::LaneGraph;
use crate::features::reachable_lanes::reachable_lanes;
use crate::features::sample::{build_sample, SampleConfig};
use crate::features::Command;
use crate::models::mtr::inference::final_predictions;
use crate::models::mtr::{Mtr, MtrHooks, MtrInput};
use crate::scenario::Scenario;
use crate::viz::{build_scene, SceneOptions};

/// The commands drawn, with the file-name stem of each picture.
pub const PLAN_COMMANDS: [(Command, &str); 3] = [
    (Command::LeftTurn, "left"),
    (Command::Straight, "straight"),
    (Command::RightTurn, "right"),
];

/// Writes `<stem>_<command>.png` for each of [`PLAN_COMMANDS`] from the planning view of `scene`
/// at step `t`; returns the files written. `sample` gives the features (its reachable-lane
/// settings are used; the SDC's lanes are recomputed for each command).
pub fn draw_command_plans<B: Backend, H: MtrHooks<B>>(
    model: &Mtr<B, H>,
    scene: &Scenario,
    t: usize,
    sample: &SampleConfig,
    stem: &Path,
) -> Result<Vec<PathBuf>, DrawError> {
    let view = planning_view(scene, t).map_err(|e| DrawError::NotFeaturised {
        scenario_id: scene.scenario_id.clone(),
        reason: e.to_string(),
    })?;
    let hidden = sample.with_command_visibility(0.0, false);
    let base = build_sample(&view, &hidden, &mut StdRng::seed_from_u64(0)).map_err(|e| {
        DrawError::NotFeaturised {
            scenario_id: view.scenario_id.clone(),
            reason: e.to_string(),
        }
    })?;
    let sdc = base.center_track_indices[0];
    let graph = LaneGraph::new(&view);
    let (rc, cc) = (
        sample.reachable.clone().unwrap_or_default(),
        sample.commands.clone().unwrap_or_default(),
    );
    let mut m = model.clone();
    m.set_training(false);
    let device = module_device(&m);
    let (n_modes, thresh) = (
        m.config.decoder.num_motion_modes,
        m.config.decoder.nms_dist_thresh,
    );
    let mut written = Vec::new();
    for (cmd, name) in PLAN_COMMANDS {
        let lanes = reachable_lanes(&view, &graph, sdc, Some(cmd), &rc, &cc);
        let mut s = base.clone();
        s.center_commands[0] = cmd;
        if let (Some(l), Some(mk), Some(c)) = (
            s.reachable_lanes.as_mut(),
            s.reachable_lanes_mask.as_mut(),
            s.reachable_lanes_center.as_mut(),
        ) {
            // Row 0 (the SDC) takes the filtered lanes; the filter only removes lanes, so they fit.
            l.slice_mut(&[0]).fill(0.0);
            mk.slice_mut(&[0]).fill(0.0);
            c.slice_mut(&[0]).fill(0.0);
            for i in 0..lanes.len().min(l.shape[1]) {
                l.slice_mut(&[0, i])
                    .copy_from_slice(lanes.polylines.slice(&[i]));
                mk.slice_mut(&[0, i])
                    .copy_from_slice(lanes.mask.slice(&[i]));
                c.slice_mut(&[0, i])
                    .copy_from_slice(lanes.center.slice(&[i]));
            }
        }
        let batch = collate(&[s]);
        let preds = no_grad(|| {
            let o = m.forward(&MtrInput::from_batch(&batch, &device));
            final_predictions(&o, n_modes, thresh)
        });
        let mut opts = SceneOptions {
            focus_track: Some(sdc),
            reachable: lanes.world.clone(),
            ..SceneOptions::default()
        };
        opts.predictions = super::mtr_eval::predicted_modes(&batch, &preds[..1], &view);
        let path = PathBuf::from(format!("{}_{name}.png", stem.display()));
        crate::viz::save(&build_scene(&view, &opts), &path)?;
        written.push(path);
    }
    Ok(written)
}
