//! MTR's dynamic map collection (`reference/mtr.md` section 3.4 step 2,
//! `apply_dynamic_map_collection`), as plain host kernels: the result is an index list, so there is
//! nothing to differentiate (gradients reach the predicted waypoints through the sine embedding of
//! the dynamic query center, not through the choice of polylines).
//!
//! - base set: per center agent, the `n_base` (256) valid polylines nearest to a point ahead of the
//!   agent (`(30, 0)` m in the agent frame), shared by all queries and layers;
//! - waypoint set: per query, the `n_way` (128) valid polylines with the smallest
//!   `min_t ||center - waypoint_t||` over the query's trajectory (layer 0: the intention point);
//! - merge: concatenate, sort ascending, replace every entry equal to its predecessor by `-1`
//!   (MTR's in-place dedupe; `-1` = no key). Invalid polylines are `-1`. When a sample has fewer
//!   polylines than a set size, the set is padded with `-1` (MTR's lists are shorter there; the
//!   attention is the same).

use rayon::prelude::*;

/// The `n` smallest `(dist, index)` pairs of `d` (`None` entries excluded), by distance then index.
fn smallest(d: &[Option<f32>], n: usize) -> Vec<i64> {
    let mut c: Vec<(f32, usize)> = d
        .iter()
        .enumerate()
        .filter_map(|(i, x)| x.map(|x| (x, i)))
        .collect();
    let by = |a: &(f32, usize), b: &(f32, usize)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    if c.len() > n {
        c.select_nth_unstable_by(n, by);
        c.truncate(n);
    }
    c.sort_by(by);
    let mut out: Vec<i64> = c.into_iter().map(|(_, i)| i as i64).collect();
    out.resize(n, -1);
    out
}

/// Base set `[b, n_base]`: `centers [b, nm, 2]` (agent-frame xy of each polyline), `valid [b, nm]`.
#[track_caller]
pub fn base_map_indices(
    centers: &[f32],
    valid: &[bool],
    b: usize,
    nm: usize,
    anchor: [f32; 2],
    n_base: usize,
) -> Vec<i64> {
    assert!(
        centers.len() == b * nm * 2 && valid.len() == b * nm,
        "base_map_indices: centers {} / valid {} for b {b}, nm {nm}",
        centers.len(),
        valid.len()
    );
    (0..b)
        .into_par_iter()
        .flat_map_iter(|bi| {
            let d: Vec<Option<f32>> = (0..nm)
                .map(|m| {
                    let i = bi * nm + m;
                    valid[i].then(|| {
                        let dx = centers[2 * i] - anchor[0];
                        let dy = centers[2 * i + 1] - anchor[1];
                        dx * dx + dy * dy
                    })
                })
                .collect();
            smallest(&d, n_base)
        })
        .collect()
}

/// Waypoint set `[b, k, n_way]` from `waypoints [b, k, t, 2]`.
#[track_caller]
pub fn collect_map_indices(
    centers: &[f32],
    valid: &[bool],
    b: usize,
    nm: usize,
    waypoints: &[f32],
    k: usize,
    t: usize,
    n_way: usize,
) -> Vec<i64> {
    assert!(
        centers.len() == b * nm * 2 && valid.len() == b * nm && waypoints.len() == b * k * t * 2,
        "collect_map_indices: centers {}, valid {}, waypoints {} for b {b}, nm {nm}, k {k}, t {t}",
        centers.len(),
        valid.len(),
        waypoints.len()
    );
    (0..b * k)
        .into_par_iter()
        .flat_map_iter(|bq| {
            let bi = bq / k;
            let w = &waypoints[bq * t * 2..(bq + 1) * t * 2];
            let d: Vec<Option<f32>> = (0..nm)
                .map(|m| {
                    let i = bi * nm + m;
                    valid[i].then(|| {
                        let (cx, cy) = (centers[2 * i], centers[2 * i + 1]);
                        // sqrt is monotone and correctly rounded, so the sqrt of the smallest
                        // square is exactly the smallest distance: one sqrt per polyline, not
                        // one per waypoint (71 M per full-MTR forward).
                        w.chunks_exact(2)
                            .map(|p| {
                                let (dx, dy) = (cx - p[0], cy - p[1]);
                                dx * dx + dy * dy
                            })
                            .fold(f32::INFINITY, f32::min)
                            .sqrt()
                    })
                })
                .collect();
            smallest(&d, n_way)
        })
        .collect()
}

/// The key list `[b, k, n_base + n_way]`: base (shared by the queries) then waypoint indices,
/// sorted ascending, duplicates replaced by `-1`.
#[track_caller]
pub fn merge_map_indices(
    base: &[i64],
    way: &[i64],
    b: usize,
    k: usize,
    n_base: usize,
    n_way: usize,
) -> Vec<i64> {
    assert!(
        base.len() == b * n_base && way.len() == b * k * n_way,
        "merge_map_indices: base {} / way {} for b {b}, k {k}, sets {n_base} + {n_way}",
        base.len(),
        way.len()
    );
    let n = n_base + n_way;
    let mut out = vec![-1i64; b * k * n];
    out.par_chunks_mut(n).enumerate().for_each(|(bq, row)| {
        let bi = bq / k;
        row[..n_base].copy_from_slice(&base[bi * n_base..(bi + 1) * n_base]);
        row[n_base..].copy_from_slice(&way[bq * n_way..(bq + 1) * n_way]);
        row.sort_unstable();
        // Compare with the original predecessor value, as MTR's `idx[1:][idx[1:] == idx[:-1]] = -1`.
        for i in (1..n).rev() {
            if row[i] == row[i - 1] {
                row[i] = -1;
            }
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base_picks_nearest_valid_and_pads() {
        // Polylines at x = 0, 10, 20, 30, 40 (y 0); the one at 30 is invalid.
        let centers = [0.0, 0.0, 10.0, 0.0, 20.0, 0.0, 30.0, 0.0, 40.0, 0.0];
        let valid = [true, true, true, false, true];
        let got = base_map_indices(&centers, &valid, 1, 5, [30.0, 0.0], 3);
        // Distances to 30: 30, 20, 10, -, 10 -> 2 and 4 (tie broken by index), then 1.
        assert_eq!(got, vec![2, 4, 1]);
        let got = base_map_indices(&centers, &valid, 1, 5, [30.0, 0.0], 6);
        assert_eq!(got, vec![2, 4, 1, 0, -1, -1]);
    }

    #[test]
    fn waypoints_use_min_over_time() {
        let centers = [0.0, 0.0, 10.0, 0.0, 0.0, 10.0];
        let valid = [true; 3];
        // One query whose trajectory passes (0, 9) then (10, 1): polyline 2 at distance 1,
        // polyline 1 at distance 1, polyline 0 at min(9, sqrt(101)) = 9.
        let w = [0.0, 9.0, 10.0, 1.0];
        let got = collect_map_indices(&centers, &valid, 1, 3, &w, 1, 2, 2);
        assert_eq!(got, vec![1, 2]);
    }

    #[test]
    fn merge_sorts_and_dedupes_like_mtr() {
        // base [5, 2, -1], way [2, 7]: sorted [-1, 2, 2, 5, 7] -> [-1, 2, -1, 5, 7].
        let got = merge_map_indices(&[5, 2, -1], &[2, 7], 1, 1, 3, 2);
        assert_eq!(got, vec![-1, 2, -1, 5, 7]);
        // Triplicates: [3, 3, 3] -> [3, -1, -1] (compared with original predecessors).
        let got = merge_map_indices(&[3, 3], &[3], 1, 1, 2, 1);
        assert_eq!(got, vec![3, -1, -1]);
    }
}
