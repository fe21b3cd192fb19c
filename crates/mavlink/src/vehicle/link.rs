//! The connection: our heartbeat, the autopilot's telemetry, liveness, reconnects and the
//! command protocol (COMMAND_LONG answered by COMMAND_ACK).

use super::state::VehicleState;
use super::{AUTOPILOT_COMPONENT_ID, Frame, Message, ONBOARD_COMPONENT_ID, Signing};
use crate::dialect::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavModeFlag, MavResult, MavState,
    MavType,
};
use log::{info, warn};
use mavlink::MavHeader;
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};
use std::sync::{Arc, RwLock};
use std::time::{Duration, Instant};
use tokio::sync::{Mutex, broadcast, watch};
use tokio::task::JoinHandle;

type Connection = super::transport::Transport;

#[derive(Clone)]
pub struct LinkConfig {
    /// What the link is for, in logs: "vehicle", "ground".
    pub name: &'static str,
    /// A connection URL as the mavlink crate spells it: `udpin:0.0.0.0:14540`,
    /// `udpout:127.0.0.1:14540`, `tcpout:127.0.0.1:5760`, `serial:/dev/ttyAMA0:921600`.
    pub url: String,
    /// Our system id; a companion computer shares the autopilot's.
    pub system_id: u8,
    /// Silence from the autopilot for this long means the link is lost.
    pub heartbeat_timeout: Duration,
    /// How long to wait for a COMMAND_ACK before sending again.
    pub command_timeout: Duration,
    /// Sends of a command after the first.
    pub command_retries: u8,
    /// Wait between attempts to (re)open the connection.
    pub reconnect_delay: Duration,
    /// Sign what we send (the ground link); received frames are checked by their consumer.
    pub signing: Option<Arc<Signing>>,
    /// On a UDP server (`udpin`), who the link answers.
    pub peer: PeerChoice,
}

/// Who a UDP server link answers, and whose frames it believes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeerChoice {
    /// The address the autopilot's frames come from. While the autopilot is heard, frames
    /// from any other address that claim its ids are not believed.
    Autopilot,
    /// The address the link's consumer names with [`VehicleLink::answer`] after checking a
    /// frame (the ground link: a frame that passed the signature check).
    Consumer,
}

impl LinkConfig {
    pub fn new(url: impl Into<String>) -> Self {
        Self {
            name: "vehicle",
            url: url.into(),
            system_id: 1,
            heartbeat_timeout: Duration::from_secs(3),
            command_timeout: Duration::from_millis(1000),
            command_retries: 3,
            reconnect_delay: Duration::from_millis(500),
            signing: None,
            peer: PeerChoice::Autopilot,
        }
    }
}

/// Whether the autopilot is talking to us.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkStatus {
    /// Nothing heard yet.
    Waiting,
    Up,
    /// Silent for longer than the heartbeat timeout.
    Lost,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    #[error("no autopilot heard yet")]
    NoAutopilot,
    #[error("{command:?}: no COMMAND_ACK after {attempts} attempts")]
    Timeout { command: MavCmd, attempts: u8 },
    #[error("{command:?} refused: {result:?}")]
    Rejected { command: MavCmd, result: MavResult },
    #[error("link error: {0}")]
    Link(String),
}

/// Counters for status output and tests.
#[derive(Debug, Default)]
pub struct LinkCounters {
    pub received: AtomicU64,
    pub reconnects: AtomicU64,
    pub receive_errors: AtomicU64,
    pub sent: AtomicU64,
    /// Frames claiming the autopilot's ids from an address that is not the autopilot's.
    pub impostors: AtomicU64,
}

struct Inner {
    config: LinkConfig,
    connection: RwLock<Option<Arc<Connection>>>,
    state: watch::Sender<VehicleState>,
    status: watch::Sender<LinkStatus>,
    acks: broadcast::Sender<(u8, crate::dialect::COMMAND_ACK_DATA)>,
    frames: broadcast::Sender<Arc<Frame>>,
    command_lock: Mutex<()>,
    /// One mission-protocol transfer (a fence download) at a time.
    mission_lock: Mutex<()>,
    counters: LinkCounters,
    /// Packet sequence of frames we serialise ourselves (signed ones).
    raw_sequence: AtomicU8,
}

/// A running link. Cloning shares it; the tasks end when the last clone is dropped.
#[derive(Clone)]
pub struct VehicleLink {
    inner: Arc<Inner>,
    _tasks: Arc<TaskGuard>,
}

/// Aborts its tasks when dropped.
pub(super) struct TaskGuard(Vec<JoinHandle<()>>);

impl TaskGuard {
    pub(super) fn one(task: JoinHandle<()>) -> Self {
        Self(vec![task])
    }
}

impl Drop for TaskGuard {
    fn drop(&mut self) {
        for task in &self.0 {
            task.abort();
        }
    }
}

impl VehicleLink {
    /// Starts the link's tasks; the connection is opened (and reopened) in the background.
    pub fn start(config: LinkConfig) -> Self {
        let inner = Arc::new(Inner {
            config,
            connection: RwLock::new(None),
            state: watch::channel(VehicleState::default()).0,
            status: watch::channel(LinkStatus::Waiting).0,
            acks: broadcast::channel(32).0,
            frames: broadcast::channel(256).0,
            command_lock: Mutex::new(()),
            mission_lock: Mutex::new(()),
            counters: LinkCounters::default(),
            raw_sequence: AtomicU8::new(0),
        });
        let tasks = vec![
            tokio::spawn(receive_loop(inner.clone())),
            tokio::spawn(heartbeat_loop(inner.clone())),
            tokio::spawn(liveness_loop(inner.clone())),
        ];
        Self {
            inner,
            _tasks: Arc::new(TaskGuard(tasks)),
        }
    }

    pub fn config(&self) -> &LinkConfig {
        &self.inner.config
    }

    pub fn state(&self) -> watch::Receiver<VehicleState> {
        self.inner.state.subscribe()
    }

    pub fn snapshot(&self) -> VehicleState {
        self.inner.state.borrow().clone()
    }

    pub fn status(&self) -> watch::Receiver<LinkStatus> {
        self.inner.status.subscribe()
    }

    /// Every frame received, from any system (the autopilot's, and ground stations' that
    /// the autopilot routes to us).
    pub fn frames(&self) -> broadcast::Receiver<Arc<Frame>> {
        self.inner.frames.subscribe()
    }

    /// Sends a frame already serialised (and perhaps signed) by the caller.
    pub async fn send_raw(
        &self,
        raw: &mavlink_core::MAVLinkMessageRaw,
    ) -> Result<(), CommandError> {
        let connection = self.inner.connection.read().ok().and_then(|c| c.clone());
        let Some(connection) = connection else {
            return Err(CommandError::Link("not connected".into()));
        };
        connection.send_raw(raw).await.map_err(CommandError::Link)?;
        self.inner.counters.sent.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    /// Answers `peer` from now on, if this link lets its consumer choose
    /// ([`PeerChoice::Consumer`]) and is a UDP server.
    pub fn answer(&self, peer: std::net::SocketAddr) {
        if self.inner.config.peer != PeerChoice::Consumer {
            return;
        }
        if let Some(connection) = self.inner.connection.read().ok().and_then(|c| c.clone()) {
            connection.answer(peer);
        }
    }

    pub(super) fn mission_lock(&self) -> &Mutex<()> {
        &self.inner.mission_lock
    }

    pub fn counters(&self) -> &LinkCounters {
        &self.inner.counters
    }

    /// Waits until `pred` holds for the state, or `timeout` passes.
    pub async fn wait_for(
        &self,
        timeout: Duration,
        pred: impl FnMut(&VehicleState) -> bool,
    ) -> Option<VehicleState> {
        let mut rx = self.state();
        tokio::time::timeout(timeout, rx.wait_for(pred))
            .await
            .ok()
            .and_then(|r| r.ok().map(|s| s.clone()))
    }

    /// Sends one message as us (our system id, component 191).
    pub async fn send(&self, message: &Message) -> Result<(), CommandError> {
        send(&self.inner, message).await
    }

    /// STATUSTEXT to the autopilot, which forwards it to the ground station.
    pub async fn send_status_text(&self, text: &str) -> Result<(), CommandError> {
        let mut bytes = [0u8; 50];
        for (slot, byte) in bytes.iter_mut().zip(text.bytes()) {
            *slot = byte;
        }
        let message = Message::STATUSTEXT(crate::dialect::STATUSTEXT_DATA {
            severity: crate::dialect::MavSeverity::MAV_SEVERITY_INFO,
            text: bytes.into(),
            ..Default::default()
        });
        self.send(&message).await
    }

    /// The autopilot's (system, component), once heard.
    pub fn autopilot(&self) -> Option<(u8, u8)> {
        self.inner
            .state
            .borrow()
            .system_id
            .map(|s| (s, AUTOPILOT_COMPONENT_ID))
    }

    /// COMMAND_LONG with ACK matching, timeout and retries (incrementing `confirmation`).
    pub async fn command(&self, command: MavCmd, params: [f32; 7]) -> Result<(), CommandError> {
        let (system, component) = self.autopilot().ok_or(CommandError::NoAutopilot)?;
        let _one_at_a_time = self.inner.command_lock.lock().await;
        let mut acks = self.inner.acks.subscribe();
        let config = &self.inner.config;
        let attempts = config.command_retries.saturating_add(1);
        for confirmation in 0..attempts {
            let message = Message::COMMAND_LONG(COMMAND_LONG_DATA {
                param1: params[0],
                param2: params[1],
                param3: params[2],
                param4: params[3],
                param5: params[4],
                param6: params[5],
                param7: params[6],
                command,
                target_system: system,
                target_component: component,
                confirmation,
            });
            send(&self.inner, &message).await?;
            let mut deadline = tokio::time::Instant::now() + config.command_timeout;
            loop {
                let ack = tokio::time::timeout_at(deadline, acks.recv()).await;
                match ack {
                    Err(_elapsed) => break,
                    Ok(Err(broadcast::error::RecvError::Lagged(_))) => continue,
                    Ok(Err(broadcast::error::RecvError::Closed)) => {
                        return Err(CommandError::Link("link closed".into()));
                    }
                    Ok(Ok((from, ack))) if from == system && ack.command == command => {
                        match ack.result {
                            MavResult::MAV_RESULT_ACCEPTED => return Ok(()),
                            // Still working on it: wait for the final answer, no resend.
                            MavResult::MAV_RESULT_IN_PROGRESS => {
                                deadline = tokio::time::Instant::now() + config.command_timeout;
                            }
                            result => return Err(CommandError::Rejected { command, result }),
                        }
                    }
                    Ok(Ok(_)) => {}
                }
            }
        }
        Err(CommandError::Timeout { command, attempts })
    }

    /// Asks the autopilot to send `message_id` at `rate_hz` (MAV_CMD_SET_MESSAGE_INTERVAL).
    pub async fn set_message_rate(
        &self,
        message_id: u32,
        rate_hz: f32,
    ) -> Result<(), CommandError> {
        let interval_us = if rate_hz > 0.0 { 1e6 / rate_hz } else { -1.0 };
        self.command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [message_id as f32, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await
    }
}

async fn send(inner: &Inner, message: &Message) -> Result<(), CommandError> {
    let connection = inner.connection.read().ok().and_then(|c| c.clone());
    let Some(connection) = connection else {
        return Err(CommandError::Link("not connected".into()));
    };
    let header = MavHeader {
        system_id: inner.config.system_id.into(),
        component_id: ONBOARD_COMPONENT_ID,
        sequence: 0,
    };
    let sent = match &inner.config.signing {
        Some(signing) => {
            let header = MavHeader {
                sequence: inner.raw_sequence.fetch_add(1, Ordering::Relaxed),
                ..header
            };
            let frame = signing.frame(header, message);
            connection.send_raw(&frame).await
        }
        None => connection.send(&header, message).await,
    };
    sent.map_err(CommandError::Link)?;
    inner.counters.sent.fetch_add(1, Ordering::Relaxed);
    Ok(())
}

async fn connect(inner: &Inner) -> Arc<Connection> {
    loop {
        match Connection::open(&inner.config.url).await {
            Ok(connection) => {
                let connection = Arc::new(connection);
                if let Ok(mut slot) = inner.connection.write() {
                    *slot = Some(connection.clone());
                }
                info!("{} link open on {}", inner.config.name, inner.config.url);
                return connection;
            }
            Err(error) => {
                warn!(
                    "{} link {}: {error}; retrying",
                    inner.config.name, inner.config.url
                );
                tokio::time::sleep(inner.config.reconnect_delay).await;
            }
        }
    }
}

async fn receive_loop(inner: Arc<Inner>) {
    loop {
        let connection = connect(&inner).await;
        loop {
            match connection.recv().await {
                Ok(received) => {
                    inner.counters.received.fetch_add(1, Ordering::Relaxed);
                    match Frame::decode(received.raw) {
                        Ok(mut frame) => {
                            frame.from = received.from;
                            handle(&inner, &connection, frame);
                        }
                        // A message id outside our dialect, a bad enum value: skip it.
                        Err(_) => {
                            inner
                                .counters
                                .receive_errors
                                .fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
                Err(error) => {
                    // A serial port unplugged, a socket error: reopen, keep the process.
                    inner
                        .counters
                        .receive_errors
                        .fetch_add(1, Ordering::Relaxed);
                    warn!(
                        "{} link receive error: {error}; reconnecting",
                        inner.config.name
                    );
                    break;
                }
            }
        }
        if let Ok(mut slot) = inner.connection.write() {
            *slot = None;
        }
        inner.counters.reconnects.fetch_add(1, Ordering::Relaxed);
        tokio::time::sleep(inner.config.reconnect_delay).await;
    }
}

fn handle(inner: &Inner, connection: &Connection, frame: Frame) {
    let (header, message) = (frame.header, &frame.message);
    let system = u8::try_from(header.system_id).unwrap_or(0);
    let now = Instant::now();
    let mut from_autopilot = false;
    let claims_autopilot = inner
        .state
        .borrow()
        .is_autopilot(system, header.component_id);
    if claims_autopilot && !believed_source(inner, connection, &frame, now) {
        if inner.counters.impostors.fetch_add(1, Ordering::Relaxed) == 0 {
            warn!(
                "{}: frames with the autopilot's ids from {:?}, not from the autopilot's {:?}: ignored",
                inner.config.name,
                frame.from,
                connection.peer()
            );
        }
        return;
    }
    inner.state.send_if_modified(|state| {
        from_autopilot = state.apply(system, header.component_id, message, now);
        from_autopilot
    });
    if from_autopilot
        && inner.config.peer == PeerChoice::Autopilot
        && let Some(from) = frame.from
    {
        connection.answer(from);
    }
    if from_autopilot && let Message::COMMAND_ACK(ack) = &message {
        let _ = inner.acks.send((system, ack.clone()));
    }
    // Nobody listening is fine.
    let _ = inner.frames.send(Arc::new(frame));
}

/// Whether a frame's address may speak for the autopilot: on a UDP server that answers the
/// autopilot, only the autopilot's address does while the autopilot is heard; after a silence
/// as long as the heartbeat timeout (a restarted autopilot may send from another port) the
/// next address the autopilot's frames come from is taken.
fn believed_source(inner: &Inner, connection: &Connection, frame: &Frame, now: Instant) -> bool {
    if inner.config.peer != PeerChoice::Autopilot {
        return true;
    }
    let (Some(from), Some(peer)) = (frame.from, connection.peer()) else {
        return true;
    };
    let heard = inner.state.borrow().last_heard;
    let silent =
        heard.is_none_or(|h| now.saturating_duration_since(h.at) > inner.config.heartbeat_timeout);
    from == peer || silent
}

async fn heartbeat_loop(inner: Arc<Inner>) {
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let heartbeat = Message::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    loop {
        tick.tick().await;
        // Not connected yet: the next beat will go.
        let _ = send(&inner, &heartbeat).await;
    }
}

async fn liveness_loop(inner: Arc<Inner>) {
    let mut tick = tokio::time::interval(Duration::from_millis(100));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        let heard = inner.state.borrow().last_heard;
        let status = match heard {
            None => LinkStatus::Waiting,
            Some(h) if h.at.elapsed() <= inner.config.heartbeat_timeout => LinkStatus::Up,
            Some(_) => LinkStatus::Lost,
        };
        inner.status.send_if_modified(|current| {
            if *current == status {
                return false;
            }
            match status {
                LinkStatus::Up => info!("autopilot link up"),
                LinkStatus::Lost => warn!("autopilot link lost"),
                LinkStatus::Waiting => {}
            }
            *current = status;
            true
        });
    }
}
