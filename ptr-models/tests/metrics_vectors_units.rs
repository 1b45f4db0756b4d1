//! Sections B, C and D of `shared/reference/womd_metric_test_vectors.md`: the PR curve and AP,
//! trajectory classification (with the rotated variants), and the utilities
//! (PredictionToTrackStep, PredictionToPolygon, AverageAngle, ValidateChallengePredictions).
//! Tolerances are the upstream tests' (1e-5 for curves and angles, 1e-4 for APs).

use std::f64::consts::PI;

use ptr_models::metrics::classify::classify_track;
use ptr_models::metrics::geometry::average_angle;
use ptr_models::metrics::motion::prediction_to_box;
use ptr_models::metrics::pr::{average_precision, pr_curve, PredictionStats, Sample};
use ptr_models::metrics::{
    validate_predictions, JointTrajectories, MetricsError, MotionMetricsConfig,
    MultimodalPrediction, PredictionKind, ScenarioPredictions, SingleTrajectory, TrajectoryType,
};
use ptr_models::scenario::{ObjectState, ObjectType, RequiredPrediction, Scenario, Track};

fn samples(v: &[(f32, bool)]) -> Vec<Sample> {
    v.iter()
        .map(|&(confidence, true_positive)| Sample {
            confidence,
            true_positive,
        })
        .collect()
}

fn check_curve(got: &[ptr_models::metrics::pr::PrPoint], expected: &[(f64, f64)]) {
    assert_eq!(got.len(), expected.len());
    for (g, &(r, p)) in got.iter().zip(expected) {
        assert!(
            (g.recall as f64 - r).abs() < 1e-5 && (g.precision as f64 - p).abs() < 1e-5,
            "{g:?} vs ({r}, {p})"
        );
    }
}

#[test]
fn b1_pr_curve() {
    let s = samples(&[
        (0.3, true),
        (0.7, false),
        (0.4, true),
        (0.8, true),
        (0.5, false),
        (0.2, true),
    ]);
    let third = 1.0 / 3.0;
    check_curve(
        &pr_curve(&s, 6),
        &[
            (1. / 6., 1.0),
            (1. / 6., 0.5),
            (1. / 6., third),
            (third, 0.5),
            (0.5, 0.6),
            (2. * third, 2. * third),
        ],
    );
}

#[test]
fn b2_pr_curve_equal_confidences() {
    let s = samples(&[
        (0.8, true),
        (0.5, false),
        (0.5, true),
        (0.5, true),
        (0.5, false),
        (0.5, false),
    ]);
    check_curve(
        &pr_curve(&s, 6),
        &[
            (1. / 6., 1.0),
            (1. / 6., 0.5),
            (1. / 6., 1. / 3.),
            (1. / 6., 0.25),
            (1. / 3., 0.4),
            (0.5, 0.5),
        ],
    );
}

#[test]
fn b3_average_precision() {
    let stats = PredictionStats {
        samples: samples(&[
            (0.3, true),
            (0.7, true),
            (0.4, false),
            (0.8, true),
            (0.5, false),
            (0.2, false),
        ]),
        num_trajectories: 4,
    };
    assert!(
        (average_precision(&stats) - 0.65).abs() < 1e-4,
        "{}",
        average_precision(&stats)
    );
}

#[test]
fn b4_average_precision_equal_confidences() {
    let stats = PredictionStats {
        samples: samples(&[
            (0.8, true),
            (0.5, false),
            (0.5, true),
            (0.5, true),
            (0.5, false),
            (0.5, false),
        ]),
        num_trajectories: 6,
    };
    assert!(
        (average_precision(&stats) - 1.0 / 3.0).abs() < 1e-4,
        "{}",
        average_precision(&stats)
    );
}

/// `CreateTrackFromPoints`: heading and velocity (at 10 Hz) from the forward difference; the last
/// state copies the previous one's.
fn track_from_points(points: &[(f64, f64)]) -> Track {
    let n = points.len();
    let states = (0..n)
        .map(|i| {
            let (a, b) = if i + 1 < n {
                (points[i], points[i + 1])
            } else {
                (points[n - 2], points[n - 1])
            };
            let (dx, dy) = (b.0 - a.0, b.1 - a.1);
            ObjectState {
                center_x: points[i].0,
                center_y: points[i].1,
                heading: dy.atan2(dx) as f32,
                velocity_x: (dx * 10.0) as f32,
                velocity_y: (dy * 10.0) as f32,
                valid: true,
                ..Default::default()
            }
        })
        .collect();
    Track {
        id: 1,
        object_type: ObjectType::Vehicle,
        states,
    }
}

/// `RotateTrack`: positions about the first point and velocities rotated; the angle added to the
/// heading without normalising it.
fn rotate_track(track: &Track, angle: f64) -> Track {
    let (s, c) = angle.sin_cos();
    let (x0, y0) = (track.states[0].center_x, track.states[0].center_y);
    let mut out = track.clone();
    for st in &mut out.states {
        let (x, y) = (st.center_x - x0, st.center_y - y0);
        st.center_x = x0 + x * c - y * s;
        st.center_y = y0 + x * s + y * c;
        let (vx, vy) = (st.velocity_x as f64, st.velocity_y as f64);
        st.velocity_x = (vx * c - vy * s) as f32;
        st.velocity_y = (vx * s + vy * c) as f32;
        st.heading = (st.heading as f64 + angle) as f32;
    }
    out
}

fn check_classification(points: &[(f64, f64)], expected: TrajectoryType) {
    let track = track_from_points(points);
    assert_eq!(classify_track(1, &track), Some(expected), "as given");
    for angle in [0.52, -1.0] {
        assert_eq!(
            classify_track(1, &rotate_track(&track, angle)),
            Some(expected),
            "RotateTrack {angle}"
        );
    }
    let mut k = 0;
    loop {
        let angle = -PI + k as f64 * PI / 32.0;
        if angle > PI {
            break;
        }
        let (s, c) = angle.sin_cos();
        let rotated: Vec<(f64, f64)> = points
            .iter()
            .map(|&(x, y)| (x * c - y * s, x * s + y * c))
            .collect();
        assert_eq!(
            classify_track(1, &track_from_points(&rotated)),
            Some(expected),
            "points rotated by {angle}"
        );
        k += 1;
    }
}

macro_rules! classification_case {
    ($name:ident, $expected:ident, [$(($x:expr, $y:expr)),* $(,)?]) => {
        #[test]
        fn $name() {
            check_classification(&[$(($x as f64, $y as f64)),*], TrajectoryType::$expected);
        }
    };
}

classification_case!(
    c_stationary,
    Stationary,
    [(0, 0), (0, 0.1), (0, 0.2), (0, 0.3), (0, 0.4)]
);
classification_case!(
    c_straight,
    Straight,
    [(0, 0), (0, 1), (0, 2), (0, 3), (0, 4)]
);
classification_case!(
    c_semi_straight_across_pi_boundary,
    Straight,
    [(0, 0), (-1, 0.05), (-2, 0), (-3, -0.5), (-4, -0.5)]
);
classification_case!(
    c_straight_left,
    StraightLeft,
    [
        (0, 0),
        (0, 2),
        (0, 4),
        (-0.5, 6),
        (-1.5, 8),
        (-2, 10),
        (-2.5, 12),
        (-3, 14),
        (-4, 16),
        (-5, 18),
        (-5.5, 20)
    ]
);
classification_case!(
    c_straight_right,
    StraightRight,
    [
        (0, 0),
        (0, 2),
        (0, 4),
        (0.5, 6),
        (1.5, 8),
        (2, 10),
        (2.5, 12),
        (3, 14),
        (4, 16),
        (5, 18),
        (5.5, 20)
    ]
);
classification_case!(
    c_right,
    RightTurn,
    [
        (0, 0),
        (0, 2),
        (0, 4),
        (0.5, 6),
        (2, 8),
        (4, 10),
        (6, 12),
        (8, 14),
        (10, 16),
        (12, 18),
        (14, 20)
    ]
);
classification_case!(
    c_left,
    LeftTurn,
    [
        (0, 0),
        (0, 2),
        (0, 4),
        (-0.5, 6),
        (-2, 8),
        (-4, 10),
        (-6, 12),
        (-8, 14),
        (-10, 16),
        (-12, 18),
        (-14, 20)
    ]
);
classification_case!(
    c_left_u_turn,
    LeftUTurn,
    [
        (0, 0),
        (-2, 2),
        (-2, 4),
        (-4, 4),
        (-6, 2),
        (-7, 0),
        (-8, -2),
        (-9, -4),
        (-10, -6),
        (-12, -8),
        (-14, -10)
    ]
);
classification_case!(
    c_left_u_turn_180,
    LeftUTurn,
    [
        (0, 0),
        (-2, 0),
        (-4, 0),
        (-6, -2),
        (-6, -4),
        (-4, -6),
        (-2, -8),
        (0, -10),
        (2, -10),
        (4, -10),
        (6, -10)
    ]
);
classification_case!(
    c_left_u_turn_gt_180,
    LeftUTurn,
    [
        (0, 0),
        (-2, 0),
        (-4, 0),
        (-6, -2),
        (-6, -4),
        (-4, -6),
        (-2, -8),
        (0, -10),
        (2, -10),
        (4, -9),
        (6, -8)
    ]
);
classification_case!(
    c_left_u_turn_lt_180,
    LeftUTurn,
    [
        (0, 0),
        (-2, 0),
        (-4, 0),
        (-6, -2),
        (-6, -4),
        (-4, -6),
        (-2, -8),
        (0, -10),
        (2, -10),
        (4, -10),
        (6, -11)
    ]
);
classification_case!(
    c_right_u_turn_180,
    RightUTurn,
    [
        (0, 0),
        (-2, 0),
        (-4, 0),
        (-6, 2),
        (-6, 4),
        (-4, 6),
        (-2, 8),
        (0, 10),
        (2, 10),
        (4, 10),
        (6, 10)
    ]
);
classification_case!(
    c_right_u_turn_gt_180,
    RightUTurn,
    [
        (0, 0),
        (-2, 0),
        (-4, 0),
        (-6, 2),
        (-6, 4),
        (-4, 6),
        (-2, 8),
        (0, 10),
        (2, 10),
        (4, 9),
        (6, 8)
    ]
);
classification_case!(
    c_right_u_turn_lt_180,
    RightUTurn,
    [
        (0, 0),
        (-2, 0),
        (-4, 0),
        (-6, 2),
        (-6, 4),
        (-4, 6),
        (-2, 8),
        (0, 10),
        (2, 10),
        (4, 11),
        (6, 12)
    ]
);
classification_case!(
    c_right_u_turn,
    RightUTurn,
    [
        (0, 0),
        (2, 2),
        (2, 4),
        (4, 4),
        (6, 2),
        (7, 0),
        (8, -2),
        (9, -4),
        (10, -6),
        (12, -8),
        (14, -10)
    ]
);

#[test]
fn c_invalid_start_or_no_later_state_is_unclassified() {
    let mut track = track_from_points(&[(0., 0.), (0., 1.), (0., 2.)]);
    track.states[2].valid = false;
    assert_eq!(classify_track(1, &track), None);
    track.states[2].valid = true;
    track.states[1].valid = false;
    assert_eq!(classify_track(1, &track), None);
}

fn config(track_sps: usize, pred_sps: usize, history: usize, future: usize) -> MotionMetricsConfig {
    MotionMetricsConfig {
        track_steps_per_second: track_sps,
        prediction_steps_per_second: pred_sps,
        track_history_samples: history,
        track_future_samples: future,
        ..MotionMetricsConfig::challenge()
    }
}

#[test]
fn d_prediction_to_track_step() {
    let c = config(10, 2, 5, 80);
    assert_eq!(c.prediction_to_track_step(1), 15);
    assert_eq!(c.current_track_step(), 5);
    let challenge = MotionMetricsConfig::challenge();
    let steps: Vec<usize> = (0..16)
        .map(|i| challenge.prediction_to_track_step(i))
        .collect();
    assert_eq!(steps, (15..=90).step_by(5).collect::<Vec<_>>());
    assert_eq!(challenge.num_prediction_steps(), 16);
    assert_eq!(challenge.track_length(), 91);
}

#[test]
fn d_prediction_to_polygon() {
    let c = config(1, 1, 1, 1);
    let states = [(2.0f32, 2.0f32), (4.0, 2.0), (6.0, 2.0)]
        .iter()
        .map(|&(length, width)| ObjectState {
            length,
            width,
            valid: true,
            ..Default::default()
        })
        .collect();
    let track = Track {
        id: 1,
        object_type: ObjectType::Vehicle,
        states,
    };
    let traj = SingleTrajectory {
        object_id: 1,
        center_x: vec![1., 2., 3.],
        center_y: vec![0., 0., 0.],
    };
    let b = prediction_to_box(&c, &track, &traj, 0, false);
    assert!(
        (b.area() - 12.0).abs() < 1e-9,
        "dims from PredictionToTrackStep(0) = 2: {b:?}"
    );
    assert_eq!(b.heading, 0.0);
    assert_eq!(b.center, [1.0, 0.0]);
    let b = prediction_to_box(&c, &track, &traj, 0, true);
    assert!(
        (b.area() - 8.0).abs() < 1e-9,
        "dims from CurrentTrackStep = 1: {b:?}"
    );
}

#[test]
fn d_average_angle() {
    for (a, b, expected) in [
        (0.0, 0.0, 0.0),
        (0.0, PI, PI / 2.0),
        (PI / 2.0, PI, 3.0 * PI / 4.0),
        (-PI + 0.05, PI - 0.05, PI),
    ] {
        let got = average_angle(a, b);
        assert!(
            (got - expected).abs() < 1e-5,
            "AverageAngle({a}, {b}) = {got}, expected {expected}"
        );
    }
}

/// A scenario with objects 1, 2 and 3 to predict, in the 5-state test configuration.
fn shape_scenario() -> (MotionMetricsConfig, Scenario) {
    let mut c = config(10, 10, 0, 4);
    c.step_configurations.truncate(0);
    let track = |id| Track {
        id,
        object_type: ObjectType::Vehicle,
        states: vec![
            ObjectState {
                valid: true,
                ..Default::default()
            };
            5
        ],
    };
    let scenario = Scenario {
        scenario_id: "shape".into(),
        tracks: vec![track(1), track(2), track(3)],
        tracks_to_predict: (0..2)
            .map(|i| RequiredPrediction {
                track_index: i,
                ..Default::default()
            })
            .collect(),
        ..Default::default()
    };
    (c, scenario)
}

fn mmp(ids: &[i32]) -> MultimodalPrediction {
    MultimodalPrediction {
        joint_predictions: vec![JointTrajectories {
            trajectories: ids
                .iter()
                .map(|&id| SingleTrajectory::new(id, &[(0., 0.); 4]))
                .collect(),
            confidence: 1.0,
        }],
    }
}

fn shape(mmps: Vec<MultimodalPrediction>, kind: PredictionKind) -> Result<(), MetricsError> {
    let (c, mut scenario) = shape_scenario();
    if mmps
        .iter()
        .any(|m| m.joint_predictions[0].trajectories.len() == 3)
    {
        scenario.tracks_to_predict.push(RequiredPrediction {
            track_index: 2,
            ..Default::default()
        });
    }
    let preds = ScenarioPredictions {
        scenario_id: "shape".into(),
        multi_modal_predictions: mmps,
    };
    validate_predictions(&c, &scenario, &preds, Some(kind))
}

#[test]
fn d_validate_challenge_predictions() {
    use PredictionKind::*;
    assert!(shape(vec![mmp(&[1, 2])], Interaction).is_ok());
    let err = shape(vec![mmp(&[1, 2, 3])], Interaction).unwrap_err();
    assert!(
        matches!(
            err,
            MetricsError::AgentCount {
                got: 3,
                expected: 2,
                ..
            }
        ),
        "{err}"
    );
    assert!(shape(vec![mmp(&[1]), mmp(&[2])], Motion).is_ok());
    let err = shape(vec![mmp(&[1]), mmp(&[2, 3])], Motion).unwrap_err();
    assert!(
        matches!(
            err,
            MetricsError::AgentCount {
                got: 2,
                expected: 1,
                ..
            }
        ),
        "{err}"
    );
    let err = shape(vec![mmp(&[1]), mmp(&[2])], Interaction).unwrap_err();
    assert!(
        matches!(err, MetricsError::JointPredictionCount { got: 2, .. }),
        "{err}"
    );
}
