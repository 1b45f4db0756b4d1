//! The lane graph of a scenario: lanes by feature id with their successors (`exit_lanes`) and left/right
//! neighbours, plus per-point arc length and heading. Used by reachable lanes, the planning sample and viz.

use std::collections::HashMap;

use crate::scenario::{Lane, MapFeatureKind, Scenario};

/// One lane with precomputed geometry (world frame, `f64`).
#[derive(Debug, Clone)]
pub struct GraphLane<'a> {
    pub id: i64,
    pub lane: &'a Lane,
    pub xy: Vec<(f64, f64)>,
    /// Arc length from point 0.
    pub cum: Vec<f64>,
    /// Heading of the segment leaving each point (the last point repeats the previous segment).
    pub heading: Vec<f64>,
}

impl GraphLane<'_> {
    pub fn len(&self) -> usize {
        self.xy.len()
    }
    pub fn is_empty(&self) -> bool {
        self.xy.is_empty()
    }
    pub fn length(&self) -> f64 {
        self.cum.last().copied().unwrap_or(0.0)
    }
}

/// Lanes of a scenario (those with at least one point), in map order, indexed by feature id.
#[derive(Debug, Clone)]
pub struct LaneGraph<'a> {
    pub lanes: Vec<GraphLane<'a>>,
    pub by_id: HashMap<i64, usize>,
}

impl<'a> LaneGraph<'a> {
    pub fn new(scenario: &'a Scenario) -> Self {
        let mut lanes = Vec::new();
        let mut by_id = HashMap::new();
        for f in &scenario.map_features {
            let Some(MapFeatureKind::Lane(lane)) = &f.kind else {
                continue;
            };
            let xy: Vec<(f64, f64)> = lane.polyline.iter().map(|p| (p.x, p.y)).collect();
            if xy.is_empty() || xy.iter().any(|p| !(p.0.is_finite() && p.1.is_finite())) {
                continue;
            }
            let mut cum = vec![0.0; xy.len()];
            for i in 1..xy.len() {
                cum[i] = cum[i - 1] + (xy[i].0 - xy[i - 1].0).hypot(xy[i].1 - xy[i - 1].1);
            }
            let heading: Vec<f64> = (0..xy.len())
                .map(|i| {
                    let (a, b) = if i + 1 < xy.len() {
                        (i, i + 1)
                    } else if i > 0 {
                        (i - 1, i)
                    } else {
                        (0, 0)
                    };
                    (xy[b].1 - xy[a].1).atan2(xy[b].0 - xy[a].0)
                })
                .collect();
            by_id.entry(f.id).or_insert(lanes.len());
            lanes.push(GraphLane {
                id: f.id,
                lane,
                xy,
                cum,
                heading,
            });
        }
        Self { lanes, by_id }
    }

    pub fn get(&self, id: i64) -> Option<usize> {
        self.by_id.get(&id).copied()
    }

    /// Successor lane indices (unknown ids are skipped: maps in the wild reference missing lanes).
    pub fn exits(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        self.lanes[i]
            .lane
            .exit_lanes
            .iter()
            .filter_map(|id| self.get(*id))
    }
}
