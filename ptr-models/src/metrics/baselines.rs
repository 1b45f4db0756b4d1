//! Physics baselines that every learned model must beat: constant velocity (CV) and constant turn
//! rate (CTR). Each produces 6 modes per object from perturbations of the current speed and yaw
//! rate (`CV_MODES`, `CTR_MODES`), at 10 Hz over the 8 s future, and so submissions in the official format (through the same
//! 10 Hz -> 2 Hz conversion a model's output takes) and ego plans for the planning metrics.

use super::geometry::normalize_angle;
use super::submission::{
    single_object_prediction_10hz, ChallengeScenarioPredictions, MotionChallengeSubmission,
    PredictionPayload, PredictionSet, SubmissionError, SubmissionType, FUTURE_STEPS_10HZ,
};
use crate::scenario::{Scenario, Track};

/// Seconds per track step.
const DT: f64 = 0.1;
/// Below this speed (m/s) the velocity direction is noise: use the box heading instead.
const MIN_SPEED_FOR_DIRECTION: f64 = 0.5;
/// Below this speed (m/s) a CTR agent does not turn.
const MIN_SPEED_FOR_TURNING: f64 = 1.0;
/// How far back (steps) CTR looks to estimate the yaw rate.
const YAW_RATE_WINDOW: usize = 10;
/// Bound on the estimated yaw rate (rad/s); heading noise of parked boxes can exceed it.
const MAX_YAW_RATE: f64 = 0.8;

/// Which baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Baseline {
    ConstantVelocity,
    ConstantTurnRate,
}

impl Baseline {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "cv" => Some(Self::ConstantVelocity),
            "ctr" => Some(Self::ConstantTurnRate),
            _ => None,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::ConstantVelocity => "cv",
            Self::ConstantTurnRate => "ctr",
        }
    }
}

/// One mode: factors on the speed and on the estimated yaw rate, an offset on the yaw rate (rad/s),
/// and its confidence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mode {
    pub speed_factor: f64,
    pub yaw_rate_factor: f64,
    pub yaw_rate_offset: f64,
    pub confidence: f32,
}

const fn mode(
    speed_factor: f64,
    yaw_rate_factor: f64,
    yaw_rate_offset: f64,
    confidence: f32,
) -> Mode {
    Mode {
        speed_factor,
        yaw_rate_factor,
        yaw_rate_offset,
        confidence,
    }
}

/// CV's 6 modes: nominal, slower, faster, turning gently either way, nearly stopped.
pub const CV_MODES: [Mode; 6] = [
    mode(1.0, 0.0, 0.0, 0.35),
    mode(0.8, 0.0, 0.0, 0.15),
    mode(1.2, 0.0, 0.0, 0.15),
    mode(1.0, 0.0, 0.06, 0.125),
    mode(1.0, 0.0, -0.06, 0.125),
    mode(0.3, 0.0, 0.0, 0.1),
];

/// CTR's 6 modes: nominal, slower, faster, half the turn rate, no turn (a turn that ends), nearly
/// stopped. Holding a turn rate for 8 s overshoots most real turns, hence the two straighter modes.
pub const CTR_MODES: [Mode; 6] = [
    mode(1.0, 1.0, 0.0, 0.35),
    mode(0.8, 1.0, 0.0, 0.15),
    mode(1.2, 1.0, 0.0, 0.15),
    mode(1.0, 0.5, 0.0, 0.125),
    mode(1.0, 0.0, 0.0, 0.125),
    mode(0.3, 1.0, 0.0, 0.1),
];

impl Baseline {
    pub fn modes(self) -> &'static [Mode; 6] {
        match self {
            Self::ConstantVelocity => &CV_MODES,
            Self::ConstantTurnRate => &CTR_MODES,
        }
    }
}

/// Errors of the baselines.
#[derive(Debug, thiserror::Error)]
pub enum BaselineError {
    #[error(
        "scenario {scenario_id}: object {object_id} has no valid state at or before step {current}"
    )]
    NoHistory {
        scenario_id: String,
        object_id: i32,
        current: usize,
    },
    #[error("scenario {scenario_id}: tracks_to_predict index {track_index} out of range")]
    TrackIndex {
        scenario_id: String,
        track_index: i32,
    },
    #[error(transparent)]
    Submission(#[from] SubmissionError),
}

/// The motion state a baseline extrapolates from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    pub x: f64,
    pub y: f64,
    /// Direction of motion (rad).
    pub direction: f64,
    pub speed: f64,
    /// Yaw rate (rad/s); 0 for CV.
    pub yaw_rate: f64,
    /// Steps between the state used and the current step (0 unless the current state is invalid).
    pub lag_steps: usize,
}

/// The kinematics at `current` (or the last valid state before it), `None` without one.
pub fn kinematics(track: &Track, current: usize, baseline: Baseline) -> Option<Kinematics> {
    let k = (0..=current.min(track.states.len().checked_sub(1)?))
        .rev()
        .find(|&i| track.states[i].valid)?;
    let s = &track.states[k];
    let speed = (s.velocity_x as f64).hypot(s.velocity_y as f64);
    let direction = if speed > MIN_SPEED_FOR_DIRECTION {
        (s.velocity_y as f64).atan2(s.velocity_x as f64)
    } else {
        s.heading as f64
    };
    let mut yaw_rate = 0.0;
    if baseline == Baseline::ConstantTurnRate && speed > MIN_SPEED_FOR_TURNING {
        // The earliest valid state within the window, so noise is averaged over the longest span.
        if let Some(j) = (k.saturating_sub(YAW_RATE_WINDOW)..k).find(|&j| track.states[j].valid) {
            let dh = normalize_angle(s.heading as f64 - track.states[j].heading as f64);
            yaw_rate = (dh / ((k - j) as f64 * DT)).clamp(-MAX_YAW_RATE, MAX_YAW_RATE);
        }
    }
    Some(Kinematics {
        x: s.center_x,
        y: s.center_y,
        direction,
        speed,
        yaw_rate,
        lag_steps: current - k,
    })
}

/// The position after `t` seconds at constant speed `v` and yaw rate `w` (exact arcs).
fn advance(k: &Kinematics, v: f64, w: f64, t: f64) -> [f64; 2] {
    let h0 = k.direction;
    if w.abs() < 1e-9 {
        [k.x + v * t * h0.cos(), k.y + v * t * h0.sin()]
    } else {
        let h = h0 + w * t;
        [
            k.x + v / w * (h.sin() - h0.sin()),
            k.y - v / w * (h.cos() - h0.cos()),
        ]
    }
}

/// `steps` future points at 10 Hz after the current step for one mode.
pub fn rollout(k: &Kinematics, mode: &Mode, steps: usize) -> Vec<[f64; 2]> {
    let (v, w) = (
        k.speed * mode.speed_factor,
        k.yaw_rate + mode.yaw_rate_offset,
    );
    (1..=steps)
        .map(|i| advance(k, v, w, (i + k.lag_steps) as f64 * DT))
        .collect()
}

/// The 6 modes (confidence, 80 future points at 10 Hz) for one track.
pub fn predict_track(
    track: &Track,
    current: usize,
    baseline: Baseline,
) -> Option<Vec<(f32, Vec<[f32; 2]>)>> {
    let k = kinematics(track, current, baseline)?;
    Some(
        baseline
            .modes()
            .iter()
            .map(|m| {
                let pts = rollout(&k, m, FUTURE_STEPS_10HZ);
                (
                    m.confidence,
                    pts.iter().map(|p| [p[0] as f32, p[1] as f32]).collect(),
                )
            })
            .collect(),
    )
}

/// The baseline's predictions for every track to predict of one scenario.
pub fn scenario_predictions(
    scenario: &Scenario,
    baseline: Baseline,
) -> Result<ChallengeScenarioPredictions, BaselineError> {
    let current = usize::try_from(scenario.current_time_index).unwrap_or(0);
    let mut predictions = Vec::new();
    for req in &scenario.tracks_to_predict {
        let track = usize::try_from(req.track_index)
            .ok()
            .and_then(|i| scenario.tracks.get(i))
            .ok_or_else(|| BaselineError::TrackIndex {
                scenario_id: scenario.scenario_id.clone(),
                track_index: req.track_index,
            })?;
        let modes =
            predict_track(track, current, baseline).ok_or_else(|| BaselineError::NoHistory {
                scenario_id: scenario.scenario_id.clone(),
                object_id: track.id,
                current,
            })?;
        predictions.push(single_object_prediction_10hz(track.id, &modes)?);
    }
    Ok(ChallengeScenarioPredictions {
        scenario_id: scenario.scenario_id.clone(),
        prediction: Some(PredictionPayload::SinglePredictions(PredictionSet {
            predictions,
        })),
    })
}

/// An empty motion-prediction submission named after the baseline; push scenarios into it.
pub fn empty_submission(baseline: Baseline) -> MotionChallengeSubmission {
    MotionChallengeSubmission {
        submission_type: SubmissionType::MotionPrediction as i32,
        unique_method_name: format!("ptr-rs baseline {}", baseline.name()),
        description: "physics baseline: 6 modes from speed and yaw-rate perturbations".into(),
        num_model_parameters: "0".into(),
        ..Default::default()
    }
}

/// The baseline's open-loop planning instance at step `t`: the SDC's plan and the 10 neighbours'
/// predictions are each agent's nominal mode (the top-scored one), in the ego frame.
pub fn planning_instance(
    scenario: &Scenario,
    t: usize,
    baseline: Baseline,
) -> Result<super::planning::PlanningInstance, super::planning::PlanningError> {
    use super::planning::{scenario_instance, select_agents, PlanningError, PLAN_STEPS};
    let (sdc, frame, neighbours) = select_agents(scenario, t)?;
    let nominal = |track: &Track| -> Vec<[f64; 2]> {
        match kinematics(track, t, baseline) {
            Some(k) => rollout(&k, &baseline.modes()[0], PLAN_STEPS)
                .iter()
                .map(|p| frame.point(p[0], p[1]))
                .collect(),
            None => vec![[0.0, 0.0]; PLAN_STEPS],
        }
    };
    let sdc_track = &scenario.tracks[sdc];
    if kinematics(sdc_track, t, baseline).is_none() {
        return Err(PlanningError::Scenario {
            scenario_id: scenario.scenario_id.clone(),
            t,
            why: "the SDC has no valid state".into(),
        });
    }
    let plan = nominal(sdc_track);
    let predictions = neighbours
        .iter()
        .map(|&i| nominal(&scenario.tracks[i]))
        .collect();
    scenario_instance(scenario, t, plan, Some(predictions))
}
