//! WOMD's `scenario.proto` and `map.proto` messages, hand-written with `prost` derives (no protoc, no
//! build.rs), and their conversion to and from the plain types of `scenario::types`.
//!
//! Field numbers and types follow `shared/reference/womd_metrics.md` section 5. Enums are carried as
//! `int32` (same varint wire encoding) and checked when converting, so an undefined enum number is an
//! error naming the field. prost's decoder accepts packed and unpacked repeated scalars, skips unknown
//! fields (e.g. `compressed_frame_laser_data=12`) and accepts any field order; the encoder writes repeated
//! scalars the way the real files do (timestamps, stop-sign lanes and objects_of_interest unpacked,
//! entry/exit lanes packed). Scalars use proto3-style "omit the default" encoding, which decodes to the
//! same values as proto2's explicit defaults.

use super::types::*;

/// `MapPoint`.
#[derive(Clone, Copy, PartialEq, prost::Message)]
pub struct PMapPoint {
    #[prost(double, tag = "1")]
    pub x: f64,
    #[prost(double, tag = "2")]
    pub y: f64,
    #[prost(double, tag = "3")]
    pub z: f64,
}

/// `ObjectState` (there is no field 1).
#[derive(Clone, Copy, PartialEq, prost::Message)]
pub struct PObjectState {
    #[prost(double, tag = "2")]
    pub center_x: f64,
    #[prost(double, tag = "3")]
    pub center_y: f64,
    #[prost(double, tag = "4")]
    pub center_z: f64,
    #[prost(float, tag = "5")]
    pub length: f32,
    #[prost(float, tag = "6")]
    pub width: f32,
    #[prost(float, tag = "7")]
    pub height: f32,
    #[prost(float, tag = "8")]
    pub heading: f32,
    #[prost(float, tag = "9")]
    pub velocity_x: f32,
    #[prost(float, tag = "10")]
    pub velocity_y: f32,
    #[prost(bool, tag = "11")]
    pub valid: bool,
}

/// `Track`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct PTrack {
    #[prost(int32, tag = "1")]
    pub id: i32,
    #[prost(int32, tag = "2")]
    pub object_type: i32,
    #[prost(message, repeated, tag = "3")]
    pub states: Vec<PObjectState>,
}

/// `TrafficSignalLaneState`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct PTrafficSignalLaneState {
    #[prost(int64, tag = "1")]
    pub lane: i64,
    #[prost(int32, tag = "2")]
    pub state: i32,
    #[prost(message, optional, tag = "3")]
    pub stop_point: Option<PMapPoint>,
}

/// `DynamicMapState`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct PDynamicMapState {
    #[prost(message, repeated, tag = "1")]
    pub lane_states: Vec<PTrafficSignalLaneState>,
}

/// `RequiredPrediction`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct PRequiredPrediction {
    #[prost(int32, tag = "1")]
    pub track_index: i32,
    #[prost(int32, tag = "2")]
    pub difficulty: i32,
}

/// `BoundarySegment`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct PBoundarySegment {
    #[prost(int32, tag = "1")]
    pub lane_start_index: i32,
    #[prost(int32, tag = "2")]
    pub lane_end_index: i32,
    #[prost(int64, tag = "3")]
    pub boundary_feature_id: i64,
    #[prost(int32, tag = "4")]
    pub boundary_type: i32,
}

/// `LaneNeighbor`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct PLaneNeighbor {
    #[prost(int64, tag = "1")]
    pub feature_id: i64,
    #[prost(int32, tag = "2")]
    pub self_start_index: i32,
    #[prost(int32, tag = "3")]
    pub self_end_index: i32,
    #[prost(int32, tag = "4")]
    pub neighbor_start_index: i32,
    #[prost(int32, tag = "5")]
    pub neighbor_end_index: i32,
    #[prost(message, repeated, tag = "6")]
    pub boundaries: Vec<PBoundarySegment>,
}

/// `LaneCenter`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct PLaneCenter {
    #[prost(double, tag = "1")]
    pub speed_limit_mph: f64,
    #[prost(int32, tag = "2")]
    pub lane_type: i32,
    #[prost(bool, tag = "3")]
    pub interpolating: bool,
    #[prost(message, repeated, tag = "8")]
    pub polyline: Vec<PMapPoint>,
    #[prost(int64, repeated, packed = "true", tag = "9")]
    pub entry_lanes: Vec<i64>,
    #[prost(int64, repeated, packed = "true", tag = "10")]
    pub exit_lanes: Vec<i64>,
    #[prost(message, repeated, tag = "11")]
    pub left_neighbors: Vec<PLaneNeighbor>,
    #[prost(message, repeated, tag = "12")]
    pub right_neighbors: Vec<PLaneNeighbor>,
    #[prost(message, repeated, tag = "13")]
    pub left_boundaries: Vec<PBoundarySegment>,
    #[prost(message, repeated, tag = "14")]
    pub right_boundaries: Vec<PBoundarySegment>,
}

/// `RoadLine` and `RoadEdge` (same shape: type=1, polyline=2).
#[derive(Clone, PartialEq, prost::Message)]
pub struct PTypedPolyline {
    #[prost(int32, tag = "1")]
    pub line_type: i32,
    #[prost(message, repeated, tag = "2")]
    pub polyline: Vec<PMapPoint>,
}

/// `StopSign`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct PStopSign {
    #[prost(int64, repeated, packed = "false", tag = "1")]
    pub lane: Vec<i64>,
    #[prost(message, optional, tag = "2")]
    pub position: Option<PMapPoint>,
}

/// `Crosswalk`, `SpeedBump` and `Driveway` (same shape: polygon=1).
#[derive(Clone, PartialEq, prost::Message)]
pub struct PPolygon {
    #[prost(message, repeated, tag = "1")]
    pub polygon: Vec<PMapPoint>,
}

/// The `feature_data` oneof of `MapFeature`.
#[derive(Clone, PartialEq, prost::Oneof)]
pub enum PFeatureData {
    #[prost(message, tag = "3")]
    Lane(PLaneCenter),
    #[prost(message, tag = "4")]
    RoadLine(PTypedPolyline),
    #[prost(message, tag = "5")]
    RoadEdge(PTypedPolyline),
    #[prost(message, tag = "7")]
    StopSign(PStopSign),
    #[prost(message, tag = "8")]
    Crosswalk(PPolygon),
    #[prost(message, tag = "9")]
    SpeedBump(PPolygon),
    #[prost(message, tag = "10")]
    Driveway(PPolygon),
}

/// `MapFeature`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct PMapFeature {
    #[prost(int64, tag = "1")]
    pub id: i64,
    #[prost(oneof = "PFeatureData", tags = "3, 4, 5, 7, 8, 9, 10")]
    pub feature_data: Option<PFeatureData>,
}

/// `Scenario` (fields 12 and 13, laser data and camera tokens, are skipped as unknown fields).
#[derive(Clone, PartialEq, prost::Message)]
pub struct PScenario {
    #[prost(double, repeated, packed = "false", tag = "1")]
    pub timestamps_seconds: Vec<f64>,
    #[prost(message, repeated, tag = "2")]
    pub tracks: Vec<PTrack>,
    #[prost(int32, repeated, packed = "false", tag = "4")]
    pub objects_of_interest: Vec<i32>,
    #[prost(string, tag = "5")]
    pub scenario_id: String,
    #[prost(int32, tag = "6")]
    pub sdc_track_index: i32,
    #[prost(message, repeated, tag = "7")]
    pub dynamic_map_states: Vec<PDynamicMapState>,
    #[prost(message, repeated, tag = "8")]
    pub map_features: Vec<PMapFeature>,
    #[prost(int32, tag = "10")]
    pub current_time_index: i32,
    #[prost(message, repeated, tag = "11")]
    pub tracks_to_predict: Vec<PRequiredPrediction>,
}

// ---------------------------------------------------------------------------------------------------
// Enum numbers <-> plain enums. An undefined number is reported with the field path.

fn bad_enum(field: &str, v: i32) -> String {
    format!("{field}: undefined enum value {v}")
}

fn object_type(v: i32, field: impl FnOnce() -> String) -> Result<ObjectType, String> {
    ObjectType::from_i32(v).ok_or_else(|| bad_enum(&field(), v))
}

fn lane_type(v: i32, field: impl FnOnce() -> String) -> Result<LaneType, String> {
    Ok(match v {
        0 => LaneType::Undefined,
        1 => LaneType::Freeway,
        2 => LaneType::SurfaceStreet,
        3 => LaneType::BikeLane,
        _ => return Err(bad_enum(&field(), v)),
    })
}

fn road_line_type(v: i32, field: impl FnOnce() -> String) -> Result<RoadLineType, String> {
    use RoadLineType::*;
    Ok(match v {
        0 => Unknown,
        1 => BrokenSingleWhite,
        2 => SolidSingleWhite,
        3 => SolidDoubleWhite,
        4 => BrokenSingleYellow,
        5 => BrokenDoubleYellow,
        6 => SolidSingleYellow,
        7 => SolidDoubleYellow,
        8 => PassingDoubleYellow,
        _ => return Err(bad_enum(&field(), v)),
    })
}

fn road_edge_type(v: i32, field: impl FnOnce() -> String) -> Result<RoadEdgeType, String> {
    Ok(match v {
        0 => RoadEdgeType::Unknown,
        1 => RoadEdgeType::Boundary,
        2 => RoadEdgeType::Median,
        _ => return Err(bad_enum(&field(), v)),
    })
}

fn signal_state(v: i32, field: impl FnOnce() -> String) -> Result<SignalState, String> {
    use SignalState::*;
    Ok(match v {
        0 => Unknown,
        1 => ArrowStop,
        2 => ArrowCaution,
        3 => ArrowGo,
        4 => Stop,
        5 => Caution,
        6 => Go,
        7 => FlashingStop,
        8 => FlashingCaution,
        _ => return Err(bad_enum(&field(), v)),
    })
}

fn difficulty(v: i32, field: impl FnOnce() -> String) -> Result<Difficulty, String> {
    Ok(match v {
        0 => Difficulty::None,
        1 => Difficulty::Level1,
        2 => Difficulty::Level2,
        _ => return Err(bad_enum(&field(), v)),
    })
}

// ---------------------------------------------------------------------------------------------------
// proto -> plain

fn point(p: &PMapPoint) -> MapPoint {
    MapPoint {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

fn points(ps: &[PMapPoint]) -> Vec<MapPoint> {
    ps.iter().map(point).collect()
}

fn boundaries(
    bs: &[PBoundarySegment],
    field: &dyn Fn() -> String,
) -> Result<Vec<BoundarySegment>, String> {
    bs.iter()
        .enumerate()
        .map(|(i, b)| {
            Ok(BoundarySegment {
                lane_start_index: b.lane_start_index,
                lane_end_index: b.lane_end_index,
                boundary_feature_id: b.boundary_feature_id,
                boundary_type: road_line_type(b.boundary_type, || {
                    format!("{}[{i}].boundary_type", field())
                })?,
            })
        })
        .collect()
}

fn neighbors(
    ns: &[PLaneNeighbor],
    field: &dyn Fn() -> String,
) -> Result<Vec<LaneNeighbor>, String> {
    ns.iter()
        .enumerate()
        .map(|(i, n)| {
            Ok(LaneNeighbor {
                feature_id: n.feature_id,
                self_start_index: n.self_start_index,
                self_end_index: n.self_end_index,
                neighbor_start_index: n.neighbor_start_index,
                neighbor_end_index: n.neighbor_end_index,
                boundaries: boundaries(&n.boundaries, &|| format!("{}[{i}].boundaries", field()))?,
            })
        })
        .collect()
}

fn map_feature(f: &PMapFeature, fi: usize) -> Result<MapFeature, String> {
    let kind = match &f.feature_data {
        None => None,
        Some(PFeatureData::Lane(l)) => {
            let lf = |s: &str| format!("map_features[{fi}] (id {}).lane.{s}", f.id);
            Some(MapFeatureKind::Lane(Lane {
                speed_limit_mph: l.speed_limit_mph,
                lane_type: lane_type(l.lane_type, || lf("type"))?,
                interpolating: l.interpolating,
                polyline: points(&l.polyline),
                entry_lanes: l.entry_lanes.clone(),
                exit_lanes: l.exit_lanes.clone(),
                left_boundaries: boundaries(&l.left_boundaries, &|| lf("left_boundaries"))?,
                right_boundaries: boundaries(&l.right_boundaries, &|| lf("right_boundaries"))?,
                left_neighbors: neighbors(&l.left_neighbors, &|| lf("left_neighbors"))?,
                right_neighbors: neighbors(&l.right_neighbors, &|| lf("right_neighbors"))?,
            }))
        }
        Some(PFeatureData::RoadLine(l)) => Some(MapFeatureKind::RoadLine {
            line_type: road_line_type(l.line_type, || {
                format!("map_features[{fi}] (id {}).road_line.type", f.id)
            })?,
            polyline: points(&l.polyline),
        }),
        Some(PFeatureData::RoadEdge(l)) => Some(MapFeatureKind::RoadEdge {
            edge_type: road_edge_type(l.line_type, || {
                format!("map_features[{fi}] (id {}).road_edge.type", f.id)
            })?,
            polyline: points(&l.polyline),
        }),
        Some(PFeatureData::StopSign(s)) => Some(MapFeatureKind::StopSign {
            lanes: s.lane.clone(),
            position: s.position.as_ref().map(point).unwrap_or_default(),
        }),
        Some(PFeatureData::Crosswalk(p)) => Some(MapFeatureKind::Crosswalk {
            polygon: points(&p.polygon),
        }),
        Some(PFeatureData::SpeedBump(p)) => Some(MapFeatureKind::SpeedBump {
            polygon: points(&p.polygon),
        }),
        Some(PFeatureData::Driveway(p)) => Some(MapFeatureKind::Driveway {
            polygon: points(&p.polygon),
        }),
    };
    Ok(MapFeature { id: f.id, kind })
}

/// Converts a decoded message to the plain type. Errors name the offending field; structural checks
/// (lengths, indices) are `Scenario::validate`'s job.
pub fn from_proto(p: &PScenario) -> Result<Scenario, String> {
    let mut tracks = Vec::with_capacity(p.tracks.len());
    for (ti, t) in p.tracks.iter().enumerate() {
        let states = t
            .states
            .iter()
            .map(|s| ObjectState {
                center_x: s.center_x,
                center_y: s.center_y,
                center_z: s.center_z,
                length: s.length,
                width: s.width,
                height: s.height,
                heading: s.heading,
                velocity_x: s.velocity_x,
                velocity_y: s.velocity_y,
                valid: s.valid,
            })
            .collect();
        tracks.push(Track {
            id: t.id,
            object_type: object_type(t.object_type, || {
                format!("tracks[{ti}] (id {}).object_type", t.id)
            })?,
            states,
        });
    }
    let mut dynamic_map_states = Vec::with_capacity(p.dynamic_map_states.len());
    for (di, d) in p.dynamic_map_states.iter().enumerate() {
        let mut lane_states = Vec::with_capacity(d.lane_states.len());
        for (li, l) in d.lane_states.iter().enumerate() {
            lane_states.push(TrafficSignalLaneState {
                lane: l.lane,
                state: signal_state(l.state, || {
                    format!("dynamic_map_states[{di}].lane_states[{li}].state")
                })?,
                stop_point: l.stop_point.as_ref().map(point).unwrap_or_default(),
            });
        }
        dynamic_map_states.push(DynamicMapState { lane_states });
    }
    let map_features = p
        .map_features
        .iter()
        .enumerate()
        .map(|(fi, f)| map_feature(f, fi))
        .collect::<Result<_, _>>()?;
    let tracks_to_predict = p
        .tracks_to_predict
        .iter()
        .enumerate()
        .map(|(i, r)| {
            Ok(RequiredPrediction {
                track_index: r.track_index,
                difficulty: difficulty(r.difficulty, || {
                    format!("tracks_to_predict[{i}].difficulty")
                })?,
            })
        })
        .collect::<Result<_, String>>()?;
    Ok(Scenario {
        scenario_id: p.scenario_id.clone(),
        timestamps_seconds: p.timestamps_seconds.clone(),
        current_time_index: p.current_time_index,
        tracks,
        dynamic_map_states,
        map_features,
        sdc_track_index: p.sdc_track_index,
        objects_of_interest: p.objects_of_interest.clone(),
        tracks_to_predict,
    })
}

// ---------------------------------------------------------------------------------------------------
// plain -> proto

fn ppoint(p: &MapPoint) -> PMapPoint {
    PMapPoint {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

fn ppoints(ps: &[MapPoint]) -> Vec<PMapPoint> {
    ps.iter().map(ppoint).collect()
}

fn pboundaries(bs: &[BoundarySegment]) -> Vec<PBoundarySegment> {
    bs.iter()
        .map(|b| PBoundarySegment {
            lane_start_index: b.lane_start_index,
            lane_end_index: b.lane_end_index,
            boundary_feature_id: b.boundary_feature_id,
            boundary_type: b.boundary_type as i32,
        })
        .collect()
}

fn pneighbors(ns: &[LaneNeighbor]) -> Vec<PLaneNeighbor> {
    ns.iter()
        .map(|n| PLaneNeighbor {
            feature_id: n.feature_id,
            self_start_index: n.self_start_index,
            self_end_index: n.self_end_index,
            neighbor_start_index: n.neighbor_start_index,
            neighbor_end_index: n.neighbor_end_index,
            boundaries: pboundaries(&n.boundaries),
        })
        .collect()
}

fn pfeature(f: &MapFeature) -> PMapFeature {
    let feature_data = f.kind.as_ref().map(|k| match k {
        MapFeatureKind::Lane(l) => PFeatureData::Lane(PLaneCenter {
            speed_limit_mph: l.speed_limit_mph,
            lane_type: l.lane_type as i32,
            interpolating: l.interpolating,
            polyline: ppoints(&l.polyline),
            entry_lanes: l.entry_lanes.clone(),
            exit_lanes: l.exit_lanes.clone(),
            left_neighbors: pneighbors(&l.left_neighbors),
            right_neighbors: pneighbors(&l.right_neighbors),
            left_boundaries: pboundaries(&l.left_boundaries),
            right_boundaries: pboundaries(&l.right_boundaries),
        }),
        MapFeatureKind::RoadLine {
            line_type,
            polyline,
        } => PFeatureData::RoadLine(PTypedPolyline {
            line_type: *line_type as i32,
            polyline: ppoints(polyline),
        }),
        MapFeatureKind::RoadEdge {
            edge_type,
            polyline,
        } => PFeatureData::RoadEdge(PTypedPolyline {
            line_type: *edge_type as i32,
            polyline: ppoints(polyline),
        }),
        MapFeatureKind::StopSign { lanes, position } => PFeatureData::StopSign(PStopSign {
            lane: lanes.clone(),
            position: Some(ppoint(position)),
        }),
        MapFeatureKind::Crosswalk { polygon } => PFeatureData::Crosswalk(PPolygon {
            polygon: ppoints(polygon),
        }),
        MapFeatureKind::SpeedBump { polygon } => PFeatureData::SpeedBump(PPolygon {
            polygon: ppoints(polygon),
        }),
        MapFeatureKind::Driveway { polygon } => PFeatureData::Driveway(PPolygon {
            polygon: ppoints(polygon),
        }),
    });
    PMapFeature {
        id: f.id,
        feature_data,
    }
}

/// Converts the plain type to the wire message (lossless: `from_proto(&to_proto(s)) == s`).
pub fn to_proto(s: &Scenario) -> PScenario {
    PScenario {
        timestamps_seconds: s.timestamps_seconds.clone(),
        tracks: s
            .tracks
            .iter()
            .map(|t| PTrack {
                id: t.id,
                object_type: t.object_type as i32,
                states: t
                    .states
                    .iter()
                    .map(|s| PObjectState {
                        center_x: s.center_x,
                        center_y: s.center_y,
                        center_z: s.center_z,
                        length: s.length,
                        width: s.width,
                        height: s.height,
                        heading: s.heading,
                        velocity_x: s.velocity_x,
                        velocity_y: s.velocity_y,
                        valid: s.valid,
                    })
                    .collect(),
            })
            .collect(),
        objects_of_interest: s.objects_of_interest.clone(),
        scenario_id: s.scenario_id.clone(),
        sdc_track_index: s.sdc_track_index,
        dynamic_map_states: s
            .dynamic_map_states
            .iter()
            .map(|d| PDynamicMapState {
                lane_states: d
                    .lane_states
                    .iter()
                    .map(|l| PTrafficSignalLaneState {
                        lane: l.lane,
                        state: l.state as i32,
                        stop_point: Some(ppoint(&l.stop_point)),
                    })
                    .collect(),
            })
            .collect(),
        map_features: s.map_features.iter().map(pfeature).collect(),
        current_time_index: s.current_time_index,
        tracks_to_predict: s
            .tracks_to_predict
            .iter()
            .map(|r| PRequiredPrediction {
                track_index: r.track_index,
                difficulty: r.difficulty as i32,
            })
            .collect(),
    }
}

/// Decodes one serialized `Scenario` message into the plain type (no structural validation).
pub fn decode_scenario(bytes: &[u8]) -> Result<Scenario, DecodeFailure> {
    use prost::Message;
    let p = PScenario::decode(bytes).map_err(DecodeFailure::Wire)?;
    from_proto(&p).map_err(DecodeFailure::Field)
}

/// Serializes a Scenario as a `Scenario` protobuf message.
pub fn encode_scenario(s: &Scenario) -> Vec<u8> {
    use prost::Message;
    to_proto(s).encode_to_vec()
}

/// Why `decode_scenario` failed: the bytes are not a well-formed message, or a field holds a value the
/// schema does not define.
#[derive(Debug, Clone, PartialEq)]
pub enum DecodeFailure {
    Wire(prost::DecodeError),
    Field(String),
}
