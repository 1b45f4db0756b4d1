//! Turns a simulated world into a WOMD `Scenario`: map features (lanes with their graph, neighbours
//! and boundaries; road lines; road edges; stop signs; crosswalks), dynamic map states (signal
//! states per step), tracks (in a rotated and translated frame, with small measurement noise), the
//! SDC and tracks_to_predict chosen like WOMD's (valid now and mostly in the future, preferring
//! moving and turning agents, vehicles and vulnerable road users both), and objects_of_interest.

use super::geom::{wrap_angle, V2};
use super::road::{LaneKind, Network};
use super::sim::{Record, World, DT};
use crate::scenario::rng::Rng;
use crate::scenario::types::*;

/// A rigid transform from the local frame to the scenario frame, plus a ground height.
#[derive(Debug, Clone, Copy)]
pub struct Frame {
    pub theta: f64,
    pub offset: V2,
    pub z: f64,
}

impl Frame {
    pub fn random(rng: &mut Rng) -> Frame {
        Frame {
            theta: rng.range(-std::f64::consts::PI, std::f64::consts::PI),
            offset: V2 {
                x: rng.range(-9000.0, 9000.0),
                y: rng.range(-9000.0, 9000.0),
            },
            z: rng.range(-200.0, 200.0),
        }
    }
    pub fn point(&self, p: V2) -> MapPoint {
        let q = p.rotate(self.theta) + self.offset;
        MapPoint {
            x: q.x,
            y: q.y,
            z: self.z,
        }
    }
}

fn polyline(f: &Frame, pts: &[V2]) -> Vec<MapPoint> {
    pts.iter().map(|p| f.point(*p)).collect()
}

/// Map features; returns them and the feature id of each lane.
fn map_features(net: &Network, f: &Frame, base: i64) -> (Vec<MapFeature>, Vec<i64>) {
    let nl = net.lanes.len() as i64;
    let lane_id = |i: usize| base + i as i64;
    let line_id = |i: usize| base + nl + i as i64;
    let edge_id = |i: usize| base + nl + net.lines.len() as i64 + i as i64;
    let mut next = base + nl + (net.lines.len() + net.edges.len()) as i64;
    let mut out = Vec::new();
    for (i, l) in net.lanes.iter().enumerate() {
        let n = l.path.pts.len() as i32;
        let seg = |id: i64, t: RoadLineType| BoundarySegment {
            lane_start_index: 0,
            lane_end_index: n - 1,
            boundary_feature_id: id,
            boundary_type: t,
        };
        let left_boundaries: Vec<BoundarySegment> = l
            .left_line
            .map(|k| seg(line_id(k), net.lines[k].line_type))
            .into_iter()
            .collect();
        let mut right_boundaries: Vec<BoundarySegment> = l
            .right_line
            .map(|k| seg(line_id(k), net.lines[k].line_type))
            .into_iter()
            .collect();
        if let Some(e) = l.right_edge {
            right_boundaries.push(seg(edge_id(e), RoadLineType::Unknown));
        }
        let neighbor = |j: usize, line: Option<usize>| {
            let m = net.lanes[j].path.pts.len() as i32;
            LaneNeighbor {
                feature_id: lane_id(j),
                self_start_index: 0,
                self_end_index: n - 1,
                neighbor_start_index: 0,
                neighbor_end_index: m - 1,
                boundaries: line
                    .map(|k| seg(line_id(k), net.lines[k].line_type))
                    .into_iter()
                    .collect(),
            }
        };
        out.push(MapFeature {
            id: lane_id(i),
            kind: Some(MapFeatureKind::Lane(Lane {
                speed_limit_mph: l.speed_limit_mph,
                lane_type: LaneType::SurfaceStreet,
                interpolating: matches!(l.kind, LaneKind::Connector { .. }),
                polyline: polyline(f, &l.path.pts),
                entry_lanes: l.entries.iter().map(|&e| lane_id(e)).collect(),
                exit_lanes: l.exits.iter().map(|&e| lane_id(e)).collect(),
                left_boundaries,
                right_boundaries,
                left_neighbors: l
                    .left
                    .map(|j| neighbor(j, l.left_line))
                    .into_iter()
                    .collect(),
                right_neighbors: l
                    .right
                    .map(|j| neighbor(j, l.right_line))
                    .into_iter()
                    .collect(),
            })),
        });
    }
    for (i, l) in net.lines.iter().enumerate() {
        out.push(MapFeature {
            id: line_id(i),
            kind: Some(MapFeatureKind::RoadLine {
                line_type: l.line_type,
                polyline: polyline(f, &l.path.pts),
            }),
        });
    }
    for (i, e) in net.edges.iter().enumerate() {
        out.push(MapFeature {
            id: edge_id(i),
            kind: Some(MapFeatureKind::RoadEdge {
                edge_type: e.edge_type,
                polyline: polyline(f, &e.path.pts),
            }),
        });
    }
    for s in &net.stop_signs {
        out.push(MapFeature {
            id: next,
            kind: Some(MapFeatureKind::StopSign {
                lanes: s.lanes.iter().map(|&l| lane_id(l)).collect(),
                position: f.point(s.pos),
            }),
        });
        next += 1;
    }
    for c in &net.crosswalks {
        out.push(MapFeature {
            id: next,
            kind: Some(MapFeatureKind::Crosswalk {
                polygon: polyline(f, &c.polygon),
            }),
        });
        next += 1;
    }
    let ids = (0..net.lanes.len()).map(lane_id).collect();
    (out, ids)
}

fn dynamic_states(
    net: &Network,
    f: &Frame,
    lane_ids: &[i64],
    t0: f64,
    steps: usize,
) -> Vec<DynamicMapState> {
    let signalled: Vec<usize> = (0..net.lanes.len())
        .filter(|&l| net.signal_for(l, 0.0).is_some())
        .collect();
    (0..steps)
        .map(|r| DynamicMapState {
            lane_states: signalled
                .iter()
                .map(|&l| TrafficSignalLaneState {
                    lane: lane_ids[l],
                    state: net.signal_for(l, t0 + r as f64 * DT).unwrap_or_default(),
                    stop_point: f.point(*net.lanes[l].path.pts.last().unwrap()),
                })
                .collect(),
        })
        .collect()
}

/// Motion summary of a record over the recorded steps.
struct Motion {
    valid_all: bool,
    valid_now: bool,
    future_valid: usize,
    displacement: f64,
    heading_change: f64,
}

fn motion(r: &Record) -> Motion {
    let cur = CURRENT_TIME_INDEX;
    let valid: Vec<(usize, &super::sim::Pose)> = r
        .poses
        .iter()
        .enumerate()
        .filter_map(|(i, p)| p.as_ref().map(|p| (i, p)))
        .collect();
    let (first, last) = (valid.first(), valid.last());
    let (displacement, heading_change) = match (first, last) {
        (Some(a), Some(b)) => (
            (b.1.pos - a.1.pos).norm(),
            wrap_angle(b.1.heading - a.1.heading).abs(),
        ),
        _ => (0.0, 0.0),
    };
    Motion {
        valid_all: valid.len() == r.poses.len(),
        valid_now: r.poses.get(cur).is_some_and(|p| p.is_some()),
        future_valid: r.poses.iter().skip(cur + 1).filter(|p| p.is_some()).count(),
        displacement,
        heading_change,
    }
}

/// Builds the Scenario from a finished world.
pub fn assemble(world: &World, rng: &mut Rng, max_predict: usize) -> Scenario {
    let net = world.net;
    let f = Frame::random(rng);
    let base = 100 + rng.below(400) as i64;
    let (map_features, lane_ids) = map_features(net, &f, base);
    let steps = world.cfg.steps;
    let t0 = world.cfg.warmup_steps as f64 * DT;
    let dynamic_map_states = dynamic_states(net, &f, &lane_ids, t0, steps);

    // Keep agents seen at least twice; order them as created (ids increase with creation).
    let records: Vec<&Record> = world
        .records
        .iter()
        .filter(|r| r.poses.iter().filter(|p| p.is_some()).count() >= 2)
        .collect();
    let motions: Vec<Motion> = records.iter().map(|r| motion(r)).collect();
    let mut id = 1 + rng.below(3000) as i32;
    let mut tracks = Vec::with_capacity(records.len());
    for r in &records {
        id += 1 + rng.below(6) as i32;
        let states = r
            .poses
            .iter()
            .map(|p| match p {
                None => ObjectState::default(),
                Some(p) => {
                    let q = f.point(p.pos);
                    let v = p.vel.rotate(f.theta);
                    ObjectState {
                        center_x: q.x + 0.01 * rng.normal(),
                        center_y: q.y + 0.01 * rng.normal(),
                        center_z: f.z + r.height / 2.0,
                        length: r.length as f32,
                        width: r.width as f32,
                        height: r.height as f32,
                        heading: wrap_angle(p.heading + f.theta + 0.003 * rng.normal()) as f32,
                        velocity_x: v.x as f32,
                        velocity_y: v.y as f32,
                        valid: true,
                    }
                }
            })
            .collect();
        tracks.push(Track {
            id,
            object_type: r.kind,
            states,
        });
    }

    // SDC: a driving (not parked) vehicle observed throughout, preferably one that moves.
    let cand = |moving: bool| -> Vec<usize> {
        (0..records.len())
            .filter(|&i| {
                records[i].kind == ObjectType::Vehicle
                    && !records[i].parked
                    && motions[i].valid_all
                    && (!moving || motions[i].displacement > 10.0)
            })
            .collect()
    };
    let mut pool = cand(true);
    if pool.is_empty() {
        pool = cand(false);
    }
    if pool.is_empty() {
        pool = (0..records.len())
            .filter(|&i| motions[i].valid_now)
            .collect();
    }
    let sdc = pool.get(rng.below(pool.len())).copied().unwrap_or(0);

    // tracks_to_predict: valid now and on most future steps, weighted towards interesting motion.
    let mut weights: Vec<f64> = (0..records.len())
        .map(|i| {
            let m = &motions[i];
            if i == sdc || !m.valid_now || m.future_valid < 60 {
                return 0.0;
            }
            let moving = m.displacement > 3.0;
            let mut w = if moving { 3.0 } else { 0.25 };
            if m.heading_change > std::f64::consts::FRAC_PI_6 || records[i].lane_changes > 0 {
                w += 3.0;
            }
            if records[i].kind != ObjectType::Vehicle {
                w += 2.0;
            }
            w
        })
        .collect();
    let want = (2 + rng.below(7)).min(max_predict);
    let mut tracks_to_predict = Vec::new();
    while tracks_to_predict.len() < want && weights.iter().any(|w| *w > 0.0) {
        let i = rng.weighted(&weights);
        weights[i] = 0.0;
        let m = &motions[i];
        let hard = m.heading_change > std::f64::consts::FRAC_PI_6 || records[i].lane_changes > 0;
        tracks_to_predict.push(RequiredPrediction {
            track_index: i as i32,
            difficulty: if hard {
                Difficulty::Level2
            } else {
                Difficulty::Level1
            },
        });
    }
    // objects_of_interest: sometimes the two predicted agents that come closest to each other.
    let mut objects_of_interest = Vec::new();
    if tracks_to_predict.len() >= 2 && rng.chance(0.3) {
        let mut best = (f64::INFINITY, 0, 0);
        for (a, ra) in tracks_to_predict.iter().enumerate() {
            for rb in &tracks_to_predict[a + 1..] {
                let (ta, tb) = (
                    &records[ra.track_index as usize],
                    &records[rb.track_index as usize],
                );
                for (pa, pb) in ta.poses.iter().zip(&tb.poses).skip(CURRENT_TIME_INDEX) {
                    if let (Some(pa), Some(pb)) = (pa, pb) {
                        let d = (pa.pos - pb.pos).norm();
                        if d < best.0 {
                            best = (d, ra.track_index, rb.track_index);
                        }
                    }
                }
            }
        }
        if best.0 < 15.0 {
            objects_of_interest = vec![tracks[best.1 as usize].id, tracks[best.2 as usize].id];
        }
    }
    let scenario_id = format!("{:016x}", rng.next_u64());
    Scenario {
        scenario_id,
        timestamps_seconds: (0..steps).map(|i| i as f64 * DT).collect(),
        current_time_index: CURRENT_TIME_INDEX as i32,
        tracks,
        dynamic_map_states,
        map_features,
        sdc_track_index: sdc as i32,
        objects_of_interest,
        tracks_to_predict,
    }
}
