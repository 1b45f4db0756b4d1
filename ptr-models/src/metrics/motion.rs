//! The motion metrics of one multimodal prediction, and their accumulation into per-(object type,
//! measurement step) statistics, exactly as Waymo's `motion_metrics.cc`
//! (`shared/reference/womd_metrics.md` sections 2 and 3): minADE, minFDE, miss rate, overlap rate
//! and the mAP / soft-mAP samples, for marginal and joint predictions alike.
//!
//! Everything here is a plain function over the ground-truth `Track`s and the predicted points.
//! Arithmetic is in f64 on the stored f32/f64 values, as upstream's C++; only the first
//! `max_predictions` joint trajectories (in submission order) count.

use std::collections::BTreeMap;

use super::classify::{classify_track, TrajectoryType, NUM_TRAJECTORY_TYPES};
use super::config::{MotionMetricsConfig, StepConfig};
use super::geometry::{average_angle, boxes_overlap, rotate, Box2d};
use super::pr::{PredictionStats, Sample};
use super::prediction::SingleTrajectory;
use crate::scenario::{ObjectType, Track};

/// A running mean (`Accumulator`): `mean()` is 0 when nothing was added, as upstream.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Accumulator {
    pub total: f64,
    pub count: u64,
}

impl Accumulator {
    pub fn add(&mut self, v: f64) {
        self.total += v;
        self.count += 1;
    }
    pub fn mean(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.total / self.count as f64
        }
    }
    pub fn merge(&mut self, other: &Accumulator) {
        self.total += other.total;
        self.count += other.count;
    }
}

/// The statistics of one (object type, measurement step) breakdown.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricsStats {
    pub min_ade: Accumulator,
    pub min_fde: Accumulator,
    pub miss_rate: Accumulator,
    pub overlap_rate: Accumulator,
    /// mAP samples per trajectory-type bucket (index = `TrajectoryType::bucket()`).
    pub pr_buckets: Vec<PredictionStats>,
    /// Soft-mAP samples per bucket (duplicate true positives skipped rather than counted as false).
    pub soft_pr_buckets: Vec<PredictionStats>,
}

impl Default for MetricsStats {
    fn default() -> Self {
        Self {
            min_ade: Accumulator::default(),
            min_fde: Accumulator::default(),
            miss_rate: Accumulator::default(),
            overlap_rate: Accumulator::default(),
            pr_buckets: vec![PredictionStats::default(); NUM_TRAJECTORY_TYPES],
            soft_pr_buckets: vec![PredictionStats::default(); NUM_TRAJECTORY_TYPES],
        }
    }
}

impl MetricsStats {
    pub fn merge(&mut self, other: &MetricsStats) {
        self.min_ade.merge(&other.min_ade);
        self.min_fde.merge(&other.min_fde);
        self.miss_rate.merge(&other.miss_rate);
        self.overlap_rate.merge(&other.overlap_rate);
        for (a, b) in self.pr_buckets.iter_mut().zip(&other.pr_buckets) {
            a.merge(b);
        }
        for (a, b) in self.soft_pr_buckets.iter_mut().zip(&other.soft_pr_buckets) {
            a.merge(b);
        }
    }
}

/// `BucketedMetricsStats`: statistics keyed by (object type, measurement step), pooled over all
/// multimodal predictions of all scenarios.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BucketedStats {
    /// Keyed by (the object type's proto number, measurement step).
    pub stats: BTreeMap<(i32, usize), MetricsStats>,
}

impl BucketedStats {
    pub fn get(&self, object_type: ObjectType, measurement_step: usize) -> Option<&MetricsStats> {
        self.stats.get(&(object_type as i32, measurement_step))
    }
    fn entry(&mut self, object_type: ObjectType, measurement_step: usize) -> &mut MetricsStats {
        self.stats
            .entry((object_type as i32, measurement_step))
            .or_default()
    }
    pub fn merge(&mut self, other: &BucketedStats) {
        for (k, v) in &other.stats {
            self.stats.entry(*k).or_default().merge(v);
        }
    }
}

/// The priority used to give a joint prediction one object type (higher wins):
/// UNSET < OTHER < VEHICLE < PEDESTRIAN < CYCLIST.
pub fn object_type_priority(t: ObjectType) -> u8 {
    match t {
        ObjectType::Unset => 0,
        ObjectType::Other => 1,
        ObjectType::Vehicle => 2,
        ObjectType::Pedestrian => 3,
        ObjectType::Cyclist => 4,
    }
}

/// One joint trajectory with the ground-truth track of each of its objects.
#[derive(Debug, Clone)]
pub struct Hypothesis<'a> {
    pub confidence: f32,
    pub agents: Vec<(&'a Track, &'a SingleTrajectory)>,
}

fn point(traj: &SingleTrajectory, i: usize) -> (f64, f64) {
    (traj.center_x[i] as f64, traj.center_y[i] as f64)
}

/// One object's ADE over prediction steps `0..=step` (or its FDE at `step` when `final_only`),
/// over the steps whose ground truth is valid; `None` when there is none.
pub fn agent_displacement(
    config: &MotionMetricsConfig,
    track: &Track,
    traj: &SingleTrajectory,
    step: usize,
    final_only: bool,
) -> Option<f64> {
    let first = if final_only { step } else { 0 };
    let (mut sum, mut n) = (0.0, 0usize);
    for i in first..=step {
        let s = &track.states[config.prediction_to_track_step(i)];
        if !s.valid {
            continue;
        }
        let (x, y) = point(traj, i);
        sum += (x - s.center_x).hypot(y - s.center_y);
        n += 1;
    }
    (n > 0).then(|| sum / n as f64)
}

/// The mean over a joint trajectory's objects; `None` if any object has no valid ground truth.
pub fn joint_displacement(
    config: &MotionMetricsConfig,
    h: &Hypothesis,
    step: usize,
    final_only: bool,
) -> Option<f64> {
    let mut sum = 0.0;
    for (track, traj) in &h.agents {
        sum += agent_displacement(config, track, traj, step, final_only)?;
    }
    (!h.agents.is_empty()).then(|| sum / h.agents.len() as f64)
}

/// minADE / minFDE of one multimodal prediction: the minimum over its (first K) hypotheses.
pub fn min_displacement(
    config: &MotionMetricsConfig,
    hyps: &[Hypothesis],
    step: usize,
    final_only: bool,
) -> Option<f64> {
    hyps.iter()
        .take(config.max_predictions)
        .filter_map(|h| joint_displacement(config, h, step, final_only))
        .reduce(f64::min)
}

/// `SpeedScaleFactor`: from the speed at the current step (validity is not checked, as upstream).
pub fn speed_scale(config: &MotionMetricsConfig, track: &Track) -> f64 {
    let s = &track.states[config.current_track_step()];
    config.speed_scale((s.velocity_x as f64).hypot(s.velocity_y as f64))
}

/// `IsMatch`: whether every object's prediction at the measurement step lies within its
/// speed-scaled lateral and longitudinal thresholds in the ground truth's heading frame.
/// `None` when an object's ground truth is invalid there (objects are checked in order).
pub fn is_match(config: &MotionMetricsConfig, h: &Hypothesis, step: &StepConfig) -> Option<bool> {
    let i = step.measurement_step;
    for (track, traj) in &h.agents {
        let s = &track.states[config.prediction_to_track_step(i)];
        if !s.valid {
            return None;
        }
        let (x, y) = point(traj, i);
        let (lon, lat) = rotate(x - s.center_x, y - s.center_y, -(s.heading as f64));
        let scale = speed_scale(config, track);
        let (lon, lat) = (lon / scale, lat / scale);
        if lat.abs() > step.lateral_miss_threshold || lon.abs() > step.longitudinal_miss_threshold {
            return Some(false);
        }
    }
    Some(true)
}

/// The miss-rate measurement of one multimodal prediction: 0 if any of the first K hypotheses
/// matches, 1 if none does but one was measurable, `None` if none was.
pub fn miss_measurement(
    config: &MotionMetricsConfig,
    hyps: &[Hypothesis],
    step: &StepConfig,
) -> Option<f64> {
    let mut measured = false;
    for h in hyps.iter().take(config.max_predictions) {
        match is_match(config, h, step) {
            Some(true) => return Some(0.0),
            Some(false) => measured = true,
            None => {}
        }
    }
    measured.then_some(1.0)
}

/// The heading of predicted point `i`, from the predicted positions: the forward difference at the
/// first point, the backward one at the last, and the average of both directions in between.
pub fn prediction_heading(traj: &SingleTrajectory, i: usize) -> f64 {
    let n = traj.center_x.len().min(traj.center_y.len());
    if n < 2 {
        return 0.0;
    }
    let dir = |a: usize, b: usize| {
        let (pa, pb) = (point(traj, a), point(traj, b));
        (pb.1 - pa.1).atan2(pb.0 - pa.0)
    };
    if i == 0 {
        dir(0, 1)
    } else if i + 1 >= n {
        dir(n - 2, n - 1)
    } else {
        average_angle(dir(i, i + 1), dir(i - 1, i))
    }
}

/// `PredictionToPolygon`: the predicted box at prediction step `i`. Its size is the ground truth's
/// at that step (or at the current step with `use_current_box_dimensions`).
pub fn prediction_to_box(
    config: &MotionMetricsConfig,
    track: &Track,
    traj: &SingleTrajectory,
    i: usize,
    use_current_box_dimensions: bool,
) -> Box2d {
    let dims_step = if use_current_box_dimensions {
        config.current_track_step()
    } else {
        config.prediction_to_track_step(i)
    };
    let s = &track.states[dims_step];
    let (x, y) = point(traj, i);
    Box2d::new(
        [x, y],
        prediction_heading(traj, i),
        s.length as f64,
        s.width as f64,
    )
}

/// The index of the top-1 hypothesis among the first K: the first maximum of the normalised
/// confidences (all equal when they sum to 0). Computed in f32 as upstream.
pub fn top1_index(config: &MotionMetricsConfig, hyps: &[Hypothesis]) -> usize {
    let n = hyps.len().min(config.max_predictions);
    let sum: f32 = hyps[..n].iter().map(|h| h.confidence).sum();
    let mut best = 0;
    let mut best_value = f32::NEG_INFINITY;
    for (i, h) in hyps[..n].iter().enumerate() {
        let v = if sum == 0.0 {
            1.0 / n as f32
        } else {
            h.confidence / sum
        };
        if v > best_value {
            best_value = v;
            best = i;
        }
    }
    best
}

/// Whether the hypothesis's predicted boxes overlap, at any step in `0..=step`, the ground-truth
/// box of any other object of the scenario that is valid at the current step and at that step.
pub fn overlaps(
    config: &MotionMetricsConfig,
    tracks: &[Track],
    h: &Hypothesis,
    step: usize,
) -> bool {
    let current = config.current_track_step();
    let candidates: Vec<&Track> = tracks
        .iter()
        .filter(|t| t.states.get(current).is_some_and(|s| s.valid))
        .collect();
    for (track, traj) in &h.agents {
        for i in 0..=step {
            let pred_box = prediction_to_box(config, track, traj, i, false);
            let track_step = config.prediction_to_track_step(i);
            for other in &candidates {
                if other.id == track.id {
                    continue;
                }
                let Some(s) = other.states.get(track_step).filter(|s| s.valid) else {
                    continue;
                };
                let gt_box = Box2d::new(
                    [s.center_x, s.center_y],
                    s.heading as f64,
                    s.length as f64,
                    s.width as f64,
                );
                if boxes_overlap(&pred_box, &gt_box) {
                    return true;
                }
            }
        }
    }
    false
}

/// The trajectory type of a hypothesis's objects: the highest-priority type among those that can be
/// classified; `None` if none can.
pub fn trajectory_type(config: &MotionMetricsConfig, h: &Hypothesis) -> Option<TrajectoryType> {
    h.agents
        .iter()
        .filter_map(|(track, _)| classify_track(config.current_track_step(), track))
        .max_by_key(|t| t.priority())
}

/// Adds one multimodal prediction's mAP and soft-mAP samples to its bucket's statistics.
pub fn add_map_samples(
    config: &MotionMetricsConfig,
    hyps: &[Hypothesis],
    step: &StepConfig,
    stats: &mut PredictionStats,
    soft_stats: &mut PredictionStats,
) {
    let n = hyps.len().min(config.max_predictions);
    let mut order: Vec<usize> = (0..n).collect();
    // Descending by confidence; the resulting samples do not depend on the order of ties.
    order.sort_by(|&a, &b| hyps[b].confidence.total_cmp(&hyps[a].confidence));
    let (mut found, mut measured) = (false, false);
    for i in order {
        let Some(matched) = is_match(config, &hyps[i], step) else {
            continue;
        };
        measured = true;
        let confidence = hyps[i].confidence;
        stats.samples.push(Sample {
            confidence,
            true_positive: matched && !found,
        });
        if !(matched && found) {
            soft_stats.samples.push(Sample {
                confidence,
                true_positive: matched,
            });
        }
        found |= matched;
    }
    if measured {
        stats.num_trajectories += 1;
        soft_stats.num_trajectories += 1;
    }
}

/// Adds every metric of one multimodal prediction (its hypotheses in submission order, at least
/// one, each with at least one object) to `stats`, for every measurement step of `config`.
/// `tracks` are all tracks of the scenario (the overlap candidates).
pub fn accumulate_prediction(
    config: &MotionMetricsConfig,
    tracks: &[Track],
    hyps: &[Hypothesis],
    stats: &mut BucketedStats,
) {
    let Some(first) = hyps.first() else { return };
    let Some(object_type) = first
        .agents
        .iter()
        .map(|(t, _)| t.object_type)
        .max_by_key(|&t| object_type_priority(t))
    else {
        return;
    };
    let top1 = &hyps[top1_index(config, hyps)];
    let bucket = trajectory_type(config, first).map(TrajectoryType::bucket);
    for step in &config.step_configurations {
        let s = step.measurement_step;
        let entry = stats.entry(object_type, s);
        if let Some(v) = min_displacement(config, hyps, s, false) {
            entry.min_ade.add(v);
        }
        if let Some(v) = min_displacement(config, hyps, s, true) {
            entry.min_fde.add(v);
        }
        if let Some(v) = miss_measurement(config, hyps, step) {
            entry.miss_rate.add(v);
        }
        entry
            .overlap_rate
            .add(if overlaps(config, tracks, top1, s) {
                1.0
            } else {
                0.0
            });
        if let Some(b) = bucket {
            let (pr, soft) = (&mut entry.pr_buckets[b], &mut entry.soft_pr_buckets[b]);
            add_map_samples(config, hyps, step, pr, soft);
        }
    }
}
