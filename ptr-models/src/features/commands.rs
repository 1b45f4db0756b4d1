//! PTR's high-level commands (paper, "High-Level Command Guidance"; DESIGN.md 5): six classes derived by a
//! rule from the agent's own future (training labels) or from planned waypoints (inference).
//!
//! Rule (thresholds in [`CommandConfig`]): pedestrians and cyclists are `Vru`; a masked or empty future is
//! `Unknown`; `Stationary` when the displacement from the current position to the last valid future
//! position is below 3 m and the maximum speed below 2 m/s; otherwise the heading change `dpsi` from the
//! current heading to the last valid future state decides: `|dpsi| < pi/6` Straight, `dpsi >= pi/6`
//! LeftTurn, `dpsi <= -pi/6` RightTurn (counter-clockwise positive, so left is positive).
//! The paper gives the classes but not the thresholds; these are ours (DESIGN.md 5).

use serde::{Deserialize, Serialize};

use crate::scenario::ObjectType;

use super::frame::wrap_angle;

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default, Serialize, Deserialize,
)]
pub enum Command {
    LeftTurn = 0,
    Straight = 1,
    RightTurn = 2,
    Stationary = 3,
    #[default]
    Unknown = 4,
    Vru = 5,
}

impl Command {
    pub const ALL: [Command; 6] = [
        Command::LeftTurn,
        Command::Straight,
        Command::RightTurn,
        Command::Stationary,
        Command::Unknown,
        Command::Vru,
    ];
    /// The vehicle commands that have their own intention-point sets.
    pub const VEHICLE_MANOEUVRES: [Command; 4] = [
        Command::LeftTurn,
        Command::Straight,
        Command::RightTurn,
        Command::Stationary,
    ];

    /// Embedding index (0..6).
    pub fn index(self) -> usize {
        self as usize
    }
    pub fn from_index(i: usize) -> Option<Self> {
        Self::ALL.get(i).copied()
    }
    pub fn name(self) -> &'static str {
        match self {
            Command::LeftTurn => "LEFT_TURN",
            Command::Straight => "STRAIGHT",
            Command::RightTurn => "RIGHT_TURN",
            Command::Stationary => "STATIONARY",
            Command::Unknown => "UNKNOWN",
            Command::Vru => "VRU",
        }
    }
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL
            .iter()
            .copied()
            .find(|c| c.name().eq_ignore_ascii_case(s))
    }
}

/// Thresholds of the command rule (shared with the reachable-lane filter).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CommandConfig {
    /// Stationary needs a displacement below this (m).
    pub stationary_displacement_m: f64,
    /// ... and a maximum speed below this (m/s).
    pub stationary_max_speed_mps: f64,
    /// |dpsi| below this is Straight; at or beyond it a turn (rad).
    pub turn_threshold_rad: f64,
    /// Future steps to look at (None: all given).
    pub horizon_steps: Option<usize>,
    /// Step length for speeds from waypoints (s).
    pub dt: f64,
}

impl Default for CommandConfig {
    fn default() -> Self {
        Self {
            stationary_displacement_m: 3.0,
            stationary_max_speed_mps: 2.0,
            turn_threshold_rad: std::f64::consts::FRAC_PI_6,
            horizon_steps: None,
            dt: 0.1,
        }
    }
}

impl CommandConfig {
    /// Left / Straight / Right from a heading change (rad, CCW positive; wrapped to [-pi, pi)).
    pub fn turn_from_heading_change(&self, dpsi: f64) -> Command {
        let d = wrap_angle(dpsi);
        if d.abs() < self.turn_threshold_rad {
            Command::Straight
        } else if d >= self.turn_threshold_rad {
            Command::LeftTurn
        } else {
            Command::RightTurn
        }
    }

    /// The rule on summary quantities of a (non-VRU, unmasked) motion.
    pub fn classify(&self, displacement_m: f64, max_speed_mps: f64, dpsi: f64) -> Command {
        if displacement_m < self.stationary_displacement_m
            && max_speed_mps < self.stationary_max_speed_mps
        {
            Command::Stationary
        } else {
            self.turn_from_heading_change(dpsi)
        }
    }
}

/// One future state for the command rule, in any frame shared with the current state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FutureState {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub vx: f64,
    pub vy: f64,
    pub valid: bool,
}

/// Command from the agent's own future (training): `current` is `(x, y, heading)`.
pub fn command_from_future(
    cfg: &CommandConfig,
    object_type: ObjectType,
    current: (f64, f64, f64),
    future: &[FutureState],
    masked: bool,
) -> Command {
    if matches!(object_type, ObjectType::Pedestrian | ObjectType::Cyclist) {
        return Command::Vru;
    }
    let n = cfg.horizon_steps.unwrap_or(future.len()).min(future.len());
    let fut = &future[..n];
    let Some(last) = fut.iter().rev().find(|s| s.valid) else {
        return Command::Unknown;
    };
    if masked {
        return Command::Unknown;
    }
    let disp = (last.x - current.0).hypot(last.y - current.1);
    let vmax = fut
        .iter()
        .filter(|s| s.valid)
        .map(|s| s.vx.hypot(s.vy))
        .fold(0.0, f64::max);
    cfg.classify(disp, vmax, last.heading - current.2)
}

/// Command from planned waypoints `(x, y)` at `cfg.dt` spacing after `current = (x, y, heading)` (inference).
/// Speeds are finite differences; the final heading is that of the last waypoint step of at least 0.5 m
/// (short steps have meaningless directions), or the current heading when there is none.
pub fn command_from_waypoints(
    cfg: &CommandConfig,
    object_type: ObjectType,
    current: (f64, f64, f64),
    waypoints: &[(f64, f64)],
) -> Command {
    if matches!(object_type, ObjectType::Pedestrian | ObjectType::Cyclist) {
        return Command::Vru;
    }
    let n = cfg
        .horizon_steps
        .unwrap_or(waypoints.len())
        .min(waypoints.len());
    if n == 0 {
        return Command::Unknown;
    }
    let mut prev = (current.0, current.1);
    let mut vmax = 0.0f64;
    let mut heading = current.2;
    for &(x, y) in &waypoints[..n] {
        let d = (x - prev.0).hypot(y - prev.1);
        vmax = vmax.max(d / cfg.dt);
        if d >= 0.5 {
            heading = (y - prev.1).atan2(x - prev.0);
        }
        prev = (x, y);
    }
    let last = waypoints[n - 1];
    let disp = (last.0 - current.0).hypot(last.1 - current.1);
    cfg.classify(disp, vmax, heading - current.2)
}

/// Command of `scenario.tracks[track]` from its own logged future after the current step (world frame).
/// Unknown when the track is not valid at the current step or `masked`.
pub fn command_for_track(
    cfg: &CommandConfig,
    scenario: &crate::scenario::Scenario,
    track: usize,
    masked: bool,
) -> Command {
    let Some(t) = scenario.tracks.get(track) else {
        return Command::Unknown;
    };
    let cur = scenario.current_time_index.max(0) as usize;
    let Some(c) = t.states.get(cur).filter(|s| s.valid) else {
        return if matches!(t.object_type, ObjectType::Pedestrian | ObjectType::Cyclist) {
            Command::Vru
        } else {
            Command::Unknown
        };
    };
    let fut: Vec<FutureState> = t.states[cur + 1..]
        .iter()
        .map(|s| FutureState {
            x: s.center_x,
            y: s.center_y,
            heading: s.heading as f64,
            vx: s.velocity_x as f64,
            vy: s.velocity_y as f64,
            valid: s.valid,
        })
        .collect();
    command_from_future(
        cfg,
        t.object_type,
        (c.center_x, c.center_y, c.heading as f64),
        &fut,
        masked,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn straight_then_turn(speed: f64, final_heading: f64) -> Vec<FutureState> {
        (1..=80)
            .map(|k| {
                let t = k as f64 * 0.1;
                let h = final_heading * (k as f64 / 80.0);
                FutureState {
                    x: speed * t,
                    y: 0.0,
                    heading: h,
                    vx: speed * h.cos(),
                    vy: speed * h.sin(),
                    valid: true,
                }
            })
            .collect()
    }

    #[test]
    fn thresholds() {
        let c = CommandConfig::default();
        let cur = (0.0, 0.0, 0.0);
        let v = ObjectType::Vehicle;
        assert_eq!(
            command_from_future(&c, v, cur, &straight_then_turn(10.0, 0.0), false),
            Command::Straight
        );
        assert_eq!(
            command_from_future(
                &c,
                v,
                cur,
                &straight_then_turn(10.0, PI / 6.0 - 0.01),
                false
            ),
            Command::Straight
        );
        assert_eq!(
            command_from_future(
                &c,
                v,
                cur,
                &straight_then_turn(10.0, PI / 6.0 + 1e-9),
                false
            ),
            Command::LeftTurn
        );
        assert_eq!(
            command_from_future(
                &c,
                v,
                cur,
                &straight_then_turn(10.0, -PI / 6.0 - 1e-9),
                false
            ),
            Command::RightTurn
        );
        assert_eq!(
            command_from_future(&c, v, cur, &straight_then_turn(10.0, -PI / 2.0), false),
            Command::RightTurn
        );
        // 0.3 m/s for 8 s = 2.4 m < 3 m, speed < 2 m/s: stationary, even if the heading turned.
        assert_eq!(
            command_from_future(&c, v, cur, &straight_then_turn(0.3, PI / 2.0), false),
            Command::Stationary
        );
        // 0.4 m/s for 8 s = 3.2 m: not stationary (displacement), straight.
        assert_eq!(
            command_from_future(&c, v, cur, &straight_then_turn(0.4, 0.0), false),
            Command::Straight
        );
        // short displacement but a fast moment (2.5 m/s) -> not stationary
        let mut f = straight_then_turn(0.1, 0.0);
        f[3].vx = 2.5;
        assert_eq!(
            command_from_future(&c, v, cur, &f, false),
            Command::Straight
        );
        // VRU, masked, all invalid
        assert_eq!(
            command_from_future(
                &c,
                ObjectType::Cyclist,
                cur,
                &straight_then_turn(5.0, 1.0),
                false
            ),
            Command::Vru
        );
        assert_eq!(
            command_from_future(&c, ObjectType::Pedestrian, cur, &[], false),
            Command::Vru
        );
        assert_eq!(
            command_from_future(&c, v, cur, &straight_then_turn(10.0, 1.0), true),
            Command::Unknown
        );
        let mut inv = straight_then_turn(10.0, 1.0);
        inv.iter_mut().for_each(|s| s.valid = false);
        assert_eq!(
            command_from_future(&c, v, cur, &inv, false),
            Command::Unknown
        );
    }

    #[test]
    fn last_valid_state_decides_and_heading_wraps() {
        let c = CommandConfig::default();
        let mut f = straight_then_turn(10.0, 1.2);
        for s in f.iter_mut().skip(20) {
            s.valid = false; // last valid is step 20 with heading 0.3 < pi/6
        }
        assert_eq!(
            command_from_future(&c, ObjectType::Vehicle, (0.0, 0.0, 0.0), &f, false),
            Command::Straight
        );
        // current heading 3.0, final -3.0: change is +0.28 after wrapping -> straight
        let f2 = vec![FutureState {
            x: -20.0,
            y: 0.0,
            heading: -3.0,
            vx: -10.0,
            vy: 0.0,
            valid: true,
        }];
        assert_eq!(
            command_from_future(&c, ObjectType::Vehicle, (0.0, 0.0, 3.0), &f2, false),
            Command::Straight
        );
    }

    #[test]
    fn waypoints() {
        let c = CommandConfig::default();
        // quarter circle to the left, radius 20 m, 50 steps
        let wp: Vec<(f64, f64)> = (1..=50)
            .map(|k| {
                let a = PI / 2.0 * k as f64 / 50.0;
                (20.0 * a.sin(), 20.0 * (1.0 - a.cos()))
            })
            .collect();
        assert_eq!(
            command_from_waypoints(&c, ObjectType::Vehicle, (0.0, 0.0, 0.0), &wp),
            Command::LeftTurn
        );
        let mirrored: Vec<_> = wp.iter().map(|&(x, y)| (x, -y)).collect();
        assert_eq!(
            command_from_waypoints(&c, ObjectType::Vehicle, (0.0, 0.0, 0.0), &mirrored),
            Command::RightTurn
        );
        let still: Vec<_> = (0..50).map(|k| (0.01 * k as f64, 0.0)).collect();
        assert_eq!(
            command_from_waypoints(&c, ObjectType::Vehicle, (0.0, 0.0, 0.0), &still),
            Command::Stationary
        );
        assert_eq!(
            command_from_waypoints(&c, ObjectType::Vehicle, (0.0, 0.0, 0.0), &[]),
            Command::Unknown
        );
        assert_eq!(Command::from_name("left_turn"), Some(Command::LeftTurn));
    }
}
