//! The built-in simulated autopilot (`sarpilot vehicle-sim`): a MAVLink endpoint that behaves
//! like PX4 or ArduPilot copter, for the demo and the tests. It stands in for the Pixhawk and
//! nothing else: the daemon talks to it exactly as to a real one.

pub mod fence;
mod modes;
pub mod parameters;
mod vehicle;

pub use modes::{Autopilot, ModeBehaviour, copter, px4};
pub use vehicle::{SimVehicle, VehicleParams};

use log::{debug, info};
use mavlink::{AsyncMavConnection, MavHeader};
use sarpilot_core::geo::{LatLon, LocalFrame, Vec2};
use sarpilot_mavlink::dialect::*;
use sarpilot_mavlink::vehicle::{AUTOPILOT_COMPONENT_ID, Message};
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::task::JoinHandle;

#[derive(Debug, Clone)]
pub struct SitlConfig {
    /// Where to listen, e.g. `udpin:127.0.0.1:14540` (PX4's offboard port).
    pub listen: String,
    pub autopilot: Autopilot,
    /// Home on WGS84. The EKF origin is `params.home_ned` away from it.
    pub home: LatLon,
    /// Simulated seconds per wall-clock second.
    pub speedup: f64,
    pub system_id: u8,
    pub params: VehicleParams,
    /// A telemetry port for a ground station (`udpin:...`), routed to and from the companion
    /// computer as ArduPilot routes, and PX4 with MAV_x_FORWARD.
    pub telemetry: Option<String>,
    /// Message ids this firmware does not stream even when asked (an older build).
    pub unsupported_messages: Vec<u32>,
    /// Things that happen to the vehicle at set simulated times since start.
    pub script: Vec<(f64, Happening)>,
    /// A flight track written here, as a real autopilot's log keeps one: one CSV line every
    /// [`TRACK_PERIOD_S`] of simulated time.
    pub track: Option<std::path::PathBuf>,
}

/// Simulated seconds between two lines of the flight track.
pub const TRACK_PERIOD_S: f64 = 0.2;

/// What can happen to a vehicle in flight, besides the companion's commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Happening {
    /// The pilot flips the mode switch to a stick-flown mode (sticks centred).
    PilotTakesOver,
    /// The pilot flips it back to OFFBOARD / GUIDED.
    PilotGivesBack,
    /// The autopilot reboots: silent for a moment, then on the ground, disarmed, boot mode,
    /// stream rates back to their defaults.
    Reboot,
    /// The estimator loses its position (a GPS and flow failure): LOCAL_POSITION_NED and
    /// GLOBAL_POSITION_INT stop, everything else goes on.
    PositionLost,
}

/// A field near Zurich, PX4 SITL's default home.
pub const DEFAULT_HOME: LatLon = LatLon {
    lat_deg: 47.397_742,
    lon_deg: 8.545_594,
};

impl SitlConfig {
    pub fn new(listen: impl Into<String>, autopilot: Autopilot) -> Self {
        Self {
            listen: listen.into(),
            autopilot,
            home: DEFAULT_HOME,
            speedup: 1.0,
            system_id: 1,
            params: VehicleParams {
                home_alt_m: 488.0,
                ..VehicleParams::new(autopilot)
            },
            telemetry: None,
            unsupported_messages: Vec::new(),
            script: Vec::new(),
            track: None,
        }
    }
}

/// Physics step in simulated seconds.
const PHYSICS_DT_S: f64 = 0.02;
/// The physics loop ticks at most this often in wall time: faster than real time, each step
/// covers more simulated time instead (a point mass integrates fine at 50 ms), so a fast demo
/// does not spin a core.
const FASTEST_TICK_S: f64 = 0.001;

/// Message ids the simulated autopilot can send.
mod id {
    pub const HEARTBEAT: u32 = 0;
    pub const SYS_STATUS: u32 = 1;
    pub const GPS_RAW_INT: u32 = 24;
    pub const ATTITUDE: u32 = 30;
    pub const LOCAL_POSITION_NED: u32 = 32;
    pub const GLOBAL_POSITION_INT: u32 = 33;
    pub const BATTERY_STATUS: u32 = 147;
    pub const AUTOPILOT_VERSION: u32 = 148;
    pub const MISSION_CURRENT: u32 = 42;
    pub const HOME_POSITION: u32 = 242;
    pub const EXTENDED_SYS_STATE: u32 = 245;
}

/// Telemetry a freshly booted autopilot sends unasked, periods in simulated seconds. PX4's
/// onboard link streams a set; ArduPilot's stream rates (SRn_* / MAVn_*) default to 0, so
/// it sends its heartbeat and nothing else until asked.
fn boot_periods(autopilot: Autopilot) -> HashMap<u32, Option<f64>> {
    let px4: &[(u32, f64)] = &[
        (id::HEARTBEAT, 1.0),
        (id::LOCAL_POSITION_NED, 1.0 / 30.0),
        (id::GLOBAL_POSITION_INT, 1.0 / 10.0),
        (id::SYS_STATUS, 1.0),
        (id::HOME_POSITION, 2.0),
        (id::EXTENDED_SYS_STATE, 1.0),
        (id::GPS_RAW_INT, 1.0),
        // MavlinkMissionManager::send(), at 1 Hz on every link.
        (id::MISSION_CURRENT, 1.0),
    ];
    let ardupilot: &[(u32, f64)] = &[(id::HEARTBEAT, 1.0)];
    let set = match autopilot {
        Autopilot::Px4 => px4,
        Autopilot::ArduCopter => ardupilot,
    };
    set.iter().map(|&(id, p)| (id, Some(p))).collect()
}

/// What SET_MESSAGE_INTERVAL can turn on.
const STREAMABLE: [u32; 10] = [
    id::HEARTBEAT,
    id::SYS_STATUS,
    id::GPS_RAW_INT,
    id::ATTITUDE,
    id::LOCAL_POSITION_NED,
    id::GLOBAL_POSITION_INT,
    id::BATTERY_STATUS,
    id::HOME_POSITION,
    id::EXTENDED_SYS_STATE,
    id::MISSION_CURRENT,
];

/// Wall seconds a rebooting autopilot is silent.
const REBOOT_SILENCE_S: f64 = 1.5;

struct Shared {
    vehicle: SimVehicle,
    /// Period per message id; `None` = disabled.
    periods: HashMap<u32, Option<f64>>,
    next_due: HashMap<u32, f64>,
    /// One-off messages asked for with REQUEST_MESSAGE.
    requested: Vec<u32>,
    /// Counts for tests.
    setpoints_received: u64,
    /// Simulated seconds since start, across reboots.
    clock_s: f64,
    script: Vec<(f64, Happening)>,
    /// Rebooting: silent until this wall time.
    silent_until: f64,
    /// Wall time, for the knobs that act from outside the loops.
    wall_s: f64,
    /// No position estimate to send (`Happening::PositionLost`).
    position_lost: bool,
    /// The geofence and its mission protocol, kept across reboots as in the autopilot's storage.
    fence: fence::FenceServer,
}

impl Shared {
    fn happen(&mut self, happening: Happening, wall_s: f64, autopilot: Autopilot) {
        info!("vehicle-sim: {happening:?}");
        match happening {
            Happening::PilotTakesOver => self.vehicle.pilot_takes_over(),
            Happening::PilotGivesBack => {
                self.vehicle.pilot_gives_back(wall_s);
            }
            Happening::PositionLost => self.position_lost = true,
            Happening::Reboot => {
                self.position_lost = false;
                self.vehicle = self.vehicle.rebooted();
                self.periods = boot_periods(autopilot);
                self.next_due.clear();
                self.requested.clear();
                self.fence.reboot();
                self.silent_until = wall_s + REBOOT_SILENCE_S;
            }
        }
    }
}

/// A running simulated autopilot.
pub struct Sitl {
    shared: Arc<Mutex<Shared>>,
    silent: Arc<AtomicBool>,
    tasks: Vec<JoinHandle<()>>,
}

impl Drop for Sitl {
    fn drop(&mut self) {
        for task in &self.tasks {
            task.abort();
        }
    }
}

impl Sitl {
    /// Opens the endpoint and starts simulating.
    pub async fn start(config: SitlConfig) -> std::io::Result<Self> {
        let mut connection = mavlink::connect_async::<Message>(&config.listen).await?;
        connection.set_protocol_version(mavlink::MavlinkVersion::V2);
        connection.set_allow_recv_any_version(true);
        let connection = Arc::new(connection);
        let mut script = config.script.clone();
        script.sort_by(|a, b| b.0.total_cmp(&a.0));
        let shared = Arc::new(Mutex::new(Shared {
            vehicle: SimVehicle::new(config.params.clone()),
            periods: boot_periods(config.autopilot),
            next_due: HashMap::new(),
            requested: Vec::new(),
            setpoints_received: 0,
            clock_s: 0.0,
            script,
            silent_until: 0.0,
            wall_s: 0.0,
            position_lost: false,
            fence: fence::FenceServer::new(config.autopilot, config.system_id),
        }));
        let silent = Arc::new(AtomicBool::new(false));
        let started = Instant::now();
        let config = Arc::new(config);
        info!(
            "vehicle-sim ({:?}) listening on {}, speed-up {}",
            config.autopilot, config.listen, config.speedup
        );
        let telemetry = match &config.telemetry {
            Some(url) => {
                let mut port = mavlink::connect_async::<Message>(url).await?;
                port.set_protocol_version(mavlink::MavlinkVersion::V2);
                port.set_allow_recv_any_version(true);
                info!("vehicle-sim telemetry port on {url}, routed to the companion");
                Some(Arc::new(port))
            }
            None => None,
        };
        let mut tasks = Vec::new();
        if let Some(port) = &telemetry {
            tasks.push(tokio::spawn(route_from_ground(
                port.clone(),
                connection.clone(),
                shared.clone(),
                config.clone(),
                started,
            )));
        }
        tasks.extend([
            tokio::spawn(receive_loop(
                connection.clone(),
                telemetry.clone(),
                shared.clone(),
                silent.clone(),
                config.clone(),
                started,
            )),
            tokio::spawn(physics_loop(
                connection,
                telemetry,
                shared.clone(),
                silent.clone(),
                config,
                started,
            )),
        ]);
        Ok(Self {
            shared,
            silent,
            tasks,
        })
    }

    /// Stops answering and sending, as if the radio were unplugged (for link-loss tests).
    pub fn set_silent(&self, silent: bool) {
        self.silent.store(silent, Ordering::Relaxed);
    }

    /// A copy of the simulated vehicle.
    pub fn vehicle(&self) -> Option<SimVehicle> {
        self.shared.lock().ok().map(|s| s.vehicle.clone())
    }

    /// The simulated clock, seconds since start (across reboots), to read from elsewhere.
    pub fn clock(&self) -> Arc<dyn Fn() -> f64 + Send + Sync> {
        let shared = self.shared.clone();
        Arc::new(move || shared.lock().map_or(0.0, |s| s.clock_s))
    }

    /// Something happens to the vehicle now (see `SitlConfig::script` for later).
    pub fn happen(&self, happening: Happening) {
        if let Ok(mut s) = self.shared.lock() {
            let wall_s = s.wall_s;
            let autopilot = s.vehicle.params.autopilot;
            s.happen(happening, wall_s, autopilot);
        }
    }

    /// The fence the autopilot holds, and the plan id it publishes for it (0: none).
    pub fn fence(&self) -> (Vec<fence::StoredItem>, u32) {
        self.shared.lock().map_or((Vec::new(), 0), |s| {
            (s.fence.items().to_vec(), s.fence.plan_id())
        })
    }

    pub fn setpoints_received(&self) -> u64 {
        self.shared.lock().map_or(0, |s| s.setpoints_received)
    }

    /// Runs until the tasks end (they do not, unless aborted).
    pub async fn run_forever(mut self) {
        for task in self.tasks.drain(..) {
            let _ = task.await;
        }
    }
}

fn header(config: &SitlConfig) -> MavHeader {
    MavHeader {
        system_id: config.system_id.into(),
        component_id: AUTOPILOT_COMPONENT_ID,
        sequence: 0,
    }
}

/// Frames from the ground station go to the companion computer unchanged (signatures too),
/// if the autopilot knows their message id: it needs the CRC extra to accept a frame. The
/// fence's mission protocol addressed to the autopilot is answered on the ground port. A
/// command to the autopilot itself (a mode, a return, a landing) is carried out and answered
/// on the ground port alone: neither autopilot routes a message addressed to itself, and
/// both send the COMMAND_ACK only where its target was heard (PX4 `forward_message` and its
/// command-ACK stream, ArduPilot `MAVLink_routing`). A SET_MODE is carried out and passed on
/// as well: it names no component, so both forward it to every link that reaches the system
/// (the companion shares it).
async fn route_from_ground(
    ground: Arc<mavlink::AsyncConnection<Message>>,
    companion: Arc<mavlink::AsyncConnection<Message>>,
    shared: Arc<Mutex<Shared>>,
    config: Arc<SitlConfig>,
    started: Instant,
) {
    let (autopilot, own_system) = (config.autopilot, config.system_id);
    loop {
        match ground.recv_raw().await {
            Ok(raw) => {
                let sender = (raw.system_id() as u8, raw.component_id());
                let parsed = <Message as mavlink::Message>::parse(
                    raw.version(),
                    raw.message_id(),
                    raw.payload(),
                );
                let mut pass_on = true;
                if let Ok(message) = parsed {
                    let wall_s = started.elapsed().as_secs_f64();
                    let from = fence::Peer {
                        system: sender.0,
                        component: sender.1,
                    };
                    let replies = shared.lock().map_or_else(
                        |_| Vec::new(),
                        |mut s| {
                            s.fence
                                .handle(fence::Channel::Ground, from, &message, wall_s)
                        },
                    );
                    send_replies(&companion, Some(&ground), &config, replies).await;
                    pass_on = carry_out(
                        &message, sender, &ground, &companion, &shared, &config, wall_s,
                    )
                    .await;
                }
                if pass_on
                    && autopilot.knows_message(raw.message_id())
                    && autopilot.routes_sender(sender.0, sender.1, own_system)
                {
                    let _ = companion.send_raw(&raw).await;
                }
            }
            Err(_) => tokio::time::sleep(Duration::from_millis(50)).await,
        }
    }
}

/// A ground station's mode command to the autopilot, carried out as the autopilot would.
/// Returns whether the frame is passed on to the companion: a COMMAND_LONG addressed to the
/// autopilot is not (and its COMMAND_ACK goes to the ground port alone), a SET_MODE is.
// SET_MODE is deprecated, and ground stations send it still (MAVProxy's `mode`).
#[allow(deprecated)]
async fn carry_out(
    message: &Message,
    sender: (u8, u8),
    ground: &mavlink::AsyncConnection<Message>,
    companion: &mavlink::AsyncConnection<Message>,
    shared: &Mutex<Shared>,
    config: &SitlConfig,
    wall_s: f64,
) -> bool {
    let (pass_on, ack, notices) = match message {
        Message::COMMAND_LONG(c)
            if c.target_system == config.system_id
                && c.target_component == AUTOPILOT_COMPONENT_ID =>
        {
            let params = [
                c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
            ];
            let Ok(mut s) = shared.lock() else {
                return false;
            };
            let result = s.vehicle.command(c.command, params, wall_s);
            let ack = Message::COMMAND_ACK(COMMAND_ACK_DATA {
                command: c.command,
                result,
                target_system: sender.0,
                target_component: sender.1,
                ..Default::default()
            });
            (false, Some(ack), s.vehicle.notices.drain(..).collect())
        }
        Message::SET_MODE(m) if m.target_system == config.system_id => {
            let Ok(mut s) = shared.lock() else {
                return true;
            };
            s.vehicle.set_mode_from_ground(m.custom_mode, wall_s);
            (true, None, s.vehicle.notices.drain(..).collect::<Vec<_>>())
        }
        _ => return true,
    };
    if let Some(ack) = ack {
        let _ = ground.send(&header(config), &ack).await;
    }
    // Both autopilots send their STATUSTEXTs to every link.
    for notice in notices {
        let text = statustext(notice);
        let _ = ground.send(&header(config), &text).await;
        let _ = companion.send(&header(config), &text).await;
    }
    pass_on
}

/// Sends the fence protocol's replies out of the port each is for.
async fn send_replies(
    companion: &mavlink::AsyncConnection<Message>,
    ground: Option<&mavlink::AsyncConnection<Message>>,
    config: &SitlConfig,
    replies: Vec<fence::Reply>,
) {
    for reply in replies {
        let port = match reply.channel {
            fence::Channel::Companion => Some(companion),
            fence::Channel::Ground => ground,
        };
        if let Some(port) = port {
            let _ = port.send(&header(config), &reply.message).await;
        }
    }
}

async fn receive_loop(
    connection: Arc<mavlink::AsyncConnection<Message>>,
    telemetry: Option<Arc<mavlink::AsyncConnection<Message>>>,
    shared: Arc<Mutex<Shared>>,
    silent: Arc<AtomicBool>,
    config: Arc<SitlConfig>,
    started: Instant,
) {
    loop {
        let Ok(raw) = connection.recv_raw().await else {
            // A socket error on a listening UDP socket: keep serving.
            tokio::time::sleep(Duration::from_millis(50)).await;
            continue;
        };
        let Ok(frame) = sarpilot_mavlink::vehicle::Frame::decode(raw) else {
            continue;
        };
        // What the companion sends for others (status, ACKs to the ground) goes out of the
        // telemetry port as it came; what it sends us (setpoints, commands) does not.
        if let Some(port) = &telemetry
            && mavlink::Message::target_component_id(&frame.message) != Some(AUTOPILOT_COMPONENT_ID)
            && config.autopilot.knows_message(frame.raw.message_id())
        {
            let _ = port.send_raw(&frame.raw).await;
        }
        let sarpilot_mavlink::vehicle::Frame {
            header: from,
            message,
            ..
        } = frame;
        let wall_s = started.elapsed().as_secs_f64();
        let rebooting = shared.lock().map_or(true, |s| wall_s < s.silent_until);
        if silent.load(Ordering::Relaxed) || rebooting {
            continue;
        }
        let ours = |target: u8| target == 0 || target == config.system_id;
        let mut replies = Vec::new();
        let fence_replies = shared.lock().map_or_else(
            |_| Vec::new(),
            |mut s| {
                let peer = fence::Peer {
                    system: u8::try_from(from.system_id).unwrap_or(0),
                    component: from.component_id,
                };
                s.fence
                    .handle(fence::Channel::Companion, peer, &message, wall_s)
            },
        );
        send_replies(&connection, telemetry.as_deref(), &config, fence_replies).await;
        match message {
            Message::COMMAND_LONG(c) if ours(c.target_system) => {
                let params = [
                    c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
                ];
                let Ok(mut s) = shared.lock() else { return };
                let result = match c.command {
                    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => set_interval(&mut s, params, &config),
                    MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                        let id = params[0] as u32;
                        if id == id::AUTOPILOT_VERSION || STREAMABLE.contains(&id) {
                            s.requested.push(id);
                            MavResult::MAV_RESULT_ACCEPTED
                        } else {
                            MavResult::MAV_RESULT_UNSUPPORTED
                        }
                    }
                    command => s.vehicle.command(command, params, wall_s),
                };
                debug!(
                    "command {:?} from {} -> {result:?}",
                    c.command, from.system_id
                );
                // Addressed to the sender, as PX4 and ArduPilot do.
                replies.push(Message::COMMAND_ACK(COMMAND_ACK_DATA {
                    command: c.command,
                    result,
                    target_system: u8::try_from(from.system_id).unwrap_or(0),
                    target_component: from.component_id,
                    ..Default::default()
                }));
                replies.extend(s.vehicle.notices.drain(..).map(statustext));
            }
            Message::PARAM_REQUEST_READ(r) if ours(r.target_system) => {
                let Ok(s) = shared.lock() else { return };
                let parameters = &s.vehicle.params.parameters;
                // An unknown name gets no answer (ArduPilot; PX4 before PARAM_ERROR).
                if let Some(found) = parameters.lookup(r.param_id.to_str().ok(), r.param_index) {
                    replies.push(param_value(found, parameters.count()));
                }
            }
            Message::PARAM_SET(p) if ours(p.target_system) => {
                let Ok(mut s) = shared.lock() else { return };
                let name = p.param_id.to_str().unwrap_or_default().to_string();
                if let Err(e) = s.vehicle.params.parameters.set(&name, p.param_value) {
                    debug!("PARAM_SET refused: {e}");
                }
                // Both answer a PARAM_SET with the value now held.
                let parameters = &s.vehicle.params.parameters;
                if let Some(found) = parameters.lookup(Some(&name), -1) {
                    replies.push(param_value(found, parameters.count()));
                }
            }
            Message::SET_POSITION_TARGET_LOCAL_NED(sp) if ours(sp.target_system) => {
                if sp.coordinate_frame == MavFrame::MAV_FRAME_LOCAL_NED
                    && let Ok(mut s) = shared.lock()
                {
                    s.setpoints_received += 1;
                    // The velocity counts unless the type mask says to ignore it.
                    let velocity = if sp
                        .type_mask
                        .intersects(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE)
                    {
                        [0.0; 2]
                    } else {
                        [sp.vx.into(), sp.vy.into()]
                    };
                    s.vehicle
                        .setpoint([sp.x.into(), sp.y.into(), sp.z.into()], velocity, wall_s);
                }
            }
            _ => {}
        }
        for reply in replies {
            let _ = connection.send(&header(&config), &reply).await;
        }
    }
}

fn param_value((index, name, value): (u16, &str, f32), count: u16) -> Message {
    Message::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: value,
        param_count: count,
        param_index: index,
        param_id: name.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

fn set_interval(s: &mut Shared, params: [f32; 7], config: &SitlConfig) -> MavResult {
    let id = params[0] as u32;
    if !STREAMABLE.contains(&id) || config.unsupported_messages.contains(&id) {
        return MavResult::MAV_RESULT_UNSUPPORTED;
    }
    let interval_us = params[1];
    let period = if interval_us < 0.0 {
        None
    } else if interval_us == 0.0 {
        boot_periods(config.autopilot).get(&id).copied().flatten()
    } else {
        Some(f64::from(interval_us) / 1e6)
    };
    s.periods.insert(id, period);
    s.next_due.remove(&id);
    MavResult::MAV_RESULT_ACCEPTED
}

async fn physics_loop(
    connection: Arc<mavlink::AsyncConnection<Message>>,
    telemetry_port: Option<Arc<mavlink::AsyncConnection<Message>>>,
    shared: Arc<Mutex<Shared>>,
    silent: Arc<AtomicBool>,
    config: Arc<SitlConfig>,
    started: Instant,
) {
    let speedup = config.speedup.clamp(0.01, 1000.0);
    let dt = PHYSICS_DT_S.max(FASTEST_TICK_S * speedup);
    let mut tick = tokio::time::interval(Duration::from_secs_f64(dt / speedup));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // The EKF origin on WGS84: home less home's offset in the EKF frame.
    let [home_n, home_e] = config.params.home_ned;
    let origin = LocalFrame::new(config.home).to_global(Vec2::new(-home_e, -home_n));
    let frame = LocalFrame::new(origin);
    let mut track = config.track.as_deref().and_then(FlightTrack::create);
    loop {
        tick.tick().await;
        let wall_s = started.elapsed().as_secs_f64();
        let mut outgoing = Vec::new();
        let fence_replies;
        let rebooting;
        {
            let Ok(mut s) = shared.lock() else { return };
            s.wall_s = wall_s;
            s.clock_s += dt;
            while s.script.last().is_some_and(|(at, _)| *at <= s.clock_s) {
                if let Some((_, happening)) = s.script.pop() {
                    s.happen(happening, wall_s, config.autopilot);
                }
            }
            rebooting = wall_s < s.silent_until;
            if rebooting {
                // Powered off: no time passes for it, nothing is sent.
                continue;
            }
            s.vehicle.step(dt, wall_s);
            let now = s.vehicle.time_s;
            if let Some(track) = track.as_mut() {
                track.record(&s.vehicle);
            }
            let mut due = std::mem::take(&mut s.requested);
            let periods: Vec<(u32, f64)> = s
                .periods
                .iter()
                .filter_map(|(id, p)| p.map(|p| (*id, p)))
                .collect();
            for (id, period) in periods {
                let next = s.next_due.entry(id).or_insert(now);
                if now + 1e-9 >= *next {
                    *next += period;
                    if *next < now {
                        *next = now + period;
                    }
                    due.push(id);
                }
            }
            fence_replies = s.fence.poll(wall_s);
            let position_ids = [id::LOCAL_POSITION_NED, id::GLOBAL_POSITION_INT];
            for id in due {
                if s.position_lost && position_ids.contains(&id) {
                    continue;
                }
                if id == id::MISSION_CURRENT {
                    outgoing.push(s.fence.mission_current());
                } else if let Some(message) = telemetry(id, &s.vehicle, &config, &frame) {
                    outgoing.push(message);
                }
            }
            outgoing.extend(s.vehicle.notices.drain(..).map(statustext));
        }
        if silent.load(Ordering::Relaxed) || rebooting {
            continue;
        }
        for message in outgoing {
            let _ = connection.send(&header(&config), &message).await;
        }
        send_replies(
            &connection,
            telemetry_port.as_deref(),
            &config,
            fence_replies,
        )
        .await;
    }
}

/// The vehicle's track as a CSV file: `time_s,north_m,east_m,up_m,armed,unix_s`, positions from
/// home. Written a line at a time, unbuffered, so that a killed simulator leaves it whole.
struct FlightTrack {
    file: std::fs::File,
    next_s: f64,
}

impl FlightTrack {
    fn create(path: &std::path::Path) -> Option<Self> {
        use std::io::Write;
        let mut file = match std::fs::File::create(path) {
            Ok(file) => file,
            Err(error) => {
                log::warn!("flight track {}: {error}; not recorded", path.display());
                return None;
            }
        };
        // unix_s: the wall clock, on which the tracks of several simulators line up (each
        // one's simulated time lags by its own amount on a loaded machine).
        writeln!(file, "time_s,north_m,east_m,up_m,armed,unix_s").ok()?;
        Some(Self { file, next_s: 0.0 })
    }

    fn record(&mut self, vehicle: &SimVehicle) {
        use std::io::Write;
        if vehicle.time_s + 1e-9 < self.next_s {
            return;
        }
        self.next_s = vehicle.time_s + TRACK_PERIOD_S;
        let [n, e, d] = vehicle.position_ned();
        let [home_n, home_e, _] = vehicle.home_ned();
        let unix_s = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        let line = format!(
            "{:.2},{:.2},{:.2},{:.2},{},{unix_s:.3}",
            vehicle.time_s,
            n - home_n,
            e - home_e,
            -d,
            u8::from(vehicle.armed)
        );
        // A full disk ends the track, not the simulation.
        if writeln!(self.file, "{line}").is_err() {
            self.next_s = f64::INFINITY;
        }
    }
}

fn statustext(text: String) -> Message {
    Message::STATUSTEXT(STATUSTEXT_DATA {
        severity: MavSeverity::MAV_SEVERITY_INFO,
        text: text.as_str().into(),
        ..Default::default()
    })
}

fn telemetry(
    message_id: u32,
    v: &SimVehicle,
    config: &SitlConfig,
    frame: &LocalFrame,
) -> Option<Message> {
    let time_boot_ms = (v.time_s * 1000.0) as u32;
    let [n, e, d] = v.position_ned();
    let [vn, ve, vd] = v.velocity_ned();
    let [hn, he, hd] = v.home_ned();
    Some(match message_id {
        id::HEARTBEAT => {
            let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
            if v.armed {
                base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            }
            Message::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: v.custom_mode,
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                autopilot: config.autopilot.mav_autopilot(),
                base_mode,
                system_status: if v.armed {
                    MavState::MAV_STATE_ACTIVE
                } else {
                    MavState::MAV_STATE_STANDBY
                },
                mavlink_version: 3,
            })
        }
        // Both need the EKF origin.
        id::LOCAL_POSITION_NED if v.ready() => {
            Message::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms,
                x: n as f32,
                y: e as f32,
                z: d as f32,
                vx: vn as f32,
                vy: ve as f32,
                vz: vd as f32,
            })
        }
        id::ATTITUDE => {
            let [roll, pitch, yaw] = v.attitude().map(|a| a as f32);
            let [rollspeed, pitchspeed, yawspeed] = v.attitude_rates().map(|r| r as f32);
            Message::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms,
                roll,
                pitch,
                yaw,
                rollspeed,
                pitchspeed,
                yawspeed,
            })
        }
        id::GLOBAL_POSITION_INT => {
            let here = frame.to_global(Vec2::new(e, n));
            Message::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                time_boot_ms,
                lat: (here.lat_deg * 1e7).round() as i32,
                lon: (here.lon_deg * 1e7).round() as i32,
                alt: ((config.params.home_alt_m - d) * 1000.0) as i32,
                relative_alt: ((hd - d) * 1000.0) as i32,
                vx: (vn * 100.0) as i16,
                vy: (ve * 100.0) as i16,
                vz: (vd * 100.0) as i16,
                hdg: u16::MAX,
            })
        }
        id::SYS_STATUS => {
            let charge = v.battery_fraction();
            // The pre-arm bit as each sets it: ArduPilot present always, enabled while
            // ARMING_CHECK is on (its default), healthy when armed or passing; PX4 only the
            // health bit, when it can arm.
            let prearm = MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
            let none = MavSysStatusSensor::empty();
            let listed = match config.autopilot {
                Autopilot::ArduCopter => prearm,
                Autopilot::Px4 => none,
            };
            Message::SYS_STATUS(SYS_STATUS_DATA {
                onboard_control_sensors_present: listed,
                onboard_control_sensors_enabled: listed,
                onboard_control_sensors_health: if v.prearm_ok() { prearm } else { none },
                voltage_battery: ((14.0 + 2.8 * charge) * 1000.0) as u16,
                current_battery: if v.armed { 1500 } else { 50 },
                battery_remaining: (charge * 100.0).round() as i8,
                ..Default::default()
            })
        }
        id::BATTERY_STATUS => Message::BATTERY_STATUS(BATTERY_STATUS_DATA {
            battery_remaining: (v.battery_fraction() * 100.0).round() as i8,
            current_consumed: -1,
            energy_consumed: -1,
            temperature: i16::MAX,
            voltages: [u16::MAX; 10],
            current_battery: -1,
            ..Default::default()
        }),
        id::AUTOPILOT_VERSION => Message::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
            capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
            ..Default::default()
        }),
        id::HOME_POSITION if v.ready() => {
            let home = frame.to_global(Vec2::new(he, hn));
            Message::HOME_POSITION(HOME_POSITION_DATA {
                latitude: (home.lat_deg * 1e7).round() as i32,
                longitude: (home.lon_deg * 1e7).round() as i32,
                altitude: (config.params.home_alt_m * 1000.0) as i32,
                x: hn as f32,
                y: he as f32,
                z: hd as f32,
                q: [1.0, 0.0, 0.0, 0.0],
                ..Default::default()
            })
        }
        id::EXTENDED_SYS_STATE if !config.unsupported_messages.contains(&message_id) => {
            Message::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: if v.on_ground() {
                    MavLandedState::MAV_LANDED_STATE_ON_GROUND
                } else if v.is_taking_off() {
                    MavLandedState::MAV_LANDED_STATE_TAKEOFF
                } else if v.is_landing() {
                    MavLandedState::MAV_LANDED_STATE_LANDING
                } else {
                    MavLandedState::MAV_LANDED_STATE_IN_AIR
                },
            })
        }
        id::GPS_RAW_INT => {
            let here = frame.to_global(Vec2::new(e, n));
            Message::GPS_RAW_INT(GPS_RAW_INT_DATA {
                time_usec: (v.time_s * 1e6) as u64,
                lat: (here.lat_deg * 1e7).round() as i32,
                lon: (here.lon_deg * 1e7).round() as i32,
                alt: ((config.params.home_alt_m - d) * 1000.0) as i32,
                eph: 80,
                epv: 120,
                vel: u16::MAX,
                cog: u16::MAX,
                fix_type: if v.ready() {
                    GpsFixType::GPS_FIX_TYPE_3D_FIX
                } else {
                    GpsFixType::GPS_FIX_TYPE_NO_FIX
                },
                satellites_visible: if v.ready() { 12 } else { 0 },
                ..Default::default()
            })
        }
        _ => return None,
    })
}
