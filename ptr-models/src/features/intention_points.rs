//! Intention points: k-means (k = 64) centers of ground-truth endpoints in the agent frame
//! (`reference/mtr.md` 3.3), per agent type (MTR) and, for PTR, per vehicle command (left, straight,
//! right, stationary). Unknown vehicles and VRUs use the per-type sets (paper, "Command-specific
//! clustering"). The endpoint is the center agent's last valid future position (MTR's GT goal,
//! `center_gt_trajs[center_gt_final_valid_idx]`), only when some future step is valid.
//! Stored as JSON: `{"k": 64, "per_type": {"TYPE_VEHICLE": [[x, y], ...]}, "per_vehicle_command": {...}}`.

use std::collections::BTreeMap;
use std::path::Path;

use ptr_core::record::{parse_config, RecordError};
use serde::{Deserialize, Serialize};

use crate::scenario::ObjectType;

use super::commands::Command;
use super::commands::{command_for_track, CommandConfig};
use super::kmeans::kmeans;
use super::mtr_sample::MtrSample;
use crate::scenario::Scenario;

/// Endpoints gathered from samples, grouped for clustering.
#[derive(Debug, Clone, Default)]
pub struct EndpointCollector {
    pub per_type: BTreeMap<String, Vec<[f64; 2]>>,
    pub per_vehicle_command: BTreeMap<String, Vec<[f64; 2]>>,
}

impl EndpointCollector {
    /// Adds one center agent's endpoint; `command` is its command from its own future.
    pub fn add(&mut self, ty: ObjectType, command: Command, endpoint: [f64; 2]) {
        if !(endpoint[0].is_finite() && endpoint[1].is_finite()) {
            return;
        }
        self.per_type
            .entry(ty.proto_name().to_string())
            .or_default()
            .push(endpoint);
        if ty == ObjectType::Vehicle && Command::VEHICLE_MANOEUVRES.contains(&command) {
            self.per_vehicle_command
                .entry(command.name().to_string())
                .or_default()
                .push(endpoint);
        }
    }

    /// Adds every center agent of `sample` (built from `scenario`) that has a valid future step.
    pub fn add_sample(&mut self, scenario: &Scenario, sample: &MtrSample, cmd_cfg: &CommandConfig) {
        for ci in 0..sample.num_center() {
            if sample
                .center_gt_trajs_mask
                .slice(&[ci])
                .iter()
                .all(|&m| m == 0.0)
            {
                continue;
            }
            let k = sample.center_gt_final_valid_idx[ci];
            let g = sample.center_gt_trajs.slice(&[ci, k]);
            let track = sample.center_track_indices[ci];
            let cmd = command_for_track(cmd_cfg, scenario, track, false);
            self.add(
                sample.center_objects_type[ci],
                cmd,
                [g[0] as f64, g[1] as f64],
            );
        }
    }

    /// k-means sets of every group that has endpoints (a manoeuvre without endpoints has no set;
    /// `for_agent` and `IntentionTable::from_points` give such vehicles the per-type set).
    pub fn cluster(&self, k: usize, seed: u64) -> IntentionPoints {
        let run = |m: &BTreeMap<String, Vec<[f64; 2]>>| {
            m.iter()
                .filter(|(_, v)| !v.is_empty())
                .map(|(name, v)| {
                    let r = kmeans(v, k, seed, 300);
                    (
                        name.clone(),
                        r.centers
                            .iter()
                            .map(|c| [c[0] as f32, c[1] as f32])
                            .collect(),
                    )
                })
                .collect()
        };
        IntentionPoints {
            k,
            per_type: run(&self.per_type),
            per_vehicle_command: run(&self.per_vehicle_command),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum IntentionPointsError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Json {
        path: String,
        source: serde_json::Error,
    },
    /// Not JSON, or not this struct (the error names the key).
    #[error(transparent)]
    Parse(#[from] RecordError),
    #[error("{path}: set {set} has {got} points, expected k = {k}")]
    Size {
        path: String,
        set: String,
        got: usize,
        k: usize,
    },
    #[error("{path}: set {set}, point {index}: {value:?} is not finite (out of f32's range?)")]
    NonFinite {
        path: String,
        set: String,
        index: usize,
        value: [f32; 2],
    },
}

/// Intention point sets (`[x, y]` in the agent frame, x forward). Read strictly (`from_json`):
/// unknown keys are errors; only `per_vehicle_command` may be absent (MTR's per-type sets, e.g.
/// exported from its `cluster_64_center_dict.pkl`, have none).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntentionPoints {
    pub k: usize,
    /// Keyed by `TYPE_VEHICLE`, `TYPE_PEDESTRIAN`, `TYPE_CYCLIST`.
    pub per_type: BTreeMap<String, Vec<[f32; 2]>>,
    /// Keyed by `LEFT_TURN`, `STRAIGHT`, `RIGHT_TURN`, `STATIONARY` (vehicles only).
    #[serde(default)]
    pub per_vehicle_command: BTreeMap<String, Vec<[f32; 2]>>,
}

impl IntentionPoints {
    /// The set for an agent: its command's set for vehicles with a manoeuvre command (when present),
    /// otherwise its type's set.
    pub fn for_agent(&self, ty: ObjectType, command: Option<Command>) -> Option<&[[f32; 2]]> {
        if ty == ObjectType::Vehicle {
            if let Some(c) = command.filter(|c| Command::VEHICLE_MANOEUVRES.contains(c)) {
                if let Some(v) = self.per_vehicle_command.get(c.name()) {
                    return Some(v);
                }
            }
        }
        self.per_type.get(ty.proto_name()).map(|v| v.as_slice())
    }

    pub fn save(&self, path: &Path) -> Result<(), IntentionPointsError> {
        let p = path.display().to_string();
        let s = serde_json::to_string(self).map_err(|source| IntentionPointsError::Json {
            path: p.clone(),
            source,
        })?;
        // Atomic: a run killed while writing its intention points must not resume from half a file.
        Ok(ptr_core::record::write_atomic(path, s.as_bytes())?)
    }

    pub fn load(path: &Path) -> Result<Self, IntentionPointsError> {
        let p = path.display().to_string();
        let s = std::fs::read_to_string(path).map_err(|source| IntentionPointsError::Io {
            path: p.clone(),
            source,
        })?;
        Self::from_json(&s, &p)
    }

    /// Parses and checks that every set has `k` points.
    pub fn from_json(s: &str, origin: &str) -> Result<Self, IntentionPointsError> {
        let ip: Self = parse_config(s, Path::new(origin))?;
        for (name, v) in ip.per_type.iter().chain(&ip.per_vehicle_command) {
            if v.len() != ip.k {
                return Err(IntentionPointsError::Size {
                    path: origin.into(),
                    set: name.clone(),
                    got: v.len(),
                    k: ip.k,
                });
            }
            // JSON has no NaN, but a number past f32's range reads as infinity.
            if let Some(index) = v
                .iter()
                .position(|p| !(p[0].is_finite() && p[1].is_finite()))
            {
                return Err(IntentionPointsError::NonFinite {
                    path: origin.into(),
                    set: name.clone(),
                    index,
                    value: v[index],
                });
            }
        }
        Ok(ip)
    }
}

impl IntentionPoints {
    /// The default set for the synthetic world, shipped with the crate. Made with
    /// `ptr synth --out DIR --scenarios 4096 --seed 1000` then
    /// `ptr cluster --scenarios 'DIR/*.tfrecord' --out intention_points_synthetic.json --seed 0`.
    pub fn synthetic_default() -> Self {
        Self::from_json(
            include_str!("intention_points_synthetic.json"),
            "intention_points_synthetic.json",
        )
        .expect("the shipped intention point file is valid (tested)")
    }
}
