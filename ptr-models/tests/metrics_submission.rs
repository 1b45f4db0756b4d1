//! The official submission protobuf: the shared seed-7 submission decodes and round trips; the
//! conversion into metrics-side predictions follows `ConvertChallengePredictions`
//! (womd_metric_test_vectors.md section D); corrupt and truncated files give errors.

use std::path::Path;

use prost::Message;
use ptr_models::metrics::submission::*;
use ptr_models::metrics::PredictionKind;

fn traj(x: &[f32], y: &[f32]) -> Option<Trajectory> {
    Some(Trajectory {
        center_x: x.to_vec(),
        center_y: y.to_vec(),
    })
}

#[test]
fn seed7_submission_decodes() {
    let Some(path) =
        ptr_models::scenario::fixtures::require_fixture("womd/submission_seed7.binproto")
    else {
        return;
    };
    let sub = read_submission(&path).unwrap();
    assert_eq!(sub.kind().unwrap(), Some(PredictionKind::Motion));
    assert_eq!(sub.scenario_predictions.len(), 1);
    let s = &sub.scenario_predictions[0];
    assert_eq!(s.scenario_id, "637f20cafde22ff8");
    let Some(PredictionPayload::SinglePredictions(set)) = &s.prediction else {
        panic!("expected single predictions")
    };
    let ids: Vec<i32> = set.predictions.iter().map(|p| p.object_id).collect();
    assert_eq!(ids, [2320, 1676, 1675], "the scenario's tracks_to_predict");
    for p in &set.predictions {
        assert_eq!(p.trajectories.len(), 6);
        for t in &p.trajectories {
            let t = t.trajectory.as_ref().unwrap();
            assert_eq!((t.center_x.len(), t.center_y.len()), (16, 16));
        }
    }
    // Re-encoding gives a message that decodes to the same value.
    let again = decode_submission(&sub.encode_to_vec(), Path::new("mem")).unwrap();
    assert_eq!(again, sub);
    let preds = sub.to_scenario_predictions().unwrap();
    assert_eq!(preds[0].multi_modal_predictions.len(), 3);
}

#[test]
fn truncated_submission_is_an_error() {
    let Some(path) =
        ptr_models::scenario::fixtures::require_fixture("womd/submission_seed7.binproto")
    else {
        return;
    };
    let bytes = std::fs::read(&path).unwrap();
    for cut in [bytes.len() - 1, bytes.len() - 7, bytes.len() / 2, 3] {
        let err = decode_submission(&bytes[..cut], &path).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, SubmissionError::Decode { .. }), "{msg}");
        assert!(
            msg.contains("submission_seed7.binproto"),
            "names the file: {msg}"
        );
    }
}

#[test]
fn corrupt_submission_is_an_error() {
    let Some(path) =
        ptr_models::scenario::fixtures::require_fixture("womd/submission_seed7.binproto")
    else {
        return;
    };
    let mut bytes = std::fs::read(&path).unwrap();
    // Field 1 of the submission is length-delimited; a huge length runs past the end.
    bytes[1] = 0xff;
    bytes[2] = 0xff;
    assert!(decode_submission(&bytes, &path).is_err());
    // Wire type 7 does not exist.
    assert!(decode_submission(&[0x0f, 1, 2, 3], &path).is_err());
    let text = b"this is not a protobuf at all, just some text";
    assert!(decode_submission(text, &path).is_err());
}

#[test]
fn missing_file_is_an_error() {
    let err = read_submission(Path::new("/nonexistent/sub.binproto")).unwrap_err();
    assert!(matches!(err, SubmissionError::Read { .. }));
    assert!(err.to_string().contains("/nonexistent/sub.binproto"));
}

/// D: ConvertChallengePredictions, single predictions.
#[test]
fn convert_single_predictions() {
    let sub = MotionChallengeSubmission {
        submission_type: SubmissionType::MotionPrediction as i32,
        scenario_predictions: vec![ChallengeScenarioPredictions {
            scenario_id: "test".into(),
            prediction: Some(PredictionPayload::SinglePredictions(PredictionSet {
                predictions: vec![
                    SingleObjectPrediction {
                        object_id: 1,
                        trajectories: vec![
                            ScoredTrajectory {
                                trajectory: traj(&[4., 6., 8., 10.], &[4., 6., 8., 10.]),
                                confidence: 0.1,
                            },
                            ScoredTrajectory {
                                trajectory: traj(&[-2., -3., -4., -5.], &[0.; 4]),
                                confidence: 0.2,
                            },
                        ],
                    },
                    SingleObjectPrediction {
                        object_id: 2,
                        trajectories: vec![ScoredTrajectory {
                            trajectory: traj(&[4., 6., 8., 10.], &[4., 6., 8., 10.]),
                            confidence: 0.3,
                        }],
                    },
                ],
            })),
        }],
        ..Default::default()
    };
    let preds = sub.to_scenario_predictions().unwrap();
    let mmps = &preds[0].multi_modal_predictions;
    assert_eq!(mmps.len(), 2);
    assert_eq!(mmps[0].joint_predictions.len(), 2);
    assert_eq!(mmps[0].joint_predictions[0].confidence, 0.1);
    assert_eq!(mmps[0].joint_predictions[1].confidence, 0.2);
    assert_eq!(mmps[0].joint_predictions[1].trajectories.len(), 1);
    assert_eq!(mmps[0].joint_predictions[1].trajectories[0].object_id, 1);
    assert_eq!(
        mmps[0].joint_predictions[1].trajectories[0].center_x,
        [-2., -3., -4., -5.]
    );
    assert_eq!(mmps[1].joint_predictions.len(), 1);
    assert_eq!(mmps[1].joint_predictions[0].trajectories[0].object_id, 2);
    assert_eq!(mmps[1].joint_predictions[0].confidence, 0.3);
}

/// D: ConvertChallengePredictions, a joint prediction.
#[test]
fn convert_joint_prediction() {
    let obj = |id, x: &[f32], y: &[f32]| ObjectTrajectory {
        object_id: id,
        trajectory: traj(x, y),
    };
    let sub = MotionChallengeSubmission {
        submission_type: SubmissionType::InteractionPrediction as i32,
        scenario_predictions: vec![ChallengeScenarioPredictions {
            scenario_id: "test".into(),
            prediction: Some(PredictionPayload::JointPrediction(JointPrediction {
                joint_trajectories: vec![
                    ScoredJointTrajectory {
                        confidence: 0.3,
                        trajectories: vec![
                            obj(1, &[4., 6., 8., 10.], &[4., 6., 8., 10.]),
                            obj(2, &[-2., -3., -4., -5.], &[0.; 4]),
                        ],
                    },
                    ScoredJointTrajectory {
                        confidence: 0.2,
                        trajectories: vec![
                            obj(1, &[5., 6., 8., 10.], &[5., 6., 8., 10.]),
                            obj(2, &[-3., -3., -4., -5.], &[0.; 4]),
                        ],
                    },
                ],
            })),
        }],
        ..Default::default()
    };
    // Through the wire and back first.
    let sub = decode_submission(&sub.encode_to_vec(), Path::new("mem")).unwrap();
    assert_eq!(sub.kind().unwrap(), Some(PredictionKind::Interaction));
    let preds = sub.to_scenario_predictions().unwrap();
    let mmps = &preds[0].multi_modal_predictions;
    assert_eq!(mmps.len(), 1);
    let jps = &mmps[0].joint_predictions;
    assert_eq!(jps.len(), 2);
    assert_eq!((jps[0].confidence, jps[1].confidence), (0.3, 0.2));
    assert!(jps.iter().all(|j| j.trajectories.len() == 2));
    assert_eq!(jps[1].trajectories[0].center_x, [5., 6., 8., 10.]);
    assert_eq!(jps[1].trajectories[1].object_id, 2);
}

#[test]
fn kind_mismatch_and_missing_payload_are_errors() {
    let mut sub = MotionChallengeSubmission {
        submission_type: SubmissionType::InteractionPrediction as i32,
        scenario_predictions: vec![ChallengeScenarioPredictions {
            scenario_id: "abc".into(),
            prediction: Some(PredictionPayload::SinglePredictions(
                PredictionSet::default(),
            )),
        }],
        ..Default::default()
    };
    let err = sub.to_scenario_predictions().unwrap_err();
    assert!(matches!(err, SubmissionError::KindMismatch { .. }), "{err}");
    assert!(err.to_string().contains("abc"));
    sub.scenario_predictions[0].prediction = None;
    let err = sub.to_scenario_predictions().unwrap_err();
    assert!(matches!(err, SubmissionError::NoPayload { .. }), "{err}");
    sub.submission_type = 7;
    assert!(matches!(sub.kind(), Err(SubmissionError::UnknownType(7))));
}

/// 10 Hz model output to the 16 submission points: indices 4, 9, ..., 79 (t = 0.5 s ... 8 s).
#[test]
fn subsample_80_to_16() {
    let future: Vec<[f32; 2]> = (0..80).map(|i| [i as f32, -(i as f32)]).collect();
    let t = subsample_to_2hz(7, 0, &future).unwrap();
    let expected: Vec<f32> = (0..16).map(|k| (5 * k + 4) as f32).collect();
    assert_eq!(t.center_x, expected);
    assert_eq!(t.center_y, expected.iter().map(|v| -v).collect::<Vec<_>>());
    let err = subsample_to_2hz(7, 2, &future[..79]).unwrap_err();
    assert!(err.to_string().contains("object 7"), "{err}");
    let p =
        single_object_prediction_10hz(9, &[(0.5, future.clone()), (0.25, future.clone())]).unwrap();
    assert_eq!(p.trajectories.len(), 2);
    assert_eq!(p.trajectories[1].confidence, 0.25);
    let j = joint_prediction_10hz(&[(1.0, vec![(1, future.clone()), (2, future)])]).unwrap();
    assert_eq!(j.joint_trajectories[0].trajectories[1].object_id, 2);
}

/// The shards of one submission concatenate; shards of different types are an error.
#[test]
fn submission_shards_concatenate() {
    let dir = tempfile::tempdir().expect("temporary directory");
    let shard = |i: usize, t: SubmissionType| {
        let sub = MotionChallengeSubmission {
            submission_type: t as i32,
            scenario_predictions: vec![ChallengeScenarioPredictions {
                scenario_id: format!("s{i}"),
                prediction: Some(PredictionPayload::SinglePredictions(
                    PredictionSet::default(),
                )),
            }],
            ..Default::default()
        };
        let p = dir.path().join(format!("shard_{i}.binproto"));
        write_submission(&p, &sub).unwrap();
        p
    };
    let paths = vec![
        shard(0, SubmissionType::MotionPrediction),
        shard(1, SubmissionType::MotionPrediction),
        shard(2, SubmissionType::InteractionPrediction),
    ];
    let merged = read_submissions(&paths[..2]).unwrap();
    let ids: Vec<&str> = merged
        .scenario_predictions
        .iter()
        .map(|s| s.scenario_id.as_str())
        .collect();
    assert_eq!(ids, ["s0", "s1"]);
    let err = read_submissions(&paths).unwrap_err();
    assert!(matches!(err, SubmissionError::TypeMismatch { .. }), "{err}");
}
