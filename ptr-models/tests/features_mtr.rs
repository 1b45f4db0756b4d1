//! MTR sample features on hand-made scenarios with known answers (reference/mtr.md 1.3-1.5).

use ptr_models::features::mtr_sample::{
    build_mtr_sample, select_nearest_polylines, MtrFeatureConfig,
};
use ptr_models::features::polylines::{all_polylines, split_polylines};
use ptr_models::features::toy::{lane, line_points, straight_track, t_junction};
use ptr_models::scenario::{
    ObjectType, RequiredPrediction, Scenario, CURRENT_TIME_INDEX, NUM_STEPS,
};

const TOL: f32 = 1e-4; // f32 rounding of ~100 m coordinates is ~1e-5

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() <= TOL * (1.0 + b.abs())
}

fn scene(
    tracks: Vec<ptr_models::scenario::Track>,
    predict: &[i32],
    map: Vec<ptr_models::scenario::MapFeature>,
) -> Scenario {
    Scenario {
        scenario_id: "hand".into(),
        timestamps_seconds: (0..NUM_STEPS).map(|t| t as f64 * 0.1).collect(),
        current_time_index: CURRENT_TIME_INDEX as i32,
        tracks,
        dynamic_map_states: vec![],
        map_features: map,
        sdc_track_index: 1,
        objects_of_interest: vec![],
        tracks_to_predict: predict
            .iter()
            .map(|&i| RequiredPrediction {
                track_index: i,
                ..Default::default()
            })
            .collect(),
    }
}

#[test]
fn agent_frame_rotation_heading_velocity_and_flags() {
    let north = std::f32::consts::FRAC_PI_2;
    // center agent at (100, 50) heading north at 5 m/s; another 10 m ahead of it heading west at 3 m/s.
    let tracks = vec![
        straight_track(7, ObjectType::Vehicle, 100.0, 50.0, north, 5.0),
        straight_track(
            8,
            ObjectType::Vehicle,
            100.0,
            60.0,
            std::f32::consts::PI,
            3.0,
        ),
        straight_track(9, ObjectType::Pedestrian, 97.0, 50.0, north, 1.0),
    ];
    let s = scene(
        tracks,
        &[0, 2],
        vec![lane(1, line_points((100.0, 0.0), (100.0, 200.0), 0.5), &[])],
    );
    let cfg = MtrFeatureConfig::default();
    let m = build_mtr_sample(&s, &cfg).unwrap();
    assert_eq!(m.obj_trajs.shape, vec![2, 3, 11, 29]);
    let cur = |c: usize, o: usize| m.obj_trajs.slice(&[c, o, 10]).to_vec();
    // track 1 in agent 0's frame: 10 m ahead, heading +90 deg (west relative to north = left).
    let f = cur(0, 1);
    assert!(close(f[0], 10.0) && f[1].abs() < TOL, "{:?}", &f[0..3]);
    assert!(close(f[2], 0.0));
    assert!(
        close(f[23], 1.0) && f[24].abs() < TOL,
        "sin/cos {:?}",
        &f[23..25]
    ); // rel heading = +pi/2
       // velocity (-3, 0) world = 3 m/s to the left in the agent frame.
    assert!(f[25].abs() < TOL && close(f[26], 3.0), "v {:?}", &f[25..27]);
    // flags: vehicle, not center, sdc (track 1 is the SDC)
    assert_eq!(&f[6..11], &[1.0, 0.0, 0.0, 0.0, 1.0]);
    // time one-hot at step 10 and the timestamp
    assert_eq!(f[21], 1.0);
    assert_eq!(f[11..21].iter().sum::<f32>(), 0.0);
    assert!(close(f[22], 1.0));
    // pedestrian 3 m to the left of agent 0 (west of a north-facing agent)
    let p = cur(0, 2);
    assert!(p[0].abs() < TOL && close(p[1], 3.0), "{:?}", &p[0..2]);
    // the pedestrian flag is set (MTR's typo fixed)
    assert_eq!(&p[6..11], &[0.0, 1.0, 0.0, 0.0, 0.0]);
    // center flag on the pedestrian's own sample
    assert_eq!(cur(1, 2)[9], 1.0);
    assert_eq!(cur(0, 0)[9], 1.0);
    // the center agent itself is at the origin with heading 0 and speed 5 forward, history behind it
    let c = cur(0, 0);
    assert!(c[0].abs() < TOL && c[1].abs() < TOL && close(c[24], 1.0) && close(c[25], 5.0));
    let h0 = m.obj_trajs.slice(&[0, 0, 0]).to_vec();
    assert!(close(h0[0], -5.0), "1 s ago 5 m behind: {}", h0[0]);
    assert!(close(h0[22], 0.0) && h0[11] == 1.0);
    // constant velocity: zero acceleration
    assert!(c[27].abs() < 1e-3 && c[28].abs() < 1e-3);
    // future: 8 s ahead at 5 m/s = 40 m forward
    let fut = m.center_gt_trajs.slice(&[0, 79]);
    assert!(
        close(fut[0], 40.0) && fut[1].abs() < TOL && close(fut[2], 5.0),
        "{fut:?}"
    );
    assert_eq!(m.center_gt_final_valid_idx, vec![79, 79]);
    assert_eq!(
        m.obj_types,
        vec![
            ObjectType::Vehicle,
            ObjectType::Vehicle,
            ObjectType::Pedestrian
        ]
    );
    assert_eq!(m.obj_ids, vec![7, 8, 9]);
    assert_eq!(m.center_objects_id, vec![7, 9]);
    assert_eq!(m.sdc_track_index, Some(1));
    assert!(m.obj_trajs.all_finite() && m.map_polylines.all_finite());

    // compat switch reproduces the official typo: the pedestrian flag is always 0
    let official = build_mtr_sample(
        &s,
        &MtrFeatureConfig {
            compat_official_typo: true,
            ..cfg
        },
    )
    .unwrap();
    let p = official.obj_trajs.slice(&[0, 2, 10]);
    assert_eq!(&p[6..11], &[0.0, 0.0, 0.0, 0.0, 0.0]);
    let all_dim7: f32 = official.obj_trajs.data.chunks(29).map(|r| r[7]).sum();
    assert_eq!(all_dim7, 0.0);
}

#[test]
fn invalid_steps_are_zero_and_objects_without_history_are_dropped() {
    let mut tracks = vec![
        straight_track(1, ObjectType::Vehicle, 0.0, 0.0, 0.0, 10.0),
        straight_track(2, ObjectType::Vehicle, 20.0, 0.0, 0.0, 10.0), // SDC
        straight_track(3, ObjectType::Cyclist, 0.0, 5.0, 0.0, 4.0),
        straight_track(4, ObjectType::Vehicle, 0.0, -5.0, 0.0, 4.0),
    ];
    // track 0 appears only at step 3; its velocity before is garbage (MTR leaks it into the acceleration)
    for t in 0..3 {
        tracks[0].states[t].valid = false;
        tracks[0].states[t].velocity_x = -1.0;
    }
    // track 3 exists only in the future: dropped
    for t in 0..=CURRENT_TIME_INDEX {
        tracks[3].states[t].valid = false;
    }
    // cyclist's future ends at step 60 (future index 49)
    for t in 61..NUM_STEPS {
        tracks[2].states[t].valid = false;
    }
    let s = scene(tracks, &[0, 2], vec![]);
    let m = build_mtr_sample(&s, &MtrFeatureConfig::default()).unwrap();
    assert_eq!(m.num_objects(), 3);
    assert_eq!(m.obj_ids, vec![1, 2, 3]);
    assert_eq!(m.track_index_to_predict, vec![0, 2]);
    let mask: Vec<f32> = m.obj_trajs_mask.slice(&[0, 0]).to_vec();
    assert_eq!(&mask[..4], &[0.0, 0.0, 0.0, 1.0]);
    assert!(m.obj_trajs.slice(&[0, 0, 1]).iter().all(|&v| v == 0.0));
    // first valid step: acceleration (10 - (-1)) / 0.1 = 110 from the stored invalid velocity
    let f3 = m.obj_trajs.slice(&[0, 0, 3]);
    assert!(close(f3[27], 110.0), "{}", f3[27]);
    assert_eq!(m.center_gt_final_valid_idx, vec![79, 49]);
    let gm = m.center_gt_trajs_mask.slice(&[1]);
    assert_eq!(gm.iter().sum::<f32>(), 50.0);
    assert!(m.center_gt_trajs.slice(&[1, 50]).iter().all(|&v| v == 0.0));
    // last_pos is the current position (valid at step 10)
    let lp = m.obj_trajs_last_pos.slice(&[0, 1]);
    assert!(close(lp[0], 20.0));
    // empty map: MTR's placeholder of two zero points
    assert_eq!(m.map_polylines.shape, vec![2, 1, 20, 9]);
}

#[test]
fn map_polylines_frame_pre_xy_and_center() {
    let north = std::f32::consts::FRAC_PI_2;
    // a lane of 5 points 0.5 m apart along +y starting 10 m north of the agent, agent heading north.
    let map = vec![lane(1, line_points((0.0, 10.0), (0.0, 12.0), 0.5), &[])];
    let s = scene(
        vec![
            straight_track(1, ObjectType::Vehicle, 0.0, 0.0, north, 0.0),
            straight_track(2, ObjectType::Vehicle, 5.0, 0.0, 0.0, 0.0),
        ],
        &[0],
        map,
    );
    let m = build_mtr_sample(&s, &MtrFeatureConfig::default()).unwrap();
    assert_eq!(m.map_polylines.shape, vec![1, 1, 20, 9]);
    let p = m.map_polylines.slice(&[0, 0]);
    // point 0: x = 10 ahead, dir 0 (first point), type 2 (surface street), pre = itself
    assert!(close(p[0], 10.0) && p[1].abs() < TOL);
    assert_eq!(&p[3..6], &[0.0, 0.0, 0.0]);
    assert_eq!(p[6], 2.0);
    assert!(close(p[7], 10.0) && p[8].abs() < TOL);
    // point 2: x = 11, dir forward (1, 0) in the agent frame, pre = point 1
    let q = &p[2 * 9..3 * 9];
    assert!(close(q[0], 11.0) && close(q[3], 1.0) && q[4].abs() < TOL && close(q[7], 10.5));
    // padding is zero and masked
    assert!(p[5 * 9..].iter().all(|&v| v == 0.0));
    assert_eq!(m.map_polylines_mask.slice(&[0, 0]).iter().sum::<f32>(), 5.0);
    let c = m.map_polylines_center.slice(&[0, 0]);
    assert!(close(c[0], 11.0) && c[1].abs() < TOL);
}

#[test]
fn nearest_768_selection_relative_to_a_point_30m_ahead() {
    // 1000 two-point polylines (1.5 m apart, so each is its own piece), along the y axis north of (0, 0),
    // agent at the origin heading north: the target point is (0, 30).
    let mut map = Vec::new();
    for i in 0..1000 {
        let y = -700.0 + i as f64 * 1.5;
        map.push(lane(
            i,
            vec![
                ptr_models::scenario::MapPoint { x: 0.0, y, z: 0.0 },
                ptr_models::scenario::MapPoint { x: 0.2, y, z: 0.0 },
            ],
            &[],
        ));
    }
    let s = scene(
        vec![
            straight_track(
                1,
                ObjectType::Vehicle,
                0.0,
                0.0,
                std::f32::consts::FRAC_PI_2,
                0.0,
            ),
            straight_track(2, ObjectType::Vehicle, 5.0, 0.0, 0.0, 0.0),
        ],
        &[0],
        map,
    );
    let raw = all_polylines(&s, false).unwrap();
    let set = split_polylines(&raw, 1, 1.0, 20);
    assert_eq!(set.num, 1000);
    let sel = select_nearest_polylines(&set, (0.0, 30.0), 768);
    assert_eq!(sel.len(), 768);
    // nearest first: the polyline at y = 29.9..30.5 (index (30 + 700) / 1.5 = 486.67 -> 487 at y = 30.5 is
    // 0.5 away, 486 at y = 29.0 is 1.0 away)
    assert_eq!(sel[0], 487);
    assert_eq!(sel[1], 486);
    // every kept polyline is at least as close as every dropped one
    let d = |i: usize| ((-700.0 + i as f32 * 1.5) - 30.0).abs();
    let worst_kept = sel.iter().map(|&i| d(i)).fold(0.0, f32::max);
    let best_dropped = (0..1000)
        .filter(|i| !sel.contains(i))
        .map(d)
        .fold(f32::MAX, f32::min);
    assert!(worst_kept <= best_dropped, "{worst_kept} {best_dropped}");
    let m = build_mtr_sample(&s, &MtrFeatureConfig::default()).unwrap();
    assert_eq!(m.map_polylines.shape, vec![1, 768, 20, 9]);
    // first kept polyline, in the agent frame: 30.5 m ahead, 0 / -0.2 m lateral (x east is right)
    let p = m.map_polylines.slice(&[0, 0]);
    assert!(
        close(p[0], 30.5) && p[1].abs() < TOL && close(p[9 + 1], -0.2),
        "{:?}",
        &p[..12]
    );
    // centers are ascending in distance to (30, 0)
    let dist: Vec<f32> = (0..768)
        .map(|i| {
            let c = m.map_polylines_center.slice(&[0, i]);
            (c[0] - 30.0).hypot(c[1])
        })
        .collect();
    assert!(dist.windows(2).all(|w| w[0] <= w[1] + 1e-4));
}

#[test]
fn t_junction_sample_shapes() {
    let s = t_junction();
    let m = build_mtr_sample(&s, &MtrFeatureConfig::default()).unwrap();
    assert_eq!(m.num_center(), 3);
    assert_eq!(
        m.center_objects_type,
        vec![
            ObjectType::Vehicle,
            ObjectType::Pedestrian,
            ObjectType::Cyclist
        ]
    );
    assert_eq!(m.map_polylines.shape[0], 3);
    assert!(
        m.obj_trajs.all_finite()
            && m.map_polylines.all_finite()
            && m.obj_trajs_future_state.all_finite()
    );
}
