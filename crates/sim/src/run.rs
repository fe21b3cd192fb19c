//! One seeded run of one strategy in one scenario, flown by the mission through `Pair`.

use crate::bus::{Bus, BusParams};
use crate::models::{Camera, Observer, Survivor};
use crate::pair::{Ground, Pair, VIEW_EVERY_S};
use crate::scenario::Scenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sarpilot_core::fleet::{FleetNews, FleetSettings};
use sarpilot_core::geo::Vec2;
use sarpilot_core::mission::ObserverConfig;
use sarpilot_core::planner::{Cell, Grid, StrategyKind};
use serde::Serialize;
use std::collections::HashMap;

/// What happened in one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunOutcome {
    pub run: u64,
    pub strategy: &'static str,
    /// Drones searching together.
    pub drones: usize,
    pub found: bool,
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

/// The random world of run `run`: the same for every strategy (common random numbers), so the
/// strategies are compared on the same survivors.
pub struct World {
    pub survivor: Survivor,
    pub observers: Vec<Observer>,
    /// What the survivor's wandering and the observers' errors draw from next.
    pub rng: ChaCha8Rng,
}

pub fn world(scenario: &Scenario, seed: u64, run: u64) -> World {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(run);
    let (w, h) = (scenario.area.width_m, scenario.area.height_m);
    let area = scenario.area().ok().filter(|_| scenario.has_polygon());
    // Uniform in the area: in the rectangle, or drawn again until inside the polygon (and
    // outside its no-fly zones). A rectangle takes its first draw, as it always did.
    let random_point = |rng: &mut ChaCha8Rng| loop {
        let p = Vec2::new(rng.random_range(0.0..=w), rng.random_range(0.0..=h));
        if area.as_ref().is_none_or(|a| a.contains(p)) {
            return p;
        }
    };
    let radius_m = scenario.observers.radius_m;
    let mut observers: Vec<Observer> = scenario
        .observers
        .positions_m
        .iter()
        .map(|p| Observer {
            position: Vec2::new(p[0], p[1]),
            radius_m,
            reported: false,
        })
        .collect();
    for _ in 0..scenario.observers.count {
        observers.push(Observer {
            position: random_point(&mut rng),
            radius_m,
            reported: false,
        });
    }
    let s = &scenario.survivor;
    let start = match (s.start_m, s.start_at_observer, observers.first()) {
        (Some(p), _, _) => Vec2::new(p[0], p[1]),
        (None, true, Some(first)) => first.position,
        _ => random_point(&mut rng),
    };
    let heading = s
        .heading_deg
        .unwrap_or_else(|| rng.random_range(0.0..360.0));
    World {
        survivor: Survivor::new(scenario, start, heading),
        observers,
        rng,
    }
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
    let World {
        survivor,
        observers,
        mut rng,
    } = world(scenario, seed, run);
    // Detection draws come from their own stream so they do not shift the world's.
    let mut detection_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_DE7E_C7ED);
    detection_rng.set_stream(run);
    if let Some(r) = recording.as_deref_mut() {
        r.observers = observers.iter().map(|o| o.position).collect();
    }
    let area = match scenario.area() {
        Ok(area) => area,
        Err(e) => unreachable!("a valid scenario has a valid area: {e}"),
    };
    let mut ground = Ground {
        scenario,
        area,
        survivor,
        observers,
        pending: Vec::new(),
    };
    // The mission knows where the observers stand, as a team's configuration would list them.
    let home = Vec2::new(scenario.uav.start_m[0], scenario.uav.start_m[1]);
    let mut config = crate::pair::mission_config(scenario, grid, kind);
    config.search.observers = ground
        .observers
        .iter()
        .map(|o| ObserverConfig {
            position_m: [o.position.x - home.x, o.position.y - home.y],
            radius_m: o.radius_m,
        })
        .collect();
    let drones = fleet.drones.max(1);
    let mut pairs: Vec<Pair> = (0..drones)
        .map(|index| {
            let mut pair = match Pair::with_config(scenario, config.clone()) {
                Ok(pair) => pair,
                Err(e) => unreachable!("a valid scenario makes a valid mission: {e}"),
            };
            if drones > 1 {
                let mut settings = FleetSettings::new(Bus::id_of(index));
                settings.look_staleness_s = fleet.look_staleness_s;
                pair.mission.join_fleet(settings);
            }
            pair.keep_notes = recording.is_some();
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
                "{} on the ground at ({:.1}, {:.1}), {}; the mission's own lines place things from there (east, north)",
                if drones > 1 { format!("{drones} drones") } else { "drone".to_string() },
                home.x,
                home.y,
                kind.name()
            ),
        });
    }

    let dt = scenario.sim.dt_s;
    let steps = (scenario.uav.flight_time_s / dt).ceil() as u64;
    let view_every = ((VIEW_EVERY_S / dt).round() as u64).max(1);
    let track_every = ((1.0 / dt).round() as u64).max(1);
    let u = &scenario.uav;
    let detect_per_step = 1.0 - (1.0 - u.detection_probability).powf(u.looks_per_s * dt);
    let camera = Camera::new(scenario);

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
        decision_time_s: 0.0,
        decisions: 0,
        decision_max_s: 0.0,
        targets_outside: 0,
    };
    let gotos = |pairs: &[Pair]| pairs.iter().map(|p| p.gotos).sum::<u64>();
    let mut gotos_at_report = 0;
    let mut end = "flight time limit reached, survivor not found".to_string();
    for pair in &mut pairs {
        pair.start(0.0);
    }
    let mut last_positions: Vec<Vec2> = pairs.iter().map(Pair::position).collect();
    'flight: for step in 1..=steps {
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
        for report in ground.step(now, dt, &mut rng) {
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
        if step % track_every == 0
            && let Some(r) = recording.as_deref_mut()
        {
            r.uav_track.push(pairs[0].position());
            r.survivor_track.push(ground.survivor.position);
        }
        for (index, pair) in pairs.iter_mut().enumerate() {
            // The camera looks down from the air; a look may miss (detection probability).
            let position = pair.position();
            let seen = !dead[index]
                && pair.in_air()
                && camera.sees(position, ground.survivor.position)
                && (detect_per_step >= 1.0 || detection_rng.random::<f64>() < detect_per_step);
            if seen && pair.mission.phase().is_searching() {
                pair.detection(ground.survivor.position, now);
                outcome.found = true;
                outcome.found_by = Some(index);
                outcome.time_to_find_s = Some(now);
                outcome.time_after_report_s = outcome.first_report_s.map(|r| now - r);
                let who = if drones > 1 {
                    format!("drone {} ", Bus::id_of(index))
                } else {
                    String::new()
                };
                end = format!(
                    "{who}found the survivor at ({:.1}, {:.1}); drone at ({:.1}, {:.1}), {:.0} m flown",
                    ground.survivor.position.x,
                    ground.survivor.position.y,
                    position.x,
                    position.y,
                    outcome.distance_flown_m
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
        r.uav_track.push(pairs[0].position());
        r.survivor_track.push(ground.survivor.position);
    }
    outcome
}
