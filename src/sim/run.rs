//! One seeded run of one strategy in one scenario.

use super::models::{Observer, PendingReport, Survivor, Uav, observe};
use super::scenario::Scenario;
use crate::geo::Vec2;
use crate::planner::{Context, Grid, StrategyKind};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::time::Instant;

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
    /// Wall-clock time spent in the strategy's decisions, for the decision-time metric.
    #[serde(skip)]
    pub decision_time_s: f64,
    #[serde(skip)]
    pub decisions: u64,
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

/// Runs `kind` on run number `run` of `scenario`. Deterministic for a given seed and run.
pub fn run_once(
    scenario: &Scenario,
    grid: &Grid,
    kind: StrategyKind,
    seed: u64,
    run: u64,
    mut recording: Option<&mut Recording>,
) -> RunOutcome {
    let World {
        mut survivor,
        mut observers,
        mut rng,
    } = world(scenario, seed, run);
    // Detection draws come from their own stream so they do not shift the world's.
    let mut detection_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_DE7E_C7ED);
    detection_rng.set_stream(run);

    let start = Vec2::new(scenario.uav.start_m[0], scenario.uav.start_m[1]);
    let mut uav = Uav::new(scenario, start);
    let mut strategy = kind.build(grid.clone());
    let dt = scenario.sim.dt_s;
    let steps = (scenario.uav.flight_time_s / dt).ceil() as u64;
    let acceptance = scenario.acceptance_radius_m();
    let u = &scenario.uav;
    let detect_per_step = 1.0 - (1.0 - u.detection_probability).powf(u.looks_per_s * dt);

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
        decision_time_s: 0.0,
        decisions: 0,
    };
    let trace = |rec: &mut Option<&mut Recording>, time_s: f64, what: String| {
        if let Some(r) = rec.as_deref_mut() {
            r.events.push(TraceEvent { time_s, what });
        }
    };
    if let Some(r) = recording.as_deref_mut() {
        r.observers = observers.iter().map(|o| o.position).collect();
    }
    trace(
        &mut recording,
        0.0,
        format!(
            "take-off at ({:.1}, {:.1}), patrolling ({})",
            start.x,
            start.y,
            kind.name()
        ),
    );

    let timed = |outcome: &mut RunOutcome, f: &mut dyn FnMut() -> Option<Vec2>| {
        let began = Instant::now();
        let result = f();
        outcome.decision_time_s += began.elapsed().as_secs_f64();
        outcome.decisions += 1;
        result
    };

    let cruise_speed_mps = scenario.uav.max_speed_mps;
    let mut ctx = Context {
        now_s: 0.0,
        uav: start,
        cruise_speed_mps,
    };
    let mut target = timed(&mut outcome, &mut || strategy.next_target(&ctx));
    let mut pending: Vec<PendingReport> = Vec::new();
    let sample_every = ((1.0 / dt).round() as u64).max(1);

    for step in 1..=steps {
        let now = step as f64 * dt;
        survivor.step(grid, dt, &mut rng);
        observe(
            &mut observers,
            &survivor,
            now,
            scenario,
            grid,
            &mut rng,
            &mut pending,
        );

        ctx = Context {
            now_s: now,
            uav: uav.position(),
            cruise_speed_mps,
        };
        let mut index = 0;
        while index < pending.len() {
            if pending[index].deliver_at_s > now {
                index += 1;
                continue;
            }
            let report = pending.swap_remove(index);
            outcome.reports += 1;
            outcome.first_report_s.get_or_insert(now);
            let s = report.sighting;
            trace(
                &mut recording,
                now,
                format!(
                    "report from observer {}: survivor at ({:.1}, {:.1}) heading {:.0} deg, seen at {:.1} s",
                    report.observer, s.position.x, s.position.y, s.heading_deg, s.time_s
                ),
            );
            let began = Instant::now();
            let accepted = strategy.on_sighting(&s, &ctx);
            outcome.decision_time_s += began.elapsed().as_secs_f64();
            match accepted {
                Ok(()) => {
                    target = timed(&mut outcome, &mut || strategy.next_target(&ctx));
                    outcome.iterations += 1;
                    trace(
                        &mut recording,
                        now,
                        format!("{} search begins", kind.name()),
                    );
                }
                Err(error) => trace(&mut recording, now, format!("report rejected: {error}")),
            }
        }

        outcome.distance_flown_m += uav.step(target, dt);
        ctx.uav = uav.position();
        if let Some(t) = target
            && uav.position().distance(t) <= acceptance
        {
            strategy.on_looked(t, &ctx);
            target = timed(&mut outcome, &mut || strategy.next_target(&ctx));
            if outcome.first_report_s.is_some() {
                outcome.iterations += 1;
            }
        }

        if step % sample_every == 0 {
            // The camera looks continuously; strategies that learn from empty looks hear of
            // them once a second (as the mission tells them in flight).
            if outcome.first_report_s.is_some() {
                let began = Instant::now();
                strategy.on_looked(uav.position(), &ctx);
                outcome.decision_time_s += began.elapsed().as_secs_f64();
            }
            if let Some(r) = recording.as_deref_mut() {
                r.uav_track.push(uav.position());
                r.survivor_track.push(survivor.position);
            }
        }

        if uav.sees(survivor.position)
            && (detect_per_step >= 1.0 || detection_rng.random::<f64>() < detect_per_step)
        {
            outcome.found = true;
            outcome.time_to_find_s = Some(now);
            outcome.time_after_report_s = outcome.first_report_s.map(|r| now - r);
            trace(
                &mut recording,
                now,
                format!(
                    "found the survivor at ({:.1}, {:.1}); drone at ({:.1}, {:.1}), {:.0} m flown",
                    survivor.position.x,
                    survivor.position.y,
                    uav.position().x,
                    uav.position().y,
                    outcome.distance_flown_m
                ),
            );
            break;
        }
    }
    if !outcome.found {
        trace(
            &mut recording,
            scenario.uav.flight_time_s,
            "flight time limit reached, survivor not found".to_string(),
        );
    }
    if let Some(r) = recording {
        r.uav_track.push(uav.position());
        r.survivor_track.push(survivor.position);
    }
    outcome
}
