//! Seeded k-means over 2-D points: k-means++ initialisation, then Lloyd iterations until no assignment
//! changes (or `max_iter`). Used for MTR/PTR intention points (MTR's clustering script is unreleased,
//! `reference/mtr.md` 3.3, so this is our choice: standard k-means++ with squared Euclidean distance).

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

#[derive(Debug, Clone, PartialEq)]
pub struct KMeansResult {
    pub centers: Vec<[f64; 2]>,
    pub assignment: Vec<usize>,
    pub iterations: usize,
    /// Sum of squared distances to the assigned centers.
    pub inertia: f64,
}

fn d2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// k-means with `k` centers. With fewer than `k` distinct points, the distinct points are all centers and
/// the remaining centers repeat them cyclically (a model needs exactly `k` queries). Empty input: no centers.
pub fn kmeans(points: &[[f64; 2]], k: usize, seed: u64, max_iter: usize) -> KMeansResult {
    let n = points.len();
    if n == 0 || k == 0 {
        return KMeansResult {
            centers: vec![],
            assignment: vec![0; n],
            iterations: 0,
            inertia: 0.0,
        };
    }
    let mut rng = StdRng::seed_from_u64(seed);
    let mut distinct: Vec<[f64; 2]> = Vec::new();
    for p in points {
        if !distinct.contains(p) {
            distinct.push(*p);
            if distinct.len() > k {
                break;
            }
        }
    }
    let mut centers: Vec<[f64; 2]>;
    if distinct.len() <= k {
        centers = (0..k).map(|i| distinct[i % distinct.len()]).collect();
    } else {
        // k-means++: first uniformly, then proportional to the squared distance to the nearest center.
        centers = Vec::with_capacity(k);
        centers.push(points[rng.random_range(0..n)]);
        let mut best: Vec<f64> = points.iter().map(|p| d2(*p, centers[0])).collect();
        while centers.len() < k {
            let total: f64 = best.iter().sum();
            let next = if total <= 0.0 {
                rng.random_range(0..n)
            } else {
                let mut r = rng.random::<f64>() * total;
                let mut idx = n - 1;
                for (i, &b) in best.iter().enumerate() {
                    if r < b {
                        idx = i;
                        break;
                    }
                    r -= b;
                }
                idx
            };
            let c = points[next];
            centers.push(c);
            for (b, p) in best.iter_mut().zip(points) {
                *b = b.min(d2(*p, c));
            }
        }
    }
    let assign = |centers: &[[f64; 2]], p: [f64; 2]| -> usize {
        let mut bi = 0;
        let mut bd = f64::INFINITY;
        for (i, c) in centers.iter().enumerate() {
            let d = d2(p, *c);
            if d < bd {
                bd = d;
                bi = i;
            }
        }
        bi
    };
    let mut assignment: Vec<usize> = points.iter().map(|p| assign(&centers, *p)).collect();
    let mut iterations = 0;
    while iterations < max_iter {
        iterations += 1;
        let mut sum = vec![[0.0f64; 2]; k];
        let mut cnt = vec![0usize; k];
        for (p, &a) in points.iter().zip(&assignment) {
            sum[a][0] += p[0];
            sum[a][1] += p[1];
            cnt[a] += 1;
        }
        for i in 0..k {
            if cnt[i] > 0 {
                centers[i] = [sum[i][0] / cnt[i] as f64, sum[i][1] / cnt[i] as f64];
            }
        }
        let new: Vec<usize> = points.iter().map(|p| assign(&centers, *p)).collect();
        if new == assignment {
            break;
        }
        assignment = new;
    }
    let inertia = points
        .iter()
        .zip(&assignment)
        .map(|(p, &a)| d2(*p, centers[a]))
        .sum();
    KMeansResult {
        centers,
        assignment,
        iterations,
        inertia,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_well_separated_clusters_and_is_seeded() {
        let mut pts = Vec::new();
        let blobs = [[0.0, 0.0], [50.0, 0.0], [0.0, 40.0]];
        let mut rng = StdRng::seed_from_u64(3);
        for b in blobs {
            for _ in 0..100 {
                pts.push([
                    b[0] + rng.random::<f64>() - 0.5,
                    b[1] + rng.random::<f64>() - 0.5,
                ]);
            }
        }
        let r = kmeans(&pts, 3, 7, 100);
        for b in blobs {
            assert!(
                r.centers.iter().any(|c| d2(*c, b) < 0.05),
                "{:?}",
                r.centers
            );
        }
        assert_eq!(kmeans(&pts, 3, 7, 100), r);
        assert!(r.inertia < 300.0 * 0.2);
    }

    #[test]
    fn fewer_points_than_k() {
        let r = kmeans(&[[1.0, 2.0], [1.0, 2.0], [3.0, 4.0]], 4, 0, 10);
        assert_eq!(
            r.centers,
            vec![[1.0, 2.0], [3.0, 4.0], [1.0, 2.0], [3.0, 4.0]]
        );
        assert!(kmeans(&[], 4, 0, 10).centers.is_empty());
    }
}
