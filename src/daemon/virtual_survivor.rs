//! The virtual survivor and observer: a simulated person the real camera "sees" when the
//! drone's footprint covers them, and an observer who reports them once. Field tests as in the
//! paper, and the demo, use it in place of the vision pipeline.

use super::VirtualSurvivorConfig;
use crate::geo::Vec2;
use crate::mission::{Event, SearchConfig};
use crate::planner::Sighting;
use crate::sim::models::Survivor;
use crate::sim::scenario::Motion;
use crate::vehicle::VehicleLink;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

pub async fn play(
    config: VirtualSurvivorConfig,
    search: SearchConfig,
    link: VehicleLink,
    events: mpsc::UnboundedSender<Event>,
    started: Instant,
) {
    let Ok(grid) = search.grid() else { return };
    let start = Vec2::new(config.start_m[0], config.start_m[1]);
    let mut survivor = Survivor::moving(
        start,
        config.heading_deg,
        config.speed_mps,
        Motion::Straight,
        0.0,
        None,
    );
    let observer = config.observer_m.map(|p| Vec2::new(p[0], p[1]));
    let mut reported = false;
    let mut seen = false;
    let half = search.cell_m / 2.0;
    // Straight motion draws no random numbers; the model takes an RNG for wandering.
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let step = Duration::from_millis(50);
    let mut tick = tokio::time::interval(step);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tick.tick().await;
        survivor.step(&grid, step.as_secs_f64() * config.time_scale, &mut rng);
        let now = started.elapsed().as_secs_f64();
        if let Some(o) = observer
            && !reported
            && survivor.position.distance(o) <= config.observer_radius_m
        {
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
