//! Who takes the vehicle from the mission, as the autopilot tells it, and giving it back:
//! a mode flown from the pilot's remote, a ground station's command, the autopilot's own
//! failsafe, a disarm or a reboot. Nothing is commanded that would fight them.

use super::{Action, CONTROL_CONFIRM_S, FlightMode, Level, Mission, VehicleView};
use crate::geo::Vec2;
use crate::phase::Phase;

/// Who took the vehicle from us, and why we think so.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TakeoverCause {
    /// A mode flown from the remote: the pilot flipped the switch.
    Pilot,
    /// The autopilot went to hold, return or land by itself, and said so (its failsafe).
    AutopilotFailsafe,
    /// A ground station commanded the mode (the autopilot acknowledged it to that system).
    GroundStation,
    /// Hold, return or land with no failsafe told: a mode command from a ground station or
    /// a switch on the remote that sarpilot does not see.
    ModeCommand,
    /// A mode sarpilot does not know.
    ModeChange,
    /// The autopilot disarmed.
    Disarmed,
    /// The autopilot rebooted.
    Reboot,
}

impl TakeoverCause {
    pub fn name(self) -> &'static str {
        match self {
            TakeoverCause::Pilot => "pilot",
            TakeoverCause::AutopilotFailsafe => "autopilot-failsafe",
            TakeoverCause::GroundStation => "ground-station",
            TakeoverCause::ModeCommand => "mode-command",
            TakeoverCause::ModeChange => "mode-change",
            TakeoverCause::Disarmed => "disarmed",
            TakeoverCause::Reboot => "reboot",
        }
    }
}

/// What the autopilot told this long before a mode change explains it.
const MODE_NEWS_S: f64 = 5.0;

/// Who put the vehicle in an autonomous mode (hold, return, land) that sarpilot did not ask
/// for, as the autopilot tells it: an acknowledgement to a ground station's command, else a
/// failsafe notice (PX4 "Failsafe activated", ArduPilot "... Failsafe"); neither means a
/// command sarpilot does not see (PX4 and ArduPilot send a command's ACK only where its
/// sender is).
fn who_switched(view: &VehicleView) -> TakeoverCause {
    let recent = |age: f64| age <= MODE_NEWS_S;
    if view.ground_mode_command.is_some_and(|(_, age)| recent(age)) {
        TakeoverCause::GroundStation
    } else if view.failsafe_notice_age_s.is_some_and(recent) {
        TakeoverCause::AutopilotFailsafe
    } else {
        TakeoverCause::ModeCommand
    }
}

impl Mission {
    /// Whether the vehicle has just been taken from us: the autopilot left our mode without
    /// our asking, disarmed, or rebooted, in a phase where we fly it.
    pub(super) fn taken_over(
        &mut self,
        view: VehicleView,
        now: f64,
        out: &mut Vec<Action>,
    ) -> bool {
        let ours = matches!(
            self.phase,
            Phase::TakingOff
                | Phase::Patrol
                | Phase::Dash
                | Phase::Search
                | Phase::Found
                | Phase::Confirming
                | Phase::ReturningBySetpoints
        );
        let rebooted = self.reboots_seen.is_some_and(|r| view.reboots > r);
        self.reboots_seen = Some(view.reboots);
        if !ours {
            return false;
        }
        if view.mode == Some(FlightMode::External) && (view.armed || self.armed_seen) {
            self.control_seen = true;
        }
        if view.armed {
            self.armed_seen = true;
        }
        let cause = if rebooted {
            Some(TakeoverCause::Reboot)
        } else if self.armed_seen && !view.armed {
            Some(TakeoverCause::Disarmed)
        } else {
            // PX4 takes off in its own mode and holds after it: not a takeover while we
            // have not had control yet.
            let climbing_on_its_own = self.phase == Phase::TakingOff
                && !self.control_seen
                && matches!(view.mode, Some(FlightMode::Takeoff | FlightMode::Hold));
            let confirmed = self
                .control_since
                .is_some_and(|since| now - since >= CONTROL_CONFIRM_S);
            let watching = self.control_seen
                || confirmed
                || (self.phase == Phase::TakingOff && self.armed_seen);
            match view.mode {
                Some(FlightMode::External) | None => None,
                Some(_) if climbing_on_its_own || !watching => None,
                Some(FlightMode::Manual) => Some(TakeoverCause::Pilot),
                Some(FlightMode::Other(_)) => Some(TakeoverCause::ModeChange),
                Some(
                    FlightMode::Takeoff | FlightMode::Hold | FlightMode::Return | FlightMode::Land,
                ) => Some(who_switched(&view)),
            }
        };
        let Some(cause) = cause else { return false };
        let resume = match self.phase {
            Phase::TakingOff if !self.has_search() => Phase::Patrol,
            Phase::TakingOff => Phase::Dash,
            Phase::Found => Phase::Search,
            phase => phase,
        };
        self.takeover = Some((cause, resume));
        self.lose_control();
        self.shadowed = None;
        let reason = match cause {
            TakeoverCause::Pilot => {
                "the pilot took control (mode switch on the remote)".to_string()
            }
            TakeoverCause::AutopilotFailsafe => format!(
                "the autopilot's failsafe switched to {:?} (it said so)",
                view.mode.unwrap_or(FlightMode::Other(0))
            ),
            TakeoverCause::GroundStation => format!(
                "a ground station (system {}) commanded {:?}",
                view.ground_mode_command.map_or(0, |(system, _)| system),
                view.mode.unwrap_or(FlightMode::Other(0))
            ),
            TakeoverCause::ModeCommand => format!(
                "switched to {:?} by a mode command (a ground station or the remote), no \
                 failsafe told",
                view.mode.unwrap_or(FlightMode::Other(0))
            ),
            TakeoverCause::ModeChange => {
                format!("mode changed to {:?}, not by sarpilot", view.mode)
            }
            TakeoverCause::Disarmed => "the autopilot disarmed".to_string(),
            TakeoverCause::Reboot => "the autopilot rebooted".to_string(),
        };
        self.log(
            out,
            Level::Warn,
            format!("takeover: {reason}; sarpilot stands by"),
            vec![
                ("FAILSAFE", "takeover".into()),
                ("TAKEOVER", cause.name().into()),
            ],
        );
        self.set_phase(Phase::TakenOver, &reason, now, out);
        self.while_taken_over(view, now, out);
        true
    }

    /// Taken over: follow what the autopilot does. Our setpoints shadow the vehicle (the
    /// autopilot ignores them outside our mode, and a switch back then holds where it is);
    /// our mode again means control is given back.
    pub(super) fn while_taken_over(&mut self, view: VehicleView, now: f64, out: &mut Vec<Action>) {
        if view.on_ground && !view.armed {
            self.keep_record = true;
            self.landed(now, out);
            return;
        }
        if view.mode == Some(FlightMode::External) && view.armed && view.in_air {
            self.control_seen = true;
            self.resume_after_takeover("control given back", now, out);
            return;
        }
        if let Some(here) = view.position
            && self.shadowed.is_none_or(|s| s.distance(here) > 1.0)
        {
            self.shadowed = Some(here);
            out.push(Action::Goto {
                position: here,
                altitude_m: view.altitude_m,
                velocity: Vec2::ZERO,
            });
        }
    }

    pub(super) fn resume_after_takeover(&mut self, reason: &str, now: f64, out: &mut Vec<Action>) {
        let Some((_, phase)) = self.takeover.take() else {
            return;
        };
        self.set_phase(phase, reason, now, out);
        match (phase, self.target) {
            (Phase::ReturningBySetpoints, _) => self.fly_home(now, out),
            (_, Some(t)) => self.goto(t, out),
            (_, None) => self.advance(now, out),
        }
    }
}
