//! 2-D geometry the overlap metric needs: angle helpers, oriented boxes and the area of the
//! intersection of two convex polygons (`math/{math_util.h,box2d.h,polygon2d.h}` in the reference,
//! `shared/reference/womd_metrics.md` sections 2.4 and 4).
//!
//! The intersection is Sutherland-Hodgman clipping in f64 with strict half-plane tests, so boxes that
//! only touch give area 0 and do not overlap, as upstream. Upstream uses O'Rourke's algorithm with an
//! exact-sign fallback; both agree on proper overlaps.

use std::f64::consts::PI;

/// `NormalizeAngle`: wraps to [-pi, pi) with a truncating modulo, as `WrapToRange(-pi, pi, a)`.
pub fn normalize_angle(a: f64) -> f64 {
    let range = 2.0 * PI;
    let m = (a + PI) % range; // truncating remainder, like fmod
    let m = if m < 0.0 { m + range } else { m };
    m - PI
}

/// `AverageAngle` (the 2025 version): the direction of the sum of the two unit vectors.
pub fn average_angle(a: f64, b: f64) -> f64 {
    (a.sin() + b.sin()).atan2(a.cos() + b.cos())
}

/// Rotates `(x, y)` counter-clockwise by `angle` (`Vec2d::Rotate`).
pub fn rotate(x: f64, y: f64, angle: f64) -> (f64, f64) {
    let (s, c) = angle.sin_cos();
    (x * c - y * s, x * s + y * c)
}

/// An oriented box: `length` lies along `heading`, `width` across it (`Box2d`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Box2d {
    pub center: [f64; 2],
    pub heading: f64,
    pub length: f64,
    pub width: f64,
}

impl Box2d {
    pub fn new(center: [f64; 2], heading: f64, length: f64, width: f64) -> Self {
        Self {
            center,
            heading,
            length,
            width,
        }
    }

    /// The four corners, counter-clockwise (front-right first, as `Polygon2d(Box2d)`).
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let (s, c) = self.heading.sin_cos();
        let (hl, hw) = (self.length / 2.0, self.width / 2.0);
        let (lx, ly) = (c * hl, s * hl);
        let (wx, wy) = (-s * hw, c * hw);
        let [cx, cy] = self.center;
        [
            [cx + lx - wx, cy + ly - wy],
            [cx + lx + wx, cy + ly + wy],
            [cx - lx + wx, cy - ly + wy],
            [cx - lx - wx, cy - ly - wy],
        ]
    }

    pub fn area(&self) -> f64 {
        self.length * self.width
    }
}

/// Axis-aligned bounds `[min_x, min_y, max_x, max_y]` of a point set.
fn aabb(points: &[[f64; 2]]) -> [f64; 4] {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for p in points {
        b[0] = b[0].min(p[0]);
        b[1] = b[1].min(p[1]);
        b[2] = b[2].max(p[0]);
        b[3] = b[3].max(p[1]);
    }
    b
}

/// Shoelace area of a simple polygon (positive when counter-clockwise).
pub fn polygon_area(points: &[[f64; 2]]) -> f64 {
    if points.len() < 3 {
        return 0.0;
    }
    let mut twice = 0.0;
    for i in 0..points.len() {
        let (p, q) = (points[i], points[(i + 1) % points.len()]);
        twice += p[0] * q[1] - q[0] * p[1];
    }
    twice / 2.0
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Area of the intersection of two convex polygons given counter-clockwise.
pub fn convex_intersection_area(subject: &[[f64; 2]], clip: &[[f64; 2]]) -> f64 {
    if subject.len() < 3 || clip.len() < 3 {
        return 0.0;
    }
    let (a, b) = (aabb(subject), aabb(clip));
    // The AABB prefilter (`MaybeHasIntersectionWith`).
    if a[2] <= b[0] || b[2] <= a[0] || a[3] <= b[1] || b[3] <= a[1] {
        return 0.0;
    }
    let mut poly: Vec<[f64; 2]> = subject.to_vec();
    for i in 0..clip.len() {
        if poly.is_empty() {
            return 0.0;
        }
        let (e0, e1) = (clip[i], clip[(i + 1) % clip.len()]);
        let input = std::mem::take(&mut poly);
        for j in 0..input.len() {
            let (s, e) = (input[j], input[(j + 1) % input.len()]);
            let (ds, de) = (cross(e0, e1, s), cross(e0, e1, e));
            let (s_in, e_in) = (ds > 0.0, de > 0.0);
            if s_in {
                poly.push(s);
            }
            if s_in != e_in && (ds - de) != 0.0 {
                let t = ds / (ds - de);
                poly.push([s[0] + t * (e[0] - s[0]), s[1] + t * (e[1] - s[1])]);
            }
        }
    }
    polygon_area(&poly).max(0.0)
}

/// Whether two boxes overlap with positive area (`MaybeHasIntersectionWith` and
/// `ComputeIntersectionArea > 0`). Boxes with a zero dimension never overlap.
pub fn boxes_overlap(a: &Box2d, b: &Box2d) -> bool {
    if a.area() <= 0.0 || b.area() <= 0.0 {
        return false;
    }
    convex_intersection_area(&a.corners(), &b.corners()) > 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalize_angle_range() {
        assert!((normalize_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((normalize_angle(PI) + PI).abs() < 1e-12, "pi maps to -pi");
        assert!((normalize_angle(-PI) + PI).abs() < 1e-12);
        assert!((normalize_angle(7.83) - (7.83 - 2.0 * PI)).abs() < 1e-12);
        assert!((normalize_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn unit_squares() {
        let a = Box2d::new([0.0, 0.0], 0.0, 2.0, 2.0);
        let half = Box2d::new([1.0, 0.0], 0.0, 2.0, 2.0);
        assert!((convex_intersection_area(&a.corners(), &half.corners()) - 2.0).abs() < 1e-12);
        let touching = Box2d::new([2.0, 0.0], 0.0, 2.0, 2.0);
        assert_eq!(
            convex_intersection_area(&a.corners(), &touching.corners()),
            0.0
        );
        assert!(!boxes_overlap(&a, &touching));
        // A 45-degree box of side sqrt(2)*2 around the same centre contains the inscribed square's
        // corners at distance 2 along the axes: the intersection is the octagon of area 8(sqrt2-1).
        let rot = Box2d::new([0.0, 0.0], PI / 4.0, 2.0, 2.0);
        let area = convex_intersection_area(&a.corners(), &rot.corners());
        assert!((area - 8.0 * (2f64.sqrt() - 1.0)).abs() < 1e-12, "{area}");
        let zero = Box2d::new([0.0, 0.0], 0.0, 0.0, 0.0);
        assert!(!boxes_overlap(&a, &zero));
    }
}
