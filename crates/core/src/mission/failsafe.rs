//! The mission's failsafes and the way home: flight time, geofence, battery, a stale
//! position, a silent ground link; the autopilot link lost and regained, a refused command,
//! the daemon's shutdown; and the return itself (the autopilot's RTL, or setpoints).

use super::{
    Action, FailsafeConfig, Level, Mission, Operation, PhaseTimer, RETRY_TAKE_OFF_AFTER_S,
    ReturnProfile,
};
use crate::geo::Vec2;
use crate::phase::Phase;

impl Mission {
    pub(super) fn on_link_up(&mut self, now: f64, out: &mut Vec<Action>) {
        self.link_up = true;
        if self.phase == Phase::LinkLost {
            self.phase_timer = Some(PhaseTimer::ReturnUnlessResumed {
                at: now + self.config.failsafe.link_regained_grace_s,
            });
            out.push(Action::Status(format!(
                "sarpilot: link back; returning home in {:.0} s unless resumed",
                self.config.failsafe.link_regained_grace_s
            )));
        }
        if self.phase == Phase::Preflight {
            self.preflight(now, out);
        }
    }

    pub(super) fn on_link_lost(&mut self, now: f64, out: &mut Vec<Action>) {
        self.link_up = false;
        if self.phase.is_searching() {
            self.resume_phase = Some(self.phase);
            out.push(Action::StopSetpoints);
            self.log(
                out,
                Level::Warn,
                "autopilot link lost: setpoints stopped".into(),
                vec![("FAILSAFE", "link-lost".into())],
            );
            self.set_phase(Phase::LinkLost, "autopilot link lost", now, out);
        }
    }

    pub(super) fn on_command_failed(
        &mut self,
        operation: Operation,
        reason: &str,
        now: f64,
        out: &mut Vec<Action>,
    ) {
        if operation == Operation::Arm {
            // The autopilot's own checks said no: what it said, and a retry, not an error.
            self.log(
                out,
                Level::Warn,
                format!("{reason}; preflight again in {RETRY_TAKE_OFF_AFTER_S:.0} s"),
                vec![("ARM_REFUSED", reason.to_string())],
            );
        } else {
            self.log(
                out,
                Level::Error,
                format!("{operation:?} failed: {reason}"),
                vec![],
            );
        }
        match operation {
            Operation::TakeOff | Operation::Arm if self.phase != Phase::TakingOff => {}
            Operation::TakeOff | Operation::Arm if self.vehicle.is_some_and(|v| v.in_air) => {
                // Never arm and take off again in the air; and no climb to finish first.
                self.return_after_climb = None;
                self.return_home_now("take-off failed in the air", now, out);
            }
            Operation::TakeOff | Operation::Arm => {
                // On the ground: try again in a while from preflight, the checks first.
                self.airborne_since = None;
                self.set_phase(Phase::Preflight, "take-off failed", now, out);
                self.phase_timer = Some(PhaseTimer::RetryTakeOff {
                    at: now + RETRY_TAKE_OFF_AFTER_S,
                });
            }
            Operation::TakeControl => self.return_home("could not take control", now, out),
            Operation::ReturnToLaunch => {
                self.set_phase(
                    Phase::ReturningBySetpoints,
                    "return-to-launch refused",
                    now,
                    out,
                );
                self.fly_home(now, out);
            }
            Operation::Land | Operation::Hold => {}
        }
    }

    pub(super) fn on_shutdown(&mut self, hold: bool, now: f64, out: &mut Vec<Action>) {
        let airborne = self.airborne_since.is_some()
            && !matches!(
                self.phase,
                Phase::Returning | Phase::Landing | Phase::Landed
            );
        if !airborne {
            return;
        }
        if self.phase == Phase::TakenOver {
            self.log(
                out,
                Level::Warn,
                "shutting down while the vehicle is taken over: nothing commanded".into(),
                vec![],
            );
            return;
        }
        if hold {
            out.push(Action::Hold);
            self.log(
                out,
                Level::Warn,
                "shutting down: vehicle told to hold".into(),
                vec![],
            );
        } else {
            // The daemon goes away: no climb is finished first (nobody would fly the return
            // after it), the autopilot's return from the climb is commanded now.
            self.return_home_now("daemon shutting down", now, out);
        }
    }

    /// Checks every return-to-home trigger; true if one fired.
    pub(super) fn failsafes(&mut self, now: f64, out: &mut Vec<Action>) -> bool {
        let f = self.config.failsafe.clone();
        let trigger = self.failsafe_trigger(&f, now);
        if let Some((name, reason)) = trigger {
            self.log(
                out,
                Level::Warn,
                format!("failsafe {name}: {reason}"),
                vec![("FAILSAFE", name.to_string())],
            );
            self.return_home(&format!("failsafe {name}: {reason}"), now, out);
            return true;
        }
        false
    }

    pub(super) fn failsafe_trigger(
        &self,
        f: &FailsafeConfig,
        now: f64,
    ) -> Option<(&'static str, String)> {
        let flight = self.flight_time_s(now);
        if flight >= f.flight_time_limit_s {
            return Some((
                "flight-time",
                format!("{flight:.0} s flown, limit {:.0} s", f.flight_time_limit_s),
            ));
        }
        // A silent autopilot is the link-loss failsafe's business; a talking one whose position
        // does not update is a stale estimate. Talking means heard since the position went
        // stale: a frozen autopilot's last messages, a little after its last position, are
        // not a stale estimate but the start of a link loss.
        let stale_since = self.position_at + f.position_timeout_s;
        let talking = now - self.vehicle_heard_at <= f.position_timeout_s
            && self.vehicle_heard_at > stale_since;
        if talking && now > stale_since {
            return Some((
                "stale-position",
                format!("no position for {:.1} s", now - self.position_at),
            ));
        }
        let view = self.vehicle?;
        let Some(position) = view.position.filter(|p| p.is_finite()) else {
            return Some(("invalid-position", "position estimate is not finite".into()));
        };
        if !self.inside_fence(position) {
            return Some((
                "geofence",
                format!(
                    "at ({:.0}, {:.0}), outside the search area plus {:.0} m",
                    position.x, position.y, f.geofence_margin_m
                ),
            ));
        }
        if let Some(battery) = view.battery_percent {
            let needed = self.battery_needed_percent(position, battery, now, f);
            if battery < needed {
                return Some((
                    "battery",
                    format!("{battery:.0}% left, {needed:.0}% needed to get home"),
                ));
            }
        }
        if f.ground_link_timeout_s > 0.0 && now - self.last_ground_heard >= f.ground_link_timeout_s
        {
            return Some((
                "ground-link",
                format!("ground silent for {:.0} s", now - self.last_ground_heard),
            ));
        }
        None
    }

    /// Energy for the flight home (measured drain, or the configured one early on) plus the
    /// reserve.
    fn battery_needed_percent(
        &self,
        position: Vec2,
        battery: f64,
        now: f64,
        f: &FailsafeConfig,
    ) -> f64 {
        let default_per_s = f.battery_drain_percent_per_min / 60.0;
        let per_s = match self.battery_at_takeoff {
            Some((t0, b0)) if now - t0 >= 60.0 && b0 > battery => (b0 - battery) / (now - t0),
            _ => default_per_s,
        };
        let time_home = self
            .return_profile
            .time_home_s(position.length(), self.altitude());
        // 30% margin on the estimate, for wind.
        f.battery_reserve_percent + 1.3 * per_s * time_home
    }

    pub(super) fn on_return_profile(&mut self, profile: ReturnProfile, out: &mut Vec<Action>) {
        if !profile.is_valid() {
            self.log(
                out,
                Level::Warn,
                format!("ignoring the autopilot's return parameters: {profile:?}"),
                vec![],
            );
            return;
        }
        self.return_profile = profile;
        if let Some(fleet) = self.fleet.as_mut() {
            fleet.set_return_profile(profile);
        }
        let reach = self
            .flown
            .area
            .inclusion()
            .iter()
            .map(|vertex| vertex.length())
            .fold(0.0, f64::max);
        self.log(
            out,
            Level::Info,
            format!(
                "return from the autopilot's parameters: {:.1} m/s home at {:.0} m or higher, \
                 {:.1} / {:.1} m/s down (slow below {:.0} m), {:.0} s over home; \
                 {:.0} s from the far corner",
                profile.speed_mps,
                profile.return_altitude_m,
                profile.descent_mps,
                profile.land_mps,
                profile.slow_below_m,
                profile.loiter_s,
                profile.time_home_s(reach, self.altitude()),
            ),
            vec![],
        );
    }

    pub(super) fn return_home(&mut self, reason: &str, now: f64, out: &mut Vec<Action>) {
        // Climbing in a fleet of layers, the climb goes on to the layer and the return
        // follows from there by setpoints, to land in turn: the autopilot's return from
        // the climb lands at once, and two drones cut short in their climbs at the shared
        // launch point came down together, one onto the other.
        if self.phase == Phase::TakingOff && self.lands_in_turn() {
            if self.return_after_climb.is_none() {
                self.return_reason = Some(reason.to_string());
                self.return_after_climb = Some(reason.to_string());
                self.log(
                    out,
                    Level::Info,
                    format!(
                        "{reason}: returning once at this drone's layer, {:.0} m, to land in turn",
                        self.altitude()
                    ),
                    vec![("REASON", reason.to_string())],
                );
            }
            return;
        }
        self.return_home_now(reason, now, out);
    }

    /// As [`Mission::return_home`], without waiting for a climb to end.
    pub(super) fn return_home_now(&mut self, reason: &str, now: f64, out: &mut Vec<Action>) {
        if matches!(
            self.phase,
            Phase::Returning | Phase::ReturningBySetpoints | Phase::Landing | Phase::Landed
        ) {
            return;
        }
        if self.airborne_since.is_none() {
            self.log(
                out,
                Level::Info,
                format!("{reason}: on the ground, nothing to do"),
                vec![],
            );
            return;
        }
        self.return_reason = Some(reason.to_string());
        self.takeover = None;
        // The autopilot's return flies straight home: around a no-fly zone, we fly home.
        if matches!(
            self.phase,
            Phase::Patrol | Phase::Dash | Phase::Search | Phase::Found | Phase::Confirming
        ) && (self.straight_home_blocked() || self.lands_in_turn())
        {
            let how = if self.straight_home_blocked() {
                "home around the no-fly zones"
            } else {
                "home at this drone's layer, to land in turn"
            };
            self.set_phase(
                Phase::ReturningBySetpoints,
                &format!("{reason}; {how}"),
                now,
                out,
            );
            self.fly_home(now, out);
            return;
        }
        self.lose_control();
        out.push(Action::ReturnToLaunch);
        self.target = None;
        self.set_phase(Phase::Returning, reason, now, out);
    }
}
