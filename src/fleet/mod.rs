//! The fleet over Zenoh: the adapter between a mission's fleet news (`Action::Fleet`,
//! `Event::Fleet`, from `sarpilot_core::fleet`) and the Zenoh bus. Everything the drones
//! decide together is in the core; this edge converts frames, signs, checks and counts.

pub mod ground;
pub mod wire;

pub use sarpilot_core::fleet::*;

use crate::clock::utc_now_us;
use crate::daemon::Clock;
use crate::daemon::inputs::{InputGate, LogBudget};
use crate::geo::{LatLon, Vec2};
use crate::mission::Event;
use crate::planner::Grid;
use crate::report::{Source, UNKNOWN_E7};
use crate::vehicle::VehicleLink;
use anyhow::{Context as _, Result};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;
use tokio::sync::{mpsc, watch};
use wire::{Body, Checks, Envelope, Sender, WIRE_VERSION, WireError, WireReport};

/// How the drone joins a fleet. Off by default; on, signed unless `require_signing = false`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FleetConfig {
    pub enabled: bool,
    /// The fleet's name: every key expression is under `sarpilot/<name>/`.
    pub name: String,
    /// This drone's id in the fleet, 1-65535, unique.
    pub drone_id: u16,
    /// `peer`: a peer of the mesh (the radio's IP network, or loopback); `client`: of a
    /// router at the ground station (`sarpilot fleet router`, or zenohd).
    pub mode: ZenohMode,
    /// Zenoh endpoints to listen on (a peer only), e.g. `tcp/10.0.0.1:7447`.
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to (the other peers, or the router), e.g.
    /// `tcp/10.0.0.2:7447`; retried while they are away.
    pub connect: Vec<String>,
    /// Find peers by UDP multicast (on a mesh radio's network); off: only `connect`.
    pub multicast_scouting: bool,
    /// A member not heard for this long is gone: the others take over its cells.
    pub silence_timeout_s: f64,
    /// A look this old may be flown again (a moving survivor makes old looks stale).
    pub look_staleness_s: f64,
    /// This drone's status goes out this often.
    pub status_interval_s: f64,
    /// A 32-byte key (raw or hex, mode 0600; `sarpilot fleet keygen` writes one) the fleet
    /// signs its messages with (HMAC-SHA256 in the Zenoh attachment).
    pub signing_key_file: PathBuf,
    /// Refuse unsigned messages. `false` is an unsigned fleet, which anyone on its network
    /// can speak for: warned about at every start.
    pub require_signing: bool,
    /// The drone ids of the fleet; empty: any id that signs with the fleet's key. A
    /// drone's rank among them is its altitude layer, and the take-offs are sequenced by it.
    pub members: Vec<u16>,
    /// Between two drones' altitude layers: the lowest flies at `[search] altitude_m`.
    pub layer_spacing_m: f64,
    /// Between two drones' take-offs, the top layer first.
    pub take_off_stagger_s: f64,
    /// The horizontal keep-out around a drone less than a layer apart vertically: no leg is
    /// flown into it, and landings at a shared home go one at a time, the lowest first.
    pub keep_out_m: f64,
    /// A member that falls silent in the air (its daemon dead, its autopilot's failsafe
    /// flying it home) is kept out of over its home for at most this long; 0: for as long as
    /// this drone's own return would take from where it was, half as long again and 15 s.
    pub silent_return_s: f64,
    /// A message sent further than this from this drone's clock, either way, is refused: a
    /// replay from an earlier flight, or a sender whose clock is wrong.
    pub max_clock_offset_s: f64,
    /// A Zenoh configuration file (JSON5) for what sarpilot does not expose (user and
    /// password, ...); the keys above are set on top of it.
    pub zenoh_config: PathBuf,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ZenohMode {
    Peer,
    Client,
}

/// What a Zenoh session is: the drones' two modes, or the ground's router.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionRole {
    Peer,
    Client,
    Router,
}

impl From<ZenohMode> for SessionRole {
    fn from(mode: ZenohMode) -> Self {
        match mode {
            ZenohMode::Peer => SessionRole::Peer,
            ZenohMode::Client => SessionRole::Client,
        }
    }
}

impl Default for FleetConfig {
    fn default() -> Self {
        let core = FleetSettings::new(1);
        Self {
            enabled: false,
            name: "sarpilot".into(),
            drone_id: 1,
            mode: ZenohMode::Peer,
            // Nothing by default: a listen on 7447 would collide with a router on the same
            // host (a ground station that is also a test bench).
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: false,
            silence_timeout_s: core.silence_timeout_s,
            look_staleness_s: core.look_staleness_s,
            status_interval_s: core.status_interval_s,
            signing_key_file: PathBuf::new(),
            require_signing: true,
            members: Vec::new(),
            layer_spacing_m: core.layer_spacing_m,
            take_off_stagger_s: core.take_off_stagger_s,
            keep_out_m: core.keep_out_m,
            silent_return_s: core.silent_return_s,
            max_clock_offset_s: 30.0,
            zenoh_config: PathBuf::new(),
        }
    }
}

/// Observer ids a drone passes its accepted reports on under: `FLEET_OBSERVER_BASE + id`,
/// so the input gate's per-observer sequence and rate checks apply to each drone.
pub const FLEET_OBSERVER_BASE: u32 = 0xF000_0000;
/// Samples waiting to be read at most: a flood drops the oldest, memory stays bounded.
const RECEIVE_QUEUE: usize = 256;
/// Messages remembered per sender while their send time is inside the window (68 a second
/// over a 60 s window, against a few a second from a drone).
const SEEN_PER_SENDER: usize = 4096;
/// Senders remembered at most (a hostile peer could invent ids): the stalest is forgotten.
const MAX_SENDERS: usize = 1024;
/// The largest message Zenoh reassembles: a fleet message is a few hundred bytes, and a
/// larger one is dropped by Zenoh before it takes memory.
pub const ZENOH_MAX_MESSAGE: usize = 64 * 1024;
/// How far from the area a member's status may place it (its home may be far from it).
const STATUS_MARGIN_M: f64 = 10_000.0;
/// Between attempts to open a session that failed (an address in use, say).
const REOPEN_EVERY: Duration = Duration::from_secs(2);
/// How often the fleet's links are looked at, for the lost / regained log.
const LINK_CHECK_EVERY: Duration = Duration::from_millis(250);

/// A Zenoh endpoint sarpilot can use: `tcp/HOST:PORT` (the only transport built in), a
/// host name, an IPv4 address or a bracketed IPv6 one, a port 1-65535.
pub fn check_endpoint(endpoint: &str) -> Result<(), String> {
    let address = endpoint.split('#').next().unwrap_or("");
    let Some(rest) = address.strip_prefix("tcp/") else {
        return Err(format!(
            "{endpoint:?}: only tcp/HOST:PORT endpoints are built in"
        ));
    };
    let Some((host, port)) = rest.rsplit_once(':') else {
        return Err(format!("{endpoint:?}: no port (tcp/HOST:PORT)"));
    };
    match port.parse::<u16>() {
        Ok(p) if p > 0 => {}
        _ => return Err(format!("{endpoint:?}: port {port:?} is not 1-65535")),
    }
    let host_ok = if let Some(v6) = host.strip_prefix('[').and_then(|h| h.strip_suffix(']')) {
        v6.parse::<std::net::Ipv6Addr>().is_ok()
    } else {
        !host.is_empty()
            && host.len() <= 253
            && host
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'.' || b == b'-')
    };
    if !host_ok {
        return Err(format!("{endpoint:?}: {host:?} is not a host"));
    }
    Ok(())
}

/// The most drones a fleet lists: each has its own altitude layer, and 32 layers at the
/// least spacing already span 248 m.
pub const MAX_MEMBERS: usize = 32;
/// The most endpoints to listen on or connect to (a drone's radios, or its routers).
pub const MAX_ENDPOINTS: usize = 16;

impl FleetConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !wire::valid_name(&self.name) {
            return Err("fleet.name: 1-64 letters, digits, - or _".into());
        }
        if self.drone_id == 0 {
            return Err("fleet.drone_id: 1-65535".into());
        }
        for (key, v, lo, hi) in [
            (
                "fleet.silence_timeout_s",
                self.silence_timeout_s,
                0.5,
                600.0,
            ),
            ("fleet.look_staleness_s", self.look_staleness_s, 1.0, 3600.0),
            ("fleet.status_interval_s", self.status_interval_s, 0.1, 60.0),
            (
                "fleet.max_clock_offset_s",
                self.max_clock_offset_s,
                1.0,
                600.0,
            ),
            ("fleet.layer_spacing_m", self.layer_spacing_m, 8.0, 50.0),
            (
                "fleet.take_off_stagger_s",
                self.take_off_stagger_s,
                0.0,
                120.0,
            ),
            ("fleet.keep_out_m", self.keep_out_m, 5.0, 200.0),
            ("fleet.silent_return_s", self.silent_return_s, 0.0, 3600.0),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(format!("{key}: must be between {lo} and {hi}"));
            }
        }
        if self.status_interval_s * 2.0 > self.silence_timeout_s {
            return Err(
                "fleet.silence_timeout_s: must be at least twice fleet.status_interval_s".into(),
            );
        }
        if self.require_signing && self.signing_key_file.as_os_str().is_empty() {
            return Err("fleet.signing_key_file: a fleet is signed; write a key with `sarpilot fleet keygen PATH` and name it here, or set fleet.require_signing = false for an unsigned fleet"
                .into());
        }
        for (key, endpoints) in [
            ("fleet.listen", &self.listen),
            ("fleet.connect", &self.connect),
        ] {
            if endpoints.len() > MAX_ENDPOINTS {
                return Err(format!("{key}: at most {MAX_ENDPOINTS} endpoints"));
            }
            for endpoint in endpoints {
                check_endpoint(endpoint).map_err(|e| format!("{key}: {e}"))?;
            }
        }
        match self.mode {
            ZenohMode::Client if self.connect.is_empty() => {
                return Err("fleet.connect: a client needs the router's endpoint".into());
            }
            ZenohMode::Client if !self.listen.is_empty() => {
                return Err(
                    "fleet.listen: a client does not listen (its router does): leave it empty"
                        .into(),
                );
            }
            ZenohMode::Peer
                if self.listen.is_empty()
                    && self.connect.is_empty()
                    && !self.multicast_scouting =>
            {
                return Err(
                    "fleet: a peer needs fleet.listen, fleet.connect or fleet.multicast_scouting"
                        .into(),
                );
            }
            _ => {}
        }
        if self.members.len() > MAX_MEMBERS {
            return Err(format!("fleet.members: at most {MAX_MEMBERS} drones"));
        }
        if self.members.contains(&0) {
            return Err("fleet.members: drone ids are 1-65535".into());
        }
        if !self.members.is_empty() && !self.members.contains(&self.drone_id) {
            return Err("fleet.members: must include fleet.drone_id".into());
        }
        Ok(())
    }

    /// What `validate` cannot see: the key file (readable, not readable by others, 32
    /// bytes) and the Zenoh configuration file.
    pub fn check_files(&self) -> Result<(), (&'static str, String)> {
        self.key()
            .map_err(|e| ("fleet.signing_key_file", format!("{e:#}")))?;
        self.session_config()
            .map_err(|e| ("fleet.zenoh_config", format!("{e:#}")))?;
        Ok(())
    }

    /// The mission's side of it. The layer is the rank among the members (by id), or
    /// the id less one without a member list; take-offs are sequenced only with one.
    pub fn settings(&self) -> FleetSettings {
        let mut members = self.members.clone();
        members.sort_unstable();
        members.dedup();
        let (layer, layers) = match members.iter().position(|&m| m == self.drone_id) {
            Some(rank) => (rank, members.len()),
            None => {
                let rank = usize::from(self.drone_id.saturating_sub(1));
                (rank, rank + 1)
            }
        };
        FleetSettings {
            drone_id: self.drone_id,
            silence_timeout_s: self.silence_timeout_s,
            look_staleness_s: self.look_staleness_s,
            status_interval_s: self.status_interval_s,
            layer: u16::try_from(layer).unwrap_or(u16::MAX),
            layers: u16::try_from(layers).unwrap_or(u16::MAX),
            layer_spacing_m: self.layer_spacing_m,
            take_off_stagger_s: self.take_off_stagger_s,
            keep_out_m: self.keep_out_m,
            silent_return_s: self.silent_return_s,
        }
    }

    pub fn key(&self) -> Result<Option<[u8; 32]>> {
        if self.signing_key_file.as_os_str().is_empty() {
            return Ok(None);
        }
        crate::vehicle::load_key(&self.signing_key_file)
            .map(Some)
            .map_err(anyhow::Error::from)
    }

    /// The Zenoh session's configuration.
    pub fn session_config(&self) -> Result<zenoh::Config> {
        let file =
            (!self.zenoh_config.as_os_str().is_empty()).then_some(self.zenoh_config.as_path());
        let mut config = zenoh_config(
            self.mode.into(),
            &self.listen,
            &self.connect,
            self.multicast_scouting,
            file,
        )?;
        // Keep connecting to an endpoint that is not up yet (a drone still booting, a
        // router down): the session opens in the background, so this holds nothing.
        set(&mut config, "connect/timeout_ms", "-1".into())?;
        set(&mut config, "connect/exit_on_failure", "false".into())?;
        Ok(config)
    }
}

fn set(config: &mut zenoh::Config, key: &str, value: String) -> Result<()> {
    config
        .insert_json5(key, &value)
        .map_err(|e| anyhow::anyhow!("zenoh {key} = {value}: {e}"))
}

/// A Zenoh configuration from the few settings sarpilot exposes, on top of `file` (a Zenoh
/// configuration file) when given, with the limits that bound its memory.
pub fn zenoh_config(
    role: SessionRole,
    listen: &[String],
    connect: &[String],
    multicast_scouting: bool,
    file: Option<&Path>,
) -> Result<zenoh::Config> {
    let mut config = match file {
        // JSON5 only, read here: Zenoh's own file reader would also take YAML, and link a
        // YAML parser into the daemon for a format the docs do not offer.
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            zenoh::Config::from_json5(&text)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
        }
        None => zenoh::Config::default(),
    };
    let mode = match role {
        SessionRole::Peer => "peer",
        SessionRole::Client => "client",
        SessionRole::Router => "router",
    };
    set(&mut config, "mode", format!("{mode:?}"))?;
    // A file's own endpoints stand unless sarpilot's settings name some.
    if !listen.is_empty() || file.is_none() {
        set(
            &mut config,
            "listen/endpoints",
            serde_json::to_string(listen)?,
        )?;
    }
    if !connect.is_empty() || file.is_none() {
        set(
            &mut config,
            "connect/endpoints",
            serde_json::to_string(connect)?,
        )?;
    }
    set(
        &mut config,
        "scouting/multicast/enabled",
        multicast_scouting.to_string(),
    )?;
    // A listen that fails (the address in use) fails the open, which is retried.
    set(&mut config, "listen/exit_on_failure", "true".into())?;
    // Back within a second of a router's or a peer's return.
    set(
        &mut config,
        "connect/retry",
        r#"{"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2.0}"#.into(),
    )?;
    // Zenoh drops a message larger than this while reassembling it, before it takes memory.
    set(
        &mut config,
        "transport/link/rx/max_message_size",
        ZENOH_MAX_MESSAGE.to_string(),
    )?;
    Ok(config)
}

/// Writes a new fleet key: 32 random bytes in hex, mode 0600, never over an existing file.
pub fn write_key(path: &Path) -> Result<()> {
    use rand::RngCore as _;
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let mut key = [0u8; 32];
    rand::rng().fill_bytes(&mut key);
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .with_context(|| format!("{}", path.display()))?;
    writeln!(file, "{}", hex::encode(key)).with_context(|| format!("{}", path.display()))?;
    Ok(())
}

/// This boot's epoch: UTC microseconds now, or one more than the last boot's if the clock
/// went back (a computer without a real-time clock), kept in `state_dir`. A failure to keep
/// it is logged; the clock alone then names the boot.
pub fn next_epoch(state_dir: &Path) -> u64 {
    let path = state_dir.join("fleet-epoch");
    let last = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| t.trim().parse::<u64>().ok())
        .unwrap_or(0);
    let epoch = utc_now_us().max(last.saturating_add(1));
    let kept = std::fs::create_dir_all(state_dir)
        .and_then(|()| std::fs::write(&path, format!("{epoch}\n")));
    if let Err(e) = kept {
        log::warn!(
            "fleet: cannot keep the boot epoch in {}: {e}",
            path.display()
        );
    }
    epoch
}

/// What the fleet link counted.
#[derive(Debug, Default)]
pub struct FleetCounters {
    pub sent: AtomicU64,
    pub received: AtomicU64,
    pub rejected: AtomicU64,
    pub duplicates: AtomicU64,
    /// News not sent or not placed because this drone's home is not known yet.
    pub no_home: AtomicU64,
    /// News not sent because the session is not open yet.
    pub not_open: AtomicU64,
}

/// One sender's messages whose send time is still inside the window.
#[derive(Debug, Default)]
struct SenderMemory {
    last_heard_us: u64,
    /// The latest boot heard: a message of an earlier one is a replay.
    latest_epoch: u64,
    /// `(epoch, seq)` -> send time, microseconds.
    seen: HashMap<(u64, u64), u64>,
}

/// The messages taken, per sender, while a replay of them could still pass the time
/// window: each `(epoch, seq)` is taken once. Nothing is ordered, so no sequence a sender
/// picks makes another message look old.
#[derive(Debug)]
struct Replays {
    senders: HashMap<String, SenderMemory>,
    window_us: u64,
}

impl Replays {
    fn new(window_s: f64) -> Self {
        Self {
            senders: HashMap::new(),
            window_us: (window_s * 1e6) as u64,
        }
    }

    /// Takes `(sender, epoch, seq)` the first time, sent at `sent_us`, heard at `now_us`.
    fn take(
        &mut self,
        sender: &Sender,
        epoch: u64,
        seq: u64,
        sent_us: u64,
        now_us: u64,
    ) -> Result<(), WireError> {
        let name = match sender {
            Sender::Drone(id) => format!("drone/{id}"),
            Sender::Ground(name) => format!("ground/{name}"),
        };
        if !self.senders.contains_key(&name) && self.senders.len() >= MAX_SENDERS {
            // Forget the sender heard least recently: invented ids cannot lock out a drone.
            let stalest = self
                .senders
                .iter()
                .min_by_key(|(_, m)| m.last_heard_us)
                .map(|(name, _)| name.clone());
            if let Some(stalest) = stalest {
                self.senders.remove(&stalest);
            }
        }
        let window_us = self.window_us;
        // A boot stamped after now cannot be: refused, so that no forged epoch makes the
        // sender's real boots look old.
        if epoch > now_us.saturating_add(window_us) {
            return Err(WireError::Invalid("epoch: a boot in the future"));
        }
        let memory = self.senders.entry(name).or_default();
        if epoch < memory.latest_epoch {
            return Err(WireError::OldBoot {
                epoch,
                latest: memory.latest_epoch,
            });
        }
        if memory.seen.contains_key(&(epoch, seq)) {
            return Err(WireError::Replayed { epoch, seq });
        }
        if memory.seen.len() >= SEEN_PER_SENDER {
            // What can no longer pass the time window needs no memory.
            memory
                .seen
                .retain(|_, sent| sent.saturating_add(window_us) >= now_us);
            if memory.seen.len() >= SEEN_PER_SENDER {
                return Err(WireError::Flood);
            }
        }
        memory.seen.insert((epoch, seq), sent_us);
        memory.last_heard_us = now_us;
        if epoch > memory.latest_epoch {
            // A new boot: the earlier one's messages are refused from now on.
            memory.latest_epoch = epoch;
            memory.seen.retain(|&(e, _), _| e == epoch);
        }
        Ok(())
    }
}

/// A message sent before this daemon started is refused. The replay memory lives in the
/// process; a restart forgets what was taken, so a genuine signed message recorded just
/// before it (inside the time window) would otherwise pass again. What is lost is what was
/// in flight at the restart, and, from a drone whose clock is behind this one's, what it sends
/// in the first moments (the drones keep GPS or NTP time); statuses repeat every second.
fn sent_after_start(sent_us: u64, started_us: u64) -> Result<(), WireError> {
    if sent_us < started_us {
        return Err(WireError::Invalid(
            "send time: before this drone started (a replay, or a clock behind: nothing from before a start is taken)",
        ));
    }
    Ok(())
}

/// A member's news checked as any input: places inside the area plus `margin_m` (a
/// status's position within `STATUS_MARGIN_M`: a drone flies from its home), a battery of
/// 0-100 %, no more cells than the area has.
pub fn check_news(news: &FleetNews, area: &Grid, margin_m: f64) -> Result<(), WireError> {
    let inside = |what: &'static str, at: Vec2, margin_m: f64| {
        let distance_m = area.distance_outside(at);
        if distance_m > margin_m || distance_m.is_nan() {
            Err(WireError::OutsideArea {
                what,
                distance_m,
                margin_m,
            })
        } else {
            Ok(())
        }
    };
    match news {
        FleetNews::Looked { centre } => inside("look", *centre, margin_m),
        FleetNews::Claim { centre } => inside("claim", *centre, margin_m),
        FleetNews::Detection { at } => inside("detection", *at, margin_m),
        FleetNews::Report(_) => Ok(()),
        FleetNews::Status(s) => {
            if let Some(p) = s.position {
                inside("position", p, STATUS_MARGIN_M)?;
            }
            if let Some(t) = s.target {
                inside("target", t, margin_m)?;
            }
            if s.battery_percent
                .is_some_and(|b| !(0.0..=100.0).contains(&b))
            {
                return Err(WireError::Invalid("battery_percent"));
            }
            if s.cells_searched as usize > area.cell_count() {
                return Err(WireError::Invalid("cells_searched"));
            }
            Ok(())
        }
    }
}

/// What the daemon gives the fleet link.
pub struct FleetInputs {
    pub vehicle: VehicleLink,
    pub clock: Clock,
    /// The search area, in the mission's frame, and how far outside it news may lie; the
    /// host sets a new one when the mission takes one (`FleetLink::set_area`).
    pub area: Mutex<Grid>,
    pub area_margin_m: f64,
    /// The daemon's status (altitude, the survivor searched for, counts), for ours.
    pub status: watch::Receiver<crate::status::GroundStatus>,
    /// Where the boot epoch is kept.
    pub state_dir: PathBuf,
}

/// This drone's end of the fleet bus. The session opens in the background (`run`): until
/// it does, news is dropped and the drone searches alone, as one cut off.
pub struct FleetLink {
    session: OnceLock<zenoh::Session>,
    config: FleetConfig,
    key: Option<[u8; 32]>,
    inputs: FleetInputs,
    epoch: u64,
    /// When this daemon started, UTC microseconds: a message sent before it is refused, as
    /// the replay memory knows nothing of what came before.
    started_us: u64,
    seq: AtomicU64,
    /// The last sequence put on a report this drone passed on.
    report_sequence: Mutex<u32>,
    /// Peers and routers the session has now.
    links: AtomicU32,
    pub counters: FleetCounters,
    rejection_log: Mutex<LogBudget>,
}

impl FleetLink {
    /// Reads the key and takes this boot's epoch; opens nothing yet.
    pub fn new(config: &FleetConfig, inputs: FleetInputs) -> Result<Self> {
        let key = config.key().context("fleet.signing_key_file")?;
        match (&key, config.require_signing) {
            (None, _) => log::warn!(
                "fleet {} is unsigned (fleet.require_signing = false): anyone on its network can speak for any drone; `sarpilot fleet keygen PATH` writes a key",
                config.name
            ),
            (Some(_), false) => log::warn!(
                "fleet {}: unsigned messages are accepted (fleet.require_signing = false)",
                config.name
            ),
            (Some(_), true) => {}
        }
        let started_us = utc_now_us();
        let epoch = next_epoch(&inputs.state_dir);
        Ok(Self {
            session: OnceLock::new(),
            config: config.clone(),
            key,
            inputs,
            epoch,
            started_us,
            seq: AtomicU64::new(0),
            report_sequence: Mutex::new(0),
            links: AtomicU32::new(0),
            counters: FleetCounters::default(),
            rejection_log: Mutex::new(LogBudget::new(std::time::Instant::now())),
        })
    }

    /// The area news is checked against, from now on.
    pub fn set_area(&self, area: Grid) {
        if let Ok(mut current) = self.inputs.area.lock() {
            *current = area;
        }
    }

    fn me(&self) -> Sender {
        Sender::Drone(self.config.drone_id)
    }

    /// Opens the session (retrying while it cannot), then reads the bus and watches the
    /// links until the session closes.
    pub async fn run(self: Arc<Self>, gate: Arc<InputGate>, events: mpsc::UnboundedSender<Event>) {
        let session = self.open().await;
        let session = self.session.get_or_init(|| session);
        tokio::spawn(self.clone().watch_links(session.clone()));
        self.receive(session, &gate, &events).await;
    }

    async fn open(&self) -> zenoh::Session {
        let mut failures = 0u32;
        loop {
            let opened = match self.config.session_config() {
                Ok(config) => self.open_once(config).await,
                Err(e) => Err(e),
            };
            match opened {
                Ok(session) => {
                    log::info!(
                        "fleet {}: drone {}, zenoh {:?} open, listening on {:?}, connecting to {:?}{}",
                        self.config.name,
                        self.config.drone_id,
                        self.config.mode,
                        self.config.listen,
                        self.config.connect,
                        if self.key.is_some() {
                            ", signed"
                        } else {
                            ", unsigned"
                        }
                    );
                    return session;
                }
                Err(e) => {
                    if failures == 0 {
                        log::error!(
                            "fleet unavailable, searching alone: {e:#}; retrying every {} s",
                            REOPEN_EVERY.as_secs()
                        );
                    } else {
                        log::debug!("fleet still unavailable: {e:#}");
                    }
                    failures = failures.saturating_add(1);
                    tokio::time::sleep(REOPEN_EVERY).await;
                }
            }
        }
    }

    /// One attempt; a client's waits for its router, saying so after a second. Zenoh's open
    /// blocks the thread it runs on while it waits (and so the task awaiting it): it runs on
    /// a thread of its own, and nothing of the daemon's runtime waits with it.
    async fn open_once(&self, config: zenoh::Config) -> Result<zenoh::Session> {
        use zenoh::Wait as _;
        let (done, mut opened) = tokio::sync::oneshot::channel();
        std::thread::Builder::new()
            .name("fleet-open".into())
            .spawn(move || {
                let _ = done.send(zenoh::open(config).wait());
            })
            .context("a thread for the fleet's session")?;
        let opened = tokio::select! {
            opened = &mut opened => opened,
            () = tokio::time::sleep(Duration::from_secs(1)) => {
                log::warn!(
                    "fleet link not up yet: no router or peer reachable at {:?}; searching alone meanwhile",
                    self.config.connect
                );
                opened.await
            }
        };
        opened
            .context("the fleet's session thread ended")?
            .map_err(|e| anyhow::anyhow!("zenoh: {e}"))
    }

    /// Logs each loss and return of the fleet link (no peer and no router, then some), and
    /// keeps the count for the status.
    async fn watch_links(self: Arc<Self>, session: zenoh::Session) {
        let mut up: Option<bool> = None;
        let mut tick = tokio::time::interval(LINK_CHECK_EVERY);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            tick.tick().await;
            if session.is_closed() {
                return;
            }
            let info = session.info();
            let peers = info.peers_zid().await.count();
            let routers = info.routers_zid().await.count();
            let links = u32::try_from(peers + routers).unwrap_or(u32::MAX);
            self.links.store(links, Ordering::Relaxed);
            let now_up = links > 0;
            match (up, now_up) {
                (Some(false) | None, true) => {
                    log::info!("fleet link up: {peers} peer(s), {routers} router(s)")
                }
                (Some(true), false) => log::warn!(
                    "fleet link lost: no peer and no router reachable (connecting to {:?}); searching alone meanwhile",
                    self.config.connect
                ),
                (None, false) => log::warn!(
                    "fleet link not up yet: no peer and no router reachable (connecting to {:?}); searching alone meanwhile",
                    self.config.connect
                ),
                _ => {}
            }
            up = Some(now_up);
        }
    }

    /// The sequence of a report this drone passes on: UTC seconds, or one more than the
    /// last if reports come faster, so it increases across restarts and does not wrap
    /// before 2106.
    fn next_report_sequence(&self) -> u32 {
        let now = u32::try_from(utc_now_us() / 1_000_000).unwrap_or(u32::MAX);
        let Ok(mut last) = self.report_sequence.lock() else {
            return now;
        };
        *last = now.max(last.saturating_add(1));
        *last
    }

    /// Publishes one of the mission's news; dropped while the session is not open.
    pub async fn publish(&self, news: &FleetNews) {
        let Some(session) = self.session.get() else {
            self.counters.not_open.fetch_add(1, Ordering::Relaxed);
            return;
        };
        let Some(frame) = self.inputs.vehicle.snapshot().mission_frame() else {
            self.counters.no_home.fetch_add(1, Ordering::Relaxed);
            return;
        };
        let report = match news {
            FleetNews::Report(sighting) => {
                let at = frame.to_global(sighting.position);
                let age_s = (self.inputs.clock.now_s() - sighting.time_s).max(0.0);
                Some(WireReport {
                    time_unix_s: utc_now_us() as f64 / 1e6 - age_s,
                    observer_id: FLEET_OBSERVER_BASE + u32::from(self.config.drone_id),
                    sequence: self.next_report_sequence(),
                    lat_deg: at.lat_deg,
                    lon_deg: at.lon_deg,
                    heading_deg: sighting.heading_deg,
                    speed_mps: sighting.speed_mps,
                    position_sigma_m: sighting.position_sigma_m,
                    heading_sigma_deg: sighting.heading_sigma_deg,
                })
            }
            _ => None,
        };
        let Some(mut body) = wire::body_of(news, &frame, report) else {
            return;
        };
        if let Body::Status(status) = &mut body {
            let ours = self.inputs.status.borrow().search;
            let e7 = |lat: i32, lon: i32| {
                (lat != UNKNOWN_E7 && lon != UNKNOWN_E7).then(|| LatLon {
                    lat_deg: f64::from(lat) / 1e7,
                    lon_deg: f64::from(lon) / 1e7,
                })
            };
            status.rejected = self.counters.rejected.load(Ordering::Relaxed);
            if status.altitude_m.is_none() {
                status.altitude_m = Some(f64::from(ours.relative_alt_m)).filter(|a| a.is_finite());
            }
            status.survivor = e7(ours.search_lat_e7, ours.search_lon_e7);
            status.reports_accepted = ours.reports_accepted;
            status.detections = ours.detections;
            status.links = self.links.load(Ordering::Relaxed);
        }
        let envelope = Envelope {
            version: WIRE_VERSION,
            fleet: self.config.name.clone(),
            from: self.me(),
            epoch: self.epoch,
            seq: self.seq.fetch_add(1, Ordering::Relaxed),
            sent_unix_s: utc_now_us() as f64 / 1e6,
            body,
        };
        if let Err(e) = put(session, &envelope, self.key.as_ref()).await {
            log::debug!("fleet: {e}");
            return;
        }
        self.counters.sent.fetch_add(1, Ordering::Relaxed);
    }

    fn rejected(&self, error: &WireError, key: &str) {
        self.counters.rejected.fetch_add(1, Ordering::Relaxed);
        if crate::daemon::inputs::budget_allows(&self.rejection_log, "fleet rejections") {
            log::warn!(
                target: "sarpilot::reports",
                REJECT_REASON = error.kind(),
                REPORT_SOURCE = "fleet";
                "fleet message on {key} rejected: {error}"
            );
        }
    }

    /// Reads the fleet bus until the session closes: every message is checked (signature,
    /// time window, membership, replays), then a report goes through the input gate and
    /// other news, checked against the area, to the mission.
    async fn receive(
        &self,
        session: &zenoh::Session,
        gate: &InputGate,
        events: &mpsc::UnboundedSender<Event>,
    ) {
        let subscriber = match session
            .declare_subscriber(wire::fleet_key_expr(&self.config.name))
            .with(zenoh::handlers::RingChannel::new(RECEIVE_QUEUE))
            .await
        {
            Ok(subscriber) => subscriber,
            Err(e) => {
                log::error!("fleet: cannot subscribe: {e}");
                return;
            }
        };
        let mut replays = Replays::new(self.config.max_clock_offset_s * 2.0);
        while let Ok(sample) = subscriber.recv_async().await {
            let key = sample.key_expr().as_str().to_string();
            let payload = sample.payload().to_bytes();
            let attachment = sample.attachment().map(|a| a.to_bytes());
            let now_us = utc_now_us();
            let checks = Checks {
                fleet: &self.config.name,
                key: self.key.as_ref(),
                require_signing: self.config.require_signing,
                now_unix_s: now_us as f64 / 1e6,
                max_offset_s: self.config.max_clock_offset_s,
            };
            let envelope = match wire::decode(&key, &payload, attachment.as_deref(), &checks) {
                Ok(envelope) => envelope,
                Err(error) => {
                    self.rejected(&error, &key);
                    continue;
                }
            };
            if envelope.from == self.me() {
                // Zenoh hands a session its own publications too: ours are this boot's
                // sequence numbers; any other is another drone with our id.
                if !(envelope.epoch == self.epoch
                    && envelope.seq < self.seq.load(Ordering::Relaxed))
                {
                    self.rejected(&WireError::Invalid("sender: this drone's own id"), &key);
                }
                continue;
            }
            if let Sender::Drone(id) = envelope.from
                && !self.config.members.is_empty()
                && !self.config.members.contains(&id)
            {
                self.rejected(&WireError::NotMember(id), &key);
                continue;
            }
            let sent_us = (envelope.sent_unix_s.max(0.0) * 1e6) as u64;
            if let Err(error) = sent_after_start(sent_us, self.started_us) {
                self.rejected(&error, &key);
                continue;
            }
            match replays.take(
                &envelope.from,
                envelope.epoch,
                envelope.seq,
                sent_us,
                now_us,
            ) {
                Ok(()) => {}
                Err(WireError::Replayed { .. }) => {
                    self.counters.duplicates.fetch_add(1, Ordering::Relaxed);
                    continue;
                }
                Err(error) => {
                    self.rejected(&error, &key);
                    continue;
                }
            }
            self.counters.received.fetch_add(1, Ordering::Relaxed);
            self.deliver(envelope, &key, gate, events);
        }
    }

    fn deliver(
        &self,
        envelope: Envelope,
        key: &str,
        gate: &InputGate,
        events: &mpsc::UnboundedSender<Event>,
    ) {
        let now = self.inputs.clock.now_s();
        if let Body::Report(report) = &envelope.body {
            let report = match report.to_observer_report() {
                Ok(report) => report,
                Err(error) => return self.rejected(&error, key),
            };
            match envelope.from {
                // A ground station's report is the drone's to pass on, as one by radio.
                Sender::Ground(_) => {
                    let _ = gate.report(&report, Source::Fleet);
                }
                Sender::Drone(from) => {
                    if let Ok(sighting) = gate.check_report(&report, Source::Fleet) {
                        let news = FleetNews::Report(sighting);
                        let message = FleetMessage {
                            from,
                            sent_s: now,
                            news,
                        };
                        let _ = events.send(Event::Fleet(message));
                    }
                }
            }
            return;
        }
        let Sender::Drone(from) = envelope.from else {
            return;
        };
        let Some(frame) = self.inputs.vehicle.snapshot().mission_frame() else {
            self.counters.no_home.fetch_add(1, Ordering::Relaxed);
            return;
        };
        match wire::news_of(&envelope.body, &frame) {
            Ok(Some(news)) => {
                let checked = match self.inputs.area.lock() {
                    Ok(area) => check_news(&news, &area, self.inputs.area_margin_m),
                    Err(_) => Err(WireError::Invalid("area")),
                };
                if let Err(error) = checked {
                    return self.rejected(&error, key);
                }
                // Timed by its arrival: the drones' clocks need only agree within the window.
                let message = FleetMessage {
                    from,
                    sent_s: now,
                    news,
                };
                let _ = events.send(Event::Fleet(message));
            }
            Ok(None) => {}
            Err(error) => self.rejected(&error, key),
        }
    }
}

/// Publishes one message under its sender's key expression.
pub async fn put(
    session: &zenoh::Session,
    envelope: &Envelope,
    key: Option<&[u8; 32]>,
) -> Result<()> {
    let (payload, signature) = wire::encode(envelope, key);
    let key_expr = wire::key_expr(&envelope.fleet, &envelope.from, envelope.body.kind());
    let put = session.put(key_expr, payload);
    let put = match signature {
        Some(signature) => put.attachment(signature.into_bytes()),
        None => put,
    };
    put.await.map_err(|e| anyhow::anyhow!("zenoh put: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    const T0: u64 = 1_700_000_000_000_000;

    #[test]
    fn a_zenoh_configuration_file_is_read_as_json5_and_a_yaml_one_is_refused_with_its_path() {
        let dir =
            std::env::temp_dir().join(format!("sarpilot-zenoh-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let json5 = dir.join("zenoh.json5");
        // JSON5: comments and unquoted keys; the timeout is ours to keep or override.
        std::fs::write(&json5, "{ // the site's settings\n  mode: 'router', }\n").expect("write");
        let config = zenoh_config(SessionRole::Client, &[], &[], false, Some(&json5))
            .expect("a JSON5 file is read");
        assert_eq!(config.get_json("mode").expect("mode"), "\"client\"");
        let yaml = dir.join("zenoh.yaml");
        std::fs::write(&yaml, "mode: router\nlisten:\n  endpoints: []\n").expect("write");
        let error = zenoh_config(SessionRole::Client, &[], &[], false, Some(&yaml))
            .expect_err("YAML is not a format sarpilot reads")
            .to_string();
        assert!(error.contains("zenoh.yaml"), "{error}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn each_message_is_taken_once_and_no_sequence_locks_a_sender_out() {
        let mut replays = Replays::new(60.0);
        let a = Sender::Drone(2);
        assert_eq!(replays.take(&a, 1, 10, T0, T0), Ok(()));
        assert_eq!(
            replays.take(&a, 1, 10, T0, T0),
            Err(WireError::Replayed { epoch: 1, seq: 10 })
        );
        // Reordered but new: taken.
        assert_eq!(replays.take(&a, 1, 9, T0, T0), Ok(()));
        // A forged message with the largest sequence there is, then the genuine ones.
        assert_eq!(replays.take(&a, 1, u64::MAX, T0, T0), Ok(()));
        assert_eq!(replays.take(&a, 1, 11, T0, T0), Ok(()));
        // A restart: a new epoch, its sequence from 0 again; the old boot's messages are
        // refused from then on, new or not.
        assert_eq!(replays.take(&a, 2, 0, T0, T0), Ok(()));
        assert_eq!(
            replays.take(&a, 1, 12, T0, T0),
            Err(WireError::OldBoot {
                epoch: 1,
                latest: 2
            })
        );
        // An epoch from the future is refused, and does not lock the real boots out.
        assert!(replays.take(&a, T0 * 2, 0, T0, T0).is_err());
        assert_eq!(replays.take(&a, 2, 1, T0, T0), Ok(()));
        assert_eq!(
            replays.take(&Sender::Ground("gcs".into()), 1, 10, T0, T0),
            Ok(())
        );
    }

    #[test]
    fn nothing_sent_before_this_start_is_taken() {
        let started = T0 + 5_000_000;
        assert!(sent_after_start(T0, started).is_err_and(
            |e| e.kind() == "invalid" && e.to_string().contains("before this drone started")
        ));
        assert_eq!(sent_after_start(started, started), Ok(()));
        assert_eq!(sent_after_start(started + 1, started), Ok(()));
    }

    #[test]
    fn the_replay_memory_is_bounded_and_forgets_what_the_window_refuses() {
        let mut replays = Replays::new(60.0);
        let a = Sender::Drone(2);
        for seq in 0..SEEN_PER_SENDER as u64 {
            assert_eq!(replays.take(&a, 1, seq, T0, T0), Ok(()));
        }
        // Full, all still inside the window: a flood, refused.
        assert_eq!(
            replays.take(&a, 1, 1_000_000, T0, T0 + 1_000_000),
            Err(WireError::Flood)
        );
        // Once the old ones are out of the window they are forgotten.
        let later = T0 + 61_000_000;
        assert_eq!(replays.take(&a, 1, 1_000_001, later, later), Ok(()));
        assert_eq!(
            replays.senders.get("drone/2").map(|m| m.seen.len()),
            Some(1)
        );
    }

    #[test]
    fn a_full_sender_table_forgets_the_stalest_sender() {
        let mut replays = Replays::new(60.0);
        for id in 1..=MAX_SENDERS as u16 {
            let heard = T0 + u64::from(id);
            assert_eq!(replays.take(&Sender::Drone(id), 1, 0, heard, heard), Ok(()));
        }
        let new = T0 + 10_000;
        assert_eq!(replays.take(&Sender::Drone(5000), 1, 0, new, new), Ok(()));
        assert_eq!(replays.senders.len(), MAX_SENDERS);
        assert!(
            !replays.senders.contains_key("drone/1"),
            "the stalest stays"
        );
        assert!(replays.senders.contains_key("drone/5000"));
    }

    #[test]
    fn news_outside_the_area_or_implausible_is_refused() {
        let area = Grid::new(Vec2::new(-90.0, -90.0), 180.0, 180.0, 18.0).expect("grid");
        let far = Vec2::new(16_000.0, 0.0);
        for news in [
            FleetNews::Detection { at: far },
            FleetNews::Looked { centre: far },
            FleetNews::Claim { centre: far },
        ] {
            let got = check_news(&news, &area, 200.0);
            assert!(matches!(got, Err(WireError::OutsideArea { .. })), "{got:?}");
        }
        assert_eq!(
            check_news(
                &FleetNews::Detection {
                    at: Vec2::new(10.0, 10.0)
                },
                &area,
                200.0
            ),
            Ok(())
        );
        let status = |battery: Option<f64>, cells: u32| {
            FleetNews::Status(MemberStatus {
                phase: crate::mission::Phase::Patrol,
                position: Some(Vec2::new(0.0, 0.0)),
                battery_percent: battery,
                altitude_m: Some(20.0),
                target: None,
                cells_searched: cells,
                area: None,
            })
        };
        assert_eq!(check_news(&status(Some(80.0), 3), &area, 200.0), Ok(()));
        assert_eq!(
            check_news(&status(Some(180.0), 3), &area, 200.0),
            Err(WireError::Invalid("battery_percent"))
        );
        assert_eq!(
            check_news(&status(None, 1_000_000), &area, 200.0),
            Err(WireError::Invalid("cells_searched"))
        );
        assert!(
            check_news(
                &FleetNews::Claim {
                    centre: Vec2::new(f64::NAN, 0.0)
                },
                &area,
                200.0
            )
            .is_err()
        );
    }

    #[test]
    fn endpoints_are_checked() {
        for good in [
            "tcp/127.0.0.1:7447",
            "tcp/router.local:7447",
            "tcp/[::1]:7447",
            "tcp/10.0.0.2:7447#iface=wlan0",
        ] {
            assert_eq!(check_endpoint(good), Ok(()), "{good}");
        }
        for (bad, why) in [
            ("tcp/127.0.0.1:99999", "1-65535"),
            ("tcp/127.0.0.1:0", "1-65535"),
            ("quic/127.0.0.1:7447", "only tcp"),
            ("udp/127.0.0.1:7447", "only tcp"),
            ("garbage", "only tcp"),
            ("tcp/127.0.0.1", "no port"),
            ("tcp/:7447", "not a host"),
            ("tcp/[zz]:7447", "not a host"),
            ("tcp/a b:7447", "not a host"),
        ] {
            let got = check_endpoint(bad);
            assert!(
                got.as_ref().is_err_and(|e| e.contains(why)),
                "{bad}: {got:?}"
            );
        }
    }

    fn enabled() -> FleetConfig {
        FleetConfig {
            enabled: true,
            signing_key_file: "/etc/sarpilot/fleet.key".into(),
            connect: vec!["tcp/10.0.0.1:7447".into()],
            ..FleetConfig::default()
        }
    }

    #[test]
    fn a_fleet_is_signed_unless_told_otherwise_and_bad_values_are_named() {
        // The default, turned on without a key: refused, saying how to make one.
        let unkeyed = FleetConfig {
            enabled: true,
            connect: vec!["tcp/10.0.0.1:7447".into()],
            ..FleetConfig::default()
        };
        assert!(
            unkeyed
                .validate()
                .is_err_and(|e| e.contains("sarpilot fleet keygen"))
        );
        let unsigned = FleetConfig {
            require_signing: false,
            ..unkeyed
        };
        assert_eq!(unsigned.validate(), Ok(()));
        assert_eq!(enabled().validate(), Ok(()));
        // The shipped default listens nowhere: no collision with a router on 7447.
        assert!(FleetConfig::default().listen.is_empty());
        let cases = [
            (
                FleetConfig {
                    name: "a/b".into(),
                    ..enabled()
                },
                "fleet.name",
            ),
            (
                FleetConfig {
                    silence_timeout_s: 1.0,
                    ..enabled()
                },
                "twice",
            ),
            (
                FleetConfig {
                    mode: ZenohMode::Client,
                    connect: vec![],
                    ..enabled()
                },
                "fleet.connect",
            ),
            (
                FleetConfig {
                    mode: ZenohMode::Client,
                    listen: vec!["tcp/127.0.0.1:7447".into()],
                    ..enabled()
                },
                "a client does not listen",
            ),
            (
                FleetConfig {
                    connect: vec![],
                    ..enabled()
                },
                "a peer needs",
            ),
            (
                FleetConfig {
                    connect: vec!["tcp/10.0.0.1:99999".into()],
                    ..enabled()
                },
                "fleet.connect",
            ),
            (
                FleetConfig {
                    listen: vec!["quic/0.0.0.0:7447".into()],
                    ..enabled()
                },
                "fleet.listen",
            ),
            (
                FleetConfig {
                    members: vec![2, 3],
                    ..enabled()
                },
                "fleet.members",
            ),
            (
                FleetConfig {
                    members: (1..=33).collect(),
                    ..enabled()
                },
                "fleet.members: at most 32",
            ),
            (
                FleetConfig {
                    connect: (0..17).map(|i| format!("tcp/10.0.0.{i}:7447")).collect(),
                    ..enabled()
                },
                "fleet.connect: at most 16",
            ),
        ];
        for (config, key) in cases {
            let got = config.validate();
            assert!(
                got.as_ref().is_err_and(|e| e.contains(key)),
                "{key}: {got:?}"
            );
        }
        assert!(enabled().session_config().is_ok());
    }

    #[test]
    fn a_written_key_is_private_and_loads_and_is_never_overwritten() {
        use std::os::unix::fs::PermissionsExt as _;
        let dir = std::env::temp_dir().join(format!("sarpilot-keygen-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("fleet.key");
        write_key(&path).expect("written");
        let mode = std::fs::metadata(&path)
            .expect("exists")
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600);
        assert!(crate::vehicle::load_key(&path).is_ok());
        assert!(write_key(&path).is_err());
        // Epochs increase even if the clock does not.
        std::fs::write(dir.join("fleet-epoch"), format!("{}\n", u64::MAX / 2)).expect("write");
        let first = next_epoch(&dir);
        assert_eq!(first, u64::MAX / 2 + 1);
        assert_eq!(next_epoch(&dir), first + 1);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
