//! The GameFormer/DIPP ego-centric open-loop planning sample (`reference/gameformer_dipp.md` section 1,
//! GameFormer column): the SDC and its 10 nearest neighbours, 11 history steps, 50 future steps, per-agent
//! lanes (6 x 100 points x 16 features) and crosswalks (4 x 100 x 3), all in the SDC's frame at step `t`.
//!
//! Conventions kept from the reference: ego row `[x, y, heading, vx, vy, L, W, H, 0]`, neighbour rows with
//! the WOMD type in column 8; neighbours are the tracks valid at `t` nearest to the SDC (no radius or type
//! filter); neighbour history imputation backwards from a valid step (`x_i = x_{i+1} - vx * 0.1`, heading
//! and velocity copied, sizes 0); headings wrapped; zero padding. Unlike the reference, every array has an
//! explicit validity mask (the reference treats `x == 0` as invalid). Lanes: current lanes within 3.5 m
//! (pedestrians 5 m), growing by that step up to 50 m; depth-first along exit lanes to 200 points; left and
//! right neighbours covering the current point with their own search; duplicate and subset sequences
//! dropped; the first 6, each capped at 200 points and taken with stride 2 (100 points). The reference
//! line (`ref_line`) is not built: the GameFormer model does not read it.
//!
//! `PlanningConfig::official()` instead reproduces the official GameFormer pipeline value for value,
//! quirks included (`planning_official.rs`; equal to the GameFormer fixture's `input.*` bit for bit).

use serde::{Deserialize, Serialize};

use crate::scenario::{MapFeatureKind, ObjectType, Scenario};

use super::array::Array;
use super::commands::{command_from_future, Command, CommandConfig, FutureState};
use super::error::FeatureError;
use super::frame::wrap_angle;
use super::lane_graph::LaneGraph;
use super::planning_official::official_arrays;

pub const AGENT_DIM: usize = 9;
pub const LANE_DIM: usize = 16;
pub const FUTURE_DIM: usize = 5;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PlanningConfig {
    pub num_neighbors: usize,
    pub history: usize,
    pub future: usize,
    pub lanes_per_agent: usize,
    pub lane_points: usize,
    pub crosswalks_per_agent: usize,
    pub crosswalk_points: usize,
    /// Commands of the ego plan (for PTR planning), from the ego's logged future.
    pub commands: CommandConfig,
    /// The official GameFormer pipeline value for value, quirks included
    /// (`planning_official.rs`); `false` is this module's own cleaner variant.
    pub official: bool,
}

impl Default for PlanningConfig {
    fn default() -> Self {
        Self {
            num_neighbors: 10,
            history: 11,
            future: 50,
            lanes_per_agent: 6,
            lane_points: 100,
            crosswalks_per_agent: 4,
            crosswalk_points: 100,
            commands: CommandConfig::default(),
            official: false,
        }
    }
}

impl PlanningConfig {
    /// The official GameFormer open-loop inputs (`input.*` of the GameFormer fixture).
    pub fn official() -> Self {
        Self {
            official: true,
            ..Self::default()
        }
    }
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PlanningSample {
    pub scenario_id: String,
    /// Current step `t`.
    pub timestep: usize,
    /// SDC pose at `t` (world): the frame.
    pub origin: [f64; 3],
    /// `[H, 9]`, mask `[H]`
    pub ego: Array,
    pub ego_mask: Array,
    /// `[10, H, 9]`, mask `[10, H]` (valid or imputed)
    pub neighbors: Array,
    pub neighbors_mask: Array,
    /// Track index of row 0 (the SDC) and rows 1..=10 (None: padding).
    pub track_indices: Vec<Option<usize>>,
    /// `[11, 6, 100, 16]`, mask `[11, 6, 100]`
    pub map_lanes: Array,
    pub map_lanes_mask: Array,
    /// `[11, 4, 100, 3]`, mask `[11, 4, 100]`
    pub map_crosswalks: Array,
    pub map_crosswalks_mask: Array,
    /// `[11, F, 5]` `[x, y, heading, vx, vy]`, mask `[11, F]`
    pub gt_future_states: Array,
    pub gt_future_mask: Array,
    /// The ego's command from its logged future over the horizon.
    pub ego_command: Command,
}

/// Ego frame transform (f64).
#[derive(Debug, Clone, Copy)]
struct EgoFrame {
    x: f64,
    y: f64,
    h: f64,
    c: f64,
    s: f64,
}

impl EgoFrame {
    fn new(x: f64, y: f64, h: f64) -> Self {
        Self {
            x,
            y,
            h,
            c: h.cos(),
            s: h.sin(),
        }
    }
    fn pt(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.x, y - self.y);
        (dx * self.c + dy * self.s, dy * self.c - dx * self.s)
    }
    fn vel(&self, vx: f64, vy: f64) -> (f64, f64) {
        (vx * self.c + vy * self.s, vy * self.c - vx * self.s)
    }
    fn heading(&self, h: f64) -> f64 {
        wrap_angle(h - self.h)
    }
}

/// Agent `row`'s logged future `[F, 5]` of `gt` (`[N, F, 5]`, validity `mask [N, F]`) as the
/// command rule reads it (the sample's ego frame).
pub fn future_states(gt: &Array, mask: &Array, row: usize) -> Vec<FutureState> {
    (0..gt.shape[1])
        .map(|k| {
            let g = gt.slice(&[row, k]);
            FutureState {
                x: g[0] as f64,
                y: g[1] as f64,
                heading: g[2] as f64,
                vx: g[3] as f64,
                vy: g[4] as f64,
                valid: mask.get(&[row, k]) > 0.0,
            }
        })
        .collect()
}

/// The planning sample at step `t` (the reference uses `t in range(10, len - 50, 5)`).
pub fn build_planning_sample(
    scenario: &Scenario,
    t: usize,
    cfg: &PlanningConfig,
) -> Result<PlanningSample, FeatureError> {
    let sid = || scenario.scenario_id.clone();
    let nt = scenario.tracks.len();
    let num_states = scenario
        .tracks
        .first()
        .map(|tr| tr.states.len())
        .unwrap_or(0);
    if t + 1 < cfg.history || t >= num_states {
        return Err(FeatureError::TimeRange {
            scenario: sid(),
            current: t as i64,
            needed: cfg.history,
            future: cfg.future,
            len: num_states,
        });
    }
    let sdc = scenario.sdc_track_index;
    if sdc < 0 || sdc as usize >= nt {
        return Err(FeatureError::TrackIndex {
            scenario: sid(),
            field: "sdc_track_index",
            index: sdc as i64,
            num_tracks: nt,
        });
    }
    let sdc = sdc as usize;
    for (ti, tr) in scenario.tracks.iter().enumerate() {
        if tr.states.len() != num_states {
            return Err(FeatureError::TrackLength {
                scenario: sid(),
                track: ti,
                len: tr.states.len(),
                expected: num_states,
            });
        }
    }
    let e = &scenario.tracks[sdc].states[t];
    if !e.valid {
        return Err(FeatureError::CenterNotValid {
            scenario: sid(),
            track: sdc,
            id: scenario.tracks[sdc].id,
        });
    }
    if cfg.official {
        return Ok(official_sample(scenario, t, sdc, cfg));
    }
    let fr = EgoFrame::new(e.center_x, e.center_y, e.heading as f64);

    // neighbours: valid at t, nearest to the SDC
    let mut cand: Vec<(f64, usize)> = (0..nt)
        .filter(|&i| i != sdc && scenario.tracks[i].states[t].valid)
        .map(|i| {
            let s = &scenario.tracks[i].states[t];
            ((s.center_x - e.center_x).hypot(s.center_y - e.center_y), i)
        })
        .collect();
    cand.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut rows: Vec<Option<usize>> = vec![Some(sdc)];
    rows.extend(cand.iter().take(cfg.num_neighbors).map(|c| Some(c.1)));
    rows.resize(cfg.num_neighbors + 1, None);

    let h = cfg.history;
    let hist0 = t + 1 - h;
    let mut agents = Array::zeros(&[rows.len(), h, AGENT_DIM]);
    let mut agents_mask = Array::zeros(&[rows.len(), h]);
    for (r, ti) in rows.iter().enumerate() {
        let Some(ti) = *ti else { continue };
        let tr = &scenario.tracks[ti];
        // world-frame rows [x, y, heading, vx, vy, l, w, h] with validity; imputation for neighbours
        let mut w: Vec<Option<[f64; 8]>> = (hist0..=t)
            .map(|k| {
                let s = &tr.states[k];
                s.valid.then_some([
                    s.center_x,
                    s.center_y,
                    s.heading as f64,
                    s.velocity_x as f64,
                    s.velocity_y as f64,
                    s.length as f64,
                    s.width as f64,
                    s.height as f64,
                ])
            })
            .collect();
        if r > 0 {
            for k in (0..h - 1).rev() {
                if w[k].is_none() {
                    if let Some(n) = w[k + 1] {
                        w[k] = Some([
                            n[0] - n[3] * 0.1,
                            n[1] - n[4] * 0.1,
                            n[2],
                            n[3],
                            n[4],
                            0.0,
                            0.0,
                            0.0,
                        ]);
                    }
                }
            }
        }
        let ty = if r == 0 {
            0.0
        } else {
            tr.object_type as i32 as f32
        };
        for (k, row) in w.iter().enumerate() {
            let Some(v) = row else { continue };
            let (x, y) = fr.pt(v[0], v[1]);
            let (vx, vy) = fr.vel(v[3], v[4]);
            let o = agents.slice_mut(&[r, k]);
            o.copy_from_slice(&[
                x as f32,
                y as f32,
                fr.heading(v[2]) as f32,
                vx as f32,
                vy as f32,
                v[5] as f32,
                v[6] as f32,
                v[7] as f32,
                ty,
            ]);
            agents_mask.set(&[r, k], 1.0);
        }
    }
    let na = rows.len();
    let split = |a: &Array, inner: &[usize]| -> (Array, Array) {
        let n0: usize = inner.iter().product();
        let ego = Array::from_vec(a.data[..n0].to_vec(), inner);
        let mut shape = vec![na - 1];
        shape.extend_from_slice(inner);
        (ego, Array::from_vec(a.data[n0..].to_vec(), &shape))
    };
    let (ego, neighbors) = split(&agents, &[h, AGENT_DIM]);
    let (ego_mask, neighbors_mask) = split(&agents_mask, &[h]);

    // GT futures
    let f = cfg.future;
    let mut gt = Array::zeros(&[na, f, FUTURE_DIM]);
    let mut gt_mask = Array::zeros(&[na, f]);
    for (r, ti) in rows.iter().enumerate() {
        let Some(ti) = *ti else { continue };
        for k in 0..f {
            let Some(s) = scenario.tracks[ti]
                .states
                .get(t + 1 + k)
                .filter(|s| s.valid)
            else {
                continue;
            };
            let (x, y) = fr.pt(s.center_x, s.center_y);
            let (vx, vy) = fr.vel(s.velocity_x as f64, s.velocity_y as f64);
            gt.slice_mut(&[r, k]).copy_from_slice(&[
                x as f32,
                y as f32,
                fr.heading(s.heading as f64) as f32,
                vx as f32,
                vy as f32,
            ]);
            gt_mask.set(&[r, k], 1.0);
        }
    }
    let fut = future_states(&gt, &gt_mask, 0);
    let ego_command = command_from_future(
        &cfg.commands,
        ObjectType::Vehicle,
        (0.0, 0.0, 0.0),
        &fut,
        false,
    );

    // map per agent
    let graph = LaneGraph::new(scenario);
    let ctx = MapContext::new(scenario, &graph, t);
    let mut lanes = Array::zeros(&[na, cfg.lanes_per_agent, cfg.lane_points, LANE_DIM]);
    let mut lanes_mask = Array::zeros(&[na, cfg.lanes_per_agent, cfg.lane_points]);
    let mut cws = Array::zeros(&[na, cfg.crosswalks_per_agent, cfg.crosswalk_points, 3]);
    let mut cws_mask = Array::zeros(&[na, cfg.crosswalks_per_agent, cfg.crosswalk_points]);
    for (r, ti) in rows.iter().enumerate() {
        let Some(ti) = *ti else { continue };
        let s = &scenario.tracks[ti].states[t];
        let ty = if r == 0 {
            ObjectType::Vehicle
        } else {
            scenario.tracks[ti].object_type
        };
        let seqs = ctx.lane_sequences(s.center_x, s.center_y, ty, cfg);
        for (li, seq) in seqs.iter().enumerate() {
            for (k, p) in seq.iter().step_by(2).take(cfg.lane_points).enumerate() {
                lanes
                    .slice_mut(&[r, li, k])
                    .copy_from_slice(&ctx.lane_point_features(p, &fr));
                lanes_mask.set(&[r, li, k], 1.0);
            }
        }
        let polys = crosswalks_ahead(
            scenario,
            (s.center_x, s.center_y, s.heading as f64),
            cfg.crosswalks_per_agent,
        );
        for (ci, poly) in polys.iter().enumerate() {
            for (k, &(x, y, hh)) in resample_closed(poly, cfg.crosswalk_points)
                .iter()
                .enumerate()
            {
                let (lx, ly) = fr.pt(x, y);
                cws.slice_mut(&[r, ci, k]).copy_from_slice(&[
                    lx as f32,
                    ly as f32,
                    fr.heading(hh) as f32,
                ]);
                cws_mask.set(&[r, ci, k], 1.0);
            }
        }
    }
    Ok(PlanningSample {
        scenario_id: sid(),
        timestep: t,
        origin: [e.center_x, e.center_y, e.heading as f64],
        ego,
        ego_mask,
        neighbors,
        neighbors_mask,
        track_indices: rows,
        map_lanes: lanes,
        map_lanes_mask: lanes_mask,
        map_crosswalks: cws,
        map_crosswalks_mask: cws_mask,
        gt_future_states: gt,
        gt_future_mask: gt_mask,
        ego_command,
    })
}

/// The sample of the official pipeline; masks as its consumers read the arrays (x != 0), the ego
/// rows (history and GT) always valid.
fn official_sample(
    scenario: &Scenario,
    t: usize,
    sdc: usize,
    cfg: &PlanningConfig,
) -> PlanningSample {
    let o = official_arrays(scenario, t, sdc, cfg);
    let (h, na) = (cfg.history, cfg.num_neighbors + 1);
    let nonzero = |a: &Array, stride: usize, shape: &[usize]| {
        Array::from_vec(
            a.data
                .chunks_exact(stride)
                .map(|r| f32::from(r[0] != 0.0))
                .collect(),
            shape,
        )
    };
    let n0 = h * AGENT_DIM;
    let ego = Array::from_vec(o.agents.data[..n0].to_vec(), &[h, AGENT_DIM]);
    let neighbors = Array::from_vec(o.agents.data[n0..].to_vec(), &[na - 1, h, AGENT_DIM]);
    let mut gt_mask = nonzero(&o.gt, FUTURE_DIM, &[na, cfg.future]);
    gt_mask.data[..cfg.future].fill(1.0);
    let fut: Vec<FutureState> = (0..cfg.future)
        .map(|k| {
            let g = o.gt.slice(&[0, k]);
            FutureState {
                x: g[0] as f64,
                y: g[1] as f64,
                heading: g[2] as f64,
                vx: g[3] as f64,
                vy: g[4] as f64,
                valid: true,
            }
        })
        .collect();
    let ego_command = command_from_future(
        &cfg.commands,
        ObjectType::Vehicle,
        (0.0, 0.0, 0.0),
        &fut,
        false,
    );
    let (l, c) = (cfg.lanes_per_agent, cfg.crosswalks_per_agent);
    PlanningSample {
        scenario_id: scenario.scenario_id.clone(),
        timestep: t,
        origin: o.origin.map(f64::from),
        ego_mask: Array::from_vec(vec![1.0; h], &[h]),
        neighbors_mask: nonzero(&neighbors, AGENT_DIM, &[na - 1, h]),
        ego,
        neighbors,
        track_indices: o.rows,
        map_lanes_mask: nonzero(&o.map_lanes, LANE_DIM, &[na, l, cfg.lane_points]),
        map_lanes: o.map_lanes,
        map_crosswalks_mask: nonzero(&o.map_crosswalks, 3, &[na, c, cfg.crosswalk_points]),
        map_crosswalks: o.map_crosswalks,
        gt_future_states: o.gt,
        gt_future_mask: gt_mask,
        ego_command,
    }
}

/// A lane point reference: (lane index in the graph, point index).
type LanePt = (usize, usize);

struct MapContext<'g, 'a> {
    scenario: &'a Scenario,
    graph: &'g LaneGraph<'a>,
    /// Signal state per lane index at `t` (propagated to entry lanes of signalled lanes).
    signal: Vec<i32>,
    stop_sign: Vec<bool>,
}

impl<'g, 'a> MapContext<'g, 'a> {
    fn new(scenario: &'a Scenario, graph: &'g LaneGraph<'a>, t: usize) -> Self {
        let n = graph.lanes.len();
        let mut signal = vec![0; n];
        if let Some(d) = scenario.dynamic_map_states.get(t) {
            for ls in &d.lane_states {
                if let Some(i) = graph.get(ls.lane) {
                    signal[i] = ls.state as i32;
                    for &en in &graph.lanes[i].lane.entry_lanes {
                        if let Some(j) = graph.get(en) {
                            if signal[j] == 0 {
                                signal[j] = ls.state as i32;
                            }
                        }
                    }
                }
            }
        }
        let mut stop_sign = vec![false; n];
        for f in &scenario.map_features {
            if let Some(MapFeatureKind::StopSign { lanes, .. }) = &f.kind {
                for id in lanes {
                    if let Some(i) = graph.get(*id) {
                        stop_sign[i] = true;
                    }
                }
            }
        }
        Self {
            scenario,
            graph,
            signal,
            stop_sign,
        }
    }

    /// Lane sequences (as point lists, up to 200 points each) of an agent at `(x, y)`.
    fn lane_sequences(
        &self,
        x: f64,
        y: f64,
        ty: ObjectType,
        cfg: &PlanningConfig,
    ) -> Vec<Vec<LanePt>> {
        let step = if ty == ObjectType::Pedestrian {
            5.0
        } else {
            3.5
        };
        let mut radius = step;
        let mut current: Vec<LanePt> = Vec::new();
        while current.is_empty() && radius <= 50.0 + 1e-9 {
            // Squared distances: `hypot` per map point was a hot spot of the features.
            let r2 = radius * radius;
            for (li, l) in self.graph.lanes.iter().enumerate() {
                let near = |p: &(f64, f64)| (p.0 - x).powi(2) + (p.1 - y).powi(2) <= r2;
                if let Some(k) = l.xy.iter().position(near) {
                    current.push((li, k));
                }
            }
            radius += step;
        }
        let cap = 2 * cfg.lane_points; // 200 points
        let mut seqs: Vec<Vec<LanePt>> = Vec::new();
        for &(li, k) in &current {
            self.dfs(&mut seqs, vec![], li, k, cap);
            if ty != ObjectType::Pedestrian {
                let l = self.graph.lanes[li].lane;
                for nb in l.left_neighbors.iter().chain(&l.right_neighbors) {
                    let (ss, se) = (
                        nb.self_start_index.max(0) as usize,
                        nb.self_end_index.max(0) as usize,
                    );
                    if k < ss || k > se {
                        continue;
                    }
                    let Some(ni) = self.graph.get(nb.feature_id) else {
                        continue;
                    };
                    let span = (se - ss).max(1) as f64;
                    let (ns, ne) = (
                        nb.neighbor_start_index.max(0) as f64,
                        nb.neighbor_end_index.max(0) as f64,
                    );
                    let nk = ((ns + (k - ss) as f64 / span * (ne - ns)).round() as usize)
                        .min(self.graph.lanes[ni].len() - 1);
                    self.dfs(&mut seqs, vec![], ni, nk, cap);
                }
            }
        }
        // drop sequences whose tail equals another or that are a subset of another
        let mut keep: Vec<Vec<LanePt>> = Vec::new();
        'outer: for (i, s) in seqs.iter().enumerate() {
            for (j, o) in seqs.iter().enumerate() {
                if i == j {
                    continue;
                }
                let tail_eq = s.len() > 1 && s[1..] == o[..];
                let subset = (s.len() < o.len() || (s.len() == o.len() && j < i))
                    && s.iter().all(|p| o.contains(p));
                if tail_eq || subset {
                    continue 'outer;
                }
            }
            keep.push(s.clone());
        }
        keep.truncate(cfg.lanes_per_agent);
        keep
    }

    fn dfs(
        &self,
        out: &mut Vec<Vec<LanePt>>,
        mut prefix: Vec<LanePt>,
        li: usize,
        from: usize,
        cap: usize,
    ) {
        let l = &self.graph.lanes[li];
        for k in from..l.len() {
            if prefix.len() >= cap {
                break;
            }
            prefix.push((li, k));
        }
        let exits: Vec<usize> = self
            .graph
            .exits(li)
            .filter(|e| !prefix.iter().any(|p| p.0 == *e))
            .collect();
        if prefix.len() >= cap || exits.is_empty() || out.len() > 64 {
            out.push(prefix);
            return;
        }
        for e in exits {
            self.dfs(out, prefix.clone(), e, 0, cap);
        }
    }

    fn lane_point_features(&self, &(li, k): &LanePt, fr: &EgoFrame) -> [f32; LANE_DIM] {
        let l = &self.graph.lanes[li];
        let (x, y) = fr.pt(l.xy[k].0, l.xy[k].1);
        let mut o = [0.0f32; LANE_DIM];
        o[0] = x as f32;
        o[1] = y as f32;
        o[2] = fr.heading(l.heading[k]) as f32;
        for (side, bounds) in [
            (0usize, &l.lane.left_boundaries),
            (1, &l.lane.right_boundaries),
        ] {
            let Some(b) = bounds.iter().find(|b| {
                (b.lane_start_index as i64..=b.lane_end_index as i64).contains(&(k as i64))
            }) else {
                continue;
            };
            let Some((pts, edge_type)) = self.boundary(b.boundary_feature_id) else {
                continue;
            };
            if let Some((j, _)) = pts
                .iter()
                .enumerate()
                // Squared distance: the same nearest point without a `hypot` per point.
                .map(|(j, p)| (j, (p.0 - l.xy[k].0).powi(2) + (p.1 - l.xy[k].1).powi(2)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
            {
                let (bx, by) = fr.pt(pts[j].0, pts[j].1);
                let (a, c) = if j + 1 < pts.len() {
                    (j, j + 1)
                } else if j > 0 {
                    (j - 1, j)
                } else {
                    (j, j)
                };
                let bh = (pts[c].1 - pts[a].1).atan2(pts[c].0 - pts[a].0);
                o[3 + 3 * side] = bx as f32;
                o[4 + 3 * side] = by as f32;
                o[5 + 3 * side] = fr.heading(bh) as f32;
            }
            let bt = b.boundary_type as i32;
            o[11 + side] = if bt != 0 {
                bt as f32
            } else {
                edge_type.map(|e| e + 8).unwrap_or(0) as f32
            };
        }
        o[9] = (l.lane.speed_limit_mph / 2.237) as f32;
        o[10] = l.lane.lane_type as i32 as f32;
        o[13] = self.signal[li] as f32;
        o[14] = l.lane.interpolating as u8 as f32;
        o[15] = self.stop_sign[li] as u8 as f32;
        o
    }

    /// Points of a boundary feature and, for road edges, the edge type.
    fn boundary(&self, id: i64) -> Option<(Vec<(f64, f64)>, Option<i32>)> {
        let f = self.scenario.map_features.iter().find(|f| f.id == id)?;
        match &f.kind {
            Some(MapFeatureKind::RoadLine { polyline, .. }) => {
                Some((polyline.iter().map(|p| (p.x, p.y)).collect(), None))
            }
            Some(MapFeatureKind::RoadEdge {
                polyline,
                edge_type,
            }) => Some((
                polyline.iter().map(|p| (p.x, p.y)).collect(),
                Some(*edge_type as i32),
            )),
            _ => None,
        }
    }
}

/// Crosswalk polygons intersecting the trapezoid (0,-5), (50,-20), (50,20), (0,5) in the agent frame,
/// in map order, up to `max`.
fn crosswalks_ahead(
    scenario: &Scenario,
    pose: (f64, f64, f64),
    max: usize,
) -> Vec<Vec<(f64, f64)>> {
    let (c, s) = (pose.2.cos(), pose.2.sin());
    let region: Vec<(f64, f64)> = [(0.0, -5.0), (50.0, -20.0), (50.0, 20.0), (0.0, 5.0)]
        .iter()
        .map(|&(a, b)| (pose.0 + a * c - b * s, pose.1 + a * s + b * c))
        .collect();
    let mut out = Vec::new();
    for f in &scenario.map_features {
        if out.len() >= max {
            break;
        }
        if let Some(MapFeatureKind::Crosswalk { polygon }) = &f.kind {
            let poly: Vec<(f64, f64)> = polygon.iter().map(|p| (p.x, p.y)).collect();
            if poly.len() >= 3 && polygons_intersect(&poly, &region) {
                out.push(poly);
            }
        }
    }
    out
}

fn point_in_polygon(p: (f64, f64), poly: &[(f64, f64)]) -> bool {
    let mut inside = false;
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if (a.1 > p.1) != (b.1 > p.1) && p.0 < (b.0 - a.0) * (p.1 - a.1) / (b.1 - a.1) + a.0 {
            inside = !inside;
        }
    }
    inside
}

fn segments_cross(a: (f64, f64), b: (f64, f64), c: (f64, f64), d: (f64, f64)) -> bool {
    let cr = |o: (f64, f64), p: (f64, f64), q: (f64, f64)| {
        (p.0 - o.0) * (q.1 - o.1) - (p.1 - o.1) * (q.0 - o.0)
    };
    let (d1, d2, d3, d4) = (cr(c, d, a), cr(c, d, b), cr(a, b, c), cr(a, b, d));
    (d1 > 0.0) != (d2 > 0.0) && (d3 > 0.0) != (d4 > 0.0)
}

pub(super) fn polygons_intersect(p: &[(f64, f64)], q: &[(f64, f64)]) -> bool {
    if p.iter().any(|&v| point_in_polygon(v, q)) || q.iter().any(|&v| point_in_polygon(v, p)) {
        return true;
    }
    for i in 0..p.len() {
        for j in 0..q.len() {
            if segments_cross(p[i], p[(i + 1) % p.len()], q[j], q[(j + 1) % q.len()]) {
                return true;
            }
        }
    }
    false
}

/// Closed polygon densified to ~0.5 m (each edge gets `ceil(len) * 2` steps), resampled to `n` points
/// with `idx = floor(linspace(0, len, n, endpoint=False))`; each point `(x, y, heading)`.
fn resample_closed(poly: &[(f64, f64)], n: usize) -> Vec<(f64, f64, f64)> {
    let mut dense = Vec::new();
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let m = (((b.0 - a.0).hypot(b.1 - a.1)).ceil() as usize * 2).max(1);
        for k in 0..m {
            let s = k as f64 / m as f64;
            dense.push((a.0 + (b.0 - a.0) * s, a.1 + (b.1 - a.1) * s));
        }
    }
    dense.push(poly[0]);
    let len = dense.len();
    (0..n)
        .map(|i| {
            let j = ((i as f64) * (len as f64) / n as f64) as usize;
            let (p, q) = if j + 1 < len {
                (dense[j], dense[j + 1])
            } else {
                (dense[j - 1], dense[j])
            };
            (dense[j].0, dense[j].1, (q.1 - p.1).atan2(q.0 - p.0))
        })
        .collect()
}
