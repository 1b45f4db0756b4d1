//! Features on the synthetic world and the real scenario: sane shapes, finite values, plausible commands
//! and reachable lanes for the full PTR sample.

use std::collections::BTreeMap;

use ptr_models::features::commands::Command;
use ptr_models::features::planning_sample::{build_planning_sample, PlanningConfig};
use ptr_models::features::sample::{build_sample, SampleConfig};
use ptr_models::scenario::fixtures::require_fixture;
use ptr_models::scenario::synth::{generate_dataset, SynthConfig};
use ptr_models::scenario::{read_scenarios, ObjectType};
use rand::rngs::StdRng;
use rand::SeedableRng;

#[test]
fn ptr_samples_on_synthetic_scenarios() {
    let scen = generate_dataset(&SynthConfig::default(), 12, 77);
    let cfg = SampleConfig::ptr();
    let mut rng = StdRng::seed_from_u64(0);
    let mut cmds: BTreeMap<Command, usize> = BTreeMap::new();
    let (mut vehicles, mut with_lanes) = (0, 0);
    for s in &scen {
        let m = build_sample(s, &cfg, &mut rng).unwrap();
        let (nc, no) = (m.num_center(), m.num_objects());
        assert!(nc >= 1 && no >= nc);
        assert_eq!(m.obj_trajs.shape, vec![nc, no, 11, 29]);
        assert_eq!(m.map_polylines.shape[0], nc);
        assert!(m.map_polylines.shape[1] <= 768);
        assert!(
            m.obj_trajs.all_finite()
                && m.map_polylines.all_finite()
                && m.obj_trajs_future_state.all_finite()
        );
        let rl = m.reachable_lanes.as_ref().unwrap();
        assert!(rl.all_finite() && rl.shape[0] == nc && rl.shape[1] <= 192);
        for ci in 0..nc {
            *cmds.entry(m.center_commands[ci]).or_default() += 1;
            let ty = m.center_objects_type[ci];
            if ty == ObjectType::Pedestrian || ty == ObjectType::Cyclist {
                assert_eq!(m.center_commands[ci], Command::Vru);
            }
            if ty == ObjectType::Vehicle {
                vehicles += 1;
                if m.reachable_lanes_mask
                    .as_ref()
                    .unwrap()
                    .slice(&[ci])
                    .iter()
                    .any(|&v| v > 0.0)
                {
                    with_lanes += 1;
                }
            }
            // the center agent sits at the origin of its own frame, heading forward
            let row = m.obj_trajs.slice(&[ci, m.track_index_to_predict[ci], 10]);
            assert!(row[0].abs() < 1e-3 && row[1].abs() < 1e-3 && (row[24] - 1.0).abs() < 1e-5);
        }
        let p = build_planning_sample(s, 10, &PlanningConfig::default()).unwrap();
        assert!(
            p.map_lanes.all_finite() && p.neighbors.all_finite() && p.gt_future_states.all_finite()
        );
        assert!(
            p.map_lanes_mask.slice(&[0]).iter().any(|&v| v > 0.0),
            "the SDC has lanes"
        );
    }
    // vehicles drive on lanes in the synthetic world: nearly all find reachable lanes
    assert!(
        vehicles > 0 && with_lanes * 10 >= vehicles * 8,
        "{with_lanes} of {vehicles}: {cmds:?}"
    );
    assert!(cmds.len() >= 2, "{cmds:?}");
}

#[test]
fn ptr_sample_on_the_real_scenario() {
    let Some(womd) = require_fixture("womd/motion_data_one_scenario.tfrecord") else {
        return;
    };
    let s = read_scenarios(&womd).unwrap().remove(0);
    let m = build_sample(&s, &SampleConfig::ptr(), &mut StdRng::seed_from_u64(0)).unwrap();
    assert_eq!(m.center_commands.len(), 3);
    assert_eq!(m.center_commands[0], Command::Vru); // the pedestrian
    let rl = m.reachable_lanes.as_ref().unwrap();
    let mask = m.reachable_lanes_mask.as_ref().unwrap();
    assert!(rl.all_finite());
    // both vehicles have reachable lanes; every valid lane point is near the agent's reach
    for ci in 1..3 {
        let n = mask.slice(&[ci]).iter().filter(|&&v| v > 0.0).count();
        assert!(n > 20, "center {ci}: {n} lane points");
        for i in 0..rl.shape[1] {
            for k in 0..20 {
                if mask.get(&[ci, i, k]) > 0.0 {
                    let (x, y, route_s) = (
                        rl.get(&[ci, i, k, 0]),
                        rl.get(&[ci, i, k, 1]),
                        rl.get(&[ci, i, k, 6]),
                    );
                    assert!(
                        x.hypot(y) <= route_s + 8.0,
                        "straight-line distance exceeds the route distance"
                    );
                    assert!(route_s <= 320.0 + 1e-3);
                }
            }
        }
    }
    let p = build_planning_sample(&s, 10, &PlanningConfig::default()).unwrap();
    assert_eq!(p.track_indices[0], Some(s.sdc_track_index as usize));
    assert!(p.track_indices.iter().all(|t| t.is_some()));
    assert!(p.map_lanes_mask.slice(&[0]).iter().any(|&v| v > 0.0));
}
