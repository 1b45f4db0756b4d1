//! The traffic simulation of the synthetic world at 10 Hz: drivers follow their routes with IDM,
//! stop at red and yellow lights and at stop signs, yield at intersections to vehicles on conflicting
//! connectors (and, turning left or from a minor road, to approaching priority traffic) and to
//! pedestrians on crosswalks; they change lanes to reach a turn lane or to pass slower leaders; new
//! vehicles enter at the scene boundary and leave at the far ends. Every agent's pose is recorded for
//! the 91 recorded steps after a warm-up.

use super::geom::V2;
use super::pedestrians::Pedestrian;
use super::road::{Control, LaneKind, Network, Turn};
use super::vehicles::Driver;
use crate::scenario::rng::Rng;
use crate::scenario::types::{ObjectType, SignalState};

pub const DT: f64 = 0.1;

/// One recorded pose: position, velocity (backward difference of true positions) and heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub pos: V2,
    pub vel: V2,
    pub heading: f64,
}

#[derive(Debug, Clone)]
pub struct Record {
    pub kind: ObjectType,
    pub length: f64,
    pub width: f64,
    pub height: f64,
    pub parked: bool,
    pub lane_changes: u32,
    pub poses: Vec<Option<Pose>>,
}

/// Traffic parameters.
#[derive(Debug, Clone)]
pub struct TrafficConfig {
    /// Scales vehicle density (1.0: mean gap about 35 m per lane).
    pub density: f64,
    pub max_vehicles: usize,
    pub max_pedestrians: usize,
    pub cyclist_probability: f64,
    pub max_parked: usize,
    pub warmup_steps: usize,
    pub steps: usize,
    /// Vehicles entering per boundary lane per second (times density).
    pub entry_rate: f64,
}

impl Default for TrafficConfig {
    fn default() -> Self {
        Self {
            density: 1.0,
            max_vehicles: 64,
            max_pedestrians: 10,
            cyclist_probability: 0.4,
            max_parked: 6,
            warmup_steps: 40,
            steps: crate::scenario::types::NUM_STEPS,
            entry_rate: 0.12,
        }
    }
}

pub struct World<'a> {
    pub net: &'a Network,
    pub cfg: TrafficConfig,
    pub drivers: Vec<Driver>,
    pub peds: Vec<Pedestrian>,
    pub records: Vec<Record>,
    pub t: f64,
    /// Per lane: (s, driver index), rebuilt every step.
    occupancy: Vec<Vec<(f64, usize)>>,
}

impl<'a> World<'a> {
    pub fn new(net: &'a Network, cfg: TrafficConfig, rng: &mut Rng) -> World<'a> {
        let mut w = World {
            net,
            cfg,
            drivers: Vec::new(),
            peds: Vec::new(),
            records: Vec::new(),
            t: 0.0,
            occupancy: Vec::new(),
        };
        w.populate(rng);
        w
    }

    fn populate(&mut self, rng: &mut Rng) {
        let net = self.net;
        let road_lanes: Vec<usize> = (0..net.lanes.len())
            .filter(|&l| matches!(net.lanes[l].kind, LaneKind::Road { .. }))
            .collect();
        let mean_gap = 35.0 / self.cfg.density.max(0.05);
        let mut order = road_lanes.clone();
        rng.shuffle(&mut order);
        for &l in &order {
            let len = net.lanes[l].path.length();
            let mut s = len - rng.range(2.0, mean_gap);
            // (bumper gap, speed) of the vehicle placed just downstream on this lane.
            let mut ahead: Option<(f64, f64)> = None;
            // Fill from the downstream end so that queues form at stop lines.
            while s > 3.0 && self.drivers.len() < self.cfg.max_vehicles {
                let mut d = Driver::new(ObjectType::Vehicle, l, s, rng, net);
                let v0 = d.v0(net, l);
                let mut v = v0 * rng.range(0.6, 1.0);
                if let LaneKind::Road { end: Some(_), .. } = net.lanes[l].kind {
                    v = v.min((2.0 * 1.5 * (len - s - 6.0).max(0.0)).sqrt());
                }
                // No closer than the IDM equilibrium headway behind the vehicle ahead.
                if let Some((gap, va)) = ahead {
                    v = v
                        .min(va + 1.0)
                        .min(((gap - d.p.s0) / d.p.t_headway).max(0.0));
                }
                d.v = v;
                d.last_pos = d.pos - V2::from_angle(d.heading) * (v * DT);
                let gap = rng.range(4.0, 2.0 * mean_gap);
                let step = d.length + gap;
                ahead = Some((gap, v));
                self.drivers.push(d);
                s -= step;
            }
        }
        // Cyclists on outermost lanes.
        let outer: Vec<usize> = road_lanes
            .iter()
            .copied()
            .filter(|&l| net.lanes[l].right.is_none())
            .collect();
        if !outer.is_empty() && rng.chance(self.cfg.cyclist_probability) {
            for _ in 0..1 + rng.below(3) {
                let l = outer[rng.below(outer.len())];
                let s = rng.range(2.0, (net.lanes[l].path.length() - 10.0).max(3.0));
                if self.lane_clear(l, s, 8.0) {
                    let mut d = Driver::new(ObjectType::Cyclist, l, s, rng, net);
                    d.v = d.v0(net, l) * rng.range(0.7, 1.0);
                    d.last_pos = d.pos - V2::from_angle(d.heading) * (d.v * DT);
                    self.drivers.push(d);
                }
            }
        }
        let n_peds = rng.below(self.cfg.max_pedestrians + 1);
        for _ in 0..n_peds {
            if let Some(p) = Pedestrian::spawn(net, rng) {
                self.peds.push(p);
            }
        }
        // Parked cars in the parking strips between the outermost lanes and the curb.
        let strips: Vec<usize> = outer
            .iter()
            .copied()
            .filter(|&l| net.lanes[l].parking > 0.0)
            .collect();
        for _ in 0..rng.below(self.cfg.max_parked + 1) {
            let l = strips.get(rng.below(strips.len().max(1))).copied();
            let Some(l) = l else { break };
            let path = &net.lanes[l].path;
            let s = rng.range(5.0, (path.length() - 5.0).max(6.0));
            let (length, width, height) = super::vehicles::vehicle_dims(rng);
            if length > 6.5 {
                continue; // no parked trucks
            }
            let width = width.min(net.lanes[l].parking - 0.2);
            let off = net.lanes[l].width / 2.0 + net.lanes[l].parking / 2.0;
            let pos = path.point_at(s) - path.tangent_at(s).perp() * off;
            // Keep clear of the other parked cars (bumper to bumper at least 1 m).
            let clear = self.records.iter().filter(|r| r.parked).all(|r| {
                let q = r.poses[0].map(|p| p.pos).unwrap_or_default();
                (q - pos).norm() > (r.length + length) / 2.0 + 1.0
            });
            if !clear {
                continue;
            }
            let heading = path.heading_at(s) + 0.02 * rng.normal();
            let pose = Pose {
                pos,
                vel: V2::default(),
                heading,
            };
            self.records.push(Record {
                kind: ObjectType::Vehicle,
                length,
                width,
                height,
                parked: true,
                lane_changes: 0,
                poses: vec![Some(pose); self.cfg.steps],
            });
        }
    }

    fn lane_clear(&self, lane: usize, s: f64, margin: f64) -> bool {
        !self
            .drivers
            .iter()
            .any(|d| d.alive && d.route[0] == lane && (d.s - s).abs() < margin)
    }

    fn rebuild_occupancy(&mut self) {
        self.occupancy = vec![Vec::new(); self.net.lanes.len()];
        for (i, d) in self.drivers.iter().enumerate() {
            if d.alive {
                self.occupancy[d.route[0]].push((d.s, i));
                // Until well across, a lane-changing vehicle still blocks the lane it leaves.
                if let (Some(o), true) = (d.lc_origin, d.lc_progress < 0.7) {
                    self.occupancy[o].push((d.s, i));
                }
            }
        }
        for o in &mut self.occupancy {
            o.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
    }

    /// Nearest driver ahead of `i` along its route within 120 m: (bumper gap, speed).
    fn leader(&self, i: usize) -> Option<(f64, f64)> {
        let d = &self.drivers[i];
        let mut offset = 0.0;
        for (k, &lane) in d.route.iter().enumerate() {
            // A planned connector from a neighbouring lane (lane change pending) is not ahead of us.
            if k > 0 && !self.net.lanes[lane].entries.contains(&d.route[k - 1]) {
                break;
            }
            let mut best: Option<(f64, f64)> = None;
            for &(s, j) in &self.occupancy[lane] {
                if j == i || (k == 0 && s <= d.s) {
                    continue;
                }
                let o = &self.drivers[j];
                best = Some((offset + s - d.s - (d.length + o.length) / 2.0, o.v));
                break;
            }
            // Vehicles about to merge into this lane from another connector, close to its end,
            // are at a virtual arc length before the lane's start.
            for &e in &self.net.lanes[lane].entries {
                if k > 0 && e == d.route[k - 1] {
                    continue;
                }
                let le = self.net.lanes[e].path.length();
                for &(s, j) in &self.occupancy[e] {
                    let virt = s - le;
                    if j != i && virt > -15.0 && (k > 0 || virt > d.s) {
                        let o = &self.drivers[j];
                        let gap = offset + virt - d.s - (d.length + o.length) / 2.0;
                        if best.is_none_or(|b| gap < b.0) {
                            best = Some((gap, o.v));
                        }
                    }
                }
            }
            // Connectors leaving the same lane overlap near their start: a vehicle on a sibling
            // connector within its first 12 m is ahead of us too.
            if k > 0 {
                for &sib in &self.net.lanes[d.route[k - 1]].exits {
                    if sib == lane {
                        continue;
                    }
                    for &(s, j) in &self.occupancy[sib] {
                        if j != i && s < 12.0 {
                            let o = &self.drivers[j];
                            let gap = offset + s - d.s - (d.length + o.length) / 2.0;
                            if best.is_none_or(|b| gap < b.0) {
                                best = Some((gap, o.v));
                            }
                        }
                    }
                }
            }
            if best.is_some() {
                return best;
            }
            offset += self.net.lanes[lane].path.length();
            if offset - d.s > 120.0 {
                break;
            }
        }
        None
    }

    /// Drivers nearest ahead and behind arc length `s` on `lane`: (gap ahead, gap behind, speed behind).
    fn gaps_on(&self, lane: usize, s: f64, len: f64, skip: usize) -> (f64, f64, f64) {
        let (mut ahead, mut behind, mut vb) = (f64::INFINITY, f64::INFINITY, 0.0);
        for &(so, j) in &self.occupancy[lane] {
            if j == skip {
                continue;
            }
            let o = &self.drivers[j];
            let half = (len + o.length) / 2.0;
            if so >= s {
                ahead = ahead.min(so - s - half);
            } else if s - so - half < behind {
                behind = s - so - half;
                vb = o.v;
            }
        }
        (ahead, behind, vb)
    }

    /// Whether driver i, approaching connector `c` from road lane `lane`, may enter the intersection.
    fn gate_open(&mut self, i: usize, lane: usize, c: usize, front_gap: f64) -> bool {
        let net = self.net;
        let d = &self.drivers[i];
        let LaneKind::Connector { node, turn, .. } = net.lanes[c].kind else {
            return true;
        };
        let control = net.nodes[node].control;
        if let Some(state) = net.signal_for(lane, self.t) {
            match state {
                SignalState::Go => {}
                SignalState::Caution => {
                    if d.v * d.v / (2.0 * front_gap.max(0.1)) < 3.5 {
                        return false;
                    }
                }
                _ => return false,
            }
        }
        if net.stops_at_end(lane) {
            let d = &mut self.drivers[i];
            if !d.stopped_at_sign {
                if d.v < 0.3 && front_gap < 4.0 {
                    d.stopped_at_sign = true;
                }
                return false;
            }
            d.stop_wait += DT;
            if d.stop_wait < 1.0 {
                return false;
            }
        }
        let conflicts = &net.conflicts[c];
        for (j, o) in self.drivers.iter().enumerate() {
            if j == i || !o.alive {
                continue;
            }
            let on = o.route[0];
            if conflicts.contains(&on) {
                return false;
            }
            if let Some(&next) = o.route.get(1) {
                if conflicts.contains(&next) {
                    if o.committed {
                        return false;
                    }
                    // Yield to approaching priority traffic when turning left or coming from a stop.
                    let must_yield = match control {
                        Control::Signal(_) => {
                            turn == Turn::Left
                                && net.signal_for(on, self.t) == Some(SignalState::Go)
                        }
                        Control::MinorStop | Control::Uncontrolled => {
                            (net.stops_at_end(lane) && !net.stops_at_end(on))
                                || (turn == Turn::Left && !net.stops_at_end(on))
                        }
                        Control::AllWayStop => false,
                    };
                    if must_yield && o.v > 1.0 {
                        let d_end = net.lanes[on].path.length() - o.s;
                        if d_end < 35.0 && d_end / o.v < 3.0 {
                            return false;
                        }
                    }
                }
            }
        }
        for p in &self.peds {
            if let Some(cw) = p.on_crosswalk() {
                if net.crosswalks[cw].connectors.contains(&c) {
                    return false;
                }
            }
        }
        true
    }

    /// Acceleration of driver i for this step (may commit it to the intersection ahead).
    fn acceleration(&mut self, i: usize, rng: &mut Rng) -> f64 {
        let net = self.net;
        let lane = self.drivers[i].route[0];
        let v0 = self.drivers[i].v0(net, lane);
        let leader = self.leader(i);
        let mut stop_gap: Option<f64> = None;
        let d = &self.drivers[i];
        let remaining = net.lanes[lane].path.length() - d.s;
        // Traffic rules at the end of a road lane that enters an intersection.
        if let (LaneKind::Road { end: Some(_), .. }, false) = (net.lanes[lane].kind, d.committed) {
            let front_gap = remaining - d.length / 2.0 - 0.5;
            let next = d.route.get(1).copied();
            let open = match next {
                Some(c) if net.lanes[c].entries.first() == Some(&lane) => {
                    self.gate_open(i, lane, c, front_gap)
                }
                _ => false, // wrong lane for its turn: wait at the line (it re-plans below)
            };
            let d = &mut self.drivers[i];
            if open && front_gap < d.v * d.v / (2.0 * 2.5) + 2.0 {
                d.committed = true;
            }
            if !d.committed && remaining > 0.0 {
                stop_gap = Some(front_gap.max(0.05));
            }
        }
        let d = &self.drivers[i];
        let mut a = d.idm(v0, leader);
        if let Some(g) = stop_gap {
            // A stop line: IDM towards a standing obstacle, but never harsher than the constant
            // deceleration that stops 0.5 m before it (plain IDM over-brakes far from the line).
            let kinematic = -d.v * d.v / (2.0 * (g - 0.5).max(0.1));
            a = a.min(d.idm(v0, Some((g, 0.0))).max(kinematic));
        }
        // Slow down ahead of a sharper lane in the route.
        let mut dist = remaining;
        for &l in d.route.iter().skip(1).take(2) {
            let vc = d.v0(net, l);
            if d.v > vc {
                a = a.min(((vc * vc - d.v * d.v) / (2.0 * dist.max(1.0))).max(-4.0));
            }
            dist += net.lanes[l].path.length();
        }
        a += 0.05 * rng.normal();
        a.clamp(-8.0, d.p.a_max)
    }

    fn maybe_change_lane(&mut self, i: usize, rng: &mut Rng) {
        let net = self.net;
        let d = &self.drivers[i];
        if d.kind != ObjectType::Vehicle
            || d.lc_progress < 1.0
            || d.lc_cooldown > 0.0
            || d.committed
        {
            return;
        }
        let lane = d.route[0];
        let LaneKind::Road { .. } = net.lanes[lane].kind else {
            return;
        };
        let remaining = net.lanes[lane].path.length() - d.s;
        let needed = (d.v * 4.0).clamp(25.0, 60.0) + 10.0;
        // Mandatory: the planned connector starts at another lane of this road.
        let next = d.route.get(1).copied();
        let want = match next {
            Some(c) if net.lanes[c].entries.first() != Some(&lane) => {
                let target_lane = net.lanes[c].entries[0];
                let group = super::vehicles::road_group(net, lane);
                let (a, b) = (
                    group.iter().position(|&x| x == lane),
                    group.iter().position(|&x| x == target_lane),
                );
                match (a, b) {
                    (Some(a), Some(b)) if b < a => net.lanes[lane].left.map(|l| (l, true, true)),
                    (Some(_), Some(_)) => net.lanes[lane].right.map(|l| (l, false, true)),
                    _ => None,
                }
            }
            _ => {
                // Discretionary: pass a slower leader, or occasionally change for no visible reason.
                let slow = self
                    .leader(i)
                    .is_some_and(|(g, vl)| g < 40.0 && vl < d.v0(net, lane) - 2.5);
                let p = if slow { 0.03 } else { 0.004 };
                if rng.chance(p) {
                    let left = rng.chance(0.5);
                    let t = if left {
                        net.lanes[lane].left
                    } else {
                        net.lanes[lane].right
                    };
                    t.or(if left {
                        net.lanes[lane].right
                    } else {
                        net.lanes[lane].left
                    })
                    .map(|l| (l, net.lanes[lane].left == Some(l), false))
                } else {
                    None
                }
            }
        };
        let Some((target, to_left, mandatory)) = want else {
            // Stuck in the wrong lane close to the line: re-plan from this lane.
            if next.is_some_and(|c| net.lanes[c].entries.first() != Some(&lane)) && remaining < 15.0
            {
                let d = &mut self.drivers[i];
                d.route.truncate(1);
                d.extend_route(net, rng);
            }
            return;
        };
        if remaining < needed {
            if mandatory && remaining < 15.0 {
                let d = &mut self.drivers[i];
                d.route.truncate(1);
                d.extend_route(net, rng);
            }
            return;
        }
        let (ahead, behind, vb) = self.gaps_on(target, d.s, d.length, i);
        if ahead < 6.0 + 0.6 * d.v || behind < 6.0 + 1.0 * vb {
            return;
        }
        let old_route = self.drivers[i].route.clone();
        let d = &mut self.drivers[i];
        d.start_lane_change(net, target, to_left);
        if mandatory {
            d.route.extend_from_slice(&old_route[1..]);
        } else {
            // Keep the planned turn if the new lane offers it.
            let turn = old_route.get(1).and_then(|&c| match net.lanes[c].kind {
                LaneKind::Connector { turn, .. } => Some(turn),
                _ => None,
            });
            if let Some(c) = turn.and_then(|t| net.connector(target, t)) {
                d.route.push(c);
            }
            d.extend_route(net, rng);
        }
    }

    fn spawn_entries(&mut self, rng: &mut Rng) {
        let net = self.net;
        for l in 0..net.lanes.len() {
            let LaneKind::Road {
                from_boundary: true,
                ..
            } = net.lanes[l].kind
            else {
                continue;
            };
            if self.drivers.iter().filter(|d| d.alive).count() >= self.cfg.max_vehicles {
                return;
            }
            if !rng.chance(self.cfg.entry_rate * self.cfg.density * DT) {
                continue;
            }
            let first = self.occupancy[l]
                .first()
                .map(|&(s, j)| (s, self.drivers[j].v));
            if first.is_some_and(|(s, _)| s < 25.0) {
                continue;
            }
            let mut d = Driver::new(ObjectType::Vehicle, l, 0.0, rng, net);
            let v0 = d.v0(net, l);
            d.v = first.map_or(v0 * 0.9, |(s, v)| (v + (s - 25.0) * 0.1).min(v0 * 0.9));
            d.last_pos = d.pos - V2::from_angle(d.heading) * (d.v * DT);
            self.drivers.push(d);
        }
    }

    /// Advances the world by one step.
    pub fn step(&mut self, rng: &mut Rng) {
        let net = self.net;
        self.rebuild_occupancy();
        // Pedestrians first: they see the signal and the vehicles on their crosswalk.
        for k in 0..self.peds.len() {
            let allowed = match self.peds[k].crossing {
                Some((_, cw, _)) => self.crossing_allowed(cw),
                None => true,
            };
            let p = &mut self.peds[k];
            p.last_pos = p.pos;
            p.step(DT, self.t, allowed);
        }
        let n = self.drivers.len();
        let mut acc = vec![0.0; n];
        for (i, a) in acc.iter_mut().enumerate() {
            if self.drivers[i].alive {
                *a = self.acceleration(i, rng);
            }
        }
        for (i, &a) in acc.iter().enumerate() {
            let d = &mut self.drivers[i];
            if !d.alive {
                continue;
            }
            d.last_pos = d.pos;
            let v_new = (d.v + a * DT).max(0.0);
            let ds = v_new * DT;
            d.v = v_new;
            d.s += ds;
            d.advance_lateral(ds);
            d.lc_cooldown -= DT;
            // Move on to the next lane(s) of the route, or leave the scene.
            while d.s > net.lanes[d.route[0]].path.length() {
                d.s -= net.lanes[d.route[0]].path.length();
                if d.route.len() == 1 {
                    d.alive = false;
                    break;
                }
                if !net.lanes[d.route[0]].exits.contains(&d.route[1]) {
                    // Reached the end of a lane that does not lead to the planned one (a lane change
                    // that never happened): take one of this lane's exits instead.
                    d.route.truncate(1);
                    d.extend_route(net, rng);
                    if d.route.len() == 1 {
                        d.alive = false;
                        break;
                    }
                }
                d.route.remove(0);
                d.lc_origin = None;
                if let LaneKind::Road { .. } = net.lanes[d.route[0]].kind {
                    d.committed = false;
                    d.stopped_at_sign = false;
                    d.stop_wait = 0.0;
                }
            }
            if d.alive {
                if d.route.len() < 3 {
                    d.extend_route(net, rng);
                }
                d.update_pose(net);
            }
        }
        self.rebuild_occupancy();
        for i in 0..n {
            if self.drivers[i].alive {
                self.maybe_change_lane(i, rng);
            }
        }
        self.rebuild_occupancy();
        self.spawn_entries(rng);
        self.t += DT;
    }

    /// May a pedestrian step onto crosswalk `cw`? At signals: when the crossed road has red; elsewhere
    /// (and always) when no vehicle is on or committed to a connector through it.
    fn crossing_allowed(&self, cw: usize) -> bool {
        let net = self.net;
        let x = &net.crosswalks[cw];
        let arm = &net.nodes[x.node].arms[x.arm];
        if let Control::Signal(plan) = net.nodes[x.node].control {
            if plan.state(arm.group, self.t) != SignalState::Stop {
                return false;
            }
        }
        !self.drivers.iter().any(|d| {
            d.alive
                && (x.connectors.contains(&d.route[0])
                    || (d.committed && d.route.get(1).is_some_and(|c| x.connectors.contains(c))))
        })
    }

    /// Records every live agent's pose at recorded step `r`.
    pub fn record(&mut self, r: usize) {
        let steps = self.cfg.steps;
        for d in self.drivers.iter_mut().filter(|d| d.alive) {
            let k = *d.track.get_or_insert_with(|| {
                self.records.push(Record {
                    kind: d.kind,
                    length: d.length,
                    width: d.width,
                    height: d.height,
                    parked: false,
                    lane_changes: 0,
                    poses: vec![None; steps],
                });
                self.records.len() - 1
            });
            self.records[k].lane_changes = d.lane_changes;
            self.records[k].poses[r] = Some(Pose {
                pos: d.pos,
                vel: (d.pos - d.last_pos) * (1.0 / DT),
                heading: d.heading,
            });
        }
        for p in self.peds.iter_mut() {
            let k = *p.track.get_or_insert_with(|| {
                self.records.push(Record {
                    kind: ObjectType::Pedestrian,
                    length: p.length,
                    width: p.width,
                    height: p.height,
                    parked: false,
                    lane_changes: 0,
                    poses: vec![None; steps],
                });
                self.records.len() - 1
            });
            self.records[k].poses[r] = Some(Pose {
                pos: p.pos,
                vel: (p.pos - p.last_pos) * (1.0 / DT),
                heading: p.heading,
            });
        }
    }

    /// Runs the warm-up and the recorded steps.
    pub fn run(&mut self, rng: &mut Rng) {
        for _ in 0..self.cfg.warmup_steps {
            self.step(rng);
        }
        for r in 0..self.cfg.steps {
            if r > 0 {
                self.step(rng);
            }
            self.record(r);
        }
    }
}
