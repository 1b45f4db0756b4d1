//! Errors of the feature builders: they name the scenario, the record (track / map feature) and the field.

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum FeatureError {
    #[error("scenario {scenario}: current_time_index {current} needs {needed} history steps and {future} future steps, but tracks have {len} states")]
    TimeRange {
        scenario: String,
        current: i64,
        needed: usize,
        future: usize,
        len: usize,
    },
    #[error("scenario {scenario}: track {track} has {len} states, expected {expected}")]
    TrackLength {
        scenario: String,
        track: usize,
        len: usize,
        expected: usize,
    },
    #[error("scenario {scenario}: {field} refers to track index {index}, but there are {num_tracks} tracks")]
    TrackIndex {
        scenario: String,
        field: &'static str,
        index: i64,
        num_tracks: usize,
    },
    #[error("scenario {scenario}: center agent (track {track}, id {id}) is not valid at the current step")]
    CenterNotValid {
        scenario: String,
        track: usize,
        id: i32,
    },
    #[error("scenario {scenario}: track {track} step {step}: non-finite {field}")]
    NonFinite {
        scenario: String,
        track: usize,
        step: usize,
        field: &'static str,
    },
    #[error("scenario {scenario}: map feature {feature_id}: non-finite point {index}")]
    NonFiniteMap {
        scenario: String,
        feature_id: i64,
        index: usize,
    },
    #[error("scenario {scenario}: no center agent of the requested types")]
    NoCenterAgent { scenario: String },
    #[error(
        "scenario {scenario}: timestamps_seconds has {len} entries, tracks have {expected} states"
    )]
    Timestamps {
        scenario: String,
        len: usize,
        expected: usize,
    },
    #[error("{0}")]
    Other(String),
}
