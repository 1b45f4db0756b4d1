//! GameFormer's open-loop planning evaluation under the protocol and metrics of MTR / PTR
//! (`train::planning_eval`), and the picture of every decoding level of a planned scene.

use ptr_core::prelude::*;
use rand::rngs::StdRng;
use rand::SeedableRng;

use super::batch::{collate_planning, sample_commands, LaneFeatures};
use crate::features::planning_sample::build_planning_sample;
use crate::metrics::planning::{
    evaluate_instance, scenario_instance, select_agents, PlanningAccumulator, PLAN_STEPS,
};
use crate::models::gameformer::GameFormer;
use crate::scenario::Scenario;
use crate::train::device::module_device;
use crate::train::planning_eval::{planning_views, PlanningEvaluation};
use crate::train::source::SkippedScene;

/// The best-scored mode's first `PLAN_STEPS` means of agent `i` of sample `b` at the last level
/// (`traj [B, N, M, T, 4]`, `scores [B, N, M]` as host vectors).
fn best_mean(
    traj: &[f64],
    scores: &[f64],
    [n, m, t]: [usize; 3],
    b: usize,
    i: usize,
) -> Vec<[f64; 2]> {
    let row = &scores[(b * n + i) * m..(b * n + i + 1) * m];
    let (k, _) = crate::models::gameformer::loss::best_and_gap(row, false);
    let base = ((b * n + i) * m + k) * t * 4;
    (0..t.min(PLAN_STEPS))
        .map(|s| [traj[base + s * 4], traj[base + s * 4 + 1]])
        .collect()
}

/// The open-loop planning metrics of `model` on `scenarios` under the protocol of
/// `train::planning_eval` (the SDC with its command, the neighbours' commands hidden; the plan is
/// the ego's best-scored mode at the last level, each neighbour's prediction its best-scored mode).
pub fn evaluate_gameformer_planning<B: Backend>(
    model: &GameFormer<B>,
    scenarios: &[Scenario],
    batch_size: usize,
) -> PlanningEvaluation {
    let mut m = model.clone();
    m.set_training(false);
    let device = module_device(&m);
    let cfg = model.config.planning_features();
    let lane_cfg = LaneFeatures::for_model(&m.config);
    let (views, mut skipped) = planning_views(scenarios);
    let mut acc = PlanningAccumulator::default();
    let mut rng = StdRng::seed_from_u64(0);
    for chunk in views.chunks(batch_size.max(1)) {
        let (mut samples, mut commands, mut kept) = (Vec::new(), Vec::new(), Vec::new());
        let mut lanes = Vec::new();
        for (si, t, view) in chunk {
            match build_planning_sample(&scenarios[*si], *t, &cfg) {
                Ok(s) => {
                    commands.extend(sample_commands(&s, &cfg, 0.0, &mut rng));
                    if let Some(l) = &lane_cfg {
                        lanes.push(l.ego_lanes(&scenarios[*si], &s, &cfg));
                    }
                    samples.push(s);
                    kept.push((*si, *t, view.scenario_id.clone()));
                }
                Err(e) => skipped.push(SkippedScene {
                    scenario_id: view.scenario_id.clone(),
                    reason: e.to_string(),
                }),
            }
        }
        if samples.is_empty() {
            continue;
        }
        let batch = collate_planning(&samples, commands, lane_cfg.as_ref().map(|_| &lanes[..]));
        let out = no_grad(|| m.forward_agents(&batch.input::<B>(&device), Some(&batch.agents())));
        let last = out.levels.last().expect("level 0 exists");
        let [_, n, modes, t, _] = last.interactions.dims();
        let traj = last.interactions.to_vec_f64();
        let scores = last.scores.to_vec_f64();
        for (b, ((si, step, id), s)) in kept.iter().zip(&samples).enumerate() {
            let scene = &scenarios[*si];
            let result = select_agents(scene, *step).and_then(|(_, frame, neighbours)| {
                let [ox, oy, oh] = s.origin;
                let (c, sn) = (oh.cos(), oh.sin());
                let to_frame =
                    |p: [f64; 2]| frame.point(ox + c * p[0] - sn * p[1], oy + sn * p[0] + c * p[1]);
                let plan = best_mean(&traj, &scores, [n, modes, t], b, 0)
                    .into_iter()
                    .map(to_frame)
                    .collect();
                let preds = neighbours
                    .iter()
                    .map(|tr| {
                        s.track_indices
                            .iter()
                            .position(|r| *r == Some(*tr))
                            .filter(|&i| i > 0 && i < n)
                            .map_or_else(Vec::new, |i| {
                                best_mean(&traj, &scores, [n, modes, t], b, i)
                                    .into_iter()
                                    .map(to_frame)
                                    .collect()
                            })
                    })
                    .collect();
                scenario_instance(scene, *step, plan, Some(preds))
                    .and_then(|inst| evaluate_instance(&inst))
            });
            match result {
                Ok(x) => acc.add(&x),
                Err(e) => skipped.push(SkippedScene {
                    scenario_id: id.clone(),
                    reason: e.to_string(),
                }),
            }
        }
    }
    PlanningEvaluation {
        report: acc.report(),
        skipped,
    }
}

/// Writes `<stem>_level{k}.png` for every decoding level of the planning view of `scene` at step
/// `t`: the ego's modes (its plan the best-scored) and every decoded neighbour's modes at that
/// level, world frame; the ego sees its command, the neighbours none. Returns the files written.
pub fn draw_gameformer_levels<B: Backend>(
    model: &GameFormer<B>,
    scene: &Scenario,
    t: usize,
    stem: &std::path::Path,
) -> Result<Vec<std::path::PathBuf>, crate::train::mtr_diagnostics::DrawError> {
    use crate::viz::{build_scene, PredictedModes, SceneOptions};
    let not = |reason: String| crate::train::mtr_diagnostics::DrawError::NotFeaturised {
        scenario_id: scene.scenario_id.clone(),
        reason,
    };
    let view =
        crate::train::planning_eval::planning_view(scene, t).map_err(|e| not(e.to_string()))?;
    let cfg = model.config.planning_features();
    let s = build_planning_sample(&view, t, &cfg).map_err(|e| not(e.to_string()))?;
    let commands = sample_commands(&s, &cfg, 0.0, &mut StdRng::seed_from_u64(0));
    let lanes = LaneFeatures::for_model(&model.config).map(|l| vec![l.ego_lanes(scene, &s, &cfg)]);
    let batch = collate_planning(std::slice::from_ref(&s), commands, lanes.as_deref());
    let mut m = model.clone();
    m.set_training(false);
    let device = module_device(&m);
    let out = no_grad(|| m.forward_agents(&batch.input::<B>(&device), Some(&batch.agents())));
    let [ox, oy, oh] = s.origin;
    let (c, sn) = (oh.cos(), oh.sin());
    let mut written = Vec::new();
    for (k, level) in out.levels.iter().enumerate() {
        let [_, n, modes, steps, _] = level.interactions.dims();
        let traj = level.interactions.to_vec_f64();
        let scores = level.scores.to_vec_f32();
        let predictions = (0..n)
            .filter_map(|i| {
                let track = s.track_indices.get(i).copied().flatten()?;
                let trajectories = (0..modes)
                    .map(|j| {
                        let base = (i * modes + j) * steps * 4;
                        (0..steps)
                            .map(|q| {
                                let (x, y) = (traj[base + q * 4], traj[base + q * 4 + 1]);
                                (ox + c * x - sn * y, oy + sn * x + c * y)
                            })
                            .collect()
                    })
                    .collect();
                Some(PredictedModes {
                    track_index: track,
                    trajectories,
                    scores: scores[i * modes..(i + 1) * modes].to_vec(),
                })
            })
            .collect();
        let opts = SceneOptions {
            focus_track: s.track_indices[0],
            predictions,
            ..SceneOptions::default()
        };
        let path = std::path::PathBuf::from(format!("{}_level{k}.png", stem.display()));
        crate::viz::save(&build_scene(&view, &opts), &path)?;
        written.push(path);
    }
    Ok(written)
}
