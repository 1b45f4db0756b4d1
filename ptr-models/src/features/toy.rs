//! Hand-made scenarios with known geometry, for tests, examples and pictures (not the synthetic world):
//! straight tracks, lanes from point lists, and a two-lane T junction.

use crate::scenario::{
    Lane, LaneNeighbor, LaneType, MapFeature, MapFeatureKind, MapPoint, ObjectState, ObjectType,
    RequiredPrediction, RoadEdgeType, RoadLineType, Scenario, Track, CURRENT_TIME_INDEX, NUM_STEPS,
};

/// A track moving at constant velocity along `heading` through `(x, y)` at the current step.
pub fn straight_track(
    id: i32,
    object_type: ObjectType,
    x: f64,
    y: f64,
    heading: f32,
    speed: f32,
) -> Track {
    let (l, w) = match object_type {
        ObjectType::Pedestrian => (0.8, 0.8),
        ObjectType::Cyclist => (1.8, 0.7),
        _ => (4.6, 1.9),
    };
    let states = (0..NUM_STEPS)
        .map(|t| {
            let dt = (t as f64 - CURRENT_TIME_INDEX as f64) * 0.1;
            ObjectState {
                center_x: x + (heading as f64).cos() * speed as f64 * dt,
                center_y: y + (heading as f64).sin() * speed as f64 * dt,
                center_z: 0.5,
                length: l,
                width: w,
                height: 1.6,
                heading,
                velocity_x: heading.cos() * speed,
                velocity_y: heading.sin() * speed,
                valid: true,
            }
        })
        .collect();
    Track {
        id,
        object_type,
        states,
    }
}

/// Points from `a` to `b` at about `spacing` metres (both ends included).
pub fn line_points(a: (f64, f64), b: (f64, f64), spacing: f64) -> Vec<MapPoint> {
    let len = (b.0 - a.0).hypot(b.1 - a.1);
    let n = ((len / spacing).round() as usize).max(1);
    (0..=n)
        .map(|i| {
            let s = i as f64 / n as f64;
            MapPoint {
                x: a.0 + (b.0 - a.0) * s,
                y: a.1 + (b.1 - a.1) * s,
                z: 0.0,
            }
        })
        .collect()
}

/// A quarter-circle-like arc from `a` (heading `ha`) to `b`, as a quadratic Bezier through the corner.
pub fn arc_points(a: (f64, f64), corner: (f64, f64), b: (f64, f64), n: usize) -> Vec<MapPoint> {
    (0..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            let u = 1.0 - t;
            MapPoint {
                x: u * u * a.0 + 2.0 * u * t * corner.0 + t * t * b.0,
                y: u * u * a.1 + 2.0 * u * t * corner.1 + t * t * b.1,
                z: 0.0,
            }
        })
        .collect()
}

pub fn lane(id: i64, polyline: Vec<MapPoint>, exits: &[i64]) -> MapFeature {
    MapFeature {
        id,
        kind: Some(MapFeatureKind::Lane(Lane {
            speed_limit_mph: 25.0,
            lane_type: LaneType::SurfaceStreet,
            polyline,
            exit_lanes: exits.to_vec(),
            ..Default::default()
        })),
    }
}

/// Marks `b` as the right neighbour of `a` (and `a` as the left neighbour of `b`) over their whole length.
pub fn make_neighbours(features: &mut [MapFeature], a: i64, b: i64) {
    let len = |fs: &[MapFeature], id: i64| {
        fs.iter()
            .find(|f| f.id == id)
            .and_then(|f| match &f.kind {
                Some(MapFeatureKind::Lane(l)) => Some(l.polyline.len() as i32),
                _ => None,
            })
            .unwrap_or(0)
    };
    let (la, lb) = (len(features, a), len(features, b));
    for f in features.iter_mut() {
        if let Some(MapFeatureKind::Lane(l)) = &mut f.kind {
            let nb = |fid, ls: i32, ln: i32| LaneNeighbor {
                feature_id: fid,
                self_start_index: 0,
                self_end_index: ls - 1,
                neighbor_start_index: 0,
                neighbor_end_index: ln - 1,
                boundaries: vec![],
            };
            if f.id == a {
                l.right_neighbors.push(nb(b, la, lb));
            } else if f.id == b {
                l.left_neighbors.push(nb(a, lb, la));
            }
        }
    }
}

/// Lane ids of [`t_junction`].
pub mod t_ids {
    /// Northbound approach, left lane (x = 1.75) and right lane (x = 5.5).
    pub const APPROACH_LEFT: i64 = 1;
    pub const APPROACH_RIGHT: i64 = 2;
    /// Left turn from APPROACH_LEFT into the westbound lane, right turn from APPROACH_RIGHT eastbound.
    pub const LEFT_TURN: i64 = 3;
    pub const RIGHT_TURN: i64 = 4;
    pub const WEST_OUT: i64 = 5;
    pub const EAST_OUT: i64 = 6;
    /// The through lanes of the crossing road (not reachable from the approach).
    pub const EAST_IN: i64 = 7;
    pub const WEST_IN: i64 = 8;
}

/// A T junction: a two-lane northbound road from the south ends at an east-west road (y = 0).
/// The left approach lane turns left (west), the right one turns right (east); they are neighbours.
/// Road edges, a centre line and a crosswalk make the picture complete.
pub fn t_junction_map() -> Vec<MapFeature> {
    use t_ids::*;
    let sp = 0.5;
    let mut f = vec![
        lane(
            APPROACH_LEFT,
            line_points((1.75, -120.0), (1.75, -9.0), sp),
            &[LEFT_TURN],
        ),
        lane(
            APPROACH_RIGHT,
            line_points((5.5, -120.0), (5.5, -9.0), sp),
            &[RIGHT_TURN],
        ),
        lane(
            LEFT_TURN,
            arc_points((1.75, -9.0), (1.75, 1.75), (-9.0, 1.75), 30),
            &[WEST_OUT],
        ),
        lane(
            RIGHT_TURN,
            arc_points((5.5, -9.0), (5.5, -1.75), (9.0, -1.75), 12),
            &[EAST_OUT],
        ),
        lane(WEST_OUT, line_points((-9.0, 1.75), (-150.0, 1.75), sp), &[]),
        lane(EAST_OUT, line_points((9.0, -1.75), (150.0, -1.75), sp), &[]),
        lane(
            EAST_IN,
            line_points((-150.0, -1.75), (-9.0, -1.75), sp),
            &[],
        ),
        lane(WEST_IN, line_points((150.0, 1.75), (9.0, 1.75), sp), &[]),
    ];
    make_neighbours(&mut f, APPROACH_LEFT, APPROACH_RIGHT);
    let edge = |id, pts| MapFeature {
        id,
        kind: Some(MapFeatureKind::RoadEdge {
            edge_type: RoadEdgeType::Boundary,
            polyline: pts,
        }),
    };
    f.push(edge(20, line_points((-150.0, 3.5), (150.0, 3.5), 1.0)));
    f.push(edge(21, line_points((-150.0, -3.5), (-3.5, -3.5), 1.0)));
    f.push(edge(22, line_points((-3.5, -3.5), (-3.5, -120.0), 1.0)));
    f.push(edge(23, line_points((7.5, -120.0), (7.5, -3.5), 1.0)));
    f.push(edge(24, line_points((7.5, -3.5), (150.0, -3.5), 1.0)));
    f.push(MapFeature {
        id: 30,
        kind: Some(MapFeatureKind::RoadLine {
            line_type: RoadLineType::SolidDoubleYellow,
            polyline: line_points((-150.0, 0.0), (150.0, 0.0), 1.0),
        }),
    });
    f.push(MapFeature {
        id: 31,
        kind: Some(MapFeatureKind::RoadLine {
            line_type: RoadLineType::BrokenSingleWhite,
            polyline: line_points((3.6, -120.0), (3.6, -10.0), 1.0),
        }),
    });
    let cw = |x: f64, y: f64| MapPoint { x, y, z: 0.0 };
    f.push(MapFeature {
        id: 40,
        kind: Some(MapFeatureKind::Crosswalk {
            polygon: vec![cw(-3.5, -6.0), cw(7.5, -6.0), cw(7.5, -9.0), cw(-3.5, -9.0)],
        }),
    });
    f
}

/// [`t_junction_map`] with an SDC vehicle in the left approach lane 30 m before the junction (10 m/s north),
/// a vehicle behind it in the right lane, an oncoming westbound car, a pedestrian and a cyclist;
/// tracks_to_predict = the SDC, the pedestrian and the cyclist.
pub fn t_junction() -> Scenario {
    let north = std::f32::consts::FRAC_PI_2;
    let tracks = vec![
        straight_track(100, ObjectType::Vehicle, 1.75, -30.0, north, 10.0),
        straight_track(101, ObjectType::Vehicle, 5.5, -45.0, north, 8.0),
        straight_track(
            102,
            ObjectType::Vehicle,
            40.0,
            1.75,
            std::f32::consts::PI,
            9.0,
        ),
        straight_track(103, ObjectType::Pedestrian, -5.0, -7.5, 0.0, 1.2),
        straight_track(104, ObjectType::Cyclist, 6.8, -60.0, north, 4.0),
    ];
    Scenario {
        scenario_id: "toy_t_junction".into(),
        timestamps_seconds: (0..NUM_STEPS).map(|t| t as f64 * 0.1).collect(),
        current_time_index: CURRENT_TIME_INDEX as i32,
        tracks,
        dynamic_map_states: vec![Default::default(); NUM_STEPS],
        map_features: t_junction_map(),
        sdc_track_index: 0,
        objects_of_interest: vec![],
        tracks_to_predict: [0, 3, 4]
            .iter()
            .map(|&i| RequiredPrediction {
                track_index: i,
                ..Default::default()
            })
            .collect(),
    }
}
