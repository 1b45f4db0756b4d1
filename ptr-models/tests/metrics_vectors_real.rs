//! Section E of `shared/reference/womd_metric_test_vectors.md`: the repo's own sanity values on the
//! real scenario (`shared/data/womd/motion_data_one_scenario.tfrecord`), as the metrics see it.
//! Exact integer expectations.

use ptr_models::metrics::scenario_metrics::required_tracks;
use ptr_models::metrics::MotionMetricsConfig;
use ptr_models::scenario::fixtures::require_fixture;
use ptr_models::scenario::{read_scenarios, Scenario};

fn scenario() -> Option<Scenario> {
    let path = require_fixture("womd/motion_data_one_scenario.tfrecord")?;
    let mut all = read_scenarios(&path).unwrap();
    assert_eq!(all.len(), 1);
    Some(all.remove(0))
}

#[test]
fn e_83_objects_by_91_steps() {
    let Some(s) = scenario() else { return };
    assert_eq!(s.scenario_id, "637f20cafde22ff8");
    assert_eq!(s.tracks.len(), 83);
    assert!(s.tracks.iter().all(|t| t.states.len() == 91));
}

#[test]
fn e_track_ids_at_indices_0_6_64() {
    let Some(s) = scenario() else { return };
    let ids: Vec<i32> = [0, 6, 64].iter().map(|&i| s.tracks[i].id).collect();
    assert_eq!(ids, [1580, 1603, 1707]);
}

#[test]
fn e_50_valid_at_step_10() {
    let Some(s) = scenario() else { return };
    assert_eq!(s.tracks.iter().filter(|t| t.states[10].valid).count(), 50);
    assert!(s.tracks[0].states[10].valid);
    assert!(!s.tracks[64].states[10].valid);
}

#[test]
fn e_tracks_to_predict_as_the_metrics_see_them() {
    let Some(s) = scenario() else { return };
    let required = required_tracks(&MotionMetricsConfig::challenge(), &s).unwrap();
    assert_eq!(
        required.keys().copied().collect::<Vec<_>>(),
        [1675, 1676, 2320]
    );
}
