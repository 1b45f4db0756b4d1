//! 2-D geometry for the synthetic world: vectors, arc-length parametrised polylines, cubic Bézier
//! curves and segment intersection.

use std::ops::{Add, Mul, Neg, Sub};

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct V2 {
    pub x: f64,
    pub y: f64,
}

pub const fn v2(x: f64, y: f64) -> V2 {
    V2 { x, y }
}

impl Add for V2 {
    type Output = V2;
    fn add(self, o: V2) -> V2 {
        v2(self.x + o.x, self.y + o.y)
    }
}
impl Sub for V2 {
    type Output = V2;
    fn sub(self, o: V2) -> V2 {
        v2(self.x - o.x, self.y - o.y)
    }
}
impl Mul<f64> for V2 {
    type Output = V2;
    fn mul(self, k: f64) -> V2 {
        v2(self.x * k, self.y * k)
    }
}
impl Neg for V2 {
    type Output = V2;
    fn neg(self) -> V2 {
        v2(-self.x, -self.y)
    }
}

impl V2 {
    pub fn dot(self, o: V2) -> f64 {
        self.x * o.x + self.y * o.y
    }
    pub fn cross(self, o: V2) -> f64 {
        self.x * o.y - self.y * o.x
    }
    pub fn norm(self) -> f64 {
        self.x.hypot(self.y)
    }
    pub fn normalized(self) -> V2 {
        let n = self.norm();
        if n > 0.0 {
            self * (1.0 / n)
        } else {
            v2(1.0, 0.0)
        }
    }
    /// Rotated by +90 degrees (the left normal of a direction).
    pub fn perp(self) -> V2 {
        v2(-self.y, self.x)
    }
    pub fn angle(self) -> f64 {
        self.y.atan2(self.x)
    }
    pub fn from_angle(a: f64) -> V2 {
        v2(a.cos(), a.sin())
    }
    pub fn rotate(self, a: f64) -> V2 {
        let (s, c) = a.sin_cos();
        v2(c * self.x - s * self.y, s * self.x + c * self.y)
    }
}

/// Wraps an angle to [-pi, pi).
pub fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI
}

/// A polyline with cumulative arc length, queried by arc length `s`.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    pub pts: Vec<V2>,
    /// Cumulative arc length at each point (`s[0] == 0`).
    pub s: Vec<f64>,
}

impl Path {
    pub fn new(pts: Vec<V2>) -> Self {
        let mut s = Vec::with_capacity(pts.len());
        let mut acc = 0.0;
        for (i, p) in pts.iter().enumerate() {
            if i > 0 {
                acc += (*p - pts[i - 1]).norm();
            }
            s.push(acc);
        }
        Self { pts, s }
    }

    pub fn length(&self) -> f64 {
        *self.s.last().unwrap_or(&0.0)
    }

    /// Index i of the segment [i, i+1] containing arc length s (clamped).
    fn segment(&self, s: f64) -> usize {
        let n = self.pts.len();
        if n < 2 {
            return 0;
        }
        match self.s.binary_search_by(|x| x.total_cmp(&s)) {
            Ok(i) => i.min(n - 2),
            Err(i) => i.saturating_sub(1).min(n - 2),
        }
    }

    /// Point at arc length s (clamped to the ends; extrapolated linearly beyond them).
    pub fn point_at(&self, s: f64) -> V2 {
        if self.pts.len() < 2 {
            return self.pts.first().copied().unwrap_or_default();
        }
        let i = self.segment(s);
        let (a, b) = (self.pts[i], self.pts[i + 1]);
        let len = self.s[i + 1] - self.s[i];
        let t = if len > 0.0 {
            (s - self.s[i]) / len
        } else {
            0.0
        };
        a + (b - a) * t
    }

    /// Unit tangent at arc length s, interpolated between segment directions for smoothness.
    pub fn tangent_at(&self, s: f64) -> V2 {
        let n = self.pts.len();
        if n < 2 {
            return v2(1.0, 0.0);
        }
        let i = self.segment(s);
        let d = (self.pts[i + 1] - self.pts[i]).normalized();
        // Blend with the neighbouring segment's direction near the segment ends.
        let mid = 0.5 * (self.s[i] + self.s[i + 1]);
        let (j, w) = if s < mid && i > 0 {
            let half = 0.5 * (self.s[i + 1] - self.s[i]);
            (i - 1, 0.5 * (mid - s) / half.max(1e-9))
        } else if s >= mid && i + 2 < n {
            let half = 0.5 * (self.s[i + 1] - self.s[i]);
            (i + 1, 0.5 * (s - mid) / half.max(1e-9))
        } else {
            return d;
        };
        let e = (self.pts[j + 1] - self.pts[j]).normalized();
        (d * (1.0 - w.min(0.5)) + e * w.min(0.5)).normalized()
    }

    pub fn heading_at(&self, s: f64) -> f64 {
        self.tangent_at(s).angle()
    }

    /// The same curve resampled at (nearly) uniform spacing `step`, keeping both end points.
    pub fn resampled(&self, step: f64) -> Path {
        let len = self.length();
        let n = ((len / step).round() as usize).max(1);
        let pts = (0..=n)
            .map(|k| self.point_at(len * k as f64 / n as f64))
            .collect();
        Path::new(pts)
    }

    /// Largest curvature (1/m) estimated from consecutive segment turns.
    pub fn max_curvature(&self) -> f64 {
        let mut k: f64 = 0.0;
        for i in 1..self.pts.len().saturating_sub(1) {
            let a = self.pts[i] - self.pts[i - 1];
            let b = self.pts[i + 1] - self.pts[i];
            let ds = 0.5 * (a.norm() + b.norm());
            if ds > 1e-9 {
                let turn = a.cross(b).atan2(a.dot(b)).abs();
                k = k.max(turn / ds);
            }
        }
        k
    }

    /// Whether any segment of `self` properly intersects any segment of `other`.
    pub fn crosses(&self, other: &Path) -> bool {
        let bb = |p: &Path| {
            p.pts.iter().fold(
                (f64::MAX, f64::MAX, f64::MIN, f64::MIN),
                |(a, b, c, d), q| (a.min(q.x), b.min(q.y), c.max(q.x), d.max(q.y)),
            )
        };
        let (a, b) = (bb(self), bb(other));
        if a.2 < b.0 || b.2 < a.0 || a.3 < b.1 || b.3 < a.1 {
            return false;
        }
        for i in 0..self.pts.len().saturating_sub(1) {
            for j in 0..other.pts.len().saturating_sub(1) {
                if segments_intersect(self.pts[i], self.pts[i + 1], other.pts[j], other.pts[j + 1])
                {
                    return true;
                }
            }
        }
        false
    }

    /// Distance from p to the polyline.
    pub fn distance_to(&self, p: V2) -> f64 {
        let mut best = f64::MAX;
        for w in self.pts.windows(2) {
            best = best.min(point_segment_distance(p, w[0], w[1]));
        }
        if self.pts.len() == 1 {
            best = (p - self.pts[0]).norm();
        }
        best
    }
}

pub fn point_segment_distance(p: V2, a: V2, b: V2) -> f64 {
    let ab = b - a;
    let l2 = ab.dot(ab);
    let t = if l2 > 0.0 {
        ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}

/// Proper intersection of segments ab and cd (touching at end points does not count).
pub fn segments_intersect(a: V2, b: V2, c: V2, d: V2) -> bool {
    let d1 = (b - a).cross(c - a);
    let d2 = (b - a).cross(d - a);
    let d3 = (d - c).cross(a - c);
    let d4 = (d - c).cross(b - c);
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

/// `n + 1` points of the cubic Bézier with control points p0..p3.
pub fn bezier(p0: V2, p1: V2, p2: V2, p3: V2, n: usize) -> Vec<V2> {
    (0..=n)
        .map(|k| {
            let t = k as f64 / n as f64;
            let u = 1.0 - t;
            p0 * (u * u * u) + p1 * (3.0 * u * u * t) + p2 * (3.0 * u * t * t) + p3 * (t * t * t)
        })
        .collect()
}

/// A smooth curve from `a` leaving along unit tangent `ta` to `b` arriving along unit tangent `tb`
/// (a quarter circle for perpendicular tangents, a line for collinear ones).
pub fn smooth_connect(a: V2, ta: V2, b: V2, tb: V2) -> Vec<V2> {
    let chord = (b - a).norm();
    // 0.39 * chord = 0.5523 R for a quarter circle of radius R (chord R*sqrt(2)); 1/3 for a line.
    let k = if ta.dot(tb) > 0.99 {
        chord / 3.0
    } else {
        0.39 * chord
    };
    bezier(a, a + ta * k, b - tb * k, b, 48)
}

/// The polyline with each interior corner replaced by a smooth arc starting up to `r` before it.
pub fn rounded(pts: &[V2], r: f64) -> Vec<V2> {
    if pts.len() < 3 {
        return pts.to_vec();
    }
    let mut out = vec![pts[0]];
    for i in 1..pts.len() - 1 {
        let (a, p, b) = (pts[i - 1], pts[i], pts[i + 1]);
        let (din, dout) = ((p - a).normalized(), (b - p).normalized());
        let rr = r.min(0.45 * (p - a).norm()).min(0.45 * (b - p).norm());
        if din.dot(dout) > 0.999 || rr < 1e-3 {
            out.push(p);
            continue;
        }
        out.extend(smooth_connect(p - din * rr, din, p + dout * rr, dout));
    }
    out.push(pts[pts.len() - 1]);
    out
}

/// Point in polygon (even-odd rule).
pub fn in_polygon(p: V2, poly: &[V2]) -> bool {
    let mut inside = false;
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
            if p.x < x {
                inside = !inside;
            }
        }
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_queries() {
        let p = Path::new(vec![v2(0.0, 0.0), v2(10.0, 0.0), v2(10.0, 10.0)]);
        assert_eq!(p.length(), 20.0);
        assert_eq!(p.point_at(15.0), v2(10.0, 5.0));
        assert!((p.heading_at(2.0)).abs() < 1e-12);
        let r = p.resampled(0.5);
        assert_eq!(r.pts.len(), 41);
        let q = Path::new(vec![v2(5.0, -1.0), v2(5.0, 1.0)]);
        assert!(p.crosses(&q));
        let arc = Path::new(smooth_connect(
            v2(0.0, 0.0),
            v2(1.0, 0.0),
            v2(10.0, 10.0),
            v2(0.0, 1.0),
        ));
        // A quarter circle of radius 10: curvature close to 0.1 (Bezier approximation within ~10 %).
        let k = arc.max_curvature();
        assert!((0.09..0.12).contains(&k), "{k}");
        assert!(in_polygon(
            v2(0.5, 0.5),
            &[v2(0.0, 0.0), v2(1.0, 0.0), v2(1.0, 1.0), v2(0.0, 1.0)]
        ));
        assert!((wrap_angle(3.0 * std::f64::consts::PI) + std::f64::consts::PI).abs() < 1e-12);
    }
}
