//! Batching (`reference/mtr.md` 1.6, `collate_batch` / `merge_batch_by_padding_2nd_dim`): samples (one per
//! scene) are concatenated along the center-agent dim and zero-padded along dim 1 (objects, polylines,
//! reachable lanes) to the batch maximum; padding has mask 0. `batch_sample_count` splits results back.
//!
//! [`PrefetchLoader`] runs the featurisation on worker threads ahead of the consumer through bounded
//! channels. Batch `b` is always made by worker `b % workers` from its own inputs (and an RNG seeded from
//! `(seed, b)`), and the consumer reads the workers' channels round-robin, so the sequence of batches is the
//! same for any thread timing and any number of workers.

use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Arc;
use std::thread::JoinHandle;

use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::scenario::{ObjectType, Scenario};

use super::array::Array;
use super::commands::Command;
use super::error::FeatureError;
use super::mtr_sample::MtrSample;
use super::sample::{build_sample, SampleConfig};

/// A collated batch. `B = sum of Nc`; shapes as in [`MtrSample`] with `No`, `Nm`, `Nl` padded.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MtrBatch {
    pub batch_sample_count: Vec<usize>,
    pub scenario_ids: Vec<String>,
    pub obj_trajs: Array,
    pub obj_trajs_mask: Array,
    pub obj_trajs_pos: Array,
    pub obj_trajs_last_pos: Array,
    pub obj_trajs_future_state: Array,
    pub obj_trajs_future_mask: Array,
    pub center_gt_trajs: Array,
    pub center_gt_trajs_mask: Array,
    pub center_gt_final_valid_idx: Vec<usize>,
    pub center_objects_world: Array,
    pub center_objects_type: Vec<ObjectType>,
    pub center_objects_id: Vec<i32>,
    pub track_index_to_predict: Vec<usize>,
    pub map_polylines: Array,
    pub map_polylines_mask: Array,
    pub map_polylines_center: Array,
    /// Per center agent (Unknown where a sample has none).
    pub center_commands: Vec<Command>,
    pub reachable_lanes: Option<Array>,
    pub reachable_lanes_mask: Option<Array>,
    pub reachable_lanes_center: Option<Array>,
}

impl MtrBatch {
    pub fn num_center(&self) -> usize {
        self.track_index_to_predict.len()
    }
}

/// Concatenates along dim 0 and zero-pads dim 1 to the maximum (all arrays have the same rank and the
/// same sizes beyond dim 1). Arrays of rank 1 or 2 without padding are concatenated as they are.
#[track_caller]
pub fn pad_cat(arrays: &[&Array], pad_dim1: bool) -> Array {
    let first = arrays.first().expect("pad_cat of no arrays");
    let rank = first.shape.len();
    let n0: usize = arrays.iter().map(|a| a.shape[0]).sum();
    if !pad_dim1 || rank < 2 {
        let mut shape = first.shape.clone();
        shape[0] = n0;
        let mut data = Vec::with_capacity(shape.iter().product());
        for a in arrays {
            assert_eq!(
                a.shape[1..],
                first.shape[1..],
                "pad_cat: shapes {:?} and {:?}",
                a.shape,
                first.shape
            );
            data.extend_from_slice(&a.data);
        }
        return Array::from_vec(data, &shape);
    }
    let n1 = arrays.iter().map(|a| a.shape[1]).max().unwrap_or(0);
    let inner: usize = first.shape[2..].iter().product();
    let mut shape = first.shape.clone();
    shape[0] = n0;
    shape[1] = n1;
    let mut out = Array::zeros(&shape);
    let mut row = 0;
    for a in arrays {
        assert_eq!(
            a.shape[2..],
            first.shape[2..],
            "pad_cat: shapes {:?} and {:?}",
            a.shape,
            first.shape
        );
        let block = a.shape[1] * inner;
        for i in 0..a.shape[0] {
            let dst = (row + i) * n1 * inner;
            out.data[dst..dst + block].copy_from_slice(&a.data[i * block..(i + 1) * block]);
        }
        row += a.shape[0];
    }
    out
}

/// MTR's collate over scene samples.
pub fn collate(samples: &[MtrSample]) -> MtrBatch {
    assert!(!samples.is_empty(), "collate of no samples");
    let pick = |f: &dyn Fn(&MtrSample) -> &Array, pad: bool| {
        pad_cat(&samples.iter().map(f).collect::<Vec<_>>(), pad)
    };
    let opt = |f: &dyn Fn(&MtrSample) -> Option<&Array>| {
        let v: Option<Vec<&Array>> = samples.iter().map(f).collect();
        v.map(|v| pad_cat(&v, true))
    };
    MtrBatch {
        batch_sample_count: samples.iter().map(|s| s.num_center()).collect(),
        scenario_ids: samples.iter().map(|s| s.scenario_id.clone()).collect(),
        obj_trajs: pick(&|s| &s.obj_trajs, true),
        obj_trajs_mask: pick(&|s| &s.obj_trajs_mask, true),
        obj_trajs_pos: pick(&|s| &s.obj_trajs_pos, true),
        obj_trajs_last_pos: pick(&|s| &s.obj_trajs_last_pos, true),
        obj_trajs_future_state: pick(&|s| &s.obj_trajs_future_state, true),
        obj_trajs_future_mask: pick(&|s| &s.obj_trajs_future_mask, true),
        center_gt_trajs: pick(&|s| &s.center_gt_trajs, false),
        center_gt_trajs_mask: pick(&|s| &s.center_gt_trajs_mask, false),
        center_gt_final_valid_idx: samples
            .iter()
            .flat_map(|s| s.center_gt_final_valid_idx.iter().copied())
            .collect(),
        center_objects_world: pick(&|s| &s.center_objects_world, false),
        center_objects_type: samples
            .iter()
            .flat_map(|s| s.center_objects_type.iter().copied())
            .collect(),
        center_objects_id: samples
            .iter()
            .flat_map(|s| s.center_objects_id.iter().copied())
            .collect(),
        track_index_to_predict: samples
            .iter()
            .flat_map(|s| s.track_index_to_predict.iter().copied())
            .collect(),
        map_polylines: pick(&|s| &s.map_polylines, true),
        map_polylines_mask: pick(&|s| &s.map_polylines_mask, true),
        map_polylines_center: pick(&|s| &s.map_polylines_center, true),
        center_commands: samples
            .iter()
            .flat_map(|s| {
                (0..s.num_center()).map(move |i| {
                    s.center_commands
                        .get(i)
                        .copied()
                        .unwrap_or(Command::Unknown)
                })
            })
            .collect(),
        reachable_lanes: opt(&|s| s.reachable_lanes.as_ref()),
        reachable_lanes_mask: opt(&|s| s.reachable_lanes_mask.as_ref()),
        reachable_lanes_center: opt(&|s| s.reachable_lanes_center.as_ref()),
    }
}

/// An iterator of `num_batches` items made by `make(batch_index)` on `workers` threads, at most `prefetch`
/// items ahead per worker, delivered in batch-index order.
pub struct PrefetchLoader<T: Send + 'static> {
    receivers: Vec<Receiver<T>>,
    handles: Vec<JoinHandle<()>>,
    next: usize,
    total: usize,
}

impl<T: Send + 'static> PrefetchLoader<T> {
    pub fn new<F>(num_batches: usize, workers: usize, prefetch: usize, make: F) -> Self
    where
        F: Fn(usize) -> T + Send + Sync + 'static,
    {
        let workers = workers.max(1).min(num_batches.max(1));
        let make = Arc::new(make);
        let mut receivers = Vec::with_capacity(workers);
        let mut handles = Vec::with_capacity(workers);
        for w in 0..workers {
            let (tx, rx) = sync_channel(prefetch.max(1));
            let make = Arc::clone(&make);
            handles.push(std::thread::spawn(move || {
                for b in (w..num_batches).step_by(workers) {
                    if tx.send(make(b)).is_err() {
                        return; // consumer gone
                    }
                }
            }));
            receivers.push(rx);
        }
        Self {
            receivers,
            handles,
            next: 0,
            total: num_batches,
        }
    }
}

impl<T: Send + 'static> Iterator for PrefetchLoader<T> {
    type Item = T;
    fn next(&mut self) -> Option<T> {
        if self.next >= self.total {
            return None;
        }
        let w = self.next % self.receivers.len();
        self.next += 1;
        // A worker only stops early if `make` panicked; surface that as the end of the stream.
        self.receivers[w].recv().ok()
    }
}

impl<T: Send + 'static> Drop for PrefetchLoader<T> {
    fn drop(&mut self) {
        self.receivers.clear(); // unblocks workers waiting to send
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}

/// Loader settings for in-memory scenarios.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LoaderConfig {
    pub batch_size: usize,
    pub shuffle: bool,
    pub seed: u64,
    pub workers: usize,
    pub prefetch: usize,
    pub drop_last: bool,
}

impl Default for LoaderConfig {
    fn default() -> Self {
        Self {
            batch_size: 10,
            shuffle: true,
            seed: 0,
            workers: 2,
            prefetch: 2,
            drop_last: false,
        }
    }
}

/// Scenario order of one epoch: a seeded shuffle (or identity), split into batches.
pub fn epoch_batches(n: usize, cfg: &LoaderConfig, epoch: u64) -> Vec<Vec<usize>> {
    let mut order: Vec<usize> = (0..n).collect();
    if cfg.shuffle {
        order.shuffle(&mut StdRng::seed_from_u64(
            cfg.seed ^ epoch.wrapping_mul(0x9E37_79B9_7F4A_7C15),
        ));
    }
    let bs = cfg.batch_size.max(1);
    let mut out: Vec<Vec<usize>> = order.chunks(bs).map(|c| c.to_vec()).collect();
    if cfg.drop_last && out.last().is_some_and(|b| b.len() < bs) {
        out.pop();
    }
    out
}

/// The RNG of batch `b` of `epoch` under loader seed `seed` (featurisation's random choices): the one
/// formula [`mtr_loader`] and `train::MtrSource` share, so both make the same batches.
pub fn batch_rng(seed: u64, epoch: u64, b: usize) -> StdRng {
    StdRng::seed_from_u64(
        seed.wrapping_add(epoch << 32)
            .wrapping_add(b as u64)
            .wrapping_mul(0x2545_F491_4F6C_DD1D),
    )
}

/// A prefetching loader of collated batches over in-memory scenarios for one epoch. Scenarios that fail
/// featurisation (or have no center agent) are skipped and counted in the second tuple element; a batch
/// whose scenarios all fail yields an error naming them.
pub fn mtr_loader(
    scenarios: Arc<Vec<Scenario>>,
    sample_cfg: Arc<SampleConfig>,
    cfg: &LoaderConfig,
    epoch: u64,
) -> PrefetchLoader<Result<(MtrBatch, Vec<FeatureError>), FeatureError>> {
    let batches = Arc::new(epoch_batches(scenarios.len(), cfg, epoch));
    let seed = cfg.seed;
    PrefetchLoader::new(batches.len(), cfg.workers, cfg.prefetch, move |b| {
        let mut rng = batch_rng(seed, epoch, b);
        let mut samples = Vec::new();
        let mut skipped = Vec::new();
        for &i in &batches[b] {
            match build_sample(&scenarios[i], &sample_cfg, &mut rng) {
                Ok(s) => samples.push(s),
                Err(e) => skipped.push(e),
            }
        }
        if samples.is_empty() {
            return Err(FeatureError::Other(format!(
                "batch {b}: no scenario could be featurised: {}",
                skipped
                    .iter()
                    .map(|e| e.to_string())
                    .collect::<Vec<_>>()
                    .join("; ")
            )));
        }
        Ok((collate(&samples), skipped))
    })
}

/// Stacks equally shaped arrays along a new leading dim.
#[track_caller]
pub fn stack(arrays: &[&Array]) -> Array {
    let first = arrays.first().expect("stack of no arrays");
    let mut shape = vec![arrays.len()];
    shape.extend_from_slice(&first.shape);
    let mut data = Vec::with_capacity(shape.iter().product());
    for a in arrays {
        assert_eq!(
            a.shape, first.shape,
            "stack: shapes {:?} and {:?}",
            a.shape, first.shape
        );
        data.extend_from_slice(&a.data);
    }
    Array::from_vec(data, &shape)
}

/// A batch of GameFormer/DIPP planning samples (fixed shapes, so a plain stack along dim 0).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PlanningBatch {
    pub scenario_ids: Vec<String>,
    pub timesteps: Vec<usize>,
    pub origins: Vec<[f64; 3]>,
    pub ego: Array,
    pub ego_mask: Array,
    pub neighbors: Array,
    pub neighbors_mask: Array,
    pub map_lanes: Array,
    pub map_lanes_mask: Array,
    pub map_crosswalks: Array,
    pub map_crosswalks_mask: Array,
    pub gt_future_states: Array,
    pub gt_future_mask: Array,
    pub ego_commands: Vec<Command>,
}

pub fn collate_planning(samples: &[super::planning_sample::PlanningSample]) -> PlanningBatch {
    assert!(!samples.is_empty(), "collate_planning of no samples");
    let st = |f: &dyn Fn(&super::planning_sample::PlanningSample) -> &Array| {
        stack(&samples.iter().map(f).collect::<Vec<_>>())
    };
    PlanningBatch {
        scenario_ids: samples.iter().map(|s| s.scenario_id.clone()).collect(),
        timesteps: samples.iter().map(|s| s.timestep).collect(),
        origins: samples.iter().map(|s| s.origin).collect(),
        ego: st(&|s| &s.ego),
        ego_mask: st(&|s| &s.ego_mask),
        neighbors: st(&|s| &s.neighbors),
        neighbors_mask: st(&|s| &s.neighbors_mask),
        map_lanes: st(&|s| &s.map_lanes),
        map_lanes_mask: st(&|s| &s.map_lanes_mask),
        map_crosswalks: st(&|s| &s.map_crosswalks),
        map_crosswalks_mask: st(&|s| &s.map_crosswalks_mask),
        gt_future_states: st(&|s| &s.gt_future_states),
        gt_future_mask: st(&|s| &s.gt_future_mask),
        ego_commands: samples.iter().map(|s| s.ego_command).collect(),
    }
}
