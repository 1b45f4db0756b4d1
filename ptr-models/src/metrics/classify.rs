//! Trajectory-type classification of a ground-truth track (`ClassifyTrack` in
//! motion_metrics_utils.cc; `shared/reference/womd_metrics.md` section 2.6, the March-2024
//! thresholds). The type picks the mAP bucket.

use super::geometry::{normalize_angle, rotate};
use crate::scenario::Track;

/// `TrajectoryType`, with the proto's numbers (note STRAIGHT_LEFT = 2 < STRAIGHT_RIGHT = 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TrajectoryType {
    Stationary = 0,
    Straight = 1,
    StraightLeft = 2,
    StraightRight = 3,
    LeftUTurn = 4,
    LeftTurn = 5,
    RightUTurn = 6,
    RightTurn = 7,
}

/// Number of mAP buckets allocated (one per enum value).
pub const NUM_TRAJECTORY_TYPES: usize = 8;

impl TrajectoryType {
    /// The priority used to pick one type for a joint prediction (higher wins). It is not the
    /// enum order: STATIONARY < STRAIGHT < STRAIGHT_RIGHT < STRAIGHT_LEFT < RIGHT_TURN < LEFT_TURN
    /// < LEFT_U_TURN < RIGHT_U_TURN.
    pub fn priority(self) -> u8 {
        match self {
            Self::Stationary => 0,
            Self::Straight => 1,
            Self::StraightRight => 2,
            Self::StraightLeft => 3,
            Self::RightTurn => 4,
            Self::LeftTurn => 5,
            Self::LeftUTurn => 6,
            Self::RightUTurn => 7,
        }
    }

    /// The mAP bucket: RIGHT_U_TURN is binned with RIGHT_TURN, so at most 7 buckets fill.
    pub fn bucket(self) -> usize {
        match self {
            Self::RightUTurn => Self::RightTurn as usize,
            t => t as usize,
        }
    }
}

/// Thresholds of the classifier (current upstream values).
const STATIONARY_SPEED: f32 = 2.0;
const STATIONARY_DISPLACEMENT: f64 = 3.0;
const STRAIGHT_LATERAL: f32 = 2.5;
const U_TURN_LONGITUDINAL: f32 = 0.0;

/// Classifies `track` from state `start_index` (the current step) to its last valid later state.
/// `None` when the start state is invalid or no later state is valid.
pub fn classify_track(start_index: usize, track: &Track) -> Option<TrajectoryType> {
    let states = &track.states;
    let start = states.get(start_index).filter(|s| s.valid)?;
    let last = (start_index + 1..states.len())
        .rev()
        .find(|&i| states[i].valid)?;
    let end = &states[last];

    let (xd, yd) = (end.center_x - start.center_x, end.center_y - start.center_y);
    let final_displacement = xd.hypot(yd);
    let heading_diff = normalize_angle((end.heading - start.heading) as f64) as f32;
    let (dx, dy) = rotate(xd, yd, -(start.heading as f64));
    let (dx, dy) = (dx as f32, dy as f32);
    let start_speed = start.velocity_x.hypot(start.velocity_y);
    let end_speed = end.velocity_x.hypot(end.velocity_y);
    let max_speed = start_speed.max(end_speed);

    if max_speed < STATIONARY_SPEED && final_displacement < STATIONARY_DISPLACEMENT {
        return Some(TrajectoryType::Stationary);
    }
    // The float difference is compared with the double constant pi/6, as upstream.
    if (heading_diff.abs() as f64) < std::f64::consts::FRAC_PI_6 {
        return Some(if dy.abs() < STRAIGHT_LATERAL {
            TrajectoryType::Straight
        } else if dy < 0.0 {
            TrajectoryType::StraightRight
        } else {
            TrajectoryType::StraightLeft
        });
    }
    Some(if dy < 0.0 {
        if dx < U_TURN_LONGITUDINAL {
            TrajectoryType::RightUTurn
        } else {
            TrajectoryType::RightTurn
        }
    } else if dx < U_TURN_LONGITUDINAL {
        TrajectoryType::LeftUTurn
    } else {
        TrajectoryType::LeftTurn
    })
}
