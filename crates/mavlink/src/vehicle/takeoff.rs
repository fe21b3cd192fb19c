//! Take-off and hand-over, sans-IO: the one sequence that the daemon's `Flight` and the
//! simulator's pair both drive. The autopilot's answers, telemetry and STATUSTEXTs go in,
//! COMMAND_LONGs and the hold to stream come out, as the mission takes events and gives
//! actions: [`TakeOff::handle`], [`TakeOff::poll_timeout`], [`TakeOff::handle_timeout`].
//! Times are seconds on the driver's clock (the mission's).
//!
//! The sequences, as the autopilots' sources have them:
//! - **ArduCopter** takes off only in GUIDED (`Mode::do_user_takeoff`: FAILED when disarmed,
//!   already flying or in a mode without a user take-off), to param7 metres above home (a
//!   COMMAND_LONG NAV_TAKEOFF is read in MAV_FRAME_GLOBAL_RELATIVE_ALT), and stays in GUIDED:
//!   GUIDED, arm, NAV_TAKEOFF, climb, then our setpoints at once.
//! - **PX4** takes off by NAV_TAKEOFF into AUTO.TAKEOFF (Commander, once armed) to param7
//!   metres above mean sea level (NaN: MIS_TAKEOFF_ALT), then holds in AUTO.LOITER. It takes
//!   OFFBOARD only while setpoints arrive (`offboardCheck.cpp`: the latest within
//!   COM_OF_LOSS_T), else answers TEMPORARILY_REJECTED: arm, NAV_TAKEOFF, climb, the hold
//!   streamed a while, then OFFBOARD.
//! - A climb that stops below the altitude asked for (a vertical geofence, a capped take-off
//!   altitude) for [`CLIMB_STALL_WINDOW_S`] ends there, and the search flies at the height
//!   reached; one that never left the ground fails, and the mission tries again from
//!   preflight (both autopilots disarm an armed vehicle that has not taken off within 10 s:
//!   PX4 COM_DISARM_PRFLT, ArduCopter DISARM_DELAY).
//! - A mode change or take-off answered TEMPORARILY_REJECTED ("retry later", as MAVLink
//!   defines it) is asked again [`RETRY_AFTER_S`] later, [`RETRIES`] times. A refused arm is
//!   not: it is the autopilot's pre-arm checks, told with its own words, and the mission
//!   waits for them.

use super::{Flavour, FlightMode, command};
use crate::dialect::{MavCmd, MavResult};
use sarpilot_core::mission::{Event, Operation};
use std::time::Duration;

/// A climb that gains less than this in [`CLIMB_STALL_WINDOW_S`] has stalled.
pub const CLIMB_STALL_GAIN_M: f64 = 0.3;
pub const CLIMB_STALL_WINDOW_S: f64 = 8.0;
/// Below this height a stalled climb never got off the ground.
pub const MIN_FLYING_HEIGHT_M: f64 = 1.5;
/// A climb has reached its altitude at this share of it ...
pub const CLIMB_DONE_FRACTION: f64 = 0.9;
/// ... or this close to it, whichever is higher: a fleet's drone hands over only at its layer
/// (a tenth short of 39 m is 3.9 m, and the layer below is 10 m down): its autopilot holds it
/// where the hand-over left it if the daemon dies then, and the drone below climbs to 10 m
/// under the layer, not under that height.
pub const CLIMB_DONE_WITHIN_M: f64 = 1.0;

/// The height at which a climb to `altitude_m` is done.
pub fn climb_done_m(altitude_m: f64) -> f64 {
    (CLIMB_DONE_FRACTION * altitude_m).max(altitude_m - CLIMB_DONE_WITHIN_M)
}
/// The longest a climb is watched.
pub const CLIMB_TIMEOUT_S: f64 = 120.0;
/// PX4 refuses OFFBOARD unless setpoints stream: the hold streams this long before it is
/// asked for.
pub const PX4_OFFBOARD_PRESTREAM: Duration = Duration::from_millis(1200);
pub const PX4_OFFBOARD_PRESTREAM_S: f64 = PX4_OFFBOARD_PRESTREAM.as_secs_f64();
/// How long after a refused arm the autopilot's STATUSTEXTs saying why are waited for (both
/// send them around the COMMAND_ACK).
pub const ARM_REASON_WAIT_S: f64 = 0.3;
/// A command answered TEMPORARILY_REJECTED is asked again this much later ...
pub const RETRY_AFTER_S: f64 = 1.0;
/// ... this many times.
pub const RETRIES: u32 = 3;

/// What the machine reads of the vehicle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Telemetry {
    /// Height above home, metres.
    pub height_m: Option<f64>,
    /// North, east, down from the autopilot's local origin, metres.
    pub local_ned: Option<[f64; 3]>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// The COMMAND_ACK to the command asked for last.
    Ack(MavResult),
    /// No answer to it: the link's retries ran out, or the link is down (why, in words).
    NoAck(String),
    Telemetry(Telemetry),
    /// A STATUSTEXT from the autopilot.
    StatusText(String),
}

#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Send this COMMAND_LONG and hand its answer back. `stream_for_s`: not before the hold
    /// has streamed this long on the stream's own clock. The machine waited that long on its
    /// clock already; a driver whose stream keeps another clock (the daemon's streamer runs
    /// on wall time, and the mission's clock may run faster) waits for the rest.
    Command {
        command: MavCmd,
        params: [f32; 7],
        stream_for_s: f64,
    },
    /// Stream this position target (north, east, down in the autopilot's local frame) from
    /// now on, unless a target streams already (the mission's next one, given with the
    /// hand-over): the hold the hand-over starts from.
    Stream([f64; 3]),
    /// A line for the log.
    Note(String),
    /// The end, for the mission: `TookOff`, `ControlTaken` or `CommandFailed`.
    Done(Event),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Goal {
    /// Arm, climb to `altitude_m` above home (param7 as the flavour reads it), hand over.
    TakeOff { altitude_m: f64, param7: f32 },
    /// Hand control to our setpoints in flight, holding there.
    TakeControl { hold: [f64; 3] },
}

/// A command the machine asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Asked {
    /// ArduPilot's GUIDED before arming (it takes off in no other mode).
    Guided,
    Arm,
    TakeOff,
    /// OFFBOARD / GUIDED with the hold streaming.
    HandOver,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Step {
    NotStarted,
    /// Waiting for the answer to `asked`, asked for the `attempt`th time (from 0).
    Asked {
        asked: Asked,
        attempt: u32,
    },
    /// `asked` was answered TEMPORARILY_REJECTED: asked again at `at`.
    Again {
        asked: Asked,
        attempt: u32,
        at: f64,
    },
    /// The arm was refused with `result`: the autopilot's reasons are heard until `until`.
    ArmRefused {
        result: MavResult,
        until: f64,
    },
    /// Climbing: the best height so far, a stall if nothing better by `stall_at`, and the
    /// end of the watch.
    Climbing {
        best_m: f64,
        stall_at: f64,
        until: f64,
    },
    /// The hold streams; control is asked for at `at`.
    Prestream {
        at: f64,
    },
    Done,
}

/// One take-off, or one hand-over in flight.
#[derive(Debug, Clone)]
pub struct TakeOff {
    flavour: Flavour,
    goal: Goal,
    step: Step,
    telemetry: Telemetry,
    /// The autopilot's words since the arm was asked for.
    reasons: Vec<String>,
    /// The height the climb ended at.
    reached_m: f64,
}

impl TakeOff {
    /// A take-off: arm and climb to `altitude_m` above home, then hand over. `home_amsl_m` is
    /// home above mean sea level (PX4's NAV_TAKEOFF altitude is above it; unknown, PX4 takes
    /// its MIS_TAKEOFF_ALT).
    pub fn climb(flavour: Flavour, altitude_m: f64, home_amsl_m: Option<f64>) -> Self {
        let param7 = match flavour {
            Flavour::ArduPilot => altitude_m as f32,
            Flavour::Px4 => home_amsl_m.map_or(f32::NAN, |h| (h + altitude_m) as f32),
        };
        Self::new(flavour, Goal::TakeOff { altitude_m, param7 })
    }

    /// Control taken again in flight (after a restart, a link regained, a resume), holding
    /// `hold` (north, east, down in the autopilot's local frame).
    pub fn take_control(flavour: Flavour, hold: [f64; 3]) -> Self {
        Self::new(flavour, Goal::TakeControl { hold })
    }

    fn new(flavour: Flavour, goal: Goal) -> Self {
        Self {
            flavour,
            goal,
            step: Step::NotStarted,
            telemetry: Telemetry::default(),
            reasons: Vec::new(),
            reached_m: 0.0,
        }
    }

    pub fn is_done(&self) -> bool {
        self.step == Step::Done
    }

    /// The first commands. Telemetry handed in before is kept: the climb is measured from it.
    pub fn start(&mut self, now: f64) -> Vec<Output> {
        let mut out = Vec::new();
        if self.step != Step::NotStarted {
            return out;
        }
        match self.goal {
            Goal::TakeOff { .. } => match self.flavour {
                Flavour::ArduPilot => self.ask(Asked::Guided, 0, &mut out),
                Flavour::Px4 => self.ask(Asked::Arm, 0, &mut out),
            },
            Goal::TakeControl { hold } => self.hand_over_from(hold, now, &mut out),
        }
        out
    }

    pub fn handle(&mut self, input: Input, now: f64) -> Vec<Output> {
        let mut out = Vec::new();
        match input {
            Input::Telemetry(telemetry) => {
                self.telemetry = telemetry;
                if matches!(self.step, Step::Climbing { .. }) {
                    self.watch_climb(now, &mut out);
                }
            }
            Input::StatusText(text) => {
                let hearing = matches!(
                    self.step,
                    Step::Asked {
                        asked: Asked::Arm,
                        ..
                    } | Step::ArmRefused { .. }
                );
                let text = text.trim_end_matches('\0').trim();
                if hearing && !text.is_empty() && !self.reasons.iter().any(|r| r == text) {
                    self.reasons.push(text.to_string());
                }
            }
            Input::Ack(result) => {
                if let Step::Asked { asked, attempt } = self.step {
                    self.answered(asked, attempt, result, now, &mut out);
                }
            }
            Input::NoAck(why) => {
                if let Step::Asked { asked, .. } = self.step {
                    // No answer to an arm is the link's silence, not the autopilot's checks.
                    let asked = if asked == Asked::Arm {
                        Asked::TakeOff
                    } else {
                        asked
                    };
                    self.fail(self.operation(asked), why, &mut out);
                }
            }
        }
        out
    }

    /// The next deadline, if any: call [`TakeOff::handle_timeout`] then.
    pub fn poll_timeout(&self) -> Option<f64> {
        match self.step {
            Step::Again { at, .. } | Step::Prestream { at } => Some(at),
            Step::ArmRefused { until, .. } => Some(until),
            Step::Climbing {
                stall_at, until, ..
            } => Some(stall_at.min(until)),
            Step::NotStarted | Step::Asked { .. } | Step::Done => None,
        }
    }

    pub fn handle_timeout(&mut self, now: f64) -> Vec<Output> {
        let mut out = Vec::new();
        match self.step {
            Step::Again { asked, attempt, at } if now >= at => {
                self.ask(asked, attempt, &mut out);
            }
            Step::Prestream { at } if now >= at => {
                self.ask(Asked::HandOver, 0, &mut out);
            }
            Step::ArmRefused { result, until } if now >= until => {
                let reason = if self.reasons.is_empty() {
                    "it said nothing more".to_string()
                } else {
                    self.reasons.join("; ")
                };
                self.fail(
                    Operation::Arm,
                    format!("the autopilot refused to arm ({result:?}): {reason}"),
                    &mut out,
                );
            }
            Step::Climbing { .. } => self.watch_climb(now, &mut out),
            _ => {}
        }
        out
    }

    /// Which of the mission's operations a refusal of `asked` fails.
    fn operation(&self, asked: Asked) -> Operation {
        match (asked, self.goal) {
            (_, Goal::TakeControl { .. }) => Operation::TakeControl,
            // The autopilot's pre-arm checks said no.
            (Asked::Arm, _) => Operation::Arm,
            _ => Operation::TakeOff,
        }
    }

    fn command_of(&self, asked: Asked) -> (MavCmd, [f32; 7]) {
        match asked {
            Asked::Guided | Asked::HandOver => {
                command::set_mode(self.flavour, FlightMode::External)
            }
            Asked::Arm => command::arm(true),
            Asked::TakeOff => match self.goal {
                Goal::TakeOff { param7, .. } => command::take_off(param7),
                Goal::TakeControl { .. } => command::take_off(f32::NAN),
            },
        }
    }

    fn ask(&mut self, asked: Asked, attempt: u32, out: &mut Vec<Output>) {
        let (command, params) = self.command_of(asked);
        if asked == Asked::Arm && attempt == 0 {
            self.reasons.clear();
        }
        let stream_for_s = match (asked, self.flavour) {
            (Asked::HandOver, Flavour::Px4) => PX4_OFFBOARD_PRESTREAM_S,
            _ => 0.0,
        };
        self.step = Step::Asked { asked, attempt };
        out.push(Output::Command {
            command,
            params,
            stream_for_s,
        });
    }

    fn answered(
        &mut self,
        asked: Asked,
        attempt: u32,
        result: MavResult,
        now: f64,
        out: &mut Vec<Output>,
    ) {
        let (command, _) = self.command_of(asked);
        match result {
            MavResult::MAV_RESULT_ACCEPTED => self.accepted(asked, now, out),
            // Still working on it: the final answer is still to come.
            MavResult::MAV_RESULT_IN_PROGRESS => {}
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
                if asked != Asked::Arm && attempt < RETRIES =>
            {
                out.push(Output::Note(format!(
                    "{command:?} temporarily rejected: asking again in {RETRY_AFTER_S:.0} s"
                )));
                self.step = Step::Again {
                    asked,
                    attempt: attempt + 1,
                    at: now + RETRY_AFTER_S,
                };
            }
            result if asked == Asked::Arm => {
                self.step = Step::ArmRefused {
                    result,
                    until: now + ARM_REASON_WAIT_S,
                };
            }
            result => self.fail(
                self.operation(asked),
                format!("{command:?} refused: {result:?}"),
                out,
            ),
        }
    }

    fn accepted(&mut self, asked: Asked, now: f64, out: &mut Vec<Output>) {
        match asked {
            Asked::Guided => self.ask(Asked::Arm, 0, out),
            Asked::Arm => self.ask(Asked::TakeOff, 0, out),
            Asked::TakeOff => {
                if let Goal::TakeOff { altitude_m, .. } = self.goal {
                    out.push(Output::Note(format!("taking off to {altitude_m} m")));
                }
                let best_m = self.height();
                self.step = Step::Climbing {
                    best_m,
                    stall_at: now + CLIMB_STALL_WINDOW_S,
                    until: now + CLIMB_TIMEOUT_S,
                };
            }
            Asked::HandOver => {
                self.step = Step::Done;
                out.push(Output::Done(match self.goal {
                    Goal::TakeOff { .. } => Event::TookOff {
                        altitude_m: self.reached_m,
                    },
                    Goal::TakeControl { .. } => Event::ControlTaken,
                }));
            }
        }
    }

    fn height(&self) -> f64 {
        self.telemetry.height_m.unwrap_or(0.0)
    }

    fn watch_climb(&mut self, now: f64, out: &mut Vec<Output>) {
        let (
            Step::Climbing {
                mut best_m,
                mut stall_at,
                until,
            },
            Goal::TakeOff { altitude_m, .. },
        ) = (self.step, self.goal)
        else {
            return;
        };
        // (+ 0.0: a height of -0.0, on the ground, is told as 0.0.)
        let h = self.height() + 0.0;
        if h >= climb_done_m(altitude_m) {
            self.climbed(h, now, out);
            return;
        }
        if h > best_m + CLIMB_STALL_GAIN_M {
            best_m = h;
            stall_at = now + CLIMB_STALL_WINDOW_S;
        }
        if now >= stall_at || now >= until {
            if h < MIN_FLYING_HEIGHT_M {
                self.fail(
                    Operation::TakeOff,
                    format!("the climb stalled at {h:.1} m, still near the ground"),
                    out,
                );
            } else {
                out.push(Output::Note(format!(
                    "climb stalled at {h:.1} m of {altitude_m:.1} m: taking control there"
                )));
                self.climbed(h, now, out);
            }
            return;
        }
        self.step = Step::Climbing {
            best_m,
            stall_at,
            until,
        };
    }

    /// The climb ended at `h`: hold there, in the autopilot's own frame, and hand over.
    fn climbed(&mut self, h: f64, now: f64, out: &mut Vec<Output>) {
        self.reached_m = h;
        let altitude_m = match self.goal {
            Goal::TakeOff { altitude_m, .. } => altitude_m,
            Goal::TakeControl { hold } => -hold[2],
        };
        let hold = self.telemetry.local_ned.unwrap_or([0.0, 0.0, -altitude_m]);
        self.hand_over_from(hold, now, out);
    }

    fn hand_over_from(&mut self, hold: [f64; 3], now: f64, out: &mut Vec<Output>) {
        out.push(Output::Stream(hold));
        match self.flavour {
            Flavour::Px4 => {
                self.step = Step::Prestream {
                    at: now + PX4_OFFBOARD_PRESTREAM_S,
                }
            }
            Flavour::ArduPilot => self.ask(Asked::HandOver, 0, out),
        }
    }

    fn fail(&mut self, operation: Operation, reason: String, out: &mut Vec<Output>) {
        self.step = Step::Done;
        out.push(Output::Done(Event::CommandFailed(operation, reason)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use MavCmd::*;
    use MavResult::*;

    fn commands(out: &[Output]) -> Vec<MavCmd> {
        out.iter()
            .filter_map(|o| match o {
                Output::Command { command, .. } => Some(*command),
                _ => None,
            })
            .collect()
    }

    fn done(out: &[Output]) -> Option<&Event> {
        out.iter().find_map(|o| match o {
            Output::Done(event) => Some(event),
            _ => None,
        })
    }

    fn at(height_m: f64) -> Input {
        Input::Telemetry(Telemetry {
            height_m: Some(height_m),
            local_ned: Some([3.0, -2.0, -height_m]),
        })
    }

    /// A take-off to 15 m from a home 100 m above the sea, armed and climbing.
    fn climbing(flavour: Flavour) -> TakeOff {
        let mut m = TakeOff::climb(flavour, 15.0, Some(100.0));
        let _ = m.handle(at(0.0), 0.0);
        let mut out = m.start(0.0);
        if flavour == Flavour::ArduPilot {
            assert_eq!(
                commands(&out),
                [MAV_CMD_DO_SET_MODE],
                "GUIDED before arming"
            );
            out = m.handle(Input::Ack(MAV_RESULT_ACCEPTED), 0.1);
        }
        assert_eq!(commands(&out), [MAV_CMD_COMPONENT_ARM_DISARM]);
        let out = m.handle(Input::Ack(MAV_RESULT_ACCEPTED), 0.2);
        let Some(Output::Command { params, .. }) = out.first() else {
            panic!("{out:?}")
        };
        assert_eq!(commands(&out), [MAV_CMD_NAV_TAKEOFF]);
        // ArduPilot: above home; PX4: above mean sea level.
        let expected = if flavour == Flavour::Px4 { 115.0 } else { 15.0 };
        assert_eq!(params[6], expected);
        let out = m.handle(Input::Ack(MAV_RESULT_ACCEPTED), 0.3);
        assert!(
            out.iter()
                .any(|o| matches!(o, Output::Note(n) if n.contains("taking off")))
        );
        m
    }

    /// Climbs at 3 m/s from `from_s` until the machine says something that is not a note.
    fn climb(m: &mut TakeOff, from_s: f64) -> (f64, Vec<Output>) {
        let mut now = from_s;
        loop {
            now += 0.1;
            let out = m.handle(at(3.0 * (now - from_s)), now);
            if out.iter().any(|o| !matches!(o, Output::Note(_))) {
                return (now, out);
            }
            assert!(now < from_s + 60.0, "never done");
        }
    }

    #[test]
    fn px4_arms_takes_off_above_sea_level_and_hands_over_after_the_prestream() {
        let mut m = climbing(Flavour::Px4);
        let (now, out) = climb(&mut m, 0.3);
        // At 90% of the altitude: the hold where it is, in the local frame; no mode yet.
        let height = 3.0 * (now - 0.3);
        assert!(height >= 13.5, "{height}");
        assert_eq!(out, [Output::Stream([3.0, -2.0, -height])]);
        assert_eq!(m.poll_timeout(), Some(now + PX4_OFFBOARD_PRESTREAM_S));
        assert!(m.handle_timeout(now + 1.0).is_empty());
        let out = m.handle_timeout(now + 1.2);
        let Some(Output::Command {
            command,
            params,
            stream_for_s,
        }) = out.first()
        else {
            panic!("{out:?}")
        };
        assert_eq!(*command, MAV_CMD_DO_SET_MODE);
        assert_eq!(params[1], 6.0, "OFFBOARD");
        assert_eq!(*stream_for_s, PX4_OFFBOARD_PRESTREAM_S);
        let out = m.handle(Input::Ack(MAV_RESULT_ACCEPTED), now + 1.3);
        assert_eq!(done(&out), Some(&Event::TookOff { altitude_m: height }));
        assert!(m.is_done());
    }

    #[test]
    fn ardupilot_takes_off_in_guided_and_hands_over_at_once() {
        let mut m = climbing(Flavour::ArduPilot);
        let (now, out) = climb(&mut m, 0.3);
        assert!(matches!(out.first(), Some(Output::Stream(_))), "{out:?}");
        assert_eq!(commands(&out), [MAV_CMD_DO_SET_MODE]);
        let Some(Output::Command {
            params,
            stream_for_s,
            ..
        }) = out.get(1)
        else {
            panic!("{out:?}")
        };
        assert_eq!(
            (params[1], *stream_for_s),
            (4.0, 0.0),
            "GUIDED, no pre-stream"
        );
        let out = m.handle(Input::Ack(MAV_RESULT_ACCEPTED), now);
        assert!(matches!(done(&out), Some(Event::TookOff { .. })), "{out:?}");
    }

    #[test]
    fn a_refused_arm_fails_the_arm_with_the_autopilots_words() {
        for (flavour, result, says) in [
            (
                Flavour::Px4,
                MAV_RESULT_TEMPORARILY_REJECTED,
                "Arming denied: Resolve system health failures first",
            ),
            (
                Flavour::ArduPilot,
                MAV_RESULT_FAILED,
                "PreArm: GPS 1: Need 3D Fix",
            ),
        ] {
            let mut m = TakeOff::climb(flavour, 15.0, Some(0.0));
            let mut out = m.start(0.0);
            if flavour == Flavour::ArduPilot {
                out = m.handle(Input::Ack(MAV_RESULT_ACCEPTED), 0.0);
            }
            assert_eq!(commands(&out), [MAV_CMD_COMPONENT_ARM_DISARM]);
            // The words may come before the answer, or just after it; once each.
            let _ = m.handle(Input::StatusText(says.into()), 0.05);
            let out = m.handle(Input::Ack(result), 0.1);
            assert!(
                out.is_empty(),
                "a temporary rejection of an arm is not asked again"
            );
            let _ = m.handle(Input::StatusText(format!("{says}\0\0")), 0.2);
            assert_eq!(m.poll_timeout(), Some(0.1 + ARM_REASON_WAIT_S));
            let out = m.handle_timeout(0.1 + ARM_REASON_WAIT_S);
            let Some(Event::CommandFailed(Operation::Arm, why)) = done(&out) else {
                panic!("{out:?}")
            };
            assert_eq!(
                why,
                &format!("the autopilot refused to arm ({result:?}): {says}")
            );
        }
    }

    #[test]
    fn a_temporarily_rejected_mode_is_asked_again_and_then_given_up() {
        // PX4 refuses OFFBOARD while the stream is not yet seen: asked again a second later.
        let mut m = TakeOff::take_control(Flavour::Px4, [1.0, 2.0, -10.0]);
        let out = m.start(5.0);
        assert_eq!(out, [Output::Stream([1.0, 2.0, -10.0])]);
        let out = m.handle_timeout(5.0 + PX4_OFFBOARD_PRESTREAM_S);
        assert_eq!(commands(&out), [MAV_CMD_DO_SET_MODE]);
        let out = m.handle(Input::Ack(MAV_RESULT_TEMPORARILY_REJECTED), 6.3);
        assert!(done(&out).is_none());
        assert_eq!(m.poll_timeout(), Some(6.3 + RETRY_AFTER_S));
        let out = m.handle_timeout(7.3);
        assert_eq!(commands(&out), [MAV_CMD_DO_SET_MODE]);
        let out = m.handle(Input::Ack(MAV_RESULT_ACCEPTED), 7.4);
        assert_eq!(done(&out), Some(&Event::ControlTaken));

        // ArduPilot's GUIDED rejected every time: given up after the retries, as a take-off.
        let mut m = TakeOff::climb(Flavour::ArduPilot, 15.0, None);
        let mut out = m.start(0.0);
        let mut now = 0.0;
        for _ in 0..RETRIES {
            assert_eq!(commands(&out), [MAV_CMD_DO_SET_MODE]);
            assert!(done(&m.handle(Input::Ack(MAV_RESULT_TEMPORARILY_REJECTED), now)).is_none());
            now += RETRY_AFTER_S;
            out = m.handle_timeout(now);
        }
        let out = m.handle(Input::Ack(MAV_RESULT_TEMPORARILY_REJECTED), now);
        let Some(Event::CommandFailed(Operation::TakeOff, why)) = done(&out) else {
            panic!("{out:?}")
        };
        assert!(why.contains("MAV_CMD_DO_SET_MODE refused"), "{why}");
    }

    #[test]
    fn a_refused_take_off_and_a_silent_autopilot_fail_what_was_asked() {
        for flavour in [Flavour::Px4, Flavour::ArduPilot] {
            let mut m = TakeOff::climb(flavour, 15.0, Some(0.0));
            let mut out = m.start(0.0);
            while commands(&out) != [MAV_CMD_NAV_TAKEOFF] {
                out = m.handle(Input::Ack(MAV_RESULT_ACCEPTED), 0.0);
            }
            let out = m.handle(Input::Ack(MAV_RESULT_FAILED), 0.1);
            assert_eq!(
                done(&out),
                Some(&Event::CommandFailed(
                    Operation::TakeOff,
                    "MAV_CMD_NAV_TAKEOFF refused: MAV_RESULT_FAILED".into()
                ))
            );
            // No answer to the arm is the link's silence, not the autopilot's checks.
            let mut m = TakeOff::climb(flavour, 15.0, Some(0.0));
            let mut out = m.start(0.0);
            while commands(&out) != [MAV_CMD_COMPONENT_ARM_DISARM] {
                out = m.handle(Input::Ack(MAV_RESULT_ACCEPTED), 0.0);
            }
            let out = m.handle(Input::NoAck("no COMMAND_ACK after 4 attempts".into()), 4.0);
            assert!(matches!(
                done(&out),
                Some(Event::CommandFailed(Operation::TakeOff, _))
            ));
            let mut m = TakeOff::take_control(flavour, [0.0, 0.0, -10.0]);
            let mut out = m.start(0.0);
            if flavour == Flavour::Px4 {
                out = m.handle_timeout(PX4_OFFBOARD_PRESTREAM_S);
            }
            assert_eq!(commands(&out), [MAV_CMD_DO_SET_MODE]);
            let out = m.handle(Input::NoAck("link down".into()), 2.0);
            assert_eq!(
                done(&out),
                Some(&Event::CommandFailed(
                    Operation::TakeControl,
                    "link down".into()
                ))
            );
        }
    }

    #[test]
    fn a_climb_that_never_leaves_the_ground_fails_after_the_stall_window() {
        for flavour in [Flavour::Px4, Flavour::ArduPilot] {
            let mut m = climbing(flavour);
            // Spinning on the ground: a few centimetres of noise, never more.
            let mut now: f64 = 0.3;
            let mut out = Vec::new();
            while done(&out).is_none() {
                now += 0.1;
                out = m.handle(at(0.1 * (now * 7.0).sin().abs()), now);
                assert!(now < 0.3 + CLIMB_STALL_WINDOW_S + 0.2, "{now}");
            }
            assert!(now >= 0.3 + CLIMB_STALL_WINDOW_S - 1e-9, "{now}");
            let Some(Event::CommandFailed(Operation::TakeOff, why)) = done(&out) else {
                panic!("{out:?}")
            };
            assert!(why.contains("still near the ground"), "{why}");
            assert!(
                commands(&out).is_empty(),
                "nothing is commanded on the ground"
            );
        }
    }

    #[test]
    fn a_climb_stopped_by_a_ceiling_is_taken_over_at_the_height_reached() {
        let mut m = climbing(Flavour::Px4);
        let mut now: f64 = 0.3;
        let mut out = Vec::new();
        while out.is_empty() {
            now += 0.1;
            let h = (3.0 * (now - 0.3)).min(6.0);
            out = m.handle(at(h), now);
        }
        // 6 m reached at 2.3 s: nothing better for 8 s.
        assert!((now - 10.3).abs() < 0.15, "{now}");
        assert!(
            matches!(out.first(), Some(Output::Note(n)) if n.contains("climb stalled at 6.0 m"))
        );
        assert!(out.contains(&Output::Stream([3.0, -2.0, -6.0])));
        let out = m.handle_timeout(now + PX4_OFFBOARD_PRESTREAM_S);
        assert_eq!(commands(&out), [MAV_CMD_DO_SET_MODE]);
        let out = m.handle(Input::Ack(MAV_RESULT_ACCEPTED), now + 1.3);
        assert_eq!(done(&out), Some(&Event::TookOff { altitude_m: 6.0 }));
    }

    #[test]
    fn a_slow_climb_is_watched_until_its_timeout_and_the_deadline_needs_no_telemetry() {
        let mut m = climbing(Flavour::ArduPilot);
        // 0.4 m every 7 s: never a stall, never there; at the timeout, taken over where it is.
        let mut now: f64 = 0.3;
        let mut h = 0.0;
        let mut out = Vec::new();
        while out.is_empty() {
            now += 7.0;
            h += 0.4;
            out = m.handle(at(h), now);
            assert!(now < CLIMB_TIMEOUT_S + 8.0, "{now}");
        }
        assert!(now >= 0.3 + CLIMB_TIMEOUT_S, "{now}");
        assert!(out.contains(&Output::Stream([3.0, -2.0, -h])), "{out:?}");
        assert_eq!(commands(&out), [MAV_CMD_DO_SET_MODE]);
        // With no telemetry at all after the take-off, the deadline alone ends it.
        let mut m = climbing(Flavour::Px4);
        assert_eq!(m.poll_timeout(), Some(0.3 + CLIMB_STALL_WINDOW_S));
        let out = m.handle_timeout(0.3 + CLIMB_STALL_WINDOW_S);
        assert!(matches!(
            done(&out),
            Some(Event::CommandFailed(Operation::TakeOff, _))
        ));
    }
}
