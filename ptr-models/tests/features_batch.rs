//! Collation (MTR's dim-1 padding) and the deterministic prefetching loader.

use std::sync::Arc;

use ptr_models::features::batch::{collate, mtr_loader, pad_cat, LoaderConfig, PrefetchLoader};
use ptr_models::features::mtr_sample::{build_mtr_sample, MtrFeatureConfig};
use ptr_models::features::sample::SampleConfig;
use ptr_models::features::toy::t_junction;
use ptr_models::features::Array;
use ptr_models::scenario::Scenario;

fn variants(n: usize) -> Vec<Scenario> {
    (0..n)
        .map(|i| {
            let mut s = t_junction();
            s.scenario_id = format!("v{i}");
            // drop some tracks and map features so No and Nm differ between scenes
            let keep = 2 + i % 4;
            s.tracks.truncate(keep.min(s.tracks.len()));
            s.tracks_to_predict
                .retain(|r| (r.track_index as usize) < keep);
            if s.tracks_to_predict.is_empty() {
                s.tracks_to_predict.push(Default::default());
            }
            s.map_features.truncate(6 + i % 8);
            for st in &mut s.tracks[0].states {
                st.center_y += i as f64; // different positions
            }
            s
        })
        .collect()
}

#[test]
fn pad_cat_pads_dim1_with_zeros() {
    let a = Array::from_vec((0..6).map(|v| v as f32 + 1.0).collect(), &[1, 3, 2]);
    let b = Array::from_vec(vec![9.0; 8], &[2, 2, 2]);
    let c = pad_cat(&[&a, &b], true);
    assert_eq!(c.shape, vec![3, 3, 2]);
    assert_eq!(c.slice(&[0]), &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    assert_eq!(c.slice(&[1]), &[9.0, 9.0, 9.0, 9.0, 0.0, 0.0]);
    assert_eq!(c.slice(&[2, 2]), &[0.0, 0.0]);
}

#[test]
fn collate_concatenates_center_agents_and_pads_objects_and_polylines() {
    let cfg = MtrFeatureConfig::default();
    let v = variants(3);
    let samples: Vec<_> = v
        .iter()
        .map(|s| build_mtr_sample(s, &cfg).unwrap())
        .collect();
    let b = collate(&samples);
    let nc: usize = samples.iter().map(|s| s.num_center()).sum();
    let no = samples.iter().map(|s| s.num_objects()).max().unwrap();
    let nm = samples.iter().map(|s| s.num_polylines()).max().unwrap();
    assert_eq!(
        b.batch_sample_count,
        samples.iter().map(|s| s.num_center()).collect::<Vec<_>>()
    );
    assert_eq!(b.obj_trajs.shape, vec![nc, no, 11, 29]);
    assert_eq!(b.map_polylines.shape, vec![nc, nm, 20, 9]);
    assert_eq!(b.center_gt_trajs.shape, vec![nc, 80, 4]);
    // the first sample's objects are copied, its padded objects masked and zero
    let s0 = &samples[0];
    assert_eq!(b.obj_trajs.slice(&[0, 0]), s0.obj_trajs.slice(&[0, 0]));
    for o in s0.num_objects()..no {
        assert!(b.obj_trajs_mask.slice(&[0, o]).iter().all(|&m| m == 0.0));
        assert!(b.obj_trajs.slice(&[0, o]).iter().all(|&m| m == 0.0));
    }
    for m in s0.num_polylines()..nm {
        assert!(b
            .map_polylines_mask
            .slice(&[0, m])
            .iter()
            .all(|&v| v == 0.0));
    }
    // track_index_to_predict stays local to each scene's object list
    assert_eq!(
        b.track_index_to_predict[..s0.num_center()],
        s0.track_index_to_predict[..]
    );
}

fn run_loader(workers: usize, sleepy: bool) -> Vec<String> {
    let scen = Arc::new(variants(13));
    let mut sc = SampleConfig::ptr();
    sc.command_visible_prob = 0.5;
    sc.sdc_keeps_command = false;
    let cfg = LoaderConfig {
        batch_size: 3,
        workers,
        prefetch: 1,
        seed: 42,
        ..Default::default()
    };
    let out: Vec<String> = mtr_loader(scen, Arc::new(sc), &cfg, 1)
        .map(|r| {
            if sleepy {
                std::thread::sleep(std::time::Duration::from_millis(3));
            }
            let (b, skipped) = r.unwrap();
            assert!(skipped.is_empty());
            let sum: f64 = b.obj_trajs.data.iter().map(|&v| v as f64).sum::<f64>()
                + b.reachable_lanes
                    .as_ref()
                    .unwrap()
                    .data
                    .iter()
                    .map(|&v| v as f64)
                    .sum::<f64>();
            format!("{:?} {:?} {:.6}", b.scenario_ids, b.center_commands, sum)
        })
        .collect();
    out
}

#[test]
fn loader_is_deterministic_for_any_worker_count_and_timing() {
    let a = run_loader(1, false);
    assert_eq!(a.len(), 5); // 13 scenes in batches of 3
    assert_eq!(run_loader(3, true), a);
    assert_eq!(run_loader(4, false), a);
    // the shuffle actually shuffles and depends on the epoch
    let ids: Vec<&str> = a.iter().map(|s| s.split(']').next().unwrap()).collect();
    assert_ne!(ids[0], "[\"v0\", \"v1\", \"v2\"");
}

#[test]
fn prefetch_loader_orders_and_stops_early() {
    let l = PrefetchLoader::new(20, 3, 2, |b| {
        std::thread::sleep(std::time::Duration::from_millis((7 * b % 5) as u64));
        b * b
    });
    let v: Vec<usize> = l.collect();
    assert_eq!(v, (0..20).map(|b| b * b).collect::<Vec<_>>());
    // dropping mid-way joins the workers without hanging
    let mut l = PrefetchLoader::new(1000, 2, 1, |b| b);
    assert_eq!(l.next(), Some(0));
    drop(l);
}

#[test]
fn planning_samples_stack() {
    use ptr_models::features::batch::collate_planning;
    use ptr_models::features::planning_sample::{build_planning_sample, PlanningConfig};
    let v = variants(3);
    let cfg = PlanningConfig::default();
    let ps: Vec<_> = [10usize, 15, 20]
        .iter()
        .zip(&v)
        .map(|(&t, s)| build_planning_sample(s, t, &cfg).unwrap())
        .collect();
    let b = collate_planning(&ps);
    assert_eq!(b.ego.shape, vec![3, 11, 9]);
    assert_eq!(b.map_lanes.shape, vec![3, 11, 6, 100, 16]);
    assert_eq!(b.timesteps, vec![10, 15, 20]);
    assert_eq!(b.neighbors.slice(&[2]), ps[2].neighbors.data.as_slice());
}
