//! Overlap rate (womd_metrics.md section 2.4) and soft mAP on hand-built cases, since the official
//! fixture's overlap rates are all 0: only the top-1 hypothesis counts; other objects count only if
//! valid at the current step and at that step; boxes that only touch do not overlap; the predicted
//! box takes its heading from the predicted points and its size from the agent's ground truth at
//! that step. Expected values are exact (0/1 outcomes and ratios of small integers).

use ptr_models::metrics::report::MotionMetricsReport;
use ptr_models::metrics::{
    compute_scenario_stats, JointTrajectories, MotionMetricsConfig, MultimodalPrediction,
    PredictionKind, ScenarioPredictions, SingleTrajectory, StepConfig,
};
use ptr_models::scenario::{ObjectState, ObjectType, RequiredPrediction, Scenario, Track};

fn config() -> MotionMetricsConfig {
    MotionMetricsConfig {
        track_steps_per_second: 10,
        prediction_steps_per_second: 10,
        track_history_samples: 0,
        track_future_samples: 4,
        step_configurations: vec![StepConfig {
            measurement_step: 3,
            lateral_miss_threshold: 1.0,
            longitudinal_miss_threshold: 2.0,
        }],
        ..MotionMetricsConfig::challenge()
    }
}

fn boxed(id: i32, at: impl Fn(usize) -> (f64, f64), length: f32, width: f32) -> Track {
    Track {
        id,
        object_type: ObjectType::Vehicle,
        states: (0..5)
            .map(|k| {
                let (x, y) = at(k);
                ObjectState {
                    center_x: x,
                    center_y: y,
                    length,
                    width,
                    valid: true,
                    ..Default::default()
                }
            })
            .collect(),
    }
}

/// Object 1 (to predict) drives east at 5 m per step from the origin, 4 x 2 m; object 2 is a
/// parked 4 x 2 m car centred at (20, 0).
fn scenario() -> Scenario {
    Scenario {
        scenario_id: "overlap".into(),
        tracks: vec![
            boxed(1, |k| (5.0 * k as f64, 0.0), 4.0, 2.0),
            boxed(2, |_| (20.0, 0.0), 4.0, 2.0),
        ],
        tracks_to_predict: vec![RequiredPrediction {
            track_index: 0,
            ..Default::default()
        }],
        ..Default::default()
    }
}

fn overlap_and_soft_map(scenario: &Scenario, modes: &[(f32, [(f32, f32); 4])]) -> (f64, f64, f64) {
    let preds = ScenarioPredictions {
        scenario_id: scenario.scenario_id.clone(),
        multi_modal_predictions: vec![MultimodalPrediction {
            joint_predictions: modes
                .iter()
                .map(|(c, pts)| JointTrajectories {
                    trajectories: vec![SingleTrajectory::new(1, pts)],
                    confidence: *c,
                })
                .collect(),
        }],
    };
    let c = config();
    let stats = compute_scenario_stats(&c, scenario, &preds, Some(PredictionKind::Motion)).unwrap();
    let r = MotionMetricsReport::from_stats(&c, &stats);
    let b = r.get("TYPE_VEHICLE_3").unwrap();
    (b.overlap_rate, b.map, b.soft_map)
}

const INTO_CAR: [(f32, f32); 4] = [(5., 0.), (10., 0.), (15., 0.), (17., 0.)];
const SHORT: [(f32, f32); 4] = [(1., 0.), (2., 0.), (3., 0.), (4., 0.)];

#[test]
fn top1_overlapping_counts() {
    // At step 3 the box spans x in [15, 19]; the parked car [18, 22].
    assert_eq!(
        overlap_and_soft_map(&scenario(), &[(0.9, INTO_CAR), (0.1, SHORT)]).0,
        1.0
    );
}

#[test]
fn only_the_top1_hypothesis_counts() {
    assert_eq!(
        overlap_and_soft_map(&scenario(), &[(0.1, INTO_CAR), (0.9, SHORT)]).0,
        0.0
    );
    // Equal confidences: the first one.
    assert_eq!(
        overlap_and_soft_map(&scenario(), &[(0.5, SHORT), (0.5, INTO_CAR)]).0,
        0.0
    );
    assert_eq!(
        overlap_and_soft_map(&scenario(), &[(0.0, INTO_CAR), (0.0, SHORT)]).0,
        1.0
    );
}

#[test]
fn touching_boxes_do_not_overlap() {
    let touching = [(5., 0.), (10., 0.), (15., 0.), (16., 0.)]; // [14, 18] against [18, 22]
    assert_eq!(overlap_and_soft_map(&scenario(), &[(1.0, touching)]).0, 0.0);
}

#[test]
fn other_object_must_be_valid_now_and_then() {
    let mut s = scenario();
    s.tracks[1].states[0].valid = false; // not valid at the current step: not a candidate
    assert_eq!(overlap_and_soft_map(&s, &[(1.0, INTO_CAR)]).0, 0.0);
    let mut s = scenario();
    s.tracks[1].states[4].valid = false; // invalid at the overlapping step
    assert_eq!(overlap_and_soft_map(&s, &[(1.0, INTO_CAR)]).0, 0.0);
}

#[test]
fn predicted_box_size_from_ground_truth_at_that_step() {
    let mut s = scenario();
    s.tracks[0].states[4].length = 0.5; // [16.75, 17.25]: clear of the car
    assert_eq!(overlap_and_soft_map(&s, &[(1.0, INTO_CAR)]).0, 0.0);
}

#[test]
fn predicted_box_heading_from_predicted_points() {
    // An 8 x 2 m agent; a 2 x 2 m box at (10, 3). Driving east through (10, 0) the agent's box
    // spans y in [-1, 1]: clear. Driving north through (10, 0) it spans y in [-4, 4]: overlap,
    // although the ground-truth heading is 0 throughout.
    let mut s = scenario();
    s.tracks[0] = boxed(1, |k| (5.0 * k as f64, 0.0), 8.0, 2.0);
    s.tracks[1] = boxed(2, |_| (10.0, 3.0), 2.0, 2.0);
    let east = [(5., 0.), (10., 0.), (15., 0.), (20., 0.)];
    let north = [(10., -5.), (10., 0.), (10., 5.), (10., 10.)];
    assert_eq!(overlap_and_soft_map(&s, &[(1.0, east)]).0, 0.0);
    assert_eq!(overlap_and_soft_map(&s, &[(1.0, north)]).0, 1.0);
}

#[test]
fn soft_map_skips_duplicate_true_positives() {
    // Three hypotheses near the truth (20, 0) at step 3 by confidence 0.5 (miss), 0.3 (hit),
    // 0.2 (hit again). mAP samples: .5F .3T .2F -> precision 0, 1/2, 1/3; recall 0, 1, 1 -> AP 0.5.
    // Soft mAP drops the duplicate: .5F .3T -> AP 0.5 as well; with the duplicate first in
    // confidence (.5T .3T .2F) mAP is 1 and soft mAP 1.
    let hit = [(5., 0.), (10., 0.), (15., 0.), (20.5, 0.)];
    let miss = [(5., 0.), (10., 0.), (15., 0.), (25., 0.)];
    let (_, map, soft) = overlap_and_soft_map(&scenario(), &[(0.5, miss), (0.3, hit), (0.2, hit)]);
    assert_eq!((map, soft), (0.5, 0.5));
    let (_, map, soft) = overlap_and_soft_map(&scenario(), &[(0.5, hit), (0.3, hit), (0.2, miss)]);
    assert_eq!((map, soft), (1.0, 1.0));
    // Miss first, then duplicates with a lower confidence than another miss:
    // mAP .6F .4T .3F(dup) .2F -> AP 0.5; soft .6F .4T .2F -> AP 0.5.
    let (_, map, soft) = overlap_and_soft_map(
        &scenario(),
        &[(0.6, miss), (0.4, hit), (0.3, hit), (0.2, miss)],
    );
    assert_eq!((map, soft), (0.5, 0.5));
}

#[test]
fn soft_map_differs_when_pooled() {
    // Two objects in the same (vehicle, STRAIGHT) bucket. A: .9 hit, .8 hit (duplicate);
    // B: .7 miss, .6 hit. mAP samples .9T .8F .7F .6T over 2 ground truths: precision
    // 1, 1/2, 1/3, 1/2 at recall 1/2, 1/2, 1/2, 1 -> AP = 1/2 * 1/2 + 1/2 * 1 = 0.75.
    // Soft: .9T .7F .6T: precision 1, 1/2, 2/3 at recall 1/2, 1/2, 1 -> AP = 2/3 * 1/2 + 1/2 = 5/6.
    let mut s = scenario();
    s.tracks[1] = boxed(2, |_| (500.0, 500.0), 4.0, 2.0);
    s.tracks
        .push(boxed(3, |k| (5.0 * k as f64, 10.0), 4.0, 2.0));
    s.tracks_to_predict.push(RequiredPrediction {
        track_index: 2,
        ..Default::default()
    });
    let line = |id, y: f32, last: f32| {
        SingleTrajectory::new(id, &[(5., y), (10., y), (15., y), (last, y)])
    };
    let mmp = |id, y, modes: &[(f32, f32)]| MultimodalPrediction {
        joint_predictions: modes
            .iter()
            .map(|&(c, last)| JointTrajectories {
                trajectories: vec![line(id, y, last)],
                confidence: c,
            })
            .collect(),
    };
    let preds = ScenarioPredictions {
        scenario_id: s.scenario_id.clone(),
        multi_modal_predictions: vec![
            mmp(1, 0.0, &[(0.9, 20.5), (0.8, 19.5)]),
            mmp(3, 10.0, &[(0.7, 25.0), (0.6, 20.0)]),
        ],
    };
    let c = config();
    let stats = compute_scenario_stats(&c, &s, &preds, Some(PredictionKind::Motion)).unwrap();
    let r = MotionMetricsReport::from_stats(&c, &stats);
    let b = r.get("TYPE_VEHICLE_3").unwrap();
    assert!((b.map - 0.75).abs() < 1e-6, "{b:?}");
    assert!((b.soft_map - 5.0 / 6.0).abs() < 1e-6, "{b:?}");
    assert_eq!(b.miss_rate, 0.0);
}
