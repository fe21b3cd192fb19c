//! `Pair`: the executive that flies (`Mission`) and the simulated autopilot's vehicle
//! (`sitl::SimVehicle`, its physics and mode rules), with the survivor, observers and camera,
//! in virtual time and without sockets. Between them sits what the daemon's host does with
//! the mission's actions, here as direct calls: the take-off and hand-over by the daemon's
//! own machine (`vehicle::TakeOff`: ArduPilot's GUIDED before arming, PX4's pre-stream, the
//! stall watch), stream the latest target, return, land, hold. So a Monte-Carlo figure
//! includes the take-off, the acceptance radius, the failsafes, the hover over a find and
//! the revisit rules of the mission that flies, on either autopilot.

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
use sarpilot_mavlink::vehicle::takeoff::{self, TakeOff};
use sarpilot_mavlink::vehicle::{Flavour, FlightMode, command, return_parameters};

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
        reports: Default::default(),
    }
}

/// The simulated autopilot's airframe for a scenario: its speed and acceleration, a
/// battery that outlasts the scenario's flight, and the scenario's ceiling.
pub fn vehicle_params(scenario: &Scenario, autopilot: Autopilot) -> VehicleParams {
    let mut params = VehicleParams::new(autopilot);
    params.max_speed_mps = scenario.uav.max_speed_mps;
    params.max_accel_mps2 = scenario.uav.max_accel_mps2;
    params.endurance_s = ENDURANCE_FACTOR * scenario.uav.flight_time_s;
    params.max_altitude_m = scenario.uav.ceiling_m;
    params
}

/// The daemon's name for the autopilot the simulator plays.
pub fn flavour_of(autopilot: Autopilot) -> Flavour {
    match autopilot {
        Autopilot::Px4 => Flavour::Px4,
        Autopilot::ArduCopter => Flavour::ArduPilot,
    }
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
    /// The take-off or hand-over in progress: the daemon's machine, driven here.
    procedure: Option<TakeOff>,
    /// Take-offs the mission asked for (a stalled one is asked for again).
    pub take_offs: u32,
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
    /// time, strategy) over the scenario's autopilot on the ground at its start.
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
        let autopilot = scenario.uav.autopilot;
        let mut params = vehicle_params(scenario, autopilot);
        // The EKF origin at home: the mission's frame and the vehicle's differ only in axes.
        params.home_ned = [0.0, 0.0];
        let area = scenario
            .has_polygon()
            .then(|| scenario.area_from(home))
            .transpose()
            .map_err(|e| sarpilot_core::planner::PlanError::Area(e.to_string()))?;
        let mut mission = Mission::new(config.clone(), true)?;
        // The simulated world's time is the wall clock: it runs on while the daemon is down.
        mission.set_wall_clock(0.0);
        let mut pair = Self {
            mission,
            vehicle: SimVehicle::new(params),
            flavour: flavour_of(autopilot),
            home,
            streaming: None,
            feed_forward: [0.0; 2],
            procedure: None,
            take_offs: 0,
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
    /// (`None`: the record is lost), with the host's operations forgotten. The time since the
    /// record was written (its stamp on the world's clock, to `now`) is the time it was down.
    /// [`Pair::daemon_down`] flies the vehicle alone meanwhile.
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
        self.mission.set_wall_clock(0.0);
        self.streaming = None;
        self.procedure = None;
        self.give_area(now);
        self.link_came_up(now);
        Ok(())
    }

    /// The daemon is down for `dt` to `now`: the autopilot flies alone (no setpoint, no
    /// mission), as after a `kill -9`, its failsafes its own.
    pub fn daemon_down(&mut self, dt: f64, now: f64) {
        self.vehicle.step(dt, now);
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
        self.drive_procedure(now);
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
            velocity: {
                let [vn, ve, _] = v.velocity_ned();
                Vec2::new(ve, vn)
            },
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
        self.procedure = None;
        self.handle(Event::CommandFailed(operation, why), now);
    }

    /// What the take-off machine reads: the vehicle's height and local position (the EKF
    /// origin is home here).
    fn telemetry(&self) -> takeoff::Telemetry {
        takeoff::Telemetry {
            height_m: Some(self.vehicle.altitude_m()),
            local_ned: Some(self.vehicle.position_ned()),
        }
    }

    /// Starts a take-off or hand-over, as the daemon's `Flight` does.
    fn begin(&mut self, mut machine: TakeOff, now: f64) {
        let _ = machine.handle(takeoff::Input::Telemetry(self.telemetry()), now);
        let outputs = machine.start(now);
        self.procedure = Some(machine);
        self.carry_out(outputs, now);
    }

    /// The machine's telemetry and deadline, once a step.
    fn drive_procedure(&mut self, now: f64) {
        let telemetry = self.telemetry();
        let Some(machine) = self.procedure.as_mut() else {
            return;
        };
        let mut outputs = machine.handle(takeoff::Input::Telemetry(telemetry), now);
        if machine.poll_timeout().is_some_and(|due| due <= now) {
            outputs.extend(machine.handle_timeout(now));
        }
        self.carry_out(outputs, now);
    }

    /// What the machine asks for, as the daemon's driver does it: commands answered at once
    /// by the simulated autopilot (or not at all, with the link down), the hold streamed
    /// unless a target streams already, the end told to the mission.
    fn carry_out(&mut self, mut outputs: Vec<takeoff::Output>, now: f64) {
        while !outputs.is_empty() {
            let mut next = Vec::new();
            for output in outputs {
                let Some(machine) = self.procedure.as_mut() else {
                    return;
                };
                match output {
                    takeoff::Output::Command {
                        command, params, ..
                    } => {
                        // The autopilot's words to an arm go with its answer, as on a link.
                        let notices = self.vehicle.notices.len();
                        let answer = if self.link_up {
                            takeoff::Input::Ack(self.vehicle.command(command, params, now))
                        } else {
                            takeoff::Input::NoAck(format!(
                                "{command:?}: no COMMAND_ACK (link down)"
                            ))
                        };
                        for text in &self.vehicle.notices[notices..] {
                            next.extend(
                                machine.handle(takeoff::Input::StatusText(text.clone()), now),
                            );
                        }
                        next.extend(machine.handle(answer, now));
                    }
                    takeoff::Output::Stream([n, e, d]) => {
                        if self.streaming.is_none() {
                            self.streaming = Some([n, e, d]);
                            self.feed_forward = [0.0; 2];
                        }
                    }
                    takeoff::Output::Note(text) => {
                        if self.keep_notes {
                            self.notes.push((now, text));
                        }
                    }
                    takeoff::Output::Done(event) => {
                        self.procedure = None;
                        self.handle(event, now);
                        return;
                    }
                }
            }
            outputs = next;
        }
    }

    fn execute(&mut self, action: Action, now: f64) {
        match action {
            Action::TakeOff { altitude_m } => {
                self.take_offs += 1;
                let home_amsl = Some(self.vehicle.params.home_alt_m);
                self.begin(TakeOff::climb(self.flavour, altitude_m, home_amsl), now);
            }
            Action::TakeControl { at, altitude_m } => {
                self.begin(
                    TakeOff::take_control(self.flavour, [at.y, at.x, -altitude_m]),
                    now,
                );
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
                self.procedure = None;
                self.streaming = None;
                if let Err(why) = self.command(command::return_to_launch(), now) {
                    self.failed(Operation::ReturnToLaunch, why, now);
                }
            }
            Action::Land => {
                self.procedure = None;
                self.streaming = None;
                if let Err(why) = self.command(command::land(), now) {
                    self.failed(Operation::Land, why, now);
                }
            }
            Action::Hold => {
                self.procedure = None;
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A 180 m square, 18 m cells, 10 m altitude, home at its south-west corner.
    const AREA: &str = r#"
name = "pair-take-off"
[area]
width_m = 180
height_m = 180
[uav]
start_m = [0.0, 0.0]
max_speed_mps = 10
max_accel_mps2 = 3
altitude_m = 10
fov_deg = 90
footprint_m = 18
flight_time_s = 600
[survivor]
speed_mps = 0.0
[observers]
count = 0
radius_m = 30
[sim]
dt_s = 0.1
"#;

    fn pair(autopilot: Autopilot, edit: impl FnOnce(&mut Scenario)) -> Pair {
        let mut scenario = match Scenario::parse(AREA) {
            Ok(s) => s,
            Err(e) => panic!("{e}"),
        };
        scenario.uav.autopilot = autopilot;
        edit(&mut scenario);
        let grid = scenario.grid().expect("grid");
        let mut pair = Pair::new(&scenario, &grid, StrategyKind::LawnMower);
        pair.keep_notes = true;
        pair.start(0.0);
        pair
    }

    /// Steps until the mission patrols; when it got there.
    fn until_patrol(pair: &mut Pair, limit_s: f64) -> f64 {
        let mut now = 0.0;
        while pair.mission.phase() != Phase::Patrol {
            now += 0.1;
            pair.step(0.1, now, true);
            assert!(
                now < limit_s,
                "no patrol after {limit_s} s: {:?} {:?}",
                pair.mission.phase(),
                pair.notes
            );
        }
        now
    }

    #[test]
    fn both_autopilots_take_off_by_their_own_sequence_into_the_patrol() {
        for autopilot in Autopilot::ALL {
            let mut p = pair(autopilot, |_| {});
            let at = until_patrol(&mut p, 60.0);
            assert_eq!(p.take_offs, 1);
            assert!(p.altitude_m() >= 8.9, "{autopilot:?} {}", p.altitude_m());
            let mode = p.flavour.mode_of(p.vehicle.custom_mode);
            assert_eq!(mode, FlightMode::External, "{autopilot:?} at {at} s");
            let notes: Vec<&str> = p.notes.iter().map(|(_, n)| n.as_str()).collect();
            // ArduPilot is put in GUIDED before it arms; PX4 takes off in AUTO.TAKEOFF.
            let guided = notes.iter().position(|n| *n == "autopilot: mode 4");
            let armed = notes.iter().position(|n| *n == "autopilot: Armed");
            match autopilot {
                Autopilot::ArduCopter => assert!(guided < armed && guided.is_some(), "{notes:?}"),
                Autopilot::Px4 => assert!(armed.is_some() && guided.is_none(), "{notes:?}"),
            }
        }
    }

    #[test]
    fn a_take_off_stalled_on_the_ground_is_given_up_and_tried_again_as_the_daemon_does() {
        for autopilot in Autopilot::ALL {
            let mut clean = pair(autopilot, |_| {});
            let clean_at = until_patrol(&mut clean, 60.0);
            let mut p = pair(autopilot, |_| {});
            p.vehicle.params.take_off_stalls = 1;
            let at = until_patrol(&mut p, 90.0);
            assert_eq!(p.take_offs, 2, "{autopilot:?}: {:?}", p.notes);
            let said = |needle: &str| {
                p.notes
                    .iter()
                    .find(|(_, n)| n.contains(needle))
                    .map(|(t, _)| *t)
            };
            let stalled = said("the climb stalled at 0.0 m")
                .unwrap_or_else(|| panic!("the stall is told: {:?}", p.notes));
            // The autopilot disarmed the stalled vehicle itself; the retry armed it again.
            assert!(said("Disarm").is_some(), "{autopilot:?}: {:?}", p.notes);
            // Eight seconds of no climb, five before preflight tries again, then the same
            // take-off as without the stall.
            assert!(stalled < at, "{autopilot:?}: stalled at {stalled:.1} s");
            assert!(
                (at - clean_at - (takeoff::CLIMB_STALL_WINDOW_S + 5.0)).abs() < 1.0,
                "{autopilot:?}: patrol at {at:.1} s, {clean_at:.1} s without the stall"
            );
            assert_eq!(p.mission.phase(), Phase::Patrol);
        }
    }

    #[test]
    fn a_climb_under_a_ceiling_searches_at_the_height_reached_without_a_second_take_off() {
        for autopilot in Autopilot::ALL {
            let mut p = pair(autopilot, |s| s.uav.ceiling_m = Some(6.0));
            until_patrol(&mut p, 60.0);
            assert_eq!(p.take_offs, 1);
            assert!((p.altitude_m() - 6.0).abs() < 0.3, "{}", p.altitude_m());
            assert!(
                p.notes.iter().any(|(_, n)| n.contains("climb stalled at")),
                "{:?}",
                p.notes
            );
        }
    }
}
