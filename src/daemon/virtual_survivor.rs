//! The virtual survivor and the virtual world. The survivor (`[virtual_survivor]`) is one
//! simulated person the camera "sees" when the drone's footprint covers them, and an
//! observer who reports them once: field tests as in the paper use it in place of the vision
//! pipeline. The world (`[virtual_world]`, the demo's) is the simulator's own world of one
//! run of a scenario (`sim::Stage`): all its survivors, observers and false alarms, and its
//! camera rule.

use super::{Clock, HostEvent, VirtualSurvivorConfig, VirtualWorldConfig};
use crate::geo::Vec2;
use crate::mission::{Candidate, Event, SearchConfig};
use crate::planner::Sighting;
use crate::sim::Scenario;
use crate::sim::detect::Seen;
use crate::sim::models::Survivor;
use crate::sim::stage::Stage;
use crate::vehicle::VehicleLink;
use std::time::Duration;
use tokio::sync::mpsc;

/// The survivor moves, and the camera looks, this often in mission time.
const STEP_S: f64 = 0.05;

#[allow(clippy::too_many_arguments)]
pub async fn play(
    config: VirtualSurvivorConfig,
    search: SearchConfig,
    link: VehicleLink,
    events: mpsc::UnboundedSender<Event>,
    clock: Clock,
    follower: Option<mpsc::UnboundedSender<HostEvent>>,
    time_scale: f64,
    mission: tokio::sync::watch::Receiver<MissionView>,
) {
    // The configured rectangle: the virtual survivor plays the demo's and the tests' world.
    let Ok(area) = search.rectangle() else { return };
    let point = |p: [f64; 2]| Vec2::new(p[0], p[1]);
    let mut survivor = Survivor::moving(
        point(config.start_m),
        config.heading_deg,
        config.speed_mps,
        config.motion,
        config.heading_noise_deg,
        config.goal_m.map(point),
    );
    let observer = config.observer_m.map(point);
    let mut reported = false;
    let mut quiet_until = f64::NEG_INFINITY;
    let half = search.cell_m / 2.0;
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(config.seed);
    let mut tick = tokio::time::interval(Duration::from_secs_f64(
        STEP_S / time_scale.clamp(1.0, 1_000.0),
    ));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut last = clock.now_s();
    let mut next_track = last;
    loop {
        tick.tick().await;
        let now = clock.now_s();
        let dt = (now - last).max(0.0) * config.time_scale;
        last = now;
        if dt > 0.0 {
            survivor.step(&area, dt, &mut rng);
        }
        if now >= next_track {
            next_track = now + 1.0;
            if let Some(f) = &follower {
                let _ = f.send(HostEvent::Survivor {
                    time_s: now,
                    index: 0,
                    at: survivor.position,
                });
            }
        }
        let observed = match (observer, config.report_at_s) {
            (_, Some(at_s)) => now >= at_s,
            (Some(o), None) => survivor.position.distance(o) <= config.observer_radius_m,
            (None, None) => false,
        };
        if observed && !reported {
            reported = true;
            let sighting = Sighting {
                position: survivor.position,
                heading_deg: survivor.heading_deg,
                time_s: now,
                speed_mps: None,
                position_sigma_m: None,
                heading_sigma_deg: None,
            };
            log::info!(
                "virtual observer reports the survivor at ({:.1}, {:.1}) heading {:.0}",
                survivor.position.x,
                survivor.position.y,
                survivor.heading_deg
            );
            if events.send(Event::Sighting(sighting)).is_err() {
                return;
            }
        }
        let Some((uav, altitude_m)) = link.snapshot().mission_position() else {
            continue;
        };
        let d = survivor.position - uav;
        let airborne = altitude_m > 1.0;
        // Seen while the mission searches, as the simulator's camera counts a look (a
        // sighting in the climb is not latched and lost), until the mission has them.
        let (searching, found) = {
            let view = mission.borrow();
            let found = view
                .survivors
                .iter()
                .any(|s| s.distance(survivor.position) <= search.cell_m);
            (view.searching, found)
        };
        if config.visible
            && searching
            && !found
            && now >= quiet_until
            && airborne
            && d.x.abs() <= half
            && d.y.abs() <= half
        {
            quiet_until = now + QUIET_AFTER_DETECTION_S;
            if events.send(Event::Detection(survivor.position)).is_err() {
                return;
            }
        }
    }
}

/// What the virtual world's camera host knows of the mission: whether it is searching (a
/// detection counts then, as the simulator's host counts it), and the survivors it has
/// confirmed (mission frame), who are then found in the world.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MissionView {
    pub searching: bool,
    pub survivors: Vec<Vec2>,
}

/// After a detection, the camera asks nothing more for this long: the mission's answer (its
/// phase) takes a beat of the host's loop to come back.
const QUIET_AFTER_DETECTION_S: f64 = 1.0;

/// Plays the world of one run of a scenario beside the daemon: the simulator's `Stage`,
/// stepped in the scenario's fixed steps on the mission's clock, its reports sent to the
/// mission as sightings and what its camera sees over the vehicle as detections to confirm.
pub async fn play_world(
    config: VirtualWorldConfig,
    link: VehicleLink,
    events: mpsc::UnboundedSender<Event>,
    clock: Clock,
    follower: Option<mpsc::UnboundedSender<HostEvent>>,
    time_scale: f64,
    mission: tokio::sync::watch::Receiver<MissionView>,
) {
    let mut scenario = match Scenario::load(&config.scenario) {
        Ok(s) => s,
        Err(e) => {
            log::error!("virtual world: scenario {}: {e}", config.scenario);
            return;
        }
    };
    if let Some(n) = config.survivors {
        scenario.survivor.survivors = n;
    }
    let mut stage = match Stage::new(&scenario, config.seed, config.run, 1) {
        Ok(stage) => stage,
        Err(e) => {
            log::error!("virtual world: scenario {}: {e}", config.scenario);
            return;
        }
    };
    // The scenario's frame is the area's south-west corner; the mission's is home.
    let home = Vec2::new(scenario.uav.start_m[0], scenario.uav.start_m[1]);
    let footprint_m = scenario.footprint_m();
    log::info!(
        "virtual world: {} seed {} run {}: {} survivor(s), {} observer(s), {} false alarm place(s)",
        scenario.name,
        config.seed,
        config.run,
        stage.survivors().len(),
        stage.observers().len(),
        stage.sites.len()
    );
    let mut tick = tokio::time::interval(Duration::from_secs_f64(
        STEP_S / time_scale.clamp(1.0, 1_000.0),
    ));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let dt = stage.dt_s;
    let mut step: u64 = 0;
    let mut next_track = 0.0;
    let mut fired = Vec::new();
    // The detections told to the mission (mission frame) and what each was, to know which
    // survivor a confirmation found.
    let mut told: Vec<(Vec2, Seen)> = Vec::new();
    let mut confirmed = 0;
    let mut quiet_until = f64::NEG_INFINITY;
    loop {
        tick.tick().await;
        let now = clock.now_s();
        let searching = {
            let view = mission.borrow();
            for &at in view.survivors.iter().skip(confirmed) {
                let which =
                    told.iter()
                        .filter(|(p, _)| p.distance(at) <= 1.0)
                        .find_map(|(_, seen)| match seen {
                            Seen::Survivor(w) => Some(*w),
                            Seen::FalseAlarm(_) => None,
                        });
                // A survivor confirmed before a restart was told by the life before: the
                // one standing nearest, within a footprint.
                let which = which.or_else(|| {
                    stage
                        .survivors()
                        .iter()
                        .enumerate()
                        .filter(|(w, _)| !stage.ground.found[*w])
                        .map(|(w, s)| (w, (s.position - home).distance(at)))
                        .filter(|&(_, d)| d <= footprint_m)
                        .min_by(|a, b| a.1.total_cmp(&b.1))
                        .map(|(w, _)| w)
                });
                if let Some(w) = which {
                    stage.found(w);
                }
            }
            confirmed = view.survivors.len();
            view.searching
        };
        let placed = link.snapshot().mission_position();
        let (drone, flying) = match placed {
            Some((p, altitude_m)) => (home + p, altitude_m > 1.0),
            None => (home, false),
        };
        // Catch up with the clock in the simulator's steps, each ending at step * dt as there.
        while (step + 1) as f64 * dt <= now {
            step += 1;
            let t = step as f64 * dt;
            for report in stage.step(t) {
                if report.observer as u64 % u64::from(config.fleet_size)
                    != u64::from(config.drone_rank)
                {
                    continue;
                }
                let mut sighting = report.sighting;
                sighting.position = sighting.position - home;
                log::info!(
                    "virtual observer {} reports a survivor at ({:.1}, {:.1}) heading {:.0}",
                    report.observer,
                    sighting.position.x,
                    sighting.position.y,
                    sighting.heading_deg
                );
                if events.send(Event::Sighting(sighting)).is_err() {
                    return;
                }
            }
            let seen = stage.look(0, drone, flying, &mut fired);
            if !searching || t < quiet_until {
                continue;
            }
            // One question at a time, as the simulator asks: a survivor first.
            let question = seen
                .into_iter()
                .chain(fired.iter().map(|&i| (Seen::FalseAlarm(i), stage.sites[i])))
                .next();
            if let Some((what, at)) = question {
                let at = at - home;
                quiet_until = t + QUIET_AFTER_DETECTION_S;
                told.push((at, what));
                if let Some(f) = &follower {
                    let _ = f.send(HostEvent::Sighted {
                        time_s: t,
                        at,
                        survivor: matches!(what, Seen::Survivor(_)),
                    });
                }
                let candidate = Candidate {
                    position: at,
                    sigma_m: None,
                    class_id: crate::report::class::PERSON,
                    confidence: 1.0,
                };
                if events.send(Event::Candidate(candidate)).is_err() {
                    return;
                }
            }
        }
        if now >= next_track {
            next_track = now + 1.0;
            if let Some(f) = &follower {
                for (index, survivor) in stage.survivors().iter().enumerate() {
                    let _ = f.send(HostEvent::Survivor {
                        time_s: now,
                        index,
                        at: survivor.position - home,
                    });
                }
            }
        }
    }
}
