//! Final metric values per breakdown, named as Waymo's (`TYPE_VEHICLE_5`, ..., `TYPE_CYCLIST_15`;
//! `config_util.cc`), with -1 for a breakdown without data, plus our `average` entry
//! (`shared/reference/womd_metrics.md` section 2.7).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::config::MotionMetricsConfig;
use super::motion::{BucketedStats, MetricsStats};
use super::pr::mean_average_precision;
use crate::scenario::ObjectType;

/// The object types that get breakdowns, in Waymo's output order.
pub const BREAKDOWN_TYPES: [ObjectType; 3] = [
    ObjectType::Vehicle,
    ObjectType::Pedestrian,
    ObjectType::Cyclist,
];

/// The value of every metric for an empty breakdown.
pub const EMPTY: f64 = -1.0;

/// The six metrics of one breakdown.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BreakdownMetrics {
    pub min_ade: f64,
    pub min_fde: f64,
    pub miss_rate: f64,
    pub overlap_rate: f64,
    pub map: f64,
    pub soft_map: f64,
}

impl BreakdownMetrics {
    pub const EMPTY: Self = Self {
        min_ade: EMPTY,
        min_fde: EMPTY,
        miss_rate: EMPTY,
        overlap_rate: EMPTY,
        map: EMPTY,
        soft_map: EMPTY,
    };

    /// The values from one breakdown's statistics, rounded through f32 as Waymo's
    /// `MotionMetricsBundle` stores them.
    pub fn from_stats(stats: &MetricsStats) -> Self {
        let f = |v: f64| v as f32 as f64;
        Self {
            min_ade: f(stats.min_ade.mean()),
            min_fde: f(stats.min_fde.mean()),
            miss_rate: f(stats.miss_rate.mean()),
            overlap_rate: f(stats.overlap_rate.mean()),
            map: f(mean_average_precision(&stats.pr_buckets)),
            soft_map: f(mean_average_precision(&stats.soft_pr_buckets)),
        }
    }

    pub fn is_empty(&self) -> bool {
        *self == Self::EMPTY
    }

    fn values(&self) -> [f64; 6] {
        [
            self.min_ade,
            self.min_fde,
            self.miss_rate,
            self.overlap_rate,
            self.map,
            self.soft_map,
        ]
    }

    fn from_values(v: [f64; 6]) -> Self {
        Self {
            min_ade: v[0],
            min_fde: v[1],
            miss_rate: v[2],
            overlap_rate: v[3],
            map: v[4],
            soft_map: v[5],
        }
    }
}

/// The metrics of an evaluation: every breakdown by name, and `average`, the mean over object types
/// of the mean over measurement steps, both over non-empty breakdowns only (-1 if all are empty).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotionMetricsReport {
    #[serde(flatten)]
    pub breakdowns: BTreeMap<String, BreakdownMetrics>,
    pub average: BreakdownMetrics,
}

/// Waymo's breakdown name, e.g. `TYPE_VEHICLE_5`.
pub fn breakdown_name(object_type: ObjectType, measurement_step: usize) -> String {
    format!("{}_{}", object_type.proto_name(), measurement_step)
}

impl MotionMetricsReport {
    pub fn from_stats(config: &MotionMetricsConfig, stats: &BucketedStats) -> Self {
        let mut breakdowns = BTreeMap::new();
        let mut type_means: Vec<[f64; 6]> = Vec::new();
        for t in BREAKDOWN_TYPES {
            let mut sums = [0.0; 6];
            let mut n = 0usize;
            for step in &config.step_configurations {
                let s = step.measurement_step;
                let m = stats
                    .get(t, s)
                    .map_or(BreakdownMetrics::EMPTY, BreakdownMetrics::from_stats);
                if stats.get(t, s).is_some() {
                    for (acc, v) in sums.iter_mut().zip(m.values()) {
                        *acc += v;
                    }
                    n += 1;
                }
                breakdowns.insert(breakdown_name(t, s), m);
            }
            if n > 0 {
                type_means.push(sums.map(|v| v / n as f64));
            }
        }
        let average = if type_means.is_empty() {
            BreakdownMetrics::EMPTY
        } else {
            let mut sums = [0.0; 6];
            for m in &type_means {
                for (acc, v) in sums.iter_mut().zip(m) {
                    *acc += v;
                }
            }
            BreakdownMetrics::from_values(sums.map(|v| v / type_means.len() as f64))
        };
        Self {
            breakdowns,
            average,
        }
    }

    /// One breakdown by name (`TYPE_VEHICLE_5`, ...), or `average`.
    pub fn get(&self, name: &str) -> Option<&BreakdownMetrics> {
        if name == "average" {
            Some(&self.average)
        } else {
            self.breakdowns.get(name)
        }
    }
}
