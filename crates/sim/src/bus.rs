//! The fleet's message bus in virtual time: each message goes to every other drone after a
//! delay, unless it is dropped or the fleet is partitioned. A stand-in for Zenoh over a mesh
//! radio, with the faults a radio has.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sarpilot_core::fleet::{DroneId, FleetMessage, FleetNews};

/// How the simulated fleet bus carries messages.
#[derive(Debug, Clone, PartialEq)]
pub struct BusParams {
    /// From send to delivery.
    pub delay_s: f64,
    /// The chance a message to one drone is lost.
    pub loss: f64,
    /// While one of these `(from, until)` lasts, the fleet is cut in two halves (the lower
    /// ids and the higher) that do not hear each other.
    pub partitions: Vec<(f64, f64)>,
}

impl Default for BusParams {
    fn default() -> Self {
        Self {
            delay_s: 0.2,
            loss: 0.0,
            partitions: Vec::new(),
        }
    }
}

struct InFlight {
    deliver_at_s: f64,
    to: usize,
    message: FleetMessage,
}

/// Messages on their way, and the draws that drop them.
pub struct Bus {
    params: BusParams,
    drones: usize,
    in_flight: Vec<InFlight>,
    rng: ChaCha8Rng,
    pub sent: u64,
    pub dropped: u64,
}

impl Bus {
    pub fn new(params: BusParams, drones: usize, seed: u64, run: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xB05_F1EE7);
        rng.set_stream(run);
        Self {
            params,
            drones,
            in_flight: Vec::new(),
            rng,
            sent: 0,
            dropped: 0,
        }
    }

    /// The drone at `index` has id `index + 1`.
    pub fn id_of(index: usize) -> DroneId {
        DroneId::try_from(index + 1).unwrap_or(DroneId::MAX)
    }

    fn partitioned(&self, a: usize, b: usize, now: f64) -> bool {
        let half = self.drones.div_ceil(2);
        (a < half) != (b < half)
            && self
                .params
                .partitions
                .iter()
                .any(|&(from, until)| now >= from && now < until)
    }

    /// Drone `from` sends `news` now.
    pub fn send(&mut self, from: usize, news: FleetNews, now: f64) {
        for to in (0..self.drones).filter(|&to| to != from) {
            self.sent += 1;
            if self.partitioned(from, to, now)
                || (self.params.loss > 0.0 && self.rng.random::<f64>() < self.params.loss)
            {
                self.dropped += 1;
                continue;
            }
            self.in_flight.push(InFlight {
                deliver_at_s: now + self.params.delay_s,
                to,
                message: FleetMessage {
                    from: Self::id_of(from),
                    sent_s: now,
                    news,
                },
            });
        }
    }

    /// The messages due by `now`, with the index of the drone each is for.
    pub fn due(&mut self, now: f64) -> Vec<(usize, FleetMessage)> {
        let (due, later): (Vec<_>, Vec<_>) = self
            .in_flight
            .drain(..)
            .partition(|m| m.deliver_at_s <= now);
        self.in_flight = later;
        due.into_iter().map(|m| (m.to, m.message)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sarpilot_core::geo::Vec2;

    fn look() -> FleetNews {
        FleetNews::Looked {
            centre: Vec2::new(1.0, 2.0),
        }
    }

    #[test]
    fn a_message_reaches_every_other_drone_after_the_delay() {
        let mut bus = Bus::new(BusParams::default(), 3, 1, 0);
        bus.send(1, look(), 10.0);
        assert!(bus.due(10.1).is_empty());
        let mut due = bus.due(10.2);
        due.sort_by_key(|(to, _)| *to);
        let to: Vec<usize> = due.iter().map(|(to, _)| *to).collect();
        assert_eq!(to, vec![0, 2]);
        assert!(due.iter().all(|(_, m)| m.from == 2 && m.sent_s == 10.0));
    }

    #[test]
    fn a_partition_cuts_the_halves_apart_until_it_heals() {
        let params = BusParams {
            partitions: vec![(5.0, 8.0)],
            ..BusParams::default()
        };
        let mut bus = Bus::new(params, 4, 1, 0);
        bus.send(0, look(), 6.0);
        let to: Vec<usize> = bus.due(7.0).iter().map(|(to, _)| *to).collect();
        assert_eq!(to, vec![1], "only drone 0's own half");
        bus.send(0, look(), 8.0);
        assert_eq!(bus.due(9.0).len(), 3);
        assert_eq!(bus.dropped, 2);
    }

    #[test]
    fn loss_drops_about_its_share() {
        let params = BusParams {
            loss: 0.3,
            ..BusParams::default()
        };
        let mut bus = Bus::new(params, 2, 7, 0);
        for i in 0..10_000 {
            bus.send(0, look(), f64::from(i));
        }
        let share = bus.dropped as f64 / bus.sent as f64;
        assert!((0.28..0.32).contains(&share), "{share}");
    }
}
