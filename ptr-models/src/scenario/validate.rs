//! `Scenario::validate`: the structural checks that features, models and metrics rely on, run on
//! every record the reader decodes and every scenario the writer encodes. The error names the field,
//! e.g. `tracks[3] (id 17): 90 states, expected 91`.
//!
//! Checked: timestamps are finite; `current_time_index` indexes a timestamp (0 when there are none);
//! every track has one state per timestamp and its valid states are finite; track ids are unique;
//! dynamic map states are absent or one per timestamp; `sdc_track_index` indexes a track (when there
//! are tracks); each `tracks_to_predict` entry indexes a track, and no track is listed twice (it would
//! be scored twice). Not checked: map references (lane ids; real files contain dangling ones) and
//! `objects_of_interest` (object ids, informational).

use std::collections::HashMap;

use super::types::{ObjectState, Scenario};

/// Whether `i` indexes a sequence of `len` items.
fn in_range(i: i32, len: usize) -> bool {
    usize::try_from(i).is_ok_and(|i| i < len)
}

fn state_is_finite(s: &ObjectState) -> bool {
    [s.center_x, s.center_y, s.center_z]
        .iter()
        .all(|v| v.is_finite())
        && [
            s.heading,
            s.velocity_x,
            s.velocity_y,
            s.length,
            s.width,
            s.height,
        ]
        .iter()
        .all(|v| v.is_finite())
}

impl Scenario {
    /// The structural checks of the module doc; `Err` names the field that failed.
    pub fn validate(&self) -> Result<(), String> {
        self.validate_time()?;
        self.validate_tracks()?;
        let n = self.timestamps_seconds.len();
        let d = self.dynamic_map_states.len();
        if d != 0 && d != n {
            return Err(format!(
                "dynamic_map_states: {d} entries, expected {n} (one per timestamp) or none"
            ));
        }
        self.validate_indices()
    }

    fn validate_time(&self) -> Result<(), String> {
        let n = self.timestamps_seconds.len();
        if let Some(i) = self.timestamps_seconds.iter().position(|t| !t.is_finite()) {
            return Err(format!("timestamps_seconds[{i}] is not finite"));
        }
        let ok = if n == 0 {
            self.current_time_index == 0
        } else {
            in_range(self.current_time_index, n)
        };
        if !ok {
            return Err(format!(
                "current_time_index {} out of range for {n} timestamps",
                self.current_time_index
            ));
        }
        Ok(())
    }

    fn validate_tracks(&self) -> Result<(), String> {
        let n = self.timestamps_seconds.len();
        let mut first_with_id = HashMap::with_capacity(self.tracks.len());
        for (ti, t) in self.tracks.iter().enumerate() {
            if t.states.len() != n {
                return Err(format!(
                    "tracks[{ti}] (id {}): {} states, expected {n}",
                    t.id,
                    t.states.len()
                ));
            }
            if let Some(first) = first_with_id.insert(t.id, ti) {
                return Err(format!(
                    "tracks[{ti}].id {} duplicates tracks[{first}].id",
                    t.id
                ));
            }
            if let Some(si) = t.states.iter().position(|s| s.valid && !state_is_finite(s)) {
                return Err(format!(
                    "tracks[{ti}] (id {}).states[{si}]: valid state with a non-finite value",
                    t.id
                ));
            }
        }
        Ok(())
    }

    fn validate_indices(&self) -> Result<(), String> {
        let nt = self.tracks.len();
        if nt > 0 && !in_range(self.sdc_track_index, nt) {
            return Err(format!(
                "sdc_track_index {} out of range for {nt} tracks",
                self.sdc_track_index
            ));
        }
        let mut listed = HashMap::with_capacity(self.tracks_to_predict.len());
        for (i, r) in self.tracks_to_predict.iter().enumerate() {
            if !in_range(r.track_index, nt) {
                return Err(format!(
                    "tracks_to_predict[{i}].track_index {} out of range for {nt} tracks",
                    r.track_index
                ));
            }
            if let Some(first) = listed.insert(r.track_index, i) {
                return Err(format!(
                    "tracks_to_predict[{i}].track_index {} repeats tracks_to_predict[{first}]",
                    r.track_index
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::types::*;

    /// Three valid tracks (ids 7, 8, 9) of 11 steps, current step 10, SDC track 0, track 2 predicted.
    fn scene() -> Scenario {
        let n = 11;
        let track = |id: i32| Track {
            id,
            object_type: ObjectType::Vehicle,
            states: (0..n)
                .map(|i| ObjectState {
                    center_x: i as f64 + id as f64,
                    length: 4.5,
                    width: 1.9,
                    height: 1.5,
                    valid: true,
                    ..Default::default()
                })
                .collect(),
        };
        Scenario {
            scenario_id: "s".into(),
            timestamps_seconds: (0..n).map(|i| i as f64 * 0.1).collect(),
            current_time_index: 10,
            tracks: vec![track(7), track(8), track(9)],
            sdc_track_index: 0,
            tracks_to_predict: vec![RequiredPrediction {
                track_index: 2,
                difficulty: Difficulty::Level1,
            }],
            ..Default::default()
        }
    }

    /// `edit` must make `validate` fail with a message containing each of `want`.
    fn rejects(edit: impl FnOnce(&mut Scenario), want: &[&str]) {
        let mut s = scene();
        edit(&mut s);
        let msg = s
            .validate()
            .expect_err("the edited scenario must not validate");
        for w in want {
            assert!(msg.contains(w), "`{w}` not in: {msg}");
        }
    }

    #[test]
    fn the_valid_scene_and_empty_scenario_pass() {
        scene().validate().unwrap();
        Scenario::default().validate().unwrap();
    }

    #[test]
    fn tracks_to_predict_out_of_range_or_repeated() {
        for bad in [3, -1, i32::MAX] {
            rejects(
                |s| s.tracks_to_predict[0].track_index = bad,
                &["tracks_to_predict[0].track_index", &bad.to_string()],
            );
        }
        rejects(
            |s| {
                let again = s.tracks_to_predict[0];
                s.tracks_to_predict.push(again);
            },
            &["tracks_to_predict[1].track_index 2 repeats tracks_to_predict[0]"],
        );
    }

    #[test]
    fn sdc_index_out_of_range() {
        for bad in [3, -1] {
            rejects(
                |s| s.sdc_track_index = bad,
                &[&format!("sdc_track_index {bad} out of range for 3 tracks")],
            );
        }
    }

    #[test]
    fn duplicate_track_ids() {
        rejects(
            |s| s.tracks[2].id = 7,
            &["tracks[2].id 7 duplicates tracks[0].id"],
        );
    }

    #[test]
    fn bad_current_time_index() {
        for bad in [11, -1] {
            rejects(
                |s| s.current_time_index = bad,
                &[&format!("current_time_index {bad} out of range for 11")],
            );
        }
        // With no timestamps (and so no states), only 0 is accepted.
        let s = Scenario {
            current_time_index: 3,
            ..Default::default()
        };
        assert!(s.validate().unwrap_err().contains("current_time_index 3"));
    }

    #[test]
    fn states_timestamps_and_dynamic_states() {
        rejects(
            |s| {
                s.tracks[1].states.pop();
            },
            &["tracks[1] (id 8): 10 states"],
        );
        rejects(
            |s| s.tracks[0].states[4].heading = f32::NAN,
            &["tracks[0] (id 7).states[4]", "non-finite"],
        );
        // An invalid state's values are meaningless and not checked.
        let mut s = scene();
        s.tracks[0].states[4].valid = false;
        s.tracks[0].states[4].heading = f32::NAN;
        s.validate().unwrap();
        rejects(
            |s| s.timestamps_seconds[5] = f64::INFINITY,
            &["timestamps_seconds[5]"],
        );
        rejects(
            |s| s.dynamic_map_states = vec![DynamicMapState::default(); 3],
            &["dynamic_map_states: 3 entries, expected 11"],
        );
    }
}
