//! Open-loop planning evaluation of a trained predictor (paper, "Experimental Setup"; the
//! GameFormer / DIPP protocol of `shared/reference/gameformer_dipp.md` section 2): at every test
//! step `t` of a scenario (`10, 15, ..., len - 50`) the SDC and its 10 nearest valid agents are the
//! center agents; the SDC sees its own command (derived from its logged future, as in training),
//! the neighbours' commands are Unknown; the plan is the SDC's best-scored mode over the first
//! 5 s, the neighbours' predictions their best-scored modes; `metrics::planning` scores them.
//!
//! Everything the protocol measures is in the SDC's frame at `t`, which is also MTR's agent frame
//! of the SDC (origin at its position, x along its heading), so the plan needs no transform; the
//! neighbours' predictions are taken to the world and back into that frame.

use ptr_core::prelude::*;

use super::mtr_eval::{predict_mtr, MtrEvalError};
use super::source::SkippedScene;
use crate::features::sample::SampleConfig;
use crate::metrics::planning::{
    evaluate_instance, scenario_instance, select_agents, test_steps, PlanningAccumulator,
    PlanningError, PlanningReport, PLAN_STEPS,
};
use crate::models::mtr::{to_world, Mtr, MtrHooks};
use crate::scenario::{Difficulty, RequiredPrediction, Scenario};

/// What [`evaluate_planning`] scored: the aggregate report and the (scene, step) views that could
/// not be featurised or scored, with the reason.
#[derive(Debug, Clone)]
pub struct PlanningEvaluation {
    pub report: PlanningReport,
    pub skipped: Vec<SkippedScene>,
}

/// The scenario as the planner sees it at step `t`: current step `t`, the SDC and its neighbours
/// (`select_agents` order, SDC first) as the tracks to predict, and the id `"{id}@{t}"` so that
/// views of one scene at several steps stay apart in a batch.
pub fn planning_view(scenario: &Scenario, t: usize) -> Result<Scenario, PlanningError> {
    let (sdc, _, neighbours) = select_agents(scenario, t)?;
    let mut v = scenario.clone();
    v.scenario_id = format!("{}@{t}", scenario.scenario_id);
    v.current_time_index = t as i32;
    v.tracks_to_predict = std::iter::once(sdc)
        .chain(neighbours)
        .map(|i| RequiredPrediction {
            track_index: i as i32,
            difficulty: Difficulty::Level1,
        })
        .collect();
    v.objects_of_interest.clear();
    Ok(v)
}

/// Every planning view of `scenarios` (each scene at each test step), with the views that could not
/// be built.
pub fn planning_views(
    scenarios: &[Scenario],
) -> (Vec<(usize, usize, Scenario)>, Vec<SkippedScene>) {
    let (mut views, mut skipped) = (Vec::new(), Vec::new());
    for (si, s) in scenarios.iter().enumerate() {
        let len = s.tracks.first().map_or(0, |t| t.states.len());
        for t in test_steps(len) {
            match planning_view(s, t) {
                Ok(v) => views.push((si, t, v)),
                Err(e) => skipped.push(SkippedScene {
                    scenario_id: format!("{}@{t}", s.scenario_id),
                    reason: e.to_string(),
                }),
            }
        }
    }
    (views, skipped)
}

/// The best-scored mode's first `PLAN_STEPS` points (agent frame).
fn best_mode(modes: &[(f32, Vec<[f32; 2]>)]) -> Option<&[[f32; 2]]> {
    modes
        .iter()
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, tr)| &tr[..PLAN_STEPS.min(tr.len())])
}

/// The planning metrics of `model` on `scenarios` (module docs). `sample` gives the features; its
/// command visibility is replaced by the protocol's (the SDC's own command, the others Unknown).
pub fn evaluate_planning<B: Backend, H: MtrHooks<B>>(
    model: &Mtr<B, H>,
    scenarios: &[Scenario],
    sample: &SampleConfig,
    batch_size: usize,
) -> Result<PlanningEvaluation, MtrEvalError> {
    let (views, mut skipped) = planning_views(scenarios);
    let sample = sample.with_command_visibility(0.0, true);
    let scenes: Vec<Scenario> = views.iter().map(|(_, _, v)| v.clone()).collect();
    let (batches, _, left_out) = predict_mtr(model, &scenes, &sample, batch_size)?;
    skipped.extend(left_out);
    let by_id: std::collections::HashMap<&str, &(usize, usize, Scenario)> = views
        .iter()
        .map(|v| (v.2.scenario_id.as_str(), v))
        .collect();
    let mut acc = PlanningAccumulator::default();
    for (batch, preds) in &batches {
        let sd = batch.center_objects_world.shape[1];
        let mut first = 0;
        for (id, &n) in batch.scenario_ids.iter().zip(&batch.batch_sample_count) {
            let &(si, t, ref view) = by_id[id.as_str()];
            let scene = &scenarios[si];
            let range = first..first + n;
            first += n;
            // Centers are the view's tracks to predict in order: the SDC, then its neighbours.
            let per: Vec<Option<&[[f32; 2]]>> =
                range.clone().map(|i| best_mode(&preds[i].modes)).collect();
            let Some(Some(plan)) = per.first() else {
                skipped.push(SkippedScene {
                    scenario_id: view.scenario_id.clone(),
                    reason: "no prediction for the SDC".into(),
                });
                continue;
            };
            let (_, frame, _) = select_agents(scene, t).map_err(planning_err)?;
            let plan: Vec<[f64; 2]> = plan.iter().map(|p| [p[0] as f64, p[1] as f64]).collect();
            let neighbours: Vec<Vec<[f64; 2]>> = range
                .skip(1)
                .zip(&per[1..])
                .map(|(i, m)| {
                    let st = &batch.center_objects_world.data[i * sd..(i + 1) * sd];
                    m.unwrap_or(&[])
                        .iter()
                        .map(|&q| {
                            let w = to_world(q, st[0], st[1], st[6]);
                            frame.point(w[0] as f64, w[1] as f64)
                        })
                        .collect()
                })
                .collect();
            match scenario_instance(scene, t, plan, Some(neighbours))
                .and_then(|inst| evaluate_instance(&inst))
            {
                Ok(m) => acc.add(&m),
                Err(e) => skipped.push(SkippedScene {
                    scenario_id: view.scenario_id.clone(),
                    reason: e.to_string(),
                }),
            }
        }
    }
    Ok(PlanningEvaluation {
        report: acc.report(),
        skipped,
    })
}

/// Constant velocity under the same protocol: the SDC and each neighbour keep their current
/// velocity (ego frame) for 5 s.
pub fn constant_velocity_planning(scenarios: &[Scenario]) -> PlanningEvaluation {
    let (views, mut skipped) = planning_views(scenarios);
    let mut acc = PlanningAccumulator::default();
    for (si, t, view) in &views {
        let scene = &scenarios[*si];
        let Ok((_, frame, _)) = select_agents(scene, *t) else {
            continue;
        };
        let dt = scene
            .timestamps_seconds
            .windows(2)
            .nth(*t)
            .map_or(0.1, |w| w[1] - w[0]);
        let extrapolate = |track: usize| -> Vec<[f64; 2]> {
            let s = &scene.tracks[track].states[*t];
            let p = frame.point(s.center_x, s.center_y);
            let v = frame.point(
                frame.origin[0] + s.velocity_x as f64,
                frame.origin[1] + s.velocity_y as f64,
            );
            (1..=PLAN_STEPS)
                .map(|k| {
                    let tk = k as f64 * dt;
                    [p[0] + v[0] * tk, p[1] + v[1] * tk]
                })
                .collect()
        };
        let ids: Vec<usize> = view
            .tracks_to_predict
            .iter()
            .map(|r| r.track_index as usize)
            .collect();
        let plan = extrapolate(ids[0]);
        let neighbours = ids[1..].iter().map(|&i| extrapolate(i)).collect();
        match scenario_instance(scene, *t, plan, Some(neighbours))
            .and_then(|inst| evaluate_instance(&inst))
        {
            Ok(m) => acc.add(&m),
            Err(e) => skipped.push(SkippedScene {
                scenario_id: view.scenario_id.clone(),
                reason: e.to_string(),
            }),
        }
    }
    PlanningEvaluation {
        report: acc.report(),
        skipped,
    }
}

fn planning_err(e: PlanningError) -> MtrEvalError {
    e.into()
}

/// The headline planning numbers under the keys of `train_ptr`'s JSON: `collision_rate`,
/// `miss_rate` (percent), `pe_1s`, `pe_3s`, `pe_5s`, `ade`, `fde` (metres; `ade`/`fde` are the
/// neighbours' prediction errors, absent when no neighbour was predicted).
pub fn planning_headline(r: &PlanningReport) -> std::collections::BTreeMap<String, f64> {
    let mut m = std::collections::BTreeMap::new();
    m.insert("collision_rate".into(), r.collision_rate_percent);
    m.insert("miss_rate".into(), r.miss_rate_percent);
    m.insert("pe_1s".into(), r.planning_error_1s);
    m.insert("pe_3s".into(), r.planning_error_3s);
    m.insert("pe_5s".into(), r.planning_error_5s);
    if let Some(a) = r.prediction_ade {
        m.insert("ade".into(), a);
    }
    if let Some(f) = r.prediction_fde {
        m.insert("fde".into(), f);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::planning::NUM_NEIGHBOURS;
    use crate::scenario::synth::{generate, SynthConfig};

    #[test]
    fn views_put_the_sdc_first_at_each_test_step() {
        let s = generate(&SynthConfig::light(), 5);
        let len = s.tracks[0].states.len();
        let (views, skipped) = planning_views(std::slice::from_ref(&s));
        assert_eq!(views.len() + skipped.len(), test_steps(len).len());
        assert!(!views.is_empty());
        for (_, t, v) in &views {
            assert_eq!(v.current_time_index as usize, *t);
            assert_eq!(v.scenario_id, format!("{}@{t}", s.scenario_id));
            assert_eq!(v.tracks_to_predict[0].track_index, s.sdc_track_index);
            assert!(v.tracks_to_predict.len() <= 1 + NUM_NEIGHBOURS);
            for r in &v.tracks_to_predict {
                assert!(s.tracks[r.track_index as usize].states[*t].valid);
            }
        }
    }

    /// Constant velocity: its plan is the SDC's own extrapolation, so at 1 s the planning error is
    /// what the logged ego path deviates from a straight line in 1 s (small for a car), and the
    /// number of instances is the number of views.
    #[test]
    fn constant_velocity_planning_scores_every_view() {
        let scenes: Vec<_> = (0..3).map(|i| generate(&SynthConfig::light(), i)).collect();
        let (views, _) = planning_views(&scenes);
        let ev = constant_velocity_planning(&scenes);
        assert_eq!(ev.report.instances as usize + ev.skipped.len(), views.len());
        assert!(ev.report.instances > 0);
        let pe1 = ev.report.planning_error_1s;
        assert!(pe1.is_finite() && pe1 < 2.0, "{:?}", ev.report);
        assert!(ev.report.planning_error_5s >= pe1, "{:?}", ev.report);
        let h = planning_headline(&ev.report);
        assert_eq!(h["pe_1s"], pe1);
    }
}
