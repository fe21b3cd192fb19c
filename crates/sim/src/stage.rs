//! The world a run is flown over, as one thing both hosts step: the scenario's survivors,
//! its observers and their reports, the false alarms waiting on the ground, and the camera's
//! rule (a square footprint under a drone in the air, a look that may miss). The simulator
//! steps it beside `Pair`; the daemon's virtual world (`sarpilot demo`) steps it beside the
//! real daemon, in the same fixed steps and from the same random streams, so that the demo
//! and `sim` fly over the same world for a given seed and run.

use crate::detect::{Seen, View, false_alarm_sites};
use crate::models::{Camera, Observer, PendingReport, Survivor};
use crate::pair::Ground;
use crate::run::{World, world};
use crate::scenario::{Scenario, ScenarioError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sarpilot_core::geo::Vec2;
use sarpilot_core::mission::ObserverConfig;

/// The world of run `run` of a scenario, stepped `dt_s` at a time.
pub struct Stage<'a> {
    pub ground: Ground<'a>,
    /// What the survivors' wandering and the observers' errors draw from.
    rng: ChaCha8Rng,
    /// The camera's looks draw from their own stream, so that a strategy's flight does not
    /// move the world's draws.
    detection_rng: ChaCha8Rng,
    /// Where false alarms wait (scenario frame).
    pub sites: Vec<Vec2>,
    camera: Camera,
    /// The chance that one step's look at a survivor in the footprint sees them.
    detect_per_step: f64,
    /// Each drone's false alarms in view, so that a place fires as it comes into view.
    views: Vec<View>,
    pub dt_s: f64,
}

impl<'a> Stage<'a> {
    /// The world of `run` under `seed` (the same for every strategy), for `drones` cameras.
    pub fn new(
        scenario: &'a Scenario,
        seed: u64,
        run: u64,
        drones: usize,
    ) -> Result<Self, ScenarioError> {
        let World {
            survivor,
            others,
            observers,
            rng,
        } = world(scenario, seed, run);
        let survivors: Vec<Survivor> = std::iter::once(survivor).chain(others).collect();
        let sites = false_alarm_sites(scenario, seed, run);
        let mut detection_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_DE7E_C7ED);
        detection_rng.set_stream(run);
        let dt_s = scenario.sim.dt_s;
        let u = &scenario.uav;
        Ok(Self {
            ground: Ground {
                scenario,
                area: scenario.area()?,
                found: vec![false; survivors.len()],
                survivors,
                observers,
                pending: Vec::new(),
            },
            rng,
            detection_rng,
            views: (0..drones.max(1)).map(|_| View::new(sites.len())).collect(),
            sites,
            camera: Camera::new(scenario),
            detect_per_step: 1.0 - (1.0 - u.detection_probability).powf(u.looks_per_s * dt_s),
            dt_s,
        })
    }

    /// One step of the world, ending at `now`: the survivors walk, the observers look; the
    /// reports due now.
    pub fn step(&mut self, now: f64) -> Vec<PendingReport> {
        self.ground.step(now, self.dt_s, &mut self.rng)
    }

    /// What drone `drone`'s camera, over `position` (scenario frame), sees in this step:
    /// the first survivor still missing that a look sees, and in `fired` the false alarms
    /// that came into view. A camera not `flying` sees nothing, and no draw is made for it.
    pub fn look(
        &mut self,
        drone: usize,
        position: Vec2,
        flying: bool,
        fired: &mut Vec<usize>,
    ) -> Option<(Seen, Vec2)> {
        let mut seen = None;
        for (which, survivor) in self.ground.survivors.iter().enumerate() {
            if self.ground.found[which] {
                continue;
            }
            let sees = flying
                && self.camera.sees(position, survivor.position)
                && (self.detect_per_step >= 1.0
                    || self.detection_rng.random::<f64>() < self.detect_per_step);
            if sees && seen.is_none() {
                seen = Some((Seen::Survivor(which), survivor.position));
            }
        }
        fired.clear();
        if flying
            && !self.sites.is_empty()
            && let Some(view) = self.views.get_mut(drone)
        {
            view.false_alarms_in_view(&self.sites, &self.camera, position, fired);
        }
        seen
    }

    /// Survivor `which` is found: no longer reported, nor seen.
    pub fn found(&mut self, which: usize) {
        if let Some(f) = self.ground.found.get_mut(which) {
            *f = true;
        }
    }

    pub fn observers(&self) -> &[Observer] {
        &self.ground.observers
    }

    pub fn survivors(&self) -> &[Survivor] {
        &self.ground.survivors
    }

    pub fn all_found(&self) -> bool {
        self.ground.found.iter().all(|&f| f)
    }
}

/// The observers as the mission's `[search] observers` lists them, from `home` (scenario
/// frame): a team's configuration names where its observers stand.
pub fn observer_configs(observers: &[Observer], home: Vec2) -> Vec<ObserverConfig> {
    observers
        .iter()
        .map(|o| ObserverConfig {
            position_m: [o.position.x - home.x, o.position.y - home.y],
            radius_m: o.radius_m,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_stages_of_one_run_step_the_same_world() {
        // The demo's world and the simulator's are one function of seed, run and time.
        let s = match Scenario::load("wandering-v1.0") {
            Ok(s) => s,
            Err(e) => panic!("{e}"),
        };
        let (mut a, mut b) = (
            Stage::new(&s, 7, 3, 1).unwrap(),
            Stage::new(&s, 7, 3, 1).unwrap(),
        );
        let mut reports = (0, 0);
        for step in 1..3000 {
            let now = f64::from(step) * a.dt_s;
            reports.0 += a.step(now).len();
            reports.1 += b.step(now).len();
        }
        assert_eq!(reports.0, reports.1);
        assert_eq!(a.survivors()[0].position, b.survivors()[0].position);
        let mut fired = Vec::new();
        let over = a.survivors()[0].position;
        assert!(matches!(
            a.look(0, over, true, &mut fired),
            Some((Seen::Survivor(0), _))
        ));
        // On the ground the camera sees nothing.
        assert!(a.look(0, over, false, &mut fired).is_none());
        a.found(0);
        assert!(a.look(0, over, true, &mut fired).is_none() && a.all_found());
    }
}
