//! The synthetic world: determinism per seed (structs and bytes), WOMD structure, physical
//! plausibility (speeds, accelerations, velocity vs finite differences of position, heading vs motion,
//! vehicles on lanes), and that a set of scenes contains turns, lane changes, stops, signal changes
//! and pedestrians on crosswalks. Tolerances are stated where they are used.

use std::collections::HashSet;

use ptr_models::scenario::synth::stats::{classify_vehicle, synth_stats};
use ptr_models::scenario::synth::{generate, generate_dataset, write_dataset, SynthConfig};
use ptr_models::scenario::*;

fn set(n: usize, seed: u64) -> Vec<Scenario> {
    generate_dataset(&SynthConfig::default(), n, seed)
}

/// A directory of the calling test's own, removed on drop.
fn tmpdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("temporary directory")
}

#[test]
fn same_seed_same_scenario_and_bytes() {
    let cfg = SynthConfig::default();
    assert_eq!(generate(&cfg, 7), generate(&cfg, 7));
    assert_ne!(generate(&cfg, 7).scenario_id, generate(&cfg, 8).scenario_id);
    // The light configuration is valid too, with fewer agents on average.
    let light: Vec<Scenario> = generate_dataset(&SynthConfig::light(), 8, 1);
    light.iter().for_each(|s| s.validate().unwrap());
    let n = |v: &[Scenario]| v.iter().map(|s| s.tracks.len()).sum::<usize>();
    assert!(n(&light) < n(&generate_dataset(&cfg, 8, 1)));
    let (ta, tb) = (tmpdir(), tmpdir());
    let (a, b) = (ta.path(), tb.path());
    let pa = write_dataset(a, &cfg, 5, 3, 2).unwrap();
    let pb = write_dataset(b, &cfg, 5, 3, 2).unwrap();
    let names: Vec<String> = pa
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "synth-00000-of-00003.tfrecord",
            "synth-00001-of-00003.tfrecord",
            "synth-00002-of-00003.tfrecord"
        ]
    );
    for (x, y) in pa.iter().zip(&pb) {
        assert_eq!(
            std::fs::read(x).unwrap(),
            std::fs::read(y).unwrap(),
            "{}",
            x.display()
        );
    }
    // The shards hold exactly generate_dataset's scenarios, in order.
    let read: Vec<Scenario> = DatasetReader::open(&format!("{}/synth-*.tfrecord", a.display()))
        .unwrap()
        .map(|s| s.unwrap())
        .collect();
    assert_eq!(read, generate_dataset(&cfg, 5, 3));
}

#[test]
fn round_trip_is_lossless_and_shuffle_is_seeded() {
    let scenarios = set(6, 11);
    let tmp = tmpdir();
    let dir = tmp.path();
    for name in ["a.tfrecord", "b.tfrecord.gz"] {
        let p = dir.join(name);
        write_scenarios(&p, &scenarios).unwrap();
        assert_eq!(read_scenarios(&p).unwrap(), scenarios, "{name}");
    }
    // Two shards through a shuffle buffer: same multiset, seeded order, not the file order.
    write_scenarios(dir.join("s-0.tfrecord"), &scenarios[..3]).unwrap();
    write_scenarios(dir.join("s-1.tfrecord"), &scenarios[3..]).unwrap();
    let pattern = format!("{}/s-*.tfrecord", dir.display());
    let ids = |seed: u64| -> Vec<String> {
        DatasetReader::open(&pattern)
            .unwrap()
            .shuffle(4, seed)
            .map(|s| s.unwrap().scenario_id)
            .collect()
    };
    let plain: Vec<String> = scenarios.iter().map(|s| s.scenario_id.clone()).collect();
    let (x, y) = (ids(1), ids(1));
    assert_eq!(x, y);
    let mut sorted = x.clone();
    sorted.sort();
    let mut want = plain.clone();
    want.sort();
    assert_eq!(sorted, want);
    assert!(
        (0..8).map(ids).any(|o| o != plain),
        "shuffle never changed the order"
    );
}

#[test]
fn womd_structure() {
    for s in set(24, 5) {
        s.validate().unwrap();
        assert_eq!(s.timestamps_seconds.len(), NUM_STEPS);
        for (i, t) in s.timestamps_seconds.iter().enumerate() {
            assert!((t - i as f64 * 0.1).abs() < 1e-12);
        }
        assert_eq!(s.current_time_index, 10);
        assert_eq!(s.dynamic_map_states.len(), NUM_STEPS);
        let sdc = s.sdc_track().unwrap();
        assert_eq!(sdc.object_type, ObjectType::Vehicle);
        assert_eq!(
            sdc.num_valid(),
            NUM_STEPS,
            "{}: SDC not valid throughout",
            s.scenario_id
        );
        assert!(
            !s.tracks_to_predict.is_empty() && s.tracks_to_predict.len() <= 8,
            "{}",
            s.tracks_to_predict.len()
        );
        let mut seen = HashSet::new();
        for (i, t, _) in s.predicted_tracks() {
            assert!(seen.insert(i) && i as i32 != s.sdc_track_index);
            assert!(t.valid_state(10).is_some());
        }
        let ids: HashSet<i32> = s.tracks.iter().map(|t| t.id).collect();
        assert!(s.objects_of_interest.iter().all(|id| ids.contains(id)));
        let lanes = s.lanes_by_id();
        let features: HashSet<i64> = s.map_features.iter().map(|f| f.id).collect();
        assert_eq!(
            features.len(),
            s.map_features.len(),
            "duplicate feature ids"
        );
        for l in lanes.values() {
            for id in l
                .entry_lanes
                .iter()
                .chain(&l.exit_lanes)
                .chain(l.left_neighbors.iter().map(|n| &n.feature_id))
            {
                assert!(lanes.contains_key(id));
            }
            for b in l.left_boundaries.iter().chain(&l.right_boundaries) {
                assert!(features.contains(&b.boundary_feature_id));
                assert!(b.lane_end_index as usize == l.polyline.len() - 1);
            }
            // Points about 0.5 m apart, as in WOMD (no gap over 1 m, which would split MTR polylines).
            for w in l.polyline.windows(2) {
                let d = (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
                assert!(d < 0.75, "lane point gap {d}");
            }
        }
        for d in &s.dynamic_map_states {
            for ls in &d.lane_states {
                assert!(lanes.contains_key(&ls.lane));
            }
        }
        let kinds: HashSet<&str> = s
            .map_features
            .iter()
            .filter_map(|f| f.kind_name())
            .collect();
        for k in ["lane", "road_line", "road_edge"] {
            assert!(kinds.contains(k), "{}: no {k}", s.scenario_id);
        }
    }
}

#[test]
fn physically_plausible() {
    let scenarios = set(48, 21);
    let st = synth_stats(&scenarios);
    // Speeds (m/s): urban vehicles under 25 (56 mph; limits here are at most 45 mph x 1.12),
    // pedestrians under 2.5, cyclists under 8.
    assert!(
        st.speed["TYPE_VEHICLE"].max < 25.0,
        "{:?}",
        st.speed["TYPE_VEHICLE"]
    );
    assert!(
        st.speed["TYPE_PEDESTRIAN"].max < 2.5,
        "{:?}",
        st.speed["TYPE_PEDESTRIAN"]
    );
    if let Some(c) = st.speed.get("TYPE_CYCLIST") {
        assert!(c.max < 8.0, "{c:?}");
    }
    // Accelerations (m/s^2, from velocity differences over 0.1 s): vehicles at most about 1 g
    // (emergency braking is clamped at 8), 99 % under 3.5; pedestrians under 3.
    let av = &st.acceleration["TYPE_VEHICLE"];
    assert!(av.max < 9.5 && av.p99 < 3.5, "{av:?}");
    assert!(
        st.acceleration["TYPE_PEDESTRIAN"].max < 3.0,
        "{:?}",
        st.acceleration["TYPE_PEDESTRIAN"]
    );
    // Velocity vs finite differences: positions carry 1 cm noise per axis, so the difference quotient
    // has about 0.14 m/s noise per axis; 99 % within 0.6 m/s and all within 1.5 m/s.
    assert!(
        st.velocity_fd_error.p99 < 0.6 && st.velocity_fd_error.max < 1.5,
        "{:?}",
        st.velocity_fd_error
    );
    // Moving vehicles are on a lane (within 2 m of a centre line): parked cars are off-lane but static.
    assert!(
        st.moving_vehicle_states_on_lane > 0.97,
        "{}",
        st.moving_vehicle_states_on_lane
    );
    // Headings follow the motion: for states faster than 2 m/s, the velocity direction is within
    // 0.25 rad of the heading (lane changes tilt the heading by atan(lateral/longitudinal speed)).
    let (mut n, mut bad) = (0usize, 0usize);
    for s in &scenarios {
        for t in s
            .tracks
            .iter()
            .filter(|t| t.object_type != ObjectType::Pedestrian)
        {
            for x in t.states.iter().filter(|x| x.valid) {
                let (vx, vy) = (x.velocity_x as f64, x.velocity_y as f64);
                if vx.hypot(vy) > 2.0 {
                    n += 1;
                    let d = (vy.atan2(vx) - x.heading as f64 + std::f64::consts::PI)
                        .rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI;
                    if d.abs() > 0.25 {
                        bad += 1;
                    }
                }
            }
        }
    }
    assert!(
        n > 1000 && (bad as f64) < 0.001 * n as f64,
        "{bad} of {n} headings off their velocity"
    );
    // Realistic sizes.
    for s in &scenarios {
        for t in &s.tracks {
            let x = t.states.iter().find(|x| x.valid).unwrap();
            let (lo, hi) = match t.object_type {
                ObjectType::Vehicle => (3.5, 12.5),
                ObjectType::Pedestrian => (0.3, 1.0),
                _ => (1.4, 2.1),
            };
            assert!(
                (lo..hi).contains(&x.length),
                "{:?} length {}",
                t.object_type,
                x.length
            );
        }
    }
}

#[test]
fn turns_lane_changes_stops_signals_and_crossings_occur() {
    let scenarios = set(64, 33);
    let st = synth_stats(&scenarios);
    let b = &st.vehicle_behaviour;
    // Every behaviour class is present (at least 0.5 % of the classified vehicles).
    for k in ["left", "right", "straight", "lane_change", "stationary"] {
        assert!(b[k] > 0.005, "{k}: {b:?}");
    }
    assert!(b["straight"] > 0.4, "{b:?}");
    // Vehicles that stop: faster than 5 m/s, later slower than 0.5 m/s.
    let mut stops = 0;
    // Signals that change during a scene; pedestrians inside crosswalk polygons.
    let (mut changes, mut crossing) = (0, 0);
    for s in &scenarios {
        for t in s
            .tracks
            .iter()
            .filter(|t| t.object_type == ObjectType::Vehicle)
        {
            let mut fast = false;
            for x in t.states.iter().filter(|x| x.valid) {
                let v = (x.velocity_x as f64).hypot(x.velocity_y as f64);
                fast |= v > 5.0;
                if fast && v < 0.5 {
                    stops += 1;
                    break;
                }
            }
        }
        let first = &s.dynamic_map_states[0].lane_states;
        let last = &s.dynamic_map_states[90].lane_states;
        if first.iter().zip(last).any(|(a, b)| a.state != b.state) {
            changes += 1;
        }
        let polys: Vec<&Vec<MapPoint>> = s
            .map_features
            .iter()
            .filter_map(|f| match &f.kind {
                Some(MapFeatureKind::Crosswalk { polygon }) => Some(polygon),
                _ => None,
            })
            .collect();
        for t in s
            .tracks
            .iter()
            .filter(|t| t.object_type == ObjectType::Pedestrian)
        {
            if t.states
                .iter()
                .filter(|x| x.valid)
                .any(|x| polys.iter().any(|p| inside(p, x.center_x, x.center_y)))
            {
                crossing += 1;
            }
        }
    }
    assert!(stops > 5, "{stops} stopping vehicles");
    assert!(changes > 2, "{changes} scenes with a signal change");
    assert!(crossing > 3, "{crossing} pedestrians on crosswalks");
    // Each classified track has a class; stats count what classify_vehicle says.
    let n: usize = scenarios
        .iter()
        .map(|s| {
            s.tracks
                .iter()
                .filter(|t| classify_vehicle(s, t).is_some())
                .count()
        })
        .sum();
    assert_eq!(n, st.vehicles_classified);
    assert!(
        st.tracks_to_predict_types.contains_key("2"),
        "no pedestrian to predict: {:?}",
        st.tracks_to_predict_types
    );
}

fn inside(poly: &[MapPoint], x: f64, y: f64) -> bool {
    let mut c = false;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        if (a.y > y) != (b.y > y) && x < a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y) {
            c = !c;
        }
    }
    c
}

#[test]
fn vehicles_do_not_overlap() {
    // Centres of two vehicles/cyclists closer than 90 % of their mean width means overlapping boxes
    // whatever their orientation. Allow at most 1 in 100k pairs (the traffic rules are heuristics).
    let (mut pairs, mut bad) = (0usize, 0usize);
    for s in set(32, 44) {
        for k in 0..NUM_STEPS {
            let v: Vec<&ObjectState> = s
                .tracks
                .iter()
                .filter(|t| t.object_type != ObjectType::Pedestrian)
                .filter_map(|t| t.valid_state(k))
                .collect();
            for i in 0..v.len() {
                for j in i + 1..v.len() {
                    pairs += 1;
                    let d = (v[i].center_x - v[j].center_x).hypot(v[i].center_y - v[j].center_y);
                    if d < 0.45 * (v[i].width + v[j].width) as f64 {
                        bad += 1;
                    }
                }
            }
        }
    }
    assert!(
        pairs > 100_000 && (bad as f64) < 1e-5 * pairs as f64,
        "{bad} overlapping of {pairs} pairs"
    );
}
