//! The in-memory Scenario: everything of WOMD's `Scenario` proto that features, models and metrics use.
//!
//! Field semantics follow `shared/reference/womd_metrics.md` section 5 (scenario.proto / map.proto).
//! These are plain Rust types, independent of the wire format: `scenario::proto` converts to and from
//! the protobuf messages, and the synthetic world builds them directly. Enum values keep the proto's
//! numbers (`as i32` gives the wire value). Headings are stored as in the files (not normalised).

use serde::{Deserialize, Serialize};

/// Number of states per track in WOMD (1.1 s history at 10 Hz incl. current + 8 s future).
pub const NUM_STEPS: usize = 91;
/// Index of the current time step in WOMD.
pub const CURRENT_TIME_INDEX: usize = 10;

/// `Track.ObjectType`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
pub enum ObjectType {
    #[default]
    Unset = 0,
    Vehicle = 1,
    Pedestrian = 2,
    Cyclist = 3,
    Other = 4,
}

impl ObjectType {
    /// From the proto enum number; `None` for a number the proto does not define, so callers can report it.
    pub fn from_i32(v: i32) -> Option<Self> {
        Some(match v {
            0 => Self::Unset,
            1 => Self::Vehicle,
            2 => Self::Pedestrian,
            3 => Self::Cyclist,
            4 => Self::Other,
            _ => return None,
        })
    }
    /// The proto's name (`TYPE_VEHICLE`, ...), as used by MTR and Waymo's metric breakdowns.
    pub fn proto_name(self) -> &'static str {
        match self {
            Self::Unset => "TYPE_UNSET",
            Self::Vehicle => "TYPE_VEHICLE",
            Self::Pedestrian => "TYPE_PEDESTRIAN",
            Self::Cyclist => "TYPE_CYCLIST",
            Self::Other => "TYPE_OTHER",
        }
    }
}

/// `ObjectState`: one track's state at one time step. Values of invalid states are meaningless.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ObjectState {
    pub center_x: f64,
    pub center_y: f64,
    pub center_z: f64,
    pub length: f32,
    pub width: f32,
    pub height: f32,
    pub heading: f32,
    pub velocity_x: f32,
    pub velocity_y: f32,
    pub valid: bool,
}

/// `Track`: an object's id, type and its states (91 in WOMD, one per timestamp).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Track {
    pub id: i32,
    pub object_type: ObjectType,
    pub states: Vec<ObjectState>,
}

/// `MapPoint`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MapPoint {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `LaneCenter.LaneType`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum LaneType {
    #[default]
    Undefined = 0,
    Freeway = 1,
    SurfaceStreet = 2,
    BikeLane = 3,
}

/// `RoadLine.RoadLineType` (also the type of lane boundaries).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum RoadLineType {
    #[default]
    Unknown = 0,
    BrokenSingleWhite = 1,
    SolidSingleWhite = 2,
    SolidDoubleWhite = 3,
    BrokenSingleYellow = 4,
    BrokenDoubleYellow = 5,
    SolidSingleYellow = 6,
    SolidDoubleYellow = 7,
    PassingDoubleYellow = 8,
}

/// `RoadEdge.RoadEdgeType`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum RoadEdgeType {
    #[default]
    Unknown = 0,
    Boundary = 1,
    Median = 2,
}

/// `BoundarySegment`: which part of a lane a road line / edge bounds.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct BoundarySegment {
    pub lane_start_index: i32,
    pub lane_end_index: i32,
    pub boundary_feature_id: i64,
    pub boundary_type: RoadLineType,
}

/// `LaneNeighbor`: a left or right neighbouring lane over an index range of this lane.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LaneNeighbor {
    pub feature_id: i64,
    pub self_start_index: i32,
    pub self_end_index: i32,
    pub neighbor_start_index: i32,
    pub neighbor_end_index: i32,
    pub boundaries: Vec<BoundarySegment>,
}

/// `LaneCenter`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Lane {
    pub speed_limit_mph: f64,
    pub lane_type: LaneType,
    pub interpolating: bool,
    pub polyline: Vec<MapPoint>,
    pub entry_lanes: Vec<i64>,
    pub exit_lanes: Vec<i64>,
    pub left_boundaries: Vec<BoundarySegment>,
    pub right_boundaries: Vec<BoundarySegment>,
    pub left_neighbors: Vec<LaneNeighbor>,
    pub right_neighbors: Vec<LaneNeighbor>,
}

/// The `feature_data` oneof of `MapFeature`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum MapFeatureKind {
    Lane(Lane),
    RoadLine {
        line_type: RoadLineType,
        polyline: Vec<MapPoint>,
    },
    RoadEdge {
        edge_type: RoadEdgeType,
        polyline: Vec<MapPoint>,
    },
    StopSign {
        lanes: Vec<i64>,
        position: MapPoint,
    },
    /// Polygons are implicitly closed (the last point connects to the first).
    Crosswalk {
        polygon: Vec<MapPoint>,
    },
    SpeedBump {
        polygon: Vec<MapPoint>,
    },
    Driveway {
        polygon: Vec<MapPoint>,
    },
}

/// `MapFeature`: an id (unique in the scenario; lanes refer to each other by it) and its data.
/// `kind` is `None` when the file's oneof was empty (seen in the wild; such features carry no geometry).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapFeature {
    pub id: i64,
    pub kind: Option<MapFeatureKind>,
}

/// `TrafficSignalLaneState.State`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum SignalState {
    #[default]
    Unknown = 0,
    ArrowStop = 1,
    ArrowCaution = 2,
    ArrowGo = 3,
    Stop = 4,
    Caution = 5,
    Go = 6,
    FlashingStop = 7,
    FlashingCaution = 8,
}

/// `TrafficSignalLaneState`: the signal controlling one lane at one step.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TrafficSignalLaneState {
    pub lane: i64,
    pub state: SignalState,
    pub stop_point: MapPoint,
}

/// `DynamicMapState`: all signal states at one time step.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DynamicMapState {
    pub lane_states: Vec<TrafficSignalLaneState>,
}

/// `RequiredPrediction.DifficultyLevel`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum Difficulty {
    #[default]
    None = 0,
    Level1 = 1,
    Level2 = 2,
}

/// `RequiredPrediction`: a track (by index into `tracks`) that must be predicted.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RequiredPrediction {
    pub track_index: i32,
    pub difficulty: Difficulty,
}

/// `Scenario`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Scenario {
    pub scenario_id: String,
    pub timestamps_seconds: Vec<f64>,
    pub current_time_index: i32,
    pub tracks: Vec<Track>,
    /// One per timestamp.
    pub dynamic_map_states: Vec<DynamicMapState>,
    pub map_features: Vec<MapFeature>,
    pub sdc_track_index: i32,
    /// Object ids (not track indices).
    pub objects_of_interest: Vec<i32>,
    pub tracks_to_predict: Vec<RequiredPrediction>,
}

// ---------------------------------------------------------------------------------------------------
// Helpers (additive): lookups. Structural validation: `validate.rs`.

impl MapFeature {
    /// The lane data, when this feature is a lane.
    pub fn as_lane(&self) -> Option<&Lane> {
        match &self.kind {
            Some(MapFeatureKind::Lane(l)) => Some(l),
            _ => None,
        }
    }

    /// The feature's kind as the snake-case name of its proto oneof field (`lane`, `road_line`, ...).
    pub fn kind_name(&self) -> Option<&'static str> {
        self.kind.as_ref().map(MapFeatureKind::name)
    }
}

impl MapFeatureKind {
    /// The snake-case name of the proto oneof field.
    pub fn name(&self) -> &'static str {
        match self {
            MapFeatureKind::Lane(_) => "lane",
            MapFeatureKind::RoadLine { .. } => "road_line",
            MapFeatureKind::RoadEdge { .. } => "road_edge",
            MapFeatureKind::StopSign { .. } => "stop_sign",
            MapFeatureKind::Crosswalk { .. } => "crosswalk",
            MapFeatureKind::SpeedBump { .. } => "speed_bump",
            MapFeatureKind::Driveway { .. } => "driveway",
        }
    }

    /// Number of geometry points: polyline points, polygon points, 1 for a stop sign.
    pub fn num_points(&self) -> usize {
        match self {
            MapFeatureKind::Lane(l) => l.polyline.len(),
            MapFeatureKind::RoadLine { polyline, .. }
            | MapFeatureKind::RoadEdge { polyline, .. } => polyline.len(),
            MapFeatureKind::StopSign { .. } => 1,
            MapFeatureKind::Crosswalk { polygon }
            | MapFeatureKind::SpeedBump { polygon }
            | MapFeatureKind::Driveway { polygon } => polygon.len(),
        }
    }
}

impl Track {
    /// Number of valid states.
    pub fn num_valid(&self) -> usize {
        self.states.iter().filter(|s| s.valid).count()
    }

    /// The state at `step` if it exists and is valid.
    pub fn valid_state(&self, step: usize) -> Option<&ObjectState> {
        self.states.get(step).filter(|s| s.valid)
    }
}

impl Scenario {
    /// Index of the track with object id `id`.
    pub fn track_index_by_id(&self, id: i32) -> Option<usize> {
        self.tracks.iter().position(|t| t.id == id)
    }

    /// The track with object id `id`.
    pub fn track_by_id(&self, id: i32) -> Option<&Track> {
        self.tracks.iter().find(|t| t.id == id)
    }

    /// The self-driving car's track, when `sdc_track_index` is in range.
    pub fn sdc_track(&self) -> Option<&Track> {
        usize::try_from(self.sdc_track_index)
            .ok()
            .and_then(|i| self.tracks.get(i))
    }

    /// `current_time_index` as an index (0 when negative; `validate` rejects that).
    pub fn current_index(&self) -> usize {
        usize::try_from(self.current_time_index).unwrap_or(0)
    }

    /// Number of time steps (timestamps).
    pub fn num_steps(&self) -> usize {
        self.timestamps_seconds.len()
    }

    /// Map feature with id `id`.
    pub fn map_feature_by_id(&self, id: i64) -> Option<&MapFeature> {
        self.map_features.iter().find(|f| f.id == id)
    }

    /// All lanes, keyed by feature id (for lane-graph walks: entry/exit lanes and neighbours are ids).
    pub fn lanes_by_id(&self) -> std::collections::HashMap<i64, &Lane> {
        self.map_features
            .iter()
            .filter_map(|f| f.as_lane().map(|l| (f.id, l)))
            .collect()
    }

    /// Map feature index keyed by id.
    pub fn feature_index_by_id(&self) -> std::collections::HashMap<i64, usize> {
        self.map_features
            .iter()
            .enumerate()
            .map(|(i, f)| (f.id, i))
            .collect()
    }

    /// Tracks to predict as `(track index, &Track, difficulty)`, skipping out-of-range indices.
    pub fn predicted_tracks(&self) -> impl Iterator<Item = (usize, &Track, Difficulty)> + '_ {
        self.tracks_to_predict.iter().filter_map(|r| {
            let i = usize::try_from(r.track_index).ok()?;
            self.tracks.get(i).map(|t| (i, t, r.difficulty))
        })
    }
}
