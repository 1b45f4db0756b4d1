//! Pedestrians of the synthetic world: people standing or walking along sidewalks, some of them
//! crossing at crosswalks (waiting at the curb for a red light on the crossed road, or for a clear
//! crosswalk at unsignalised intersections). Walking speeds 0.9-1.7 m/s, gentle accelerations,
//! a small lateral sway.

use super::geom::{rounded, Path, V2};
use super::road::{Network, SIDEWALK_OFFSET};
use crate::scenario::rng::Rng;

#[derive(Debug, Clone)]
pub struct Pedestrian {
    pub length: f64,
    pub width: f64,
    pub height: f64,
    pub path: Path,
    pub s: f64,
    pub v: f64,
    pub v_des: f64,
    /// (arc length of the curb where it waits, crosswalk index, arc length where the crossing ends).
    pub crossing: Option<(f64, usize, f64)>,
    pub crossing_allowed: bool,
    pub standing: bool,
    pub sway_phase: f64,
    pub pos: V2,
    pub last_pos: V2,
    pub heading: f64,
    pub track: Option<usize>,
}

/// Maximum walking acceleration/deceleration (m/s^2).
pub const PED_ACCEL: f64 = 0.8;

impl Pedestrian {
    /// A pedestrian on a random sidewalk; `None` when the network has none.
    pub fn spawn(net: &Network, rng: &mut Rng) -> Option<Pedestrian> {
        if net.sidewalks.is_empty() {
            return None;
        }
        let sw = &net.sidewalks[rng.below(net.sidewalks.len())];
        let len = sw.path.length();
        let (length, width, height) = (
            rng.range(0.45, 0.9),
            rng.range(0.45, 0.9),
            rng.range(1.5, 1.9),
        );
        let v_des = rng.range(0.9, 1.7);
        let mut p = Pedestrian {
            length,
            width,
            height,
            path: sw.path.clone(),
            s: 0.0,
            v: 0.0,
            v_des,
            crossing: None,
            crossing_allowed: false,
            standing: false,
            sway_phase: rng.range(0.0, std::f64::consts::TAU),
            pos: V2::default(),
            last_pos: V2::default(),
            heading: rng.range(-std::f64::consts::PI, std::f64::consts::PI),
            track: None,
        };
        let arm = &net.nodes[sw.node].arms[sw.arm];
        if rng.chance(0.25) {
            p.standing = true;
            p.s = rng.range(0.0, len);
        } else if arm.crosswalk.is_some() && rng.chance(0.6) {
            // Walk towards the intersection, cross this arm, continue outwards on the other side.
            let d0 = rng.range(2.0, 14.0);
            let start = sw.path.point_at(d0);
            let corner = sw.path.point_at(0.0);
            let other_w = if sw.side > 0.0 {
                arm.curb_right()
            } else {
                arm.curb_left()
            };
            let node = &net.nodes[sw.node];
            let across = node.pos + arm.dir * (node.setback - 2.5)
                - arm.dir.perp() * (sw.side * (other_w + SIDEWALK_OFFSET));
            let beyond = across + arm.dir * len.min(30.0);
            p.path = Path::new(rounded(&[start, corner, across, beyond], 2.0));
            let curb = d0 + SIDEWALK_OFFSET - 0.7;
            let cross_end = d0 + (across - corner).norm() - (SIDEWALK_OFFSET - 0.7);
            p.crossing = Some((curb, arm.crosswalk.unwrap(), cross_end));
            p.s = 0.0;
            p.v = v_des * rng.range(0.7, 1.0);
        } else {
            // Walk along the sidewalk, either way, without leaving it.
            let s0 = rng.range(0.0, len);
            let mut dir = if rng.chance(0.5) { 1.0 } else { -1.0 };
            if (if dir > 0.0 { len - s0 } else { s0 }) < 8.0 {
                dir = -dir;
            }
            let end = if dir > 0.0 {
                (s0 + 40.0).min(len)
            } else {
                (s0 - 40.0).max(0.0)
            };
            p.path = Path::new(vec![sw.path.point_at(s0), sw.path.point_at(end)]);
            p.v = v_des * rng.range(0.7, 1.0);
        }
        p.update_pose(0.0);
        p.last_pos = p.pos - V2::from_angle(p.heading) * (p.v * 0.1);
        Some(p)
    }

    /// Whether the pedestrian is on (or stepping onto) its crosswalk's carriageway part.
    pub fn on_crosswalk(&self) -> Option<usize> {
        let (curb, cw, end) = self.crossing?;
        (self.crossing_allowed && self.s > curb - 1.0 && self.s < end).then_some(cw)
    }

    /// Moves for one step of `dt`; `allowed` says whether it may step onto the crosswalk now.
    pub fn step(&mut self, dt: f64, t: f64, allowed: bool) {
        if self.standing {
            self.update_pose(t);
            return;
        }
        let target = self.v_des;
        let stop_at = match self.crossing {
            Some((curb, _, _)) if !self.crossing_allowed && self.s <= curb => {
                if allowed {
                    self.crossing_allowed = true;
                    None
                } else {
                    Some(curb)
                }
            }
            _ => None,
        }
        .or(Some(self.path.length() - 0.5));
        let stop = stop_at.unwrap_or(f64::INFINITY);
        let d = stop - self.s;
        // Brake at the deceleration that stops exactly at the curb (or the end of the path).
        let mut a = ((target - self.v) / dt).clamp(-PED_ACCEL, PED_ACCEL);
        if d < self.v * self.v / (2.0 * 0.6) + 0.1 {
            a = -(self.v * self.v / (2.0 * d.max(0.01))).min(PED_ACCEL);
        }
        let v_new = (self.v + a * dt).max(0.0);
        let s_new = (self.s + v_new * dt).min(stop.max(self.s));
        self.v = (s_new - self.s) / dt;
        self.s = s_new;
        self.update_pose(t);
    }

    fn update_pose(&mut self, t: f64) {
        let tan = self.path.tangent_at(self.s);
        // Sway of 1.5 cm at 1 Hz, scaled by walking speed so standing people stay still.
        let sway = 0.015
            * (self.v / self.v_des.max(0.1))
            * (std::f64::consts::TAU * t + self.sway_phase).sin();
        self.pos = self.path.point_at(self.s) + tan.perp() * sway;
        if !self.standing && self.v > 0.05 {
            self.heading = tan.angle();
        }
    }
}
