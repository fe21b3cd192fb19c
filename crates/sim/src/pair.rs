//! `Pair`: the executive that flies (`Mission`) and the simulated autopilot's vehicle
//! (`sitl::SimVehicle`, its physics and mode rules), with the survivor, observers and camera,
//! in virtual time and without sockets. Between them sits what the daemon's host does with
//! the mission's actions, here as direct calls: arm and take off, hand control to the
//! setpoints (PX4's pre-stream included), stream the latest target, return, land, hold. So
//! a Monte-Carlo figure includes the take-off, the acceptance radius, the failsafes, the
//! hover over a find and the revisit rules of the mission that flies.

use crate::models::{Observer, PendingReport, Survivor, observe};
use crate::scenario::Scenario;
use crate::sitl::{Autopilot, SimVehicle, VehicleParams};
use sarpilot_core::area::Area;
use sarpilot_core::geo::Vec2;
use sarpilot_core::mission::{
    Action, AreaSource, AreaUpdate, Event, FailsafeConfig, Mission, MissionConfig, Operation,
    Phase, SearchConfig, VehicleView,
};
use sarpilot_core::planner::{Grid, StrategyKind};
use sarpilot_mavlink::dialect::{MavCmd, MavResult};
use sarpilot_mavlink::vehicle::{
    CLIMB_DONE_FRACTION, Flavour, FlightMode, PX4_OFFBOARD_PRESTREAM, command, return_parameters,
};

/// The mission hears the vehicle this often (the daemon forwards telemetry at 10-20 Hz).
pub const VIEW_EVERY_S: f64 = 0.1;
/// The battery outlasts the scenario's flight: the scenario's flight time is the limit.
const ENDURANCE_FACTOR: f64 = 2.0;

/// The mission a scenario flies: its area from home, cell, altitude, speed, acceptance radius
/// (the scenario's, else the daemon's default) and its flight time as the flight-time limit.
/// The simulator and the demo both fly this one.
pub fn mission_config(scenario: &Scenario, grid: &Grid, kind: StrategyKind) -> MissionConfig {
    let home = Vec2::new(scenario.uav.start_m[0], scenario.uav.start_m[1]);
    let defaults = SearchConfig::default();
    let origin = grid.origin() - home;
    MissionConfig {
        search: SearchConfig {
            // A polygon comes as a file's area would: given once home is known.
            area: if scenario.has_polygon() {
                AreaSource::File
            } else {
                AreaSource::Rectangle
            },
            origin_m: [origin.x, origin.y],
            width_m: grid.width_m(),
            height_m: grid.height_m(),
            cell_m: grid.cell_m(),
            altitude_m: scenario.uav.altitude_m,
            strategy: kind,
            cruise_speed_mps: scenario.uav.max_speed_mps,
            turn_accel_mps2: scenario.uav.max_accel_mps2,
            acceptance_radius_m: scenario
                .uav
                .acceptance_radius_m
                .unwrap_or(defaults.acceptance_radius_m),
            ..defaults
        },
        failsafe: FailsafeConfig {
            flight_time_limit_s: scenario.uav.flight_time_s,
            ..FailsafeConfig::default()
        },
    }
}

/// The simulated autopilot's airframe for a scenario: its speed and acceleration, and a
/// battery that outlasts the scenario's flight.
pub fn vehicle_params(scenario: &Scenario, autopilot: Autopilot) -> VehicleParams {
    let mut params = VehicleParams::new(autopilot);
    params.max_speed_mps = scenario.uav.max_speed_mps;
    params.max_accel_mps2 = scenario.uav.max_accel_mps2;
    params.endurance_s = ENDURANCE_FACTOR * scenario.uav.flight_time_s;
    params
}

/// What the host is waiting for before it tells the mission an operation is done.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Pending {
    Nothing,
    /// Climbing to this height after NAV_TAKEOFF.
    Climb {
        altitude_m: f64,
        until_s: f64,
    },
    /// Setpoints stream; at `at_s` the host asks for OFFBOARD / GUIDED, then reports `then`.
    HandOver {
        at_s: f64,
        then: HandOverDone,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum HandOverDone {
    TookOff { altitude_m: f64 },
    ControlTaken,
}

/// Something worth a line in `--trace`.
pub type Note = (f64, String);

/// The mission and the vehicle, and the host between them.
pub struct Pair {
    pub mission: Mission,
    pub vehicle: SimVehicle,
    flavour: Flavour,
    /// Home in the scenario's frame: the mission works in metres east and north of it.
    home: Vec2,
    /// The latest setpoint, north-east-down from home (the EKF origin is home here).
    streaming: Option<[f64; 3]>,
    /// The streamed target's velocity feed-forward, north and east.
    feed_forward: [f64; 2],
    pending: Pending,
    /// Wall-clock time spent in `Mission::handle`, and how many calls.
    pub handle_time_s: f64,
    pub handle_calls: u64,
    pub handle_max_s: f64,
    /// Position targets the mission asked for.
    pub gotos: u64,
    pub notes: Vec<Note>,
    pub keep_notes: bool,
    /// The link between the daemon and the autopilot: while down, no setpoint reaches the
    /// vehicle and the mission hears nothing of it.
    link_up: bool,
    /// The mission's configuration, for a restart.
    config: MissionConfig,
    /// What the mission told the fleet since the host last took it.
    pub fleet_out: Vec<sarpilot_core::fleet::FleetNews>,
    /// A polygon scenario's area in the mission's frame, given to the mission as the daemon's
    /// host gives a file's or a fence's.
    area: Option<Area>,
    /// Targets the mission set outside the area while searching, or in a no-fly zone: none,
    /// ever, is the rule.
    pub targets_outside: u64,
    /// A confirming detour (north-east-down from home) the host flies in place of the
    /// mission's target, which it keeps and streams again when the detour ends.
    detour: Option<[f64; 3]>,
}

impl Pair {
    /// The mission configured from the scenario (area, cell, speed, acceptance radius, flight
    /// time, strategy) over a PX4 on the ground at the scenario's start.
    pub fn new(scenario: &Scenario, grid: &Grid, kind: StrategyKind) -> Self {
        // The scenario's grid is valid (checked when loaded), so the mission's is too.
        match Self::with_config(scenario, mission_config(scenario, grid, kind)) {
            Ok(pair) => pair,
            Err(e) => unreachable!("a valid scenario makes a valid mission: {e}"),
        }
    }

    /// As [`Pair::new`], with the mission configured by hand (`mission_config` edited).
    pub fn with_config(
        scenario: &Scenario,
        config: MissionConfig,
    ) -> Result<Self, sarpilot_core::planner::PlanError> {
        let home = Vec2::new(scenario.uav.start_m[0], scenario.uav.start_m[1]);
        let mut params = vehicle_params(scenario, Autopilot::Px4);
        // The EKF origin at home: the mission's frame and the vehicle's differ only in axes.
        params.home_ned = [0.0, 0.0];
        let area = scenario
            .has_polygon()
            .then(|| scenario.area_from(home))
            .transpose()
            .map_err(|e| sarpilot_core::planner::PlanError::Area(e.to_string()))?;
        let mission = Mission::new(config.clone(), true)?;
        let mut pair = Self {
            mission,
            vehicle: SimVehicle::new(params),
            flavour: Flavour::Px4,
            home,
            streaming: None,
            feed_forward: [0.0; 2],
            pending: Pending::Nothing,
            handle_time_s: 0.0,
            handle_calls: 0,
            handle_max_s: 0.0,
            gotos: 0,
            notes: Vec::new(),
            keep_notes: false,
            link_up: true,
            config,
            fleet_out: Vec::new(),
            area,
            targets_outside: 0,
            detour: None,
        };
        pair.give_area(0.0);
        Ok(pair)
    }

    /// A polygon's area to the mission, as the daemon's area keeper gives it.
    fn give_area(&mut self, now: f64) {
        if let Some(area) = self.area.clone() {
            let fingerprint = area.fingerprint();
            self.handle(
                Event::Area(AreaUpdate {
                    area,
                    fingerprint,
                    source: "file",
                }),
                now,
            );
        }
    }

    /// The autopilot link goes down (`false`) or comes back (`true`); the mission hears of it.
    pub fn set_link(&mut self, up: bool, now: f64) {
        if up == self.link_up {
            return;
        }
        self.link_up = up;
        if up {
            self.link_came_up(now);
        } else {
            self.handle(Event::LinkLost, now);
        }
    }

    /// What the daemon does when the link comes up: tells the mission, sets the autopilot's
    /// return altitude to the drone's layer in a fleet, reads the autopilot's return
    /// parameters (here from the simulated autopilot's table, with the daemon's names and
    /// units) and gives the mission the profile.
    fn link_came_up(&mut self, now: f64) {
        self.handle(Event::LinkUp, now);
        if let Some(metres) = self.mission.return_altitude_wanted() {
            let (name, value) = return_parameters::return_altitude_setting(self.flavour, metres);
            // The simulated autopilot has the parameter; a refusal would leave its own.
            let _ = self.vehicle.params.parameters.set(name, value);
        }
        let parameters = &self.vehicle.params.parameters;
        if let Ok(profile) =
            return_parameters::profile(self.flavour, |name| parameters.get(name).map(f64::from))
        {
            self.handle(Event::ReturnProfile(profile), now);
        }
    }

    /// The daemon dies and starts again: a new mission from the record the old one wrote
    /// (`None`: the record is lost), with the host's operations forgotten.
    pub fn restart(
        &mut self,
        record: Option<sarpilot_core::mission::MissionRecord>,
        policy: sarpilot_core::mission::ResumePolicy,
        now: f64,
    ) -> Result<(), sarpilot_core::planner::PlanError> {
        self.mission = match record {
            Some(record) => Mission::restore(self.config.clone(), true, record, policy)?,
            None => {
                let mut fresh = Mission::new(self.config.clone(), true)?;
                fresh.set_resume_policy(policy);
                fresh
            }
        };
        self.streaming = None;
        self.pending = Pending::Nothing;
        self.give_area(now);
        self.link_came_up(now);
        Ok(())
    }

    /// Sends an operator command, as the ground would.
    pub fn operator(&mut self, command: sarpilot_core::mission::OperatorCommand, now: f64) {
        self.handle(Event::Operator(command), now);
    }

    /// The vehicle's position in the scenario's frame.
    pub fn position(&self) -> Vec2 {
        let [n, e, _] = self.vehicle.position_ned();
        self.home + Vec2::new(e, n)
    }

    /// Height above home, metres.
    pub fn altitude_m(&self) -> f64 {
        -self.vehicle.position_ned()[2]
    }

    pub fn in_air(&self) -> bool {
        !self.vehicle.on_ground()
    }

    /// Starts the mission: the link is up.
    pub fn start(&mut self, now: f64) {
        self.link_came_up(now);
    }

    /// Advances the vehicle by `dt` to `now`, streams the setpoint, finishes what the host
    /// was waiting for, and gives the mission its view (every `VIEW_EVERY_S`) and, when due, its timeout.
    pub fn step(&mut self, dt: f64, now: f64, view_due: bool) {
        if self.link_up {
            match (self.detour, self.streaming) {
                // A stop over the point, while the mission's own target waits.
                (Some(ned), Some(_)) => self.vehicle.setpoint(ned, [0.0; 2], now),
                (_, Some(ned)) => self.vehicle.setpoint(ned, self.feed_forward, now),
                (_, None) => {}
            }
        }
        self.vehicle.step(dt, now);
        self.finish_pending(now);
        if view_due && self.link_up {
            let view = self.view();
            self.handle(Event::Vehicle(view), now);
        }
        if self.mission.poll_timeout().is_some_and(|due| due <= now) {
            self.handle(None, now);
        }
        for notice in self.vehicle.notices.drain(..) {
            if self.keep_notes {
                self.notes.push((now, format!("autopilot: {notice}")));
            }
        }
    }

    /// Flies over `at` (scenario frame) at `altitude_m` instead of the mission's target, or
    /// (`None`) back to the mission's target. Only while the mission streams setpoints: a
    /// return or a landing stops the stream, and the detour with it.
    pub fn set_detour(&mut self, at: Option<(Vec2, f64)>) {
        self.detour = at.map(|(p, altitude_m)| {
            let local = p - self.home;
            [local.y, local.x, -altitude_m]
        });
    }

    /// A report, in the scenario's frame.
    pub fn sighting(&mut self, mut sighting: sarpilot_core::planner::Sighting, now: f64) {
        sighting.position = sighting.position - self.home;
        self.handle(Event::Sighting(sighting), now);
    }

    /// News from another drone, in this mission's frame (the fleet's drones share a home).
    pub fn fleet_message(&mut self, message: sarpilot_core::fleet::FleetMessage, now: f64) {
        self.handle(Event::Fleet(message), now);
    }

    /// The camera saw the survivor at `at` (scenario frame).
    pub fn detection(&mut self, at: Vec2, now: f64) {
        self.handle(Event::Detection(at - self.home), now);
    }

    pub fn view(&self) -> VehicleView {
        let v = &self.vehicle;
        let [n, e, _] = v.position_ned();
        let ready = v.ready();
        VehicleView {
            position: ready.then_some(Vec2::new(e, n)),
            altitude_m: v.altitude_m(),
            position_age_s: 0.0,
            armed: v.armed,
            in_air: !v.on_ground(),
            on_ground: v.on_ground(),
            gps_ok: ready,
            home_set: ready,
            battery_percent: Some(v.battery_fraction() * 100.0),
            mode: Some(self.flavour.mode_of(v.custom_mode)),
            reboots: 0,
            prearm_ok: Some(v.prearm_ok()),
            failsafe_notice_age_s: None,
            ground_mode_command: None,
        }
    }

    /// One event, or (`None`) the mission's own deadline, timed as a decision.
    fn handle(&mut self, event: impl Into<Option<Event>>, now: f64) {
        let began = std::time::Instant::now();
        let actions = match event.into() {
            Some(event) => self.mission.handle(event, now),
            None => self.mission.handle_timeout(now),
        };
        let took = began.elapsed().as_secs_f64();
        self.handle_time_s += took;
        self.handle_max_s = self.handle_max_s.max(took);
        self.handle_calls += 1;
        for action in actions {
            self.execute(action, now);
        }
    }

    fn command(&mut self, (command, params): (MavCmd, [f32; 7]), now: f64) -> Result<(), String> {
        if !self.link_up {
            return Err(format!("{command:?}: no COMMAND_ACK (link down)"));
        }
        match self.vehicle.command(command, params, now) {
            MavResult::MAV_RESULT_ACCEPTED => Ok(()),
            refused => Err(format!("{command:?} refused: {refused:?}")),
        }
    }

    fn set_mode(&mut self, mode: FlightMode, now: f64) -> Result<(), String> {
        self.command(command::set_mode(self.flavour, mode), now)
    }

    fn failed(&mut self, operation: Operation, why: String, now: f64) {
        self.pending = Pending::Nothing;
        self.handle(Event::CommandFailed(operation, why), now);
    }

    fn execute(&mut self, action: Action, now: f64) {
        match action {
            Action::TakeOff { altitude_m } => {
                // A refused arm is the autopilot's pre-arm checks, as the host tells it.
                if let Err(why) = self.command(command::arm(true), now) {
                    self.failed(Operation::Arm, why, now);
                    return;
                }
                // PX4's NAV_TAKEOFF altitude is above mean sea level: home is at 0.
                match self.command(command::take_off(altitude_m as f32), now) {
                    Ok(()) => {
                        self.pending = Pending::Climb {
                            altitude_m,
                            until_s: now + 120.0,
                        }
                    }
                    Err(why) => self.failed(Operation::TakeOff, why, now),
                }
            }
            Action::TakeControl { at, altitude_m } => {
                self.streaming = Some([at.y, at.x, -altitude_m]);
                self.feed_forward = [0.0; 2];
                self.pending = Pending::HandOver {
                    at_s: now + PX4_OFFBOARD_PRESTREAM.as_secs_f64(),
                    then: HandOverDone::ControlTaken,
                };
            }
            Action::Goto {
                position,
                altitude_m,
                velocity,
            } => {
                self.gotos += 1;
                if let Some(area) = &self.area {
                    let searching = self.mission.phase().is_searching();
                    if area.in_no_fly(position, 0.0)
                        || (searching && area.distance_outside(position) > 1e-6)
                    {
                        self.targets_outside += 1;
                    }
                }
                self.streaming = Some([position.y, position.x, -altitude_m]);
                self.feed_forward = [velocity.y, velocity.x];
            }
            Action::StopSetpoints => self.streaming = None,
            // As the host does: a return, landing or hold ends a take-off or hand-over in
            // progress (its end would hand control back to our setpoints).
            Action::ReturnToLaunch => {
                self.pending = Pending::Nothing;
                self.streaming = None;
                if let Err(why) = self.command(command::return_to_launch(), now) {
                    self.failed(Operation::ReturnToLaunch, why, now);
                }
            }
            Action::Land => {
                self.pending = Pending::Nothing;
                self.streaming = None;
                if let Err(why) = self.command(command::land(), now) {
                    self.failed(Operation::Land, why, now);
                }
            }
            Action::Hold => {
                self.pending = Pending::Nothing;
                if let Err(why) = self.set_mode(FlightMode::Hold, now) {
                    self.failed(Operation::Hold, why, now);
                }
            }
            Action::Status(text) => {
                if self.keep_notes {
                    self.notes.push((now, text));
                }
            }
            Action::Log(record) => {
                if self.keep_notes {
                    self.notes.push((now, record.message));
                }
            }
            Action::Persist(_) => {}
            Action::Fleet(news) => self.fleet_out.push(news),
        }
    }

    /// Ends a climb or a hand-over once the vehicle is there.
    fn finish_pending(&mut self, now: f64) {
        match self.pending {
            Pending::Nothing => {}
            Pending::Climb {
                altitude_m,
                until_s,
            } => {
                let height = self.vehicle.altitude_m();
                if height >= CLIMB_DONE_FRACTION * altitude_m {
                    let [n, e, _] = self.vehicle.position_ned();
                    self.streaming = Some([n, e, -height]);
                    self.feed_forward = [0.0; 2];
                    self.pending = Pending::HandOver {
                        at_s: now + PX4_OFFBOARD_PRESTREAM.as_secs_f64(),
                        then: HandOverDone::TookOff { altitude_m: height },
                    };
                } else if now >= until_s {
                    self.failed(
                        Operation::TakeOff,
                        format!("climb stopped at {height:.1} m"),
                        now,
                    );
                }
            }
            Pending::HandOver { at_s, then } if now >= at_s => {
                self.pending = Pending::Nothing;
                let operation = match then {
                    HandOverDone::TookOff { .. } => Operation::TakeOff,
                    HandOverDone::ControlTaken => Operation::TakeControl,
                };
                match self.set_mode(FlightMode::External, now) {
                    Ok(()) => {
                        let event = match then {
                            HandOverDone::TookOff { altitude_m } => Event::TookOff { altitude_m },
                            HandOverDone::ControlTaken => Event::ControlTaken,
                        };
                        self.handle(event, now);
                    }
                    Err(why) => self.failed(operation, why, now),
                }
            }
            Pending::HandOver { .. } => {}
        }
    }

    /// Whether the mission is still looking (or about to): not returning, landing, landed,
    /// taken over or lost.
    pub fn looking(&self) -> bool {
        matches!(
            self.mission.phase(),
            Phase::WaitingForVehicle | Phase::Preflight | Phase::TakingOff
        ) || self.mission.phase().is_searching()
    }
}

/// Steps the survivors and observers, and delivers due reports to the pair.
pub struct Ground<'a> {
    pub scenario: &'a Scenario,
    /// The area in the scenario's frame: where the survivors walk and observers report.
    pub area: Area,
    pub survivors: Vec<Survivor>,
    /// Survivors confirmed found: no longer reported, and no longer a detection.
    pub found: Vec<bool>,
    pub observers: Vec<Observer>,
    pub pending: Vec<PendingReport>,
}

impl Ground<'_> {
    /// One step of the world; returns the reports due now. A found survivor walks on (so
    /// the world's random draws do not depend on who found whom when), but is reported no
    /// more, and a report about them still on its way is dropped: the mission knows that
    /// survivor, and a report they explain does not restart the search.
    pub fn step(&mut self, now: f64, dt: f64, rng: &mut impl rand::Rng) -> Vec<PendingReport> {
        for survivor in &mut self.survivors {
            survivor.step(&self.area, dt, rng);
        }
        let found = &self.found;
        self.pending
            .retain(|r| !found.get(r.survivor).copied().unwrap_or(false));
        observe(
            &mut self.observers,
            &self.survivors,
            &self.found,
            now,
            self.scenario,
            &self.area,
            rng,
            &mut self.pending,
        );
        let (due, later): (Vec<_>, Vec<_>) =
            self.pending.drain(..).partition(|r| r.deliver_at_s <= now);
        self.pending = later;
        due
    }
}
