//! Flight procedures on top of the link: arming, take-off, external (offboard / guided)
//! control, return and landing, in each autopilot's own way.

use super::{CommandError, Flavour, FlightMode, Setpoint, SetpointStreamer, VehicleLink};
use crate::dialect::MavCmd;
use log::info;
use std::time::Duration;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FlightError {
    #[error(transparent)]
    Command(#[from] CommandError),
    #[error("timed out waiting for {0}")]
    Timeout(&'static str),
    #[error("autopilot not identified yet")]
    NoAutopilot,
    #[error("the climb stalled at {0:.1} m, still near the ground")]
    ClimbStalled(f32),
    /// The autopilot would not arm: its pre-arm checks, in its own words (STATUSTEXT).
    #[error("the autopilot refused to arm ({result:?}): {reason}")]
    ArmRefused {
        result: crate::dialect::MavResult,
        reason: String,
    },
}

/// How long after a refused arm the autopilot's STATUSTEXTs saying why are waited for (both
/// send them around the COMMAND_ACK).
const ARM_REASON_WAIT: Duration = Duration::from_millis(300);

/// How a take-off ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Climb {
    /// Height above home reached.
    pub altitude_m: f32,
    /// The climb stopped below the altitude asked for.
    pub stalled: bool,
}

/// A climb that gains less than this in `CLIMB_STALL_WINDOW` has stalled (a vertical
/// geofence, a capped take-off altitude).
const CLIMB_STALL_GAIN_M: f32 = 0.3;
const CLIMB_STALL_WINDOW: Duration = Duration::from_secs(8);
/// Below this height a stalled climb never got off the ground.
const MIN_FLYING_HEIGHT_M: f32 = 1.5;

/// PX4 refuses OFFBOARD unless setpoints have streamed for longer than this.
pub const PX4_OFFBOARD_PRESTREAM: Duration = Duration::from_millis(1200);
/// A climb has reached its altitude at this share of it.
pub const CLIMB_DONE_FRACTION: f64 = 0.9;

/// The COMMAND_LONGs the host flies with, as (command, params): one encoding for the daemon's
/// `Flight` and the simulator's pair.
pub mod command {
    use super::{Flavour, FlightMode, MavCmd};

    /// DO_SET_MODE with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and the flavour's mode numbers.
    pub fn set_mode(flavour: Flavour, mode: FlightMode) -> (MavCmd, [f32; 7]) {
        let (main, sub) = flavour.set_mode_params(mode);
        (
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, main, sub, 0.0, 0.0, 0.0, 0.0],
        )
    }

    pub fn arm(arm: bool) -> (MavCmd, [f32; 7]) {
        let param1 = if arm { 1.0 } else { 0.0 };
        (
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [param1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    }

    /// NAV_TAKEOFF to `altitude` (ArduPilot: above home; PX4: above mean sea level).
    pub fn take_off(altitude: f32) -> (MavCmd, [f32; 7]) {
        let nan = f32::NAN;
        (
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, nan, nan, nan, altitude],
        )
    }

    pub fn land() -> (MavCmd, [f32; 7]) {
        let nan = f32::NAN;
        (
            MavCmd::MAV_CMD_NAV_LAND,
            [0.0, 0.0, 0.0, nan, nan, nan, nan],
        )
    }

    pub fn return_to_launch() -> (MavCmd, [f32; 7]) {
        (MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7])
    }
}

/// The vehicle as the mission flies it: one link and one setpoint stream.
pub struct Flight {
    pub link: VehicleLink,
    pub setpoints: SetpointStreamer,
    _telemetry: super::link::TaskGuard,
}

impl Flight {
    /// Starts the setpoint streamer and the telemetry keeper (which asks the autopilot for
    /// what the mission reads, and again after reconnects and reboots).
    pub fn new(link: VehicleLink, setpoint_rate_hz: f64) -> Self {
        let setpoints = SetpointStreamer::start(link.clone(), setpoint_rate_hz);
        let keeper = tokio::spawn(super::telemetry::keep(link.clone()));
        Self {
            link,
            setpoints,
            _telemetry: super::link::TaskGuard::one(keeper),
        }
    }

    fn flavour(&self) -> Result<Flavour, FlightError> {
        self.link.snapshot().flavour.ok_or(FlightError::NoAutopilot)
    }

    /// Waits for the autopilot's first heartbeat.
    pub async fn wait_for_autopilot(&self, timeout: Duration) -> Result<Flavour, FlightError> {
        self.link
            .wait_for(timeout, |s| s.flavour.is_some())
            .await
            .and_then(|s| s.flavour)
            .ok_or(FlightError::Timeout("the autopilot's heartbeat"))
    }

    pub async fn set_mode(&self, mode: FlightMode) -> Result<(), FlightError> {
        let (cmd, params) = command::set_mode(self.flavour()?, mode);
        self.link.command(cmd, params).await?;
        Ok(())
    }

    /// Arms; a refusal comes back with the autopilot's reasons (ArduPilot "PreArm: ...",
    /// PX4 "Arming denied: ..."), heard from the command on.
    pub async fn arm(&self) -> Result<(), FlightError> {
        let (cmd, params) = command::arm(true);
        let mut frames = self.link.frames();
        let result = match self.link.command(cmd, params).await {
            Ok(()) => return Ok(()),
            Err(CommandError::Rejected { result, .. }) => result,
            Err(e) => return Err(e.into()),
        };
        let mut reasons = Vec::new();
        let autopilot = self.link.autopilot().map(|(system, _)| u32::from(system));
        let _ = tokio::time::timeout(ARM_REASON_WAIT, async {
            loop {
                match frames.recv().await {
                    Ok(frame) => {
                        if Some(frame.header.system_id) == autopilot
                            && let super::Message::STATUSTEXT(t) = &frame.message
                        {
                            let text = t.text.to_str().unwrap_or("").trim_end_matches('\0');
                            if !text.is_empty() && !reasons.iter().any(|r| r == text) {
                                reasons.push(text.to_string());
                            }
                        }
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => continue,
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => return,
                }
            }
        })
        .await;
        let reason = if reasons.is_empty() {
            "it said nothing more".to_string()
        } else {
            reasons.join("; ")
        };
        Err(FlightError::ArmRefused { result, reason })
    }

    pub async fn disarm(&self) -> Result<(), FlightError> {
        let (cmd, params) = command::arm(false);
        self.link.command(cmd, params).await?;
        Ok(())
    }

    /// Arms and climbs to `altitude_m` above home: ArduPilot in GUIDED with NAV_TAKEOFF
    /// (relative altitude), PX4 with NAV_TAKEOFF (altitude above mean sea level). A climb
    /// that stops below it (a vertical geofence, a capped take-off altitude) ends as
    /// `stalled` at the height reached; it is never started again.
    pub async fn arm_and_take_off(
        &self,
        altitude_m: f32,
        timeout: Duration,
    ) -> Result<Climb, FlightError> {
        let flavour = self.flavour()?;
        let param7 = match flavour {
            Flavour::ArduPilot => {
                self.set_mode(FlightMode::External).await?;
                altitude_m
            }
            Flavour::Px4 => {
                let home = self.link.snapshot().home.map(|h| h.value.alt_m as f32);
                home.map_or(f32::NAN, |h| h + altitude_m)
            }
        };
        self.arm().await?;
        let (cmd, params) = command::take_off(param7);
        self.link.command(cmd, params).await?;
        info!("taking off to {altitude_m} m");
        self.watch_climb(altitude_m, timeout).await
    }

    async fn watch_climb(&self, altitude_m: f32, timeout: Duration) -> Result<Climb, FlightError> {
        let height = |link: &VehicleLink| link.snapshot().height_above_home_m().map(|h| h as f32);
        let deadline = tokio::time::Instant::now() + timeout;
        let mut best = height(&self.link).unwrap_or(0.0);
        let mut best_at = tokio::time::Instant::now();
        let mut tick = tokio::time::interval(Duration::from_millis(100));
        loop {
            tick.tick().await;
            let now = tokio::time::Instant::now();
            let h = height(&self.link).unwrap_or(0.0);
            if f64::from(h) >= CLIMB_DONE_FRACTION * f64::from(altitude_m) {
                return Ok(Climb {
                    altitude_m: h,
                    stalled: false,
                });
            }
            if h > best + CLIMB_STALL_GAIN_M {
                best = h;
                best_at = now;
            }
            if now - best_at >= CLIMB_STALL_WINDOW || now >= deadline {
                if h < MIN_FLYING_HEIGHT_M {
                    return Err(FlightError::ClimbStalled(h));
                }
                return Ok(Climb {
                    altitude_m: h,
                    stalled: true,
                });
            }
        }
    }

    /// Hands control to our setpoints: PX4 OFFBOARD after a pre-stream, ArduPilot GUIDED. The
    /// stream starts with `hold` unless a target is already streaming.
    pub async fn start_external_control(&self, hold: Setpoint) -> Result<(), FlightError> {
        if self.setpoints.current().is_none() {
            self.setpoints.set(Some(hold));
        }
        if self.flavour()? == Flavour::Px4 {
            tokio::time::sleep(PX4_OFFBOARD_PRESTREAM).await;
        }
        self.set_mode(FlightMode::External).await
    }

    pub fn go_to(&self, target: Setpoint) {
        self.setpoints.set(Some(target));
    }

    /// RETURN_TO_LAUNCH; on success the setpoint stream stops (the autopilot flies home).
    pub async fn return_to_launch(&self) -> Result<(), FlightError> {
        let (cmd, params) = command::return_to_launch();
        self.link.command(cmd, params).await?;
        self.setpoints.set(None);
        Ok(())
    }

    pub async fn land(&self) -> Result<(), FlightError> {
        let (cmd, params) = command::land();
        self.link.command(cmd, params).await?;
        self.setpoints.set(None);
        Ok(())
    }

    /// Waits until the vehicle reports being on the ground and disarmed.
    pub async fn wait_landed_and_disarmed(&self, timeout: Duration) -> Result<(), FlightError> {
        let link = &self.link;
        link.wait_for(timeout, |s| !s.armed && s.on_ground_at(link.now_s()))
            .await
            .map(|_| ())
            .ok_or(FlightError::Timeout("landing and disarm"))
    }
}
