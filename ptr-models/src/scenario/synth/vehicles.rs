//! Drivers (vehicles and cyclists) of the synthetic world: route choice over the lane graph (left,
//! straight, right), IDM car-following (Treiber, Hennecke and Helbing 2000), curve speed limits, and
//! lane changes as a smooth lateral offset (quintic profile over distance travelled).

use super::geom::V2;
use super::road::{LaneKind, Network, Turn};
use crate::scenario::rng::Rng;
use crate::scenario::types::ObjectType;

/// Per-driver behaviour parameters.
#[derive(Debug, Clone, Copy)]
pub struct DriverParams {
    /// Desired speed as a factor of the speed limit (vehicles) or absolute m/s (cyclists).
    pub v0_factor: f64,
    /// Time headway (s), maximum acceleration and comfortable deceleration (m/s^2), jam gap (m).
    pub t_headway: f64,
    pub a_max: f64,
    pub b_comf: f64,
    pub s0: f64,
    /// Accepted lateral acceleration in curves (m/s^2).
    pub a_lat: f64,
}

#[derive(Debug, Clone)]
pub struct Driver {
    pub kind: ObjectType,
    pub length: f64,
    pub width: f64,
    pub height: f64,
    pub p: DriverParams,
    /// Lanes ahead; `route[0]` is the current lane.
    pub route: Vec<usize>,
    pub s: f64,
    pub v: f64,
    /// Lateral offset (+ left) of an ongoing lane change and its start value and progress (0..1).
    pub lat: f64,
    pub lc_from: f64,
    pub lc_progress: f64,
    pub lc_length: f64,
    /// Constant lateral offset (cyclists keep right).
    pub lat_bias: f64,
    pub lc_cooldown: f64,
    /// The lane being left during a lane change.
    pub lc_origin: Option<usize>,
    /// Committed to cross the intersection ahead.
    pub committed: bool,
    pub stopped_at_sign: bool,
    pub stop_wait: f64,
    pub pos: V2,
    pub last_pos: V2,
    pub heading: f64,
    pub alive: bool,
    pub track: Option<usize>,
    pub lane_changes: u32,
}

pub fn vehicle_dims(rng: &mut Rng) -> (f64, f64, f64) {
    if rng.chance(0.06) {
        // Trucks and buses.
        (
            rng.range(7.0, 12.0),
            rng.range(2.4, 2.6),
            rng.range(2.8, 3.6),
        )
    } else {
        let l = (4.7 + 0.45 * rng.normal()).clamp(3.8, 6.0);
        (
            l,
            (1.9 + 0.1 * rng.normal()).clamp(1.65, 2.2),
            (1.6 + 0.15 * rng.normal()).clamp(1.3, 2.1),
        )
    }
}

impl Driver {
    pub fn new(kind: ObjectType, lane: usize, s: f64, rng: &mut Rng, net: &Network) -> Driver {
        let (length, width, height) = match kind {
            ObjectType::Cyclist => (
                rng.range(1.6, 1.95),
                rng.range(0.6, 0.8),
                rng.range(1.6, 1.85),
            ),
            _ => vehicle_dims(rng),
        };
        let truck = length > 6.5;
        let p = match kind {
            ObjectType::Cyclist => DriverParams {
                v0_factor: rng.range(3.5, 6.5),
                t_headway: 1.0,
                a_max: 0.8,
                b_comf: 1.5,
                s0: 1.5,
                a_lat: 1.5,
            },
            _ => DriverParams {
                v0_factor: rng.range(0.85, 1.12),
                t_headway: rng.range(1.0, 1.8),
                a_max: if truck {
                    rng.range(0.7, 1.1)
                } else {
                    rng.range(1.2, 2.2)
                },
                b_comf: rng.range(1.6, 2.6),
                s0: rng.range(1.8, 2.8),
                a_lat: rng.range(1.8, 2.8),
            },
        };
        let lat_bias = if kind == ObjectType::Cyclist {
            -(net.lanes[lane].width / 2.0 - 0.75)
        } else {
            0.0
        };
        let mut d = Driver {
            kind,
            length,
            width,
            height,
            p,
            route: vec![lane],
            s,
            v: 0.0,
            lat: 0.0,
            lc_from: 0.0,
            lc_progress: 1.0,
            lc_length: 1.0,
            lat_bias,
            lc_cooldown: rng.range(0.0, 4.0),
            lc_origin: None,
            committed: false,
            stopped_at_sign: false,
            stop_wait: 0.0,
            pos: V2::default(),
            last_pos: V2::default(),
            heading: 0.0,
            alive: true,
            track: None,
            lane_changes: 0,
        };
        d.extend_route(net, rng);
        d.update_pose(net);
        d.last_pos = d.pos - V2::from_angle(d.heading) * (d.v * 0.1);
        d
    }

    /// Desired speed on `lane` (m/s).
    pub fn v0(&self, net: &Network, lane: usize) -> f64 {
        let limit = net.lanes[lane].speed_limit_mph * 0.44704;
        let base = if self.kind == ObjectType::Cyclist {
            self.p.v0_factor.min(limit)
        } else {
            limit * self.p.v0_factor
        };
        base.min(self.curve_speed(net, lane))
    }

    pub fn curve_speed(&self, net: &Network, lane: usize) -> f64 {
        let k = net.lanes[lane].max_curvature;
        if k > 1e-4 {
            (self.p.a_lat / k).sqrt()
        } else {
            f64::INFINITY
        }
    }

    /// Appends lanes until the route reaches about 250 m ahead or the scene boundary, choosing turns at
    /// intersections (vehicles: left 30 %, straight 45 %, right 25 %; cyclists mostly straight, never
    /// left when straight or right exist). A chosen connector may start at a neighbouring lane of the
    /// same road, in which case the driver needs a lane change first.
    pub fn extend_route(&mut self, net: &Network, rng: &mut Rng) {
        let mut ahead: f64 = self
            .route
            .iter()
            .map(|&l| net.lanes[l].path.length())
            .sum::<f64>()
            - self.s;
        while ahead < 250.0 && self.route.len() < 8 {
            let last = *self.route.last().unwrap();
            let next = match net.lanes[last].kind {
                LaneKind::Connector { .. } => net.lanes[last].exits.first().copied(),
                LaneKind::Road { .. } => self.choose_connector(net, rng, last),
            };
            let Some(next) = next else { break };
            ahead += net.lanes[next].path.length();
            self.route.push(next);
        }
    }

    fn choose_connector(&self, net: &Network, rng: &mut Rng, lane: usize) -> Option<usize> {
        let group = road_group(net, lane);
        let turns = [Turn::Left, Turn::Straight, Turn::Right];
        let avail: Vec<Option<usize>> = turns
            .iter()
            .map(|&t| {
                // Prefer the lane itself, then the nearest lane of the group offering the turn.
                net.connector(lane, t).or_else(|| {
                    let mut best: Option<(usize, usize)> = None;
                    for (pos, &g) in group.iter().enumerate() {
                        if let Some(c) = net.connector(g, t) {
                            let here = group.iter().position(|&x| x == lane).unwrap_or(0);
                            let dist = pos.abs_diff(here);
                            if best.is_none_or(|(d, _)| dist < d) {
                                best = Some((dist, c));
                            }
                        }
                    }
                    best.map(|(_, c)| c)
                })
            })
            .collect();
        let base = if self.kind == ObjectType::Cyclist {
            [0.03, 0.8, 0.2]
        } else {
            [0.3, 0.45, 0.25]
        };
        let w: Vec<f64> = (0..3)
            .map(|i| if avail[i].is_some() { base[i] } else { 0.0 })
            .collect();
        if w.iter().all(|x| *x == 0.0) {
            return None;
        }
        avail[rng.weighted(&w)]
    }

    /// The position and heading from lane, arc length and lateral offset.
    pub fn update_pose(&mut self, net: &Network) {
        let path = &net.lanes[self.route[0]].path;
        let t = path.tangent_at(self.s);
        self.pos = path.point_at(self.s) + t.perp() * (self.lat + self.lat_bias);
        // Heading follows the lateral motion of a lane change: atan(d lat / d s).
        let dlat_ds = if self.lc_progress < 1.0 {
            self.lc_from * -smoothstep_deriv(self.lc_progress) / self.lc_length
        } else {
            0.0
        };
        self.heading = t.angle() + dlat_ds.atan();
    }

    /// IDM acceleration towards desired speed `v0` behind a leader at bumper gap `gap` with speed `vl`.
    pub fn idm(&self, v0: f64, leader: Option<(f64, f64)>) -> f64 {
        let v = self.v;
        let free = 1.0 - (v / v0.max(0.1)).powi(4);
        let inter = match leader {
            Some((gap, vl)) => {
                let s_star = self.p.s0
                    + (v * self.p.t_headway
                        + v * (v - vl) / (2.0 * (self.p.a_max * self.p.b_comf).sqrt()))
                    .max(0.0);
                (s_star / gap.max(0.1)).powi(2)
            }
            None => 0.0,
        };
        self.p.a_max * (free - inter)
    }

    /// Begins a lane change onto neighbour `target` (which shares this lane's arc length).
    pub fn start_lane_change(&mut self, net: &Network, target: usize, to_left: bool) {
        let w = net.lanes[self.route[0]].width;
        self.lc_origin = Some(self.route[0]);
        self.route = vec![target];
        self.lat += if to_left { -w } else { w };
        self.lc_from = self.lat;
        self.lc_progress = 0.0;
        self.lc_length = (self.v * 4.0).clamp(25.0, 60.0);
        self.lc_cooldown = 6.0;
        self.lane_changes += 1;
    }

    /// Advances the lane-change progress by distance `ds`.
    pub fn advance_lateral(&mut self, ds: f64) {
        if self.lc_progress < 1.0 {
            self.lc_progress = (self.lc_progress + ds / self.lc_length).min(1.0);
            self.lat = self.lc_from * (1.0 - smoothstep(self.lc_progress));
        } else {
            self.lat = 0.0;
            self.lc_origin = None;
        }
    }
}

/// The lanes of the same road and direction as `lane`, from the innermost (left) out.
pub fn road_group(net: &Network, lane: usize) -> Vec<usize> {
    let mut l = lane;
    while let Some(x) = net.lanes[l].left {
        l = x;
    }
    let mut g = vec![l];
    while let Some(x) = net.lanes[l].right {
        g.push(x);
        l = x;
    }
    g
}

/// Quintic smoothstep 10t^3 - 15t^4 + 6t^5 (zero velocity and acceleration at both ends).
fn smoothstep(t: f64) -> f64 {
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

fn smoothstep_deriv(t: f64) -> f64 {
    30.0 * t * t * (1.0 - t) * (1.0 - t)
}
