//! A fleet's drones kept apart in flight: a drone holds short of another's keep-out, steps
//! off the leg of one that has the way, and lands at a shared home in turn. The rules are
//! the fleet's (`FleetState::separation`, `FleetState::landing_turn`), computed alike by
//! every drone from the same statuses; this is where the mission acts on them.

use super::{Action, Level, Mission};
use crate::fleet::{DroneId, LandingTurn, Separation};
use crate::geo::Vec2;

/// What the mission does to keep apart now, so that each change is commanded and logged
/// once.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) enum KeepApart {
    #[default]
    Flying,
    Holding {
        from: DroneId,
    },
    SteppingAside {
        from: DroneId,
        to: Vec2,
    },
    WaitingToLand {
        after: DroneId,
    },
    WaitingToTakeOff {
        after: DroneId,
    },
}

impl Mission {
    /// In a fleet, before the leg goes on: true while this drone holds or steps aside, and
    /// the leg waits (its target stands, so the others see where it is going).
    pub(super) fn keep_apart(&mut self, now: f64, out: &mut Vec<Action>) -> bool {
        let (Some(fleet), Some(target), Some(me), Some(view)) = (
            self.fleet.as_ref(),
            self.target,
            self.position(),
            self.vehicle,
        ) else {
            return false;
        };
        let radius = fleet.settings().keep_out_m;
        let wanted = fleet.separation(me, view.altitude_m, target, now);
        let before = self.keep_apart;
        match wanted {
            Separation::Clear => {
                if let KeepApart::Holding { from } | KeepApart::SteppingAside { from, .. } = before
                {
                    self.keep_apart = KeepApart::Flying;
                    self.log(
                        out,
                        Level::Info,
                        format!(
                            "clear of drone {from}: on to ({:.1}, {:.1})",
                            target.x, target.y
                        ),
                        vec![("FLEET_FROM", from.to_string())],
                    );
                    self.goto(target, out);
                }
                false
            }
            Separation::Hold { from } => {
                if before != (KeepApart::Holding { from }) {
                    self.keep_apart = KeepApart::Holding { from };
                    self.log(
                        out,
                        Level::Warn,
                        format!(
                            "holding at ({:.1}, {:.1}): drone {from} is in the way, less than a layer apart (keep-out {radius:.0} m)",
                            me.x, me.y
                        ),
                        vec![("FLEET_FROM", from.to_string())],
                    );
                    out.push(Action::Goto {
                        position: me,
                        altitude_m: self.altitude(),
                        velocity: Vec2::ZERO,
                    });
                }
                true
            }
            Separation::Sidestep { from, to } => {
                let same = matches!(before, KeepApart::SteppingAside { from: f, to: t }
                    if f == from && t.distance(to) < radius / 3.0);
                if !same {
                    self.keep_apart = KeepApart::SteppingAside { from, to };
                    self.log(
                        out,
                        Level::Warn,
                        format!(
                            "stepping aside to ({:.1}, {:.1}): drone {from} flies through here, less than a layer apart",
                            to.x, to.y
                        ),
                        vec![("FLEET_FROM", from.to_string())],
                    );
                    out.push(Action::Goto {
                        position: to,
                        altitude_m: self.altitude(),
                        velocity: Vec2::ZERO,
                    });
                }
                true
            }
        }
    }

    /// A new target, or a new phase, ends a hold or a step aside: the vehicle is sent
    /// elsewhere, so the next check holds it again where it then is if the way is still not
    /// clear. Kept, the hold would not be commanded again, and the drone flew on to its new
    /// target into the keep-out it was holding short of.
    pub(super) fn end_hold(&mut self) {
        if matches!(
            self.keep_apart,
            KeepApart::Holding { .. } | KeepApart::SteppingAside { .. }
        ) {
            self.keep_apart = KeepApart::Flying;
        }
    }

    /// Above home, whether this drone comes down now: alone always; in a fleet once no drone
    /// near this home is coming down or waits lower. Waiting, it hovers at its own layer.
    pub(super) fn landing_turn(&mut self, at: Vec2, now: f64, out: &mut Vec<Action>) -> bool {
        let (Some(fleet), Some(view)) = (self.fleet.as_ref(), self.vehicle) else {
            return true;
        };
        match fleet.landing_turn(at, view.altitude_m, now) {
            LandingTurn::Land => {
                if let KeepApart::WaitingToLand { after } = self.keep_apart {
                    self.log(
                        out,
                        Level::Info,
                        format!("drone {after} has landed or moved away: landing"),
                        vec![("FLEET_FROM", after.to_string())],
                    );
                }
                self.keep_apart = KeepApart::Flying;
                true
            }
            LandingTurn::Beside { of, at: pad } => {
                if self.landing_spot.is_none() {
                    self.land_beside(of, pad, out);
                }
                self.keep_apart = KeepApart::Flying;
                self.fly_home(now, out);
                false
            }
            LandingTurn::Wait { after } => {
                if self.keep_apart != (KeepApart::WaitingToLand { after }) {
                    self.keep_apart = KeepApart::WaitingToLand { after };
                    self.log(
                        out,
                        Level::Info,
                        format!(
                            "holding above home at {:.0} m: drone {after} lands first",
                            view.altitude_m
                        ),
                        vec![("FLEET_FROM", after.to_string())],
                    );
                }
                false
            }
        }
    }

    /// Lands two keep-outs from member `of`, which went silent in its take-off over home
    /// (at `pad`) and may hover there until its battery lands it: on this drone's side of
    /// it, so the way there keeps out of its column; the others that land beside it are
    /// taken in turn there as at home.
    pub(super) fn land_beside(&mut self, of: DroneId, pad: Vec2, out: &mut Vec<Action>) {
        let (Some(fleet), Some(me)) = (self.fleet.as_ref(), self.position()) else {
            return;
        };
        let away = me - pad;
        let side = if away.length() > 1.0 {
            away * (1.0 / away.length())
        } else {
            Vec2::new(1.0, 0.0)
        };
        let spot = pad + side * (2.0 * fleet.settings().keep_out_m);
        self.landing_spot = Some(spot);
        self.log(
            out,
            Level::Warn,
            format!(
                "drone {of} went silent in its take-off and may hover over home until its battery lands it: landing beside it at ({:.1}, {:.1})",
                spot.x, spot.y
            ),
            vec![("FLEET_FROM", of.to_string())],
        );
        out.push(Action::Status(format!(
            "sarpilot: landing beside home, drone {of} may hover over it"
        )));
    }

    /// On the ground at `at`, its slot in the stagger come: whether this drone takes off
    /// now; in a fleet once no drone is coming down at or bound for this launch point, nor
    /// in the air over it below this drone's layer. Waiting, it stays on the ground.
    pub(super) fn take_off_turn(&mut self, at: Vec2, now: f64, out: &mut Vec<Action>) -> bool {
        let Some(fleet) = self.fleet.as_ref() else {
            return true;
        };
        match fleet.take_off_turn(at, self.search_altitude(), now) {
            LandingTurn::Land => {
                if let KeepApart::WaitingToTakeOff { after } = self.keep_apart {
                    self.keep_apart = KeepApart::Flying;
                    // The drones held with it are released together: staggered again, the
                    // higher layers first.
                    let again = fleet.restagger_s(at, now);
                    if again > 0.0 {
                        let delay = fleet.settings().take_off_delay_s();
                        self.checks_passed_at = Some(now + again - delay);
                        self.log(
                            out,
                            Level::Info,
                            format!(
                                "drone {after} has landed or moved away: taking off in {again:.0} s, after the drones of the layers above"
                            ),
                            vec![("FLEET_FROM", after.to_string())],
                        );
                        return false;
                    }
                    self.log(
                        out,
                        Level::Info,
                        format!("drone {after} has landed or moved away: taking off"),
                        vec![("FLEET_FROM", after.to_string())],
                    );
                }
                true
            }
            // A take-off is never told to go elsewhere: it waits under one hovering.
            LandingTurn::Wait { after } | LandingTurn::Beside { of: after, .. } => {
                if self.keep_apart != (KeepApart::WaitingToTakeOff { after }) {
                    self.keep_apart = KeepApart::WaitingToTakeOff { after };
                    self.log(
                        out,
                        Level::Info,
                        format!(
                            "take-off held: drone {after} is landing at, coming down over or flying low over the launch point"
                        ),
                        vec![("FLEET_FROM", after.to_string())],
                    );
                }
                false
            }
        }
    }

    /// A fleet of several layers flies home by setpoints at its own layer and lands in
    /// turn: the autopilot's return would climb every drone to one return altitude and
    /// bring them down together.
    pub(super) fn lands_in_turn(&self) -> bool {
        self.fleet.as_ref().is_some_and(|f| f.settings().layers > 1)
            && self.position().is_some_and(|p| p.is_finite())
    }
}
