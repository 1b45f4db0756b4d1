//! Runs `ptr synth-stats` on shards written by `ptr synth`: exit status 0, the statistics' JSON
//! keys, and the scene counts (scenarios, agents and tracks to predict per scene) against the same
//! numbers computed here from the scenarios read with the library.

use crate::support::{keys, ptr, read_all, synth, tmpdir};

#[test]
fn synth_stats_counts_the_scenarios_it_reads() {
    let tmp = tmpdir();
    let dir = tmp.path();
    let glob = synth(dir, 6, 11);
    let out = ptr(&["synth-stats", &glob]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        keys(&v),
        [
            "acceleration",
            "agents_per_scene",
            "map_features_per_scene",
            "moving_vehicle_states_on_lane",
            "scenarios",
            "signalised_scene_share",
            "speed",
            "tracks_to_predict_per_scene",
            "tracks_to_predict_types",
            "valid_at_current_per_scene",
            "vehicle_behaviour",
            "vehicles_classified",
            "velocity_fd_error",
        ]
    );
    let scenes = read_all(&glob);
    assert_eq!(scenes.len(), 6);
    assert_eq!(v["scenarios"], 6);
    // Mean, min and max over the scenes of a per-scene count; counts are small integers, so the
    // mean of 6 of them is exact to f64 rounding.
    let check = |key: &str, count: &dyn Fn(&ptr_models::scenario::Scenario) -> usize| {
        let c: Vec<f64> = scenes.iter().map(|s| count(s) as f64).collect();
        let mean = c.iter().sum::<f64>() / c.len() as f64;
        let min = c.iter().copied().fold(f64::INFINITY, f64::min);
        let max = c.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let got = &v[key];
        assert_eq!(keys(got), ["max", "mean", "min"], "{key}");
        assert!(
            (got["mean"].as_f64().unwrap() - mean).abs() < 1e-12
                && got["min"].as_f64() == Some(min)
                && got["max"].as_f64() == Some(max),
            "{key}: {got} vs mean {mean}, min {min}, max {max} from the scenarios"
        );
    };
    check("agents_per_scene", &|s| s.tracks.len());
    check("tracks_to_predict_per_scene", &|s| {
        s.tracks_to_predict.len()
    });
}
