//! The point-mass multirotor model shared by the simulator and the simulated autopilot: full
//! speed toward a target, braking so as to stop on it, with an acceleration limit.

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
        let desired = match target {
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

#[cfg(test)]
mod tests {
    use super::*;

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
