//! One seeded run of one strategy in one scenario, flown by the mission through `Pair`.

use crate::bus::{Bus, BusParams};
use crate::detect::{Answer, Confirmer, Seen};
use crate::pair::{Pair, VIEW_EVERY_S};
use crate::scenario::Scenario;
use crate::stage::{Stage, observer_configs};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sarpilot_core::fleet::{FleetNews, FleetSettings};
use sarpilot_core::geo::Vec2;
use sarpilot_core::planner::{Cell, Grid, StrategyKind};
use serde::Serialize;
use std::collections::HashMap;

/// Two drones of a fleet in the air keep at least this far apart horizontally ...
pub const HORIZONTAL_SEPARATION_M: f64 = 15.0;
/// ... unless they are at least this far apart vertically.
pub const VERTICAL_SEPARATION_M: f64 = 8.0;

/// What happened in one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunOutcome {
    pub run: u64,
    pub strategy: &'static str,
    /// Drones searching together.
    pub drones: usize,
    /// At least one survivor found (confirmed) within the flight.
    pub found: bool,
    /// When the first survivor was found.
    pub time_to_find_s: Option<f64>,
    /// When the first report reached the drone.
    pub first_report_s: Option<f64>,
    pub time_after_report_s: Option<f64>,
    pub distance_flown_m: f64,
    /// Waypoints asked for after the first report (the paper's "iterations").
    pub iterations: u64,
    pub reports: u32,
    /// The flight time: a run not found is not found within it.
    pub flight_time_s: f64,
    /// Cells the fleet's cameras were flown to look at, and those looked at again since the
    /// latest report within the staleness window.
    pub looks: u64,
    pub repeat_looks: u64,
    /// The index of the drone that found the survivor.
    pub found_by: Option<usize>,
    /// Of every two drones in the air at once (take-off, and in a fleet the flight home and
    /// the landings after the run's end, included): the closest they came
    /// horizontally while less than `VERTICAL_SEPARATION_M` apart vertically (`None`:
    /// never that close vertically), and the least vertical distance while less than
    /// `HORIZONTAL_SEPARATION_M` apart horizontally (`None`: never that close).
    pub min_horizontal_m: Option<f64>,
    pub min_vertical_m: Option<f64>,
    /// Wall-clock time spent in `Mission::handle`, its calls and the longest call, for the
    /// decision-time metric.
    #[serde(skip)]
    pub decision_time_s: f64,
    #[serde(skip)]
    pub decisions: u64,
    #[serde(skip)]
    pub decision_max_s: f64,
    /// Targets set outside the area while searching, or in a no-fly zone (a polygon
    /// scenario's); must be 0.
    pub targets_outside: u64,
    /// Survivors in the run, and how many were found (confirmed) within the flight.
    pub survivors: u32,
    pub survivors_found: u32,
    /// When the last of them was found, if all were.
    pub all_found_s: Option<f64>,
    /// When the camera first saw a survivor while searching: the first find, unless the
    /// operator takes time to confirm it (or the drone was busy with another detection).
    pub first_detection_s: Option<f64>,
    /// Detours flown for false alarms, and the time from each detection to the search going
    /// on again, summed.
    pub false_alarms: u32,
    pub false_alarm_time_s: f64,
    /// Detections nobody answered within the timeout.
    pub unconfirmed: u32,
    /// False alarms taken for survivors (`on_unconfirmed = "found"`).
    pub false_finds: u32,
    /// The autopilot flown (`px4`, `ardupilot`), with its own take-off and hand-over.
    pub flavour: &'static str,
    /// Take-offs the missions asked for: one a drone, and one more for each that stalled.
    pub take_offs: u32,
    /// A fleet's drones all flew home and landed after the run's end (one drone alone is
    /// not flown home: nothing to keep apart), and how long that took.
    #[serde(skip)]
    pub landed: bool,
    #[serde(skip)]
    pub landing_s: Option<f64>,
}

/// At most this many take-offs in a row stall.
const MAX_STALLS: u32 = 10;

/// How many take-offs in a row stall for each drone of run `run`: each one with the
/// scenario's chance, from a stream of its own (so the world and the detections draw the
/// same with stalls or without).
fn take_off_stalls(scenario: &Scenario, seed: u64, run: u64, drones: usize) -> Vec<u32> {
    let p = scenario.uav.take_off_stall_probability;
    if p <= 0.0 {
        return vec![0; drones];
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x57A1_1ED0_7A4E_0FF5);
    rng.set_stream(run);
    (0..drones)
        .map(|_| {
            let mut stalls = 0;
            while stalls < MAX_STALLS && rng.random::<f64>() < p {
                stalls += 1;
            }
            stalls
        })
        .collect()
}

/// A timeline entry for `--trace`.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceEvent {
    pub time_s: f64,
    pub what: String,
}

/// Everything a run can record beyond its outcome.
#[derive(Debug, Default, Clone)]
pub struct Recording {
    pub events: Vec<TraceEvent>,
    pub uav_track: Vec<Vec2>,
    pub survivor_track: Vec<Vec2>,
    pub observers: Vec<Vec2>,
}

/// Runs `kind` on run number `run` of `scenario` through [`Pair`]: the mission that flies,
/// over the simulated autopilot, from the ground up. Deterministic for a given seed and run
/// (the wall clock only measures the mission's decision time).
pub fn run_once(
    scenario: &Scenario,
    grid: &Grid,
    kind: StrategyKind,
    seed: u64,
    run: u64,
    recording: Option<&mut Recording>,
) -> RunOutcome {
    run_fleet_once(
        scenario,
        grid,
        kind,
        &FleetSim::alone(),
        seed,
        run,
        recording,
    )
}

/// How many drones fly a run, and the bus between them.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetSim {
    pub drones: usize,
    pub bus: BusParams,
    /// Drones that stop dead (`(index, at_s)`: no message, no flight) mid-search, as a
    /// `kill -9` of the daemon with the autopilot's failsafe landing it.
    pub failures: Vec<(usize, f64)>,
    /// A look this old may be flown again (the missions' `look_staleness_s`).
    pub look_staleness_s: f64,
}

impl FleetSim {
    /// One drone, in no fleet: the missions as they fly alone.
    pub fn alone() -> Self {
        Self::of(1)
    }

    pub fn of(drones: usize) -> Self {
        Self {
            drones: drones.max(1),
            bus: BusParams::default(),
            failures: Vec::new(),
            look_staleness_s: FleetSettings::new(1).look_staleness_s,
        }
    }
}

/// The fleet's looks, for the share flown again within the staleness window.
struct LookLog {
    staleness_s: f64,
    last: HashMap<Cell, f64>,
    /// The latest report reached the fleet then: a look before it is not one flown again.
    report_at: f64,
    looks: u64,
    repeats: u64,
    per_drone: Vec<u64>,
}

impl LookLog {
    fn look(&mut self, drone: usize, cell: Cell, now: f64) {
        self.looks += 1;
        if let Some(d) = self.per_drone.get_mut(drone) {
            *d += 1;
        }
        if let Some(&at) = self.last.get(&cell)
            && at >= self.report_at
            && now - at <= self.staleness_s
        {
            self.repeats += 1;
        }
        self.last.insert(cell, now);
    }
}

/// "drone N: " in a fleet, nothing for one drone.
fn drone_prefix(drones: usize, index: usize) -> String {
    if drones > 1 {
        format!("drone {}: ", Bus::id_of(index))
    } else {
        String::new()
    }
}

fn describe(answer: Answer) -> String {
    match answer {
        Answer::Confirmed {
            seen, by_operator, ..
        } => format!(
            "{} taken for a survivor{}",
            what(seen),
            if by_operator {
                " (operator's confirm)"
            } else {
                " (nobody answered: on_unconfirmed = found)"
            }
        ),
        Answer::Rejected { seen, .. } => format!("operator rejects {}", what(seen)),
        Answer::Unconfirmed { seen, .. } => {
            format!(
                "nobody answered about {}: recorded, searching on",
                what(seen)
            )
        }
        Answer::Over { seen, lost_s } => {
            format!(
                "detour over {} done after {lost_s:.1} s, searching on",
                what(seen)
            )
        }
    }
}

fn what(seen: Seen) -> String {
    match seen {
        Seen::Survivor(w) => format!("survivor {w}"),
        Seen::FalseAlarm(i) => format!("false alarm {i}"),
    }
}

/// Keeps the closest approaches of every two drones in the air (`RunOutcome`).
pub(crate) fn separation(pairs: &[Pair], dead: &[bool], outcome: &mut RunOutcome) {
    let flying: Vec<(Vec2, f64)> = pairs
        .iter()
        .zip(dead)
        .filter(|(pair, dead)| !**dead && pair.in_air())
        .map(|(pair, _)| (pair.position(), pair.altitude_m()))
        .collect();
    for (i, &(a, a_alt)) in flying.iter().enumerate() {
        for &(b, b_alt) in &flying[i + 1..] {
            let horizontal = a.distance(b);
            let vertical = (a_alt - b_alt).abs();
            if vertical < VERTICAL_SEPARATION_M {
                let least = outcome.min_horizontal_m.get_or_insert(horizontal);
                *least = least.min(horizontal);
            }
            if horizontal < HORIZONTAL_SEPARATION_M {
                let least = outcome.min_vertical_m.get_or_insert(vertical);
                *least = least.min(vertical);
            }
        }
    }
}

/// As [`run_once`], with `fleet.drones` missions searching together over the simulated
/// bus, each with the same allocation code the daemon flies. All take off from the
/// scenario's start; a report goes to one drone (by observer), the bus tells the others.
pub fn run_fleet_once(
    scenario: &Scenario,
    grid: &Grid,
    kind: StrategyKind,
    fleet: &FleetSim,
    seed: u64,
    run: u64,
    mut recording: Option<&mut Recording>,
) -> RunOutcome {
    let mut stage = match Stage::new(scenario, seed, run, fleet.drones.max(1)) {
        Ok(stage) => stage,
        Err(e) => unreachable!("a valid scenario has a valid area: {e}"),
    };
    let survivor_count = stage.survivors().len();
    if let Some(r) = recording.as_deref_mut() {
        r.observers = stage.observers().iter().map(|o| o.position).collect();
    }
    // The mission knows where the observers stand, as a team's configuration would list them.
    let home = Vec2::new(scenario.uav.start_m[0], scenario.uav.start_m[1]);
    let mut config = crate::pair::mission_config(scenario, grid, kind);
    config.search.observers = observer_configs(stage.observers(), home);
    let drones = fleet.drones.max(1);
    let stalls = take_off_stalls(scenario, seed, run, drones);
    let mut pairs: Vec<Pair> = (0..drones)
        .map(|index| {
            let mut pair = match Pair::with_config(scenario, config.clone()) {
                Ok(pair) => pair,
                Err(e) => unreachable!("a valid scenario makes a valid mission: {e}"),
            };
            if drones > 1 {
                let mut settings = FleetSettings::new(Bus::id_of(index));
                settings.look_staleness_s = fleet.look_staleness_s;
                // Each its own layer by rank, as the daemon gives them from the members.
                settings.layer = u16::try_from(index).unwrap_or(u16::MAX);
                settings.layers = u16::try_from(drones).unwrap_or(u16::MAX);
                pair.mission.join_fleet(settings);
            }
            pair.keep_notes = recording.is_some();
            pair.vehicle.params.take_off_stalls = stalls.get(index).copied().unwrap_or(0);
            pair
        })
        .collect();
    let mut bus = Bus::new(fleet.bus.clone(), drones, seed, run);
    let mut looks = LookLog {
        staleness_s: fleet.look_staleness_s,
        last: HashMap::new(),
        report_at: f64::NEG_INFINITY,
        looks: 0,
        repeats: 0,
        per_drone: vec![0; drones],
    };
    let mut dead = vec![false; drones];
    if let Some(r) = recording.as_deref_mut() {
        r.events.push(TraceEvent {
            time_s: 0.0,
            what: format!(
                "{} on the ground at ({:.1}, {:.1}), {}, {}; the mission's own lines place things from there (east, north)",
                if drones > 1 { format!("{drones} drones") } else { "drone".to_string() },
                home.x,
                home.y,
                scenario.uav.autopilot.name(),
                kind.name()
            ),
        });
    }

    let dt = scenario.sim.dt_s;
    let steps = (scenario.uav.flight_time_s / dt).ceil() as u64;
    let view_every = ((VIEW_EVERY_S / dt).round() as u64).max(1);
    let track_every = ((1.0 / dt).round() as u64).max(1);
    let detection = &scenario.detection;
    let confirm_altitude_m = scenario.confirm_altitude_m();
    let acceptance_m = config.search.acceptance_radius_m;
    // The zone a false alarm leaves alone: the footprint the hold over it looked at.
    let zone_m = scenario.footprint_m() / 2.0;
    let mut confirmers: Vec<Confirmer> = (0..drones).map(|_| Confirmer::default()).collect();
    let (mut fired, mut answers) = (Vec::new(), Vec::new());

    let mut outcome = RunOutcome {
        run,
        strategy: kind.name(),
        drones,
        found: false,
        time_to_find_s: None,
        first_report_s: None,
        time_after_report_s: None,
        distance_flown_m: 0.0,
        iterations: 0,
        reports: 0,
        flight_time_s: scenario.uav.flight_time_s,
        looks: 0,
        repeat_looks: 0,
        found_by: None,
        min_horizontal_m: None,
        min_vertical_m: None,
        decision_time_s: 0.0,
        decisions: 0,
        decision_max_s: 0.0,
        targets_outside: 0,
        survivors: u32::try_from(survivor_count).unwrap_or(u32::MAX),
        survivors_found: 0,
        all_found_s: None,
        first_detection_s: None,
        false_alarms: 0,
        false_alarm_time_s: 0.0,
        unconfirmed: 0,
        false_finds: 0,
        flavour: scenario.uav.autopilot.name(),
        take_offs: 0,
        landed: false,
        landing_s: None,
    };
    let gotos = |pairs: &[Pair]| pairs.iter().map(|p| p.gotos).sum::<u64>();
    let mut gotos_at_report = 0;
    let mut end = "flight time limit reached, survivor not found".to_string();
    for pair in &mut pairs {
        pair.start(0.0);
    }
    let mut last_positions: Vec<Vec2> = pairs.iter().map(Pair::position).collect();
    let mut last_step = 0;
    'flight: for step in 1..=steps {
        last_step = step;
        let now = step as f64 * dt;
        for &(index, at_s) in &fleet.failures {
            if index < drones && !dead[index] && now >= at_s {
                dead[index] = true;
                if let Some(r) = recording.as_deref_mut() {
                    r.events.push(TraceEvent {
                        time_s: now,
                        what: format!("drone {} stops dead", Bus::id_of(index)),
                    });
                }
            }
        }
        for report in stage.step(now) {
            outcome.reports += 1;
            if outcome.first_report_s.is_none() {
                outcome.first_report_s = Some(now);
                gotos_at_report = gotos(&pairs);
            }
            looks.report_at = now;
            // The observer calls one drone (by observer, skipping the dead): the bus tells
            // the others.
            let Some(to) = (0..drones)
                .map(|i| (report.observer + i) % drones)
                .find(|&i| !dead[i])
            else {
                continue;
            };
            if let Some(r) = recording.as_deref_mut() {
                let s = report.sighting;
                r.events.push(TraceEvent {
                    time_s: now,
                    what: format!(
                        "report from observer {} to drone {}: survivor at ({:.1}, {:.1}) heading {:.0} deg, seen at {:.1} s",
                        report.observer,
                        Bus::id_of(to),
                        s.position.x,
                        s.position.y,
                        s.heading_deg,
                        s.time_s
                    ),
                });
            }
            pairs[to].sighting(report.sighting, now);
        }
        for (to, message) in bus.due(now) {
            if !dead[to] {
                pairs[to].fleet_message(message, now);
            }
        }
        for (index, pair) in pairs.iter_mut().enumerate() {
            if dead[index] {
                continue;
            }
            pair.step(dt, now, step % view_every == 0);
            for news in std::mem::take(&mut pair.fleet_out) {
                if let FleetNews::Looked { centre } = news {
                    looks.look(index, grid.nearest_cell(centre + home), now);
                }
                bus.send(index, news, now);
            }
            let position = pair.position();
            outcome.distance_flown_m += position.distance(last_positions[index]);
            last_positions[index] = position;
        }
        separation(&pairs, &dead, &mut outcome);
        if step % track_every == 0
            && let Some(r) = recording.as_deref_mut()
        {
            r.uav_track.push(pairs[0].position());
            r.survivor_track.push(stage.survivors()[0].position);
        }
        for (index, pair) in pairs.iter_mut().enumerate() {
            // The camera looks down from the air; a look may miss (detection probability).
            let position = pair.position();
            let flying = !dead[index] && pair.in_air();
            let searching = !dead[index] && pair.mission.phase().is_searching();
            let confirmer = &mut confirmers[index];
            if !searching {
                // A return or a failsafe ends a detour as it ends the search.
                confirmer.cancel();
            }
            let seen = stage.look(index, position, flying, &mut fired);
            if searching && !confirmer.busy() {
                // One question at a time; a zone already answered is not asked about again.
                let question = seen
                    .into_iter()
                    .chain(fired.iter().map(|&i| (Seen::FalseAlarm(i), stage.sites[i])))
                    .find(|&(_, at)| !confirmer.ignores(at, now));
                if let Some((what, at)) = question {
                    confirmer.start(what, at, now, &scenario.detection);
                    match what {
                        Seen::FalseAlarm(_) => outcome.false_alarms += 1,
                        Seen::Survivor(_) => {
                            outcome.first_detection_s.get_or_insert(now);
                        }
                    }
                    if let Some(r) = recording.as_deref_mut() {
                        r.events.push(TraceEvent {
                            time_s: now,
                            what: format!(
                                "{}detection at ({:.1}, {:.1}), {}: confirming",
                                drone_prefix(drones, index),
                                at.x,
                                at.y,
                                match what {
                                    Seen::Survivor(w) => format!("survivor {w}"),
                                    Seen::FalseAlarm(_) => "a false alarm".to_string(),
                                }
                            ),
                        });
                    }
                }
            }
            answers.clear();
            confirmer.step(
                now,
                position,
                pair.altitude_m(),
                detection,
                confirm_altitude_m,
                acceptance_m,
                zone_m,
                &mut answers,
            );
            pair.set_detour(confirmer.hold_point(confirm_altitude_m));
            for &answer in &answers {
                if let Some(r) = recording.as_deref_mut() {
                    r.events.push(TraceEvent {
                        time_s: now,
                        what: format!("{}{}", drone_prefix(drones, index), describe(answer)),
                    });
                }
                match answer {
                    Answer::Confirmed {
                        seen: Seen::Survivor(which),
                        at,
                        ..
                    } if !stage.ground.found[which] => {
                        stage.found(which);
                        outcome.survivors_found += 1;
                        if !outcome.found {
                            outcome.found = true;
                            outcome.found_by = Some(index);
                            outcome.time_to_find_s = Some(now);
                            outcome.time_after_report_s = outcome.first_report_s.map(|r| now - r);
                        }
                        if stage.all_found() {
                            pair.detection(at, now);
                            outcome.all_found_s = Some(now);
                            end = format!(
                                "{}found {} at ({:.1}, {:.1}); drone at ({:.1}, {:.1}), {:.0} m flown",
                                drone_prefix(drones, index),
                                if survivor_count > 1 {
                                    format!("the last of {survivor_count} survivors")
                                } else {
                                    "the survivor".to_string()
                                },
                                at.x,
                                at.y,
                                position.x,
                                position.y,
                                outcome.distance_flown_m
                            );
                            break 'flight;
                        }
                    }
                    Answer::Confirmed {
                        seen: Seen::FalseAlarm(_),
                        ..
                    } => outcome.false_finds += 1,
                    Answer::Unconfirmed { .. } => outcome.unconfirmed += 1,
                    Answer::Over {
                        seen: Seen::FalseAlarm(_),
                        lost_s,
                    } => outcome.false_alarm_time_s += lost_s,
                    _ => {}
                }
            }
            // The mission ends when it believes all are found, false finds counted.
            if outcome.survivors_found + outcome.false_finds >= outcome.survivors {
                end = format!(
                    "the mission took {} false alarm(s) for survivors and ended",
                    outcome.false_finds
                );
                break 'flight;
            }
        }
        if pairs
            .iter()
            .zip(&dead)
            .all(|(pair, &dead)| dead || !pair.looking())
        {
            end = format!(
                "the missions stopped looking ({}), survivor not found",
                pairs[0].mission.phase()
            );
            break;
        }
    }
    outcome.iterations = if outcome.first_report_s.is_some() {
        gotos(&pairs) - gotos_at_report
    } else {
        0
    };
    outcome.looks = looks.looks;
    outcome.repeat_looks = looks.repeats;
    outcome.decision_time_s = pairs.iter().map(|p| p.handle_time_s).sum();
    outcome.decisions = pairs.iter().map(|p| p.handle_calls).sum();
    outcome.decision_max_s = pairs.iter().map(|p| p.handle_max_s).fold(0.0, f64::max);
    outcome.targets_outside = pairs.iter().map(|p| p.targets_outside).sum();
    outcome.take_offs = pairs.iter().map(|p| p.take_offs).sum();
    let end_position = pairs[0].position();
    if drones > 1 {
        let landings = crate::landing::fly_home_and_land(
            &mut pairs,
            &mut bus,
            &dead,
            last_step,
            dt,
            view_every,
            |pairs| separation(pairs, &dead, &mut outcome),
        );
        outcome.landed = landings.all_down;
        outcome.landing_s = landings.after_s;
    }
    if let Some(r) = recording {
        for (index, pair) in pairs.iter_mut().enumerate() {
            let who = if drones > 1 {
                format!("drone {}: ", Bus::id_of(index))
            } else {
                String::new()
            };
            r.events
                .extend(pair.notes.drain(..).map(|(time_s, what)| TraceEvent {
                    time_s,
                    what: format!("{who}{what}"),
                }));
        }
        if drones > 1 {
            let shares: Vec<String> = looks
                .per_drone
                .iter()
                .enumerate()
                .map(|(i, n)| format!("drone {} {n}", Bus::id_of(i)))
                .collect();
            end = format!(
                "{end}; cells looked at: {} ({} again within {:.0} s)",
                shares.join(", "),
                looks.repeats,
                looks.staleness_s
            );
        }
        r.events.push(TraceEvent {
            time_s: outcome.time_to_find_s.unwrap_or(scenario.uav.flight_time_s),
            what: end,
        });
        r.events.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
        r.uav_track.push(end_position);
        r.survivor_track.push(stage.survivors()[0].position);
    }
    outcome
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::false_alarm_sites;
    use crate::scenario::Unconfirmed;

    fn scenario(name: &str) -> Scenario {
        match Scenario::load(name) {
            Ok(s) => s,
            Err(e) => panic!("{name}: {e}"),
        }
    }

    fn runs(s: &Scenario, kind: StrategyKind, n: u64) -> Vec<RunOutcome> {
        let grid = s.grid().unwrap();
        (0..n)
            .map(|run| run_once(s, &grid, kind, 1, run, None))
            .collect()
    }

    #[test]
    fn stalled_take_offs_are_flown_again_on_the_same_worlds() {
        // Half the take-offs stall: the runs that stalled take off again, later; those that
        // did not fly exactly as without stalls (the stalls draw from their own stream).
        let s = scenario("paper-ros-20x20-v0.6");
        let mut stalling = s.clone();
        stalling.uav.take_off_stall_probability = 0.5;
        let kind = StrategyKind::WeightBased;
        let (clean, stalled) = (runs(&s, kind, 12), runs(&stalling, kind, 12));
        assert!(clean.iter().all(|o| o.take_offs == 1 && o.flavour == "px4"));
        assert!(stalled.iter().any(|o| o.take_offs > 1), "{stalled:?}");
        for (a, b) in clean.iter().zip(&stalled) {
            if b.take_offs == 1 {
                assert_eq!(
                    (a.time_to_find_s, a.distance_flown_m),
                    (b.time_to_find_s, b.distance_flown_m),
                    "run {}",
                    a.run
                );
            }
        }
    }

    #[test]
    fn ardupilot_flies_the_same_searches() {
        let mut s = scenario("paper-ros-20x20-v0.6");
        s.uav.autopilot = crate::sitl::Autopilot::ArduCopter;
        let outcomes = runs(&s, StrategyKind::WeightBased, 10);
        assert!(
            outcomes
                .iter()
                .all(|o| o.flavour == "ardupilot" && o.take_offs == 1)
        );
        let found = outcomes.iter().filter(|o| o.found).count();
        assert!(found >= 5, "{found} of 10 found: {outcomes:?}");
    }

    #[test]
    fn a_camera_that_never_detects_never_finds() {
        let mut s = scenario("paper-ros-20x20-v0.6");
        s.uav.detection_probability = 0.0;
        s.uav.flight_time_s = 300.0;
        for kind in [StrategyKind::LawnMower, StrategyKind::WeightBased] {
            for o in runs(&s, kind, 5) {
                assert!(!o.found && o.survivors_found == 0, "{o:?}");
                assert!(o.first_detection_s.is_none() && o.time_to_find_s.is_none());
            }
        }
    }

    #[test]
    fn the_defaults_find_at_first_sight_and_an_operator_delay_only_adds_to_it() {
        // Two paths through the loop on the same worlds: the defaults (the operator answers
        // at once: a detection is a find, as before the loop) and an operator who takes 15 s.
        // The flight to the first detection is the same; the find comes the delay later.
        let s = scenario("paper-table-1.1-v0.6");
        assert!(!s.models_detections());
        let mut slow = s.clone();
        slow.detection.operator_delay_s = 15.0;
        let kind = StrategyKind::WeightBased;
        let (at_once, delayed) = (runs(&s, kind, 40), runs(&slow, kind, 40));
        let mut found = 0;
        for (a, d) in at_once.iter().zip(&delayed) {
            assert_eq!(a.time_to_find_s, a.first_detection_s, "run {}", a.run);
            assert_eq!(a.all_found_s, a.time_to_find_s);
            assert_eq!((a.false_alarms, a.unconfirmed), (0, 0));
            if let (Some(seen), Some(found_s)) = (d.first_detection_s, d.time_to_find_s) {
                assert_eq!(Some(seen), a.first_detection_s, "run {}", a.run);
                assert!((found_s - seen - 15.0).abs() < 1e-6, "run {}", a.run);
                found += 1;
            }
        }
        assert!(found >= 25, "{found} of 40 found");
    }

    #[test]
    fn several_survivors_are_all_found_and_counted() {
        // Three who do not move in the ROS area, a lawn-mower: every one is found, each
        // confirmed after 5 s and hovered over for 10 s, and the run ends with the last.
        let mut s = scenario("paper-ros-20x20-v0.6");
        s.survivor.start_at_observer = false;
        s.survivor.speed_mps = 0.0;
        s.survivor.survivors = 3;
        s.detection.operator_delay_s = 5.0;
        s.detection.found_hover_s = 10.0;
        assert!(s.models_detections());
        for o in runs(&s, StrategyKind::LawnMower, 10) {
            assert_eq!((o.survivors, o.survivors_found), (3, 3), "{o:?}");
            let (first, all) = (o.time_to_find_s.unwrap(), o.all_found_s.unwrap());
            // Each find after the first costs at least its confirm (5 s) and hover (10 s)...
            // unless two were in view together, when the second waits for the first's.
            assert!(all >= first + 5.0, "run {}: {first} then {all}", o.run);
            assert!(o.found && o.first_detection_s.unwrap() + 5.0 <= first + 1e-6);
        }
        // The same worlds with one survivor find the first of them (the world's first
        // survivor is drawn before the others): never later than with three.
        let mut one = s.clone();
        one.survivor.survivors = 1;
        for (a, b) in runs(&one, StrategyKind::LawnMower, 10)
            .iter()
            .zip(runs(&s, StrategyKind::LawnMower, 10).iter())
        {
            assert!(a.found && b.time_to_find_s.unwrap() <= a.time_to_find_s.unwrap() + 1e-6);
        }
    }

    #[test]
    fn a_rejected_false_alarm_is_not_flown_to_again_within_the_ttl() {
        // Plenty of false alarms in a small area the lawn-mower sweeps again and again, the
        // survivor out of reach (a camera that never sees them). With the ttl longer than the
        // flight, each place costs one detour at most; with no ttl, a place fires again on
        // every pass.
        let mut s = scenario("paper-ros-20x20-v0.6");
        s.uav.detection_probability = 0.0;
        s.uav.false_alarms_per_km2 = 20_000.0;
        s.detection.operator_delay_s = 3.0;
        s.detection.false_alarm_ttl_s = 10_000.0;
        let mut forgetful = s.clone();
        forgetful.detection.false_alarm_ttl_s = 0.0;
        let grid = s.grid().unwrap();
        for run in 0..4 {
            let sites = false_alarm_sites(&s, 1, run).len() as u32;
            let kept = run_once(&s, &grid, StrategyKind::LawnMower, 1, run, None);
            let forgot = run_once(&forgetful, &grid, StrategyKind::LawnMower, 1, run, None);
            assert!(sites >= 2, "run {run}: {sites} places");
            assert!(kept.false_alarms <= sites, "run {run}: {kept:?}");
            assert!(kept.false_alarms >= 1, "run {run}: {kept:?}");
            assert!(
                forgot.false_alarms > 2 * sites,
                "run {run}: {} detours over {sites} places",
                forgot.false_alarms
            );
            // Each detour the operator answered in 3 s: the time lost is about 3 s each (the
            // flight's end may cut the last one short).
            let per = kept.false_alarm_time_s / f64::from(kept.false_alarms);
            assert!((2.0..3.2).contains(&per), "run {run}: {per} s a detour");
        }
    }

    #[test]
    fn nobody_answering_under_found_takes_false_alarms_for_survivors() {
        let mut s = scenario("paper-ros-20x20-v0.6");
        s.uav.detection_probability = 0.0;
        s.uav.false_alarms_per_km2 = 20_000.0;
        s.detection.operator_answers = false;
        s.detection.confirm_timeout_s = 5.0;
        s.detection.on_unconfirmed = Unconfirmed::Found;
        let o = &runs(&s, StrategyKind::LawnMower, 1)[0];
        // The mission believes its one survivor found, and ends: a false find, nobody found.
        assert_eq!((o.false_finds, o.survivors_found), (1, 0), "{o:?}");
        assert!(!o.found);
    }
}
