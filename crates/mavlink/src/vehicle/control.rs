//! Flight procedures on top of the link: arming, take-off, external (offboard / guided)
//! control, return and landing, in each autopilot's own way.

use super::takeoff::{Input, Output, TakeOff, Telemetry};
use super::{CommandError, Flavour, FlightMode, Setpoint, SetpointStreamer, VehicleLink};
use crate::dialect::{MavCmd, MavResult};
use log::info;
use sarpilot_core::mission::{Event, Operation};
use std::time::Duration;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FlightError {
    #[error(transparent)]
    Command(#[from] CommandError),
    #[error("timed out waiting for {0}")]
    Timeout(&'static str),
    #[error("autopilot not identified yet")]
    NoAutopilot,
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

/// The longest the take-off driver sleeps before it looks at the machine's deadlines again:
/// they are on the link's clock, which may run faster than the tokio timer's.
const PROCEDURE_POLL: Duration = Duration::from_millis(100);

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

    /// Arms and climbs to `altitude_m` above home and hands control to our setpoints, as
    /// [`TakeOff`] sequences it for the autopilot's flavour; the event is the mission's
    /// (`TookOff`, or `CommandFailed` with the operation that failed).
    pub async fn take_off(&self, altitude_m: f64) -> Event {
        let Ok(flavour) = self.flavour() else {
            return Event::CommandFailed(Operation::TakeOff, FlightError::NoAutopilot.to_string());
        };
        let home = self.link.snapshot().home.map(|h| h.value.alt_m);
        self.run(TakeOff::climb(flavour, altitude_m, home)).await
    }

    /// Hands control to our setpoints in flight, holding `hold` (`ControlTaken`, or
    /// `CommandFailed`).
    pub async fn take_control(&self, hold: Setpoint) -> Event {
        let Ok(flavour) = self.flavour() else {
            return Event::CommandFailed(
                Operation::TakeControl,
                FlightError::NoAutopilot.to_string(),
            );
        };
        let ned = [hold.north, hold.east, hold.down].map(f64::from);
        self.run(TakeOff::take_control(flavour, ned)).await
    }

    /// What the take-off machine reads of the vehicle.
    fn telemetry(&self) -> Telemetry {
        let state = self.link.snapshot();
        Telemetry {
            height_m: state.height_above_home_m(),
            local_ned: state
                .local
                .map(|l| [l.value.x, l.value.y, l.value.z].map(f64::from)),
        }
    }

    /// Drives `machine` to its end on this link, on the link's clock (the mission's):
    /// commands with their ACKs, telemetry as it changes, the autopilot's STATUSTEXTs.
    async fn run(&self, mut machine: TakeOff) -> Event {
        type Ack<'a> = std::pin::Pin<
            Box<dyn std::future::Future<Output = Result<(), CommandError>> + Send + 'a>,
        >;
        let mut frames = self.link.frames();
        let mut state = self.link.state();
        let _ = machine.handle(Input::Telemetry(self.telemetry()), self.link.now_s());
        let mut outputs = machine.start(self.link.now_s());
        let mut pending: Option<Ack<'_>> = None;
        // When the hold started streaming, on the streamer's own (tokio) clock.
        let mut streaming_since: Option<tokio::time::Instant> = None;
        let (mut frames_open, mut state_open) = (true, true);
        loop {
            for output in std::mem::take(&mut outputs) {
                match output {
                    Output::Command {
                        command,
                        params,
                        stream_for_s,
                    } => {
                        if let Some(since) = streaming_since {
                            tokio::time::sleep_until(since + Duration::from_secs_f64(stream_for_s))
                                .await;
                        }
                        pending = Some(Box::pin(self.link.command(command, params)));
                    }
                    Output::Stream([north, east, down]) => {
                        if self.setpoints.current().is_none() {
                            self.setpoints.set(Some(Setpoint {
                                north: north as f32,
                                east: east as f32,
                                down: down as f32,
                                velocity: None,
                                yaw_rad: None,
                            }));
                        }
                        streaming_since.get_or_insert_with(tokio::time::Instant::now);
                    }
                    Output::Note(text) => info!("{text}"),
                    Output::Done(event) => return event,
                }
            }
            let now = self.link.now_s();
            let wait = machine.poll_timeout().map_or(PROCEDURE_POLL, |due| {
                Duration::from_secs_f64((due - now).clamp(0.0, PROCEDURE_POLL.as_secs_f64()))
            });
            let ack = async {
                match pending.as_mut() {
                    Some(ack) => ack.await,
                    None => std::future::pending().await,
                }
            };
            let autopilot = self.link.autopilot().map(|(system, _)| u32::from(system));
            tokio::select! {
                result = ack => {
                    pending = None;
                    let input = match result {
                        Ok(()) => Input::Ack(MavResult::MAV_RESULT_ACCEPTED),
                        Err(CommandError::Rejected { result, .. }) => Input::Ack(result),
                        Err(e) => Input::NoAck(e.to_string()),
                    };
                    outputs = machine.handle(input, self.link.now_s());
                }
                frame = frames.recv(), if frames_open => match frame {
                    Ok(frame) => {
                        if Some(frame.header.system_id) == autopilot
                            && let super::Message::STATUSTEXT(t) = &frame.message
                        {
                            let text = t.text.to_str().unwrap_or("").to_string();
                            outputs = machine.handle(Input::StatusText(text), self.link.now_s());
                        }
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {}
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => frames_open = false,
                },
                changed = state.changed(), if state_open => match changed {
                    Ok(()) => {
                        let telemetry = Input::Telemetry(self.telemetry());
                        outputs = machine.handle(telemetry, self.link.now_s());
                    }
                    Err(_) => state_open = false,
                },
                () = tokio::time::sleep(wait) => {
                    outputs = machine.handle_timeout(self.link.now_s());
                }
            }
        }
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
