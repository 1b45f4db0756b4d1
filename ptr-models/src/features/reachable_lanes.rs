//! PTR's reachable lanes (paper, "Input Representation" and "Reachable Lane Features"; DESIGN.md 5).
//!
//! The paper states only that reachable lanes are the feasible destination lanes, `N_l = 192` of them, and
//! that a command filters them geometrically. Our rule:
//! 1. Start lanes: for vehicles and cyclists, every lane with a segment within `max_start_distance_m`
//!    (3.5 m) of the agent whose heading differs by at most `max_start_heading_rad` (45 deg). The route
//!    starts at the segment's end point ahead of the agent's projection. Pedestrians get none by default.
//! 2. Depth-first search along `exit_lanes`, with at most `max_lane_changes` (1) change to a left/right
//!    neighbour, taken at the start of a lane piece (at the first point the neighbour relation covers),
//!    up to the distance reachable in the horizon with a generous bound:
//!    `min(v T + a_max T^2 / 2, v_max T)`, at least `min_distance_m`.
//! 3. Every route ends where the distance runs out or at a dead end; its command is the heading change
//!    ([`CommandConfig::turn_from_heading_change`]) from the agent's heading to the route point at the
//!    distance covered at constant speed in the horizon (at least `min_command_distance_m`), i.e. the
//!    quantity the agent's own command rule measures (the far end of the generous search would often
//!    turn where the agent never gets).
//! 4. The covered lane points (each with its shortest route distance, and the set of route commands through
//!    it) are cut into 20-point polylines per lane run; with a command given, only points on a route of
//!    that command are kept (Stationary keeps the first `stationary_keep_distance_m`; Unknown / VRU keep
//!    all; when the filter leaves nothing, the unfiltered set is kept if `fallback_unfiltered`); the
//!    `num_lanes` (192) polylines nearest to the agent are kept, ascending by distance.
//!
//! Point features (agent frame, 9): `[x, y, dir_x, dir_y, pre_x, pre_y, s, lane_type_id, speed_limit]`
//! with `s` the distance along the route (m) and the speed limit in m/s; `pre` is the previous point of
//! the polyline (point 0 uses itself, as MTR's map polylines do).

use serde::{Deserialize, Serialize};

use crate::scenario::{ObjectType, Scenario};

use super::array::Array;
use super::commands::{Command, CommandConfig};
use super::frame::{wrap_angle, AgentFrame};
use super::lane_graph::LaneGraph;
use super::polylines::lane_type_id;

/// Point features of a reachable-lane polyline.
pub const LANE_FEATURE_DIM: usize = 9;
const MPH_TO_MPS: f64 = 0.44704;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ReachableLaneConfig {
    pub max_start_distance_m: f64,
    pub max_start_heading_rad: f64,
    pub horizon_s: f64,
    pub max_accel_mps2: f64,
    pub max_speed_mps: f64,
    pub min_distance_m: f64,
    pub max_lane_changes: usize,
    /// Cap on enumerated routes per agent (dense maps).
    pub max_routes: usize,
    /// `N_l`.
    pub num_lanes: usize,
    pub points_per_polyline: usize,
    /// Give pedestrians start lanes (distance only, any heading).
    pub pedestrians: bool,
    /// Polylines are ranked by distance to this agent-frame point.
    pub center_offset: [f64; 2],
    pub stationary_keep_distance_m: f64,
    /// A route's command is its heading change at the distance the agent covers at constant speed in
    /// the horizon (at least this many metres), or at its end when shorter: the same quantity the
    /// agent's own command measures, not the heading at the far (generous) end of the search.
    pub min_command_distance_m: f64,
    /// When a command filter would leave no lane, keep the unfiltered set (a rule mismatch should not
    /// leave an agent without lanes).
    pub fallback_unfiltered: bool,
}

impl Default for ReachableLaneConfig {
    fn default() -> Self {
        Self {
            max_start_distance_m: 3.5,
            max_start_heading_rad: std::f64::consts::FRAC_PI_4,
            horizon_s: 8.0,
            max_accel_mps2: 3.0,
            max_speed_mps: 40.0,
            min_distance_m: 20.0,
            max_lane_changes: 1,
            max_routes: 256,
            num_lanes: 192,
            points_per_polyline: 20,
            pedestrians: false,
            center_offset: [0.0, 0.0],
            stationary_keep_distance_m: 10.0,
            min_command_distance_m: 10.0,
            fallback_unfiltered: true,
        }
    }
}

impl ReachableLaneConfig {
    pub fn reach_distance(&self, speed: f64) -> f64 {
        let t = self.horizon_s;
        (speed * t + 0.5 * self.max_accel_mps2 * t * t)
            .min(self.max_speed_mps * t)
            .max(self.min_distance_m)
    }
}

/// A piece of a route: lane index in the graph and an inclusive point range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Piece {
    pub lane: usize,
    pub from: usize,
    pub to: usize,
    /// Route distance at `from`.
    pub s_from: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    pub pieces: Vec<Piece>,
    pub command: Command,
    pub lane_changes: usize,
}

/// One agent's reachable-lane polylines, `Nl <= num_lanes`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReachableLanes {
    /// `[Nl, P, 9]` agent frame.
    pub polylines: Array,
    /// `[Nl, P]`
    pub mask: Array,
    /// `[Nl, 3]` masked mean of the valid points' (x, y, z), agent frame with z relative to the
    /// agent's (as MTR's map polyline centers): the token position, so the scene encoder's 3-D
    /// k-NN places a lane token where the map polyline over the same points lies.
    pub center: Array,
    /// Lane feature id of each polyline.
    pub lane_ids: Vec<i64>,
    /// World-frame points of each polyline (for pictures).
    pub world: Vec<Vec<(f64, f64)>>,
    /// The routes found (before the command filter).
    pub routes: Vec<Route>,
}

impl ReachableLanes {
    pub fn len(&self) -> usize {
        self.lane_ids.len()
    }
    pub fn is_empty(&self) -> bool {
        self.lane_ids.is_empty()
    }
}

/// Start lanes: `(lane, first point index ahead, distance from the agent's projection to it)`.
pub fn start_lanes(
    graph: &LaneGraph,
    pos: (f64, f64),
    heading: f64,
    object_type: ObjectType,
    cfg: &ReachableLaneConfig,
) -> Vec<(usize, usize, f64)> {
    let use_heading = match object_type {
        ObjectType::Vehicle | ObjectType::Cyclist => true,
        ObjectType::Pedestrian if cfg.pedestrians => false,
        _ => return vec![],
    };
    let mut out = Vec::new();
    for (li, l) in graph.lanes.iter().enumerate() {
        let mut best: Option<(f64, usize, f64)> = None; // (distance, start index, s offset)
        let n = l.len();
        let segs = if n == 1 { 1 } else { n - 1 };
        for i in 0..segs {
            let a = l.xy[i];
            let b = if n == 1 { a } else { l.xy[i + 1] };
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            let len2 = dx * dx + dy * dy;
            let t = if len2 > 0.0 {
                (((pos.0 - a.0) * dx + (pos.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (px, py) = (a.0 + t * dx, a.1 + t * dy);
            let d = (pos.0 - px).hypot(pos.1 - py);
            if d > cfg.max_start_distance_m {
                continue;
            }
            if use_heading && wrap_angle(l.heading[i] - heading).abs() > cfg.max_start_heading_rad {
                continue;
            }
            let (idx, off) = if n == 1 {
                (0, 0.0)
            } else {
                (i + 1, (1.0 - t) * len2.sqrt())
            };
            if best.is_none_or(|b| d < b.0) {
                best = Some((d, idx, off));
            }
        }
        if let Some((_, idx, off)) = best {
            out.push((li, idx, off));
        }
    }
    out
}

struct Search<'g, 'a> {
    graph: &'g LaneGraph<'a>,
    cfg: &'g ReachableLaneConfig,
    cmd_cfg: &'g CommandConfig,
    heading: f64,
    max_d: f64,
    /// Route distance at which a route's heading change decides its command.
    cmd_d: f64,
    routes: Vec<Route>,
}

impl Search<'_, '_> {
    /// Heading of the first route point at route distance >= `d` (the last point if none is).
    fn heading_at(&self, pieces: &[Piece], d: f64) -> f64 {
        for pc in pieces {
            let l = &self.graph.lanes[pc.lane];
            for j in pc.from..=pc.to {
                if pc.s_from + l.cum[j] - l.cum[pc.from] >= d {
                    return l.heading[j];
                }
            }
        }
        let last = pieces.last().expect("route has a piece");
        self.graph.lanes[last.lane].heading[last.to]
    }

    fn dfs(
        &mut self,
        pieces: &mut Vec<Piece>,
        lane: usize,
        from: usize,
        s_from: f64,
        changes: usize,
    ) {
        if self.routes.len() >= self.cfg.max_routes {
            return;
        }
        let l = &self.graph.lanes[lane];
        // lane changes at the start of this piece
        if changes < self.cfg.max_lane_changes {
            let nbs = l.lane.left_neighbors.iter().chain(&l.lane.right_neighbors);
            for nb in nbs {
                let Some(ni) = self.graph.get(nb.feature_id) else {
                    continue;
                };
                if pieces.iter().any(|p| p.lane == ni) {
                    continue;
                }
                let (ss, se) = (
                    nb.self_start_index.max(0) as usize,
                    nb.self_end_index.max(0) as usize,
                );
                let c = from.max(ss);
                if c > se.min(l.len() - 1) {
                    continue;
                }
                let s_c = s_from + l.cum[c] - l.cum[from];
                if s_c > self.max_d {
                    continue;
                }
                let nl = &self.graph.lanes[ni];
                let span = (se - ss).max(1) as f64;
                let (ns, ne) = (
                    nb.neighbor_start_index.max(0) as f64,
                    nb.neighbor_end_index.max(0) as f64,
                );
                let k =
                    ((ns + (c - ss) as f64 / span * (ne - ns)).round() as usize).min(nl.len() - 1);
                let lat = (l.xy[c].0 - nl.xy[k].0).hypot(l.xy[c].1 - nl.xy[k].1);
                pieces.push(Piece {
                    lane,
                    from,
                    to: c,
                    s_from,
                });
                self.dfs(pieces, ni, k, s_c + lat, changes + 1);
                pieces.pop();
            }
        }
        // follow this lane
        let mut to = from;
        while to + 1 < l.len() && s_from + l.cum[to + 1] - l.cum[from] <= self.max_d {
            to += 1;
        }
        pieces.push(Piece {
            lane,
            from,
            to,
            s_from,
        });
        let s_end = s_from + l.cum[to] - l.cum[from];
        let mut extended = false;
        if to + 1 == l.len() {
            let exits: Vec<usize> = self.graph.exits(lane).collect();
            for e in exits {
                if pieces.iter().any(|p| p.lane == e) {
                    continue;
                }
                let el = &self.graph.lanes[e];
                let gap = (l.xy[to].0 - el.xy[0].0).hypot(l.xy[to].1 - el.xy[0].1);
                if s_end + gap > self.max_d {
                    continue;
                }
                extended = true;
                self.dfs(pieces, e, 0, s_end + gap, changes);
            }
        }
        if !extended && self.routes.len() < self.cfg.max_routes {
            let h = self.heading_at(pieces, self.cmd_d);
            let command = self.cmd_cfg.turn_from_heading_change(h - self.heading);
            let lane_changes = pieces
                .windows(2)
                .filter(|w| w[0].to + 1 < self.graph.lanes[w[0].lane].len())
                .count();
            self.routes.push(Route {
                pieces: pieces.clone(),
                command,
                lane_changes,
            });
        }
        pieces.pop();
    }
}

/// Enumerates the routes of an agent at world pose `(pos, heading)` moving at `speed`.
pub fn find_routes(
    graph: &LaneGraph,
    pos: (f64, f64),
    heading: f64,
    speed: f64,
    object_type: ObjectType,
    cfg: &ReachableLaneConfig,
    cmd_cfg: &CommandConfig,
) -> Vec<Route> {
    let mut search = Search {
        graph,
        cfg,
        cmd_cfg,
        heading,
        max_d: cfg.reach_distance(speed),
        cmd_d: (speed * cfg.horizon_s).max(cfg.min_command_distance_m),
        routes: vec![],
    };
    for (lane, from, s0) in start_lanes(graph, pos, heading, object_type, cfg) {
        let mut pieces = Vec::new();
        search.dfs(&mut pieces, lane, from, s0, 0);
    }
    search.routes
}

fn command_bit(c: Command) -> u8 {
    1 << c.index()
}

/// Reachable-lane polylines of track `track` at the current step, filtered by `command` when given.
pub fn reachable_lanes(
    scenario: &Scenario,
    graph: &LaneGraph,
    track: usize,
    command: Option<Command>,
    cfg: &ReachableLaneConfig,
    cmd_cfg: &CommandConfig,
) -> ReachableLanes {
    let cur = scenario.current_time_index.max(0) as usize;
    reachable_lanes_at(scenario, cur, graph, track, command, cfg, cmd_cfg)
}

/// [`reachable_lanes`] at step `cur` instead of the scenario's current step (planning samples at
/// several steps of one scene).
pub fn reachable_lanes_at(
    scenario: &Scenario,
    cur: usize,
    graph: &LaneGraph,
    track: usize,
    command: Option<Command>,
    cfg: &ReachableLaneConfig,
    cmd_cfg: &CommandConfig,
) -> ReachableLanes {
    let Some(st) = scenario
        .tracks
        .get(track)
        .and_then(|t| t.states.get(cur))
        .filter(|s| s.valid)
    else {
        return empty(cfg.points_per_polyline);
    };
    let frame = AgentFrame::new(
        st.center_x as f32,
        st.center_y as f32,
        st.center_z as f32,
        st.heading,
    );
    let speed = (st.velocity_x as f64).hypot(st.velocity_y as f64);
    let ty = scenario.tracks[track].object_type;
    let routes = find_routes(
        graph,
        (st.center_x, st.center_y),
        st.heading as f64,
        speed,
        ty,
        cfg,
        cmd_cfg,
    );
    let mut out = polylines_from_routes(graph, &routes, &frame, command, cfg);
    if out.is_empty() && command.is_some() && cfg.fallback_unfiltered {
        out = polylines_from_routes(graph, &routes, &frame, None, cfg);
    }
    out.routes = routes;
    out
}

fn empty(p: usize) -> ReachableLanes {
    ReachableLanes {
        polylines: Array::zeros(&[0, p, LANE_FEATURE_DIM]),
        mask: Array::zeros(&[0, p]),
        center: Array::zeros(&[0, 3]),
        ..Default::default()
    }
}

/// Covered points per lane (best route distance and command bits), then 20-point polylines.
pub fn polylines_from_routes(
    graph: &LaneGraph,
    routes: &[Route],
    frame: &AgentFrame,
    command: Option<Command>,
    cfg: &ReachableLaneConfig,
) -> ReachableLanes {
    let p = cfg.points_per_polyline.max(1);
    let mut best: Vec<Option<Vec<(f64, u8)>>> = vec![None; graph.lanes.len()];
    for r in routes {
        for pc in &r.pieces {
            let l = &graph.lanes[pc.lane];
            let cov = best[pc.lane].get_or_insert_with(|| vec![(f64::INFINITY, 0u8); l.len()]);
            for (j, c) in cov.iter_mut().enumerate().take(pc.to + 1).skip(pc.from) {
                let s = pc.s_from + l.cum[j] - l.cum[pc.from];
                c.0 = c.0.min(s);
                c.1 |= command_bit(r.command);
            }
        }
    }
    let keep = |s: f64, bits: u8| -> bool {
        if !s.is_finite() {
            return false;
        }
        match command {
            None | Some(Command::Unknown) | Some(Command::Vru) => true,
            Some(Command::Stationary) => s <= cfg.stationary_keep_distance_m,
            Some(c) => bits & command_bit(c) != 0,
        }
    };
    // (distance to the ranking point, features, mask count, lane id, world points, mean rel. z)
    let mut cands: Vec<(f64, Vec<f32>, usize, i64, Vec<(f64, f64)>, f32)> = Vec::new();
    let (ox, oy) = (cfg.center_offset[0] as f32, cfg.center_offset[1] as f32);
    for (li, cov) in best.iter().enumerate() {
        let Some(cov) = cov else { continue };
        let l = &graph.lanes[li];
        let ty = lane_type_id(l.lane.lane_type);
        let vlim = (l.lane.speed_limit_mph * MPH_TO_MPS) as f32;
        let mut j = 0;
        while j < cov.len() {
            if !keep(cov[j].0, cov[j].1) {
                j += 1;
                continue;
            }
            let mut e = j;
            while e < cov.len() && keep(cov[e].0, cov[e].1) {
                e += 1;
            }
            for start in (j..e).step_by(p) {
                let end = (start + p).min(e);
                let mut feat = vec![0.0f32; p * LANE_FEATURE_DIM];
                let mut world = Vec::with_capacity(end - start);
                let (mut sx, mut sy, mut sz) = (0.0f32, 0.0f32, 0.0f32);
                let mut prev = None;
                for (k, q) in (start..end).enumerate() {
                    let (x, y) = frame.to_local(l.xy[q].0 as f32, l.xy[q].1 as f32);
                    let (a, b) = if q > 0 {
                        (q - 1, q)
                    } else if l.len() > 1 {
                        (0, 1)
                    } else {
                        (0, 0)
                    };
                    let (dx, dy) = (l.xy[b].0 - l.xy[a].0, l.xy[b].1 - l.xy[a].1);
                    let n = dx.hypot(dy).max(1e-6);
                    let (ux, uy) = frame.rotate((dx / n) as f32, (dy / n) as f32);
                    let (px, py) = prev.unwrap_or((x, y));
                    feat[k * LANE_FEATURE_DIM..(k + 1) * LANE_FEATURE_DIM].copy_from_slice(&[
                        x,
                        y,
                        ux,
                        uy,
                        px,
                        py,
                        cov[q].0 as f32,
                        ty,
                        vlim,
                    ]);
                    prev = Some((x, y));
                    sx += x;
                    sy += y;
                    sz += l.lane.polyline[q].z as f32 - frame.z;
                    world.push(l.xy[q]);
                }
                let cnt = end - start;
                let (cx, cy) = (sx / cnt as f32, sy / cnt as f32);
                let d = ((cx - ox) as f64).hypot((cy - oy) as f64);
                cands.push((d, feat, cnt, l.id, world, sz / cnt as f32));
            }
            j = e;
        }
    }
    // nearest first; ties by discovery order (stable sort)
    cands.sort_by(|a, b| a.0.total_cmp(&b.0));
    cands.truncate(cfg.num_lanes);
    let nl = cands.len();
    let mut out = empty(p);
    out.polylines = Array::zeros(&[nl, p, LANE_FEATURE_DIM]);
    out.mask = Array::zeros(&[nl, p]);
    out.center = Array::zeros(&[nl, 3]);
    for (i, (_, feat, cnt, id, world, cz)) in cands.into_iter().enumerate() {
        out.polylines.slice_mut(&[i]).copy_from_slice(&feat);
        out.mask.slice_mut(&[i])[..cnt]
            .iter_mut()
            .for_each(|m| *m = 1.0);
        let (mut sx, mut sy) = (0.0, 0.0);
        for k in 0..cnt {
            sx += feat[k * LANE_FEATURE_DIM];
            sy += feat[k * LANE_FEATURE_DIM + 1];
        }
        out.center
            .slice_mut(&[i])
            .copy_from_slice(&[sx / cnt as f32, sy / cnt as f32, cz]);
        out.lane_ids.push(id);
        out.world.push(world);
    }
    out
}
