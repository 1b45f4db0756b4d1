//! The agent-centric frame of MTR (`reference/mtr.md` 1.3): origin at the agent's current position,
//! x forward, y left.
//!
//! MTR computes in `float32` with `rotate_points_along_z(points, -heading)`: row vectors times
//! `[[cos a, sin a], [-sin a, cos a]]`, i.e. `x' = x cos a - y sin a`, `y' = x sin a + y cos a` with
//! `a = -heading`. We evaluate the same products in the same order in `f32`, so features agree with the
//! reference to rounding.

/// One center agent's frame: its position (as `f32`, like MTR's `float32` track array) and rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentFrame {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub heading: f32,
    cos_a: f32,
    sin_a: f32,
}

impl AgentFrame {
    /// Frame of an agent at `(x, y, z)` with `heading` (world frame, radians, not normalised).
    pub fn new(x: f32, y: f32, z: f32, heading: f32) -> Self {
        let a = -heading;
        Self {
            x,
            y,
            z,
            heading,
            cos_a: a.cos(),
            sin_a: a.sin(),
        }
    }

    /// Rotates a world-frame vector (velocity, direction) into the agent frame.
    #[inline]
    pub fn rotate(&self, vx: f32, vy: f32) -> (f32, f32) {
        (
            vx * self.cos_a + vy * -self.sin_a,
            vx * self.sin_a + vy * self.cos_a,
        )
    }

    /// World point to agent frame: translate (in `f32`), then rotate.
    #[inline]
    pub fn to_local(&self, x: f32, y: f32) -> (f32, f32) {
        self.rotate(x - self.x, y - self.y)
    }

    /// Agent-frame vector back to the world frame (rotate by `+heading`).
    #[inline]
    pub fn rotate_back(&self, lx: f32, ly: f32) -> (f32, f32) {
        // angle +heading: cos = cos_a, sin = -sin_a.
        (
            lx * self.cos_a + ly * self.sin_a,
            lx * -self.sin_a + ly * self.cos_a,
        )
    }

    /// Agent-frame point back to the world frame (how predictions are reported).
    #[inline]
    pub fn to_world(&self, lx: f32, ly: f32) -> (f32, f32) {
        let (x, y) = self.rotate_back(lx, ly);
        (x + self.x, y + self.y)
    }

    /// A world heading relative to the agent's (not wrapped, like MTR; sin/cos make wrapping moot).
    #[inline]
    pub fn rel_heading(&self, h: f32) -> f32 {
        h - self.heading
    }
}

/// Wraps an angle to `[-pi, pi)`.
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agent_frame_has_x_forward_y_left() {
        // Agent at (10, 5) heading north (+90 deg): a point 2 m north is 2 m ahead, a point 3 m west
        // is 3 m to the left.
        let f = AgentFrame::new(10.0, 5.0, 1.0, std::f32::consts::FRAC_PI_2);
        let (x, y) = f.to_local(10.0, 7.0);
        assert!((x - 2.0).abs() < 1e-6 && y.abs() < 1e-6, "{x} {y}");
        let (x, y) = f.to_local(7.0, 5.0);
        assert!(x.abs() < 1e-6 && (y - 3.0).abs() < 1e-6, "{x} {y}");
        let (wx, wy) = f.to_world(2.0, 3.0);
        assert!(
            (wx - 7.0).abs() < 1e-5 && (wy - 7.0).abs() < 1e-5,
            "{wx} {wy}"
        );
        assert!((f.rel_heading(std::f32::consts::PI) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    }

    #[test]
    fn wrap_angle_range() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) + std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-12);
        assert!((wrap_angle(7.0) - (7.0 - 2.0 * std::f64::consts::PI)).abs() < 1e-12);
    }
}
