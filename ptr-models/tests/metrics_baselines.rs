//! Constant-velocity and constant-turn-rate baselines: exact extrapolation on hand-made tracks
//! (a straight line, a circle), the lag when the current state is missing, errors for objects with
//! no history, and valid submissions for the real scenario (written, read back and evaluated).
//! Tolerances: 1e-3 m, the f32 rounding of centres (and of f32 velocities/headings over 8 s).

use std::f64::consts::PI;

use ptr_models::metrics::baselines::*;
use ptr_models::metrics::evaluate::{evaluate_baseline, evaluate_submission};
use ptr_models::metrics::submission::{read_submission, write_submission, PredictionPayload};
use ptr_models::scenario::fixtures::require_fixture;
use ptr_models::scenario::{ObjectState, ObjectType, RequiredPrediction, Scenario, Track};

fn track(f: impl Fn(f64) -> ObjectState) -> Track {
    Track {
        id: 7,
        object_type: ObjectType::Vehicle,
        states: (0..91).map(|k| f(k as f64 * 0.1)).collect(),
    }
}

/// A car on a circle of radius 50 m about the origin, counter-clockwise at 10 m/s (0.2 rad/s).
fn circle() -> Track {
    track(|t| {
        let a = 0.2 * t;
        ObjectState {
            center_x: 50.0 * a.cos(),
            center_y: 50.0 * a.sin(),
            heading: (a + PI / 2.0) as f32,
            velocity_x: (-10.0 * a.sin()) as f32,
            velocity_y: (10.0 * a.cos()) as f32,
            length: 4.5,
            width: 2.0,
            valid: true,
            ..Default::default()
        }
    })
}

fn close(p: [f32; 2], x: f64, y: f64, tol: f64) -> bool {
    (p[0] as f64 - x).abs() < tol && (p[1] as f64 - y).abs() < tol
}

#[test]
fn cv_extrapolates_a_straight_line() {
    let tr = track(|t| ObjectState {
        center_x: 3.0 + 6.0 * t,
        center_y: -2.0 + 8.0 * t,
        velocity_x: 6.0,
        velocity_y: 8.0,
        heading: 0.9273,
        valid: true,
        ..Default::default()
    });
    for baseline in [Baseline::ConstantVelocity, Baseline::ConstantTurnRate] {
        let modes = predict_track(&tr, 10, baseline).unwrap();
        assert_eq!(modes.len(), 6);
        assert_eq!(modes[0].1.len(), 80);
        let conf: f32 = modes.iter().map(|m| m.0).sum();
        assert!((conf - 1.0).abs() < 1e-6);
        // Nominal mode, t = 1 + i/10 s: exactly on the logged line. CTR sees no turn.
        for i in [0usize, 9, 79] {
            let t = 1.0 + (i + 1) as f64 * 0.1;
            assert!(
                close(modes[0].1[i], 3.0 + 6.0 * t, -2.0 + 8.0 * t, 1e-3),
                "{baseline:?} {i}: {:?}",
                modes[0].1[i]
            );
        }
        // The slower mode covers 0.8 of the distance.
        let p = modes[1].1[79];
        let d = ((p[0] as f64 - 9.0).powi(2) + (p[1] as f64 - 6.0).powi(2)).sqrt();
        assert!((d - 0.8 * 80.0).abs() < 1e-3, "{d}");
    }
}

#[test]
fn ctr_follows_a_circle_and_cv_does_not() {
    let tr = circle();
    let truth = |t: f64| (50.0 * (0.2 * t).cos(), 50.0 * (0.2 * t).sin());
    let ctr = predict_track(&tr, 10, Baseline::ConstantTurnRate).unwrap();
    for i in [9usize, 49, 79] {
        let (x, y) = truth(1.0 + (i + 1) as f64 * 0.1);
        assert!(
            close(ctr[0].1[i], x, y, 1e-2),
            "CTR step {i}: {:?} vs ({x}, {y})",
            ctr[0].1[i]
        );
    }
    let cv = predict_track(&tr, 10, Baseline::ConstantVelocity).unwrap();
    let (x, y) = truth(9.0);
    assert!(
        !close(cv[0].1[79], x, y, 10.0),
        "CV goes straight off the circle"
    );
    let k = kinematics(&tr, 10, Baseline::ConstantTurnRate).unwrap();
    assert!((k.yaw_rate - 0.2).abs() < 1e-4, "{k:?}");
}

#[test]
fn missing_current_state_extrapolates_from_the_last_valid_one() {
    let mut tr = circle();
    tr.states[10].valid = false;
    tr.states[9].valid = false;
    let k = kinematics(&tr, 10, Baseline::ConstantTurnRate).unwrap();
    assert_eq!(k.lag_steps, 2);
    let modes = predict_track(&tr, 10, Baseline::ConstantTurnRate).unwrap();
    let (x, y) = (50.0 * (0.2f64 * 9.0).cos(), 50.0 * (0.2f64 * 9.0).sin());
    assert!(close(modes[0].1[79], x, y, 1e-2), "{:?}", modes[0].1[79]);
    for s in &mut tr.states[..=10] {
        s.valid = false;
    }
    assert!(predict_track(&tr, 10, Baseline::ConstantVelocity).is_none());
    let scenario = Scenario {
        scenario_id: "nohist".into(),
        current_time_index: 10,
        tracks: vec![tr],
        tracks_to_predict: vec![RequiredPrediction {
            track_index: 0,
            ..Default::default()
        }],
        ..Default::default()
    };
    let err = scenario_predictions(&scenario, Baseline::ConstantVelocity).unwrap_err();
    assert!(
        err.to_string().contains("nohist") && err.to_string().contains("object 7"),
        "{err}"
    );
}

/// The baseline's vehicle minADE at 3 s computed here from the tracks, independently of the
/// metrics code (its submission format, 2 Hz subsampling and averaging): per vehicle to predict,
/// the 10 Hz modes of `predict_track`; per mode the mean distance to the ground truth over the
/// 2 Hz steps 0.5 s .. 3 s (10 Hz index 5 (i + 1) - 1, track step 10 + 5 (i + 1)) where it is
/// valid; the minimum over the modes; the mean over the vehicles with a valid step.
fn vehicle_min_ade_3s(path: &std::path::Path, baseline: Baseline) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for sc in ptr_models::scenario::read_scenarios(path).unwrap() {
        let cur = sc.current_index();
        for r in &sc.tracks_to_predict {
            let tr = &sc.tracks[r.track_index as usize];
            if tr.object_type != ObjectType::Vehicle {
                continue;
            }
            let modes = predict_track(tr, cur, baseline).unwrap();
            let ade = |pts: &[[f32; 2]]| {
                let d: Vec<f64> = (1..=6)
                    .filter(|k| tr.states[cur + 5 * k].valid)
                    .map(|k| {
                        let (p, g) = (pts[5 * k - 1], &tr.states[cur + 5 * k]);
                        (p[0] as f64 - g.center_x).hypot(p[1] as f64 - g.center_y)
                    })
                    .collect();
                (!d.is_empty()).then(|| d.iter().sum::<f64>() / d.len() as f64)
            };
            if let Some(best) = modes.iter().filter_map(|m| ade(&m.1)).reduce(f64::min) {
                sum += best;
                n += 1;
            }
        }
    }
    assert!(n > 0, "no vehicle to predict in the real scenario");
    sum / n as f64
}

#[test]
fn baselines_on_the_real_scenario() {
    let Some(path) = require_fixture("womd/motion_data_one_scenario.tfrecord") else {
        return;
    };
    let glob = path.to_str().unwrap().to_string();
    for baseline in [Baseline::ConstantVelocity, Baseline::ConstantTurnRate] {
        let scenarios = ptr_models::scenario::read_scenarios(&path)
            .unwrap()
            .into_iter()
            .map(Ok);
        let eval = evaluate_baseline(scenarios, baseline, true, true).unwrap();
        let sub = eval.submission.unwrap();
        let Some(PredictionPayload::SinglePredictions(set)) =
            &sub.scenario_predictions[0].prediction
        else {
            panic!()
        };
        assert_eq!(set.predictions.len(), 3);
        // Written and read back, it evaluates to the same numbers.
        let tmp = tempfile::tempdir().unwrap();
        let file = tmp.path().join(format!("{}.binproto", baseline.name()));
        write_submission(&file, &sub).unwrap();
        let again = evaluate_submission(&glob, &read_submission(&file).unwrap(), false).unwrap();
        assert_eq!(again, eval.report);
        println!(
            "{}: {}",
            baseline.name(),
            serde_json::to_string(&eval.report.average).unwrap()
        );
        let v = eval.report.get("TYPE_VEHICLE_5").unwrap();
        let want = vehicle_min_ade_3s(&path, baseline);
        // The report rounds each value through f32 (as Waymo's does): agreement to f32
        // precision, 2e-7 relative (measured: 3e-8 m at 1.75 m). A wrong step, mode or object
        // set moves it by centimetres or more.
        assert!(
            (v.min_ade - want).abs() < 2e-7 * want,
            "{} TYPE_VEHICLE_5 minADE {} vs {want} computed here",
            baseline.name(),
            v.min_ade
        );
        let planning = eval.planning.unwrap();
        assert_eq!(planning.instances + eval.planning_skipped as u64, 7);
        println!(
            "{}: planning {}",
            baseline.name(),
            serde_json::to_string(&planning).unwrap()
        );
    }
}

/// Both baselines on a small synthetic set (the `data` branch's generator): every scenario
/// evaluates without error and the breakdowns with data hold sane values.
#[test]
fn baselines_on_synthetic_scenarios() {
    use ptr_models::scenario::synth::{generate_dataset, SynthConfig};
    let scenarios = generate_dataset(&SynthConfig::default(), 12, 2024);
    for baseline in [Baseline::ConstantVelocity, Baseline::ConstantTurnRate] {
        let eval =
            evaluate_baseline(scenarios.iter().cloned().map(Ok), baseline, false, true).unwrap();
        assert_eq!(eval.scenarios, 12);
        println!(
            "{} synthetic: {}",
            baseline.name(),
            serde_json::to_string(&eval.report).unwrap()
        );
        println!(
            "{} synthetic planning: {}",
            baseline.name(),
            serde_json::to_string(&eval.planning).unwrap()
        );
        let v = eval.report.get("TYPE_VEHICLE_15").unwrap();
        assert!(!v.is_empty(), "synthetic scenarios predict vehicles");
        assert!(v.min_ade > 0.0 && v.min_ade.is_finite(), "{v:?}");
        assert!(
            (0.0..=1.0).contains(&v.miss_rate) && (0.0..=1.0).contains(&v.map),
            "{v:?}"
        );
    }
}
