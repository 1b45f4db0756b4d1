//! The synthetic road network: a small grid of intersections (1x1, 2x1, 1x2 or 2x2; arms dropped to
//! make T intersections) with straight roads of 1-3 lanes per direction, right-hand traffic.
//!
//! Built in a local frame (the assembler rotates and translates it): road lanes run between the
//! intersections' set-back lines, and connector lanes (left, straight, right) cross each intersection;
//! lanes know their entry/exit lanes and left/right neighbours. Also built: lane dividers and centre
//! lines (road lines), road edges with curb corners, crosswalks, stop signs, signal groups, sidewalks
//! for pedestrians, and the conflict sets between connectors that the traffic rules use.

use super::geom::{in_polygon, smooth_connect, v2, Path, V2};
use crate::scenario::rng::Rng;
use crate::scenario::types::{RoadEdgeType, RoadLineType, SignalState};

/// Spacing of map polyline points (WOMD lanes are sampled about every 0.5 m).
pub const POINT_STEP: f64 = 0.5;
/// Sidewalk centre line distance outside the road edge (the curb).
pub const SIDEWALK_OFFSET: f64 = 2.2;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Turn {
    Straight,
    Left,
    Right,
}

/// A fixed-time two-phase signal plan (phase group 0, then group 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalPlan {
    pub green: [f64; 2],
    pub yellow: f64,
    pub all_red: f64,
    pub offset: f64,
}

impl SignalPlan {
    fn cycle(&self) -> f64 {
        self.green[0] + self.green[1] + 2.0 * (self.yellow + self.all_red)
    }

    /// The state shown to phase group `g` at time `t` (seconds).
    pub fn state(&self, g: usize, t: f64) -> SignalState {
        let c = self.cycle();
        let mut x = (t + self.offset).rem_euclid(c);
        // Shift so that the group's green starts at 0.
        if g == 1 {
            x = (x - (self.green[0] + self.yellow + self.all_red)).rem_euclid(c);
        }
        if x < self.green[g] {
            SignalState::Go
        } else if x < self.green[g] + self.yellow {
            SignalState::Caution
        } else {
            SignalState::Stop
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Control {
    Uncontrolled,
    Signal(SignalPlan),
    AllWayStop,
    MinorStop,
}

/// One road leaving a node.
#[derive(Debug, Clone)]
pub struct Arm {
    /// Unit direction away from the node.
    pub dir: V2,
    pub lane_width: f64,
    /// Width of the parking strip between the outermost lane and the curb, each side (0 or ~2.4 m).
    pub parking: f64,
    /// Lanes arriving at the node on this arm (index 0 innermost) and leaving it.
    pub in_lanes: Vec<usize>,
    pub out_lanes: Vec<usize>,
    /// Distance from the node to the far end of the arm's road lanes.
    pub length: f64,
    /// Arriving traffic must stop (stop sign).
    pub stops: bool,
    /// Signal phase group (by axis).
    pub group: usize,
    pub crosswalk: Option<usize>,
}

impl Arm {
    /// Distance from the road's centre line to the curb on the arm's left (arriving lanes' side).
    pub fn curb_left(&self) -> f64 {
        self.in_lanes.len() as f64 * self.lane_width + self.parking
    }
    /// Distance from the road's centre line to the curb on the arm's right (leaving lanes' side).
    pub fn curb_right(&self) -> f64 {
        self.out_lanes.len() as f64 * self.lane_width + self.parking
    }
}

#[derive(Debug, Clone)]
pub struct Node {
    pub pos: V2,
    pub arms: Vec<Arm>,
    pub setback: f64,
    pub control: Control,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LaneKind {
    /// A lane of a road; `end_node`/`end_arm` say which intersection arm it arrives at, if any.
    Road {
        end: Option<(usize, usize)>,
        index: usize,
        lanes_in_dir: usize,
        from_boundary: bool,
    },
    /// A lane through intersection `node`, from arm `arm_in` to arm `arm_out`.
    Connector {
        node: usize,
        arm_in: usize,
        arm_out: usize,
        turn: Turn,
    },
}

#[derive(Debug, Clone)]
pub struct Lane {
    pub path: Path,
    pub kind: LaneKind,
    pub speed_limit_mph: f64,
    pub width: f64,
    /// Parking strip on the lane's right (outermost road lanes of roads with parking), else 0.
    pub parking: f64,
    pub entries: Vec<usize>,
    pub exits: Vec<usize>,
    pub left: Option<usize>,
    pub right: Option<usize>,
    /// Road line (index into `lines`) or edge (index into `edges`) bounding the lane.
    pub left_line: Option<usize>,
    pub right_line: Option<usize>,
    pub right_edge: Option<usize>,
    pub max_curvature: f64,
}

#[derive(Debug, Clone)]
pub struct Line {
    pub line_type: RoadLineType,
    pub path: Path,
}

#[derive(Debug, Clone)]
pub struct Edge {
    pub edge_type: RoadEdgeType,
    pub path: Path,
}

#[derive(Debug, Clone)]
pub struct Crosswalk {
    pub polygon: Vec<V2>,
    pub node: usize,
    pub arm: usize,
    /// Connector lanes that cross it.
    pub connectors: Vec<usize>,
}

#[derive(Debug, Clone)]
pub struct StopSign {
    pub pos: V2,
    pub lanes: Vec<usize>,
}

/// A sidewalk along one side of an arm, running from the crosswalk outwards.
#[derive(Debug, Clone)]
pub struct Sidewalk {
    pub node: usize,
    pub arm: usize,
    /// +1: left of the arm direction, -1: right.
    pub side: f64,
    pub path: Path,
}

#[derive(Debug, Clone)]
pub struct Network {
    pub nodes: Vec<Node>,
    pub lanes: Vec<Lane>,
    pub lines: Vec<Line>,
    pub edges: Vec<Edge>,
    pub crosswalks: Vec<Crosswalk>,
    pub stop_signs: Vec<StopSign>,
    pub sidewalks: Vec<Sidewalk>,
    /// For each lane, the connector lanes it conflicts with (empty for road lanes).
    pub conflicts: Vec<Vec<usize>>,
}

/// Parameters of the layout.
#[derive(Debug, Clone)]
pub struct RoadConfig {
    pub max_lanes_per_direction: usize,
    pub crosswalk_probability: f64,
}

impl Default for RoadConfig {
    fn default() -> Self {
        Self {
            max_lanes_per_direction: 3,
            crosswalk_probability: 0.8,
        }
    }
}

struct Street {
    lanes: usize,
    parking: f64,
    width: f64,
    speed_mph: f64,
}

fn street(rng: &mut Rng, max_lanes: usize) -> Street {
    let w = [0.45, 0.4, 0.15];
    let lanes = 1 + rng.weighted(&w[..max_lanes.clamp(1, 3)]);
    let speeds: &[f64] = match lanes {
        1 => &[25.0, 25.0, 30.0],
        2 => &[30.0, 35.0, 40.0],
        _ => &[35.0, 40.0, 45.0],
    };
    let width = rng.range(3.3, 3.8);
    let speed_mph = speeds[rng.below(speeds.len())];
    let parking = if rng.chance(0.5) {
        rng.range(2.2, 2.6)
    } else {
        0.0
    };
    Street {
        lanes,
        parking,
        width,
        speed_mph,
    }
}

impl Network {
    pub fn generate(rng: &mut Rng, cfg: &RoadConfig) -> Network {
        // Grid size and spacing.
        let (nx, ny) = match rng.weighted(&[0.4, 0.2, 0.2, 0.2]) {
            0 => (1, 1),
            1 => (2, 1),
            2 => (1, 2),
            _ => (2, 2),
        };
        let (sx, sy) = (rng.range(70.0, 100.0), rng.range(70.0, 100.0));
        let rows: Vec<Street> = (0..ny)
            .map(|_| street(rng, cfg.max_lanes_per_direction))
            .collect();
        let cols: Vec<Street> = (0..nx)
            .map(|_| street(rng, cfg.max_lanes_per_direction))
            .collect();
        let cx = (nx as f64 - 1.0) * sx / 2.0;
        let cy = (ny as f64 - 1.0) * sy / 2.0;
        let grid = |i: usize, j: usize| v2(i as f64 * sx - cx, j as f64 * sy - cy);

        // Which arms exist at each intersection: (dx, dy) in {E, N, W, S}.
        let dirs = [v2(1.0, 0.0), v2(0.0, 1.0), v2(-1.0, 0.0), v2(0.0, -1.0)];
        let mut has = vec![[true; 4]; nx * ny];
        let idx = |i: usize, j: usize| j * nx + i;
        if nx * ny == 1 {
            if rng.chance(0.4) {
                has[0][rng.below(4)] = false;
            }
        } else {
            for j in 0..ny {
                for i in 0..nx {
                    for (k, _) in dirs.iter().enumerate() {
                        let outward = match k {
                            0 => i + 1 == nx,
                            1 => j + 1 == ny,
                            2 => i == 0,
                            _ => j == 0,
                        };
                        let n_arms = has[idx(i, j)].iter().filter(|x| **x).count();
                        if outward && n_arms > 3 && rng.chance(0.15) {
                            has[idx(i, j)][k] = false;
                        }
                    }
                }
            }
        }

        // Nodes: intersections first, then boundary ends of outward arms.
        let mut nodes: Vec<Node> = (0..nx * ny)
            .map(|n| Node {
                pos: grid(n % nx, n / nx),
                arms: Vec::new(),
                setback: 0.0,
                control: Control::Uncontrolled,
            })
            .collect();
        // Roads: (node a, node b, street) with a -> b along +x or +y.
        let mut roads: Vec<(usize, usize, usize, bool)> = Vec::new(); // (a, b, street index, is_row)
        for j in 0..ny {
            for i in 0..nx {
                let n = idx(i, j);
                for k in 0..4 {
                    if !has[n][k] {
                        continue;
                    }
                    let (is_row, st) = if k % 2 == 0 { (true, j) } else { (false, i) };
                    let neighbour = match k {
                        0 if i + 1 < nx => Some(idx(i + 1, j)),
                        1 if j + 1 < ny => Some(idx(i, j + 1)),
                        2 if i > 0 => None, // added from the other side
                        3 if j > 0 => None,
                        _ => {
                            let len = rng.range(60.0, 100.0);
                            let b = nodes.len();
                            nodes.push(Node {
                                pos: nodes[n].pos + dirs[k] * len,
                                arms: Vec::new(),
                                setback: 0.0,
                                control: Control::Uncontrolled,
                            });
                            // Keep a -> b along +x / +y.
                            if k < 2 {
                                roads.push((n, b, st, is_row));
                            } else {
                                roads.push((b, n, st, is_row));
                            }
                            continue;
                        }
                    };
                    if let Some(m) = neighbour {
                        roads.push((n, m, st, is_row));
                    }
                }
            }
        }
        let n_inter = nx * ny;
        let street_of = |st: usize, is_row: bool| if is_row { &rows[st] } else { &cols[st] };
        // Set-backs: half the widest crossing road + room for a crosswalk.
        for (n, node) in nodes.iter_mut().enumerate().take(n_inter) {
            let mut half: f64 = 0.0;
            for &(a, b, st, is_row) in &roads {
                if a == n || b == n {
                    let s = street_of(st, is_row);
                    half = half.max(s.lanes as f64 * s.width + s.parking);
                }
            }
            node.setback = half + 5.5;
        }

        let mut net = Network {
            nodes,
            lanes: Vec::new(),
            lines: Vec::new(),
            edges: Vec::new(),
            crosswalks: Vec::new(),
            stop_signs: Vec::new(),
            sidewalks: Vec::new(),
            conflicts: Vec::new(),
        };
        for &(a, b, st, is_row) in &roads {
            let s = street_of(st, is_row);
            net.add_road(
                a,
                b,
                s.lanes,
                s.lanes,
                s.width,
                s.parking,
                s.speed_mph,
                n_inter,
            );
        }
        for n in 0..n_inter {
            net.assign_control(n, rng);
            net.add_connectors(n);
            net.add_corners(n);
            if rng.chance(cfg.crosswalk_probability) {
                net.add_crosswalks(n);
            }
            net.add_stop_signs(n);
        }
        net.add_sidewalks(n_inter);
        net.compute_conflicts();
        net
    }

    /// A two-way road from node a to node b with `nab` lanes a->b and `nba` lanes b->a.
    fn add_road(
        &mut self,
        a: usize,
        b: usize,
        nab: usize,
        nba: usize,
        w: f64,
        parking: f64,
        mph: f64,
        n_inter: usize,
    ) {
        let (pa, pb) = (self.nodes[a].pos, self.nodes[b].pos);
        let u = (pb - pa).normalized();
        let nl = u.perp();
        let (sa, sb) = (self.nodes[a].setback, self.nodes[b].setback);
        let start = pa + u * sa;
        let end = pb - u * sb;
        let seg =
            |off: f64| Path::new(vec![start + nl * off, end + nl * off]).resampled(POINT_STEP);
        let length = (end - start).norm();
        // Centre line and edges.
        let centre_type = if nab.max(nba) >= 2 {
            RoadLineType::SolidDoubleYellow
        } else {
            RoadLineType::SolidSingleYellow
        };
        let centre = self.lines.len();
        self.lines.push(Line {
            line_type: centre_type,
            path: seg(0.0),
        });
        let edge_r = self.edges.len();
        self.edges.push(Edge {
            edge_type: RoadEdgeType::Boundary,
            path: seg(-(nab as f64 * w + parking)),
        });
        let edge_l = self.edges.len();
        self.edges.push(Edge {
            edge_type: RoadEdgeType::Boundary,
            path: seg(nba as f64 * w + parking),
        });
        let arm_a = self.nodes[a].arms.len();
        let arm_b = self.nodes[b].arms.len();
        let group = if u.x.abs() > u.y.abs() { 0 } else { 1 };
        let mk_arm = |dir: V2| Arm {
            dir,
            lane_width: w,
            parking,
            in_lanes: Vec::new(),
            out_lanes: Vec::new(),
            length,
            stops: false,
            group,
            crosswalk: None,
        };
        self.nodes[a].arms.push(mk_arm(u));
        self.nodes[b].arms.push(mk_arm(-u));
        // Lanes in each direction; sign +1: a->b (right of u), -1: b->a.
        for (dir_sign, n) in [(1.0, nab), (-1.0, nba)] {
            let mut ids = Vec::new();
            let mut dividers = Vec::new();
            for i in 0..n.saturating_sub(1) {
                dividers.push(self.lines.len());
                let off = -dir_sign * (i as f64 + 1.0) * w;
                self.lines.push(Line {
                    line_type: RoadLineType::BrokenSingleWhite,
                    path: seg(off),
                });
            }
            for i in 0..n {
                let off = -dir_sign * (i as f64 + 0.5) * w;
                let mut path = seg(off);
                let (to_node, from_node) = if dir_sign > 0.0 { (b, a) } else { (a, b) };
                if dir_sign < 0.0 {
                    path.pts.reverse();
                    path = Path::new(path.pts);
                }
                let end = (to_node < n_inter)
                    .then_some((to_node, if dir_sign > 0.0 { arm_b } else { arm_a }));
                let id = self.lanes.len();
                self.lanes.push(Lane {
                    path,
                    kind: LaneKind::Road {
                        end,
                        index: i,
                        lanes_in_dir: n,
                        from_boundary: from_node >= n_inter,
                    },
                    speed_limit_mph: mph,
                    width: w,
                    parking: if i + 1 == n { parking } else { 0.0 },
                    entries: Vec::new(),
                    exits: Vec::new(),
                    left: None,
                    right: None,
                    left_line: Some(if i == 0 { centre } else { dividers[i - 1] }),
                    right_line: if i + 1 < n { Some(dividers[i]) } else { None },
                    right_edge: (i + 1 == n).then_some(if dir_sign > 0.0 {
                        edge_r
                    } else {
                        edge_l
                    }),
                    max_curvature: 0.0,
                });
                ids.push(id);
            }
            for i in 0..n {
                if i > 0 {
                    self.lanes[ids[i]].left = Some(ids[i - 1]);
                }
                if i + 1 < n {
                    self.lanes[ids[i]].right = Some(ids[i + 1]);
                }
            }
            if dir_sign > 0.0 {
                self.nodes[a].arms[arm_a].out_lanes = ids.clone();
                self.nodes[b].arms[arm_b].in_lanes = ids;
            } else {
                self.nodes[b].arms[arm_b].out_lanes = ids.clone();
                self.nodes[a].arms[arm_a].in_lanes = ids;
            }
        }
    }

    fn assign_control(&mut self, n: usize, rng: &mut Rng) {
        let node = &mut self.nodes[n];
        let four = node.arms.len() >= 4;
        let pick = if four {
            rng.weighted(&[0.5, 0.35, 0.15])
        } else {
            rng.weighted(&[0.3, 0.2, 0.5])
        };
        node.control = match pick {
            0 => Control::Signal(SignalPlan {
                green: [rng.range(12.0, 25.0), rng.range(12.0, 25.0)],
                yellow: 3.0,
                all_red: 1.5,
                offset: rng.range(0.0, 60.0),
            }),
            1 => Control::AllWayStop,
            _ => Control::MinorStop,
        };
        match node.control {
            Control::AllWayStop => node.arms.iter_mut().for_each(|a| a.stops = true),
            Control::MinorStop => {
                if four {
                    // The narrower axis stops (group 1 on ties).
                    let width = |g: usize| {
                        node.arms
                            .iter()
                            .filter(|a| a.group == g)
                            .map(|a| a.in_lanes.len())
                            .max()
                            .unwrap_or(0)
                    };
                    let minor = if width(0) < width(1) { 0 } else { 1 };
                    node.arms
                        .iter_mut()
                        .for_each(|a| a.stops = a.group == minor);
                } else {
                    // The stem of the T: the arm without an opposite.
                    let dirs: Vec<V2> = node.arms.iter().map(|a| a.dir).collect();
                    for a in node.arms.iter_mut() {
                        a.stops = !dirs.iter().any(|d| d.dot(a.dir) < -0.9);
                    }
                }
            }
            _ => {}
        }
    }

    fn add_connectors(&mut self, n: usize) {
        let arms = self.nodes[n].arms.clone();
        for (k, ak) in arms.iter().enumerate() {
            for (m, am) in arms.iter().enumerate() {
                if k == m || ak.in_lanes.is_empty() || am.out_lanes.is_empty() {
                    continue;
                }
                let d_in = -ak.dir;
                let d_out = am.dir;
                let turn = if d_in.dot(d_out) > 0.7 {
                    Turn::Straight
                } else if d_in.cross(d_out) > 0.5 {
                    Turn::Left
                } else if d_in.cross(d_out) < -0.5 {
                    Turn::Right
                } else {
                    continue;
                };
                let (ni, no) = (ak.in_lanes.len(), am.out_lanes.len());
                let pairs: Vec<(usize, usize)> = match turn {
                    Turn::Straight => (0..ni).map(|i| (i, i.min(no - 1))).collect(),
                    Turn::Right => vec![(ni - 1, no - 1)],
                    Turn::Left => vec![(0, 0)],
                };
                for (i, j) in pairs {
                    let (from, to) = (ak.in_lanes[i], am.out_lanes[j]);
                    let a = *self.lanes[from].path.pts.last().unwrap();
                    let b = self.lanes[to].path.pts[0];
                    let path = Path::new(smooth_connect(a, d_in, b, d_out)).resampled(POINT_STEP);
                    let id = self.lanes.len();
                    let max_curvature = path.max_curvature();
                    self.lanes.push(Lane {
                        path,
                        kind: LaneKind::Connector {
                            node: n,
                            arm_in: k,
                            arm_out: m,
                            turn,
                        },
                        speed_limit_mph: self.lanes[from].speed_limit_mph,
                        width: ak.lane_width,
                        parking: 0.0,
                        entries: vec![from],
                        exits: vec![to],
                        left: None,
                        right: None,
                        left_line: None,
                        right_line: None,
                        right_edge: None,
                        max_curvature,
                    });
                    self.lanes[from].exits.push(id);
                    self.lanes[to].entries.push(id);
                }
            }
        }
    }

    /// Curb corners joining the edges of angularly adjacent arms.
    fn add_corners(&mut self, n: usize) {
        let node = &self.nodes[n];
        let mut order: Vec<usize> = (0..node.arms.len()).collect();
        order.sort_by(|&a, &b| {
            node.arms[a]
                .dir
                .angle()
                .total_cmp(&node.arms[b].dir.angle())
        });
        let mut new_edges = Vec::new();
        for k in 0..order.len() {
            let a = &node.arms[order[k]];
            let b = &node.arms[order[(k + 1) % order.len()]];
            let (wa, wb) = (a.curb_left(), b.curb_right());
            let p = node.pos + a.dir * node.setback + a.dir.perp() * wa;
            let q = node.pos + b.dir * node.setback - b.dir.perp() * wb;
            let gap = a
                .dir
                .cross(b.dir)
                .atan2(a.dir.dot(b.dir))
                .rem_euclid(std::f64::consts::TAU);
            let pts = if gap > 2.6 {
                vec![p, q]
            } else {
                smooth_connect(p, -a.dir, q, b.dir)
            };
            new_edges.push(Edge {
                edge_type: RoadEdgeType::Boundary,
                path: Path::new(pts).resampled(POINT_STEP),
            });
        }
        self.edges.extend(new_edges);
    }

    fn add_crosswalks(&mut self, n: usize) {
        for k in 0..self.nodes[n].arms.len() {
            let node = &self.nodes[n];
            let a = &node.arms[k];
            let nl = a.dir.perp();
            let wl = a.curb_left() + 0.5;
            let wr = a.curb_right() + 0.5;
            let (r0, r1) = (node.setback - 4.0, node.setback - 1.0);
            let c = node.pos;
            let polygon = vec![
                c + a.dir * r0 - nl * wr,
                c + a.dir * r1 - nl * wr,
                c + a.dir * r1 + nl * wl,
                c + a.dir * r0 + nl * wl,
            ];
            let mid = Path::new(vec![
                c + a.dir * (0.5 * (r0 + r1)) - nl * wr,
                c + a.dir * (0.5 * (r0 + r1)) + nl * wl,
            ]);
            let connectors = (0..self.lanes.len())
                .filter(|&l| matches!(self.lanes[l].kind, LaneKind::Connector { node, .. } if node == n))
                .filter(|&l| self.lanes[l].path.crosses(&mid) || self.lanes[l].path.pts.iter().any(|p| in_polygon(*p, &polygon)))
                .collect();
            let id = self.crosswalks.len();
            self.crosswalks.push(Crosswalk {
                polygon,
                node: n,
                arm: k,
                connectors,
            });
            self.nodes[n].arms[k].crosswalk = Some(id);
        }
    }

    fn add_stop_signs(&mut self, n: usize) {
        let node = &self.nodes[n];
        for a in node
            .arms
            .iter()
            .filter(|a| a.stops && !a.in_lanes.is_empty())
        {
            let off = a.curb_left() + 0.5;
            let pos = node.pos + a.dir * (node.setback + 0.5) + a.dir.perp() * off;
            self.stop_signs.push(StopSign {
                pos,
                lanes: a.in_lanes.clone(),
            });
        }
    }

    fn add_sidewalks(&mut self, n_inter: usize) {
        for n in 0..n_inter {
            let node = &self.nodes[n];
            for (k, a) in node.arms.iter().enumerate() {
                let r0 = node.setback - 2.5;
                // Stop short of the far intersection's crosswalk (or at the scene boundary).
                let r1 = node.setback + a.length * 0.5 + 2.0;
                for side in [1.0, -1.0] {
                    let w = if side > 0.0 {
                        a.curb_left()
                    } else {
                        a.curb_right()
                    };
                    let off = a.dir.perp() * (side * (w + SIDEWALK_OFFSET));
                    let path = Path::new(vec![
                        node.pos + a.dir * r0 + off,
                        node.pos + a.dir * r1 + off,
                    ]);
                    self.sidewalks.push(Sidewalk {
                        node: n,
                        arm: k,
                        side,
                        path,
                    });
                }
            }
        }
    }

    fn compute_conflicts(&mut self) {
        let n = self.lanes.len();
        let mut conflicts = vec![Vec::new(); n];
        let connectors: Vec<usize> = (0..n)
            .filter(|&l| matches!(self.lanes[l].kind, LaneKind::Connector { .. }))
            .collect();
        for (x, &i) in connectors.iter().enumerate() {
            for &j in &connectors[x + 1..] {
                let (LaneKind::Connector { node: ni, .. }, LaneKind::Connector { node: nj, .. }) =
                    (self.lanes[i].kind, self.lanes[j].kind)
                else {
                    continue;
                };
                if ni != nj || self.lanes[i].entries == self.lanes[j].entries {
                    continue;
                }
                let (pi, pj) = (&self.lanes[i].path, &self.lanes[j].path);
                if self.lanes[i].exits == self.lanes[j].exits
                    || pi.crosses(pj)
                    || min_distance(pi, pj) < 2.6
                {
                    conflicts[i].push(j);
                    conflicts[j].push(i);
                }
            }
        }
        self.conflicts = conflicts;
    }

    /// The connector from road lane `lane` making `turn`, if any.
    pub fn connector(&self, lane: usize, turn: Turn) -> Option<usize> {
        self.lanes[lane].exits.iter().copied().find(
            |&c| matches!(self.lanes[c].kind, LaneKind::Connector { turn: t, .. } if t == turn),
        )
    }

    /// The signal state for road lane `lane` arriving at a signalised node at time t.
    pub fn signal_for(&self, lane: usize, t: f64) -> Option<SignalState> {
        let LaneKind::Road {
            end: Some((n, k)), ..
        } = self.lanes[lane].kind
        else {
            return None;
        };
        match self.nodes[n].control {
            Control::Signal(plan) => Some(plan.state(self.nodes[n].arms[k].group, t)),
            _ => None,
        }
    }

    /// Whether road lane `lane` ends at a stop sign.
    pub fn stops_at_end(&self, lane: usize) -> bool {
        matches!(self.lanes[lane].kind, LaneKind::Road { end: Some((n, k)), .. } if self.nodes[n].arms[k].stops)
    }
}

/// Smallest distance between the points of two polylines (about 0.5 m apart): paths closer than a
/// vehicle width conflict even where they do not cross.
fn min_distance(a: &Path, b: &Path) -> f64 {
    let mut best = f64::INFINITY;
    for p in &a.pts {
        for q in &b.pts {
            best = best.min((*p - *q).norm());
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn networks_are_consistent() {
        for seed in 0..40 {
            let mut rng = Rng::new(seed);
            let net = Network::generate(&mut rng, &RoadConfig::default());
            assert!(!net.lanes.is_empty());
            for (i, l) in net.lanes.iter().enumerate() {
                assert!(l.path.length() > 1.0, "seed {seed} lane {i} too short");
                for &e in &l.exits {
                    // Exits start where this lane ends.
                    let gap = (net.lanes[e].path.pts[0] - *l.path.pts.last().unwrap()).norm();
                    assert!(gap < 1e-6, "seed {seed}: lane {i} -> {e} gap {gap}");
                    assert!(net.lanes[e].entries.contains(&i));
                }
                if let Some(r) = l.right {
                    assert_eq!(net.lanes[r].left, Some(i));
                    let d = (net.lanes[r].path.pts[0] - l.path.pts[0]).norm();
                    assert!((d - l.width).abs() < 1e-6);
                }
                if let LaneKind::Connector {
                    turn: Turn::Left | Turn::Right,
                    ..
                } = l.kind
                {
                    // Turn radii between ~5 m and ~60 m.
                    assert!(
                        (0.015..0.25).contains(&l.max_curvature),
                        "seed {seed} k {}",
                        l.max_curvature
                    );
                }
            }
            let plan = SignalPlan {
                green: [10.0, 12.0],
                yellow: 3.0,
                all_red: 1.5,
                offset: 0.0,
            };
            assert_eq!(plan.state(0, 1.0), SignalState::Go);
            assert_eq!(plan.state(1, 1.0), SignalState::Stop);
            assert_eq!(plan.state(0, 11.0), SignalState::Caution);
            assert_eq!(plan.state(1, 16.0), SignalState::Go);
        }
    }
}
