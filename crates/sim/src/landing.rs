//! After a fleet run's outcome is decided (the find, the flight limit, the missions done),
//! its drones fly home and land as the daemon's missions do: the operator's abort, then the
//! missions' own return (home by setpoints at each drone's layer) and their landings in turn
//! at the shared launch point, over the same simulated bus. Only the separation and whether
//! every drone came down are measured here: the run's other figures were taken at its end.

use crate::bus::Bus;
use crate::pair::Pair;
use sarpilot_core::mission::{OperatorCommand, Phase};

/// The landings are flown for at most this long after the run's end: the flight home from
/// the far corner of a large area and four descents in turn take a few minutes.
pub const LANDING_LIMIT_S: f64 = 1200.0;

/// Whether a drone takes part in the landings: it has left the ground (a drone still waiting
/// for its take-off slot stays there, as it would on an abort).
fn flying(pair: &Pair) -> bool {
    !matches!(
        pair.mission.phase(),
        Phase::WaitingForVehicle | Phase::Preflight | Phase::Landed
    ) && (pair.in_air() || pair.vehicle.armed)
}

/// On the ground and disarmed: landed.
fn down(pair: &Pair) -> bool {
    !pair.in_air() && !pair.vehicle.armed
}

/// How the landings went: whether every drone flown home came down, and when.
pub(crate) struct Landings {
    pub all_down: bool,
    /// Seconds from the run's end to the last one down.
    pub after_s: Option<f64>,
}

/// Flies every live drone home from `step` on (virtual time `step * dt`) until all are on the
/// ground or [`LANDING_LIMIT_S`] has passed; `each_step` sees the drones after every step (the
/// run keeps its separation figures with it).
pub(crate) fn fly_home_and_land(
    pairs: &mut [Pair],
    bus: &mut Bus,
    dead: &[bool],
    step: u64,
    dt: f64,
    view_every: u64,
    mut each_step: impl FnMut(&[Pair]),
) -> Landings {
    let start = step as f64 * dt;
    let landing: Vec<bool> = pairs
        .iter()
        .zip(dead)
        .map(|(pair, &dead)| !dead && flying(pair))
        .collect();
    for (index, pair) in pairs.iter_mut().enumerate() {
        // What a mission said at the run's last step (a find, say) still goes out.
        for news in std::mem::take(&mut pair.fleet_out) {
            bus.send(index, news, start);
        }
        if landing[index] {
            // A detour over a detection ends with the run (the host would end it on the
            // return); already on the way home, a mission refuses the abort and goes on.
            pair.set_detour(None);
            pair.operator(OperatorCommand::Abort, start);
        }
    }
    let steps = (LANDING_LIMIT_S / dt).ceil() as u64;
    for step in step + 1..=step + steps {
        let now = step as f64 * dt;
        if pairs
            .iter()
            .zip(&landing)
            .all(|(pair, &l)| !l || down(pair))
        {
            return Landings {
                all_down: true,
                after_s: Some(now - dt - start),
            };
        }
        for (to, message) in bus.due(now) {
            if landing[to] {
                pairs[to].fleet_message(message, now);
            }
        }
        for (index, pair) in pairs.iter_mut().enumerate() {
            // Down and disarmed, its mission knows it: nothing more happens to it.
            if !landing[index] || pair.mission.phase() == Phase::Landed {
                continue;
            }
            pair.step(dt, now, step % view_every == 0);
            for news in std::mem::take(&mut pair.fleet_out) {
                bus.send(index, news, now);
            }
        }
        each_step(pairs);
    }
    Landings {
        all_down: pairs
            .iter()
            .zip(&landing)
            .all(|(pair, &l)| !l || down(pair)),
        after_s: None,
    }
}

#[cfg(test)]
mod tests {
    //! Take-offs and landings at the shared launch point, flown whole in memory: the
    //! missions, the simulated autopilots and the fleet bus, stepped as a run steps them.

    use super::*;
    use crate::bus::BusParams;
    use crate::pair::VIEW_EVERY_S;
    use crate::run::{HORIZONTAL_SEPARATION_M, VERTICAL_SEPARATION_M};
    use crate::scenario::Scenario;
    use sarpilot_core::fleet::FleetSettings;
    use sarpilot_core::planner::StrategyKind;

    /// Drones of one fleet on the ground at the scenario's start, drone `i + 1` in layer `i`.
    struct Fleet {
        pairs: Vec<Pair>,
        bus: Bus,
        step: u64,
        dt: f64,
        view_every: u64,
        /// The least vertical distance of two drones in the air less than the horizontal
        /// separation apart; the rule asks for at least the vertical separation.
        least_vertical_m: Option<f64>,
        /// Drones whose daemon has died: their autopilot flies on alone (its take-off, its
        /// failsafe's hold and return), they say and hear nothing.
        dead: Vec<bool>,
    }

    impl Fleet {
        fn new(drones: usize, edit: impl Fn(&mut FleetSettings)) -> Self {
            let scenario = Scenario::load("paper-table-1.1-v0.6").expect("built-in scenario");
            let grid = scenario.grid().expect("grid");
            let pairs = (0..drones)
                .map(|index| {
                    let mut pair = Pair::new(&scenario, &grid, StrategyKind::WeightBased);
                    let mut settings = FleetSettings::new(Bus::id_of(index));
                    settings.layer = u16::try_from(index).expect("few drones");
                    settings.layers = u16::try_from(drones).expect("few drones");
                    edit(&mut settings);
                    pair.mission.join_fleet(settings);
                    pair
                })
                .collect();
            let dt = scenario.sim.dt_s;
            Self {
                pairs,
                bus: Bus::new(BusParams::default(), drones, 1, 0),
                step: 0,
                dt,
                view_every: ((VIEW_EVERY_S / dt).round() as u64).max(1),
                least_vertical_m: None,
                dead: vec![false; drones],
            }
        }

        fn now(&self) -> f64 {
            self.step as f64 * self.dt
        }

        fn keep_separation(&mut self) {
            self.least_vertical_m = least_vertical(&self.pairs, self.least_vertical_m);
        }

        /// Steps the drones in `flying` (the others stay on the ground, their daemons not
        /// yet started, but hear the bus) until `done`, at most `limit_s`; whether it came.
        fn until(
            &mut self,
            flying: &[bool],
            limit_s: f64,
            mut done: impl FnMut(&[Pair]) -> bool,
        ) -> bool {
            let end = self.now() + limit_s;
            while self.now() < end {
                if done(&self.pairs) {
                    return true;
                }
                self.step += 1;
                let now = self.now();
                for (to, message) in self.bus.due(now) {
                    if !self.dead[to] {
                        self.pairs[to].fleet_message(message, now);
                    }
                }
                for (index, pair) in self.pairs.iter_mut().enumerate() {
                    if self.dead[index] {
                        // No setpoint, no mission: the autopilot on its own.
                        pair.daemon_down(self.dt, now);
                        continue;
                    }
                    if !flying[index] {
                        continue;
                    }
                    pair.step(self.dt, now, self.step.is_multiple_of(self.view_every));
                    for news in std::mem::take(&mut pair.fleet_out) {
                        self.bus.send(index, news, now);
                    }
                }
                self.keep_separation();
            }
            done(&self.pairs)
        }

        /// The run's end: every drone in the air flies home and lands in turn.
        fn land_all(&mut self) -> Landings {
            let dead = vec![false; self.pairs.len()];
            let mut least = self.least_vertical_m;
            let landings = fly_home_and_land(
                &mut self.pairs,
                &mut self.bus,
                &dead,
                self.step,
                self.dt,
                self.view_every,
                |pairs| least = least_vertical(pairs, least),
            );
            self.least_vertical_m = least;
            landings
        }

        fn assert_kept_apart(&self) {
            assert!(
                self.least_vertical_m
                    .is_none_or(|v| v >= VERTICAL_SEPARATION_M),
                "two drones within {HORIZONTAL_SEPARATION_M} m horizontally came to {:?} m vertically",
                self.least_vertical_m
            );
        }
    }

    impl Fleet {
        /// Every drone on the ground and disarmed, the dead ones too.
        fn all_down(&self) -> bool {
            self.pairs.iter().all(down)
        }

        /// The rest of the flight after a death: the others search on for `search_s`, are
        /// called home and land in turn; the dead drone's autopilot brings it down by itself
        /// (its failsafe's return, or the battery's landing once the others are down).
        fn fly_to_the_end(&mut self, search_s: f64) {
            let all = vec![true; self.pairs.len()];
            self.until(&all, search_s, |_| false);
            let now = self.now();
            for index in 0..self.pairs.len() {
                if !self.dead[index] && flying(&self.pairs[index]) {
                    self.pairs[index].set_detour(None);
                    self.pairs[index].operator(OperatorCommand::Abort, now);
                }
            }
            let dead = self.dead.clone();
            let live_down = |p: &[Pair]| p.iter().zip(&dead).all(|(p, &d)| d || down(p));
            assert!(
                self.until(&all, LANDING_LIMIT_S, live_down),
                "the live drones landed"
            );
            // A PX4 whose daemon died before its hand-over finished its take-off and loiters
            // there (AUTO.LOITER has no companion-loss failsafe): its battery lands it.
            for (pair, &dead) in self.pairs.iter_mut().zip(&self.dead) {
                if dead && pair.in_air() {
                    pair.vehicle.params.endurance_s = 1.0;
                }
            }
            assert!(
                self.until(&all, LANDING_LIMIT_S, |p| p.iter().all(down)),
                "every drone landed"
            );
            assert!(self.all_down());
        }
    }

    fn least_vertical(pairs: &[Pair], least: Option<f64>) -> Option<f64> {
        let mut least = least;
        let up: Vec<&Pair> = pairs.iter().filter(|p| p.in_air()).collect();
        for (i, a) in up.iter().enumerate() {
            for b in &up[i + 1..] {
                if a.position().distance(b.position()) < HORIZONTAL_SEPARATION_M {
                    let vertical = (a.altitude_m() - b.altitude_m()).abs();
                    least = Some(least.map_or(vertical, |l: f64| l.min(vertical)));
                }
            }
        }
        least
    }

    fn climbing(pair: &Pair) -> bool {
        pair.mission.phase() == Phase::TakingOff && pair.altitude_m() > 1.0
    }

    #[test]
    fn a_find_while_the_lowest_drone_climbs_lands_it_first_and_the_one_above_after() {
        // The run 132 kind: drone 2 has just reached its layer over the launch point as
        // drone 1, the last of the stagger, leaves the ground; the run ends (a find) and
        // every drone goes home to land. Drone 2 is over home already: it must wait for
        // drone 1's climb and landing, which it can only if it has heard drone 1 on the
        // ground and climbing.
        let mut fleet = Fleet::new(3, |_| {});
        let all = [true; 3];
        for pair in &mut fleet.pairs {
            pair.start(0.0);
        }
        assert!(
            fleet.until(&all, 120.0, |p| climbing(&p[0])
                && p[1].mission.phase() == Phase::Patrol),
            "drone 1 climbs as drone 2 begins its patrol"
        );
        let landings = fleet.land_all();
        assert!(landings.all_down, "every drone landed");
        fleet.assert_kept_apart();
        // They were over the launch point together: the figure means something.
        assert!(fleet.least_vertical_m.is_some());
    }

    #[test]
    fn a_find_while_two_drones_climb_lands_them_one_at_a_time() {
        // The run 514 kind: drones 1 and 2 are both climbing at the launch point when the
        // run ends. The autopilot's return from a climb lands at once, so the two came down
        // together, drone 2 onto drone 1; each must climb to its layer and land in turn.
        let mut fleet = Fleet::new(3, |_| {});
        let all = [true; 3];
        for pair in &mut fleet.pairs {
            pair.start(0.0);
        }
        assert!(
            fleet.until(&all, 120.0, |p| climbing(&p[0]) && climbing(&p[1])),
            "drones 1 and 2 climb together"
        );
        let landings = fleet.land_all();
        assert!(landings.all_down, "every drone landed");
        fleet.assert_kept_apart();
        // They were over the launch point together: the figure means something.
        assert!(fleet.least_vertical_m.is_some());
    }

    #[test]
    fn a_take_off_waits_while_another_drone_lands_at_the_launch_point() {
        // Drone 2 flies, is called home and comes down at the launch point; drone 1's
        // daemon starts then, with no stagger to wait for, and its slot comes while drone 2
        // is still coming down. A landing goes first: drone 1 stays on the ground until
        // drone 2 has landed, then takes off.
        let mut fleet = Fleet::new(2, |s| s.take_off_stagger_s = 0.0);
        let only_two = [false, true];
        fleet.pairs[1].start(0.0);
        assert!(fleet.until(&only_two, 120.0, |p| p[1].mission.phase() == Phase::Patrol));
        fleet.until(&only_two, 10.0, |_| false);
        let now = fleet.now();
        fleet.pairs[1].operator(OperatorCommand::Abort, now);
        assert!(
            fleet.until(&only_two, 300.0, |p| p[1].mission.phase() == Phase::Landing
                && p[1].altitude_m() < 15.0),
            "drone 2 comes down at home"
        );
        let now = fleet.now();
        fleet.pairs[0].start(now);
        let both = [true, true];
        let mut took_off_while_two_flew = false;
        let done = fleet.until(&both, 300.0, |p| {
            if p[0].in_air() && (p[1].in_air() || p[1].vehicle.armed) {
                took_off_while_two_flew = true;
            }
            p[0].mission.phase() == Phase::Patrol
        });
        assert!(done, "drone 1 took off once drone 2 was down");
        assert!(
            !took_off_while_two_flew,
            "drone 1 left the ground while drone 2 was still landing"
        );
        fleet.assert_kept_apart();
    }

    /// Four drones from one launch point; the top one's daemon dies once `when` says so, and
    /// its autopilot flies on alone. Returns the fleet flown to the end.
    fn a_death_in_the_launch(when: impl Fn(&Pair) -> bool) -> Fleet {
        a_death_in_the_launch_of(3, when)
    }

    /// As [`a_death_in_the_launch`], for drone `index` (0 the lowest layer, the last up).
    fn a_death_in_the_launch_of(index: usize, when: impl Fn(&Pair) -> bool) -> Fleet {
        let mut fleet = Fleet::new(4, |_| {});
        let all = [true; 4];
        for pair in &mut fleet.pairs {
            pair.start(0.0);
        }
        assert!(
            fleet.until(&all, 120.0, |p| when(&p[index])),
            "the moment of the death came"
        );
        fleet.dead[index] = true;
        fleet.fly_to_the_end(60.0);
        fleet.assert_kept_apart();
        assert!(
            fleet.least_vertical_m.is_some(),
            "they were over the pad together"
        );
        fleet
    }

    #[test]
    fn a_drone_dead_at_the_end_of_its_climb_is_never_within_a_layer_of_the_one_below() {
        // The end-to-end test's case: killed the moment its climb ends (its status first says
        // it flies on), the top drone is held by its autopilot's failsafe where it was, then
        // returns and comes down over the pad; drone 3 climbs beneath it meanwhile.
        a_death_in_the_launch(|top| {
            top.mission.phase() != Phase::TakingOff
                && top.mission.phase() != Phase::Preflight
                && top.in_air()
        });
    }

    #[test]
    fn a_drone_dead_mid_climb_over_the_pad_is_never_within_a_layer_of_the_one_below() {
        // Killed half-way up: its autopilot's take-off goes on without the daemon.
        a_death_in_the_launch(|top| climbing(top) && top.altitude_m() >= 20.0);
    }

    #[test]
    fn a_drone_dead_just_before_its_hand_over_is_never_within_a_layer_of_the_one_below() {
        // Killed as the climb is taken for done (the hold streams, the hand-over is asked).
        a_death_in_the_launch(|top| climbing(top) && top.altitude_m() >= 35.0);
    }

    #[test]
    fn a_drone_dead_before_its_hand_over_under_the_others_is_not_landed_through() {
        // The lowest layer takes off last. Killed as its climb is taken for done, its PX4
        // finishes the take-off and loiters over the pad (AUTO.LOITER has no companion-loss
        // failsafe) until its battery lands it: the drones above, called home, must not come
        // down through it.
        let fleet = a_death_in_the_launch_of(0, |low| climbing(low) && low.altitude_m() >= 8.0);
        let pad = fleet.pairs[0].position();
        for pair in &fleet.pairs[1..] {
            assert!(
                pair.position().distance(pad) >= 2.0 * HORIZONTAL_SEPARATION_M - 1.0,
                "landed {:.1} m from the drone over the pad",
                pair.position().distance(pad)
            );
        }
    }
}
