//! The point-mass multirotor model shared by the simulator and the simulated autopilot: full
//! speed toward a target, braking so as to stop on it, with an acceleration limit; a velocity
//! feed-forward carries it through the target instead. And the speed a path may pass a
//! waypoint at where it turns.

use crate::geo::Vec2;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointMass {
    pub position: Vec2,
    pub velocity: Vec2,
    pub max_speed: f64,
    pub max_accel: f64,
}

impl PointMass {
    pub fn new(position: Vec2, max_speed: f64, max_accel: f64) -> Self {
        Self {
            position,
            velocity: Vec2::ZERO,
            max_speed,
            max_accel,
        }
    }

    /// Advances `dt` seconds toward `target` (braking to a hover without one); returns the
    /// distance flown.
    pub fn step(&mut self, target: Option<Vec2>, dt: f64) -> f64 {
        self.step_following(target, Vec2::ZERO, dt)
    }

    /// As [`PointMass::step`], with a velocity feed-forward added to the braking profile (as
    /// a position controller adds it to its position loop): it passes the target at about
    /// that velocity instead of stopping on it.
    pub fn step_following(&mut self, target: Option<Vec2>, feed_forward: Vec2, dt: f64) -> f64 {
        let braking = match target {
            Some(target) => {
                let offset = target - self.position;
                let distance = offset.length();
                if distance < 1e-9 {
                    Vec2::ZERO
                } else {
                    let speed = self.max_speed.min((2.0 * self.max_accel * distance).sqrt());
                    offset * (speed / distance)
                }
            }
            None => Vec2::ZERO,
        };
        let desired = braking + feed_forward;
        let desired = if desired.length() > self.max_speed {
            desired * (self.max_speed / desired.length())
        } else {
            desired
        };
        let change = desired - self.velocity;
        let limit = self.max_accel * dt;
        let change = if change.length() > limit {
            change * (limit / change.length())
        } else {
            change
        };
        self.velocity = self.velocity + change;
        let before = self.position;
        self.position = self.position + self.velocity * dt;
        before.distance(self.position)
    }
}

/// The speed to pass a waypoint at where the path turns by `turn_rad` (0 straight on, pi
/// back): a circular turn at lateral acceleration `accel` that keeps within `tolerance` metres
/// of the waypoint, and never more than `cruise`.
pub fn corner_speed(turn_rad: f64, cruise: f64, accel: f64, tolerance: f64) -> f64 {
    let half = (turn_rad.abs() / 2.0).min(std::f64::consts::FRAC_PI_2);
    // The arc tangent to both legs comes within r (1 / cos(half) - 1) of the corner.
    let bulge = 1.0 / half.cos() - 1.0;
    if !(bulge.is_finite() && bulge > 0.0) {
        return if half < 1e-6 { cruise } else { 0.0 };
    }
    let radius = tolerance.max(0.0) / bulge;
    (accel.max(0.0) * radius).sqrt().min(cruise)
}

/// The angle a path turns by at `via`, going from `from` to `via` to `to`: 0 straight on, pi
/// back the way it came.
pub fn turn_angle(from: Vec2, via: Vec2, to: Vec2) -> f64 {
    let (a, b) = (via - from, to - via);
    let cross = a.x * b.y - a.y * b.x;
    let dot = a.x * b.x + a.y * b.y;
    cross.atan2(dot).abs()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_on_is_cruise_a_reversal_is_a_stop_a_right_angle_between() {
        use std::f64::consts::{FRAC_PI_2, PI};
        assert_eq!(corner_speed(0.0, 12.0, 2.5, 3.0), 12.0);
        assert!(corner_speed(PI, 12.0, 2.5, 3.0) < 1e-6);
        // r = 3 / (sqrt 2 - 1) = 7.24 m; sqrt(2.5 * 7.24) = 4.25 m/s.
        assert!((corner_speed(FRAC_PI_2, 12.0, 2.5, 3.0) - 4.255).abs() < 0.01);
        let o = Vec2::ZERO;
        assert!(turn_angle(o, Vec2::new(1.0, 0.0), Vec2::new(2.0, 0.0)).abs() < 1e-12);
        assert!(
            (turn_angle(o, Vec2::new(1.0, 0.0), Vec2::new(1.0, -1.0)) - FRAC_PI_2).abs() < 1e-12
        );
        assert!((turn_angle(o, Vec2::new(1.0, 0.0), o) - PI).abs() < 1e-12);
    }

    #[test]
    fn a_feed_forward_carries_it_through_the_target() {
        let mut body = PointMass::new(Vec2::ZERO, 12.0, 3.0);
        body.velocity = Vec2::new(12.0, 0.0);
        let target = Vec2::new(50.0, 0.0);
        let mut at_target = None;
        for _ in 0..100 {
            body.step_following(Some(target), Vec2::new(12.0, 0.0), 0.05);
            if at_target.is_none() && body.position.x >= target.x {
                at_target = Some(body.velocity.x);
            }
        }
        assert_eq!(at_target, Some(12.0), "never braked");
        let mut braking = PointMass::new(Vec2::ZERO, 12.0, 3.0);
        braking.velocity = Vec2::new(12.0, 0.0);
        for _ in 0..100 {
            braking.step(Some(target), 0.05);
        }
        assert!(braking.position.x <= target.x + 0.5 && braking.velocity.x < 12.0);
    }

    #[test]
    fn accelerates_cruises_and_stops_on_target() {
        let mut body = PointMass::new(Vec2::ZERO, 12.0, 3.0);
        for _ in 0..10 {
            body.step(Some(Vec2::new(500.0, 0.0)), 0.1);
        }
        // 3 m/s^2 for 1 s: 3 m/s, 1.65 m flown with this forward-Euler step.
        assert!((body.velocity.x - 3.0).abs() < 1e-9);
        assert!((body.position.x - 1.65).abs() < 1e-9, "{:?}", body.position);
        for _ in 0..100 {
            body.step(Some(Vec2::new(500.0, 0.0)), 0.1);
        }
        assert!((body.velocity.x - 12.0).abs() < 1e-9);
        for _ in 0..600 {
            body.step(Some(Vec2::new(500.0, 0.0)), 0.1);
        }
        assert!(body.position.distance(Vec2::new(500.0, 0.0)) < 0.5);
        assert!(body.velocity.length() < 1.0);
    }

    #[test]
    fn without_a_target_it_brakes_to_a_hover() {
        let mut body = PointMass::new(Vec2::ZERO, 12.0, 3.0);
        body.velocity = Vec2::new(6.0, 0.0);
        for _ in 0..30 {
            body.step(None, 0.1);
        }
        assert!(body.velocity.length() < 1e-9);
    }
}
