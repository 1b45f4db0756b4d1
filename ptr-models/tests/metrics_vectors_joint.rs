//! Section A of `shared/reference/womd_metric_test_vectors.md`: Waymo's synthetic joint-prediction
//! fixture (two vehicles, 5 states, 4 prediction steps at 10 Hz, measurement step 3) and the
//! expected miss rate, mAP, minADE/minFDE, type priorities and validation errors. Tolerances are the
//! upstream tests' (1e-4 for ADE/FDE; exact for rates and APs, which are ratios of small integers).

// The test vectors are copied with the upstream fixture's literal values (0.78539816, 3.14159), which
// are not exactly the std constants: keep them as written.
#![allow(clippy::approx_constant)]

use ptr_models::metrics::motion::MetricsStats;
use ptr_models::metrics::report::MotionMetricsReport;
use ptr_models::metrics::{
    compute_scenario_stats, BucketedStats, JointTrajectories, MetricsError, MotionMetricsConfig,
    MultimodalPrediction, PredictionKind, ScenarioPredictions, SingleTrajectory, StepConfig,
    TrajectoryType,
};
use ptr_models::scenario::{
    Difficulty, ObjectState, ObjectType, RequiredPrediction, Scenario, Track,
};

fn test_config() -> MotionMetricsConfig {
    MotionMetricsConfig {
        track_steps_per_second: 10,
        prediction_steps_per_second: 10,
        track_history_samples: 0,
        track_future_samples: 4,
        speed_lower_bound: 1.4,
        speed_upper_bound: 11.0,
        speed_scale_lower: 1.0,
        speed_scale_upper: 1.0,
        step_configurations: vec![StepConfig {
            measurement_step: 3,
            lateral_miss_threshold: 1.0,
            longitudinal_miss_threshold: 2.0,
        }],
        max_predictions: 6,
    }
}

fn state(x: f64, y: f64, heading: f32, v: (f32, f32)) -> ObjectState {
    ObjectState {
        center_x: x,
        center_y: y,
        heading,
        velocity_x: v.0,
        velocity_y: v.1,
        valid: true,
        ..Default::default()
    }
}

/// `CreateTestScenario()`: velocities only on state 0, no box sizes. The headings are upstream's
/// literals, kept verbatim even where f32 cannot hold all their digits.
#[allow(clippy::excessive_precision)]
fn test_scenario() -> Scenario {
    let track = |id, pts: [(f64, f64); 5], heading: f32, v0: (f32, f32)| Track {
        id,
        object_type: ObjectType::Vehicle,
        states: pts
            .iter()
            .enumerate()
            .map(|(i, &(x, y))| state(x, y, heading, if i == 0 { v0 } else { (0.0, 0.0) }))
            .collect(),
    };
    Scenario {
        scenario_id: "test".into(),
        timestamps_seconds: vec![0.1, 0.2, 0.3, 0.4, 0.5],
        current_time_index: 0,
        tracks: vec![
            track(
                1,
                [(2., 2.), (4., 4.), (6., 6.), (8., 8.), (10., 10.)],
                0.78539816,
                (20., 20.),
            ),
            track(
                2,
                [(-1., 0.), (-2., 0.), (-3., 0.), (-4., 0.), (-5., 0.)],
                3.14159,
                (-10., 0.),
            ),
        ],
        tracks_to_predict: vec![
            RequiredPrediction {
                track_index: 0,
                difficulty: Difficulty::Level1,
            },
            RequiredPrediction {
                track_index: 1,
                difficulty: Difficulty::Level1,
            },
        ],
        ..Default::default()
    }
}

type Pts = Vec<(f32, f32)>;

fn base() -> (Pts, Pts) {
    (
        vec![(4., 4.), (6., 6.), (8., 8.), (10., 10.)],
        vec![(-2., 0.), (-3., 0.), (-4., 0.), (-5., 0.)],
    )
}

fn joint(confidence: f32, obj1: &[(f32, f32)], obj2: &[(f32, f32)]) -> JointTrajectories {
    JointTrajectories {
        trajectories: vec![
            SingleTrajectory::new(1, obj1),
            SingleTrajectory::new(2, obj2),
        ],
        confidence,
    }
}

fn predictions(id: &str, jts: Vec<JointTrajectories>) -> ScenarioPredictions {
    ScenarioPredictions {
        scenario_id: id.into(),
        multi_modal_predictions: vec![MultimodalPrediction {
            joint_predictions: jts,
        }],
    }
}

fn stats_with(
    config: &MotionMetricsConfig,
    scenario: &Scenario,
    jts: Vec<JointTrajectories>,
) -> BucketedStats {
    compute_scenario_stats(
        config,
        scenario,
        &predictions("test", jts),
        Some(PredictionKind::Interaction),
    )
    .unwrap()
}

fn vehicle_3(stats: &BucketedStats) -> &MetricsStats {
    stats
        .get(ObjectType::Vehicle, 3)
        .expect("a TYPE_VEHICLE_3 breakdown")
}

/// (miss_rate, mAP) of the vehicle breakdown, through the report (as the Python op reads them).
fn miss_and_map(jts: Vec<JointTrajectories>) -> (f64, f64) {
    let config = test_config();
    let stats = stats_with(&config, &test_scenario(), jts);
    let report = MotionMetricsReport::from_stats(&config, &stats);
    let m = report.get("TYPE_VEHICLE_3").unwrap();
    assert_eq!(
        report.get("TYPE_PEDESTRIAN_3").unwrap().map,
        -1.0,
        "empty breakdowns are -1"
    );
    (m.miss_rate, m.map)
}

fn with_step3(pts: &[(f32, f32)], p: (f32, f32)) -> Pts {
    let mut v = pts.to_vec();
    v[3] = p;
    v
}

#[test]
fn a3_1_no_misses() {
    let (o1, o2) = base();
    assert_eq!(miss_and_map(vec![joint(0.5, &o1, &o2)]), (0.0, 1.0));
}

#[test]
fn a3_1b_agent_order_swapped() {
    let (o1, o2) = base();
    let jt = JointTrajectories {
        trajectories: vec![SingleTrajectory::new(2, &o2), SingleTrajectory::new(1, &o1)],
        confidence: 0.5,
    };
    assert_eq!(miss_and_map(vec![jt]), (0.0, 1.0));
}

#[test]
fn a3_2_miss_lateral_obj2() {
    let (o1, _) = base();
    let o2: Pts = vec![(-2., 1.01), (-3., 1.01), (-4., 1.01), (-5., 1.01)];
    assert_eq!(miss_and_map(vec![joint(0.5, &o1, &o2)]), (1.0, 0.0));
}

#[test]
fn a3_3_miss_lateral_obj1() {
    let (o1, o2) = base();
    let o1 = with_step3(&o1, (9.292, 10.708));
    assert_eq!(miss_and_map(vec![joint(0.5, &o1, &o2)]), (1.0, 0.0));
}

#[test]
fn a3_4_miss_longitudinal_obj2() {
    let (o1, o2) = base();
    let o2 = with_step3(&o2, (-7.01, 0.0));
    assert_eq!(miss_and_map(vec![joint(0.5, &o1, &o2)]), (1.0, 0.0));
}

#[test]
fn a3_5_miss_longitudinal_obj1() {
    let (o1, o2) = base();
    let o1 = with_step3(&o1, (11.415, 11.415));
    assert_eq!(miss_and_map(vec![joint(0.5, &o1, &o2)]), (1.0, 0.0));
}

#[test]
fn a3_6_no_miss_longitudinal_obj1() {
    let (o1, o2) = base();
    let o1 = with_step3(&o1, (11.414, 11.414));
    assert_eq!(miss_and_map(vec![joint(0.5, &o1, &o2)]), (0.0, 1.0));
}

#[test]
fn a3_7_no_miss_lateral_obj1() {
    let (o1, o2) = base();
    let near = with_step3(&o1, (9.294, 10.706));
    // C++: one joint prediction.
    assert_eq!(miss_and_map(vec![joint(0.5, &near, &o2)]), (0.0, 1.0));
    // Python op: a second, exact one; the duplicate TP becomes an FP and AP stays 1.
    assert_eq!(
        miss_and_map(vec![joint(0.8, &near, &o2), joint(0.5, &o1, &o2)]),
        (0.0, 1.0)
    );
}

#[test]
fn a3_8_two_joint_predictions_no_miss() {
    let (o1, o2) = base();
    let far = with_step3(&o2, (-7.01, 0.0));
    assert_eq!(
        miss_and_map(vec![joint(0.8, &o1, &far), joint(0.5, &o1, &o2)]),
        (0.0, 0.5)
    );
}

#[test]
fn a3_9_two_joint_predictions_miss() {
    let (o1, o2) = base();
    let far2 = with_step3(&o2, (-7.01, 0.0));
    let far1 = with_step3(&o1, (14.0, 14.0));
    assert_eq!(
        miss_and_map(vec![joint(0.8, &o1, &far2), joint(0.5, &far1, &o2)]),
        (1.0, 0.0)
    );
}

fn velocity_scaling_config() -> MotionMetricsConfig {
    MotionMetricsConfig {
        speed_scale_lower: 0.5,
        speed_scale_upper: 1.0,
        speed_lower_bound: 1.0,
        speed_upper_bound: 3.0,
        ..test_config()
    }
}

/// Miss rate and mAP with obj2's current velocity set to `v` and obj2's step-3 point at `p2`.
fn scaled_case(v: (f32, f32), p2: (f32, f32)) -> (f64, f64) {
    let config = velocity_scaling_config();
    let mut scenario = test_scenario();
    scenario.tracks[1].states[0].velocity_x = v.0;
    scenario.tracks[1].states[0].velocity_y = v.1;
    let (o1, o2) = base();
    let o2 = with_step3(&o2, p2);
    let stats = stats_with(&config, &scenario, vec![joint(0.5, &o1, &o2)]);
    let report = MotionMetricsReport::from_stats(&config, &stats);
    let m = report.get("TYPE_VEHICLE_3").unwrap();
    (m.miss_rate, m.map)
}

#[test]
fn a4_velocity_scaling_lateral() {
    let p = (-5.0, 0.75);
    assert_eq!(scaled_case((-10.0, 0.0), p), (0.0, 1.0));
    assert_eq!(scaled_case((0.0, 0.0), p).0, 1.0);
    assert_eq!(scaled_case((1.9999, 0.0), p).0, 1.0);
    assert_eq!(
        scaled_case((1.999, 0.0), p).0,
        1.0,
        "the Python test's value"
    );
    assert_eq!(scaled_case((2.001, 0.0), p).0, 0.0);
}

#[test]
fn a4_velocity_scaling_longitudinal() {
    let p = (-6.5, 0.0);
    assert_eq!(scaled_case((-10.0, 0.0), p), (0.0, 1.0));
    assert_eq!(scaled_case((0.0, 0.0), p).0, 1.0);
    assert_eq!(scaled_case((1.9999, 0.0), p).0, 1.0);
    assert_eq!(
        scaled_case((1.999, 0.0), p).0,
        1.0,
        "the Python test's value"
    );
    assert_eq!(scaled_case((2.001, 0.0), p).0, 0.0);
}

fn ade_predictions(obj2_pred0: &[(f32, f32)]) -> Vec<JointTrajectories> {
    vec![
        joint(0.5, &[(4., 0.), (6., 0.), (8., 0.), (10., 0.)], obj2_pred0),
        joint(
            0.5,
            &[(14., 0.), (16., 0.), (18., 0.), (20., 0.)],
            &[(0., 22.), (0., 23.), (0., 24.), (0., 25.)],
        ),
    ]
}

#[test]
fn a5_min_ade_min_fde() {
    let config = test_config();
    let stats = stats_with(
        &config,
        &test_scenario(),
        ade_predictions(&[(0., 2.), (0., 3.), (0., 4.), (0., 5.)]),
    );
    let report = MotionMetricsReport::from_stats(&config, &stats);
    let m = report.get("TYPE_VEHICLE_3").unwrap();
    assert!((m.min_ade - 5.97487).abs() < 1e-4, "minADE {}", m.min_ade);
    assert!((m.min_fde - 8.53553).abs() < 1e-4, "minFDE {}", m.min_fde);
}

#[test]
fn a5_min_ade_batch_of_two_scenarios() {
    let config = test_config();
    let mut pooled = BucketedStats::default();
    for (id, obj2) in [
        ("test0", [(0., 2.), (0., 3.), (0., 4.), (0., 5.)]),
        ("test1", [(0., 2.), (0., 3.), (0., 5.), (0., 5.)]),
    ] {
        let mut scenario = test_scenario();
        scenario.scenario_id = id.into();
        let preds = predictions(id, ade_predictions(&obj2));
        let stats = compute_scenario_stats(
            &config,
            &scenario,
            &preds,
            Some(PredictionKind::Interaction),
        )
        .unwrap();
        pooled.merge(&stats);
    }
    let s = vehicle_3(&pooled);
    assert_eq!(s.min_ade.count, 2);
    let report = MotionMetricsReport::from_stats(&config, &pooled);
    let m = report.get("TYPE_VEHICLE_3").unwrap();
    assert!((m.min_ade - 6.021516).abs() < 1e-4, "minADE {}", m.min_ade);
    assert!((m.min_fde - 8.53553).abs() < 1e-4, "minFDE {}", m.min_fde);
}

#[test]
fn a6_object_and_trajectory_type_priority() {
    let config = test_config();
    let mut scenario = test_scenario();
    for s in &mut scenario.tracks[0].states {
        (s.center_x, s.center_y, s.velocity_x, s.velocity_y) = (0.0, 0.0, 0.0, 0.0);
    }
    scenario.tracks[1].object_type = ObjectType::Pedestrian;
    let zeros = [(0f32, 0f32); 4];
    let (_, o2) = base();
    let far = with_step3(&o2, (-7.01, 0.0));
    let stats = stats_with(
        &config,
        &scenario,
        vec![joint(0.8, &zeros, &far), joint(0.5, &zeros, &o2)],
    );
    assert!(
        stats.get(ObjectType::Vehicle, 3).is_none(),
        "no TYPE_VEHICLE entry"
    );
    let s = stats
        .get(ObjectType::Pedestrian, 3)
        .expect("TYPE_PEDESTRIAN entry");
    assert_eq!(s.miss_rate.mean(), 0.0);
    assert_eq!(
        s.pr_buckets[TrajectoryType::Stationary as usize].num_trajectories,
        0
    );
    assert_eq!(
        s.pr_buckets[TrajectoryType::Straight as usize].num_trajectories,
        1
    );
    let report = MotionMetricsReport::from_stats(&config, &stats);
    assert_eq!(report.get("TYPE_PEDESTRIAN_3").unwrap().map, 0.5);
    assert_eq!(report.get("TYPE_VEHICLE_3").unwrap().map, -1.0);
}

#[test]
fn a7_invalid_joint_predictions() {
    let (o1, o2) = base();
    let bad = JointTrajectories {
        trajectories: vec![SingleTrajectory::new(1, &o1), SingleTrajectory::new(1, &o2)],
        confidence: 0.5,
    };
    let preds = predictions("test", vec![joint(0.8, &o1, &o2), bad]);
    let err = compute_scenario_stats(
        &test_config(),
        &test_scenario(),
        &preds,
        Some(PredictionKind::Interaction),
    )
    .unwrap_err();
    assert!(
        matches!(err, MetricsError::InconsistentJoint { joint: 1, .. }),
        "{err}"
    );
    assert!(err
        .to_string()
        .contains("joint predictions do not contain the same predicted objects"));
}

#[test]
fn a7_missing_object_predictions() {
    let (o1, o2) = base();
    let jt = JointTrajectories {
        trajectories: vec![SingleTrajectory::new(3, &o1), SingleTrajectory::new(4, &o2)],
        confidence: 0.5,
    };
    let preds = predictions("test", vec![jt]);
    let err = compute_scenario_stats(
        &test_config(),
        &test_scenario(),
        &preds,
        Some(PredictionKind::Interaction),
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            MetricsError::ExtraObject { object_id: 3, .. } | MetricsError::MissingObject { .. }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("scenario test"), "{err}");
}
