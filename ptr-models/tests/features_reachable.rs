//! Reachable lanes through a T junction (paper "Reachable Lane Features"; rules in reachable_lanes.rs).

use std::collections::BTreeSet;

use ptr_models::features::commands::{Command, CommandConfig};
use ptr_models::features::lane_graph::LaneGraph;
use ptr_models::features::reachable_lanes::{
    reachable_lanes, start_lanes, ReachableLaneConfig, LANE_FEATURE_DIM,
};
use ptr_models::features::toy::{t_ids::*, t_junction};
use ptr_models::scenario::ObjectType;

fn ids(r: &ptr_models::features::reachable_lanes::ReachableLanes) -> BTreeSet<i64> {
    r.lane_ids.iter().copied().collect()
}

#[test]
fn t_junction_routes_commands_and_lane_change() {
    let s = t_junction();
    let g = LaneGraph::new(&s);
    let cfg = ReachableLaneConfig::default();
    let cc = CommandConfig::default();
    // SDC in the left approach lane: the right lane is 3.75 m away, so it is no start lane.
    let st = &s.tracks[0].states[10];
    let starts = start_lanes(
        &g,
        (st.center_x, st.center_y),
        st.heading as f64,
        ObjectType::Vehicle,
        &cfg,
    );
    let start_ids: Vec<i64> = starts.iter().map(|s| g.lanes[s.0].id).collect();
    assert_eq!(start_ids, vec![APPROACH_LEFT]);

    let all = reachable_lanes(&s, &g, 0, None, &cfg, &cc);
    assert_eq!(
        ids(&all),
        BTreeSet::from([
            APPROACH_LEFT,
            APPROACH_RIGHT,
            LEFT_TURN,
            RIGHT_TURN,
            WEST_OUT,
            EAST_OUT
        ])
    );
    // two routes: straight on + left turn, and a lane change then the right turn
    let mut cmds: Vec<(Command, usize)> = all
        .routes
        .iter()
        .map(|r| (r.command, r.lane_changes))
        .collect();
    cmds.sort();
    assert_eq!(cmds, vec![(Command::LeftTurn, 0), (Command::RightTurn, 1)]);

    let left = reachable_lanes(&s, &g, 0, Some(Command::LeftTurn), &cfg, &cc);
    assert_eq!(
        ids(&left),
        BTreeSet::from([APPROACH_LEFT, LEFT_TURN, WEST_OUT])
    );
    let right = reachable_lanes(&s, &g, 0, Some(Command::RightTurn), &cfg, &cc);
    let r = ids(&right);
    assert!(
        r.contains(&APPROACH_RIGHT) && r.contains(&RIGHT_TURN) && r.contains(&EAST_OUT),
        "{r:?}"
    );
    assert!(!r.contains(&LEFT_TURN) && !r.contains(&WEST_OUT));
    // no straight route at a T junction: nothing matches; by default the unfiltered set is kept instead
    let strict = ReachableLaneConfig {
        fallback_unfiltered: false,
        ..cfg.clone()
    };
    assert!(reachable_lanes(&s, &g, 0, Some(Command::Straight), &strict, &cc).is_empty());
    assert_eq!(
        ids(&reachable_lanes(
            &s,
            &g,
            0,
            Some(Command::Straight),
            &cfg,
            &cc
        )),
        ids(&all)
    );
    // Unknown keeps all
    assert_eq!(
        ids(&reachable_lanes(
            &s,
            &g,
            0,
            Some(Command::Unknown),
            &cfg,
            &cc
        )),
        ids(&all)
    );

    // distance bound: 10 m/s, 8 s, 3 m/s^2 -> 80 + 96 = 176 m
    assert_eq!(cfg.reach_distance(10.0), 176.0);
    let p = &all.polylines;
    assert_eq!(p.shape[1..], [20, LANE_FEATURE_DIM]);
    let mut max_s = 0.0f32;
    for i in 0..all.len() {
        for k in 0..20 {
            if all.mask.get(&[i, k]) > 0.0 {
                max_s = max_s.max(p.get(&[i, k, 6]));
            }
        }
    }
    assert!(max_s <= 176.0 + 1e-3 && max_s > 150.0, "{max_s}");
    // the nearest polyline starts at the agent: route distance ~0, ahead of it, heading forward
    let first = p.slice(&[0, 0]);
    assert!(
        first[0] >= 0.0 && first[0] < 0.6 && first[1].abs() < 1e-3,
        "{first:?}"
    );
    assert!((first[2] - 1.0).abs() < 1e-4 && first[6] < 0.6);
    assert_eq!(first[7], 2.0); // surface street
    assert!((first[8] - 25.0 * 0.44704).abs() < 1e-4); // speed limit m/s
                                                       // polylines are sorted by distance of their centre to the agent
    let d: Vec<f32> = (0..all.len())
        .map(|i| all.center.get(&[i, 0]).hypot(all.center.get(&[i, 1])))
        .collect();
    assert!(d.windows(2).all(|w| w[0] <= w[1] + 1e-4));
    // the westbound out lane ends up to the left (y > 0) and ahead in the agent frame
    let wi = all.lane_ids.iter().position(|&id| id == WEST_OUT).unwrap();
    assert!(all.center.get(&[wi, 1]) > 5.0 && all.center.get(&[wi, 0]) > 20.0);
}

#[test]
fn neighbour_choice_and_agent_types() {
    let s = t_junction();
    let g = LaneGraph::new(&s);
    let cfg = ReachableLaneConfig::default();
    let cc = CommandConfig::default();
    // cyclist at x = 6.8 is 1.3 m from the right lane: it starts there and can change left
    let cyc = reachable_lanes(&s, &g, 4, None, &cfg, &cc);
    let mut cmds: Vec<(Command, usize)> = cyc
        .routes
        .iter()
        .map(|r| (r.command, r.lane_changes))
        .collect();
    cmds.sort();
    // at 4 m/s it covers 32 m in 8 s and stays 28 m short of the junction: both routes count as straight
    assert_eq!(cmds, vec![(Command::Straight, 0), (Command::Straight, 1)]);
    let ids_c = ids(&cyc);
    assert!(ids_c.contains(&RIGHT_TURN) && ids_c.contains(&LEFT_TURN));
    // pedestrians get none by default, but can be enabled
    assert!(reachable_lanes(&s, &g, 3, None, &cfg, &cc).is_empty());
    // the oncoming westbound car has one straight route on its through lane only
    let onc = reachable_lanes(&s, &g, 2, None, &cfg, &cc);
    assert_eq!(ids(&onc), BTreeSet::from([WEST_IN]));
    assert_eq!(onc.routes.len(), 1);
    assert_eq!(onc.routes[0].command, Command::Straight);
    // an agent facing against the lane direction finds no start lane (45 degree test)
    let mut s2 = s.clone();
    for st in &mut s2.tracks[0].states {
        st.heading = -st.heading;
    }
    let g2 = LaneGraph::new(&s2);
    assert!(reachable_lanes(&s2, &g2, 0, None, &cfg, &cc).is_empty());
    // no lane change allowed: only the left route
    let cfg0 = ReachableLaneConfig {
        max_lane_changes: 0,
        ..cfg.clone()
    };
    assert_eq!(
        ids(&reachable_lanes(&s, &g, 0, None, &cfg0, &cc)),
        BTreeSet::from([APPROACH_LEFT, LEFT_TURN, WEST_OUT])
    );
    // N_l cap keeps the nearest
    let cfg5 = ReachableLaneConfig {
        num_lanes: 5,
        ..cfg
    };
    let few = reachable_lanes(&s, &g, 0, None, &cfg5, &cc);
    assert_eq!(few.len(), 5);
    assert_eq!(few.lane_ids[0], APPROACH_LEFT);
}
