//! The on-board search executive, sans-IO: `Mission::handle(event, now) -> actions`. The
//! daemon, the demo and the tests drive the same code; it never touches a socket, a clock or
//! a file. Positions are local ENU metres from home (x east, y north).

mod area;
mod config;
mod detection;
mod failsafe;
mod fleet_detection;
mod flight_mode;
mod record;
mod restore;
mod separation;
mod start_gate;
mod takeover;

pub use crate::phase::Phase;
pub use crate::report::DetectionState;
pub use crate::return_profile::ReturnProfile;
pub use area::AreaUpdate;
pub use config::{
    AreaSource, BeliefConfig, FailsafeConfig, MAX_OBSERVERS, MissionConfig, ObserverConfig,
    SearchConfig,
};
pub use detection::{
    Answer, Candidate, DetectionConfig, DetectionRecord, FalseAlarm, MAX_DETECTIONS, MAX_QUEUED,
    OnUnconfirmed, SurvivorRecord, Survivors, ZONE_SIGMAS,
};
pub use flight_mode::FlightMode;
pub use record::{MissionRecord, RECORD_VERSION, SightingRecord};
pub use start_gate::{CompanionLoss, PREARM_PATIENCE_S};
pub use takeover::TakeoverCause;

use crate::fleet::{
    AreaNotice, FleetMessage, FleetNews, FleetSettings, FleetState, MemberStatus, Verdict,
};
use crate::geo::Vec2;
use crate::kinematics::{corner_speed, turn_angle};
use crate::planner::{Cell, Context, Grid, PlanError, Sighting, Strategy};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

/// The vehicle as the mission sees it, in the mission's frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleView {
    /// Local ENU position from home; `None` before any estimate.
    pub position: Option<Vec2>,
    pub altitude_m: f64,
    /// How old the position estimate is.
    pub position_age_s: f64,
    /// Horizontal velocity in the mission's frame (east, north), m/s; zero when unknown.
    pub velocity: Vec2,
    pub armed: bool,
    pub in_air: bool,
    pub on_ground: bool,
    pub gps_ok: bool,
    pub home_set: bool,
    pub battery_percent: Option<f64>,
    /// The autopilot's flight mode, from its heartbeat.
    pub mode: Option<FlightMode>,
    /// Reboots of the autopilot seen so far.
    pub reboots: u32,
    /// The autopilot's own pre-arm checks pass (SYS_STATUS); `None` until it says.
    pub prearm_ok: Option<bool>,
    /// How long ago the autopilot told of a failsafe of its own (a STATUSTEXT).
    pub failsafe_notice_age_s: Option<f64>,
    /// How long ago it acknowledged a mode command to another system (a ground station),
    /// and that system's id.
    pub ground_mode_command: Option<(u8, f64)>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum OperatorCommand {
    Start,
    Abort,
    Resume,
    /// Read the search area again (the autopilot's fence, or the area file).
    ReloadArea,
    /// The detection of this id is a survivor.
    Confirm(u32),
    /// The detection of this id is a false alarm.
    Reject(u32),
}

impl OperatorCommand {
    pub fn name(self) -> String {
        match self {
            OperatorCommand::Start => "start".into(),
            OperatorCommand::Abort => "abort".into(),
            OperatorCommand::Resume => "resume".into(),
            OperatorCommand::ReloadArea => "reload".into(),
            OperatorCommand::Confirm(id) => format!("confirm {id}"),
            OperatorCommand::Reject(id) => format!("reject {id}"),
        }
    }
}

/// What an operator or observer asks, answered with an [`Answer`] (`Event::Request`).
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    Operator(OperatorCommand),
    Sighting(Sighting),
}

/// A host operation that can fail, for `Event::CommandFailed`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Operation {
    /// The arming of a take-off: the autopilot refused (its pre-arm checks).
    Arm,
    TakeOff,
    TakeControl,
    ReturnToLaunch,
    Land,
    Hold,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Vehicle(VehicleView),
    LinkUp,
    LinkLost,
    Sighting(Sighting),
    /// The simulated camera saw the survivor here: it knows, nobody is asked.
    Detection(Vec2),
    /// A detection from a real camera: a question for the operator.
    Candidate(Candidate),
    /// A command or report whose answer the sender waits for: the mission's [`Verdict`]
    /// comes out of [`Mission::take_answers`] under `id`; `from` names the sender for the
    /// record (who confirmed a survivor).
    Request {
        id: u64,
        from: String,
        request: Request,
    },
    Operator(OperatorCommand),
    /// Anything from the ground station.
    GroundHeard,
    /// Take-off finished and our setpoints are in control, at this height above home (below
    /// the search altitude if the climb stalled).
    TookOff {
        altitude_m: f64,
    },
    /// A `TakeControl` succeeded: the autopilot acknowledged our mode.
    ControlTaken,
    CommandFailed(Operation, String),
    Fault(String),
    /// New failsafe limits (a configuration reload).
    FailsafeLimits(FailsafeConfig),
    /// How the autopilot flies its return, read from its parameters.
    ReturnProfile(ReturnProfile),
    /// The daemon is stopping: return home, or hold where it is.
    Shutdown {
        hold: bool,
    },
    /// News from another drone of the fleet (after [`Mission::join_fleet`]).
    Fleet(FleetMessage),
    /// What the autopilot does if sarpilot dies, read from its parameters (after
    /// [`Mission::check_companion_loss`]).
    CompanionLoss(CompanionLoss),
    /// The search area, read by the host (the autopilot's fence, a file) or changed in flight.
    Area(AreaUpdate),
    /// The host could not read or convert the area from `source` ("fence", "file").
    AreaRefused {
        source: &'static str,
        reason: String,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Warn,
    Error,
}

/// A structured log record: a message and journald-style fields.
#[derive(Debug, Clone, PartialEq)]
pub struct LogRecord {
    pub level: Level,
    pub message: String,
    pub fields: Vec<(&'static str, String)>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Arm, climb to the search altitude and hand control to our setpoints.
    TakeOff {
        altitude_m: f64,
    },
    /// Take control again in flight (after a restart or a resumed link), holding `at`.
    TakeControl {
        at: Vec2,
        altitude_m: f64,
    },
    /// Fly to `position`, passing it at `velocity` (a feed-forward in the mission's frame,
    /// m/s east and north; zero to stop there).
    Goto {
        position: Vec2,
        altitude_m: f64,
        velocity: Vec2,
    },
    StopSetpoints,
    ReturnToLaunch,
    Land,
    Hold,
    /// Tell the ground (STATUSTEXT) and the operator.
    Status(String),
    Log(LogRecord),
    /// Write this record to the state directory (atomically).
    Persist(MissionRecord),
    /// Tell the fleet (after [`Mission::join_fleet`]).
    Fleet(FleetNews),
}

/// How a restarted daemon treats a mission it finds in flight.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ResumePolicy {
    /// Carry on searching, skipping the cells already searched.
    Search,
    /// Return home.
    Return,
}

pub struct Mission {
    config: MissionConfig,
    grid: Grid,
    strategy: Box<dyn Strategy>,
    phase: Phase,
    auto_start: bool,
    start_requested: bool,
    vehicle: Option<VehicleView>,
    position_at: f64,
    vehicle_heard_at: f64,
    last_look_at: f64,
    link_up: bool,
    target: Option<Vec2>,
    /// The unit direction the target is passed in, when it is passed at speed (a
    /// feed-forward): crossing the line through it, square to that, counts as reaching it.
    passing: Option<Vec2>,
    sightings: Vec<SightingRecord>,
    /// Reports received while this drone was not searching (a return, a takeover, a lost
    /// link), the newest last: flown when the operator resumes, if still fresh.
    kept_reports: Vec<Sighting>,
    /// Cells reached since the latest sighting.
    searched: BTreeSet<Cell>,
    /// Cells a previous life of the daemon searched (from the record): each is skipped once
    /// when the strategy offers it, so a restart does not fly them again. Nothing else is
    /// skipped: whether a cell is worth another look is the strategy's call (a moving
    /// survivor makes an old look stale).
    searched_before_restart: BTreeSet<Cell>,
    flight_time_before_s: f64,
    /// The host's wall clock less the mission clock: records are stamped with the wall time
    /// they were written at, and a restart counts the time since. `None`: no wall clock.
    wall_clock_offset_s: Option<f64>,
    airborne_since: Option<f64>,
    battery_at_takeoff: Option<(f64, f64)>,
    last_ground_heard: f64,
    /// The deadline of the phase flown, if it has one; a phase change drops it.
    phase_timer: Option<PhaseTimer>,
    /// The time of the last `handle_timeout`: deadlines up to it have been looked at.
    timeouts_handled_at: f64,
    /// The phase to go back to when the operator resumes after a link loss.
    resume_phase: Option<Phase>,
    /// A restored in-flight record waiting for the first vehicle view.
    restored: Option<(MissionRecord, ResumePolicy)>,
    return_reason: Option<String>,
    /// A return asked for while climbing in a fleet of layers: flown once at the layer, so
    /// that the landing at the shared launch point waits its turn (the autopilot's return
    /// from the climb would come down at once, onto a drone climbing below).
    return_after_climb: Option<String>,
    /// The altitude flown: the search altitude, or lower after a stalled climb.
    flight_altitude_m: f64,
    /// How the autopilot flies home: the battery failsafe's time home.
    return_profile: ReturnProfile,
    /// Our mode seen since we last asked for control: leaving it now is a takeover.
    control_seen: bool,
    /// When the autopilot acknowledged our mode (take-off done, control taken). A heartbeat
    /// still showing the old mode is no takeover just after; `CONTROL_CONFIRM_S` later, any
    /// other mode is, even if the switch came before a heartbeat showed our mode.
    control_since: Option<f64>,
    /// Armed seen in this flight.
    armed_seen: bool,
    reboots_seen: Option<u32>,
    /// Why the vehicle was taken over, and the phase to go back to.
    takeover: Option<(TakeoverCause, Phase)>,
    /// The last position streamed while taken over (so a switch back holds there).
    shadowed: Option<Vec2>,
    /// What a daemon that finds the vehicle flying does.
    resume_policy: ResumePolicy,
    /// The flight ended with the vehicle taken over: the record stays for the operator.
    keep_record: bool,
    /// When the record was last written.
    persisted_at: f64,
    /// Preflight has said it will not take off outside the geofence.
    fence_refusal_logged: bool,
    /// The autopilot's pre-arm checks and the companion-loss setting, before a take-off.
    start_gate: start_gate::StartGate,
    /// The fleet this drone searches with, if any.
    fleet: Option<FleetState>,
    /// When the preflight checks first passed, for a fleet's take-off slot.
    checks_passed_at: Option<f64>,
    /// Cells the camera was flown to in this life, patrol included.
    cells_looked: u64,
    /// The distinct cells looked at in the patrol in this life (SAR_CELLS before a report).
    patrolled: BTreeSet<Cell>,
    /// The area flown and its paths around the no-fly zones.
    flown: area::FlownArea,
    /// The area is known: a rectangle from the start, a fence or a file once the host read it.
    area_ready: bool,
    /// Preflight has said it waits for the area.
    area_wait_logged: bool,
    /// What this drone does to keep apart from the fleet's others (`separation`).
    keep_apart: separation::KeepApart,
    /// Where this drone lands when not at home: beside a member hovering over it.
    landing_spot: Option<Vec2>,
    /// The leg flown: corners around the no-fly zones, then its end.
    leg: area::Leg,
    /// A restored record's area fingerprint, until the area is known to compare it with.
    record_area: Option<Option<u64>>,
    /// Detections, their questions, false alarms and survivors.
    book: detection::Book,
    /// Who sent the request being handled.
    requester: Option<String>,
    /// Answers to requests, for the host to send.
    answers: Vec<(u64, Answer)>,
}

/// A deadline that belongs to one phase.
#[derive(Debug, Clone, Copy, PartialEq)]
enum PhaseTimer {
    /// Preflight after a failed take-off: the checks run again from then.
    RetryTakeOff { at: f64 },
    /// Found: hover over the survivor until then, then go home.
    HoverUntil { at: f64 },
    /// Link lost, then back: go home then unless the operator resumes.
    ReturnUnlessResumed { at: f64 },
}

impl PhaseTimer {
    fn at(self) -> f64 {
        match self {
            PhaseTimer::RetryTakeOff { at }
            | PhaseTimer::HoverUntil { at }
            | PhaseTimer::ReturnUnlessResumed { at } => at,
        }
    }
}

/// Two heartbeats (1 Hz on both autopilots): after the autopilot acknowledged our mode, a
/// heartbeat must have shown it by then.
const CONTROL_CONFIRM_S: f64 = 2.0;
/// A failed take-off is tried again from preflight after this long.
const RETRY_TAKE_OFF_AFTER_S: f64 = 5.0;
/// The record is written at least this often in flight, for its flight time.
const PERSIST_EVERY_S: f64 = 5.0;
/// A fleet member repeats its latest report to the others for this long after the sighting
/// (well inside the input gate's default report age limit of 600 s).
const REANNOUNCE_REPORT_FOR_S: f64 = 300.0;
/// Sightings kept (and written) at most.
pub const MAX_SIGHTINGS: usize = 32;
/// The same place and heading: a repeat of one report, not news.
fn same_sighting(a: &Sighting, b: &Sighting) -> bool {
    a.position.distance(b.position) < 1.0
        && crate::geo::bearing_difference_deg(a.heading_deg, b.heading_deg).abs() < 1.0
}

/// Reports kept while not searching, at most: the newest say the most about where the
/// survivor is, and a flood must not grow them.
pub const MAX_KEPT_REPORTS: usize = 4;

impl Mission {
    pub fn new(config: MissionConfig, auto_start: bool) -> Result<Self, PlanError> {
        let grid = config.search.grid()?;
        // Until the host has read a fence or a file, the rectangle stands in, never flown.
        let rectangle = config.search.rectangle().map_err(area::area_error)?;
        let area_ready = config.search.area == AreaSource::Rectangle;
        let fingerprint = rectangle.fingerprint();
        let flown =
            area::FlownArea::new(rectangle, &grid, config.search.no_fly_margin_m, fingerprint);
        let strategy = config.search.strategy.build_with(
            grid.clone(),
            &config.search.observer_posts(),
            config.search.belief.params(),
        );
        let flight_altitude_m = config.search.altitude_m;
        Ok(Self {
            config,
            grid,
            strategy,
            phase: Phase::WaitingForVehicle,
            auto_start,
            start_requested: false,
            vehicle: None,
            position_at: f64::NEG_INFINITY,
            vehicle_heard_at: f64::NEG_INFINITY,
            last_look_at: f64::NEG_INFINITY,
            link_up: false,
            target: None,
            passing: None,
            sightings: Vec::new(),
            kept_reports: Vec::new(),
            searched: BTreeSet::new(),
            searched_before_restart: BTreeSet::new(),
            flight_time_before_s: 0.0,
            wall_clock_offset_s: None,
            airborne_since: None,
            battery_at_takeoff: None,
            last_ground_heard: 0.0,
            phase_timer: None,
            timeouts_handled_at: f64::NEG_INFINITY,
            resume_phase: None,
            restored: None,
            return_reason: None,
            flight_altitude_m,
            return_profile: ReturnProfile::UNKNOWN_AUTOPILOT,
            control_seen: false,
            control_since: None,
            armed_seen: false,
            reboots_seen: None,
            takeover: None,
            shadowed: None,
            resume_policy: ResumePolicy::Return,
            keep_record: false,
            fence_refusal_logged: false,
            start_gate: start_gate::StartGate::default(),
            persisted_at: f64::NEG_INFINITY,
            fleet: None,
            checks_passed_at: None,
            return_after_climb: None,
            cells_looked: 0,
            patrolled: BTreeSet::new(),
            flown,
            area_ready,
            area_wait_logged: false,
            keep_apart: separation::KeepApart::default(),
            landing_spot: None,
            leg: area::Leg::default(),
            record_area: None,
            book: detection::Book::default(),
            requester: None,
            answers: Vec::new(),
        })
    }

    /// Searches as one drone of a fleet: the mission tells the others what it does
    /// (`Action::Fleet`), hears what they do (`Event::Fleet`) and flies its share.
    pub fn join_fleet(&mut self, settings: FleetSettings) {
        let mut fleet = FleetState::new(settings);
        fleet.set_return_profile(self.return_profile);
        self.fleet = Some(fleet);
        self.flight_altitude_m = self.search_altitude();
    }

    /// The return altitude the host sets on the autopilot at every link-up, in a fleet of
    /// several layers: this drone's own layer. The autopilot's return (RTL: a failsafe, or
    /// the daemon dead) climbs to its one return altitude unless higher already, so one
    /// value for all would bring the lower drones up into the layers above; at its own
    /// layer each flies home a layer apart from the others, as it searched.
    pub fn return_altitude_wanted(&self) -> Option<f64> {
        self.fleet
            .as_ref()
            .is_some_and(|f| f.settings().layers > 1)
            .then(|| self.search_altitude())
    }

    /// The altitude this drone searches at: the configured one, plus its fleet layer's
    /// offset, so the drones of a fleet are apart vertically wherever they fly.
    pub fn search_altitude(&self) -> f64 {
        self.config.search.altitude_m
            + self
                .fleet
                .as_ref()
                .map_or(0.0, |f| f.settings().layer_offset_m())
    }

    /// Cells the camera was flown to since the daemon started, patrol and search.
    pub fn cells_looked(&self) -> u64 {
        self.cells_looked
    }

    pub fn fleet(&self) -> Option<&FleetState> {
        self.fleet.as_ref()
    }

    /// What this drone tells the fleet of itself.
    pub fn member_status(&self) -> MemberStatus {
        MemberStatus {
            phase: self.phase,
            position: self.position(),
            battery_percent: self.vehicle.and_then(|v| v.battery_percent),
            altitude_m: self.vehicle.map(|v| v.altitude_m),
            target: self.target,
            cells_searched: u32::try_from(self.searched.len()).unwrap_or(u32::MAX),
            area: self.area_ready.then_some(self.flown.fingerprint),
        }
    }

    /// What to do with a vehicle found flying at start without a usable record: `Return`
    /// (the default) or `Search` from where it is.
    pub fn set_resume_policy(&mut self, policy: ResumePolicy) {
        self.resume_policy = policy;
    }

    /// The host reads the autopilot's companion-loss parameters and sends
    /// [`Event::CompanionLoss`]: an automatic start waits for it, and refuses a setting that
    /// would not bring the drone home unless `accept_unsafe`.
    pub fn check_companion_loss(&mut self, accept_unsafe: bool) {
        self.start_gate.check_companion_loss = true;
        self.start_gate.accept_unsafe = accept_unsafe;
    }

    fn on_companion_loss(&mut self, verdict: CompanionLoss, now: f64, out: &mut Vec<Action>) {
        if verdict.comes_home {
            self.log(out, Level::Info, verdict.summary.clone(), vec![]);
        } else {
            self.log(
                out,
                Level::Warn,
                verdict.summary.clone(),
                vec![("COMPANION_LOSS", "no-return".into())],
            );
            out.push(Action::Status(format!(
                "no RTL if sarpilot dies: {}",
                verdict.fix
            )));
        }
        self.start_gate.set_companion_loss(verdict);
        if self.phase == Phase::Preflight {
            self.preflight(now, out);
        }
    }

    /// Whether the record should outlive a landing (the flight ended under a takeover).
    pub fn keep_record(&self) -> bool {
        self.keep_record
    }

    pub fn takeover(&self) -> Option<TakeoverCause> {
        self.takeover.map(|(cause, _)| cause)
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    pub fn target(&self) -> Option<Vec2> {
        self.target
    }

    /// Where the latest accepted report put the survivor.
    pub fn latest_report(&self) -> Option<Vec2> {
        self.sightings.last().map(|s| s.sighting.position)
    }

    pub fn searched_cells(&self) -> &BTreeSet<Cell> {
        &self.searched
    }

    /// The distinct cells the camera has looked at in the current sweep, as SAR_CELLS and
    /// SEARCH_STATUS `cells_searched` tell it: before a report the search acts on, the
    /// patrol's in this life of the daemon; from such a report on, those searched since the
    /// latest one (0 again at each new report).
    pub fn cells_in_sweep(&self) -> usize {
        if self.has_search() {
            self.searched.len()
        } else {
            self.patrolled.len()
        }
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    pub fn config(&self) -> &MissionConfig {
        &self.config
    }

    pub fn flight_time_s(&self, now: f64) -> f64 {
        self.flight_time_before_s + self.airborne_since.map_or(0.0, |t| now - t)
    }

    pub fn return_reason(&self) -> Option<&str> {
        self.return_reason.as_deref()
    }

    pub fn record(&self, now: f64) -> MissionRecord {
        MissionRecord {
            version: RECORD_VERSION,
            phase: self.phase,
            strategy: self.config.search.strategy,
            sightings: self.sightings.clone(),
            searched: self.searched.iter().copied().collect(),
            target: self.target,
            flight_time_s: self.flight_time_s(now),
            return_reason: self.return_reason.clone(),
            area_fingerprint: self.area_ready.then_some(self.flown.fingerprint),
            next_detection_id: self.book.next_id,
            detections: self.book.detections.clone(),
            survivors: self.book.survivors.clone(),
            false_alarms: self.false_alarms(now),
            written_at_s: self.wall_clock_s(now),
            mission_time_s: now.is_finite().then_some(now),
            kept_reports: self.kept_reports.clone(),
        }
    }

    /// The host's wall clock is the mission clock plus `offset_s` (the daemon: UTC seconds
    /// since 1970 less its monotonic mission seconds, read at each event; the simulator: 0,
    /// its world's time). Records are stamped with it, and a record restored in the air adds
    /// the time since it was written to the flight time. The mission reads no clock itself.
    pub fn set_wall_clock(&mut self, offset_s: f64) {
        self.wall_clock_offset_s = offset_s.is_finite().then_some(offset_s);
    }

    /// `now` on the host's wall clock, if it has one.
    fn wall_clock_s(&self, now: f64) -> Option<f64> {
        self.wall_clock_offset_s
            .map(|offset| now + offset)
            .filter(|t| t.is_finite())
    }

    /// Feeds one event; returns what the host must do, in order.
    pub fn handle(&mut self, event: Event, now: f64) -> Vec<Action> {
        let mut out = Vec::new();
        // The fleet's first status is due with the first event: due from the beginning of
        // time, it was a deadline already looked at, never offered, and a drone on the
        // ground (no other deadline) said nothing of itself until it was in the air.
        if let Some(fleet) = &mut self.fleet {
            fleet.statuses_from(now);
        }
        match event {
            Event::Vehicle(view) => self.on_vehicle(view, now, &mut out),
            Event::LinkUp => self.on_link_up(now, &mut out),
            Event::LinkLost => self.on_link_lost(now, &mut out),
            Event::Sighting(sighting) => {
                let _ = self.on_sighting(sighting, now, &mut out);
            }
            Event::Detection(at) => self.on_certain_detection(at, now, &mut out),
            Event::Candidate(candidate) => self.on_candidate(candidate, now, &mut out),
            Event::Operator(command) => {
                self.on_operator(command, now, &mut out);
            }
            Event::Request { id, from, request } => {
                self.requester = Some(from);
                let verdict = match request {
                    Request::Operator(command) => self.on_operator(command, now, &mut out),
                    Request::Sighting(sighting) => {
                        match self.on_sighting(sighting, now, &mut out) {
                            Ok(()) => Answer::Accepted,
                            Err(reason) => Answer::Denied(reason),
                        }
                    }
                };
                self.requester = None;
                self.answers.push((id, verdict));
            }
            Event::GroundHeard => self.last_ground_heard = now,
            Event::TookOff { altitude_m } => self.on_took_off(altitude_m, now, &mut out),
            Event::ControlTaken => self.control_since = Some(now),
            Event::CommandFailed(operation, reason) => {
                self.on_command_failed(operation, &reason, now, &mut out)
            }
            Event::Fault(reason) => {
                self.return_home(&format!("internal fault: {reason}"), now, &mut out)
            }
            Event::Shutdown { hold } => self.on_shutdown(hold, now, &mut out),
            Event::Fleet(message) => self.on_fleet(message, now, &mut out),
            Event::Area(update) => self.on_area(update, now, &mut out),
            Event::AreaRefused { source, reason } => self.on_area_refused(source, reason, &mut out),
            Event::ReturnProfile(profile) => self.on_return_profile(profile, &mut out),
            Event::CompanionLoss(verdict) => self.on_companion_loss(verdict, now, &mut out),
            Event::FailsafeLimits(limits) => {
                self.config.failsafe = limits;
                self.log(
                    &mut out,
                    Level::Info,
                    "failsafe limits reloaded".into(),
                    vec![],
                );
            }
        }
        out
    }

    /// The answers to the requests handled since the last call, in order.
    pub fn take_answers(&mut self) -> Vec<(u64, Answer)> {
        std::mem::take(&mut self.answers)
    }

    /// The latest time the host must call [`Mission::handle_timeout`] if no event comes
    /// first; `None` if nothing is due without an event. Deadlines already looked at are
    /// not offered again.
    pub fn poll_timeout(&self) -> Option<f64> {
        let f = &self.config.failsafe;
        let flying = matches!(
            self.phase,
            Phase::TakingOff
                | Phase::Patrol
                | Phase::Dash
                | Phase::Search
                | Phase::Found
                | Phase::Confirming
        );
        let airborne = self.airborne_since;
        let candidates = [
            self.phase_timer.map(PhaseTimer::at),
            self.confirm_deadline(),
            airborne.map(|_| self.persisted_at + PERSIST_EVERY_S),
            airborne
                .filter(|_| flying)
                .map(|t| t + f.flight_time_limit_s - self.flight_time_before_s),
            // A stale position counts only while the autopilot talks.
            (flying && self.vehicle_heard_at > self.position_at)
                .then_some(self.position_at + f.position_timeout_s),
            (flying && f.ground_link_timeout_s > 0.0)
                .then_some(self.last_ground_heard + f.ground_link_timeout_s),
        ];
        // The fleet's status moves its own deadline on when it goes out: offered even when
        // looked at already (due at the very time of a timeout handled, it would be left
        // for the next deadline, and on the ground there may be none).
        let status = self
            .fleet
            .as_ref()
            .map(FleetState::status_due_at)
            .filter(|t| t.is_finite())
            .map(|t| t.max(self.timeouts_handled_at));
        candidates
            .into_iter()
            .flatten()
            .filter(|&t| t > self.timeouts_handled_at)
            .chain(status)
            .reduce(f64::min)
    }

    /// Time has come to `now` with no event: fires what is due. Harmless when nothing is.
    pub fn handle_timeout(&mut self, now: f64) -> Vec<Action> {
        let mut out = Vec::new();
        self.timeouts_handled_at = self.timeouts_handled_at.max(now);
        self.on_timeout(now, &mut out);
        if self
            .fleet
            .as_ref()
            .is_some_and(|f| f.status_due_at() <= now)
        {
            let status = self.member_status();
            let mut announce = false;
            if let Some(fleet) = &mut self.fleet {
                fleet.set_own_area(status.area);
                announce = fleet.status_sent(now);
            }
            out.push(Action::Fleet(FleetNews::Status(status)));
            // The latest report again now and then, while it is fresh: a drone that was cut
            // off when it came (a partition, a lost message) learns it when the link heals.
            if let Some(latest) = self.sightings.last().map(|s| s.sighting)
                && announce
                && self.phase.is_searching()
                && now - latest.time_s <= REANNOUNCE_REPORT_FOR_S
            {
                out.push(Action::Fleet(FleetNews::Report(latest)));
            }
            if announce {
                self.reannounce_detections(now, &mut out);
            }
        }
        out
    }

    fn log(
        &self,
        out: &mut Vec<Action>,
        level: Level,
        message: String,
        fields: Vec<(&'static str, String)>,
    ) {
        let mut fields = fields;
        fields.push(("SARPILOT_PHASE", self.phase.name().to_string()));
        out.push(Action::Log(LogRecord {
            level,
            message,
            fields,
        }));
    }

    /// Every record written goes through here, so `persisted_at` knows the last one.
    fn persist(&mut self, now: f64, out: &mut Vec<Action>) {
        self.persisted_at = now;
        out.push(Action::Persist(self.record(now)));
    }

    fn set_phase(&mut self, phase: Phase, reason: &str, now: f64, out: &mut Vec<Action>) {
        if self.phase == phase {
            return;
        }
        let from = self.phase;
        self.enter(phase);
        self.log(
            out,
            Level::Info,
            format!("phase {from} -> {phase}: {reason}"),
            vec![
                ("SARPILOT_PHASE_FROM", from.name().to_string()),
                ("REASON", reason.to_string()),
            ],
        );
        out.push(Action::Status(format!("sarpilot: {phase} ({reason})")));
        self.persist(now, out);
        // The fleet hears of a new phase at once, not up to a status period later: a
        // take-off or a landing at a shared launch point is waited for by the others from
        // the moment it begins.
        if self.fleet.is_some() {
            out.push(Action::Fleet(FleetNews::Status(self.member_status())));
        }
    }

    /// Every phase change goes through here: the old phase's deadline goes with it.
    fn enter(&mut self, phase: Phase) {
        self.phase = phase;
        self.phase_timer = None;
        self.end_hold();
    }

    fn altitude(&self) -> f64 {
        self.flight_altitude_m
    }

    /// We have not got control (or have just given it up): our mode must be seen, or be
    /// acknowledged for a while, before leaving it counts as a takeover.
    fn lose_control(&mut self) {
        self.control_seen = false;
        self.control_since = None;
    }

    /// Take control in flight, holding `at`; our mode must be seen again before leaving it
    /// counts as a takeover.
    fn take_control(&mut self, at: Vec2, out: &mut Vec<Action>) {
        self.lose_control();
        out.push(Action::TakeControl {
            at,
            altitude_m: self.altitude(),
        });
    }

    fn position(&self) -> Option<Vec2> {
        self.vehicle.and_then(|v| v.position)
    }

    fn context(&self, now: f64) -> Context {
        Context {
            now_s: now,
            uav: self.position().unwrap_or(Vec2::ZERO),
            cruise_speed_mps: self.config.search.cruise_speed_mps,
        }
    }

    /// Fly to `position` and stop there.
    fn goto(&mut self, position: Vec2, out: &mut Vec<Action>) {
        self.fly_to(position, Vec2::ZERO, out);
    }

    /// Fly to `position` at `altitude_m` and stop there (a closer look at a detection).
    fn fly_to_at(&mut self, position: Vec2, altitude_m: f64, out: &mut Vec<Action>) {
        self.target = Some(position);
        self.passing = None;
        self.end_hold();
        out.push(Action::Goto {
            position,
            altitude_m,
            velocity: Vec2::ZERO,
        });
    }

    fn fly_to(&mut self, position: Vec2, velocity: Vec2, out: &mut Vec<Action>) {
        self.target = Some(position);
        self.end_hold();
        let speed = velocity.length();
        self.passing = (speed > 1e-6).then(|| velocity * (1.0 / speed));
        out.push(Action::Goto {
            position,
            altitude_m: self.altitude(),
            velocity,
        });
    }

    /// The velocity to pass `target` at: along the leg from here, at the speed the turn after
    /// it allows, when the strategy already knows the point after it; zero (stop on it)
    /// otherwise, or with the feed-forward off.
    /// The velocity to pass `target` at, flying there from `from` (the leg's last straight
    /// piece): none where the next leg has to bend around a no-fly zone, so that the turn's
    /// overshoot cannot carry the drone into it.
    fn pass_velocity(&self, from: Vec2, target: Vec2) -> Vec2 {
        let s = &self.config.search;
        let (true, Some(after)) = (s.feed_forward, self.strategy.peek_target()) else {
            return Vec2::ZERO;
        };
        let leg = target - from;
        let length = leg.length();
        if !(length > 1e-6 && after.is_finite() && self.straight_clear(target, after)) {
            return Vec2::ZERO;
        }
        let pass_speed = corner_speed(
            turn_angle(from, target, after),
            s.cruise_speed_mps,
            s.turn_accel_mps2,
            s.acceptance_radius_m,
        );
        // Where the mission moves on (the acceptance radius out), the autopilot's position
        // loop still asks for about sqrt(2 a r) toward the target; the feed-forward adds
        // what is left to the pass speed, so a sharp turn is flown as a stop, as before.
        let loop_speed = (2.0 * s.turn_accel_mps2 * s.acceptance_radius_m).sqrt();
        let speed = (pass_speed - loop_speed).max(0.0);
        leg * (speed / length)
    }

    /// The strategy's next target, skipping once each cell a previous life searched, and in
    /// a fleet the cells that are another drone's to fly; a cell of a drone gone silent that
    /// was skipped comes first.
    fn advance(&mut self, now: f64, out: &mut Vec<Action>) {
        if !self.area_ready {
            self.target = None;
            return;
        }
        self.leg = area::Leg::default();
        let ctx = self.context(now);
        let searching = matches!(self.phase, Phase::Dash | Phase::Search);
        if searching && let Some(cell) = self.fleet.as_mut().and_then(|f| f.take_over(now)) {
            let centre = self.grid.center(cell);
            self.fly_to_look(centre, out);
            return;
        }
        // The patrol is the lawn-mower's but for a planner that patrols by its own lights.
        let kind = self.config.search.strategy;
        let split = if searching {
            kind.follows_route()
        } else {
            !matches!(
                kind,
                crate::planner::StrategyKind::MovingTargetPatrol
                    | crate::planner::StrategyKind::MovingTargetCoverage
            )
        };
        // Bounded: a route is consumed by skips, a greedy strategy hears of each skipped cell
        // as looked at; a fleet that owns nothing of the patrol still flies the last offer.
        let mut offers = self.grid.cell_count() + self.searched_before_restart.len() + 1;
        let mut last = None;
        while offers > 0 {
            offers -= 1;
            let Some(next) = self.strategy.next_target(&ctx) else {
                break;
            };
            let cell = self.grid.nearest_cell(next);
            if searching && self.searched_before_restart.remove(&cell) {
                // Looked at in the daemon's last life: a greedy strategy that has not heard
                // of it would offer it again, and it would be flown.
                if !split {
                    self.strategy.on_looked(next, &ctx);
                }
                continue;
            }
            // A rejected detection's zone was looked at, and was empty.
            if self.in_false_alarm(self.grid.center(cell), now) {
                if !split {
                    self.strategy.on_looked(next, &ctx);
                }
                continue;
            }
            last = Some(next);
            let verdict = match &mut self.fleet {
                Some(fleet) => fleet.verdict(&self.grid, cell, searching, split, now),
                None => Verdict::Fly,
            };
            if verdict == Verdict::Fly {
                self.fly_to_look(next, out);
                return;
            }
            if !split {
                self.strategy.on_looked(next, &ctx);
            }
        }
        match last.filter(|_| offers == 0) {
            Some(next) => self.fly_to_look(next, out),
            None => self.target = None,
        }
    }

    /// Fly to look at the cell centred on `centre`; a fleet hears this drone claim it.
    fn fly_to_look(&mut self, centre: Vec2, out: &mut Vec<Action>) {
        let look_from = self.look_point(centre);
        self.fly_leg(
            look_from,
            |mission, from| mission.pass_velocity(from, look_from),
            out,
        );
        if self.fleet.is_some() {
            out.push(Action::Fleet(FleetNews::Claim { centre }));
        }
    }

    /// Where to fly to look at the cell centred on `target`. A cell on the area's edge is
    /// looked at from the acceptance radius beyond its centre, outward: wherever the vehicle
    /// is when the mission counts it as arrived, the footprint (one cell) then reaches the
    /// area's edge, where survivors who walk until they stop at the boundary end up.
    fn look_point(&self, target: Vec2) -> Vec2 {
        // A polygon's grid gives each cell its look point, inside the area.
        if self.grid.is_masked() {
            return target;
        }
        let (origin, cell) = (self.grid.origin(), self.grid.cell_m());
        let shift = self
            .config
            .search
            .acceptance_radius_m
            .clamp(0.0, cell / 2.0);
        // Toward the low edge, toward the high edge, or both in an area one cell across.
        let outward = |v: f64, low: f64, size: f64| {
            let toward_low = if v - low < cell { shift } else { 0.0 };
            let toward_high = if low + size - v < cell { shift } else { 0.0 };
            v - toward_low + toward_high
        };
        Vec2::new(
            outward(target.x, origin.x, self.grid.width_m()),
            outward(target.y, origin.y, self.grid.height_m()),
        )
    }

    fn on_vehicle(&mut self, view: VehicleView, now: f64, out: &mut Vec<Action>) {
        self.vehicle_heard_at = now;
        if view.position.is_some() {
            self.position_at = now - view.position_age_s.max(0.0);
        }
        self.vehicle = Some(view);
        if self.restored.is_some() {
            // Whether the vehicle is flying decides what a restored record means: wait until
            // the autopilot has said (EXTENDED_SYS_STATE), and, in the air, until there is a
            // position to go on from; do nothing else meanwhile.
            if !(view.in_air || view.on_ground) || (view.in_air && view.position.is_none()) {
                return;
            }
            if let Some((record, policy)) = self.restored.take() {
                self.apply_restored(record, policy, view, now, out);
            }
        }
        if self.taken_over(view, now, out) {
            return;
        }
        match self.phase {
            Phase::WaitingForVehicle => self.first_view(view, now, out),
            Phase::Preflight => self.preflight(now, out),
            Phase::TakingOff => {
                self.failsafes(now, out);
            }
            Phase::TakenOver => self.while_taken_over(view, now, out),
            Phase::LinkLost => {
                if view.on_ground && !view.armed {
                    self.landed(now, out);
                }
            }
            Phase::Patrol | Phase::Dash | Phase::Search => {
                if self.failsafes(now, out) || self.keep_apart(now, out) {
                    return;
                }
                self.progress(now, out);
            }
            Phase::Found | Phase::Confirming => {
                self.failsafes(now, out);
            }
            Phase::ReturningBySetpoints => {
                if self.keep_apart(now, out) {
                    return;
                }
                if let (Some(p), Some(target)) = (view.position, self.target)
                    && self.reached(p, target)
                    && self.corner_reached(out)
                {
                    return;
                }
                if let Some(p) = view.position
                    && p.distance(self.landing_point()) <= self.config.search.acceptance_radius_m
                    && self.landing_turn(p, now, out)
                {
                    out.push(Action::Land);
                    let reason = match self.landing_spot {
                        Some(_) => "landing spot reached by setpoints",
                        None => "home reached by setpoints",
                    };
                    self.set_phase(Phase::Landing, reason, now, out);
                }
            }
            Phase::Returning | Phase::Landing => {
                if view.on_ground && !view.armed {
                    self.landed(now, out);
                }
            }
            Phase::Landed => {}
        }
    }

    fn landed(&mut self, now: f64, out: &mut Vec<Action>) {
        if let Some(since) = self.airborne_since.take() {
            self.flight_time_before_s += now - since;
        }
        self.target = None;
        out.push(Action::StopSetpoints);
        self.set_phase(Phase::Landed, "on the ground and disarmed", now, out);
    }

    fn preflight(&mut self, now: f64, out: &mut Vec<Action>) {
        let Some(v) = self.vehicle else { return };
        if !(self.auto_start || self.start_requested) {
            return;
        }
        if !self.area_preflight(out) {
            return;
        }
        if self
            .phase_timer
            .is_some_and(|t| matches!(t, PhaseTimer::RetryTakeOff { .. }) && now < t.at())
        {
            return;
        }
        let battery_ok = v
            .battery_percent
            .is_some_and(|b| b > self.config.failsafe.battery_reserve_percent + 10.0);
        // Arm and take off only from the ground.
        if v.in_air {
            return;
        }
        // Taking off outside the fence would only turn the failsafe round at once.
        if let Some(position) = v.position
            && !self.inside_fence(position)
        {
            if !self.fence_refusal_logged {
                self.fence_refusal_logged = true;
                let text = format!(
                    "not taking off: the vehicle at ({:.0}, {:.0}) is outside the search area plus {:.0} m",
                    position.x, position.y, self.config.failsafe.geofence_margin_m
                );
                self.log(out, Level::Error, text.clone(), vec![]);
                out.push(Action::Status(text));
            }
            return;
        }
        if v.gps_ok && v.home_set && battery_ok && v.position.is_some() && self.link_up {
            let automatic = !self.start_requested;
            match self.start_gate.check(automatic, v.prearm_ok, now) {
                start_gate::Gate::Open => {}
                start_gate::Gate::OpenAccepted(text) => {
                    if let Some(text) = text {
                        self.log(out, Level::Warn, text, vec![]);
                    }
                }
                start_gate::Gate::Wait(text) => {
                    if let Some(text) = text {
                        self.log(out, Level::Info, text, vec![]);
                    }
                    return;
                }
                start_gate::Gate::Refuse(text) => {
                    if let Some(text) = text {
                        self.log(
                            out,
                            Level::Warn,
                            text,
                            vec![("COMPANION_LOSS", "no-return".into())],
                        );
                        out.push(Action::Status(
                            "sarpilot: auto start refused, no RTL if it dies".into(),
                        ));
                    }
                    return;
                }
            }
            // A fleet's drones take off one after another from the top layer down, by
            // each one's own clock: the network holds nothing.
            let passed_at = *self.checks_passed_at.get_or_insert(now);
            let delay = self
                .fleet
                .as_ref()
                .map_or(0.0, |f| f.settings().take_off_delay_s());
            if now < passed_at + delay {
                if passed_at == now {
                    self.log(
                        out,
                        Level::Info,
                        format!("take-off in {delay:.0} s, after the drones of the layers above"),
                        vec![],
                    );
                }
                return;
            }
            // A shared launch point takes one drone at a time: one landing or about to
            // land there goes first.
            if let Some(at) = v.position
                && !self.take_off_turn(at, now, out)
            {
                return;
            }
            self.checks_passed_at = None;
            self.flight_altitude_m = self.search_altitude();
            self.lose_control();
            self.armed_seen = false;
            // Airborne, for the failsafes and the flight time, from arming.
            self.airborne_since = Some(now);
            self.last_ground_heard = now;
            out.push(Action::TakeOff {
                altitude_m: self.altitude(),
            });
            self.set_phase(Phase::TakingOff, "preflight checks passed", now, out);
        }
    }

    fn on_took_off(&mut self, altitude_m: f64, now: f64, out: &mut Vec<Action>) {
        if self.phase != Phase::TakingOff {
            return;
        }
        self.control_since = Some(now);
        if altitude_m < 0.9 * self.search_altitude() {
            // A vertical geofence or a capped climb: search from the height reached.
            self.flight_altitude_m = altitude_m;
            self.log(
                out,
                Level::Warn,
                format!(
                    "climb stopped at {altitude_m:.1} m, below the search altitude {:.1} m: searching at {altitude_m:.1} m",
                    self.search_altitude()
                ),
                vec![("CLIMB_STALLED_M", format!("{altitude_m:.1}"))],
            );
        }
        self.battery_at_takeoff = self
            .vehicle
            .and_then(|v| v.battery_percent)
            .map(|b| (now, b));
        if let Some(reason) = self.return_after_climb.take() {
            self.set_phase(
                Phase::ReturningBySetpoints,
                &format!("{reason}; at this drone's layer, home to land in turn"),
                now,
                out,
            );
            self.fly_home(now, out);
            return;
        }
        if !self.has_search() {
            self.set_phase(Phase::Patrol, "at search altitude, patrolling", now, out);
        } else {
            self.set_phase(
                Phase::Dash,
                "at search altitude, to the reported position",
                now,
                out,
            );
        }
        self.advance(now, out);
    }

    fn progress(&mut self, now: f64, out: &mut Vec<Action>) {
        // The camera looks all the time; the strategy hears of empty looks once a second.
        if let Some(position) = self.position()
            && now - self.last_look_at >= 1.0
        {
            self.last_look_at = now;
            let ctx = self.context(now);
            self.strategy.on_looked(position, &ctx);
        }
        let (Some(target), Some(position)) = (self.target, self.position()) else {
            if self.target.is_none() && self.phase.is_searching() {
                self.advance(now, out);
            }
            return;
        };
        if !self.reached(position, target) {
            return;
        }
        // A corner on the way around a no-fly zone is no look.
        if self.corner_reached(out) {
            return;
        }
        let ctx = self.context(now);
        self.strategy.on_looked(target, &ctx);
        self.cells_looked += 1;
        if matches!(self.phase, Phase::Dash | Phase::Search) {
            self.searched.insert(self.grid.nearest_cell(target));
        } else if self.phase == Phase::Patrol {
            self.patrolled.insert(self.grid.nearest_cell(target));
        }
        if self.fleet.is_some() {
            let centre = self.grid.center(self.grid.nearest_cell(target));
            out.push(Action::Fleet(FleetNews::Looked { centre }));
        }
        if self.phase == Phase::Dash {
            self.set_phase(Phase::Search, "at the reported position", now, out);
        }
        self.advance(now, out);
        if matches!(self.phase, Phase::Search) {
            self.persist(now, out);
        }
    }

    /// Within the acceptance radius; or, for a target passed at speed, across the line
    /// through it (square to the leg) within half a cell of it, so the camera saw its cell. A
    /// position controller with a feed-forward overshoots a target it is not moved on from:
    /// without this, a pass that misses the radius would leave the vehicle there for good.
    fn reached(&self, position: Vec2, target: Vec2) -> bool {
        let offset = position - target;
        if offset.length() <= self.config.search.acceptance_radius_m {
            return true;
        }
        let Some(leg) = self.passing else {
            return false;
        };
        let along = offset.x * leg.x + offset.y * leg.y;
        let across = (offset.x * leg.y - offset.y * leg.x).abs();
        along >= 0.0 && across <= self.grid.cell_m() / 2.0
    }

    /// A report from the ground or a local process: the fleet hears of it once accepted.
    /// Ok when the mission acted on it; else why not.
    fn on_sighting(
        &mut self,
        sighting: Sighting,
        now: f64,
        out: &mut Vec<Action>,
    ) -> Result<(), String> {
        self.accept_sighting(sighting, now, out)?;
        if self.fleet.is_some() {
            out.push(Action::Fleet(FleetNews::Report(sighting)));
        }
        Ok(())
    }

    /// A sighting to search from: one is known and the strategy acts on reports.
    pub fn has_search(&self) -> bool {
        !self.sightings.is_empty() && self.strategy.acts_on_reports()
    }

    /// A sighting already planned from (the same place and heading).
    fn knows(&self, sighting: &Sighting) -> bool {
        self.sightings
            .iter()
            .any(|known| same_sighting(&known.sighting, sighting))
    }

    /// Plans from a sighting; true if it was accepted.
    fn accept_sighting(
        &mut self,
        sighting: Sighting,
        now: f64,
        out: &mut Vec<Action>,
    ) -> Result<(), String> {
        let ctx = self.context(now);
        let fields = vec![
            ("REPORT_X", format!("{:.1}", sighting.position.x)),
            ("REPORT_Y", format!("{:.1}", sighting.position.y)),
            ("REPORT_HEADING", format!("{:.0}", sighting.heading_deg)),
        ];
        // Over a detection or a survivor, a report is planned from, and flown once that is
        // over.
        let interrupted = matches!(self.phase, Phase::Confirming | Phase::Found);
        if !interrupted
            && !matches!(
                self.phase,
                Phase::Patrol
                    | Phase::Dash
                    | Phase::Search
                    | Phase::TakingOff
                    | Phase::Preflight
                    | Phase::WaitingForVehicle
            )
        {
            return self.keep_report(sighting, fields, now, out);
        }
        if self.knows(&sighting) {
            self.log(
                out,
                Level::Info,
                "report repeats a known sighting; plan kept".into(),
                fields,
            );
            return Err("report: repeats a known one".into());
        }
        self.explained_by_a_survivor(&sighting, &fields, "search goes on", out)?;
        if let Err(error) = self.strategy.on_sighting(&sighting, &ctx) {
            let mut fields = fields;
            fields.push(("REJECT_REASON", error.to_string()));
            self.log(
                out,
                Level::Warn,
                format!("report rejected by the planner: {error}"),
                fields,
            );
            return Err("report: the planner refused it".into());
        }
        self.sightings.push(SightingRecord {
            sighting,
            uav_at: ctx.uav,
        });
        // Bounded, so a flood of valid reports cannot grow the record without end; the
        // newest say the most about where the survivor is.
        if self.sightings.len() > MAX_SIGHTINGS {
            let excess = self.sightings.len() - MAX_SIGHTINGS;
            self.sightings.drain(..excess);
        }
        if !self.strategy.acts_on_reports() {
            // Kept in the record (and passed on to a fleet), but this strategy patrols on.
            self.log(
                out,
                Level::Info,
                format!(
                    "report kept; strategy {} does not act on reports, the patrol goes on",
                    self.strategy.name()
                ),
                fields,
            );
            out.push(Action::Status(
                "sarpilot: report kept, patrol goes on".into(),
            ));
            self.persist(now, out);
            return Ok(());
        }
        self.searched.clear();
        self.searched_before_restart.clear();
        if let Some(fleet) = &mut self.fleet {
            fleet.begin_search(&self.grid, sighting.position, sighting.time_s, ctx.uav, now);
        }
        self.log(
            out,
            Level::Info,
            "report accepted, replanning".into(),
            fields,
        );
        if interrupted {
            // The detection or the hover ends first; then the dash to the new plan.
            self.book.resume = Some(detection::ResumePoint {
                phase: Phase::Dash,
                target: None,
                passing: None,
                leg: area::Leg::default(),
            });
        } else if self.phase.is_searching() {
            self.set_phase(Phase::Dash, "observer report", now, out);
            self.advance(now, out);
        }
        // Written whatever the phase: a second report during a dash changes no phase.
        self.persist(now, out);
        Ok(())
    }

    /// A report of where a survivor was found: logged with what comes of it (`then`) and
    /// refused, as the survivor explains it.
    fn explained_by_a_survivor(
        &mut self,
        sighting: &Sighting,
        fields: &[(&'static str, String)],
        then: &str,
        out: &mut Vec<Action>,
    ) -> Result<(), String> {
        let Some(id) = self.book.survivor_near(sighting.position).map(|s| s.id) else {
            return Ok(());
        };
        self.log(
            out,
            Level::Info,
            format!("report explained by survivor {id}, found there: {then}"),
            fields.to_vec(),
        );
        Err(format!("report: survivor {id} found there"))
    }

    /// A report while this drone does not search: in the air on a return, taken over or with
    /// its link lost, it is kept for the operator's resume (which plans from it); on the
    /// ground after the flight nothing would fly it.
    fn keep_report(
        &mut self,
        sighting: Sighting,
        fields: Vec<(&'static str, String)>,
        now: f64,
        out: &mut Vec<Action>,
    ) -> Result<(), String> {
        let resumable = matches!(
            self.phase,
            Phase::Returning
                | Phase::ReturningBySetpoints
                | Phase::Landing
                | Phase::TakenOver
                | Phase::LinkLost
        ) && self.airborne_since.is_some();
        if !resumable {
            self.log(
                out,
                Level::Info,
                format!("report not acted on in phase {}", self.phase),
                fields,
            );
            return Err(format!("report: not acted on ({})", self.phase));
        }
        self.explained_by_a_survivor(&sighting, &fields, "not kept", out)?;
        let known = |k: &Sighting| same_sighting(k, &sighting);
        if self.kept_reports.iter().any(known) || self.knows(&sighting) {
            self.log(
                out,
                Level::Info,
                "report repeats a known sighting; nothing new kept".into(),
                fields,
            );
            return Err("report: repeats a known one".into());
        }
        self.kept_reports.push(sighting);
        if self.kept_reports.len() > MAX_KEPT_REPORTS {
            let excess = self.kept_reports.len() - MAX_KEPT_REPORTS;
            self.kept_reports.drain(..excess);
        }
        self.log(
            out,
            Level::Info,
            format!(
                "report kept in phase {}: flown if the operator resumes the search",
                self.phase
            ),
            fields,
        );
        out.push(Action::Status(
            "sarpilot: report kept; flown on resume".into(),
        ));
        // In the record: a restart during the return keeps it for the resume too.
        self.persist(now, out);
        Ok(())
    }

    /// The kept reports still as fresh as the input gate asks of a new one (seen within
    /// `[reports] max_age_s`); the stale ones are dropped.
    fn fresh_kept_reports(&mut self, now: f64) -> usize {
        let max_age_s = self.config.reports.max_age_s;
        self.kept_reports
            .retain(|s| s.time_s.is_finite() && now - s.time_s <= max_age_s);
        self.kept_reports.len()
    }

    /// On a resume, the search plans from the reports kept meanwhile (oldest first, so the
    /// newest is planned from last), not from the plan it had. True if one was taken.
    fn fly_kept_reports(&mut self, now: f64, out: &mut Vec<Action>) -> bool {
        if self.fresh_kept_reports(now) == 0 || !self.phase.is_searching() {
            return false;
        }
        let mut taken = false;
        for sighting in std::mem::take(&mut self.kept_reports) {
            taken |= self.accept_sighting(sighting, now, out).is_ok();
        }
        taken
    }

    /// The operator resumes the search during a return: only with a fresh report kept since
    /// (the plan it had was given up, for a reason), and only if no failsafe would send it
    /// straight home again.
    fn resume_from_return(&mut self, now: f64, out: &mut Vec<Action>) -> Answer {
        if self.fresh_kept_reports(now) == 0 {
            return Answer::Denied(format!(
                "resume: nothing to resume ({}, no fresh report since)",
                self.phase
            ));
        }
        if !self.link_up {
            return Answer::TemporarilyRejected("resume: autopilot link is down".into());
        }
        if !self.vehicle.is_some_and(|v| v.armed && v.in_air) {
            return Answer::Denied("resume: vehicle not flying".into());
        }
        let f = self.config.failsafe.clone();
        if let Some((name, reason)) = self.failsafe_trigger(&f, now) {
            return Answer::Denied(format!("resume: failsafe {name}: {reason}"));
        }
        let at = self.position().unwrap_or(Vec2::ZERO);
        // The autopilot flies its own return or landing: control is taken back. A return by
        // setpoints is ours already.
        if matches!(self.phase, Phase::Returning | Phase::Landing) {
            self.take_control(at, out);
        } else {
            self.goto(at, out);
        }
        self.return_reason = None;
        self.return_after_climb = None;
        self.keep_apart = separation::KeepApart::Flying;
        self.target = None;
        self.set_phase(
            Phase::Patrol,
            "operator resumed the search, from the report kept during the return",
            now,
            out,
        );
        if !self.fly_kept_reports(now, out) {
            self.advance(now, out);
        }
        Answer::Accepted
    }

    fn on_fleet(&mut self, message: FleetMessage, now: f64, out: &mut Vec<Action>) {
        let Some(fleet) = &mut self.fleet else {
            return;
        };
        if !fleet.hear(&self.grid, &message, now) {
            self.log(
                out,
                Level::Warn,
                format!("fleet message bearing this drone's own id {}", message.from),
                vec![("FLEET_FROM", message.from.to_string())],
            );
            return;
        }
        let from = message.from;
        let notice = fleet.area_notice(from, now);
        let other_area = fleet.area_differs(from);
        self.log_area_notice(notice, out);
        match message.news {
            FleetNews::Report(sighting) if self.knows(&sighting) => {}
            FleetNews::Report(sighting) => {
                self.log(
                    out,
                    Level::Info,
                    format!("report from drone {from} of the fleet"),
                    vec![("FLEET_FROM", from.to_string())],
                );
                let _ = self.accept_sighting(sighting, now, out);
            }
            FleetNews::Detection(detection) => {
                self.on_fleet_detection(from, detection, now, out);
            }
            FleetNews::Claim { centre } if self.phase.is_searching() => {
                // Two drones chose the same cell at once: the higher id gives way.
                let cell = self.grid.nearest_cell(centre);
                let mine = self.target.map(|t| self.grid.nearest_cell(t)) == Some(cell);
                if mine && self.fleet.as_ref().is_some_and(|f| f.yields(cell, now)) {
                    self.advance(now, out);
                }
            }
            FleetNews::Looked { centre }
                if self.phase.is_searching()
                    && !other_area
                    && !self.config.search.strategy.follows_route() =>
            {
                // A greedy planner's belief hears the others' empty looks as its own.
                let ctx = self.context(now);
                self.strategy.on_looked(centre, &ctx);
            }
            _ => {}
        }
    }

    /// A member flying another area is left out of the split (`FleetState`): said here,
    /// at most once a minute per member.
    fn log_area_notice(&self, notice: Option<AreaNotice>, out: &mut Vec<Action>) {
        match notice {
            Some(AreaNotice::Differs { from, theirs, ours }) => self.log(
                out,
                Level::Warn,
                format!(
                    "drone {from} flies another search area ({theirs:016x}, this drone {ours:016x}): left out of the split and its looks ignored"
                ),
                vec![
                    ("FLEET_FROM", from.to_string()),
                    ("AREA_FINGERPRINT", format!("{ours:016x}")),
                    ("FLEET_AREA", format!("{theirs:016x}")),
                ],
            ),
            Some(AreaNotice::Agrees { from }) => self.log(
                out,
                Level::Info,
                format!("drone {from} flies this drone's search area again: counted in the split"),
                vec![("FLEET_FROM", from.to_string())],
            ),
            None => {}
        }
    }

    /// An operator's command, and what the mission did with it: accepted only when it acted.
    fn on_operator(&mut self, command: OperatorCommand, now: f64, out: &mut Vec<Action>) -> Answer {
        let verdict = self.operator_verdict(command, now, out);
        let (level, text) = match verdict.reason() {
            None => (Level::Info, format!("operator {}: done", command.name())),
            Some(reason) => (
                Level::Warn,
                format!("operator {}: refused: {reason}", command.name()),
            ),
        };
        self.log(out, level, text, vec![("OPERATOR_COMMAND", command.name())]);
        verdict
    }

    fn operator_verdict(
        &mut self,
        command: OperatorCommand,
        now: f64,
        out: &mut Vec<Action>,
    ) -> Answer {
        let flying_home = matches!(
            self.phase,
            Phase::Returning | Phase::ReturningBySetpoints | Phase::Landing
        );
        match command {
            OperatorCommand::Start => match self.phase {
                Phase::WaitingForVehicle | Phase::Preflight if self.start_requested => {
                    Answer::Denied("start: already asked, waiting for checks".into())
                }
                Phase::WaitingForVehicle | Phase::Preflight => {
                    self.start_requested = true;
                    if self.phase == Phase::Preflight {
                        self.preflight(now, out);
                    }
                    Answer::Accepted
                }
                Phase::Landed => Answer::Denied("start: mission over, restart sarpilot".into()),
                phase => Answer::Denied(format!("start: already flying ({phase})")),
            },
            OperatorCommand::Abort if flying_home || self.phase == Phase::Landed => {
                Answer::Denied(format!("abort: already {}", self.phase))
            }
            OperatorCommand::Abort if self.airborne_since.is_none() => {
                // On the ground: no take-off follows.
                let asked = std::mem::take(&mut self.start_requested);
                if asked {
                    Answer::Accepted
                } else {
                    Answer::Denied("abort: on the ground, not flying".into())
                }
            }
            OperatorCommand::Abort => {
                self.return_home("operator abort", now, out);
                Answer::Accepted
            }
            OperatorCommand::Resume if flying_home => self.resume_from_return(now, out),
            OperatorCommand::Resume => {
                let resumable = matches!(self.phase, Phase::TakenOver | Phase::LinkLost);
                if !resumable {
                    return Answer::Denied(format!("resume: nothing to resume ({})", self.phase));
                }
                if !self.link_up {
                    return Answer::TemporarilyRejected("resume: autopilot link is down".into());
                }
                if self.phase == Phase::TakenOver {
                    if !self.vehicle.is_some_and(|v| v.armed && v.in_air) {
                        return Answer::Denied("resume: vehicle not flying".into());
                    }
                    let at = self.position().unwrap_or(Vec2::ZERO);
                    self.take_control(at, out);
                    self.resume_after_takeover("operator resumed after a takeover", now, out);
                    self.fly_kept_reports(now, out);
                    return Answer::Accepted;
                }
                let phase = self.resume_phase.take().unwrap_or(Phase::Patrol);
                let at = self.position().unwrap_or(Vec2::ZERO);
                self.take_control(at, out);
                self.set_phase(phase, "operator resumed after link loss", now, out);
                if !self.fly_kept_reports(now, out) {
                    match self.target {
                        Some(t) => self.goto(t, out),
                        None => self.advance(now, out),
                    }
                }
                Answer::Accepted
            }
            // The host reads the area again; the mission hears the result as `Event::Area`.
            OperatorCommand::ReloadArea if self.config.search.area == AreaSource::Rectangle => {
                Answer::Denied("reload: area is the configured rectangle".into())
            }
            OperatorCommand::ReloadArea => Answer::Accepted,
            OperatorCommand::Confirm(_) | OperatorCommand::Reject(_) => {
                self.on_answer(command, now, out)
            }
        }
    }

    fn on_timeout(&mut self, now: f64, out: &mut Vec<Action>) {
        // The flight time in the record stays within a few seconds of the truth, however
        // long a phase lasts.
        if self.airborne_since.is_some() && now - self.persisted_at >= PERSIST_EVERY_S {
            self.persist(now, out);
        }
        match self.phase {
            Phase::Preflight => self.preflight(now, out),
            Phase::TakingOff | Phase::Patrol | Phase::Dash | Phase::Search => {
                self.failsafes(now, out);
            }
            Phase::Found => {
                if self.failsafes(now, out) {
                    return;
                }
                if let Some(PhaseTimer::HoverUntil { at }) = self.phase_timer
                    && now >= at
                {
                    self.hover_done(now, out);
                }
            }
            Phase::Confirming => {
                if self.failsafes(now, out) {
                    return;
                }
                self.confirm_timed_out(now, out);
            }
            Phase::LinkLost => {
                if let Some(PhaseTimer::ReturnUnlessResumed { at }) = self.phase_timer
                    && now >= at
                {
                    self.phase_timer = None;
                    self.return_home("autopilot link was lost", now, out);
                }
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests;
