//! The shared real WOMD scenario (`shared/data/womd/motion_data_one_scenario.tfrecord`) decodes to
//! every value of its official-decoder summary JSON, plus the golden values of
//! `reference/womd_metrics.md` section 5; and write -> read / re-encode round trips are lossless.

use ptr_models::scenario::fixtures::require_fixture;
use ptr_models::scenario::summary::summary_json;
use ptr_models::scenario::*;
use serde_json::Value;

const REAL: &str = "womd/motion_data_one_scenario.tfrecord";
const SUMMARY: &str = "womd/motion_data_one_scenario.summary.json";

/// Compares JSON trees: integers, strings and bools exactly; non-integral floats to 1e-9 relative (the
/// sums over 4596 states accumulate rounding in a possibly different order; single f32/f64 values
/// match exactly either way). Keys must match exactly on both sides.
fn assert_json_eq(got: &Value, want: &Value, path: &str) {
    match (got, want) {
        (Value::Object(g), Value::Object(w)) => {
            let gk: Vec<_> = g.keys().collect();
            let wk: Vec<_> = w.keys().collect();
            assert_eq!(gk, wk, "keys at {path}");
            for (k, wv) in w {
                assert_json_eq(&g[k], wv, &format!("{path}.{k}"));
            }
        }
        (Value::Array(g), Value::Array(w)) => {
            assert_eq!(g.len(), w.len(), "length at {path}");
            for (i, (gv, wv)) in g.iter().zip(w).enumerate() {
                assert_json_eq(gv, wv, &format!("{path}[{i}]"));
            }
        }
        (Value::Number(g), Value::Number(w)) => {
            if let (Some(a), Some(b)) = (g.as_i64(), w.as_i64()) {
                assert_eq!(a, b, "integer at {path}");
            } else {
                let (a, b) = (g.as_f64().unwrap(), w.as_f64().unwrap());
                let tol = 1e-9 * b.abs().max(1e-300);
                assert!((a - b).abs() <= tol, "{path}: got {a}, want {b}");
            }
        }
        _ => assert_eq!(got, want, "at {path}"),
    }
}

#[test]
fn real_scenario_matches_official_summary() {
    let (Some(path), Some(sum_path)) = (require_fixture(REAL), require_fixture(SUMMARY)) else {
        return;
    };
    let scenarios = read_scenarios(&path).unwrap();
    let want: Value = serde_json::from_str(&std::fs::read_to_string(sum_path).unwrap()).unwrap();
    let want = want.as_array().unwrap();
    assert_eq!(scenarios.len(), want.len());
    for (s, w) in scenarios.iter().zip(want) {
        assert_json_eq(&summary_json(s), w, "summary");
    }
}

#[test]
fn real_scenario_golden_values() {
    let Some(path) = require_fixture(REAL) else {
        return;
    };
    let s = &read_scenarios(&path).unwrap()[0];
    // Reference section 5, "Observed in the real files".
    assert_eq!(s.timestamps_seconds[0], 0.0);
    assert!((s.timestamps_seconds[10] - 1.00001).abs() < 1e-5);
    assert!((s.timestamps_seconds[90] - 9.00004).abs() < 1e-5);
    let sdc = s.sdc_track().unwrap();
    assert_eq!(sdc.id, 2406);
    let c = sdc.states[10];
    assert_eq!(
        (c.center_x, c.center_y),
        (-7785.916487577568, -6683.40586769982)
    );
    assert!((c.heading - -1.545_761_5).abs() < 1e-6);
    assert!((c.length - 5.286).abs() < 1e-3 && (c.width - 2.332).abs() < 1e-3);
    let ids: Vec<i32> = s.predicted_tracks().map(|(_, t, _)| t.id).collect();
    assert_eq!(ids, vec![2320, 1676, 1675]);
    let first_ids: Vec<i32> = s.tracks[..5].iter().map(|t| t.id).collect();
    assert_eq!(first_ids, vec![1580, 1584, 1587, 1588, 1594]);
    assert_eq!(
        [s.tracks[0].id, s.tracks[6].id, s.tracks[64].id],
        [1580, 1603, 1707]
    );
    let d = &s.dynamic_map_states[10].lane_states[0];
    assert_eq!((d.lane, d.state), (431, SignalState::Unknown));
    assert!(
        (d.stop_point.x - -7811.1818).abs() < 1e-3 && (d.stop_point.y - -6717.7574).abs() < 1e-3
    );
    let (lane_id, lane) = s
        .map_features
        .iter()
        .find_map(|f| f.as_lane().map(|l| (f.id, l)))
        .unwrap();
    assert_eq!(lane_id, 154);
    assert_eq!(
        (lane.speed_limit_mph, lane.lane_type, lane.polyline.len()),
        (15.0, LaneType::SurfaceStreet, 6)
    );
    assert_eq!(
        lane.polyline[0],
        MapPoint {
            x: -7885.928872158088,
            y: -6620.175303711841,
            z: -184.0121739061233
        }
    );
    assert_eq!(lane.exit_lanes, vec![158]);
    assert_eq!(s.lanes_by_id().len(), 199);
    assert!(s.track_by_id(2406).is_some() && s.track_by_id(-5).is_none());
}

#[test]
fn real_scenario_round_trips() {
    let Some(path) = require_fixture(REAL) else {
        return;
    };
    let first = read_scenarios(&path).unwrap();
    // Re-encode in memory: the decode of our encoding equals the first decode.
    let again = decode(&proto::encode_scenario(&first[0])).unwrap();
    assert_eq!(again, first[0]);
    // Through files, plain and gzip.
    let dir = tempfile::tempdir().expect("temporary directory");
    for name in ["real.tfrecord", "real.tfrecord.gz"] {
        let out = dir.path().join(name);
        write_scenarios(&out, &first).unwrap();
        assert_eq!(read_scenarios(&out).unwrap(), first, "{name}");
    }
}
