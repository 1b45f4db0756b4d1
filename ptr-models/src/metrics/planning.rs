//! Open-loop planning metrics of the GameFormer / DIPP WOMD protocol
//! (`shared/reference/gameformer_dipp.md` section 2.1): collision rate (a circle test of the plan
//! against the 10 neighbours' logged futures), miss rate (a 4.5 m corridor around the logged ego
//! path), planning error at 1/3/5 s (steps 9, 29, 49, i.e. the log line, not the CSV's buggy mean),
//! and the neighbours' prediction ADE/FDE; rates in percent, distances in metres, means over
//! instances.
//!
//! A known artifact of the protocol, kept as coded: for a (nearly) stopped plan, `dx` is clamped to
//! 1e-3 m while `dy` keeps its jitter, so the plan heading can swing up to +-pi/2 and the ego's
//! circles reach into the next lane (3.5 m away). Replaying the logged SDC future as the plan on 20
//! synthetic scenes gave 24 "collisions" in 140 instances, 17 of them with the other car's centre
//! more than 3 m away, i.e. mostly this artifact.
//!
//! Everything is in the ego frame at the current step (the protocol's plan heading,
//! `atan2(dy, max(dx, 1e-3))`, depends on it). Validity is explicit here; the reference encodes it as
//! `x != 0`, so callers building from its tensors pass `valid = x != 0`.

use serde::{Deserialize, Serialize};

use crate::scenario::Scenario;

/// Future steps of a plan (5 s at 10 Hz).
pub const PLAN_STEPS: usize = 50;
/// Neighbours of the protocol.
pub const NUM_NEIGHBOURS: usize = 10;
/// The miss corridor in metres.
pub const MISS_DISTANCE: f64 = 4.5;
/// Planning-error steps: 1 s, 3 s and 5 s.
pub const ERROR_STEPS: [usize; 3] = [9, 29, 49];

/// An agent's logged state at one future step, in the ego frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub valid: bool,
}

/// One neighbour: its box size at the current step, its logged future and (optionally) the
/// model's prediction for it (its own best-scored mode).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Neighbour {
    pub length: f64,
    pub width: f64,
    pub future: Vec<Pose>,
    pub prediction: Option<Vec<[f64; 2]>>,
}

/// One test instance (a scenario at one current step).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlanningInstance {
    /// Names the instance in errors, e.g. `scenario_id@t`.
    pub id: String,
    /// The ego's current position (the origin in the ego frame).
    pub current: [f64; 2],
    pub ego_length: f64,
    pub ego_width: f64,
    /// The plan, one point per future step.
    pub plan: Vec<[f64; 2]>,
    /// The ego's logged future, one point per future step.
    pub ego_future: Vec<[f64; 2]>,
    pub neighbours: Vec<Neighbour>,
}

/// A planning instance whose arrays do not have the protocol's lengths.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanningError {
    #[error("planning instance {instance}: field {field} has {got} points, expected {expected}")]
    Length {
        instance: String,
        field: String,
        got: usize,
        expected: usize,
    },
    #[error("planning instance {instance}: field {field} has a non-finite value")]
    NonFinite { instance: String, field: String },
    #[error("scenario {scenario_id}: cannot build a planning instance at step {t}: {why}")]
    Scenario {
        scenario_id: String,
        t: usize,
        why: String,
    },
}

/// Plan headings: `atan2(dy, max(dx, 1e-3))` of the differences of `[current, p_1, ..., p_n]`.
pub fn plan_headings(current: [f64; 2], plan: &[[f64; 2]]) -> Vec<f64> {
    let mut prev = current;
    plan.iter()
        .map(|p| {
            let (dx, dy) = (p[0] - prev[0], p[1] - prev[1]);
            prev = *p;
            dy.atan2(dx.max(1e-3))
        })
        .collect()
}

/// The circle centres that stand for a box: 2 below 4 m length, 3 below 8 m, else 5, spaced along
/// the heading by `d = (L - W) / 2` (and `d / 2` for the extra two).
pub fn circle_centres(center: [f64; 2], heading: f64, length: f64, width: f64) -> Vec<[f64; 2]> {
    let d = (length - width) / 2.0;
    let (s, c) = heading.sin_cos();
    let at = |k: f64| [center[0] + k * d * c, center[1] + k * d * s];
    if length < 4.0 {
        vec![at(1.0), at(-1.0)]
    } else if length < 8.0 {
        vec![at(0.0), at(1.0), at(-1.0)]
    } else {
        vec![at(0.0), at(1.0), at(-1.0), at(0.5), at(-0.5)]
    }
}

/// Whether two boxes collide under the circle test: any pair of centres closer than
/// `(W_a + W_b) / sqrt(3.8)`.
pub fn boxes_collide(a: ([f64; 2], f64, f64, f64), b: ([f64; 2], f64, f64, f64)) -> bool {
    let threshold = (a.3 + b.3) / 3.8f64.sqrt();
    let ca = circle_centres(a.0, a.1, a.2, a.3);
    let cb = circle_centres(b.0, b.1, b.2, b.3);
    ca.iter().any(|p| {
        cb.iter()
            .any(|q| (p[0] - q[0]).hypot(p[1] - q[1]) < threshold)
    })
}

/// The first (step, neighbour index) at which the plan collides with a neighbour's logged box.
pub fn first_collision(inst: &PlanningInstance) -> Option<(usize, usize)> {
    let headings = plan_headings(inst.current, &inst.plan);
    for (t, (p, &h)) in inst.plan.iter().zip(&headings).enumerate() {
        let ego = (*p, h, inst.ego_length, inst.ego_width);
        for (i, n) in inst.neighbours.iter().enumerate() {
            let Some(s) = n.future.get(t).filter(|s| s.valid) else {
                continue;
            };
            if boxes_collide(ego, ([s.x, s.y], s.heading, n.length, n.width)) {
                return Some((t, i));
            }
        }
    }
    None
}

/// The miss test: some plan point lies farther than 4.5 m from every logged ego future point
/// (no time alignment).
pub fn ego_miss(plan: &[[f64; 2]], ego_future: &[[f64; 2]]) -> bool {
    plan.iter().any(|p| {
        let d = ego_future
            .iter()
            .map(|g| (p[0] - g[0]).hypot(p[1] - g[1]))
            .fold(f64::INFINITY, f64::min);
        d > MISS_DISTANCE
    })
}

/// L2 planning error at 1, 3 and 5 s.
pub fn planning_errors(plan: &[[f64; 2]], ego_future: &[[f64; 2]]) -> [f64; 3] {
    ERROR_STEPS.map(|t| (plan[t][0] - ego_future[t][0]).hypot(plan[t][1] - ego_future[t][1]))
}

/// Neighbour prediction (ADE, FDE) of one instance: over neighbours valid at the first future step
/// that have a prediction; per neighbour, invalid steps count as zero error but stay in the ADE's
/// denominator and FDE is the last step's (masked) error. `None` if no neighbour counts.
pub fn prediction_errors(neighbours: &[Neighbour]) -> Option<(f64, f64)> {
    let (mut ade, mut fde, mut n) = (0.0, 0.0, 0usize);
    for nb in neighbours {
        let Some(pred) = &nb.prediction else { continue };
        if !nb.future.first().is_some_and(|s| s.valid) {
            continue;
        }
        let errs: Vec<f64> = pred
            .iter()
            .zip(&nb.future)
            .map(|(p, s)| {
                if s.valid {
                    (p[0] - s.x).hypot(p[1] - s.y)
                } else {
                    0.0
                }
            })
            .collect();
        ade += errs.iter().sum::<f64>() / errs.len() as f64;
        fde += errs.last().copied().unwrap_or(0.0);
        n += 1;
    }
    (n > 0).then(|| (ade / n as f64, fde / n as f64))
}

/// The metrics of one instance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InstanceMetrics {
    pub collision: bool,
    pub miss: bool,
    /// L2 error at 1, 3, 5 s.
    pub planning_errors: [f64; 3],
    pub prediction: Option<(f64, f64)>,
}

fn check_len(inst: &PlanningInstance, field: String, got: usize) -> Result<(), PlanningError> {
    if got != PLAN_STEPS {
        return Err(PlanningError::Length {
            instance: inst.id.clone(),
            field,
            got,
            expected: PLAN_STEPS,
        });
    }
    Ok(())
}

fn check_finite<'a>(
    inst: &PlanningInstance,
    field: String,
    mut values: impl Iterator<Item = &'a f64>,
) -> Result<(), PlanningError> {
    if values.any(|v| !v.is_finite()) {
        return Err(PlanningError::NonFinite {
            instance: inst.id.clone(),
            field,
        });
    }
    Ok(())
}

/// Checks the lengths (50 steps everywhere) and finiteness, then computes the metrics.
pub fn evaluate_instance(inst: &PlanningInstance) -> Result<InstanceMetrics, PlanningError> {
    check_len(inst, "plan".into(), inst.plan.len())?;
    check_finite(inst, "plan".into(), inst.plan.iter().flatten())?;
    check_len(inst, "ego_future".into(), inst.ego_future.len())?;
    for (i, n) in inst.neighbours.iter().enumerate() {
        check_len(inst, format!("neighbours[{i}].future"), n.future.len())?;
        if let Some(p) = &n.prediction {
            let field = format!("neighbours[{i}].prediction");
            check_len(inst, field.clone(), p.len())?;
            check_finite(inst, field, p.iter().flatten())?;
        }
    }
    Ok(InstanceMetrics {
        collision: first_collision(inst).is_some(),
        miss: ego_miss(&inst.plan, &inst.ego_future),
        planning_errors: planning_errors(&inst.plan, &inst.ego_future),
        prediction: prediction_errors(&inst.neighbours),
    })
}

/// Sums over instances.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlanningAccumulator {
    pub instances: u64,
    pub collisions: u64,
    pub misses: u64,
    pub error_sums: [f64; 3],
    pub prediction_instances: u64,
    pub ade_sum: f64,
    pub fde_sum: f64,
}

impl PlanningAccumulator {
    pub fn add(&mut self, m: &InstanceMetrics) {
        self.instances += 1;
        self.collisions += m.collision as u64;
        self.misses += m.miss as u64;
        for (s, e) in self.error_sums.iter_mut().zip(m.planning_errors) {
            *s += e;
        }
        if let Some((ade, fde)) = m.prediction {
            self.prediction_instances += 1;
            self.ade_sum += ade;
            self.fde_sum += fde;
        }
    }

    pub fn report(&self) -> PlanningReport {
        let n = self.instances as f64;
        let mean = |s: f64| if self.instances == 0 { f64::NAN } else { s / n };
        let p = self.prediction_instances as f64;
        let pmean = |s: f64| (self.prediction_instances > 0).then(|| s / p);
        PlanningReport {
            instances: self.instances,
            collision_rate_percent: mean(100.0 * self.collisions as f64),
            miss_rate_percent: mean(100.0 * self.misses as f64),
            planning_error_1s: mean(self.error_sums[0]),
            planning_error_3s: mean(self.error_sums[1]),
            planning_error_5s: mean(self.error_sums[2]),
            prediction_instances: self.prediction_instances,
            prediction_ade: pmean(self.ade_sum),
            prediction_fde: pmean(self.fde_sum),
        }
    }
}

/// The aggregated planning metrics (percent and metres). Prediction ADE/FDE are the means over the
/// instances that had a valid, predicted neighbour (`None` if there were none).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlanningReport {
    pub instances: u64,
    pub collision_rate_percent: f64,
    pub miss_rate_percent: f64,
    pub planning_error_1s: f64,
    pub planning_error_3s: f64,
    pub planning_error_5s: f64,
    pub prediction_instances: u64,
    pub prediction_ade: Option<f64>,
    pub prediction_fde: Option<f64>,
}

/// The ego-frame transform at the SDC's pose at step `t`: maps global points and headings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoFrame {
    pub origin: [f64; 2],
    pub heading: f64,
}

impl EgoFrame {
    pub fn point(&self, x: f64, y: f64) -> [f64; 2] {
        let (s, c) = self.heading.sin_cos();
        let (dx, dy) = (x - self.origin[0], y - self.origin[1]);
        [dx * c + dy * s, -dx * s + dy * c]
    }
    pub fn heading(&self, h: f64) -> f64 {
        super::geometry::normalize_angle(h - self.heading)
    }
    /// Back to global coordinates.
    pub fn to_global(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.heading.sin_cos();
        [
            self.origin[0] + p[0] * c - p[1] * s,
            self.origin[1] + p[0] * s + p[1] * c,
        ]
    }
}

/// The protocol's selection at step `t`: the SDC's track index and frame, and the track indices of
/// the (at most) 10 other tracks valid at `t` nearest to it, nearest first.
pub fn select_agents(
    scenario: &Scenario,
    t: usize,
) -> Result<(usize, EgoFrame, Vec<usize>), PlanningError> {
    let err = |why: String| PlanningError::Scenario {
        scenario_id: scenario.scenario_id.clone(),
        t,
        why,
    };
    let sdc = usize::try_from(scenario.sdc_track_index)
        .ok()
        .filter(|&i| i < scenario.tracks.len())
        .ok_or_else(|| {
            err(format!(
                "sdc_track_index {} out of range",
                scenario.sdc_track_index
            ))
        })?;
    let ego = scenario.tracks[sdc]
        .states
        .get(t)
        .filter(|s| s.valid)
        .ok_or_else(|| err("the SDC is not valid at this step".into()))?;
    let frame = EgoFrame {
        origin: [ego.center_x, ego.center_y],
        heading: ego.heading as f64,
    };
    let mut others: Vec<(f64, usize)> = scenario
        .tracks
        .iter()
        .enumerate()
        .filter(|(i, tr)| *i != sdc && tr.states.get(t).is_some_and(|s| s.valid))
        .map(|(i, tr)| {
            let s = &tr.states[t];
            (
                (s.center_x - ego.center_x).hypot(s.center_y - ego.center_y),
                i,
            )
        })
        .collect();
    others.sort_by(|a, b| a.0.total_cmp(&b.0));
    let neighbours = others
        .iter()
        .take(NUM_NEIGHBOURS)
        .map(|&(_, i)| i)
        .collect();
    Ok((sdc, frame, neighbours))
}

/// A planning instance from a scenario at step `t`: `plan` is in the ego frame; `predictions`, if
/// given, holds one 50-point ego-frame trajectory per selected neighbour (in `select_agents` order).
pub fn scenario_instance(
    scenario: &Scenario,
    t: usize,
    plan: Vec<[f64; 2]>,
    predictions: Option<Vec<Vec<[f64; 2]>>>,
) -> Result<PlanningInstance, PlanningError> {
    let (sdc, frame, neighbour_ids) = select_agents(scenario, t)?;
    let err = |why: String| PlanningError::Scenario {
        scenario_id: scenario.scenario_id.clone(),
        t,
        why,
    };
    let ego = &scenario.tracks[sdc];
    if ego.states.len() < t + 1 + PLAN_STEPS {
        return Err(err(format!(
            "the SDC has {} states, need {}",
            ego.states.len(),
            t + 1 + PLAN_STEPS
        )));
    }
    let ego_future = ego.states[t + 1..=t + PLAN_STEPS]
        .iter()
        .map(|s| {
            if s.valid {
                frame.point(s.center_x, s.center_y)
            } else {
                [0.0, 0.0]
            }
        })
        .collect();
    if let Some(p) = &predictions {
        if p.len() != neighbour_ids.len() {
            return Err(err(format!(
                "{} predictions for {} neighbours",
                p.len(),
                neighbour_ids.len()
            )));
        }
    }
    let mut predictions = predictions.map(|p| p.into_iter());
    let neighbours = neighbour_ids
        .iter()
        .map(|&i| {
            let tr = &scenario.tracks[i];
            let now = &tr.states[t];
            let future = (t + 1..=t + PLAN_STEPS)
                .map(|k| match tr.states.get(k).filter(|s| s.valid) {
                    Some(s) => {
                        let [x, y] = frame.point(s.center_x, s.center_y);
                        Pose {
                            x,
                            y,
                            heading: frame.heading(s.heading as f64),
                            valid: true,
                        }
                    }
                    None => Pose::default(),
                })
                .collect();
            Neighbour {
                length: now.length as f64,
                width: now.width as f64,
                future,
                prediction: predictions.as_mut().and_then(|p| p.next()),
            }
        })
        .collect();
    let now = &ego.states[t];
    Ok(PlanningInstance {
        id: format!("{}@{}", scenario.scenario_id, t),
        current: [0.0, 0.0],
        ego_length: now.length as f64,
        ego_width: now.width as f64,
        plan,
        ego_future,
        neighbours,
    })
}

/// The protocol's test steps of a scenario: `range(10, len - 50, 5)`.
pub fn test_steps(num_timestamps: usize) -> Vec<usize> {
    (10..num_timestamps.saturating_sub(PLAN_STEPS))
        .step_by(5)
        .collect()
}
