//! The official GameFormer open-loop pipeline (`open_loop_planning/data_process.py`, MCZhi/GameFormer
//! fcb0d4a0) reproduced value for value: `PlanningConfig { official: true, .. }`. It matches the
//! fixture `shared/data/gameformer/*.safetensors` `input.*` (README sections 5 and 8), including:
//!
//! - the precision path: states and map points rounded to f32 in world coordinates; the frame origin
//!   is the f32 SDC pose; positions rotated in f64 (shapely: `c dx + s dy`, `-s dx + c dy`, no FMA)
//!   and rounded to f32; headings wrapped in f32 (`((h - h0) + pi) mod 2pi - pi`, numpy semantics);
//!   velocities rotated in f32 with numpy's float32 SIMD cos/sin (`np_sincos_f32`);
//! - zero as the sentinel, element-wise on the raw value (a lane's padding points keep the
//!   unmasked centre heading `wrap(0 - h0)`); the ego history and every GT step copied regardless of
//!   `valid`; neighbour imputation in the world frame before normalisation;
//! - current lanes: vehicles (and cyclists, and the ego) the first point within 3.5 m (<=, growing
//!   by 3.5 m while <= 50 m, no heading test), pedestrians start 0 on lanes whose polyline comes
//!   within 5 m (<, GEOS point-segment distance, growing by 5 m); left/right neighbour lanes (the last
//!   covering one, not itself current) from their nearest point; depth-first search by lane ids over
//!   `exit_lanes` until more than 200 points; the official overlap removal; any lane of a sequence
//!   that is current or neighbour starts at its recorded index;
//! - boundaries: last covering segment wins, nearest point (first minimum) with the boundary
//!   polyline's own heading; a `boundary_type` of 0 becomes the boundary feature's type + 8 (road
//!   edges and road lines alike); traffic light state at `t` on the lane and its entry lanes (later
//!   signals overwrite); stop-sign lanes;
//! - crosswalks: polygon edges densified with `ceil(len) * 2` interior steps (the closing vertex not
//!   repeated), `linspace(0, n, 100, endpoint=False)` indices, headings with the last repeated.
//!
//! The fixture README's section 8 quirks that concern the inputs are kept as the official code has
//! them, for the model to copy or guard: coordinates stay unnormalised (metres in the ego frame);
//! column 8 carries the raw WOMD type, so a type-4 ("other") agent would index past GameFormer's
//! `Embedding(4)`; a boundary with `boundary_type` 0 that is a road line gets its line type + 8,
//! which can exceed the 11 rows of the boundary-type embedding (not seen on the fixture: max 10).
//!
//! Dropped on purpose: `ref_line` (the model ignores it) and the official crashes (a lane, boundary
//! or exit lane id missing from the map raises in Python; here it is skipped). Masks: the official
//! code has none; they are set as its consumers read them (x != 0), the ego rows always valid.

use std::collections::{HashMap, HashSet};

use crate::scenario::{MapFeatureKind, ObjectState, ObjectType, Scenario};

use super::array::Array;
use super::planning_sample::{PlanningConfig, AGENT_DIM, FUTURE_DIM, LANE_DIM};

/// Cache length of one lane sequence before the stride-2 subsampling (official: 200 points).
const CACHE: usize = 200;

/// `(theta + pi) % (2 pi) - pi` in f32 with numpy's `remainder` (the sign of the divisor).
pub fn wrap_f32(a: f32) -> f32 {
    let two_pi = std::f32::consts::TAU;
    let x = a + std::f32::consts::PI;
    let mut m = x % two_pi;
    if m != 0.0 && (m < 0.0) != (two_pi < 0.0) {
        m += two_pi;
    } else if m == 0.0 {
        m = 0.0;
    }
    m - std::f32::consts::PI
}

/// The same in f64.
pub fn wrap_f64(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let x = a + std::f64::consts::PI;
    let mut m = x % two_pi;
    if m != 0.0 && m < 0.0 {
        m += two_pi;
    } else if m == 0.0 {
        m = 0.0;
    }
    m - std::f64::consts::PI
}

/// numpy's float32 `sin` and `cos` (AVX2/FMA3 SIMD loop, `loops_trigonometric.dispatch`): Cody-Waite
/// reduction by pi/2 with three fused steps and minimax polynomials on [-pi/4, pi/4]. Not correctly
/// rounded: about 1 ulp from `f32(cos(f64))` for some angles, which the velocity columns show.
pub fn np_sincos_f32(x: f32) -> (f32, f32) {
    let magic = f32::from_bits(0x4B40_0000); // 0x1.8p+23
    let two_over_pi = f32::from_bits(0x3F22_F983); // 0x1.45f306p-1
    let c1 = -f32::from_bits(0x3FC9_0FD8); // -0x1.921fb0p+00
    let c2 = -f32::from_bits(0x34A8_885A); // -0x1.5110b4p-22
    let c3 = -f32::from_bits(0x27C2_34C4); // -0x1.846988p-48
    let q = (x * two_over_pi + magic) - magic;
    let r = q.mul_add(c1, x);
    let r = q.mul_add(c2, r);
    let r = q.mul_add(c3, r);
    let r2 = r * r;
    let cos = f32::from_bits(0x37CC_730B) // 0x1.98e616p-16
        .mul_add(r2, -f32::from_bits(0x3AB6_036E)) // -0x1.6c06dcp-10
        .mul_add(r2, f32::from_bits(0x3D2A_AA9E)) // 0x1.55553cp-05
        .mul_add(r2, -0.5)
        .mul_add(r2, 1.0);
    let sin = f32::from_bits(0x363E_9DDE) // 0x1.7d3bbcp-19
        .mul_add(r2, -f32::from_bits(0x3950_35DD)) // -0x1.a06bbap-13
        .mul_add(r2, f32::from_bits(0x3C08_88CD)) // 0x1.11119ap-07
        .mul_add(r2, -f32::from_bits(0x3E2A_AAAB)) // -0x1.555556p-03
        .mul_add(r2, 0.0)
        .mul_add(r, r);
    let iq = q as i32;
    let pick = |iq: i32| {
        let v = if iq & 1 == 0 { sin } else { cos };
        if iq & 2 == 2 {
            -v
        } else {
            v
        }
    };
    (pick(iq), pick(iq.wrapping_add(1)))
}

/// The frame: the f32 SDC pose, shapely's f64 rotation and numpy's f32 velocity rotation.
#[derive(Debug, Clone, Copy)]
struct Frame {
    x: f32,
    y: f32,
    h: f32,
    c: f64,
    s: f64,
    cf: f32,
    sf: f32,
}

impl Frame {
    fn new(x: f32, y: f32, h: f32) -> Self {
        // shapely `rotate(-h)`: cos(-h) and sin(-h) in f64; sin is odd, so s = sin(h) exactly.
        let (sf, cf) = np_sincos_f32(h);
        Frame {
            x,
            y,
            h,
            c: (-(h as f64)).cos(),
            s: -(-(h as f64)).sin(),
            cf,
            sf,
        }
    }
    /// A world f32 point in the frame, rounded to f32; a raw 0 stays 0 per coordinate.
    fn point(&self, x: f32, y: f32) -> (f32, f32) {
        let dx = x as f64 - self.x as f64;
        let dy = y as f64 - self.y as f64;
        let px = self.c * dx + self.s * dy;
        let py = -self.s * dx + self.c * dy;
        (
            if x == 0.0 { 0.0 } else { px as f32 },
            if y == 0.0 { 0.0 } else { py as f32 },
        )
    }
    fn heading(&self, h: f32) -> f32 {
        wrap_f32(h - self.h)
    }
    /// `agent_norm` of `[x, y, h, vx, vy, ..]` in place.
    fn agent(&self, r: &mut [f32]) {
        let (x, y) = self.point(r[0], r[1]);
        let h = if r[2] == 0.0 { 0.0 } else { self.heading(r[2]) };
        let vx = if r[3] == 0.0 {
            0.0
        } else {
            r[3] * self.cf + r[4] * self.sf
        };
        let vy = if r[4] == 0.0 {
            0.0
        } else {
            r[4] * self.cf - r[3] * self.sf
        };
        r[..5].copy_from_slice(&[x, y, h, vx, vy]);
    }
    /// `map_norm` of a lane point (16 columns) or a crosswalk point (3) in place.
    fn map_point(&self, r: &mut [f32]) {
        let (x, y) = self.point(r[0], r[1]);
        let h = self.heading(r[2]); // the centre heading is never masked
        r[..3].copy_from_slice(&[x, y, h]);
        if r.len() > 3 {
            for o in [3, 6] {
                let (bx, by) = self.point(r[o], r[o + 1]);
                let bh = if r[o + 2] == 0.0 {
                    0.0
                } else {
                    self.heading(r[o + 2])
                };
                r[o..o + 3].copy_from_slice(&[bx, by, bh]);
            }
        }
    }
}

/// `get_polylines`: (x, y, heading) with the heading of the segment leaving each point, wrapped,
/// the last repeated; a single point has heading 0.
fn polyline(pts: impl Iterator<Item = (f64, f64)>) -> Vec<[f64; 3]> {
    let xy: Vec<(f64, f64)> = pts.collect();
    let n = xy.len();
    (0..n)
        .map(|i| {
            let h = if n < 2 {
                0.0
            } else {
                let j = i.min(n - 2);
                wrap_f64((xy[j + 1].1 - xy[j].1).atan2(xy[j + 1].0 - xy[j].0))
            };
            [xy[i].0, xy[i].1, h]
        })
        .collect()
}

fn dist(ax: f64, ay: f64, bx: f64, by: f64) -> f64 {
    let (dx, dy) = (ax - bx, ay - by);
    (dx * dx + dy * dy).sqrt()
}

/// GEOS' point-segment distance.
fn point_segment(p: (f64, f64), a: [f64; 3], b: [f64; 3]) -> f64 {
    if a[0] == b[0] && a[1] == b[1] {
        return dist(p.0, p.1, a[0], a[1]);
    }
    let len2 = (b[0] - a[0]) * (b[0] - a[0]) + (b[1] - a[1]) * (b[1] - a[1]);
    let r = ((p.0 - a[0]) * (b[0] - a[0]) + (p.1 - a[1]) * (b[1] - a[1])) / len2;
    if r <= 0.0 {
        return dist(p.0, p.1, a[0], a[1]);
    }
    if r >= 1.0 {
        return dist(p.0, p.1, b[0], b[1]);
    }
    let s = ((a[1] - p.1) * (b[0] - a[0]) - (a[0] - p.0) * (b[1] - a[1])) / len2;
    s.abs() * len2.sqrt()
}

/// The map of a scenario as the official `build_map` and `get_polylines` see it, plus the
/// per-step signal states.
struct OfficialMap<'a> {
    scenario: &'a Scenario,
    /// Lane ids in map order.
    lane_ids: Vec<i64>,
    lanes: HashMap<i64, (&'a crate::scenario::Lane, Vec<[f64; 3]>)>,
    /// Road lines and edges: polyline and type.
    roads: HashMap<i64, (Vec<[f64; 3]>, i32)>,
    stop_sign: HashSet<i64>,
}

impl<'a> OfficialMap<'a> {
    fn new(scenario: &'a Scenario) -> Self {
        let mut m = OfficialMap {
            scenario,
            lane_ids: Vec::new(),
            lanes: HashMap::new(),
            roads: HashMap::new(),
            stop_sign: HashSet::new(),
        };
        for f in &scenario.map_features {
            match &f.kind {
                Some(MapFeatureKind::Lane(l)) => {
                    if !m.lanes.contains_key(&f.id) {
                        m.lane_ids.push(f.id);
                    }
                    m.lanes
                        .insert(f.id, (l, polyline(l.polyline.iter().map(|p| (p.x, p.y)))));
                }
                Some(MapFeatureKind::RoadLine {
                    line_type,
                    polyline: p,
                }) => {
                    m.roads.insert(
                        f.id,
                        (polyline(p.iter().map(|p| (p.x, p.y))), *line_type as i32),
                    );
                }
                Some(MapFeatureKind::RoadEdge {
                    edge_type,
                    polyline: p,
                }) => {
                    m.roads.insert(
                        f.id,
                        (polyline(p.iter().map(|p| (p.x, p.y))), *edge_type as i32),
                    );
                }
                Some(MapFeatureKind::StopSign { lanes, .. }) => m.stop_sign.extend(lanes),
                _ => {}
            }
        }
        m
    }

    fn signals(&self, t: usize) -> HashMap<i64, i32> {
        let mut out = HashMap::new();
        if let Some(d) = self.scenario.dynamic_map_states.get(t) {
            for ls in &d.lane_states {
                out.insert(ls.lane, ls.state as i32);
                if let Some((l, _)) = self.lanes.get(&ls.lane) {
                    for &e in &l.entry_lanes {
                        out.insert(e, ls.state as i32);
                    }
                }
            }
        }
        out
    }

    /// `find_reference_lanes`: (lane id, start index) in map order.
    fn current_lanes(&self, px: f64, py: f64, pedestrian: bool) -> Vec<(i64, usize)> {
        let mut out: Vec<(i64, usize)> = Vec::new();
        let (step, mut thr) = if pedestrian { (5.0, 5.0) } else { (3.5, 3.5) };
        while out.is_empty() {
            for &id in &self.lane_ids {
                if out.iter().any(|o| o.0 == id) {
                    continue;
                }
                let pl = &self.lanes[&id].1;
                if pedestrian {
                    if pl.len() > 1 {
                        let d = pl
                            .windows(2)
                            .map(|w| point_segment((px, py), w[0], w[1]))
                            .fold(f64::INFINITY, f64::min);
                        if d < thr {
                            out.push((id, 0));
                        }
                    }
                } else if let Some(k) = pl.iter().position(|p| dist(px, py, p[0], p[1]) <= thr) {
                    out.push((id, k));
                }
            }
            thr += step;
            if thr > 50.0 {
                break;
            }
        }
        out
    }

    /// `find_neighbor_lanes`: the last covering left and right neighbour of each current lane that
    /// is not itself current, starting at its point nearest to the agent.
    fn neighbor_lanes(&self, current: &[(i64, usize)], px: f64, py: f64) -> Vec<(i64, usize)> {
        let mut out: Vec<(i64, usize)> = Vec::new();
        let is_current = |id: i64| current.iter().any(|c| c.0 == id);
        for &(id, start) in current {
            let lane = self.lanes[&id].0;
            for side in [&lane.left_neighbors, &lane.right_neighbors] {
                let pick = side.iter().rev().find(|n| {
                    (n.self_start_index as i64) <= start as i64
                        && start as i64 <= n.self_end_index as i64
                        && !is_current(n.feature_id)
                });
                let Some(n) = pick else { continue };
                let Some((_, pl)) = self.lanes.get(&n.feature_id) else {
                    continue;
                };
                let Some(k) = argmin(pl.iter().map(|p| dist(px, py, p[0], p[1]))) else {
                    continue;
                };
                match out.iter_mut().find(|o| o.0 == n.feature_id) {
                    Some(o) => o.1 = k,
                    None => out.push((n.feature_id, k)),
                }
            }
        }
        out
    }

    /// `depth_first_search`: lane-id sequences along exit lanes until more than `thr` points.
    fn dfs(&self, id: i64, dist: usize, thr: usize) -> Vec<Vec<i64>> {
        if dist > thr {
            return vec![vec![id]];
        }
        let mut seqs = Vec::new();
        for &c in &self.lanes[&id].0.exit_lanes {
            if let Some((_, pl)) = self.lanes.get(&c) {
                seqs.extend(self.dfs(c, dist + pl.len(), thr));
            }
        }
        if seqs.is_empty() {
            return vec![vec![id]];
        }
        for s in &mut seqs {
            s.insert(0, id);
        }
        seqs
    }

    /// One agent's lanes `[n_lanes, 100, 16]` and crosswalks `[n_cw, 100, 3]` in world f32, as
    /// `map_process` returns them (before `map_norm`).
    fn agent_map(
        &self,
        pose: [f32; 3],
        ty: i32,
        signals: &HashMap<i64, i32>,
        cfg: &PlanningConfig,
    ) -> (Vec<f32>, Vec<f32>) {
        let (px, py) = (pose[0] as f64, pose[1] as f64);
        let pedestrian = ty == ObjectType::Pedestrian as i32;
        let mut starts = self.current_lanes(px, py, pedestrian);
        let mut seqs: Vec<Vec<i64>> = Vec::new();
        for &(id, k) in &starts {
            seqs.extend(self.dfs(id, self.lanes[&id].1.len() - k, CACHE));
        }
        if !pedestrian {
            let nb = self.neighbor_lanes(&starts, px, py);
            for &(id, k) in &nb {
                seqs.extend(self.dfs(id, self.lanes[&id].1.len().saturating_sub(k), CACHE));
            }
            starts.extend(nb);
        }
        let seqs = remove_overlapping(seqs);
        let pts = cfg.lane_points;
        let mut lanes = vec![0.0f32; cfg.lanes_per_agent * pts * LANE_DIM];
        for (i, seq) in seqs.iter().take(cfg.lanes_per_agent).enumerate() {
            let mut cache = vec![[0.0f64; LANE_DIM]; CACHE];
            let mut added = 0;
            'seq: for &id in seq {
                if added >= CACHE {
                    break;
                }
                let (lane, pl) = &self.lanes[&id];
                let start = starts.iter().find(|s| s.0 == id).map_or(0, |s| s.1);
                for (idx, p) in pl.iter().enumerate().skip(start) {
                    let o = &mut cache[added];
                    o[..3].copy_from_slice(p);
                    o[10] = lane.lane_type as i32 as f64;
                    for (col, bounds) in [(3, &lane.left_boundaries), (6, &lane.right_boundaries)] {
                        for b in bounds.iter() {
                            let Some((line, road_ty)) = self.roads.get(&b.boundary_feature_id)
                            else {
                                continue;
                            };
                            let mut bt = b.boundary_type as i32;
                            if bt == 0 {
                                bt = road_ty + 8;
                            }
                            let idx = idx as i64;
                            if (b.lane_start_index as i64) <= idx && idx <= b.lane_end_index as i64
                            {
                                if let Some(j) =
                                    argmin(line.iter().map(|q| dist(p[0], p[1], q[0], q[1])))
                                {
                                    o[col..col + 3].copy_from_slice(&line[j]);
                                }
                                o[11 + (col - 3) / 3] = bt as f64;
                            }
                        }
                    }
                    o[9] = lane.speed_limit_mph / 2.237;
                    o[14] = lane.interpolating as u8 as f64;
                    if let Some(&s) = signals.get(&id) {
                        o[13] = s as f64;
                    }
                    if self.stop_sign.contains(&id) {
                        o[15] = 1.0;
                    }
                    added += 1;
                    if added >= CACHE {
                        break 'seq;
                    }
                }
            }
            for (k, row) in cache.iter().step_by(2).take(pts).enumerate() {
                let o = (i * pts + k) * LANE_DIM;
                for (d, v) in row.iter().enumerate() {
                    lanes[o + d] = *v as f32;
                }
            }
        }
        let cw = self.crosswalks(pose, cfg);
        (lanes, cw)
    }

    /// Crosswalks whose polygon intersects the detection trapezoid at the agent's pose, in map
    /// order, each densified and resampled as `polygon_completion` + `linspace`.
    fn crosswalks(&self, pose: [f32; 3], cfg: &PlanningConfig) -> Vec<f32> {
        let n = cfg.crosswalk_points;
        let mut out = vec![0.0f32; cfg.crosswalks_per_agent * n * 3];
        let (x0, y0, h) = (pose[0] as f64, pose[1] as f64, pose[2] as f64);
        let (c, s) = (h.cos(), h.sin());
        let region: Vec<(f64, f64)> = [(0.0, -5.0), (50.0, -20.0), (50.0, 20.0), (0.0, 5.0)]
            .iter()
            .map(|&(a, b)| (x0 + a * c - b * s, y0 + a * s + b * c))
            .collect();
        let mut added = 0;
        for f in &self.scenario.map_features {
            if added >= cfg.crosswalks_per_agent {
                break;
            }
            let Some(MapFeatureKind::Crosswalk { polygon }) = &f.kind else {
                continue;
            };
            let poly: Vec<(f64, f64)> = polygon.iter().map(|p| (p.x, p.y)).collect();
            if poly.len() < 3 || !super::planning_sample::polygons_intersect(&poly, &region) {
                continue;
            }
            let dense = polygon_completion(&poly);
            let step = dense.len() as f64 / n as f64;
            for i in 0..n {
                let p = dense[(i as f64 * step) as usize];
                let o = (added * n + i) * 3;
                out[o..o + 3].copy_from_slice(&[p[0] as f32, p[1] as f32, p[2] as f32]);
            }
            added += 1;
        }
        out
    }
}

/// First index of the minimum (numpy `argmin`).
fn argmin(v: impl Iterator<Item = f64>) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, x) in v.enumerate() {
        if best.is_none_or(|b| x < b.1) {
            best = Some((i, x));
        }
    }
    best.map(|b| b.0)
}

/// `remove_overlapping_lane_seq`: sequence j is dropped when, for a kept i != j, their tails are
/// equal or j's lanes are a subset of i's.
fn remove_overlapping(seqs: Vec<Vec<i64>>) -> Vec<Vec<i64>> {
    let mut redundant = vec![false; seqs.len()];
    for i in 0..seqs.len() {
        for j in 0..seqs.len() {
            if redundant[i] || i == j {
                continue;
            }
            let (a, b) = (&seqs[i], &seqs[j]);
            if a.get(1..) == b.get(1..) || b.iter().all(|x| a.contains(x)) {
                redundant[j] = true;
            }
        }
    }
    seqs.into_iter()
        .zip(redundant)
        .filter_map(|(s, r)| (!r).then_some(s))
        .collect()
}

/// `polygon_completion`: each edge (the last closing to the first vertex) as `ceil(len) * 2 + 1`
/// points of `np.interp` (the edge's end excluded), headings of the segments leaving each point,
/// wrapped, the last repeated.
fn polygon_completion(poly: &[(f64, f64)]) -> Vec<[f64; 3]> {
    let mut xy = Vec::new();
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let n = ((b.0 - a.0) * (b.0 - a.0) + (b.1 - a.1) * (b.1 - a.1))
            .sqrt()
            .ceil()
            * 2.0;
        let last = n + 1.0;
        let (sx, sy) = ((b.0 - a.0) / last, (b.1 - a.1) / last);
        for k in 0..=(n as usize) {
            if k == 0 {
                xy.push(a);
            } else {
                let kf = k as f64;
                xy.push((sx * kf + a.0, sy * kf + a.1));
            }
        }
    }
    polyline(xy.into_iter())
}

/// World f32 row `[x, y, h, vx, vy, l, w, h, type]` of a state (`data_process.py` copies f64
/// proto values into f64 arrays and returns float32).
fn state_row(s: &ObjectState, ty: f32) -> [f32; AGENT_DIM] {
    [
        s.center_x as f32,
        s.center_y as f32,
        s.heading,
        s.velocity_x,
        s.velocity_y,
        s.length,
        s.width,
        s.height,
        ty,
    ]
}

/// The official tensors of one sample.
pub(super) struct OfficialArrays {
    pub origin: [f32; 3],
    pub rows: Vec<Option<usize>>,
    /// `[1 + N, H, 9]`: ego then neighbours.
    pub agents: Array,
    pub map_lanes: Array,
    pub map_crosswalks: Array,
    pub gt: Array,
}

/// `ego_process`, `neighbors_process`, `map_process`, `ground_truth_process` and
/// `normalize_data` of the official pipeline at step `t` (the SDC is `sdc`, valid at `t`).
pub(super) fn official_arrays(
    scenario: &Scenario,
    t: usize,
    sdc: usize,
    cfg: &PlanningConfig,
) -> OfficialArrays {
    let tracks = &scenario.tracks;
    let (h, f, nn) = (cfg.history, cfg.future, cfg.num_neighbors);
    let hist0 = t + 1 - h;
    let e = &tracks[sdc].states[t];
    let origin = [e.center_x as f32, e.center_y as f32, e.heading];
    let fr = Frame::new(origin[0], origin[1], origin[2]);

    // neighbours: valid at t, by distance to the f32 SDC position (stable: ties in track order)
    let (cx, cy) = (origin[0] as f64, origin[1] as f64);
    let mut cand: Vec<(f64, usize)> = tracks
        .iter()
        .enumerate()
        .filter(|(i, tr)| *i != sdc && tr.states[t].valid)
        .map(|(i, tr)| {
            (
                dist(tr.states[t].center_x, tr.states[t].center_y, cx, cy),
                i,
            )
        })
        .collect();
    cand.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut rows: Vec<Option<usize>> = vec![Some(sdc)];
    rows.extend(cand.iter().take(nn).map(|c| Some(c.1)));
    rows.resize(nn + 1, None);

    let na = nn + 1;
    let mut agents = Array::zeros(&[na, h, AGENT_DIM]);
    for (r, ti) in rows.iter().enumerate() {
        let Some(ti) = *ti else { continue };
        let tr = &tracks[ti];
        for k in 0..h {
            let s = &tr.states[hist0 + k];
            // the ego copies every step; neighbours only valid ones
            if r == 0 || s.valid {
                let ty = if r == 0 {
                    0.0
                } else {
                    tr.object_type as i32 as f32
                };
                agents.slice_mut(&[r, k]).copy_from_slice(&state_row(s, ty));
            }
        }
    }
    let valid: Vec<bool> = (0..na)
        .map(|r| r == 0 || agents.get(&[r, h - 1, 0]) != 0.0)
        .collect();

    // maps from the raw world states at t
    let map = OfficialMap::new(scenario);
    let signals = map.signals(t);
    let mut lanes = Array::zeros(&[na, cfg.lanes_per_agent, cfg.lane_points, LANE_DIM]);
    let mut cws = Array::zeros(&[na, cfg.crosswalks_per_agent, cfg.crosswalk_points, 3]);
    for r in (0..na).filter(|&r| valid[r]) {
        let a = agents.slice(&[r, h - 1]);
        let ty = if r == 0 { 1 } else { a[8] as i32 };
        let (l, c) = map.agent_map([a[0], a[1], a[2]], ty, &signals, cfg);
        lanes.slice_mut(&[r]).copy_from_slice(&l);
        cws.slice_mut(&[r]).copy_from_slice(&c);
    }

    // GT: raw states, valid ignored
    let mut gt = Array::zeros(&[na, f, FUTURE_DIM]);
    for (r, ti) in rows.iter().enumerate() {
        let Some(ti) = *ti else { continue };
        for k in 0..f {
            if let Some(s) = tracks[ti].states.get(t + 1 + k) {
                gt.slice_mut(&[r, k])
                    .copy_from_slice(&state_row(s, 0.0)[..FUTURE_DIM]);
            }
        }
    }

    // normalize_data
    for r in (0..na).filter(|&r| valid[r]) {
        if r > 0 {
            impute(&mut agents, r, h);
        }
        for k in 0..h {
            fr.agent(agents.slice_mut(&[r, k]));
        }
        for k in 0..f {
            fr.agent(gt.slice_mut(&[r, k]));
        }
        for li in 0..cfg.lanes_per_agent {
            if lanes.get(&[r, li, 0, 0]) != 0.0 {
                for k in 0..cfg.lane_points {
                    fr.map_point(lanes.slice_mut(&[r, li, k]));
                }
            }
        }
        for ci in 0..cfg.crosswalks_per_agent {
            if cws.get(&[r, ci, 0, 0]) != 0.0 {
                for k in 0..cfg.crosswalk_points {
                    fr.map_point(cws.slice_mut(&[r, ci, k]));
                }
            }
        }
    }
    OfficialArrays {
        origin,
        rows,
        agents,
        map_lanes: lanes,
        map_crosswalks: cws,
        gt,
    }
}

/// `imputer` on the world f32 rows of agent `r`: walking back, a step with x == 0 takes the next
/// step's velocity and heading and `x = x_next - vx * 0.1` (numpy 1.x scalar promotion: f64, then
/// stored as f32). Sizes and type stay 0.
fn impute(agents: &mut Array, r: usize, h: usize) {
    for k in (0..h - 1).rev() {
        if agents.get(&[r, k, 0]) != 0.0 {
            continue;
        }
        let n: Vec<f32> = agents.slice(&[r, k + 1])[..5].to_vec();
        let o = agents.slice_mut(&[r, k]);
        o[3] = n[3];
        o[4] = n[4];
        o[0] = (n[0] as f64 - n[3] as f64 * 0.1) as f32;
        o[1] = (n[1] as f64 - n[4] as f64 * 0.1) as f32;
        o[2] = n[2];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// numpy 2.4.6 on AVX2 (`np.sin` / `np.cos` of float32, the same SIMD algorithm as the
    /// fixture's numpy 1.23.5) over 12,801 angles `f32(i * 0.0005 - 3.2)`: the sums of the result
    /// bits, and how many of the 25,602 results differ from `f32(sin/cos in f64)` (so the sweep
    /// does tell the two apart).
    #[test]
    fn np_sincos_matches_numpy_sweep() {
        let (mut ss, mut cs, mut not_cr) = (0u64, 0u64, 0);
        for i in 0..12_801 {
            let x = (i as f64 * 0.0005 - 3.2) as f32;
            let (s, c) = np_sincos_f32(x);
            ss += s.to_bits() as u64;
            cs += c.to_bits() as u64;
            not_cr += usize::from(s != (x as f64).sin() as f32);
            not_cr += usize::from(c != (x as f64).cos() as f32);
        }
        assert_eq!(
            (ss, cs, not_cr),
            (27_258_928_178_760, 27_524_301_301_218, 3556)
        );
    }

    #[test]
    fn wrap_follows_numpy_remainder() {
        let pi = std::f32::consts::PI;
        assert_eq!(wrap_f32(0.0), 0.0);
        assert_eq!(wrap_f32(pi), -pi); // (2 pi) mod 2 pi = 0
        assert_eq!(wrap_f32(-pi), -pi);
        assert!((wrap_f32(3.0 * pi / 2.0) + pi / 2.0).abs() < 1e-6);
        assert!(
            (wrap_f64(-3.0 * std::f64::consts::FRAC_PI_2) - std::f64::consts::FRAC_PI_2).abs()
                < 1e-12
        );
    }

    #[test]
    fn overlap_removal_is_the_official_rule() {
        // [2] is a subset of [1, 2]; [5, 3] has the tail of [4, 3]; duplicates keep the first.
        let seqs = vec![vec![1, 2], vec![2], vec![4, 3], vec![5, 3], vec![1, 2]];
        assert_eq!(remove_overlapping(seqs), vec![vec![1, 2], vec![4, 3]]);
    }
}
