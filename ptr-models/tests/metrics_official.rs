//! The real scenario with the shared seed-7 submission against the numbers of Waymo's own evaluator
//! (`shared/data/womd/submission_seed7.official_metrics.json`, waymo-open-dataset 1.6.7, challenge
//! config): every key of every breakdown within 1e-5 absolute (the official values are float32, so
//! 1e-5 leaves room for f32 rounding of values up to ~10 and nothing more). Plus bad input: a
//! submission for another scenario, missing or extra objects, wrong trajectory lengths.

use std::collections::BTreeMap;

use ptr_models::metrics::evaluate::{evaluate_submission, EvalError};
use ptr_models::metrics::submission::{
    read_submission, MotionChallengeSubmission, PredictionPayload,
};
use ptr_models::metrics::MetricsError;
use ptr_models::scenario::fixtures::require_fixture;

const TOLERANCE: f64 = 1e-5;

fn inputs() -> Option<(String, MotionChallengeSubmission)> {
    let scenarios = require_fixture("womd/motion_data_one_scenario.tfrecord")?;
    let sub = require_fixture("womd/submission_seed7.binproto")?;
    Some((
        scenarios.to_str().unwrap().to_string(),
        read_submission(&sub).unwrap(),
    ))
}

#[test]
fn seed7_matches_official_evaluator() {
    let Some((scenarios, sub)) = inputs() else {
        return;
    };
    let Some(official) = require_fixture("womd/submission_seed7.official_metrics.json") else {
        return;
    };
    let official: BTreeMap<String, BTreeMap<String, f64>> =
        serde_json::from_str(&std::fs::read_to_string(official).unwrap()).unwrap();
    let report = evaluate_submission(&scenarios, &sub, false).unwrap();
    let ours = serde_json::to_value(&report).unwrap();
    println!("{}", serde_json::to_string_pretty(&ours).unwrap());
    let mut mismatches = Vec::new();
    let mut compared = 0;
    for (breakdown, metrics) in &official {
        for (key, want) in metrics {
            compared += 1;
            match ours
                .get(breakdown)
                .and_then(|b| b.get(key))
                .and_then(|v| v.as_f64())
            {
                Some(got) if (got - want).abs() <= TOLERANCE => {}
                got => mismatches.push(format!("{breakdown}.{key}: ours {got:?}, official {want}")),
            }
        }
    }
    assert_eq!(
        compared, 45,
        "9 breakdowns x 5 metrics in the official file"
    );
    assert!(
        mismatches.is_empty(),
        "{} mismatches:\n{}",
        mismatches.len(),
        mismatches.join("\n")
    );
    // Our extras: soft mAP in every breakdown and the average entry.
    assert!(ours["TYPE_VEHICLE_5"]["soft_map"].is_number());
    assert!(ours["average"]["min_ade"].as_f64().unwrap() > 0.0);
}

#[test]
fn submission_for_another_scenario_is_an_error() {
    let Some((scenarios, mut sub)) = inputs() else {
        return;
    };
    sub.scenario_predictions[0].scenario_id = "0123456789abcdef".into();
    let err = evaluate_submission(&scenarios, &sub, false).unwrap_err();
    assert!(matches!(err, EvalError::UnknownScenarios { .. }), "{err}");
    assert!(err.to_string().contains("0123456789abcdef"), "{err}");
    // With --allow-missing the unknown id is still an error.
    assert!(evaluate_submission(&scenarios, &sub, true).is_err());
}

fn single(
    sub: &mut MotionChallengeSubmission,
) -> &mut ptr_models::metrics::submission::PredictionSet {
    match &mut sub.scenario_predictions[0].prediction {
        Some(PredictionPayload::SinglePredictions(set)) => set,
        _ => panic!("seed-7 is a motion submission"),
    }
}

#[test]
fn missing_object_is_an_error() {
    let Some((scenarios, mut sub)) = inputs() else {
        return;
    };
    single(&mut sub).predictions.remove(1);
    let err = evaluate_submission(&scenarios, &sub, false).unwrap_err();
    assert!(
        matches!(
            err,
            EvalError::Metrics(MetricsError::MissingObject {
                object_id: 1676,
                ..
            })
        ),
        "{err}"
    );
    assert!(
        err.to_string().contains("637f20cafde22ff8") && err.to_string().contains("1676"),
        "{err}"
    );
}

#[test]
fn extra_object_is_an_error() {
    let Some((scenarios, mut sub)) = inputs() else {
        return;
    };
    let mut extra = single(&mut sub).predictions[0].clone();
    extra.object_id = 1580; // a track that is not in tracks_to_predict
    single(&mut sub).predictions.push(extra);
    let err = evaluate_submission(&scenarios, &sub, false).unwrap_err();
    assert!(
        matches!(
            err,
            EvalError::Metrics(MetricsError::ExtraObject {
                object_id: 1580,
                ..
            })
        ),
        "{err}"
    );
}

#[test]
fn wrong_trajectory_length_is_an_error() {
    let Some((scenarios, mut sub)) = inputs() else {
        return;
    };
    let t = single(&mut sub).predictions[2].trajectories[4]
        .trajectory
        .as_mut()
        .unwrap();
    t.center_y.pop();
    let err = evaluate_submission(&scenarios, &sub, false).unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(
            err,
            EvalError::Metrics(MetricsError::TrajectoryLength {
                object_id: 1675,
                trajectory: 4,
                field: "center_y",
                got: 15,
                ..
            })
        ),
        "{msg}"
    );
    assert!(msg.contains("center_y") && msg.contains("1675"), "{msg}");
}

#[test]
fn scenario_without_predictions_is_an_error_unless_allowed() {
    let Some((scenarios, mut sub)) = inputs() else {
        return;
    };
    sub.scenario_predictions.clear();
    let err = evaluate_submission(&scenarios, &sub, false).unwrap_err();
    assert!(matches!(err, EvalError::MissingScenarios { .. }), "{err}");
    let report = evaluate_submission(&scenarios, &sub, true).unwrap();
    assert!(report.breakdowns.values().all(|b| b.is_empty()));
    assert_eq!(report.average.min_ade, -1.0);
}

/// The logged future as the only mode: zero displacement, no miss, AP 1 in every bucket.
#[test]
fn ground_truth_as_prediction_is_perfect() {
    use ptr_models::metrics::submission::*;
    let Some(path) = require_fixture("womd/motion_data_one_scenario.tfrecord") else {
        return;
    };
    let scenario = ptr_models::scenario::read_scenarios(&path)
        .unwrap()
        .remove(0);
    let predictions = scenario
        .tracks_to_predict
        .iter()
        .map(|r| {
            let track = &scenario.tracks[r.track_index as usize];
            let future: Vec<[f32; 2]> = track.states[11..]
                .iter()
                .map(|s| [s.center_x as f32, s.center_y as f32])
                .collect();
            single_object_prediction_10hz(track.id, &[(1.0, future)]).unwrap()
        })
        .collect();
    let sub = MotionChallengeSubmission {
        submission_type: SubmissionType::MotionPrediction as i32,
        scenario_predictions: vec![ChallengeScenarioPredictions {
            scenario_id: scenario.scenario_id.clone(),
            prediction: Some(PredictionPayload::SinglePredictions(PredictionSet {
                predictions,
            })),
        }],
        ..Default::default()
    };
    let report = evaluate_submission(path.to_str().unwrap(), &sub, false).unwrap();
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
    for (name, b) in &report.breakdowns {
        if b.is_empty() {
            continue;
        }
        // Centres pass through f32 (about 5e-4 m at |x| ~ 7800 m).
        assert!(b.min_ade < 1e-3 && b.min_fde < 1e-3, "{name}: {b:?}");
        assert_eq!((b.miss_rate, b.map, b.soft_map), (0.0, 1.0, 1.0), "{name}");
    }
}
