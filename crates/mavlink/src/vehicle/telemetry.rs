//! Asking the autopilot for the telemetry the mission reads, and knowing when it is missing.
//! ArduPilot sends nothing but its heartbeat until asked (stream rates default to 0), sends
//! EXTENDED_SYS_STATE only when asked by interval, and has no local position or home until
//! its EKF has an origin; a rebooted autopilot forgets what it was asked. So: ask after the
//! first heartbeat, after every reconnect and reboot; check that each message arrives; ask
//! again for what does not; say by name what is missing and what follows from it.

use super::{LinkStatus, VehicleLink};
use crate::dialect::MavCmd;
use std::collections::BTreeMap;
use std::time::Duration;

/// A message the mission reads, the rate it wants, and what its absence means.
#[derive(Debug, Clone, Copy)]
pub struct Wanted {
    pub id: u32,
    pub name: &'static str,
    pub rate_hz: f32,
    pub without_it: &'static str,
}

/// What the mission reads, at the rates it needs (MAV_CMD_SET_MESSAGE_INTERVAL).
pub const WANTED: [Wanted; 7] = [
    Wanted {
        id: 32,
        name: "LOCAL_POSITION_NED",
        rate_hz: 20.0,
        without_it: "no position: the mission cannot fly (the EKF may have no origin yet)",
    },
    Wanted {
        id: 33,
        name: "GLOBAL_POSITION_INT",
        rate_hz: 5.0,
        without_it: "no global position: height above home from the local frame only",
    },
    Wanted {
        id: 1,
        name: "SYS_STATUS",
        rate_hz: 1.0,
        without_it: "no battery level: the battery failsafe cannot run",
    },
    Wanted {
        id: 242,
        name: "HOME_POSITION",
        rate_hz: 0.5,
        without_it: "no home: preflight waits (the autopilot sets home with a GPS fix)",
    },
    Wanted {
        id: 245,
        name: "EXTENDED_SYS_STATE",
        rate_hz: 2.0,
        without_it: "landing inferred from disarm and altitude",
    },
    Wanted {
        id: 24,
        name: "GPS_RAW_INT",
        rate_hz: 1.0,
        without_it: "no GPS fix report: preflight waits",
    },
    Wanted {
        id: 30,
        name: "ATTITUDE",
        // With LOCAL_POSITION_NED, the pose an image detection is placed from: fast enough
        // to interpolate between two samples at a frame's time.
        rate_hz: 50.0,
        without_it: "no attitude: image detections cannot be placed on the ground",
    },
];

/// One-off requests (MAV_CMD_REQUEST_MESSAGE): home at once rather than at the next
/// interval, and the autopilot's version for the log.
const REQUESTED_ONCE: [u32; 2] = [242, 148];

/// A message that has not come this long after it was asked for is missing, and is asked
/// for again as often.
pub const MISSING_AFTER: Duration = Duration::from_secs(5);

/// Whether each wanted message is arriving, by id.
#[derive(Debug, Default)]
pub struct Watch {
    asked_at: BTreeMap<u32, f64>,
    reported_missing: BTreeMap<u32, bool>,
}

/// What the watch found at one look.
#[derive(Debug, PartialEq, Eq)]
pub enum Finding {
    /// Still missing after `MISSING_AFTER`: ask again; `first` says whether to log it.
    Missing { wanted: usize, first: bool },
    /// Was reported missing and now arrives.
    Arriving { wanted: usize },
}

impl Watch {
    pub fn asked(&mut self, id: u32, at: f64) {
        self.asked_at.insert(id, at);
    }

    /// Forget what was asked (a reconnect or a reboot): everything is asked again.
    pub fn reset(&mut self) {
        self.asked_at.clear();
    }

    /// Compares what was asked with what `seen` (last arrival per id) says came; times are
    /// seconds on the link's clock.
    pub fn look(&mut self, seen: &BTreeMap<u32, f64>, now: f64) -> Vec<Finding> {
        let missing_after = MISSING_AFTER.as_secs_f64();
        let mut findings = Vec::new();
        for (index, wanted) in WANTED.iter().enumerate() {
            let Some(&asked) = self.asked_at.get(&wanted.id) else {
                continue;
            };
            let period = 1.0 / f64::from(wanted.rate_hz);
            let fresh = seen
                .get(&wanted.id)
                .is_some_and(|&at| now - at <= missing_after + period);
            let was_missing = self.reported_missing.get(&wanted.id).copied() == Some(true);
            if fresh {
                if was_missing {
                    self.reported_missing.insert(wanted.id, false);
                    findings.push(Finding::Arriving { wanted: index });
                }
            } else if now - asked >= missing_after {
                findings.push(Finding::Missing {
                    wanted: index,
                    first: !was_missing,
                });
                self.reported_missing.insert(wanted.id, true);
            }
        }
        findings
    }
}

async fn ask(link: &VehicleLink, wanted: &Wanted) {
    if let Err(e) = link.set_message_rate(wanted.id, wanted.rate_hz).await {
        log::warn!(
            "autopilot did not take SET_MESSAGE_INTERVAL for {}: {e}",
            wanted.name
        );
    }
}

async fn ask_everything(link: &VehicleLink, watch: &mut Watch) {
    for wanted in &WANTED {
        ask(link, wanted).await;
        watch.asked(wanted.id, link.now_s());
    }
    for id in REQUESTED_ONCE {
        let params = [id as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        if let Err(e) = link.command(MavCmd::MAV_CMD_REQUEST_MESSAGE, params).await {
            log::debug!("REQUEST_MESSAGE {id}: {e}");
        }
    }
    log::info!(
        "asked the autopilot for {}",
        WANTED.map(|w| w.name).join(", ")
    );
}

/// Runs for the life of the link: asks, watches, asks again.
pub async fn keep(link: VehicleLink) {
    let mut status = link.status();
    let mut watch = Watch::default();
    let mut reboots = 0;
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut asked = false;
    loop {
        tokio::select! {
            changed = status.changed() => {
                if changed.is_err() {
                    return;
                }
                if *status.borrow_and_update() != LinkStatus::Up {
                    continue;
                }
                // Up, for the first time or back after a loss (the autopilot may have rebooted
                // or the radio reconnected): ask now, not at the next tick, as a restarted
                // daemon streams again only once the position arrives.
                asked = false;
            }
            _ = tick.tick() => {}
        }
        let state = link.snapshot();
        if state.system_id.is_none() {
            continue;
        }
        if state.reboots != reboots {
            reboots = state.reboots;
            log::warn!("autopilot rebooted: asking for telemetry again");
            asked = false;
        }
        if !asked {
            watch.reset();
            ask_everything(&link, &mut watch).await;
            asked = true;
            continue;
        }
        let now = link.now_s();
        for finding in watch.look(&state.seen, now) {
            match finding {
                Finding::Missing { wanted, first } => {
                    let w = &WANTED[wanted];
                    if first {
                        log::warn!(
                            "no {} after {} s: {}; asking again",
                            w.name,
                            MISSING_AFTER.as_secs(),
                            w.without_it
                        );
                    }
                    ask(&link, w).await;
                    if w.id == 242 {
                        let params = [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
                        let _ = link.command(MavCmd::MAV_CMD_REQUEST_MESSAGE, params).await;
                    }
                    // Looked at again once MISSING_AFTER has passed.
                    watch.asked(w.id, now);
                }
                Finding::Arriving { wanted } => {
                    log::info!("{} now arriving", WANTED[wanted].name);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_message_asked_for_and_not_seen_is_missing_once_then_arriving() {
        let t0 = 50.0;
        let mut watch = Watch::default();
        watch.asked(245, t0);
        let mut seen = BTreeMap::new();
        assert!(watch.look(&seen, t0 + 2.0).is_empty());
        let later = t0 + MISSING_AFTER.as_secs_f64() + 0.01;
        assert_eq!(
            watch.look(&seen, later),
            vec![Finding::Missing {
                wanted: 4,
                first: true
            }]
        );
        assert_eq!(
            watch.look(&seen, later + 0.01),
            vec![Finding::Missing {
                wanted: 4,
                first: false
            }]
        );
        seen.insert(245, later);
        assert_eq!(
            watch.look(&seen, later + 0.02),
            vec![Finding::Arriving { wanted: 4 }]
        );
        assert!(watch.look(&seen, later + 0.03).is_empty());
    }

    #[test]
    fn nothing_is_missing_before_it_was_asked_for() {
        let mut watch = Watch::default();
        assert!(watch.look(&BTreeMap::new(), 7.0).is_empty());
    }
}
