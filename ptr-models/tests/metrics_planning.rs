//! Open-loop planning metrics (GameFormer protocol, gameformer_dipp.md section 2.1) on hand-computed
//! cases: a head-on collision (first colliding step worked out by hand), a 4.6 m deviation (a miss;
//! 4.4 m is not), a perfect plan, prediction ADE/FDE with masked steps, aggregation, bad lengths and
//! the scenario-to-instance selection. Distances are exact up to f64 rounding: tolerance 1e-9.

use std::f64::consts::PI;

use ptr_models::metrics::planning::*;
use ptr_models::scenario::{ObjectState, ObjectType, Scenario, Track};

fn line(y: f64, speed: f64) -> Vec<[f64; 2]> {
    (0..PLAN_STEPS)
        .map(|t| [speed * 0.1 * (t + 1) as f64, y])
        .collect()
}

fn neighbour(future: Vec<Pose>) -> Neighbour {
    Neighbour {
        length: 4.5,
        width: 2.0,
        future,
        prediction: None,
    }
}

fn instance(
    plan: Vec<[f64; 2]>,
    ego_future: Vec<[f64; 2]>,
    neighbours: Vec<Neighbour>,
) -> PlanningInstance {
    PlanningInstance {
        id: "test@10".into(),
        current: [0.0, 0.0],
        ego_length: 4.5,
        ego_width: 2.0,
        plan,
        ego_future,
        neighbours,
    }
}

/// A neighbour in the adjacent lane (3.5 m to the left) driving alongside at the ego's speed.
fn alongside() -> Neighbour {
    neighbour(
        line(3.5, 10.0)
            .iter()
            .map(|p| Pose {
                x: p[0],
                y: p[1],
                heading: 0.0,
                valid: true,
            })
            .collect(),
    )
}

#[test]
fn head_on_collision() {
    // Ego east at 10 m/s from the origin; the other car west at 10 m/s from x = 40, both 4.5 x 2 m
    // (3 circles each, 1.25 m apart). The front circles are (40 - 2(t+1)) - 2.5 m apart and the
    // threshold is 4 / sqrt(3.8) = 2.052 m: first below it at t + 1 = 18, i.e. step 17.
    let oncoming: Vec<Pose> = (0..PLAN_STEPS)
        .map(|t| Pose {
            x: 40.0 - (t + 1) as f64,
            y: 0.0,
            heading: PI,
            valid: true,
        })
        .collect();
    let inst = instance(
        line(0.0, 10.0),
        line(0.0, 10.0),
        vec![alongside(), neighbour(oncoming.clone())],
    );
    assert_eq!(first_collision(&inst), Some((17, 1)));
    let m = evaluate_instance(&inst).unwrap();
    assert!(m.collision && !m.miss);
    // The same car, invalid (not logged) from step 10 on: no collision.
    let mut gone = oncoming;
    for p in &mut gone[10..] {
        p.valid = false;
    }
    let inst = instance(line(0.0, 10.0), line(0.0, 10.0), vec![neighbour(gone)]);
    assert_eq!(first_collision(&inst), None);
}

#[test]
fn circle_layout_and_threshold() {
    assert_eq!(
        circle_centres([0.0, 0.0], 0.0, 3.0, 2.0),
        vec![[0.5, 0.0], [-0.5, 0.0]]
    );
    assert_eq!(circle_centres([0.0, 0.0], 0.0, 6.0, 2.0).len(), 3);
    let bus = circle_centres([1.0, 1.0], PI / 2.0, 12.0, 2.0);
    assert_eq!(bus.len(), 5);
    assert!(
        (bus[1][1] - 6.0).abs() < 1e-12 && (bus[3][1] - 3.5).abs() < 1e-12,
        "{bus:?}"
    );
    // Side by side, centres 2.05 m apart: threshold 2.0520 -> collide; 2.06 m: not.
    let a = ([0.0, 0.0], 0.0, 4.5, 2.0);
    assert!(boxes_collide(a, ([0.0, 2.05], 0.0, 4.5, 2.0)));
    assert!(!boxes_collide(a, ([0.0, 2.06], 0.0, 4.5, 2.0)));
}

#[test]
fn deviation_of_4_6_m_is_a_miss() {
    let gt = line(0.0, 10.0);
    let shifted = line(4.6, 10.0);
    let m = evaluate_instance(&instance(shifted, gt.clone(), vec![])).unwrap();
    assert!(m.miss);
    for e in m.planning_errors {
        assert!((e - 4.6).abs() < 1e-9);
    }
    let m = evaluate_instance(&instance(line(4.4, 10.0), gt.clone(), vec![])).unwrap();
    assert!(!m.miss, "4.4 m is inside the 4.5 m corridor");
    // A plan drifting linearly to 4.6 m at 5 s: errors 0.92 / 2.76 / 4.6 m; the last point is
    // 4.6 m from its nearest logged point (50, 0): a miss.
    let drift: Vec<[f64; 2]> = gt
        .iter()
        .enumerate()
        .map(|(t, p)| [p[0], 4.6 * (t + 1) as f64 / 50.0])
        .collect();
    let m = evaluate_instance(&instance(drift, gt.clone(), vec![])).unwrap();
    assert!(m.miss);
    for (e, want) in m.planning_errors.iter().zip([0.92, 2.76, 4.6]) {
        assert!((e - want).abs() < 1e-9, "{e} vs {want}");
    }
    // No time alignment: a plan 20 m behind the logged path but on it is not a miss.
    let lagging: Vec<[f64; 2]> = gt.iter().map(|p| [(p[0] - 20.0).max(1.0), 0.0]).collect();
    let m = evaluate_instance(&instance(lagging, gt, vec![])).unwrap();
    assert!(!m.miss);
    assert!((m.planning_errors[2] - 20.0).abs() < 1e-9);
}

#[test]
fn perfect_plan() {
    let gt = line(0.0, 10.0);
    let mut nb = alongside();
    nb.prediction = Some(nb.future.iter().map(|p| [p.x, p.y]).collect());
    let m = evaluate_instance(&instance(gt.clone(), gt, vec![nb])).unwrap();
    assert!(!m.collision && !m.miss);
    assert_eq!(m.planning_errors, [0.0; 3]);
    assert_eq!(m.prediction, Some((0.0, 0.0)));
}

#[test]
fn prediction_ade_fde_masking() {
    let mut a = alongside();
    a.prediction = Some(a.future.iter().map(|p| [p.x, p.y + 1.0]).collect());
    let mut b = alongside();
    for p in &mut b.future[40..] {
        p.valid = false;
    }
    b.prediction = Some(b.future.iter().map(|p| [p.x + 3.0, p.y + 4.0]).collect());
    // Invalid at the first future step: not counted.
    let mut c = alongside();
    c.future[0].valid = false;
    c.prediction = Some(vec![[100.0, 100.0]; PLAN_STEPS]);
    // a: ADE 1, FDE 1. b: 40 steps of 5 m, 10 masked: ADE 4, FDE 0. Mean: (2.5, 0.5).
    let (ade, fde) = prediction_errors(&[a, b, c.clone()]).unwrap();
    assert!(
        (ade - 2.5).abs() < 1e-9 && (fde - 0.5).abs() < 1e-9,
        "{ade} {fde}"
    );
    assert_eq!(prediction_errors(&[c]), None);
}

#[test]
fn plan_heading_clamps_backward_motion() {
    let h = plan_headings([0.0, 0.0], &[[1.0, 1.0], [0.0, 2.0], [0.0, 2.0]]);
    assert!((h[0] - PI / 4.0).abs() < 1e-12);
    assert!(
        (h[1] - 1.0f64.atan2(1e-3)).abs() < 1e-12,
        "dx < 0 is clamped to 1e-3"
    );
    assert_eq!(h[2], 0.0);
}

#[test]
fn aggregation_in_percent_and_metres() {
    let gt = line(0.0, 10.0);
    let mut acc = PlanningAccumulator::default();
    acc.add(&evaluate_instance(&instance(gt.clone(), gt.clone(), vec![])).unwrap());
    acc.add(&evaluate_instance(&instance(line(4.6, 10.0), gt, vec![])).unwrap());
    let r = acc.report();
    assert_eq!(r.instances, 2);
    assert_eq!(r.miss_rate_percent, 50.0);
    assert_eq!(r.collision_rate_percent, 0.0);
    assert!((r.planning_error_5s - 2.3).abs() < 1e-9);
    assert_eq!(r.prediction_ade, None);
}

#[test]
fn wrong_lengths_are_errors() {
    let gt = line(0.0, 10.0);
    let err = evaluate_instance(&instance(gt[..49].to_vec(), gt.clone(), vec![])).unwrap_err();
    assert!(
        err.to_string().contains("test@10") && err.to_string().contains("plan"),
        "{err}"
    );
    let mut nb = alongside();
    nb.future.pop();
    let err = evaluate_instance(&instance(gt.clone(), gt.clone(), vec![nb])).unwrap_err();
    assert!(err.to_string().contains("neighbours[0].future"), "{err}");
    let mut nan = gt.clone();
    nan[3][1] = f64::NAN;
    assert!(matches!(
        evaluate_instance(&instance(nan, gt, vec![])),
        Err(PlanningError::NonFinite { .. })
    ));
}

#[test]
fn scenario_selection_and_ego_frame() {
    // The SDC at (100, 50) heading north at 10 m/s; 12 other cars east of it at 3, 6, ... m, and
    // one invalid at the current step.
    let car = |id, x0: f64, valid_now: bool| Track {
        id,
        object_type: ObjectType::Vehicle,
        states: (0..91)
            .map(|k| ObjectState {
                center_x: x0,
                center_y: 50.0 + (k as f64 - 10.0),
                length: 4.5,
                width: 2.0,
                heading: (PI / 2.0) as f32,
                velocity_y: 10.0,
                valid: valid_now || k != 10,
                ..Default::default()
            })
            .collect(),
    };
    let mut tracks = vec![car(0, 100.0, true)];
    tracks.push(car(99, 100.5, false));
    for i in (1..=12).rev() {
        tracks.push(car(i, 100.0 + 3.0 * i as f64, true));
    }
    let scenario = Scenario {
        scenario_id: "synthetic".into(),
        tracks,
        sdc_track_index: 0,
        ..Default::default()
    };
    let (sdc, frame, ids) = select_agents(&scenario, 10).unwrap();
    assert_eq!(sdc, 0);
    let picked: Vec<i32> = ids.iter().map(|&i| scenario.tracks[i].id).collect();
    assert_eq!(
        picked,
        (1..=10).collect::<Vec<_>>(),
        "the 10 nearest valid, nearest first"
    );
    // North is +x in the ego frame; east is -y.
    let p = frame.point(103.0, 51.0);
    assert!(
        (p[0] - 1.0).abs() < 1e-6 && (p[1] + 3.0).abs() < 1e-6,
        "{p:?}"
    );
    let q = frame.to_global(p);
    assert!((q[0] - 103.0).abs() < 1e-9 && (q[1] - 51.0).abs() < 1e-9);
    // Following the log exactly: no miss, no error; everyone drives in parallel: no collision.
    let plan: Vec<[f64; 2]> = (1..=50).map(|k| [k as f64, 0.0]).collect();
    let inst = scenario_instance(&scenario, 10, plan, None).unwrap();
    assert_eq!(inst.neighbours.len(), 10);
    let m = evaluate_instance(&inst).unwrap();
    assert!(!m.collision && !m.miss, "{m:?}");
    // The heading is stored as f32 (pi/2 off by 4.4e-8 rad), i.e. 2.2e-6 m at 50 m.
    assert!(m.planning_errors.iter().all(|e| *e < 1e-5), "{m:?}");
    assert_eq!(test_steps(91), vec![10, 15, 20, 25, 30, 35, 40]);
    let err = select_agents(
        &Scenario {
            sdc_track_index: 50,
            ..scenario.clone()
        },
        10,
    )
    .unwrap_err();
    assert!(err.to_string().contains("synthetic"), "{err}");
}
