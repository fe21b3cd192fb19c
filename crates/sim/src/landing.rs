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
