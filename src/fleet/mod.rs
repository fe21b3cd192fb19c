//! The fleet over Zenoh: the adapter between a mission's fleet news (`Action::Fleet`,
//! `Event::Fleet`, from `sarpilot_core::fleet`) and the Zenoh bus. Everything the drones
//! decide together is in the core; this edge converts frames, signs, checks and counts.

pub mod ground;
pub mod wire;

pub use sarpilot_core::fleet::*;

use crate::daemon::Clock;
use crate::daemon::inputs::{InputGate, LogBudget};
use crate::mission::Event;
use crate::report::{Source, utc_now_us};
use crate::vehicle::VehicleLink;
use anyhow::{Context as _, Result};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use tokio::sync::mpsc;
use wire::{Body, Checks, Envelope, Sender, WIRE_VERSION, WireError, WireReport};

/// How the drone joins a fleet. Off by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FleetConfig {
    pub enabled: bool,
    /// The fleet's name: every key expression is under `sarpilot/<name>/`.
    pub name: String,
    /// This drone's id in the fleet, 1-65535, unique.
    pub drone_id: u16,
    /// `peer`: a peer of the mesh (the radio's IP network, or loopback); `client`: of a
    /// `zenohd` router at the ground station.
    pub mode: ZenohMode,
    /// Zenoh endpoints to listen on, e.g. `tcp/0.0.0.0:7447`.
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
    /// A 32-byte key (raw or hex, mode 0600) the fleet signs its messages with
    /// (HMAC-SHA256 in the Zenoh attachment); empty: unsigned.
    pub signing_key_file: PathBuf,
    /// Refuse unsigned messages.
    pub require_signing: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ZenohMode {
    Peer,
    Client,
}

impl Default for FleetConfig {
    fn default() -> Self {
        let core = FleetSettings::new(1);
        Self {
            enabled: false,
            name: "sarpilot".into(),
            drone_id: 1,
            mode: ZenohMode::Peer,
            listen: vec!["tcp/127.0.0.1:7447".into()],
            connect: Vec::new(),
            multicast_scouting: false,
            silence_timeout_s: core.silence_timeout_s,
            look_staleness_s: core.look_staleness_s,
            status_interval_s: core.status_interval_s,
            signing_key_file: PathBuf::new(),
            require_signing: false,
        }
    }
}

/// Observer ids a drone passes its accepted reports on under: `FLEET_OBSERVER_BASE + id`,
/// so the input gate's per-observer sequence and rate checks apply to each drone.
pub const FLEET_OBSERVER_BASE: u32 = 0xF000_0000;
/// Samples waiting to be read at most: a flood drops the oldest, memory stays bounded.
const RECEIVE_QUEUE: usize = 256;
/// Sequence numbers remembered per sender, for duplicates.
const SEEN_PER_SENDER: usize = 512;
/// Senders remembered at most (a hostile peer could invent ids).
const MAX_SENDERS: usize = 1024;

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
            return Err("fleet.require_signing needs fleet.signing_key_file".into());
        }
        if self.mode == ZenohMode::Client && self.connect.is_empty() {
            return Err("fleet.connect: a client needs the router's endpoint".into());
        }
        Ok(())
    }

    /// The mission's side of it.
    pub fn settings(&self) -> FleetSettings {
        FleetSettings {
            drone_id: self.drone_id,
            silence_timeout_s: self.silence_timeout_s,
            look_staleness_s: self.look_staleness_s,
            status_interval_s: self.status_interval_s,
        }
    }

    pub fn key(&self) -> Result<Option<[u8; 32]>> {
        if self.signing_key_file.as_os_str().is_empty() {
            return Ok(None);
        }
        crate::vehicle::load_key(&self.signing_key_file)
            .map(Some)
            .with_context(|| "fleet.signing_key_file".to_string())
    }

    /// The Zenoh session's configuration.
    pub fn zenoh_config(&self) -> Result<zenoh::Config> {
        zenoh_config(
            self.mode,
            &self.listen,
            &self.connect,
            self.multicast_scouting,
        )
    }
}

/// A Zenoh configuration from the few settings sarpilot exposes.
pub fn zenoh_config(
    mode: ZenohMode,
    listen: &[String],
    connect: &[String],
    multicast_scouting: bool,
) -> Result<zenoh::Config> {
    let mut config = zenoh::Config::default();
    let set = |config: &mut zenoh::Config, key: &str, value: String| {
        config
            .insert_json5(key, &value)
            .map_err(|e| anyhow::anyhow!("zenoh {key} = {value}: {e}"))
    };
    let mode = match mode {
        ZenohMode::Peer => "peer",
        ZenohMode::Client => "client",
    };
    set(&mut config, "mode", format!("{mode:?}"))?;
    set(
        &mut config,
        "listen/endpoints",
        serde_json::to_string(listen)?,
    )?;
    set(
        &mut config,
        "connect/endpoints",
        serde_json::to_string(connect)?,
    )?;
    set(
        &mut config,
        "scouting/multicast/enabled",
        multicast_scouting.to_string(),
    )?;
    // Keep connecting to an endpoint that is not up yet (a drone still booting).
    set(&mut config, "connect/timeout_ms", "-1".into())?;
    set(&mut config, "connect/exit_on_failure", "false".into())?;
    set(&mut config, "listen/exit_on_failure", "true".into())?;
    Ok(config)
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
}

/// Sequence numbers seen per sender: a duplicate or replayed message is dropped.
#[derive(Debug, Default)]
struct Seen {
    per_sender: BTreeMap<String, BTreeSet<u64>>,
}

impl Seen {
    /// True the first time `(sender, seq)` is seen.
    fn first(&mut self, sender: &Sender, seq: u64) -> bool {
        let name = match sender {
            Sender::Drone(id) => format!("drone/{id}"),
            Sender::Ground(name) => format!("ground/{name}"),
        };
        if !self.per_sender.contains_key(&name) && self.per_sender.len() >= MAX_SENDERS {
            return false;
        }
        let seen = self.per_sender.entry(name).or_default();
        // Older than everything remembered: a replay.
        if seen.len() >= SEEN_PER_SENDER && seen.first().is_some_and(|&oldest| seq <= oldest) {
            return false;
        }
        if !seen.insert(seq) {
            return false;
        }
        while seen.len() > SEEN_PER_SENDER {
            seen.pop_first();
        }
        true
    }
}

/// This drone's end of the fleet bus.
pub struct FleetLink {
    session: zenoh::Session,
    config: FleetConfig,
    key: Option<[u8; 32]>,
    vehicle: VehicleLink,
    clock: Clock,
    seq: AtomicU64,
    /// The first sequence number this run used.
    first_seq: u64,
    pub counters: FleetCounters,
    rejection_log: Mutex<LogBudget>,
}

impl FleetLink {
    /// Opens the Zenoh session. Sequence numbers start at the UTC time in microseconds, so
    /// a restarted daemon's messages are not taken for replays of its earlier ones.
    pub async fn open(config: &FleetConfig, vehicle: VehicleLink, clock: Clock) -> Result<Self> {
        let key = config.key()?;
        let session = zenoh::open(config.zenoh_config()?)
            .await
            .map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
        log::info!(
            "fleet {}: drone {}, zenoh {:?} listening on {:?}, connecting to {:?}{}",
            config.name,
            config.drone_id,
            config.mode,
            config.listen,
            config.connect,
            if key.is_some() { ", signed" } else { "" }
        );
        let first_seq = utc_now_us();
        Ok(Self {
            session,
            config: config.clone(),
            key,
            vehicle,
            clock,
            seq: AtomicU64::new(first_seq),
            first_seq,
            counters: FleetCounters::default(),
            rejection_log: Mutex::new(LogBudget::new(std::time::Instant::now())),
        })
    }

    fn me(&self) -> Sender {
        Sender::Drone(self.config.drone_id)
    }

    /// Publishes one of the mission's news.
    pub async fn publish(&self, news: &FleetNews) {
        let Some(frame) = self.vehicle.snapshot().mission_frame() else {
            self.counters.no_home.fetch_add(1, Ordering::Relaxed);
            return;
        };
        let seq = self.seq.fetch_add(1, Ordering::Relaxed);
        let report = match news {
            FleetNews::Report(sighting) => {
                let at = frame.to_global(sighting.position);
                let age_s = (self.clock.now_s() - sighting.time_s).max(0.0);
                Some(WireReport {
                    time_unix_s: utc_now_us() as f64 / 1e6 - age_s,
                    observer_id: FLEET_OBSERVER_BASE + u32::from(self.config.drone_id),
                    // Increasing per drone: the sequence of its messages, cut to 32 bits.
                    sequence: (seq & 0xFFFF_FFFF) as u32,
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
            status.rejected = self.counters.rejected.load(Ordering::Relaxed);
        }
        let envelope = Envelope {
            version: WIRE_VERSION,
            fleet: self.config.name.clone(),
            from: self.me(),
            seq,
            sent_unix_s: utc_now_us() as f64 / 1e6,
            body,
        };
        if let Err(e) = put(&self.session, &envelope, self.key.as_ref()).await {
            log::debug!("fleet: {e}");
            return;
        }
        self.counters.sent.fetch_add(1, Ordering::Relaxed);
    }

    fn rejected(&self, error: &WireError, key: &str) {
        self.counters.rejected.fetch_add(1, Ordering::Relaxed);
        let budget = self
            .rejection_log
            .lock()
            .map_or(crate::daemon::inputs::Budgeted::Drop, |mut b| {
                b.take(std::time::Instant::now())
            });
        if let crate::daemon::inputs::Budgeted::Log { suppressed_before } = budget {
            if suppressed_before > 0 {
                log::warn!("fleet: {suppressed_before} more rejections not logged one by one");
            }
            log::warn!(
                target: "sarpilot::reports",
                REJECT_REASON = error.kind(),
                REPORT_SOURCE = "fleet";
                "fleet message on {key} rejected: {error}"
            );
        }
    }

    /// Reads the fleet bus until the session closes: every message is checked, then a
    /// report goes through the input gate and other news to the mission.
    pub async fn receive(
        self: Arc<Self>,
        gate: Arc<InputGate>,
        events: mpsc::UnboundedSender<Event>,
    ) {
        let subscriber = match self
            .session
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
        let mut seen = Seen::default();
        let checks = Checks {
            fleet: &self.config.name,
            key: self.key.as_ref(),
            require_signing: self.config.require_signing,
        };
        while let Ok(sample) = subscriber.recv_async().await {
            let key = sample.key_expr().as_str().to_string();
            let payload = sample.payload().to_bytes();
            let attachment = sample.attachment().map(|a| a.to_bytes());
            let envelope = match wire::decode(&key, &payload, attachment.as_deref(), &checks) {
                Ok(envelope) => envelope,
                Err(error) => {
                    self.rejected(&error, &key);
                    continue;
                }
            };
            if envelope.from == self.me() {
                // Zenoh hands a session its own publications too: ours are the sequence
                // numbers we have used; any other is another drone with our id.
                if !(self.first_seq..self.seq.load(Ordering::Relaxed)).contains(&envelope.seq) {
                    self.rejected(&WireError::Invalid("sender: this drone's own id"), &key);
                }
                continue;
            }
            if !seen.first(&envelope.from, envelope.seq) {
                self.counters.duplicates.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            self.counters.received.fetch_add(1, Ordering::Relaxed);
            self.deliver(envelope, &gate, &events);
        }
    }

    fn deliver(&self, envelope: Envelope, gate: &InputGate, events: &mpsc::UnboundedSender<Event>) {
        let now = self.clock.now_s();
        if let Body::Report(report) = &envelope.body {
            let report = match report.to_observer_report() {
                Ok(report) => report,
                Err(error) => return self.rejected(&error, "report"),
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
        let Some(frame) = self.vehicle.snapshot().mission_frame() else {
            self.counters.no_home.fetch_add(1, Ordering::Relaxed);
            return;
        };
        match wire::news_of(&envelope.body, &frame) {
            Ok(Some(news)) => {
                // Timed by its arrival: the drones' clocks need not agree.
                let message = FleetMessage {
                    from,
                    sent_s: now,
                    news,
                };
                let _ = events.send(Event::Fleet(message));
            }
            Ok(None) => {}
            Err(error) => self.rejected(&error, "news"),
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

    #[test]
    fn duplicates_and_replays_are_seen_once() {
        let mut seen = Seen::default();
        let a = Sender::Drone(2);
        assert!(seen.first(&a, 10));
        assert!(!seen.first(&a, 10));
        // Reordered but new: taken.
        assert!(seen.first(&a, 9));
        assert!(seen.first(&Sender::Ground("gcs".into()), 10));
        for seq in 100..100 + SEEN_PER_SENDER as u64 {
            assert!(seen.first(&a, seq));
        }
        // Older than all remembered: a replay.
        assert!(!seen.first(&a, 11));
        assert_eq!(
            seen.per_sender.get("drone/2").map(BTreeSet::len),
            Some(SEEN_PER_SENDER)
        );
    }

    #[test]
    fn the_shipped_defaults_are_valid_and_bad_values_are_named() {
        assert_eq!(FleetConfig::default().validate(), Ok(()));
        let bad = FleetConfig {
            name: "a/b".into(),
            ..FleetConfig::default()
        };
        assert!(bad.validate().is_err_and(|e| e.starts_with("fleet.name")));
        let bad = FleetConfig {
            silence_timeout_s: 1.0,
            ..FleetConfig::default()
        };
        assert!(bad.validate().is_err_and(|e| e.contains("twice")));
        let bad = FleetConfig {
            mode: ZenohMode::Client,
            ..FleetConfig::default()
        };
        assert!(
            bad.validate()
                .is_err_and(|e| e.starts_with("fleet.connect"))
        );
        assert!(FleetConfig::default().zenoh_config().is_ok());
    }
}
