//! The GameFormer/DIPP planning sample on the T junction (reference/gameformer_dipp.md 1.1-1.5).

use ptr_models::features::commands::Command;
use ptr_models::features::planning_sample::{build_planning_sample, PlanningConfig};
use ptr_models::features::toy::t_junction;

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() < 1e-3
}

#[test]
fn ego_neighbours_frame_futures_lanes_crosswalks() {
    let mut s = t_junction();
    // the vehicle behind-right has no states 0..=4: imputed backwards from step 5
    for t in 0..5 {
        s.tracks[1].states[t].valid = false;
    }
    let p = build_planning_sample(&s, 10, &PlanningConfig::default()).unwrap();
    // neighbours by distance to the SDC at t: 1 (15.5 m), 3 (23.5 m), 4 (30.4 m), 2 (49.7 m), then padding
    assert_eq!(
        p.track_indices[..5],
        [Some(0), Some(1), Some(3), Some(4), Some(2)]
    );
    assert!(p.track_indices[5..].iter().all(|t| t.is_none()));
    assert_eq!(p.ego.shape, vec![11, 9]);
    assert_eq!(p.neighbors.shape, vec![10, 11, 9]);
    let e = p.ego.slice(&[10]);
    assert!(
        close(e[0], 0.0)
            && close(e[1], 0.0)
            && close(e[2], 0.0)
            && close(e[3], 10.0)
            && close(e[4], 0.0)
    );
    assert!(close(e[5], 4.6) && e[8] == 0.0);
    // 1 s ago the ego was 10 m behind
    assert!(close(p.ego.get(&[0, 0]), -10.0));
    // neighbour 1 at (5.5, -45) seen from (1.75, -30) heading north: 15 m behind, 3.75 m to the right
    let n = p.neighbors.slice(&[0, 10]);
    assert!(
        close(n[0], -15.0)
            && close(n[1], -3.75)
            && close(n[2], 0.0)
            && close(n[3], 8.0)
            && n[8] == 1.0,
        "{n:?}"
    );
    // imputed steps: positions back-extrapolated with the velocity, sizes zero, mask set
    let n4 = p.neighbors.slice(&[0, 4]);
    let n5 = p.neighbors.slice(&[0, 5]);
    assert!(close(n4[0], n5[0] - 0.8) && n4[5] == 0.0 && n5[5] > 0.0);
    assert_eq!(p.neighbors_mask.slice(&[0]).iter().sum::<f32>(), 11.0);
    // the pedestrian row has type 2; padding rows are zero with mask 0
    assert_eq!(p.neighbors.get(&[1, 10, 8]), 2.0);
    assert!(
        p.neighbors.slice(&[5]).iter().all(|&v| v == 0.0)
            && p.neighbors_mask.slice(&[5]).iter().all(|&v| v == 0.0)
    );
    // future: 5 s at 10 m/s straight ahead
    assert_eq!(p.gt_future_states.shape, vec![11, 50, 5]);
    let g = p.gt_future_states.slice(&[0, 49]);
    assert!(close(g[0], 50.0) && close(g[1], 0.0) && close(g[3], 10.0));
    assert_eq!(p.ego_command, Command::Straight);
    // ego lanes: its own lane (then the left turn) and the right neighbour (then the right turn)
    assert_eq!(p.map_lanes.shape, vec![11, 6, 100, 16]);
    let m = |l: usize| p.map_lanes_mask.slice(&[0, l]).iter().sum::<f32>();
    assert_eq!(m(0), 100.0);
    assert_eq!(m(1), 100.0);
    assert_eq!(m(2), 0.0);
    let l0 = p.map_lanes.slice(&[0, 0, 0]);
    // first point within 3.5 m (3.5 m behind), heading 0 in the ego frame, speed limit 25 mph in m/s, type 2
    assert!(
        close(l0[0], -3.5) && close(l0[1], 0.0) && close(l0[2], 0.0),
        "{l0:?}"
    );
    assert!(close(l0[9], 25.0 / 2.237) && l0[10] == 2.0);
    // lane 0 ends up going left (y > 0), lane 1 right (y < 0), points taken with stride 2 (1 m apart)
    let last = |l: usize| p.map_lanes.slice(&[0, l, 99]).to_vec();
    assert!(
        last(0)[1] > 5.0 && last(1)[1] < -5.0,
        "{:?} {:?}",
        last(0),
        last(1)
    );
    let (a, b) = (p.map_lanes.slice(&[0, 0, 1]), p.map_lanes.slice(&[0, 0, 2]));
    assert!(close(b[0] - a[0], 1.0));
    // the crosswalk 21-24 m ahead is in the ego's crosswalk region
    assert_eq!(p.map_crosswalks.shape, vec![11, 4, 100, 3]);
    assert_eq!(
        p.map_crosswalks_mask.slice(&[0, 0]).iter().sum::<f32>(),
        100.0
    );
    assert_eq!(
        p.map_crosswalks_mask.slice(&[0, 1]).iter().sum::<f32>(),
        0.0
    );
    let cw = p.map_crosswalks.slice(&[0, 0, 0]);
    assert!(cw[0] > 20.0 && cw[0] < 25.0);
    // the cyclist 51-54 m before it does not see it (the region is 50 m long); the oncoming car does
    assert_eq!(
        p.map_crosswalks_mask.slice(&[3, 0]).iter().sum::<f32>(),
        0.0
    );
    assert_eq!(
        p.map_crosswalks_mask.slice(&[4, 0]).iter().sum::<f32>(),
        100.0
    );
    assert!(p.map_lanes.all_finite() && p.neighbors.all_finite());
}

#[test]
fn bad_time_step_is_an_error() {
    let s = t_junction();
    assert!(build_planning_sample(&s, 5, &PlanningConfig::default()).is_err());
    assert!(build_planning_sample(&s, 91, &PlanningConfig::default()).is_err());
}
