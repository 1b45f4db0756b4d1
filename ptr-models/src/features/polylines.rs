//! MTR map polylines (`reference/mtr.md` 1.1 and 1.5): every map feature's points concatenated in file
//! order as `[x, y, z, dir_x, dir_y, dir_z, type_id]`, then split wherever consecutive points are more than
//! `VECTOR_BREAK_DIST_THRESH` (1 m, xy) apart, then cut into non-overlapping 20-point chunks.
//!
//! As in MTR, the split ignores feature boundaries: two features whose points touch (< 1 m) join into one
//! piece, and polygon vertices more than 1 m apart (crosswalks, speed bumps) become single-point polylines.
//! Directions are computed per feature in `f64` and stored as `f32`, like MTR's preprocessing.

use crate::scenario::{LaneType, MapFeatureKind, MapPoint, RoadEdgeType, RoadLineType, Scenario};

use super::error::FeatureError;

/// Features per raw map point: `[x, y, z, dir_x, dir_y, dir_z, type_id]`.
pub const RAW_POINT_DIM: usize = 7;

/// MTR's raw integer type id (`waymo_types.py::polyline_type`).
pub fn lane_type_id(t: LaneType) -> f32 {
    match t {
        LaneType::Undefined => -1.0,
        LaneType::Freeway => 1.0,
        LaneType::SurfaceStreet => 2.0,
        LaneType::BikeLane => 3.0,
    }
}

pub fn road_line_type_id(t: RoadLineType) -> f32 {
    match t {
        RoadLineType::Unknown => -1.0,
        other => 5.0 + other as i32 as f32,
    }
}

pub fn road_edge_type_id(t: RoadEdgeType) -> f32 {
    match t {
        RoadEdgeType::Unknown => -1.0,
        RoadEdgeType::Boundary => 15.0,
        RoadEdgeType::Median => 16.0,
    }
}

pub const STOP_SIGN_TYPE_ID: f32 = 17.0;
pub const CROSSWALK_TYPE_ID: f32 = 18.0;
pub const SPEED_BUMP_TYPE_ID: f32 = 19.0;
/// Not in MTR (its preprocessing predates driveways); used only when `include_driveways` is set.
pub const DRIVEWAY_TYPE_ID: f32 = 20.0;

/// Every map feature's points in file order (MTR's `all_polylines`), `P x 7`, row-major.
pub fn all_polylines(
    scenario: &Scenario,
    include_driveways: bool,
) -> Result<Vec<[f32; RAW_POINT_DIM]>, FeatureError> {
    let mut out = Vec::new();
    for f in &scenario.map_features {
        let Some(kind) = &f.kind else { continue };
        let (pts, ty): (&[MapPoint], f32) = match kind {
            MapFeatureKind::Lane(l) => (&l.polyline, lane_type_id(l.lane_type)),
            MapFeatureKind::RoadLine {
                line_type,
                polyline,
            } => (polyline, road_line_type_id(*line_type)),
            MapFeatureKind::RoadEdge {
                edge_type,
                polyline,
            } => (polyline, road_edge_type_id(*edge_type)),
            MapFeatureKind::StopSign { position, .. } => {
                check_finite(scenario, f.id, std::slice::from_ref(position))?;
                out.push([
                    position.x as f32,
                    position.y as f32,
                    position.z as f32,
                    0.0,
                    0.0,
                    0.0,
                    STOP_SIGN_TYPE_ID,
                ]);
                continue;
            }
            MapFeatureKind::Crosswalk { polygon } => (polygon, CROSSWALK_TYPE_ID),
            MapFeatureKind::SpeedBump { polygon } => (polygon, SPEED_BUMP_TYPE_ID),
            MapFeatureKind::Driveway { polygon } => {
                if !include_driveways {
                    continue;
                }
                (polygon, DRIVEWAY_TYPE_ID)
            }
        };
        check_finite(scenario, f.id, pts)?;
        for (i, p) in pts.iter().enumerate() {
            // dir = normalize(p_i - p_{i-1}) in f64 with the norm clamped at 1e-6; the first diff is 0.
            let q = if i == 0 { p } else { &pts[i - 1] };
            let (dx, dy, dz) = (p.x - q.x, p.y - q.y, p.z - q.z);
            let n = (dx * dx + dy * dy + dz * dz).sqrt().max(1e-6);
            out.push([
                p.x as f32,
                p.y as f32,
                p.z as f32,
                (dx / n) as f32,
                (dy / n) as f32,
                (dz / n) as f32,
                ty,
            ]);
        }
    }
    Ok(out)
}

fn check_finite(
    scenario: &Scenario,
    feature_id: i64,
    pts: &[MapPoint],
) -> Result<(), FeatureError> {
    match pts
        .iter()
        .position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
    {
        Some(index) => Err(FeatureError::NonFiniteMap {
            scenario: scenario.scenario_id.clone(),
            feature_id,
            index,
        }),
        None => Ok(()),
    }
}

/// Fixed-size polylines: `num x points x dim` values with a `num x points` validity mask (row-major).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PolylineSet {
    pub num: usize,
    pub points: usize,
    pub dim: usize,
    pub data: Vec<f32>,
    pub mask: Vec<bool>,
}

impl PolylineSet {
    pub fn polyline(&self, i: usize) -> &[f32] {
        let n = self.points * self.dim;
        &self.data[i * n..(i + 1) * n]
    }
    pub fn polyline_mask(&self, i: usize) -> &[bool] {
        &self.mask[i * self.points..(i + 1) * self.points]
    }
    pub fn valid_count(&self, i: usize) -> usize {
        self.polyline_mask(i).iter().filter(|&&m| m).count()
    }
}

/// MTR's `generate_batch_polylines_from_map`: subsample by `interval`, break at xy gaps `> break_dist`,
/// chunk into `points_per_polyline`, zero-pad the last chunk of each piece.
pub fn split_polylines(
    raw: &[[f32; RAW_POINT_DIM]],
    interval: usize,
    break_dist: f32,
    points_per_polyline: usize,
) -> PolylineSet {
    let interval = interval.max(1);
    let sampled: Vec<&[f32; RAW_POINT_DIM]> = raw.iter().step_by(interval).collect();
    let mut set = PolylineSet {
        num: 0,
        points: points_per_polyline,
        dim: RAW_POINT_DIM,
        ..Default::default()
    };
    let mut piece_start = 0;
    let push_piece = |set: &mut PolylineSet, piece: &[&[f32; RAW_POINT_DIM]]| {
        for chunk in piece.chunks(points_per_polyline) {
            for p in chunk {
                set.data.extend_from_slice(&p[..]);
                set.mask.push(true);
            }
            for _ in chunk.len()..points_per_polyline {
                set.data.extend_from_slice(&[0.0; RAW_POINT_DIM]);
                set.mask.push(false);
            }
            set.num += 1;
        }
    };
    for i in 1..sampled.len() {
        let (a, b) = (sampled[i], sampled[i - 1]);
        let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
        if (dx * dx + dy * dy).sqrt() > break_dist {
            push_piece(&mut set, &sampled[piece_start..i]);
            piece_start = i;
        }
    }
    if piece_start < sampled.len() {
        push_piece(&mut set, &sampled[piece_start..]);
    }
    set
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(x: f32, y: f32) -> [f32; RAW_POINT_DIM] {
        [x, y, 0.0, 1.0, 0.0, 0.0, 2.0]
    }

    #[test]
    fn splits_at_gaps_over_one_metre_and_chunks_by_twenty() {
        // 45 points at 0.5 m spacing, a 1.5 m gap, 3 points, then a gap of exactly 1.0 m (no break).
        let mut raw: Vec<_> = (0..45).map(|i| pt(i as f32 * 0.5, 0.0)).collect();
        let x0 = 22.0 + 1.5;
        raw.extend((0..3).map(|i| pt(x0 + i as f32 * 0.5, 0.0)));
        raw.push(pt(x0 + 1.0 + 1.0, 0.0));
        let set = split_polylines(&raw, 1, 1.0, 20);
        // piece 1: 45 points -> chunks of 20, 20, 5; piece 2: 4 points (the 1.0 m step does not break).
        assert_eq!(set.num, 4);
        let counts: Vec<usize> = (0..set.num).map(|i| set.valid_count(i)).collect();
        assert_eq!(counts, vec![20, 20, 5, 4]);
        assert_eq!(set.polyline(1)[0], 10.0); // chunk 2 starts at point 20 = 10 m
        assert_eq!(set.polyline(3)[0], x0);
        // padding is zero
        assert!(set.polyline(2)[5 * RAW_POINT_DIM..]
            .iter()
            .all(|&v| v == 0.0));
    }

    #[test]
    fn subsampling_interval() {
        let raw: Vec<_> = (0..10).map(|i| pt(i as f32 * 0.4, 0.0)).collect();
        let set = split_polylines(&raw, 2, 1.0, 20);
        assert_eq!(set.num, 1);
        assert_eq!(set.valid_count(0), 5);
        assert!((set.polyline(0)[RAW_POINT_DIM] - 0.8).abs() < 1e-6);
    }

    #[test]
    fn type_ids_follow_mtr() {
        assert_eq!(road_line_type_id(RoadLineType::BrokenSingleWhite), 6.0);
        assert_eq!(road_line_type_id(RoadLineType::PassingDoubleYellow), 13.0);
        assert_eq!(road_line_type_id(RoadLineType::Unknown), -1.0);
        assert_eq!(lane_type_id(LaneType::Undefined), -1.0);
        assert_eq!(road_edge_type_id(RoadEdgeType::Median), 16.0);
    }
}
