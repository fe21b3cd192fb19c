//! Local-frame geometry: metres east (x) and north (y), compass bearings (0 = north, clockwise).

use serde::{Deserialize, Serialize};
use std::ops::{Add, Mul, Sub};

/// A point or a displacement in the local frame: x east, y north, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vec2 {
    pub x: f64,
    pub y: f64,
}

impl Vec2 {
    pub const ZERO: Vec2 = Vec2 { x: 0.0, y: 0.0 };

    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    pub fn length(self) -> f64 {
        self.x.hypot(self.y)
    }

    pub fn distance(self, other: Vec2) -> f64 {
        (self - other).length()
    }

    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }

    /// Unit vector of a compass bearing in degrees (0 = north, 90 = east).
    pub fn from_bearing_deg(bearing_deg: f64) -> Self {
        let (sin, cos) = bearing_deg.to_radians().sin_cos();
        Self { x: sin, y: cos }
    }

    /// Compass bearing of this displacement in degrees, in [0, 360).
    pub fn bearing_deg(self) -> f64 {
        normalize_bearing_deg(self.x.atan2(self.y).to_degrees())
    }

    /// Moves from `self` toward `target` by at most `step` metres.
    pub fn step_toward(self, target: Vec2, step: f64) -> Vec2 {
        let delta = target - self;
        let distance = delta.length();
        if distance <= step || distance == 0.0 {
            target
        } else {
            self + delta * (step / distance)
        }
    }
}

impl Add for Vec2 {
    type Output = Vec2;
    fn add(self, rhs: Vec2) -> Vec2 {
        Vec2::new(self.x + rhs.x, self.y + rhs.y)
    }
}

impl Sub for Vec2 {
    type Output = Vec2;
    fn sub(self, rhs: Vec2) -> Vec2 {
        Vec2::new(self.x - rhs.x, self.y - rhs.y)
    }
}

impl Mul<f64> for Vec2 {
    type Output = Vec2;
    fn mul(self, k: f64) -> Vec2 {
        Vec2::new(self.x * k, self.y * k)
    }
}

/// A bearing folded into [0, 360).
pub fn normalize_bearing_deg(bearing_deg: f64) -> f64 {
    let folded = bearing_deg.rem_euclid(360.0);
    // rem_euclid can round up to exactly 360.0 for tiny negative inputs.
    if folded >= 360.0 { 0.0 } else { folded }
}

/// Signed smallest difference `a - b` between two bearings, in (-180, 180].
pub fn bearing_difference_deg(a: f64, b: f64) -> f64 {
    let d = normalize_bearing_deg(a - b);
    if d > 180.0 { d - 360.0 } else { d }
}

/// Total length of a polyline.
pub fn path_length(points: impl IntoIterator<Item = Vec2>) -> f64 {
    let mut points = points.into_iter();
    let Some(mut previous) = points.next() else {
        return 0.0;
    };
    let mut total = 0.0;
    for point in points {
        total += previous.distance(point);
        previous = point;
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bearings_follow_the_compass() {
        assert!((Vec2::new(0.0, 1.0).bearing_deg() - 0.0).abs() < 1e-9);
        assert!((Vec2::new(1.0, 0.0).bearing_deg() - 90.0).abs() < 1e-9);
        assert!((Vec2::new(0.0, -1.0).bearing_deg() - 180.0).abs() < 1e-9);
        assert!((Vec2::new(-1.0, 0.0).bearing_deg() - 270.0).abs() < 1e-9);
        let east = Vec2::from_bearing_deg(90.0);
        assert!((east.x - 1.0).abs() < 1e-12 && east.y.abs() < 1e-12);
    }

    #[test]
    fn bearing_normalisation_and_difference() {
        assert_eq!(normalize_bearing_deg(-90.0), 270.0);
        assert_eq!(normalize_bearing_deg(720.0), 0.0);
        assert!(normalize_bearing_deg(-1e-300) < 360.0);
        assert!((bearing_difference_deg(10.0, 350.0) - 20.0).abs() < 1e-9);
        assert!((bearing_difference_deg(350.0, 10.0) + 20.0).abs() < 1e-9);
    }

    #[test]
    fn step_toward_never_overshoots() {
        let a = Vec2::new(0.0, 0.0);
        let b = Vec2::new(3.0, 4.0);
        assert_eq!(a.step_toward(b, 10.0), b);
        let half = a.step_toward(b, 2.5);
        assert!((half.x - 1.5).abs() < 1e-12 && (half.y - 2.0).abs() < 1e-12);
        assert_eq!(path_length([a, b, a]), 10.0);
    }
}
