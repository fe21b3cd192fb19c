//! The virtual survivor and observer: a simulated person the real camera "sees" when the
//! drone's footprint covers them, and an observer who reports them once. Field tests as in the
//! paper, and the demo, use it in place of the vision pipeline. The person is the simulator's
//! survivor model, stepped in mission time, so the demo and `sim` walk the same survivor.

use super::{Clock, HostEvent, VirtualSurvivorConfig};
use crate::geo::Vec2;
use crate::mission::{Event, SearchConfig};
use crate::planner::Sighting;
use crate::sim::models::Survivor;
use crate::vehicle::VehicleLink;
use std::time::Duration;
use tokio::sync::mpsc;

/// The survivor moves, and the camera looks, this often in mission time.
const STEP_S: f64 = 0.05;

pub async fn play(
    config: VirtualSurvivorConfig,
    search: SearchConfig,
    link: VehicleLink,
    events: mpsc::UnboundedSender<Event>,
    clock: Clock,
    follower: Option<mpsc::UnboundedSender<HostEvent>>,
    time_scale: f64,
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
    let mut seen = false;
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
        if config.visible && !seen && airborne && d.x.abs() <= half && d.y.abs() <= half {
            seen = true;
            if events.send(Event::Detection(survivor.position)).is_err() {
                return;
            }
        }
    }
}
