//! `sarpilot run`: the daemon. It wires the vehicle link, the report inputs, the mission and
//! the setpoint streamer together as tokio tasks, and turns the mission's actions into
//! MAVLink. The mission itself is `crate::mission`, the same code the tests drive by hand.

mod area;
pub mod camera;
mod clock;
mod config;
pub mod fleet_link;
pub(crate) mod inputs;
mod state_store;
mod virtual_survivor;

pub use clock::Clock;
pub use config::{
    CameraConfig, ConfigError, ControlConfig, DaemonConfig, ENV_PREFIX, GroundConfig, IpcConfig,
    ShutdownAction, StateConfig, VehicleConfig, VirtualSurvivorConfig, VirtualWorldConfig,
};
pub use inputs::{InputCounters, InputGate};
pub use state_store::{Loaded, RecordWriter, StateStore};

use crate::geo::{MissionFrame, Vec2};
use crate::ground::GroundHandler;
use crate::mission::{Action, Event, Level, LogRecord, Mission, Operation, Phase, VehicleView};
use crate::report::{SearchStatus, Source, Validator};
use crate::status::{GroundStatus, StatusMessages};
use crate::vehicle::{
    Flight, LinkConfig, LinkStatus, Setpoint, VehicleLink, VehicleState, return_parameters,
};
use anyhow::Result;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{mpsc, watch};

/// Extras for hosts that embed the daemon (the demo, tests).
pub struct RunOptions {
    /// End when the vehicle has landed after a mission.
    pub exit_when_landed: bool,
    /// What happens, as it happens (the demo and the tests follow the flight with it).
    pub events: Option<mpsc::UnboundedSender<HostEvent>>,
    /// Reread on SIGHUP for what is safe to change in flight (failsafe limits, log level).
    pub config_path: Option<std::path::PathBuf>,
    /// Mission time: the system's clock when `None`.
    pub clock: Option<Clock>,
    /// Mission seconds per wall second of that clock, for the waits on the mission's
    /// deadlines and the status beat (1 on the system clock; the speed-up on a simulated
    /// vehicle's).
    pub time_scale: f64,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            exit_when_landed: false,
            events: None,
            config_path: None,
            clock: None,
            time_scale: 1.0,
        }
    }
}

/// What the host tells a follower of the flight, in mission time.
#[derive(Debug, Clone, PartialEq)]
pub enum HostEvent {
    /// Every mission log record.
    Log { time_s: f64, record: LogRecord },
    /// The mission changed phase.
    Phase { time_s: f64, phase: Phase },
    /// The camera (or the virtual survivor) found the survivor, at this place (mission frame).
    Found { time_s: f64, at: Vec2 },
    /// Where each virtual survivor is (mission frame), once a second.
    Survivor { time_s: f64, index: usize, at: Vec2 },
    /// The virtual world's camera told the mission of a detection here (mission frame):
    /// a survivor, or a false alarm. What the operator the demo plays knows.
    Sighted {
        time_s: f64,
        at: Vec2,
        survivor: bool,
    },
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    pub phase: Phase,
    pub found: Option<(f64, Vec2)>,
    pub return_reason: Option<String>,
    pub flight_time_s: f64,
    /// The cells searched since the latest report.
    pub cells_searched: usize,
    /// The cells the camera was flown to, patrol included.
    pub cells_looked: u64,
}

/// Setpoint for a mission position (metres east/north of home) at an altitude above home,
/// in the autopilot's local NED frame, passed at `velocity` (east, north; none: stop on it).
pub fn setpoint(
    frame: &MissionFrame,
    position: Vec2,
    altitude_m: f64,
    velocity: Option<Vec2>,
) -> Setpoint {
    let [north, east, down] = frame.mission_to_local(position, altitude_m);
    Setpoint {
        north: north as f32,
        east: east as f32,
        down: down as f32,
        // The frames differ by a translation only: east/north become north/east.
        velocity: velocity.map(|v| [v.y as f32, v.x as f32, 0.0]),
        yaw_rad: None,
    }
}

/// The vehicle state in the mission's frame, at `now` on the link's clock (the mission's):
/// no position until home is known, as the mission's frame is placed by it.
pub fn view_of(state: &VehicleState, now: f64) -> VehicleView {
    let placed = state.mission_position();
    VehicleView {
        position: placed.map(|(p, _)| p),
        altitude_m: placed
            .map(|(_, alt)| alt)
            .or_else(|| state.height_above_home_m())
            .unwrap_or(0.0),
        position_age_s: match (placed, state.local) {
            (Some(_), Some(l)) => l.age_s(now),
            _ => f64::INFINITY,
        },
        // NED north and east are the mission frame's y and x (it is only shifted from it).
        velocity: match (placed, state.local) {
            (Some(_), Some(l)) => Vec2::new(f64::from(l.value.vy), f64::from(l.value.vx)),
            _ => Vec2::ZERO,
        },
        armed: state.armed,
        in_air: state.in_air_at(now),
        on_ground: state.on_ground_at(now),
        gps_ok: state.has_3d_fix(),
        home_set: state.home.is_some() && state.home_local.is_some(),
        battery_percent: state.battery_percent.map(|b| f64::from(b.value)),
        mode: state.mode,
        reboots: state.reboots,
        prearm_ok: state.prearm_ok.map(|p| p.value),
        failsafe_notice_age_s: state.failsafe_notice.as_ref().map(|n| n.age_s(now)),
        ground_mode_command: state.foreign_mode_command.map(|c| (c.value, c.age_s(now))),
    }
}

/// Emits a mission log record through `log`, with its fields as structured key-values.
pub fn emit(record: &LogRecord) {
    let level = match record.level {
        Level::Info => log::Level::Info,
        Level::Warn => log::Level::Warn,
        Level::Error => log::Level::Error,
    };
    let fields: Vec<(&str, &str)> = record
        .fields
        .iter()
        .map(|(k, v)| (*k, v.as_str()))
        .collect();
    let kvs: &[(&str, &str)] = &fields;
    log::logger().log(
        &log::Record::builder()
            .args(format_args!("{}", record.message))
            .level(level)
            .target("sarpilot::mission")
            .key_values(&kvs)
            .build(),
    );
}

/// Runs the daemon until a signal (or, with `exit_when_landed`, the end of the mission).
pub async fn run(config: DaemonConfig, options: RunOptions) -> Result<RunSummary> {
    let store = StateStore::new(&config.state.dir);
    let mission_config = config.mission();
    // A record's clock stamps, for the mission clock to go on from.
    let mut record_clock = (None, None);
    let mut mission = match store.load() {
        Loaded::Nothing => Mission::new(mission_config, config.control.auto_start)?,
        Loaded::Record(record) => {
            record_clock = (record.mission_time_s, record.written_at_s);
            log::warn!(
                "found a mission record in phase {} ({} cells searched): {:?} policy",
                record.phase,
                record.searched.len(),
                config.state.resume
            );
            let restored = Mission::restore(
                mission_config.clone(),
                config.control.auto_start,
                *record,
                config.state.resume,
            );
            match restored {
                Ok(mission) => mission,
                // A record that does not fit this configuration (a report outside a shrunk
                // area) must not stop the daemon: set it aside and start as with no record,
                // which takes a flying vehicle in hand.
                Err(e) => {
                    let reason = format!("it does not fit the configuration: {e}");
                    log_rejected_record(store.set_aside(reason));
                    Mission::new(mission_config, config.control.auto_start)?
                }
            }
        }
        rejected @ Loaded::Rejected { .. } => {
            log_rejected_record(rejected);
            Mission::new(mission_config, config.control.auto_start)?
        }
    };
    mission.set_resume_policy(config.state.resume);
    mission.set_detection_config(config.detection.clone());
    mission.check_companion_loss(config.control.accept_unsafe_companion_loss);

    let clock = options.clock.clone().unwrap_or_else(|| {
        let (mission_s, wall_s) = record_clock;
        Clock::continuing(mission_s, wall_s, clock::wall_clock_now_s())
    });
    if record_clock.0.is_some() {
        log::info!(
            "mission clock goes on from the record's: {:.1} s",
            clock.now_s()
        );
    }
    // Records are stamped on the wall clock: a restart in the air counts the time down.
    if let Some(offset) = clock.wall_clock_offset_s() {
        mission.set_wall_clock(offset);
    }
    let v = &config.vehicle;
    let mut link_config = LinkConfig::new(v.url.clone());
    link_config.clock = clock.reader();
    link_config.system_id = v.system_id;
    link_config.heartbeat_timeout = Duration::from_secs_f64(v.heartbeat_timeout_s);
    link_config.command_timeout = Duration::from_secs_f64(v.command_timeout_s);
    link_config.command_retries = v.command_retries;
    let link = VehicleLink::start(link_config);
    let flight = Arc::new(Flight::new(link.clone(), v.setpoint_rate_hz));

    let (events, inbox) = mpsc::unbounded_channel::<Event>();
    let mut tasks = tokio::task::JoinSet::new();
    let validator = Validator::new(config.reports.clone(), mission.area().clone());
    let gate = Arc::new(InputGate::new(
        validator,
        link.clone(),
        events.clone(),
        clock.clone(),
    ));
    let (status, status_updates) = watch::channel(GroundStatus::default());
    // The fleet's session opens in the background: the mission loop, the setpoints and
    // READY never wait on the network. Until it is open the drone searches alone.
    let fleet = if config.fleet.enabled {
        let inputs = fleet_link::FleetInputs {
            vehicle: link.clone(),
            clock: clock.clone(),
            area: std::sync::Mutex::new(config.search.grid()?),
            area_margin_m: config.reports.area_margin_m,
            min_detection_confidence: config.reports.min_detection_confidence,
            status: status_updates.clone(),
            state_dir: config.state.dir.clone(),
        };
        match fleet_link::FleetLink::new(&config.fleet, inputs) {
            Ok(fleet) => {
                let fleet = Arc::new(fleet);
                tasks.spawn(fleet.clone().run(gate.clone(), events.clone()));
                mission.join_fleet(config.fleet.settings());
                Some(fleet)
            }
            // A drone without its fleet still searches, alone, as one that lost the mesh.
            Err(e) => {
                log::error!("fleet unavailable, searching alone: {e:#}");
                None
            }
        }
    } else {
        None
    };
    let ground = start_ground(&config, &link, &gate, &mut tasks)?;
    let (status_texts, texts) = mpsc::channel(STATUS_TEXT_QUEUE);
    tasks.spawn(send_status_texts(link.clone(), ground.clone(), texts));
    tasks.spawn(send_search_status(
        ground.clone(),
        config.ground.via_vehicle_link.then(|| link.clone()),
        status_updates.clone(),
        config.ground.status_rate_hz,
    ));
    // Held to the end of the run: dropping it stops the thread.
    let _ipc = if config.ipc.enabled {
        let camera = Arc::new(camera::CameraPose::new(&config.camera));
        tasks.spawn(camera::follow_pose(link.clone(), camera.clone()));
        let sink = Arc::new(IpcSink {
            gate: gate.clone(),
            status: status_updates,
            link: link.clone(),
            camera,
        });
        match crate::ipc::Bridge::start(&config.ipc.directory, &config.ipc.service_root, sink) {
            Ok(bridge) => {
                log::info!(
                    "iceoryx2: listening on {root}/{}, {root}/{}, {root}/{}; status on {root}/{}",
                    crate::ipc::REPORTS,
                    crate::ipc::DETECTIONS,
                    crate::ipc::IMAGE_DETECTIONS,
                    crate::ipc::STATUS,
                    root = config.ipc.service_root
                );
                Some(bridge)
            }
            // The flight goes on without on-board inputs; the ground link still works.
            Err(e) => {
                log::error!("iceoryx2 unavailable, running without on-board inputs: {e}");
                None
            }
        }
    } else {
        None
    };
    let area_reload = Arc::new(tokio::sync::Notify::new());
    if config.search.area != crate::mission::AreaSource::Rectangle {
        tasks.spawn(
            area::AreaKeeper {
                source: config.search.area,
                file: config.search.area_file.clone().into(),
                link: link.clone(),
                events: events.clone(),
                reload: area_reload.clone(),
            }
            .run(),
        );
    }
    tasks.spawn(forward_vehicle_state(link.clone(), events.clone()));
    tasks.spawn(forward_link_status(link.clone(), events.clone()));
    let return_altitude = mission.return_altitude_wanted();
    tasks.spawn(on_each_link_up(
        link.clone(),
        events.clone(),
        move |link, flavour| read_return_profile(link, flavour, return_altitude),
    ));
    tasks.spawn(on_each_link_up(
        link.clone(),
        events.clone(),
        read_companion_loss,
    ));
    let (mission_view, mission_seen) = watch::channel(virtual_survivor::MissionView::default());
    if let Some(survivor) = config.virtual_survivor.clone() {
        tasks.spawn(virtual_survivor::play(
            survivor,
            config.search.clone(),
            link.clone(),
            events.clone(),
            clock.clone(),
            options.events.clone(),
            options.time_scale,
            mission_seen.clone(),
        ));
    }
    if let Some(world) = config.virtual_world.clone() {
        tasks.spawn(virtual_survivor::play_world(
            world,
            link.clone(),
            events.clone(),
            clock.clone(),
            options.events.clone(),
            options.time_scale,
            mission_seen,
        ));
    }
    let hold_on_shutdown = config.control.on_shutdown == ShutdownAction::Hold;
    tasks.spawn(forward_signals(events.clone(), hold_on_shutdown));
    tasks.spawn(forward_operator_signals(events.clone()));
    if let Some(path) = options.config_path.clone() {
        tasks.spawn(reload_on_hangup(path, events.clone()));
    }
    let supervisor = tokio::spawn(supervise(tasks, events.clone()));

    // The mission loop runs as its own task: if it panics, the supervisor below still
    // commands the return before the process exits.
    let host = Host {
        mission,
        flight: flight.clone(),
        status_texts,
        gate,
        status,
        events,
        store: RecordWriter::start(store),
        clock,
        options,
        found: None,
        survivors_told: 0,
        mission_view,
        operations: tokio::task::JoinSet::new(),
        take_off: None,
        fleet,
        area_reload,
        area_fingerprint: None,
    };
    let mission_task = tokio::spawn(host.serve(inbox));
    let outcome = mission_task.await;
    supervisor.abort();
    match outcome {
        Ok(summary) => summary,
        Err(join_error) => {
            log::error!("mission task failed ({join_error}); commanding return to launch");
            for _ in 0..3 {
                if flight.return_to_launch().await.is_ok() {
                    break;
                }
            }
            anyhow::bail!("internal fault: {join_error}")
        }
    }
}

fn log_rejected_record(rejected: Loaded) {
    if let Loaded::Rejected { reason, moved_to } = rejected {
        log::error!(
            "mission record rejected ({reason}); moved to {}",
            moved_to.display()
        );
    }
}

/// How often the host publishes the mission's status (and feeds the watchdog), in
/// vehicle time.
const STATUS_EVERY_S: f64 = 0.1;
/// The longest the host sleeps on a mission deadline before looking at the clock again:
/// a source clock (the simulated vehicle's) may run unevenly.
const MAX_WAIT_S: f64 = 1.0;

struct Host {
    mission: Mission,
    flight: Arc<Flight>,
    /// The ground's messages (STATUSTEXT), to the task that writes them to the links.
    status_texts: mpsc::Sender<String>,
    gate: Arc<InputGate>,
    status: watch::Sender<GroundStatus>,
    events: mpsc::UnboundedSender<Event>,
    store: RecordWriter,
    clock: Clock,
    options: RunOptions,
    found: Option<(f64, Vec2)>,
    /// Survivors told to the follower so far.
    survivors_told: usize,
    /// The mission as the virtual camera's host reads it.
    mission_view: watch::Sender<virtual_survivor::MissionView>,
    /// Commands in flight (take-off, return, land), each reporting back by an event.
    operations: tokio::task::JoinSet<()>,
    /// The take-off, stopped if the mission returns, lands or holds meanwhile (it would hand
    /// control to our setpoints at its end).
    take_off: Option<tokio::task::AbortHandle>,
    /// The fleet bus, when the drone searches with others.
    fleet: Option<Arc<fleet_link::FleetLink>>,
    /// Poked on the operator's "reload area": the area keeper reads it again.
    area_reload: Arc<tokio::sync::Notify>,
    /// The area the input gate checks reports against, once the mission has one.
    area_fingerprint: Option<u64>,
}

impl Host {
    async fn serve(mut self, mut inbox: mpsc::UnboundedReceiver<Event>) -> Result<RunSummary> {
        let mut shutting_down = false;
        let watchdog = sd_notify::watchdog_enabled().is_some();
        // systemd: ready once serving (the inputs and the ground link are open). The autopilot
        // is hardware that may be off: waiting for it is a status, not a start that systemd
        // times out and restarts every 90 s.
        let _ = sd_notify::notify(&[
            sd_notify::NotifyState::Ready,
            sd_notify::NotifyState::Status("waiting for the autopilot link"),
        ]);
        let mut link_seen = false;
        let mut phase = self.mission.phase();
        // The host's own beat: status for the ground and local tools, and the systemd
        // watchdog, fed by this loop itself so a stuck loop gets the service restarted.
        let mut beat = tokio::time::interval(Duration::from_secs_f64(
            STATUS_EVERY_S / self.options.time_scale.clamp(1.0, 1_000.0),
        ));
        beat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            // The mission's next deadline, as a wall-clock wait (vehicle time runs
            // `time_scale` times faster in the demo).
            let wait = self.mission.poll_timeout().map(|due| {
                let ahead = (due - self.clock.now_s()) / self.options.time_scale.max(1.0);
                Duration::from_secs_f64(ahead.clamp(0.0, MAX_WAIT_S))
            });
            let event = tokio::select! {
                event = inbox.recv() => match event {
                    Some(event) => Some(event),
                    None => break,
                },
                () = tokio::time::sleep(wait.unwrap_or(Duration::ZERO)), if wait.is_some() => None,
                _ = beat.tick() => {
                    self.publish_status(self.clock.now_s());
                    if watchdog {
                        let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
                    }
                    continue;
                }
            };
            let now = self.clock.now_s();
            // Read again at each event: a clock set by NTP or GPS mid-flight (a Raspberry Pi
            // has none of its own) then stamps the records on its new time, and a restart
            // does not count the step as time down.
            if let Some(offset) = self.clock.wall_clock_offset_s() {
                self.mission.set_wall_clock(offset);
            }
            if let Some(Event::LinkUp) = event
                && !link_seen
            {
                link_seen = true;
                let _ = sd_notify::notify(&[sd_notify::NotifyState::Status("autopilot link up")]);
            }
            if let Some(Event::Shutdown { .. }) = event {
                shutting_down = true;
            }
            if let Some(Event::Operator(crate::mission::OperatorCommand::ReloadArea)) = event {
                self.area_reload.notify_one();
            }
            let actions = match event {
                Some(event) => self.mission.handle(event, now),
                None => self.mission.handle_timeout(now),
            };
            // The state first: a resend of a command just answered is answered alike.
            self.gate.set_mission_state(self.mission.answer_state());
            for (id, answer) in self.mission.take_answers() {
                self.gate.answer(id, answer);
            }
            self.tell_survivors();
            self.show_mission();
            // Reports are checked against the area flown.
            if self.mission.area_ready()
                && self.area_fingerprint != Some(self.mission.area_fingerprint())
            {
                self.area_fingerprint = Some(self.mission.area_fingerprint());
                self.gate.set_area(self.mission.area().clone());
                if let Some(fleet) = &self.fleet {
                    fleet.set_area(self.mission.grid().clone());
                }
            }
            for action in actions {
                self.execute(action, now).await;
            }
            let phase_changed = self.mission.phase() != phase;
            if phase_changed {
                self.publish_status(now);
            }
            if phase_changed {
                phase = self.mission.phase();
                self.tell(HostEvent::Phase { time_s: now, phase });
                let status = format!("phase {phase}");
                let _ = sd_notify::notify(&[sd_notify::NotifyState::Status(&status)]);
            }
            let landed = self.mission.phase() == Phase::Landed;
            if shutting_down || (landed && self.options.exit_when_landed) {
                break;
            }
        }
        // A return commanded on the way out must reach the autopilot before we exit.
        let _ = tokio::time::timeout(Duration::from_secs(10), async {
            while self.operations.join_next().await.is_some() {}
        })
        .await;
        if self.mission.phase() == Phase::Landed
            && !self.mission.keep_record()
            && let Err(e) = self.store.clear()
        {
            log::warn!("could not clear the mission record: {e}");
        }
        self.store.flush();
        let now = self.clock.now_s();
        Ok(RunSummary {
            phase: self.mission.phase(),
            found: self.found,
            return_reason: self.mission.return_reason().map(str::to_string),
            flight_time_s: self.mission.flight_time_s(now),
            cells_searched: self.mission.searched_cells().len(),
            cells_looked: self.mission.cells_looked(),
        })
    }

    /// Carries out one action. Long operations run as their own tasks and report back.
    async fn execute(&mut self, action: Action, now: f64) {
        let flight = self.flight.clone();
        let events = self.events.clone();
        match action {
            Action::TakeOff { altitude_m } => {
                // Arm, climb and hand over, as the take-off machine sequences them; it says
                // how it ended (a refused arm as `Operation::Arm`, with the autopilot's words).
                let handle = self.operations.spawn(async move {
                    let _ = events.send(flight.take_off(altitude_m).await);
                });
                self.take_off = Some(handle);
            }
            Action::TakeControl { at, altitude_m } => {
                let Some(frame) = self.frame() else { return };
                self.operations.spawn(async move {
                    let hold = setpoint(&frame, at, altitude_m, None);
                    let _ = events.send(flight.take_control(hold).await);
                });
            }
            Action::Goto {
                position,
                altitude_m,
                velocity,
            } => {
                if let Some(frame) = self.frame() {
                    let feed_forward = (velocity != Vec2::ZERO).then_some(velocity);
                    flight.go_to(setpoint(&frame, position, altitude_m, feed_forward));
                }
            }
            Action::StopSetpoints => flight.setpoints.set(None),
            Action::ReturnToLaunch => {
                self.stop_take_off();
                self.operations.spawn(async move {
                    if let Err(e) = flight.return_to_launch().await {
                        let _ = events.send(Event::CommandFailed(
                            Operation::ReturnToLaunch,
                            e.to_string(),
                        ));
                    }
                });
            }
            Action::Land => {
                self.stop_take_off();
                self.operations.spawn(async move {
                    if let Err(e) = flight.land().await {
                        let _ = events.send(Event::CommandFailed(Operation::Land, e.to_string()));
                    }
                });
            }
            Action::Hold => {
                self.stop_take_off();
                // A task like the other commands: its ACK retries must not stall the loop.
                self.operations.spawn(async move {
                    if let Err(e) = flight.set_mode(crate::vehicle::FlightMode::Hold).await {
                        let _ = events.send(Event::CommandFailed(Operation::Hold, e.to_string()));
                    }
                });
            }
            Action::Status(text) => {
                // The phase change itself is logged by the mission; this goes to the ground,
                // by a task of its own: a link that stops taking bytes (a TCP ground station
                // that stopped reading) loses texts, never holds the mission loop.
                log::debug!("{text}");
                if self.status_texts.try_send(text).is_err() {
                    log::debug!("status text dropped: the links are not taking them");
                }
            }
            Action::Log(record) => {
                emit(&record);
                self.tell(HostEvent::Log {
                    time_s: now,
                    record,
                });
            }
            Action::Persist(record) => self.store.save(record),
            Action::Fleet(news) => {
                if let Some(fleet) = &self.fleet {
                    fleet.publish(&news).await;
                }
            }
        }
    }
}

impl Host {
    /// Each survivor newly found by this drone, to the follower of the flight; the first is
    /// the run's. The fleet's others are theirs to tell.
    fn tell_survivors(&mut self) {
        let survivors = self.mission.survivors();
        if survivors.len() <= self.survivors_told {
            return;
        }
        let new: Vec<_> = survivors[self.survivors_told..]
            .iter()
            .filter(|s| s.drone.is_none())
            .map(|s| (s.time_s, s.position))
            .collect();
        self.survivors_told = survivors.len();
        for (time_s, at) in new {
            self.found.get_or_insert((time_s, at));
            self.tell(HostEvent::Found { time_s, at });
        }
    }

    /// The mission's phase and survivors, for the virtual camera: it detects while the
    /// mission searches (patrol, dash, search), as the simulator's host counts a look.
    fn show_mission(&self) {
        let searching = matches!(
            self.mission.phase(),
            Phase::Patrol | Phase::Dash | Phase::Search
        );
        let survivors = self.mission.survivors();
        self.mission_view.send_if_modified(|view| {
            if view.searching == searching && view.survivors.len() == survivors.len() {
                return false;
            }
            view.searching = searching;
            view.survivors = survivors.iter().map(|s| s.position).collect();
            true
        });
    }

    /// Tells the follower of the flight, if there is one.
    fn tell(&self, event: HostEvent) {
        if let Some(events) = &self.options.events {
            let _ = events.send(event);
        }
    }

    /// The mission's frame; without home nothing can be placed, which the mission's
    /// preflight already waits for.
    fn frame(&self) -> Option<MissionFrame> {
        let frame = self.flight.link.snapshot().mission_frame();
        if frame.is_none() {
            log::error!("no home position from the autopilot: setpoint not sent");
        }
        frame
    }

    fn stop_take_off(&mut self) {
        if let Some(take_off) = self.take_off.take() {
            take_off.abort();
        }
    }

    /// The status snapshot for the ground and local tools.
    fn publish_status(&self, now: f64) {
        use crate::report::{UNKNOWN_E7, to_e7};
        let vehicle = self.flight.link.snapshot();
        let frame = vehicle.mission_frame();
        let view = view_of(&vehicle, self.flight.link.now_s());
        let global = |p: Option<Vec2>| {
            p.zip(frame)
                .map(|(p, f)| f.to_global(p))
                .and_then(|g| to_e7(g.lat_deg).zip(to_e7(g.lon_deg)))
                .unwrap_or((UNKNOWN_E7, UNKNOWN_E7))
        };
        let (lat_e7, lon_e7) = global(view.position);
        let (search_lat_e7, search_lon_e7) = global(self.mission.latest_report());
        let counters = self.gate.counters();
        let load = |c: &std::sync::atomic::AtomicU32| c.load(std::sync::atomic::Ordering::Relaxed);
        let status = SearchStatus {
            time_boot_ms: (now * 1000.0) as u32,
            phase: self.mission.phase().code(),
            lat_e7,
            lon_e7,
            relative_alt_m: view.altitude_m as f32,
            search_lat_e7,
            search_lon_e7,
            cells_searched: u32::try_from(self.mission.cells_in_sweep()).unwrap_or(u32::MAX),
            reports_accepted: load(&counters.reports_accepted),
            reports_rejected: load(&counters.rejected),
            detections: load(&counters.detections),
            flight_time_s: self.mission.flight_time_s(now) as f32,
            ..SearchStatus::default()
        };
        let (area_m2, area_cells) = if self.mission.area_ready() {
            (
                self.mission.area().area_m2().round() as u32,
                u32::try_from(self.mission.grid().searchable_count()).unwrap_or(u32::MAX),
            )
        } else {
            (0, 0)
        };
        let detection = self.mission.confirming().and_then(|d| {
            let (lat_e7, lon_e7) = global(Some(d.position));
            (lat_e7 != UNKNOWN_E7).then_some(crate::status::GroundDetection {
                id: d.id,
                lat_e7,
                lon_e7,
                sigma_m: d.sigma_m as f32,
                class_id: d.class_id,
                confidence: d.confidence,
                state: d.state,
            })
        });
        self.status.send_replace(GroundStatus {
            search: status,
            area_m2,
            area_cells,
            detection,
            survivors: u32::try_from(self.mission.survivors().len()).unwrap_or(u32::MAX),
        });
    }
}

/// The ground radio: signing, its own link if configured, and the autopilot's routing.
fn start_ground(
    config: &DaemonConfig,
    link: &VehicleLink,
    gate: &Arc<InputGate>,
    tasks: &mut tokio::task::JoinSet<()>,
) -> Result<Option<VehicleLink>> {
    let g = &config.ground;
    let signing = config.signing()?;
    log::info!(
        "ground: signing {}",
        match (g.signing_key_file.as_os_str().is_empty(), g.require_signing) {
            (true, _) => "off",
            (false, false) => "on, unsigned frames accepted",
            (false, true) => "required",
        }
    );
    let signing = Arc::new(signing);
    let system_id = config.vehicle.system_id;
    let handler = Arc::new(GroundHandler::new(gate.clone(), signing.clone(), system_id));
    if g.via_vehicle_link {
        tasks.spawn(crate::ground::serve(
            link.clone(),
            handler.clone(),
            Source::VehicleLink,
        ));
    }
    if g.url.is_empty() {
        return Ok(None);
    }
    let mut ground_config = LinkConfig::new(g.url.clone());
    ground_config.name = "ground";
    ground_config.system_id = system_id;
    ground_config.signing = Some(signing);
    ground_config.peer = crate::vehicle::PeerChoice::Consumer;
    let ground = VehicleLink::start(ground_config);
    tasks.spawn(crate::ground::serve(
        ground.clone(),
        handler,
        Source::GroundLink,
    ));
    Ok(Some(ground))
}

/// How long one message may wait on a link that is not taking bytes before it is dropped.
const LINK_WRITE_TIMEOUT: Duration = Duration::from_millis(200);
/// Status texts waiting for the links; past it the newest are dropped.
const STATUS_TEXT_QUEUE: usize = 32;

/// The mission's status texts to the autopilot (which forwards them to its ground station)
/// and the ground radio's own link, in order, each write bounded.
async fn send_status_texts(
    vehicle: VehicleLink,
    ground: Option<VehicleLink>,
    mut texts: mpsc::Receiver<String>,
) {
    while let Some(text) = texts.recv().await {
        for link in std::iter::once(&vehicle).chain(ground.as_ref()) {
            let _ = tokio::time::timeout(LINK_WRITE_TIMEOUT, link.send_status_text(&text)).await;
        }
    }
}

/// Sends one message, dropped if the link does not take it within `LINK_WRITE_TIMEOUT`.
async fn send_bounded(link: &VehicleLink, message: &crate::vehicle::Message) {
    let _ = tokio::time::timeout(LINK_WRITE_TIMEOUT, link.send(message)).await;
}

/// The status to the ground at its rate: SEARCH_STATUS on the ground radio's own link;
/// through the autopilot, which routes only messages whose CRC extra it knows (so not our
/// dialect's), as NAMED_VALUE_INT values that every ground station shows.
async fn send_search_status(
    direct: Option<VehicleLink>,
    routed: Option<VehicleLink>,
    status: watch::Receiver<GroundStatus>,
    rate_hz: f64,
) {
    if direct.is_none() && routed.is_none() {
        return;
    }
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / rate_hz));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tick.tick().await;
        let now = *status.borrow();
        // Not connected yet: the next one will go.
        if let Some(link) = &direct {
            send_bounded(
                link,
                &crate::vehicle::Message::SEARCH_STATUS(now.to_mavlink()),
            )
            .await;
            if let Some(detection) = now.detection {
                send_bounded(
                    link,
                    &crate::vehicle::Message::SAR_DETECTION(detection.to_mavlink()),
                )
                .await;
            }
        }
        if let Some(link) = &routed {
            for value in now.named_values() {
                send_bounded(link, &value).await;
            }
        }
    }
}

/// What the iceoryx2 thread hands in and reads out.
struct IpcSink {
    gate: Arc<InputGate>,
    status: watch::Receiver<GroundStatus>,
    link: VehicleLink,
    camera: Arc<camera::CameraPose>,
}

impl crate::ipc::Sink for IpcSink {
    fn report(&self, report: &crate::report::ObserverReport) {
        let _ = self.gate.report(report, Source::Ipc);
    }

    fn detection(&self, detection: &crate::report::Detection) {
        let _ = self.gate.detection(detection, Source::Ipc);
    }

    /// Placed from the pose at the frame's time, then checked as a detection that came
    /// placed: the same gate, the same checks.
    fn image_detection(&self, detection: &crate::report::ImageDetection) {
        use crate::clock::utc_now_us;
        use crate::report::{Detection, class, to_e7};
        let frame = self.link.snapshot().mission_frame();
        let now_us = crate::ipc::monotonic_us();
        let placed = match self.camera.place(detection, frame.as_ref(), now_us) {
            Ok(placed) => placed,
            Err(refusal) => return self.camera.refused(&refusal, detection),
        };
        let Some(frame) = frame else { return };
        let g = placed.geolocation;
        let global = frame.to_global(g.position);
        let (Some(lat_e7), Some(lon_e7)) = (to_e7(global.lat_deg), to_e7(global.lon_deg)) else {
            let refusal = camera::Refusal::Geometry(crate::camera::GeolocationError::NotFinite);
            return self.camera.refused(&refusal, detection);
        };
        self.camera
            .placed
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        log::info!(
            target: "sarpilot::reports",
            REPORT_SOURCE = "ipc",
            DETECTION_EAST_M = g.position.x,
            DETECTION_NORTH_M = g.position.y,
            DETECTION_SIGMA_M = g.sigma_m,
            DETECTION_SIGMA_CROSS_M = g.sigma_cross_m;
            "image detection {} of detector {} ({}, confidence {:.2}) placed at ({:.1}, {:.1}) m \
             from home, 1-sigma {:.1} m along the line of sight and {:.1} m across; {:.0} m \
             away, {:.0} deg below the horizon, seen from ({:.1}, {:.1}) m, {:.1} m up, frame \
             {:.0} ms old{}",
            detection.sequence,
            detection.detector_id,
            class::name(detection.class_id),
            detection.confidence,
            g.position.x,
            g.position.y,
            g.sigma_m,
            g.sigma_cross_m,
            g.range_m,
            g.depression_deg,
            placed.pose.position.x,
            placed.pose.position.y,
            placed.pose.height_m,
            placed.age_s * 1e3,
            if placed.by_gimbal { ", by the gimbal" } else { "" }
        );
        let age_us = (placed.age_s * 1e6) as u64;
        let placed_detection = Detection {
            time_usec: utc_now_us().saturating_sub(age_us),
            detector_id: detection.detector_id,
            sequence: detection.sequence,
            lat_e7,
            lon_e7,
            confidence: detection.confidence,
            reserved: 0,
        };
        let _ = self.gate.candidate(
            &placed_detection,
            Source::Ipc,
            Some(g.sigma_m),
            detection.class_id,
        );
    }

    fn status(&self) -> SearchStatus {
        self.status.borrow().search
    }
}

/// An input task that panics or is cancelled is an internal fault: the mission returns home.
/// One that returns has ended by design (the signal task after a shutdown) or said why.
async fn supervise(mut tasks: tokio::task::JoinSet<()>, events: mpsc::UnboundedSender<Event>) {
    while let Some(ended) = tasks.join_next().await {
        let reason = match ended {
            Err(e) if e.is_panic() => format!("an input task panicked: {e}"),
            Err(e) => format!("an input task was cancelled: {e}"),
            // The signal task ends by design after forwarding a shutdown.
            Ok(()) => continue,
        };
        log::error!("{reason}");
        if events.send(Event::Fault(reason)).is_err() {
            return;
        }
    }
}

/// SIGHUP: reread the file; apply the failsafe limits and the log level, which are safe to
/// change in flight. A bad file is rejected whole, with the reason logged.
async fn reload_on_hangup(path: std::path::PathBuf, events: mpsc::UnboundedSender<Event>) {
    use tokio::signal::unix::{SignalKind, signal};
    let Ok(mut hangup) = signal(SignalKind::hangup()) else {
        log::error!("cannot listen for SIGHUP");
        return;
    };
    while hangup.recv().await.is_some() {
        // Read and checked off the runtime's two workers, which the setpoint stream shares.
        let file = path.clone();
        let loaded = tokio::task::spawn_blocking(move || DaemonConfig::load(Some(&file)))
            .await
            .map_err(|e| anyhow::anyhow!("the reader failed: {e}"))
            .and_then(|loaded| loaded.map_err(anyhow::Error::from));
        match loaded {
            Ok(config) => {
                crate::logging::set_level(&config.log);
                log::info!(
                    "SIGHUP: reloaded {} (failsafe limits, log level)",
                    path.display()
                );
                if events.send(Event::FailsafeLimits(config.failsafe)).is_err() {
                    return;
                }
            }
            Err(e) => log::error!(
                "SIGHUP: {} rejected, keeping the running configuration: {e}",
                path.display()
            ),
        }
    }
}

async fn forward_vehicle_state(link: VehicleLink, events: mpsc::UnboundedSender<Event>) {
    let mut state = link.state();
    loop {
        if state.changed().await.is_err() {
            return;
        }
        let view = {
            let s = state.borrow_and_update();
            if s.system_id.is_none() {
                continue;
            }
            view_of(&s, link.now_s())
        };
        if events.send(Event::Vehicle(view)).is_err() {
            return;
        }
    }
}

async fn forward_link_status(link: VehicleLink, events: mpsc::UnboundedSender<Event>) {
    let mut status = link.status();
    // The link may be up before this task first runs: start from the current status.
    status.mark_changed();
    loop {
        if status.changed().await.is_err() {
            return;
        }
        let event = match *status.borrow_and_update() {
            LinkStatus::Up => Event::LinkUp,
            LinkStatus::Lost => Event::LinkLost,
            LinkStatus::Waiting => continue,
        };
        if events.send(event).is_err() {
            return;
        }
    }
}

/// Each time the autopilot link comes up (the autopilot may have been reconfigured, or
/// replaced, while it was down), reads something of the autopilot's with `read` and tells the
/// mission what it says; `None` tells nothing.
async fn on_each_link_up<F, Fut>(link: VehicleLink, events: mpsc::UnboundedSender<Event>, read: F)
where
    F: Fn(VehicleLink, crate::vehicle::Flavour) -> Fut,
    Fut: std::future::Future<Output = Option<Event>>,
{
    let mut status = link.status();
    status.mark_changed();
    loop {
        if status.changed().await.is_err() {
            return;
        }
        if *status.borrow_and_update() != LinkStatus::Up {
            continue;
        }
        let Some(flavour) = link.snapshot().flavour else {
            continue;
        };
        if let Some(event) = read(link.clone(), flavour).await
            && events.send(event).is_err()
        {
            return;
        }
    }
}

/// How the autopilot flies home, from its parameters; in a fleet of several layers, after
/// setting its return altitude to this drone's layer (`return_altitude`), again at every
/// link-up (the autopilot may have been rebooted or reconfigured meanwhile).
async fn read_return_profile(
    link: VehicleLink,
    flavour: crate::vehicle::Flavour,
    return_altitude: Option<f64>,
) -> Option<Event> {
    if let Some(metres) = return_altitude {
        match return_parameters::set_return_altitude(&link, flavour, metres).await {
            Ok(()) => log::info!(
                "the autopilot's return altitude set to this drone's layer, {metres:.0} m ({})",
                return_parameters::return_altitude_setting(flavour, metres).0
            ),
            Err(e) => log::warn!(
                "could not set the autopilot's return altitude to this drone's layer \
                 ({metres:.0} m): {e}; its own return (a failsafe) may fly home in another \
                 drone's layer"
            ),
        }
    }
    match return_parameters::read_profile(&link, flavour).await {
        Ok(profile) => Some(Event::ReturnProfile(profile)),
        Err(e) => {
            log::warn!(
                "could not read the autopilot's return parameters ({e}): the battery failsafe \
                 assumes the slowest default return"
            );
            None
        }
    }
}

/// What the autopilot does if the daemon dies (the mission warns, tells the ground and holds
/// an automatic start on a setting that would not bring the drone home).
async fn read_companion_loss(link: VehicleLink, flavour: crate::vehicle::Flavour) -> Option<Event> {
    let verdict = match crate::vehicle::companion_loss::read(&link, flavour).await {
        Ok(verdict) => verdict,
        Err(e) => crate::mission::CompanionLoss::stays_out(
            format!(
                "could not read the autopilot's companion-loss parameters ({e}): nothing \
                 says it would come home if sarpilot dies"
            ),
            "check its parameters",
        ),
    };
    Some(Event::CompanionLoss(verdict))
}

/// The on-board operator's signals: SIGUSR1 aborts the search (return home), SIGUSR2
/// resumes after a link loss (`systemctl kill -s SIGUSR1 sarpilot`).
async fn forward_operator_signals(events: mpsc::UnboundedSender<Event>) {
    use crate::mission::OperatorCommand;
    use tokio::signal::unix::{SignalKind, signal};
    let (Ok(mut abort), Ok(mut resume)) = (
        signal(SignalKind::user_defined1()),
        signal(SignalKind::user_defined2()),
    ) else {
        log::error!("cannot listen for SIGUSR1/SIGUSR2");
        return;
    };
    loop {
        let command = tokio::select! {
            Some(()) = abort.recv() => OperatorCommand::Abort,
            Some(()) = resume.recv() => OperatorCommand::Resume,
            else => return,
        };
        log::warn!("operator {command:?} (signal)");
        if events.send(Event::Operator(command)).is_err() {
            return;
        }
    }
}

async fn forward_signals(events: mpsc::UnboundedSender<Event>, hold: bool) {
    use tokio::signal::unix::{SignalKind, signal};
    let (Ok(mut term), Ok(mut int)) = (
        signal(SignalKind::terminate()),
        signal(SignalKind::interrupt()),
    ) else {
        log::error!("cannot listen for SIGTERM/SIGINT");
        return;
    };
    tokio::select! {
        _ = term.recv() => log::info!("SIGTERM"),
        _ = int.recv() => log::info!("SIGINT"),
    }
    let _ = events.send(Event::Shutdown { hold });
}
