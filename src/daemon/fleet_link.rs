//! The daemon's side of the fleet bus: the adapter between a mission's fleet news
//! (`Action::Fleet`, `Event::Fleet`, from `sarpilot_core::fleet`) and Zenoh. Everything the
//! drones decide together is in the core; this edge opens the session in the background,
//! converts frames, signs, checks and counts, and hands what passes to the input gate.

use crate::clock::utc_now_us;
use crate::daemon::Clock;
use crate::daemon::inputs::{InputGate, LogBudget};
use crate::fleet::wire;
use crate::fleet::wire::{
    Body, Checks, Envelope, Sender, WIRE_VERSION, WireAnswer, WireCommand, WireError, WireReport,
    WireVerb,
};
use crate::fleet::{
    FLEET_OBSERVER_BASE, FleetConfig, FleetMessage, FleetNews, SharedDetection, put,
};
use crate::geo::{LatLon, Vec2};
use crate::mission::{Answer, DetectionState, Event, OperatorCommand, Request};
use crate::planner::Grid;
use crate::report::{Source, UNKNOWN_E7};
use crate::vehicle::VehicleLink;
use anyhow::{Context as _, Result};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;
use tokio::sync::{mpsc, watch};

/// Samples waiting to be read at most: a flood drops the oldest, memory stays bounded.
const RECEIVE_QUEUE: usize = 256;
/// Messages remembered per sender while their send time is inside the window (68 a second
/// over a 60 s window, against a few a second from a drone).
const SEEN_PER_SENDER: usize = 4096;
/// Senders remembered at most (a hostile peer could invent ids): the stalest is forgotten.
const MAX_SENDERS: usize = 1024;
/// How far from the area a member's status may place it (its home may be far from it).
const STATUS_MARGIN_M: f64 = 10_000.0;
/// Between attempts to open a session that failed (an address in use, say).
const REOPEN_EVERY: Duration = Duration::from_secs(2);
/// How long a ground station's command waits for the mission's answer (the mission answers
/// within its next event).
const COMMAND_ANSWER_WITHIN: Duration = Duration::from_secs(3);
/// How often the fleet's links are looked at, for the lost / regained log.
const LINK_CHECK_EVERY: Duration = Duration::from_millis(250);

/// This boot's epoch: UTC microseconds now, or one more than the last boot's if the clock
/// went back a little (a computer without a real-time clock), kept in `state_dir`. A last
/// boot more than `ahead_limit_us` ahead of now is not followed: the other drones refuse a
/// boot in their future, so one boot under a clock far ahead would otherwise shut this drone
/// out of its fleet for good. A failure to keep it is logged; the clock alone then names
/// the boot.
pub fn next_epoch(state_dir: &Path, ahead_limit_us: u64) -> u64 {
    let path = state_dir.join("fleet-epoch");
    let last = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| t.trim().parse::<u64>().ok())
        .unwrap_or(0);
    let now_us = utc_now_us();
    let epoch = if last > now_us.saturating_add(ahead_limit_us) {
        log::warn!(
            "fleet: the last boot's epoch is {:.0} s ahead of this clock: this boot is named by the clock",
            (last - now_us) as f64 / 1e6
        );
        now_us
    } else {
        now_us.max(last.saturating_add(1))
    };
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
        FleetNews::Detection(d) => inside("detection", d.position, margin_m),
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

/// A member's detection as this drone may take it. Signed with the fleet's key, as its
/// sender said it. Unsigned (a fleet that takes unsigned messages), anyone on the network
/// could have sent it: only ever a possible detection, which nobody goes home on, and
/// checked as a detector's is, its confidence at least `min_confidence`. The host has
/// checked the sender is a member and the place inside the area.
pub fn admit_detection(
    detection: SharedDetection,
    signed: bool,
    min_confidence: f32,
) -> Result<SharedDetection, WireError> {
    if signed {
        return Ok(detection);
    }
    if !(detection.confidence >= min_confidence && detection.confidence <= 1.0) {
        return Err(WireError::Invalid(
            "unsigned detection: confidence below the detection threshold",
        ));
    }
    let state = if detection.is_possible() {
        detection.state
    } else {
        DetectionState::Unconfirmed
    };
    Ok(SharedDetection { state, ..detection })
}

/// What the daemon gives the fleet link.
pub struct FleetInputs {
    pub vehicle: VehicleLink,
    pub clock: Clock,
    /// The search area, in the mission's frame, and how far outside it news may lie; the
    /// host sets a new one when the mission takes one (`FleetLink::set_area`).
    pub area: Mutex<Grid>,
    pub area_margin_m: f64,
    /// An unsigned detection below this confidence is refused (`[reports]`), as the gate
    /// refuses a detector's.
    pub min_detection_confidence: f32,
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
        let epoch = next_epoch(&inputs.state_dir, (config.max_clock_offset_s * 1e6) as u64);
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
        self.send(session, body).await;
    }

    /// Signs and puts one of this drone's messages on the bus.
    async fn send(&self, session: &zenoh::Session, body: Body) {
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

    /// A ground station's confirm or reject of one of this drone's detections: asked of the
    /// mission as the radio's MAV_CMD_USER_2 is, and its answer put on the bus for the
    /// ground station. In a signed fleet only a signed command is taken.
    fn command(
        self: &Arc<Self>,
        session: &zenoh::Session,
        envelope: &Envelope,
        command: &WireCommand,
        signed: bool,
        gate: &InputGate,
        key: &str,
    ) {
        let Sender::Ground(name) = &envelope.from else {
            return;
        };
        if command.drone != self.config.drone_id {
            return;
        }
        if self.key.is_some() && !signed {
            return self.rejected(&WireError::Unsigned, key);
        }
        let operator = match command.verb {
            WireVerb::Confirm => OperatorCommand::Confirm(command.detection),
            WireVerb::Reject => OperatorCommand::Reject(command.detection),
        };
        log::warn!(
            target: "sarpilot::reports",
            REPORT_SOURCE = "fleet";
            "operator {} via fleet from ground station {name}",
            operator.name()
        );
        let reply = gate.request(
            format!("fleet ground station {name}"),
            Request::Operator(operator),
        );
        let (link, session) = (Arc::clone(self), session.clone());
        let (name, epoch, seq) = (name.clone(), envelope.epoch, envelope.seq);
        tokio::spawn(async move {
            let answer = match reply {
                crate::ground::Reply::Now(answer) => answer,
                crate::ground::Reply::Later(answer) => {
                    match tokio::time::timeout(COMMAND_ANSWER_WITHIN, answer).await {
                        Ok(Ok(answer)) => answer,
                        _ => Answer::TemporarilyRejected("the mission did not answer".into()),
                    }
                }
            };
            let body = Body::Answer(WireAnswer::of(&name, epoch, seq, &answer));
            link.send(&session, body).await;
        });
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
        self: &Arc<Self>,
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
            let decoded = wire::decode_signed(&key, &payload, attachment.as_deref(), &checks);
            let (envelope, signed) = match decoded {
                Ok(decoded) => decoded,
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
            if let Body::Command(command) = &envelope.body {
                self.command(session, &envelope, command, signed, gate, &key);
                continue;
            }
            self.deliver(envelope, signed, &key, gate, events);
        }
    }

    fn deliver(
        &self,
        envelope: Envelope,
        signed: bool,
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
                let news = match news {
                    FleetNews::Detection(d) => {
                        match admit_detection(d, signed, self.inputs.min_detection_confidence) {
                            Ok(admitted) => {
                                if admitted.state != d.state
                                    && crate::daemon::inputs::budget_allows(
                                        &self.rejection_log,
                                        "fleet rejections",
                                    )
                                {
                                    log::warn!(
                                        target: "sarpilot::reports",
                                        REPORT_SOURCE = "fleet";
                                        "fleet detection {} of drone {from} {} but unsigned: taken as a possible detection only",
                                        d.id,
                                        d.state.name()
                                    );
                                }
                                FleetNews::Detection(admitted)
                            }
                            Err(error) => return self.rejected(&error, key),
                        }
                    }
                    news => news,
                };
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fleet::MemberStatus;

    const T0: u64 = 1_700_000_000_000_000;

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
        let detection = |at: Vec2| {
            FleetNews::Detection(SharedDetection {
                id: 1,
                position: at,
                sigma_m: 5.0,
                class_id: 0,
                confidence: 0.9,
                state: DetectionState::Confirmed,
            })
        };
        for news in [
            detection(far),
            FleetNews::Looked { centre: far },
            FleetNews::Claim { centre: far },
        ] {
            let got = check_news(&news, &area, 200.0);
            assert!(matches!(got, Err(WireError::OutsideArea { .. })), "{got:?}");
        }
        assert_eq!(
            check_news(&detection(Vec2::new(10.0, 10.0)), &area, 200.0),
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
    fn an_unsigned_detection_is_only_ever_a_possible_one_and_checked_as_a_detectors() {
        let d = |state, confidence| SharedDetection {
            id: 3,
            position: Vec2::new(10.0, 10.0),
            sigma_m: 5.0,
            class_id: 0,
            confidence,
            state,
        };
        for state in [
            DetectionState::Confirmed,
            DetectionState::Rejected,
            DetectionState::Confirming,
            DetectionState::Unconfirmed,
        ] {
            // Signed: as its sender said it.
            assert_eq!(admit_detection(d(state, 0.2), true, 0.5), Ok(d(state, 0.2)));
            // Unsigned: a question at most, and never below the threshold.
            let got = admit_detection(d(state, 0.9), false, 0.5).map(|a| a.state);
            let possible = matches!(
                state,
                DetectionState::Confirming | DetectionState::Unconfirmed
            );
            let expected = if possible {
                state
            } else {
                DetectionState::Unconfirmed
            };
            assert_eq!(got, Ok(expected));
            assert!(admit_detection(d(state, 0.2), false, 0.5).is_err());
            assert!(admit_detection(d(state, f32::NAN), false, 0.5).is_err());
        }
    }

    #[test]
    fn boot_epochs_increase_and_a_boot_from_the_future_is_not_followed() {
        let dir = std::env::temp_dir().join(format!("sarpilot-epoch-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        // The clock went back 10 s since the last boot: the next epoch follows the last.
        let last = utc_now_us() + 10_000_000;
        std::fs::write(dir.join("fleet-epoch"), format!("{last}\n")).expect("write");
        let first = next_epoch(&dir, 30_000_000);
        assert_eq!(first, last + 1);
        assert_eq!(next_epoch(&dir, 30_000_000), first + 1);
        // A last boot far in the future (its clock was wrong): the clock names this one, so
        // that the others, who refuse a boot in their future, hear this drone.
        std::fs::write(dir.join("fleet-epoch"), format!("{}\n", u64::MAX / 2)).expect("write");
        let before = utc_now_us();
        let epoch = next_epoch(&dir, 30_000_000);
        assert!((before..=utc_now_us()).contains(&epoch), "{epoch}");
        assert!(next_epoch(&dir, 30_000_000) > epoch);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
