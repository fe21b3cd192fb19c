//! The simulated world: a survivor, observers and a point-mass UAV with a downward camera.

use crate::scenario::{Motion, Scenario};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use sarpilot_core::area::Area;
use sarpilot_core::geo::{Vec2, normalize_bearing_deg};
use sarpilot_core::planner::Sighting;

/// The survivor: moves on a heading (with optional heading noise) or toward a goal, and stops
/// at the area's edge.
#[derive(Debug, Clone)]
pub struct Survivor {
    pub position: Vec2,
    pub heading_deg: f64,
    speed_mps: f64,
    motion: Motion,
    heading_noise_deg: f64,
    goal: Option<Vec2>,
    stopped: bool,
}

impl Survivor {
    pub fn new(scenario: &Scenario, start: Vec2, heading_deg: f64) -> Self {
        let s = &scenario.survivor;
        let goal = s.goal_m.map(|g| Vec2::new(g[0], g[1]));
        Self::moving(
            start,
            heading_deg,
            s.speed_mps,
            s.motion,
            s.heading_noise_deg,
            goal,
        )
    }

    /// A survivor with its motion given directly (the daemon's virtual survivor).
    pub fn moving(
        start: Vec2,
        heading_deg: f64,
        speed_mps: f64,
        motion: Motion,
        heading_noise_deg: f64,
        goal: Option<Vec2>,
    ) -> Self {
        let heading_deg = match (motion, goal) {
            (Motion::Drifting, Some(goal)) if goal != start => (goal - start).bearing_deg(),
            _ => heading_deg,
        };
        Self {
            position: start,
            heading_deg,
            speed_mps,
            motion,
            heading_noise_deg,
            goal,
            stopped: false,
        }
    }

    pub fn step(&mut self, area: &Area, dt: f64, rng: &mut impl Rng) {
        if self.stopped {
            return;
        }
        if self.motion == Motion::Wandering && self.heading_noise_deg > 0.0 {
            let turn: f64 = rng.sample(rand_distr::StandardNormal);
            self.heading_deg =
                normalize_bearing_deg(self.heading_deg + turn * self.heading_noise_deg * dt.sqrt());
        }
        let step = self.speed_mps * dt;
        let next = match (self.motion, self.goal) {
            (Motion::Drifting, Some(goal)) => {
                let next = self.position.step_toward(goal, step);
                if next == goal {
                    self.stopped = true;
                }
                next
            }
            _ => self.position + Vec2::from_bearing_deg(self.heading_deg) * step,
        };
        if area.distance_outside(next) > 0.0 {
            // The paper's survivor stops at the edge of the environment.
            self.position = area.clamp(next);
            self.stopped = true;
        } else if area.no_fly_zone_at(next).is_some()
            && area.no_fly_zone_at(self.position).is_none()
        {
            // Nor do they walk into what the team fenced off (a mast, a river's deep channel).
            self.stopped = true;
        } else {
            self.position = next;
        }
    }
}

/// An on-ground observer watching a circle; reports each survivor once, when first seen.
#[derive(Debug, Clone)]
pub struct Observer {
    pub position: Vec2,
    pub radius_m: f64,
    /// Which survivors (by index) this observer has reported.
    pub reported: Vec<bool>,
}

impl Observer {
    pub fn new(position: Vec2, radius_m: f64) -> Self {
        Self {
            position,
            radius_m,
            reported: Vec::new(),
        }
    }

    fn has_reported(&self, survivor: usize) -> bool {
        self.reported.get(survivor).copied().unwrap_or(false)
    }

    fn mark_reported(&mut self, survivor: usize) {
        if self.reported.len() <= survivor {
            self.reported.resize(survivor + 1, false);
        }
        self.reported[survivor] = true;
    }
}

/// A report on its way to the drone.
#[derive(Debug, Clone, Copy)]
pub struct PendingReport {
    pub observer: usize,
    /// The survivor it is about (the world's index).
    pub survivor: usize,
    pub deliver_at_s: f64,
    pub sighting: Sighting,
}

/// Reports from every observer whose circle a survivor still missing (`found[i]` false) is
/// in, with the scenario's errors.
#[allow(clippy::too_many_arguments)]
pub fn observe(
    observers: &mut [Observer],
    survivors: &[Survivor],
    found: &[bool],
    now_s: f64,
    scenario: &Scenario,
    area: &Area,
    rng: &mut impl Rng,
    out: &mut Vec<PendingReport>,
) {
    for (index, observer) in observers.iter_mut().enumerate() {
        for (which, survivor) in survivors.iter().enumerate() {
            if found.get(which).copied().unwrap_or(false) {
                continue;
            }
            observe_one(
                observer, index, survivor, which, now_s, scenario, area, rng, out,
            );
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn observe_one(
    observer: &mut Observer,
    index: usize,
    survivor: &Survivor,
    which: usize,
    now_s: f64,
    scenario: &Scenario,
    area: &Area,
    rng: &mut impl Rng,
    out: &mut Vec<PendingReport>,
) {
    let config = &scenario.observers;
    if observer.has_reported(which)
        || survivor.position.distance(observer.position) > observer.radius_m
    {
        return;
    }
    observer.mark_reported(which);
    let position = survivor.position
        + Vec2::new(
            gaussian(rng, config.position_error_m),
            gaussian(rng, config.position_error_m),
        );
    // A report is always of a point in the area: observers know where the area is.
    let position = area.clamp(position);
    let heading_deg =
        normalize_bearing_deg(survivor.heading_deg + gaussian(rng, config.heading_error_deg));
    out.push(PendingReport {
        observer: index,
        survivor: which,
        deliver_at_s: now_s + config.delay_s,
        sighting: Sighting {
            position,
            heading_deg,
            time_s: now_s,
            speed_mps: None,
            // Observers know how good they are.
            position_sigma_m: (config.position_error_m > 0.0).then_some(config.position_error_m),
            heading_sigma_deg: (config.heading_error_deg > 0.0).then_some(config.heading_error_deg),
        },
    });
}

fn gaussian(rng: &mut impl Rng, sigma: f64) -> f64 {
    if sigma > 0.0 {
        Normal::new(0.0, sigma).map_or(0.0, |n| n.sample(rng))
    } else {
        0.0
    }
}

/// The UAV's downward camera: a square footprint, north up.
#[derive(Debug, Clone, Copy)]
pub struct Camera {
    footprint_half: f64,
}

impl Camera {
    pub fn new(scenario: &Scenario) -> Self {
        Self {
            footprint_half: scenario.footprint_m() / 2.0,
        }
    }

    /// Whether `point` is inside the footprint of a camera over `from`.
    pub fn sees(&self, from: Vec2, point: Vec2) -> bool {
        let d = point - from;
        d.x.abs() <= self.footprint_half && d.y.abs() <= self.footprint_half
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::BUILT_IN;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn scenario() -> Scenario {
        Scenario::parse(BUILT_IN[0].1).unwrap()
    }

    #[test]
    fn straight_survivor_walks_then_stops_at_the_edge() {
        let s = scenario();
        let area = s.area().unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut survivor = Survivor::new(&s, Vec2::new(590.0, 100.0), 90.0);
        for _ in 0..100 {
            survivor.step(&area, 0.1, &mut rng);
        }
        // 10 s at 0.6 m/s east: 6 m.
        assert!(
            (survivor.position.x - 596.0).abs() < 1e-9,
            "{:?}",
            survivor.position
        );
        for _ in 0..1000 {
            survivor.step(&area, 0.1, &mut rng);
        }
        assert_eq!(survivor.position, Vec2::new(600.0, 100.0));
    }

    #[test]
    fn drifting_survivor_reaches_its_goal_and_stays() {
        let mut s = scenario();
        s.survivor.motion = Motion::Drifting;
        s.survivor.goal_m = Some([100.0, 100.0]);
        let area = s.area().unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut survivor = Survivor::new(&s, Vec2::new(100.0, 94.0), 0.0);
        assert!((survivor.heading_deg - 0.0).abs() < 1e-9);
        for _ in 0..200 {
            survivor.step(&area, 0.1, &mut rng);
        }
        assert_eq!(survivor.position, Vec2::new(100.0, 100.0));
    }

    #[test]
    fn footprint_is_a_square_of_the_camera_side() {
        let s = scenario();
        let (camera, over) = (Camera::new(&s), Vec2::new(100.0, 100.0));
        assert!(camera.sees(over, Vec2::new(109.0, 91.0)));
        assert!(!camera.sees(over, Vec2::new(109.1, 100.0)));
        assert!(!camera.sees(over, Vec2::new(100.0, 90.9)));
    }

    #[test]
    fn observer_reports_once_inside_its_circle() {
        let s = scenario();
        let area = s.area().unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut observers = vec![Observer::new(Vec2::new(50.0, 50.0), 30.0)];
        let mut out = Vec::new();
        let far = [Survivor::new(&s, Vec2::new(90.0, 50.0), 270.0)];
        observe(
            &mut observers,
            &far,
            &[false],
            1.0,
            &s,
            &area,
            &mut rng,
            &mut out,
        );
        assert!(out.is_empty());
        let near = [Survivor::new(&s, Vec2::new(70.0, 50.0), 270.0)];
        observe(
            &mut observers,
            &near,
            &[false],
            2.0,
            &s,
            &area,
            &mut rng,
            &mut out,
        );
        observe(
            &mut observers,
            &near,
            &[false],
            3.0,
            &s,
            &area,
            &mut rng,
            &mut out,
        );
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].sighting.position, Vec2::new(70.0, 50.0));
        assert_eq!(out[0].sighting.heading_deg, 270.0);
        assert_eq!(out[0].deliver_at_s, 2.0);
    }
}
