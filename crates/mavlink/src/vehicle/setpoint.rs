//! The setpoint streamer: SET_POSITION_TARGET_LOCAL_NED at a fixed rate, always the latest
//! target, a new one sent at once (at most four a period). PX4 treats a gap as offboard loss, so the stream never
//! waits on anything but its timer.

use super::{Message, VehicleLink};
use crate::dialect::{MavFrame, PositionTargetTypemask, SET_POSITION_TARGET_LOCAL_NED_DATA};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tokio::time::MissedTickBehavior;

/// A position target in the autopilot's local NED frame (metres), with an optional velocity
/// feed-forward (m/s, NED) and an optional yaw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    pub north: f32,
    pub east: f32,
    pub down: f32,
    /// The velocity to pass the position at (both autopilots add it to their position loop);
    /// `None`: position only, and the autopilot stops on it.
    pub velocity: Option<[f32; 3]>,
    pub yaw_rad: Option<f32>,
}

impl Setpoint {
    pub fn message(&self, target_system: u8, target_component: u8, time_boot_ms: u32) -> Message {
        use PositionTargetTypemask as M;
        // Position, and velocity when given: ignore acceleration and yaw rate (and yaw
        // unless given).
        let mut mask = M::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | M::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | M::POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
        if self.velocity.is_none() {
            mask |= M::POSITION_TARGET_TYPEMASK_VX_IGNORE
                | M::POSITION_TARGET_TYPEMASK_VY_IGNORE
                | M::POSITION_TARGET_TYPEMASK_VZ_IGNORE;
        }
        if self.yaw_rad.is_none() {
            mask |= M::POSITION_TARGET_TYPEMASK_YAW_IGNORE;
        }
        let [vx, vy, vz] = self.velocity.unwrap_or([0.0; 3]);
        Message::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms,
            x: self.north,
            y: self.east,
            z: self.down,
            vx,
            vy,
            vz,
            yaw: self.yaw_rad.unwrap_or(0.0),
            type_mask: mask,
            target_system,
            target_component,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            ..Default::default()
        })
    }
}

/// Streams the latest setpoint to the autopilot; `set(None)` stops the stream.
pub struct SetpointStreamer {
    target: watch::Sender<Option<Setpoint>>,
    sent: Arc<AtomicU64>,
    task: JoinHandle<()>,
}

impl SetpointStreamer {
    /// Starts streaming at `rate_hz` (clamped to 5..=50 Hz).
    pub fn start(link: VehicleLink, rate_hz: f64) -> Self {
        let (target, rx) = watch::channel(None);
        let sent = Arc::new(AtomicU64::new(0));
        let period = Duration::from_secs_f64(1.0 / rate_hz.clamp(5.0, 50.0));
        let task = tokio::spawn(stream(link, rx, period, sent.clone()));
        Self { target, sent, task }
    }

    pub fn set(&self, setpoint: Option<Setpoint>) {
        self.target.send_replace(setpoint);
    }

    pub fn current(&self) -> Option<Setpoint> {
        *self.target.borrow()
    }

    /// Setpoints sent so far.
    pub fn sent(&self) -> u64 {
        self.sent.load(Ordering::Relaxed)
    }
}

impl Drop for SetpointStreamer {
    fn drop(&mut self) {
        self.task.abort();
    }
}

async fn stream(
    link: VehicleLink,
    mut rx: watch::Receiver<Option<Setpoint>>,
    period: Duration,
    sent: Arc<AtomicU64>,
) {
    let started = tokio::time::Instant::now();
    let mut tick = tokio::time::interval(period);
    // After a stall, one send and back on the original beat: no burst of catch-up sends, and
    // no drift from timer lateness (which `Delay` would accumulate, tick after tick).
    tick.set_missed_tick_behavior(MissedTickBehavior::Skip);
    // New targets go out at once, but not faster than four a period: a flood of reports
    // (each one a new target) must not flood the autopilot's serial link in turn.
    let min_gap = period / 4;
    let mut last: Option<(tokio::time::Instant, Setpoint)> = None;
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            changed = rx.changed() => {
                if changed.is_err() {
                    return;
                }
                let latest = *rx.borrow_and_update();
                if let Some((at, previous)) = last {
                    if latest == Some(previous) {
                        // The same target again: the beat carries it.
                        continue;
                    }
                    // Targets arriving meanwhile are coalesced into the latest.
                    tokio::time::sleep_until(at + min_gap).await;
                }
                // A new target goes out now; the regular beat restarts from here.
                tick.reset();
            }
        }
        let setpoint = *rx.borrow_and_update();
        let (Some(setpoint), Some((system, component))) = (setpoint, link.autopilot()) else {
            continue;
        };
        let time_boot_ms = started.elapsed().as_millis() as u32;
        if link
            .send(&setpoint.message(system, component, time_boot_ms))
            .await
            .is_ok()
        {
            sent.fetch_add(1, Ordering::Relaxed);
            last = Some((tokio::time::Instant::now(), setpoint));
        }
    }
}
