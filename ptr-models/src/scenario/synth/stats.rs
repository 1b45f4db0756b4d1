//! Realism statistics over any set of Scenarios (synthetic or real), printed by `ptr synth-stats`:
//! the share of left / right / straight / lane-change / stationary vehicles, speed and acceleration
//! percentiles per agent type, agents and tracks_to_predict per scene, the share of moving vehicle
//! states on a lane, and the agreement of reported velocities with finite differences of positions.
//!
//! Vehicle behaviour uses the command thresholds of DESIGN.md section 5 over each vehicle's valid
//! trajectory (vehicles valid at the current step with at least 30 valid states): stationary when the
//! displacement is < 3 m and the max speed < 2 m/s; otherwise left/right when the heading change
//! exceeds pi/6; otherwise lane change when the end point is > 2.5 m lateral of the start line.

use std::collections::{BTreeMap, HashMap};

use serde::Serialize;

use crate::scenario::types::*;

#[derive(Debug, Clone, Default, Serialize)]
pub struct Summary {
    pub mean: f64,
    pub min: f64,
    pub max: f64,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct Percentiles {
    pub count: usize,
    pub p5: f64,
    pub p50: f64,
    pub p95: f64,
    pub p99: f64,
    pub max: f64,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct SynthStats {
    pub scenarios: usize,
    pub agents_per_scene: Summary,
    pub valid_at_current_per_scene: Summary,
    pub tracks_to_predict_per_scene: Summary,
    pub tracks_to_predict_types: BTreeMap<String, usize>,
    pub vehicles_classified: usize,
    pub vehicle_behaviour: BTreeMap<String, f64>,
    /// Speed (m/s) from the velocity fields of valid states, per type.
    pub speed: BTreeMap<String, Percentiles>,
    /// |dv/dt| (m/s^2) between consecutive valid states, per type.
    pub acceleration: BTreeMap<String, Percentiles>,
    /// Moving (> 1 m/s) vehicle states within 2 m of a lane centre line.
    pub moving_vehicle_states_on_lane: f64,
    /// |(p[t] - p[t-1]) / dt - v[t]| (m/s) over consecutive valid states.
    pub velocity_fd_error: Percentiles,
    pub map_features_per_scene: BTreeMap<String, f64>,
    pub signalised_scene_share: f64,
}

fn summary(v: &[f64]) -> Summary {
    if v.is_empty() {
        return Summary::default();
    }
    Summary {
        mean: v.iter().sum::<f64>() / v.len() as f64,
        min: v.iter().copied().fold(f64::INFINITY, f64::min),
        max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    }
}

pub fn percentiles(mut v: Vec<f64>) -> Percentiles {
    if v.is_empty() {
        return Percentiles::default();
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    Percentiles {
        count: v.len(),
        p5: q(0.05),
        p50: q(0.5),
        p95: q(0.95),
        p99: q(0.99),
        max: *v.last().unwrap(),
    }
}

/// A uniform grid over lane centre-line points for nearest-lane queries.
pub struct LaneIndex {
    cell: f64,
    grid: HashMap<(i64, i64), Vec<(f64, f64)>>,
}

impl LaneIndex {
    pub fn new(s: &Scenario) -> LaneIndex {
        let cell = 4.0;
        let mut grid: HashMap<(i64, i64), Vec<(f64, f64)>> = HashMap::new();
        for l in s.map_features.iter().filter_map(|f| f.as_lane()) {
            // Densify long segments so that point distance approximates line distance.
            for w in l.polyline.windows(2) {
                let (a, b) = (w[0], w[1]);
                let len = (b.x - a.x).hypot(b.y - a.y);
                let n = (len / 0.5).ceil().max(1.0) as usize;
                for k in 0..n {
                    let t = k as f64 / n as f64;
                    let (x, y) = (a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t);
                    grid.entry(((x / cell).floor() as i64, (y / cell).floor() as i64))
                        .or_default()
                        .push((x, y));
                }
            }
            if let Some(p) = l.polyline.last() {
                grid.entry(((p.x / cell).floor() as i64, (p.y / cell).floor() as i64))
                    .or_default()
                    .push((p.x, p.y));
            }
        }
        LaneIndex { cell, grid }
    }

    /// Distance to the nearest lane point, if one is within one grid cell.
    pub fn distance(&self, x: f64, y: f64) -> Option<f64> {
        let (cx, cy) = (
            (x / self.cell).floor() as i64,
            (y / self.cell).floor() as i64,
        );
        let mut best: Option<f64> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for &(px, py) in self.grid.get(&(cx + dx, cy + dy)).into_iter().flatten() {
                    let d = (px - x).hypot(py - y);
                    best = Some(best.map_or(d, |b: f64| b.min(d)));
                }
            }
        }
        best
    }
}

/// The behaviour class of a vehicle track (see module docs), `None` if it is not classified.
pub fn classify_vehicle(s: &Scenario, t: &Track) -> Option<&'static str> {
    if t.object_type != ObjectType::Vehicle
        || t.valid_state(s.current_index()).is_none()
        || t.num_valid() < 30
    {
        return None;
    }
    let valid: Vec<&ObjectState> = t.states.iter().filter(|x| x.valid).collect();
    let (a, b) = (valid[0], valid[valid.len() - 1]);
    let (dx, dy) = (b.center_x - a.center_x, b.center_y - a.center_y);
    let disp = dx.hypot(dy);
    let vmax = valid
        .iter()
        .map(|x| (x.velocity_x as f64).hypot(x.velocity_y as f64))
        .fold(0.0, f64::max);
    if disp < 3.0 && vmax < 2.0 {
        return Some("stationary");
    }
    let dpsi = super::geom::wrap_angle(b.heading as f64 - a.heading as f64);
    let frac = std::f64::consts::FRAC_PI_6;
    if dpsi > frac {
        return Some("left");
    }
    if dpsi < -frac {
        return Some("right");
    }
    let h = a.heading as f64;
    let lat = -dx * h.sin() + dy * h.cos();
    Some(if lat.abs() > 2.5 {
        "lane_change"
    } else {
        "straight"
    })
}

pub fn synth_stats(scenarios: &[Scenario]) -> SynthStats {
    let mut st = SynthStats {
        scenarios: scenarios.len(),
        ..Default::default()
    };
    let (mut agents, mut cur, mut ttp) = (Vec::new(), Vec::new(), Vec::new());
    let mut classes: BTreeMap<String, usize> = BTreeMap::new();
    let mut speeds: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut accels: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut fd_err = Vec::new();
    let (mut on, mut moving) = (0usize, 0usize);
    let mut features: BTreeMap<String, f64> = BTreeMap::new();
    let mut signalised = 0usize;
    for s in scenarios {
        agents.push(s.tracks.len() as f64);
        let ci = s.current_index();
        cur.push(
            s.tracks
                .iter()
                .filter(|t| t.valid_state(ci).is_some())
                .count() as f64,
        );
        ttp.push(s.tracks_to_predict.len() as f64);
        for (_, t, _) in s.predicted_tracks() {
            *st.tracks_to_predict_types
                .entry((t.object_type as i32).to_string())
                .or_default() += 1;
        }
        for f in s.map_features.iter().filter_map(|f| f.kind_name()) {
            *features.entry(f.to_string()).or_default() += 1.0;
        }
        if s.dynamic_map_states
            .iter()
            .any(|d| !d.lane_states.is_empty())
        {
            signalised += 1;
        }
        let index = LaneIndex::new(s);
        let dts: Vec<f64> = s
            .timestamps_seconds
            .windows(2)
            .map(|w| w[1] - w[0])
            .collect();
        for t in &s.tracks {
            if let Some(c) = classify_vehicle(s, t) {
                *classes.entry(c.to_string()).or_default() += 1;
                st.vehicles_classified += 1;
            }
            let key = t.object_type.proto_name().to_string();
            for (k, x) in t.states.iter().enumerate().filter(|(_, x)| x.valid) {
                let v = (x.velocity_x as f64).hypot(x.velocity_y as f64);
                speeds.entry(key.clone()).or_default().push(v);
                if t.object_type == ObjectType::Vehicle && v > 1.0 {
                    moving += 1;
                    if index
                        .distance(x.center_x, x.center_y)
                        .is_some_and(|d| d < 2.0)
                    {
                        on += 1;
                    }
                }
                if k > 0 && t.states[k - 1].valid {
                    let p = &t.states[k - 1];
                    let dt = dts.get(k - 1).copied().unwrap_or(0.1).max(1e-3);
                    let ax = (x.velocity_x - p.velocity_x) as f64 / dt;
                    let ay = (x.velocity_y - p.velocity_y) as f64 / dt;
                    accels.entry(key.clone()).or_default().push(ax.hypot(ay));
                    let fx = (x.center_x - p.center_x) / dt - x.velocity_x as f64;
                    let fy = (x.center_y - p.center_y) / dt - x.velocity_y as f64;
                    fd_err.push(fx.hypot(fy));
                }
            }
        }
    }
    st.agents_per_scene = summary(&agents);
    st.valid_at_current_per_scene = summary(&cur);
    st.tracks_to_predict_per_scene = summary(&ttp);
    let total = st.vehicles_classified.max(1) as f64;
    for c in ["left", "right", "straight", "lane_change", "stationary"] {
        st.vehicle_behaviour
            .insert(c.to_string(), *classes.get(c).unwrap_or(&0) as f64 / total);
    }
    st.speed = speeds
        .into_iter()
        .map(|(k, v)| (k, percentiles(v)))
        .collect();
    st.acceleration = accels
        .into_iter()
        .map(|(k, v)| (k, percentiles(v)))
        .collect();
    st.moving_vehicle_states_on_lane = on as f64 / moving.max(1) as f64;
    st.velocity_fd_error = percentiles(fd_err);
    let n = scenarios.len().max(1) as f64;
    st.map_features_per_scene = features.into_iter().map(|(k, v)| (k, v / n)).collect();
    st.signalised_scene_share = signalised as f64 / n;
    st
}
