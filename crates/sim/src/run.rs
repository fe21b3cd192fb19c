//! One seeded run of one strategy in one scenario, flown by the mission through `Pair`.

use crate::models::{Camera, Observer, Survivor};
use crate::pair::{Ground, Pair, VIEW_EVERY_S};
use crate::scenario::Scenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sarpilot_core::geo::Vec2;
use sarpilot_core::mission::ObserverConfig;
use sarpilot_core::planner::{Grid, StrategyKind};
use serde::Serialize;

/// What happened in one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunOutcome {
    pub run: u64,
    pub strategy: &'static str,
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
    /// Wall-clock time spent in `Mission::handle`, its calls and the longest call, for the
    /// decision-time metric.
    #[serde(skip)]
    pub decision_time_s: f64,
    #[serde(skip)]
    pub decisions: u64,
    #[serde(skip)]
    pub decision_max_s: f64,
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
            position: Vec2::new(rng.random_range(0.0..=w), rng.random_range(0.0..=h)),
            radius_m,
            reported: false,
        });
    }
    let s = &scenario.survivor;
    let start = match (s.start_m, s.start_at_observer, observers.first()) {
        (Some(p), _, _) => Vec2::new(p[0], p[1]),
        (None, true, Some(first)) => first.position,
        _ => Vec2::new(rng.random_range(0.0..=w), rng.random_range(0.0..=h)),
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
    let mut ground = Ground {
        scenario,
        grid,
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
    let mut pair = match Pair::with_config(scenario, config) {
        Ok(pair) => pair,
        Err(e) => unreachable!("a valid scenario makes a valid mission: {e}"),
    };
    pair.keep_notes = recording.is_some();
    if let Some(r) = recording.as_deref_mut() {
        let home = pair.position();
        r.events.push(TraceEvent {
            time_s: 0.0,
            what: format!(
                "on the ground at ({:.1}, {:.1}), {}; the mission's own lines place things from there (east, north)",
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
        found: false,
        time_to_find_s: None,
        first_report_s: None,
        time_after_report_s: None,
        distance_flown_m: 0.0,
        iterations: 0,
        reports: 0,
        flight_time_s: scenario.uav.flight_time_s,
        decision_time_s: 0.0,
        decisions: 0,
        decision_max_s: 0.0,
    };
    let mut gotos_at_report = 0;
    let mut end = "flight time limit reached, survivor not found".to_string();
    pair.start(0.0);
    let mut last_position = pair.position();
    for step in 1..=steps {
        let now = step as f64 * dt;
        for report in ground.step(now, dt, &mut rng) {
            outcome.reports += 1;
            if outcome.first_report_s.is_none() {
                outcome.first_report_s = Some(now);
                gotos_at_report = pair.gotos;
            }
            if let Some(r) = recording.as_deref_mut() {
                let s = report.sighting;
                r.events.push(TraceEvent {
                    time_s: now,
                    what: format!(
                        "report from observer {}: survivor at ({:.1}, {:.1}) heading {:.0} deg, seen at {:.1} s",
                        report.observer, s.position.x, s.position.y, s.heading_deg, s.time_s
                    ),
                });
            }
            pair.sighting(report.sighting, now);
        }
        pair.step(dt, now, step % view_every == 0);
        let position = pair.position();
        outcome.distance_flown_m += position.distance(last_position);
        last_position = position;
        if step % track_every == 0
            && let Some(r) = recording.as_deref_mut()
        {
            r.uav_track.push(position);
            r.survivor_track.push(ground.survivor.position);
        }
        // The camera looks down from the air; a look may miss (detection probability).
        let seen = pair.in_air()
            && camera.sees(position, ground.survivor.position)
            && (detect_per_step >= 1.0 || detection_rng.random::<f64>() < detect_per_step);
        if seen && pair.mission.phase().is_searching() {
            pair.detection(ground.survivor.position, now);
            outcome.found = true;
            outcome.time_to_find_s = Some(now);
            outcome.time_after_report_s = outcome.first_report_s.map(|r| now - r);
            end = format!(
                "found the survivor at ({:.1}, {:.1}); drone at ({:.1}, {:.1}), {:.0} m flown",
                ground.survivor.position.x,
                ground.survivor.position.y,
                position.x,
                position.y,
                outcome.distance_flown_m
            );
            break;
        }
        if !pair.looking() {
            end = format!(
                "the mission stopped looking ({}), survivor not found",
                pair.mission.phase()
            );
            break;
        }
    }
    outcome.iterations = if outcome.first_report_s.is_some() {
        pair.gotos - gotos_at_report
    } else {
        0
    };
    outcome.decision_time_s = pair.handle_time_s;
    outcome.decisions = pair.handle_calls;
    outcome.decision_max_s = pair.handle_max_s;
    if let Some(r) = recording {
        r.events.extend(
            pair.notes
                .drain(..)
                .map(|(time_s, what)| TraceEvent { time_s, what }),
        );
        r.events.push(TraceEvent {
            time_s: outcome.time_to_find_s.unwrap_or(scenario.uav.flight_time_s),
            what: end,
        });
        r.events.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
        r.uav_track.push(pair.position());
        r.survivor_track.push(ground.survivor.position);
    }
    outcome
}
