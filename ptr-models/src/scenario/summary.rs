//! The per-scenario summary printed by `ptr inspect`: exactly the keys of
//! `shared/data/womd/motion_data_one_scenario.summary.json` (made with the official protobuf decoder),
//! computed the same way, so the two can be compared value by value.
//!
//! Map point counts: polyline points (lanes, road lines, road edges), polygon points (crosswalks, speed
//! bumps, driveways), 1 per stop sign. Track types are keyed by the proto enum number. Sums run over
//! the valid states in track order. Only feature kinds that occur are listed.

use std::collections::BTreeMap;

use serde::Serialize;

use super::types::{ObjectState, Scenario};

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StateSummary {
    pub center_x: f64,
    pub center_y: f64,
    pub center_z: f64,
    pub length: f64,
    pub width: f64,
    pub height: f64,
    pub heading: f64,
    pub velocity_x: f64,
    pub velocity_y: f64,
    pub valid: bool,
}

impl From<&ObjectState> for StateSummary {
    fn from(s: &ObjectState) -> Self {
        Self {
            center_x: s.center_x,
            center_y: s.center_y,
            center_z: s.center_z,
            length: s.length as f64,
            width: s.width as f64,
            height: s.height as f64,
            heading: s.heading as f64,
            velocity_x: s.velocity_x as f64,
            velocity_y: s.velocity_y as f64,
            valid: s.valid,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FirstTrack {
    pub id: i32,
    #[serde(rename = "type")]
    pub object_type: i32,
    pub state0: Option<StateSummary>,
}

/// Field order follows the reference JSON.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScenarioSummary {
    pub scenario_id: String,
    pub num_timestamps: usize,
    pub current_time_index: i32,
    pub sdc_track_index: i32,
    pub num_tracks: usize,
    pub track_types: BTreeMap<String, usize>,
    pub tracks_to_predict: Vec<[i32; 2]>,
    pub objects_of_interest: Vec<i32>,
    pub num_valid_states: usize,
    pub sum_valid_center_x: f64,
    pub sum_valid_center_y: f64,
    pub num_valid_at_current: usize,
    pub map_feature_counts: BTreeMap<String, usize>,
    pub map_point_counts: BTreeMap<String, usize>,
    pub num_dynamic_map_states: usize,
    pub num_lane_states: usize,
    pub first_track: Option<FirstTrack>,
}

pub fn summarize(s: &Scenario) -> ScenarioSummary {
    let mut track_types = BTreeMap::new();
    let (mut n_valid, mut sx, mut sy) = (0usize, 0.0f64, 0.0f64);
    let cur = s.current_index();
    let mut n_cur = 0;
    for t in &s.tracks {
        *track_types
            .entry((t.object_type as i32).to_string())
            .or_insert(0) += 1;
        for st in t.states.iter().filter(|st| st.valid) {
            n_valid += 1;
            sx += st.center_x;
            sy += st.center_y;
        }
        if t.valid_state(cur).is_some() {
            n_cur += 1;
        }
    }
    let mut map_feature_counts = BTreeMap::new();
    let mut map_point_counts = BTreeMap::new();
    for k in s.map_features.iter().filter_map(|f| f.kind.as_ref()) {
        *map_feature_counts.entry(k.name().to_string()).or_insert(0) += 1;
        *map_point_counts.entry(k.name().to_string()).or_insert(0) += k.num_points();
    }
    ScenarioSummary {
        scenario_id: s.scenario_id.clone(),
        num_timestamps: s.timestamps_seconds.len(),
        current_time_index: s.current_time_index,
        sdc_track_index: s.sdc_track_index,
        num_tracks: s.tracks.len(),
        track_types,
        tracks_to_predict: s
            .tracks_to_predict
            .iter()
            .map(|r| [r.track_index, r.difficulty as i32])
            .collect(),
        objects_of_interest: s.objects_of_interest.clone(),
        num_valid_states: n_valid,
        sum_valid_center_x: sx,
        sum_valid_center_y: sy,
        num_valid_at_current: n_cur,
        map_feature_counts,
        map_point_counts,
        num_dynamic_map_states: s.dynamic_map_states.len(),
        num_lane_states: s
            .dynamic_map_states
            .iter()
            .map(|d| d.lane_states.len())
            .sum(),
        first_track: s.tracks.first().map(|t| FirstTrack {
            id: t.id,
            object_type: t.object_type as i32,
            state0: t.states.first().map(StateSummary::from),
        }),
    }
}

/// The summary as a JSON value.
pub fn summary_json(s: &Scenario) -> serde_json::Value {
    serde_json::to_value(summarize(s)).expect("summary serializes")
}
