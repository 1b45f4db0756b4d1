//! MTR's agent-centric scene sample (`reference/mtr.md` 1.2-1.5; `WaymoDataset.create_scene_level_data`).
//!
//! One [`MtrSample`] holds every center agent of one scenario (`tracks_to_predict` of the configured types,
//! in file order), each with all kept objects and the nearest map polylines in its own frame:
//! - objects: every track valid at any history step (no cap), in track order;
//! - per-step agent features, 29 dims: xyz, lwh, 5 flags [vehicle, pedestrian, cyclist, center, sdc],
//!   11-way one-hot of the step, timestamp, sin/cos of the relative heading, vx, vy, ax, ay; all zero at
//!   invalid steps. Acceleration is `(v_t - v_{t-1}) / 0.1` over the stored velocities *before* masking
//!   (so the stored values of invalid steps leak into the next valid step, as in MTR); step 0 copies step 1;
//! - map: 20-point polylines (see `polylines.rs`), the `num_of_src_polylines` nearest (by their world-frame
//!   center) to the point `center_offset_of_map` ahead of the agent, ascending by distance, or all of them in
//!   map order when there are fewer; 9 point features `[x, y, z, dir_x, dir_y, dir_z, type_id, pre_x, pre_y]`;
//! - labels: 80 future steps `[x, y, vx, vy]` for all kept objects, the center agent's row and its last
//!   valid index.
//!
//! **Deliberate fix:** MTR tests `obj_types == 'TYPE_PEDESTRAIN'` (a typo), so its pedestrian flag (dim 7)
//! is always 0. We set it for pedestrians. `MtrFeatureConfig::compat_official_typo = true` reproduces the
//! official behaviour (needed to run released MTR checkpoints and to compare against the official tensors).
//!
//! All arithmetic is `f32` in MTR's order so that, with `compat_official_typo`, the output matches the
//! official tensors to rounding (tested against `shared/data/mtr`).

use serde::{Deserialize, Serialize};

use crate::scenario::{ObjectType, Scenario};

use super::array::Array;
use super::error::FeatureError;
use super::frame::AgentFrame;
use super::polylines::{all_polylines, split_polylines, PolylineSet, RAW_POINT_DIM};

/// Per-step agent feature size (`NUM_INPUT_ATTR_AGENT`) for MTR's 11 history steps.
pub const AGENT_FEATURE_DIM: usize = 29;

/// Agent feature size for `h` history steps: 6 + 5 flags + h one-hot + timestamp + 2 + 2 + 2.
pub fn agent_feature_dim(h: usize) -> usize {
    18 + h
}
/// Per-point map feature size (`NUM_INPUT_ATTR_MAP`).
pub const MAP_FEATURE_DIM: usize = 9;
/// Raw world-frame state size `[x, y, z, l, w, h, heading, vx, vy, valid]`.
pub const STATE_DIM: usize = 10;

/// The dataset settings of MTR's `DATA_CONFIG` that shape features, plus our switches.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MtrFeatureConfig {
    /// Center-agent types (`OBJECT_TYPE`).
    pub object_types: Vec<ObjectType>,
    /// History steps ending at the current step (11 in WOMD; the time one-hot has this many dims).
    pub num_history: usize,
    /// Future label steps after the current step (80 in WOMD).
    pub num_future: usize,
    pub num_points_each_polyline: usize,
    pub vector_break_dist_thresh: f32,
    pub point_sampled_interval: usize,
    pub num_of_src_polylines: usize,
    /// Map selection point in the agent frame (x forward).
    pub center_offset_of_map: [f32; 2],
    /// Reproduce MTR's 'TYPE_PEDESTRAIN' typo (pedestrian flag always 0).
    pub compat_official_typo: bool,
    /// Driveways (WOMD >= 1.2) as polylines with type id 20; MTR's preprocessing has no driveways.
    pub include_driveways: bool,
}

impl Default for MtrFeatureConfig {
    fn default() -> Self {
        Self {
            object_types: vec![
                ObjectType::Vehicle,
                ObjectType::Pedestrian,
                ObjectType::Cyclist,
            ],
            num_history: 11,
            num_future: 80,
            num_points_each_polyline: 20,
            vector_break_dist_thresh: 1.0,
            point_sampled_interval: 1,
            num_of_src_polylines: 768,
            center_offset_of_map: [30.0, 0.0],
            compat_official_typo: false,
            include_driveways: false,
        }
    }
}

/// One scenario's MTR inputs and labels. `Nc` center agents, `No` kept objects, `Nm` polylines.
/// Masks are `1.0` / `0.0`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MtrSample {
    pub scenario_id: String,
    /// `[Nc, No, H, 29]`
    pub obj_trajs: Array,
    /// `[Nc, No, H]`
    pub obj_trajs_mask: Array,
    /// `[Nc, No, H, 3]`
    pub obj_trajs_pos: Array,
    /// `[Nc, No, 3]`: xyz at the last valid history step (the agent token position).
    pub obj_trajs_last_pos: Array,
    /// `[Nc, No, F, 4]` `[x, y, vx, vy]`
    pub obj_trajs_future_state: Array,
    /// `[Nc, No, F]`
    pub obj_trajs_future_mask: Array,
    /// `[Nc, F, 4]`
    pub center_gt_trajs: Array,
    /// `[Nc, F]`
    pub center_gt_trajs_mask: Array,
    /// Last valid future index per center agent (0 when none is valid, like MTR).
    pub center_gt_final_valid_idx: Vec<usize>,
    /// `[Nc, T, 10]` the center agents' raw world-frame tracks.
    pub center_gt_trajs_src: Array,
    /// `[Nc, 10]` raw world state of each center agent at the current step.
    pub center_objects_world: Array,
    pub center_objects_id: Vec<i32>,
    pub center_objects_type: Vec<ObjectType>,
    /// Index of each center agent along the object dim `No`.
    pub track_index_to_predict: Vec<usize>,
    /// Index of each center agent in `scenario.tracks`.
    pub center_track_indices: Vec<usize>,
    /// The SDC along `No`, when it is kept.
    pub sdc_track_index: Option<usize>,
    /// `[No]` type and id of every kept object; `obj_track_indices` maps back to `scenario.tracks`.
    pub obj_types: Vec<ObjectType>,
    pub obj_ids: Vec<i32>,
    pub obj_track_indices: Vec<usize>,
    /// `[Nc, Nm, P, 9]`
    pub map_polylines: Array,
    /// `[Nc, Nm, P]`
    pub map_polylines_mask: Array,
    /// `[Nc, Nm, 3]` masked mean xyz of each polyline.
    pub map_polylines_center: Array,
    /// PTR: each center agent's high-level command (empty when not computed; see `sample.rs`).
    #[serde(default)]
    pub center_commands: Vec<super::commands::Command>,
    /// PTR: reachable lanes `[Nc, Nl, P, 9]`, mask `[Nc, Nl, P]`, centers `[Nc, Nl, 3]` (None when off).
    #[serde(default)]
    pub reachable_lanes: Option<Array>,
    #[serde(default)]
    pub reachable_lanes_mask: Option<Array>,
    #[serde(default)]
    pub reachable_lanes_center: Option<Array>,
}

impl MtrSample {
    pub fn num_center(&self) -> usize {
        self.track_index_to_predict.len()
    }
    pub fn num_objects(&self) -> usize {
        self.obj_ids.len()
    }
    pub fn num_polylines(&self) -> usize {
        self.map_polylines.shape.get(1).copied().unwrap_or(0)
    }
}

/// Center agents MTR would use: `tracks_to_predict` entries of the configured types, in file order.
pub fn default_center_tracks(
    scenario: &Scenario,
    cfg: &MtrFeatureConfig,
) -> Result<Vec<usize>, FeatureError> {
    let mut out = Vec::new();
    for rp in &scenario.tracks_to_predict {
        let i = rp.track_index;
        if i < 0 || i as usize >= scenario.tracks.len() {
            return Err(FeatureError::TrackIndex {
                scenario: scenario.scenario_id.clone(),
                field: "tracks_to_predict.track_index",
                index: i as i64,
                num_tracks: scenario.tracks.len(),
            });
        }
        if cfg
            .object_types
            .contains(&scenario.tracks[i as usize].object_type)
        {
            out.push(i as usize);
        }
    }
    Ok(out)
}

/// MTR's sample for the default center agents ([`default_center_tracks`]).
pub fn build_mtr_sample(
    scenario: &Scenario,
    cfg: &MtrFeatureConfig,
) -> Result<MtrSample, FeatureError> {
    let centers = default_center_tracks(scenario, cfg)?;
    if centers.is_empty() {
        return Err(FeatureError::NoCenterAgent {
            scenario: scenario.scenario_id.clone(),
        });
    }
    build_mtr_sample_for(scenario, &centers, cfg)
}

/// Checked time layout of a scenario.
pub(crate) struct TimeLayout {
    pub current: usize,
    pub hist_start: usize,
    pub num_states: usize,
}

pub(crate) fn time_layout(
    scenario: &Scenario,
    num_history: usize,
    num_future: usize,
) -> Result<TimeLayout, FeatureError> {
    let sid = || scenario.scenario_id.clone();
    let num_states = scenario.tracks.first().map(|t| t.states.len()).unwrap_or(0);
    for (ti, t) in scenario.tracks.iter().enumerate() {
        if t.states.len() != num_states {
            return Err(FeatureError::TrackLength {
                scenario: sid(),
                track: ti,
                len: t.states.len(),
                expected: num_states,
            });
        }
    }
    let cur = scenario.current_time_index as i64;
    if cur < 0 || (cur as usize) + 1 < num_history || cur as usize >= num_states.max(1) {
        return Err(FeatureError::TimeRange {
            scenario: sid(),
            current: cur,
            needed: num_history,
            future: num_future,
            len: num_states,
        });
    }
    let current = cur as usize;
    Ok(TimeLayout {
        current,
        hist_start: current + 1 - num_history,
        num_states,
    })
}

/// Raw `f32` state rows of one track (`MTR`'s `trajs` array), `T x 10`.
fn track_rows(scenario: &Scenario, ti: usize) -> Result<Vec<[f32; STATE_DIM]>, FeatureError> {
    let t = &scenario.tracks[ti];
    let mut rows = Vec::with_capacity(t.states.len());
    for (step, s) in t.states.iter().enumerate() {
        let row = [
            s.center_x as f32,
            s.center_y as f32,
            s.center_z as f32,
            s.length,
            s.width,
            s.height,
            s.heading,
            s.velocity_x,
            s.velocity_y,
            if s.valid { 1.0 } else { 0.0 },
        ];
        if s.valid {
            const NAMES: [&str; 9] = [
                "center_x",
                "center_y",
                "center_z",
                "length",
                "width",
                "height",
                "heading",
                "velocity_x",
                "velocity_y",
            ];
            if let Some(k) = row[..9].iter().position(|v| !v.is_finite()) {
                return Err(FeatureError::NonFinite {
                    scenario: scenario.scenario_id.clone(),
                    track: ti,
                    step,
                    field: NAMES[k],
                });
            }
        }
        rows.push(row);
    }
    Ok(rows)
}

/// MTR's sample for explicit center agents (indices into `scenario.tracks`, each valid at the current step).
pub fn build_mtr_sample_for(
    scenario: &Scenario,
    centers: &[usize],
    cfg: &MtrFeatureConfig,
) -> Result<MtrSample, FeatureError> {
    let sid = scenario.scenario_id.clone();
    let (h, f) = (cfg.num_history, cfg.num_future);
    let tl = time_layout(scenario, h, f)?;
    let nt = scenario.tracks.len();
    for &c in centers {
        if c >= nt {
            return Err(FeatureError::TrackIndex {
                scenario: sid,
                field: "center agent",
                index: c as i64,
                num_tracks: nt,
            });
        }
    }
    if scenario.timestamps_seconds.len() < tl.current + 1 {
        return Err(FeatureError::Timestamps {
            scenario: sid,
            len: scenario.timestamps_seconds.len(),
            expected: tl.num_states,
        });
    }
    let sdc = scenario.sdc_track_index;
    if sdc >= nt as i32 {
        return Err(FeatureError::TrackIndex {
            scenario: sid,
            field: "sdc_track_index",
            index: sdc as i64,
            num_tracks: nt,
        });
    }

    let rows: Vec<Vec<[f32; STATE_DIM]>> = (0..nt)
        .map(|ti| track_rows(scenario, ti))
        .collect::<Result<_, _>>()?;
    let hist = tl.hist_start..tl.current + 1;
    // Objects valid at any history step (MTR's valid_past_mask), in track order.
    let kept: Vec<usize> = (0..nt)
        .filter(|&ti| rows[ti][hist.clone()].iter().any(|r| r[9] > 0.0))
        .collect();
    let mut new_index = vec![usize::MAX; nt];
    for (k, &ti) in kept.iter().enumerate() {
        new_index[ti] = k;
    }
    let mut frames = Vec::with_capacity(centers.len());
    for &c in centers {
        let r = &rows[c][tl.current];
        if r[9] <= 0.0 {
            return Err(FeatureError::CenterNotValid {
                scenario: sid,
                track: c,
                id: scenario.tracks[c].id,
            });
        }
        frames.push(AgentFrame::new(r[0], r[1], r[2], r[6]));
    }
    let timestamps: Vec<f32> = hist
        .clone()
        .map(|t| scenario.timestamps_seconds[t] as f32)
        .collect();

    let (nc, no) = (centers.len(), kept.len());
    let ad = agent_feature_dim(h);
    let mut obj_trajs = Array::zeros(&[nc, no, h, ad]);
    let mut obj_mask = Array::zeros(&[nc, no, h]);
    let mut obj_pos = Array::zeros(&[nc, no, h, 3]);
    let mut last_pos = Array::zeros(&[nc, no, 3]);
    let mut fut = Array::zeros(&[nc, no, f, 4]);
    let mut fut_mask = Array::zeros(&[nc, no, f]);
    let ped_flag = !cfg.compat_official_typo;

    for (ci, fr) in frames.iter().enumerate() {
        for (oi, &ti) in kept.iter().enumerate() {
            let tr = &rows[ti];
            let ty = scenario.tracks[ti].object_type;
            let flags = [
                (ty == ObjectType::Vehicle) as u8 as f32,
                (ped_flag && ty == ObjectType::Pedestrian) as u8 as f32,
                (ty == ObjectType::Cyclist) as u8 as f32,
                (ti == centers[ci]) as u8 as f32,
                (sdc >= 0 && ti == sdc as usize) as u8 as f32,
            ];
            // Rotated velocities of all history steps (valid or not), for the acceleration.
            let vel: Vec<(f32, f32)> = hist
                .clone()
                .map(|t| fr.rotate(tr[t][7], tr[t][8]))
                .collect();
            let block = obj_trajs.slice_mut(&[ci, oi]);
            for (k, t) in hist.clone().enumerate() {
                let r = &tr[t];
                if r[9] <= 0.0 {
                    continue;
                }
                let o = &mut block[k * ad..(k + 1) * ad];
                let (x, y) = fr.to_local(r[0], r[1]);
                o[0] = x;
                o[1] = y;
                o[2] = r[2] - fr.z;
                o[3..6].copy_from_slice(&r[3..6]);
                o[6..11].copy_from_slice(&flags);
                o[11 + k] = 1.0;
                o[11 + h] = timestamps[k];
                let rh = fr.rel_heading(r[6]);
                o[12 + h] = rh.sin();
                o[13 + h] = rh.cos();
                let (vx, vy) = vel[k];
                o[14 + h] = vx;
                o[15 + h] = vy;
                let kk = if k == 0 { 1.min(h - 1) } else { k };
                let (ax, ay) = if kk == 0 {
                    (0.0, 0.0)
                } else {
                    (
                        (vel[kk].0 - vel[kk - 1].0) / 0.1,
                        (vel[kk].1 - vel[kk - 1].1) / 0.1,
                    )
                };
                o[16 + h] = ax;
                o[17 + h] = ay;
            }
            for (k, t) in hist.clone().enumerate() {
                if tr[t][9] > 0.0 {
                    obj_mask.set(&[ci, oi, k], 1.0);
                    let src = &obj_trajs.slice(&[ci, oi, k])[0..3];
                    let xyz = [src[0], src[1], src[2]];
                    obj_pos.slice_mut(&[ci, oi, k]).copy_from_slice(&xyz);
                    last_pos.slice_mut(&[ci, oi]).copy_from_slice(&xyz);
                }
            }
            let fb = fut.slice_mut(&[ci, oi]);
            for k in 0..f {
                let t = tl.current + 1 + k;
                if t >= tl.num_states || tr[t][9] <= 0.0 {
                    continue;
                }
                let (x, y) = fr.to_local(tr[t][0], tr[t][1]);
                let (vx, vy) = fr.rotate(tr[t][7], tr[t][8]);
                fb[k * 4..k * 4 + 4].copy_from_slice(&[x, y, vx, vy]);
            }
            for k in 0..f {
                let t = tl.current + 1 + k;
                if t < tl.num_states && tr[t][9] > 0.0 {
                    fut_mask.set(&[ci, oi, k], 1.0);
                }
            }
        }
    }

    let track_index_to_predict: Vec<usize> = centers.iter().map(|&c| new_index[c]).collect();
    let mut gt = Array::zeros(&[nc, f, 4]);
    let mut gt_mask = Array::zeros(&[nc, f]);
    let mut final_idx = vec![0usize; nc];
    let mut gt_src = Array::zeros(&[nc, tl.num_states, STATE_DIM]);
    let mut world = Array::zeros(&[nc, STATE_DIM]);
    for (ci, &c) in centers.iter().enumerate() {
        let oi = track_index_to_predict[ci];
        gt.slice_mut(&[ci]).copy_from_slice(fut.slice(&[ci, oi]));
        gt_mask
            .slice_mut(&[ci])
            .copy_from_slice(fut_mask.slice(&[ci, oi]));
        if let Some(k) = fut_mask.slice(&[ci, oi]).iter().rposition(|&m| m > 0.0) {
            final_idx[ci] = k;
        }
        for (t, r) in rows[c].iter().enumerate() {
            gt_src.slice_mut(&[ci, t]).copy_from_slice(r);
        }
        world.slice_mut(&[ci]).copy_from_slice(&rows[c][tl.current]);
    }

    let raw = all_polylines(scenario, cfg.include_driveways)?;
    let (map_polylines, map_polylines_mask, map_polylines_center) =
        map_for_centers(&raw, &frames, cfg);

    Ok(MtrSample {
        scenario_id: scenario.scenario_id.clone(),
        obj_trajs,
        obj_trajs_mask: obj_mask,
        obj_trajs_pos: obj_pos,
        obj_trajs_last_pos: last_pos,
        obj_trajs_future_state: fut,
        obj_trajs_future_mask: fut_mask,
        center_gt_trajs: gt,
        center_gt_trajs_mask: gt_mask,
        center_gt_final_valid_idx: final_idx,
        center_gt_trajs_src: gt_src,
        center_objects_world: world,
        center_objects_id: centers.iter().map(|&c| scenario.tracks[c].id).collect(),
        center_objects_type: centers
            .iter()
            .map(|&c| scenario.tracks[c].object_type)
            .collect(),
        track_index_to_predict,
        center_track_indices: centers.to_vec(),
        sdc_track_index: if sdc >= 0 && new_index[sdc as usize] != usize::MAX {
            Some(new_index[sdc as usize])
        } else {
            None
        },
        obj_types: kept
            .iter()
            .map(|&ti| scenario.tracks[ti].object_type)
            .collect(),
        obj_ids: kept.iter().map(|&ti| scenario.tracks[ti].id).collect(),
        obj_track_indices: kept,
        map_polylines,
        map_polylines_mask,
        map_polylines_center,
        center_commands: vec![],
        reachable_lanes: None,
        reachable_lanes_mask: None,
        reachable_lanes_center: None,
    })
}

/// Indices of the `k` polylines nearest to `target` (world frame) by their masked-mean xy, ascending by
/// distance (ties by index); all indices in order when there are at most `k`.
pub fn select_nearest_polylines(set: &PolylineSet, target: (f32, f32), k: usize) -> Vec<usize> {
    if set.num <= k {
        return (0..set.num).collect();
    }
    let mut d: Vec<(f32, usize)> = (0..set.num)
        .map(|i| {
            let (cx, cy) = polyline_center_xy(set, i);
            let (dx, dy) = (target.0 - cx, target.1 - cy);
            ((dx * dx + dy * dy).sqrt(), i)
        })
        .collect();
    let cmp = |a: &(f32, usize), b: &(f32, usize)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    d.select_nth_unstable_by(k - 1, cmp);
    d.truncate(k);
    d.sort_unstable_by(cmp);
    d.into_iter().map(|(_, i)| i).collect()
}

/// Sum of valid xy divided by max(1, count), like MTR's selection center (invalid points are zero).
fn polyline_center_xy(set: &PolylineSet, i: usize) -> (f32, f32) {
    let p = set.polyline(i);
    let sx = torch_sum(set.points, |j| p[j * set.dim]);
    let sy = torch_sum(set.points, |j| p[j * set.dim + 1]);
    let n = (set.valid_count(i).max(1)) as f32;
    (sx / n, sy / n)
}

/// A float32 sum in the order of PyTorch's CPU `sum` over a strided dim with few outputs (`row_sum` in
/// `SumKernel.cpp`): four interleaved partial sums (element `i` goes to `i % 4`), each accumulated by
/// `multi_row_sum`'s cascade (levels of `2^max(4, ceil_log2(n/4) / 4)` rows), then
/// `((p0 + p1) + p2) + p3`, then the `n % 4` tail into `p0` before combining. The order matters: polyline
/// centers are sums of ~20 world coordinates of ~1e3 m, whose rounding decides near-ties in the
/// 768-nearest ranking; summing in MTR's order reproduces its ranking and its centers bit for bit.
// Index loops mirror the reference kernel's structure, which is the point of this function.
#[allow(clippy::needless_range_loop)]
pub fn torch_sum(n: usize, x: impl Fn(usize) -> f32) -> f32 {
    const ILP: usize = 4;
    const LEVELS: usize = 4;
    let rows = n / ILP;
    let ceil_log2 = if rows <= 1 {
        0
    } else {
        (usize::BITS - (rows - 1).leading_zeros()) as usize
    };
    let power = 4.max(ceil_log2 / LEVELS);
    let step = 1usize << power;
    let mask = step - 1;
    let mut acc = [[0.0f32; ILP]; LEVELS];
    let mut r = 0;
    while r + step <= rows {
        for _ in 0..step {
            for k in 0..ILP {
                acc[0][k] += x(r * ILP + k);
            }
            r += 1;
        }
        for j in 1..LEVELS {
            for k in 0..ILP {
                acc[j][k] += acc[j - 1][k];
                acc[j - 1][k] = 0.0;
            }
            if r & (mask << (j * power)) != 0 {
                break;
            }
        }
    }
    while r < rows {
        for k in 0..ILP {
            acc[0][k] += x(r * ILP + k);
        }
        r += 1;
    }
    for j in 1..LEVELS {
        for k in 0..ILP {
            acc[0][k] += acc[j][k];
        }
    }
    let mut p = acc[0];
    for i in rows * ILP..n {
        p[0] += x(i);
    }
    ((p[0] + p[1]) + p[2]) + p[3]
}

/// `create_map_data_for_center_objects`: select, transform into each agent frame, add pre_xy.
fn map_for_centers(
    raw: &[[f32; RAW_POINT_DIM]],
    frames: &[AgentFrame],
    cfg: &MtrFeatureConfig,
) -> (Array, Array, Array) {
    // An empty map gets MTR's placeholder: two zero points (one polyline, both points valid).
    let placeholder;
    let raw = if raw.is_empty() {
        placeholder = [[0.0f32; RAW_POINT_DIM]; 2];
        &placeholder[..]
    } else {
        raw
    };
    let set = split_polylines(
        raw,
        cfg.point_sampled_interval,
        cfg.vector_break_dist_thresh,
        cfg.num_points_each_polyline,
    );
    let nm = set.num.min(cfg.num_of_src_polylines);
    let (nc, p) = (frames.len(), set.points);
    let mut polys = Array::zeros(&[nc, nm, p, MAP_FEATURE_DIM]);
    let mut mask = Array::zeros(&[nc, nm, p]);
    let mut centers = Array::zeros(&[nc, nm, 3]);
    let pd = p * MAP_FEATURE_DIM;
    for (ci, fr) in frames.iter().enumerate() {
        let (ox, oy) = fr.rotate_back(cfg.center_offset_of_map[0], cfg.center_offset_of_map[1]);
        let sel = select_nearest_polylines(&set, (fr.x + ox, fr.y + oy), cfg.num_of_src_polylines);
        for (mi, &si) in sel.iter().enumerate() {
            let row = ci * nm + mi;
            let src = set.polyline(si);
            let smask = set.polyline_mask(si);
            let out = &mut polys.data[row * pd..(row + 1) * pd];
            let mk = &mut mask.data[row * p..(row + 1) * p];
            let mut n = 0usize;
            let mut prev = (0.0f32, 0.0f32);
            for (j, (q, o)) in src
                .chunks_exact(RAW_POINT_DIM)
                .zip(out.chunks_exact_mut(MAP_FEATURE_DIM))
                .enumerate()
            {
                if !smask[j] {
                    continue;
                }
                let (x, y) = fr.to_local(q[0], q[1]);
                let (dx, dy) = fr.rotate(q[3], q[4]);
                // pre_xy: the previous point of the polyline (point 0 uses itself); valid points come first.
                let (px, py) = if j == 0 { (x, y) } else { prev };
                o.copy_from_slice(&[x, y, q[2] - fr.z, dx, dy, q[5], q[6], px, py]);
                prev = (x, y);
                mk[j] = 1.0;
                n += 1;
            }
            let n = n.max(1) as f32;
            let sum = |d: usize| torch_sum(p, |j| out[j * MAP_FEATURE_DIM + d]);
            let (sx, sy, sz) = (sum(0), sum(1), sum(2));
            centers.data[row * 3..row * 3 + 3].copy_from_slice(&[sx / n, sy / n, sz / n]);
        }
    }
    (polys, mask, centers)
}
