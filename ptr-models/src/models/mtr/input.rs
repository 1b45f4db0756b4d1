//! Tensors of one collated batch ([`MtrBatch`], `reference/mtr.md` 1.6) on a backend: the model
//! inputs ([`MtrInput`]) and the training targets ([`MtrTargets`]). Host copies of the few values
//! the host kernels need (polyline centers and validity for the dynamic map collection, GT goals
//! for the positive-mode assignment) are kept beside the tensors.

use ptr_core::prelude::*;

use crate::features::batch::MtrBatch;
use crate::features::{Array, Command};
use crate::scenario::ObjectType;

/// Model inputs of `b` center agents with `no` objects and `nm` polylines each.
#[derive(Clone, Debug)]
pub struct MtrInput<B: Backend> {
    /// `[b, no, t, c]` agent history features (no mask channel).
    pub obj_trajs: Tensor<B, 4>,
    /// `[b, no, t]`
    pub obj_mask: BoolTensor<B, 3>,
    /// `[b, no, 3]`
    pub obj_last_pos: Tensor<B, 3>,
    /// `[b, nm, p, 9]`
    pub map_polylines: Tensor<B, 4>,
    /// `[b, nm, p]`
    pub map_mask: BoolTensor<B, 3>,
    /// `[b, nm, 3]`
    pub map_center: Tensor<B, 3>,
    /// Index of each center agent along `no`.
    pub track_index_to_predict: Vec<usize>,
    pub center_types: Vec<ObjectType>,
    /// PTR: each center agent's (visible) command; all `Unknown` when the batch has none.
    pub center_commands: Vec<Command>,
    /// PTR: reachable lanes `[b, nl, p, c]`, mask `[b, nl, p]`, centers `[b, nl, 3]`.
    pub reachable: Option<(Tensor<B, 4>, BoolTensor<B, 3>, Tensor<B, 3>)>,
    /// Host: polyline center xy `[b, nm, 2]` and polyline validity `[b, nm]`.
    pub map_center_xy_host: Vec<f32>,
    pub map_valid_host: Vec<bool>,
}

/// Training targets.
#[derive(Clone, Debug)]
pub struct MtrTargets<B: Backend> {
    /// `[b, f, 4]` `[x, y, vx, vy]` of the center agents (agent frame).
    pub center_gt: Tensor<B, 3>,
    /// `[b, f]`
    pub center_gt_mask: BoolTensor<B, 2>,
    /// GT goal (last valid future xy) per center agent; `None` without a valid future step.
    pub goals: Vec<Option<[f32; 2]>>,
    /// `[b, no, f, 4]` all objects' futures, `[b, no, f]` mask.
    pub obj_future: Tensor<B, 4>,
    pub obj_future_mask: BoolTensor<B, 3>,
}

fn dims<const D: usize>(a: &Array, what: &str) -> [usize; D] {
    assert_eq!(
        a.shape.len(),
        D,
        "MtrInput: {what} has shape {:?}, expected rank {D}",
        a.shape
    );
    let mut d = [0; D];
    d.copy_from_slice(&a.shape);
    d
}

fn float<B: Backend, const D: usize>(a: &Array, what: &str, device: &B::Device) -> Tensor<B, D> {
    Tensor::from_vec(a.data.clone(), dims::<D>(a, what), device)
}

fn mask<B: Backend, const D: usize>(a: &Array, what: &str, device: &B::Device) -> BoolTensor<B, D> {
    BoolTensor::from_vec(
        a.data.iter().map(|&v| v != 0.0).collect(),
        dims::<D>(a, what),
        device,
    )
}

impl<B: Backend> MtrInput<B> {
    pub fn from_batch(batch: &MtrBatch, device: &B::Device) -> Self {
        let [b, nm, p] = dims::<3>(&batch.map_polylines_mask, "map_polylines_mask");
        let mut xy = Vec::with_capacity(b * nm * 2);
        for c in batch.map_polylines_center.data.chunks_exact(3) {
            xy.extend_from_slice(&c[..2]);
        }
        let valid: Vec<bool> = batch
            .map_polylines_mask
            .data
            .chunks_exact(p.max(1))
            .map(|m| m.iter().any(|&v| v != 0.0))
            .collect();
        let reachable = match (
            &batch.reachable_lanes,
            &batch.reachable_lanes_mask,
            &batch.reachable_lanes_center,
        ) {
            (Some(l), Some(m), Some(c)) => Some((
                float(l, "reachable_lanes", device),
                mask(m, "reachable_lanes_mask", device),
                float(c, "reachable_lanes_center", device),
            )),
            _ => None,
        };
        MtrInput {
            obj_trajs: float(&batch.obj_trajs, "obj_trajs", device),
            obj_mask: mask(&batch.obj_trajs_mask, "obj_trajs_mask", device),
            obj_last_pos: float(&batch.obj_trajs_last_pos, "obj_trajs_last_pos", device),
            map_polylines: float(&batch.map_polylines, "map_polylines", device),
            map_mask: mask(&batch.map_polylines_mask, "map_polylines_mask", device),
            map_center: float(&batch.map_polylines_center, "map_polylines_center", device),
            track_index_to_predict: batch.track_index_to_predict.clone(),
            center_types: batch.center_objects_type.clone(),
            center_commands: if batch.center_commands.len() == b {
                batch.center_commands.clone()
            } else {
                vec![Command::Unknown; b]
            },
            reachable,
            map_center_xy_host: xy,
            map_valid_host: valid,
        }
    }

    pub fn num_center(&self) -> usize {
        self.track_index_to_predict.len()
    }
    pub fn num_polylines(&self) -> usize {
        self.map_mask.dims()[1]
    }
}

impl<B: Backend> MtrTargets<B> {
    pub fn from_batch(batch: &MtrBatch, device: &B::Device) -> Self {
        let [b, f] = dims::<2>(&batch.center_gt_trajs_mask, "center_gt_trajs_mask");
        let goals = (0..b)
            .map(|i| {
                let m = &batch.center_gt_trajs_mask.data[i * f..(i + 1) * f];
                if m.iter().all(|&v| v == 0.0) {
                    return None;
                }
                let k = batch.center_gt_final_valid_idx[i];
                let g = batch.center_gt_trajs.slice(&[i, k]);
                Some([g[0], g[1]])
            })
            .collect();
        MtrTargets {
            center_gt: float(&batch.center_gt_trajs, "center_gt_trajs", device),
            center_gt_mask: mask(&batch.center_gt_trajs_mask, "center_gt_trajs_mask", device),
            goals,
            obj_future: float(
                &batch.obj_trajs_future_state,
                "obj_trajs_future_state",
                device,
            ),
            obj_future_mask: mask(
                &batch.obj_trajs_future_mask,
                "obj_trajs_future_mask",
                device,
            ),
        }
    }
}
