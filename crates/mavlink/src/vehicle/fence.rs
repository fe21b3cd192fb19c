//! Reading the autopilot's geofence over the MAVLink mission protocol (mission type FENCE),
//! and noticing when it changes in flight.
//!
//! A download is MISSION_REQUEST_LIST -> MISSION_COUNT, then MISSION_REQUEST_INT -> one
//! MISSION_ITEM_INT per item, then our MISSION_ACK. The ACK matters on PX4: a download is a
//! transfer there, and until the ACK (or 5 s) PX4 refuses a ground station's upload as busy.
//! Both steps are sans-IO state machines ([`Download`], [`ChangeDetector`]); the async glue
//! ([`read_fence`], [`FenceWatcher`]) only moves messages and sleeps.
//!
//! Change detection uses the plan id where the autopilot publishes one: PX4 (since its
//! opaque-id change of October 2023, so v1.15) puts a CRC of the fence in MISSION_COUNT's and
//! MISSION_ACK's opaque_id and streams it in MISSION_CURRENT's fence_id at 1 Hz. ArduPilot's
//! MAVLink has none of these fields, so the fence is polled: the whole fence is read again every
//! `poll_interval` and compared (a count alone misses a moved vertex).

// MISSION_REQUEST and MISSION_ITEM are deprecated in common.xml, but both autopilots still
// speak them (ArduPilot requests upload items with MISSION_REQUEST), so they are handled.
#![allow(deprecated)]

use super::{LinkStatus, Message, ONBOARD_COMPONENT_ID, VehicleLink};
use crate::dialect::{
    MISSION_ACK_DATA, MISSION_ITEM_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA,
    MISSION_REQUEST_LIST_DATA, MavCmd, MavFrame, MavMissionResult, MavMissionType,
};
use log::{info, warn};
pub use sarpilot_core::area::FenceItem;
use sarpilot_core::geo::LatLon;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{Notify, broadcast, watch};

/// How patiently the fence is read and watched.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FenceConfig {
    /// How long one answer is waited for before the request goes again.
    pub request_timeout: Duration,
    /// Sends of one request, the first included.
    pub attempts: u8,
    /// How often the whole fence is read again where the autopilot publishes no plan id.
    pub poll_interval: Duration,
    /// MISSION_CURRENT silent this long: the plan id is not trusted, and the fence is polled.
    pub plan_id_silence: Duration,
    /// The wait before a failed read is tried again.
    pub retry_after: Duration,
}

impl Default for FenceConfig {
    fn default() -> Self {
        Self {
            request_timeout: Duration::from_millis(500),
            attempts: 5,
            poll_interval: Duration::from_secs(3),
            plan_id_silence: Duration::from_secs(3),
            retry_after: Duration::from_secs(1),
        }
    }
}

/// The autopilot's fence as read.
#[derive(Debug, Clone, PartialEq)]
pub struct Fence {
    pub items: Vec<FenceItem>,
    /// The plan id the autopilot gave with it (MISSION_COUNT's opaque_id), if it gives one.
    pub plan_id: Option<u32>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FenceError {
    #[error("no autopilot heard yet")]
    NoAutopilot,
    #[error("the autopilot has no geofence support (MISSION_ACK {0:?})")]
    Unsupported(MavMissionResult),
    #[error("the autopilot denied the fence download (a ground station is uploading)")]
    Denied,
    #[error("the autopilot ended the fence download with {0:?}")]
    Rejected(MavMissionResult),
    #[error("no answer to {request} after {attempts} tries")]
    Timeout { request: String, attempts: u8 },
    #[error("fence item {seq} is malformed: {reason}")]
    Malformed { seq: u16, reason: String },
    #[error("link error: {0}")]
    Link(String),
}

/// What the download wants done after an input.
#[derive(Debug, Default, PartialEq)]
pub struct Step {
    /// Send this to the autopilot.
    pub send: Option<Message>,
    /// The download is over.
    pub done: Option<Result<Fence, FenceError>>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    Count,
    Item(u16),
}

/// One fence download, sans-IO: messages and the time in, messages to send and the result out.
#[derive(Debug)]
pub struct Download {
    autopilot: (u8, u8),
    us: (u8, u8),
    config: FenceConfig,
    stage: Stage,
    count: u16,
    opaque_id: u32,
    items: Vec<FenceItem>,
    sends: u8,
    deadline: Instant,
    finished: bool,
}

impl Download {
    /// Starts a download from `autopilot` (system, component) as `us`; the first message to
    /// send is MISSION_REQUEST_LIST.
    pub fn start(
        autopilot: (u8, u8),
        us: (u8, u8),
        config: FenceConfig,
        now: Instant,
    ) -> (Self, Message) {
        let download = Self {
            autopilot,
            us,
            config,
            stage: Stage::Count,
            count: 0,
            opaque_id: 0,
            items: Vec::new(),
            sends: 1,
            deadline: now + config.request_timeout,
            finished: false,
        };
        let first = download.request();
        (download, first)
    }

    /// When [`handle_timeout`](Self::handle_timeout) is due.
    pub fn deadline(&self) -> Instant {
        self.deadline
    }

    fn request(&self) -> Message {
        let (target_system, target_component) = self.autopilot;
        match self.stage {
            Stage::Count => Message::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                target_system,
                target_component,
                mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            }),
            Stage::Item(seq) => Message::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system,
                target_component,
                mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            }),
        }
    }

    fn describe(&self) -> String {
        match self.stage {
            Stage::Count => "MISSION_REQUEST_LIST (fence)".into(),
            Stage::Item(seq) => format!("MISSION_REQUEST_INT {seq} (fence)"),
        }
    }

    fn finish(&mut self, result: Result<Fence, FenceError>) -> Step {
        self.finished = true;
        let send = result
            .is_ok()
            .then_some(Message::MISSION_ACK(MISSION_ACK_DATA {
                target_system: self.autopilot.0,
                target_component: self.autopilot.1,
                mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
                mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
                opaque_id: 0,
            }));
        Step {
            send,
            done: Some(result),
        }
    }

    fn advance(&mut self, now: Instant) -> Step {
        self.sends = 1;
        self.deadline = now + self.config.request_timeout;
        Step {
            send: Some(self.request()),
            done: None,
        }
    }

    /// One received message, from `from` (system, component).
    pub fn handle(&mut self, from: (u8, u8), message: &Message, now: Instant) -> Step {
        if self.finished || from != self.autopilot {
            return Step::default();
        }
        let for_us = |system: u8, component: u8| {
            (system == self.us.0 || system == 0) && (component == self.us.1 || component == 0)
        };
        use MavMissionType::MAV_MISSION_TYPE_FENCE as FENCE;
        match (message, self.stage) {
            (Message::MISSION_ACK(ack), _)
                if ack.mission_type == FENCE && for_us(ack.target_system, ack.target_component) =>
            {
                match ack.mavtype {
                    MavMissionResult::MAV_MISSION_ACCEPTED => Step::default(),
                    MavMissionResult::MAV_MISSION_UNSUPPORTED => {
                        self.finish(Err(FenceError::Unsupported(ack.mavtype)))
                    }
                    MavMissionResult::MAV_MISSION_DENIED => self.finish(Err(FenceError::Denied)),
                    result => self.finish(Err(FenceError::Rejected(result))),
                }
            }
            (Message::MISSION_COUNT(count), Stage::Count)
                if count.mission_type == FENCE
                    && for_us(count.target_system, count.target_component) =>
            {
                self.count = count.count;
                self.opaque_id = count.opaque_id;
                self.items = Vec::with_capacity(usize::from(count.count));
                if count.count == 0 {
                    let fence = self.fence();
                    return self.finish(Ok(fence));
                }
                self.stage = Stage::Item(0);
                self.advance(now)
            }
            (Message::MISSION_ITEM_INT(item), Stage::Item(seq))
                if item.mission_type == FENCE
                    && item.seq == seq
                    && for_us(item.target_system, item.target_component) =>
            {
                let parsed = item_of_int(item);
                self.take(seq, parsed, now)
            }
            (Message::MISSION_ITEM(item), Stage::Item(seq))
                if item.mission_type == FENCE
                    && item.seq == seq
                    && for_us(item.target_system, item.target_component) =>
            {
                let parsed = item_of_float(item);
                self.take(seq, parsed, now)
            }
            _ => Step::default(),
        }
    }

    fn take(&mut self, seq: u16, parsed: Result<FenceItem, String>, now: Instant) -> Step {
        match parsed {
            Err(reason) => self.finish(Err(FenceError::Malformed { seq, reason })),
            Ok(item) => {
                self.items.push(item);
                if seq + 1 >= self.count {
                    let fence = self.fence();
                    self.finish(Ok(fence))
                } else {
                    self.stage = Stage::Item(seq + 1);
                    self.advance(now)
                }
            }
        }
    }

    fn fence(&self) -> Fence {
        Fence {
            items: self.items.clone(),
            plan_id: (self.opaque_id != 0).then_some(self.opaque_id),
        }
    }

    /// The deadline passed: the request goes again, or the download fails.
    pub fn handle_timeout(&mut self, now: Instant) -> Step {
        if self.finished || now < self.deadline {
            return Step::default();
        }
        if self.sends >= self.config.attempts {
            let request = self.describe();
            let attempts = self.sends;
            return self.finish(Err(FenceError::Timeout { request, attempts }));
        }
        self.sends += 1;
        self.deadline = now + self.config.request_timeout;
        Step {
            send: Some(self.request()),
            done: None,
        }
    }
}

fn is_global(frame: MavFrame) -> bool {
    use MavFrame::*;
    matches!(
        frame,
        MAV_FRAME_GLOBAL
            | MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MAV_FRAME_GLOBAL_INT
            | MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            | MAV_FRAME_GLOBAL_TERRAIN_ALT
            | MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
    )
}

fn item_of_int(item: &MISSION_ITEM_INT_DATA) -> Result<FenceItem, String> {
    let point = LatLon {
        lat_deg: f64::from(item.x) * 1e-7,
        lon_deg: f64::from(item.y) * 1e-7,
    };
    fence_item(item.command, item.frame, item.param1, point)
}

fn item_of_float(item: &MISSION_ITEM_DATA) -> Result<FenceItem, String> {
    let point = LatLon {
        lat_deg: f64::from(item.x),
        lon_deg: f64::from(item.y),
    };
    fence_item(item.command, item.frame, item.param1, point)
}

/// A fence item from the fields of MISSION_ITEM(_INT), or why it cannot be one.
fn fence_item(
    command: MavCmd,
    frame: MavFrame,
    param1: f32,
    point: LatLon,
) -> Result<FenceItem, String> {
    use MavCmd::*;
    let inclusion = match command {
        MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION | MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION => true,
        MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION | MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION => false,
        other => {
            return Ok(FenceItem::Other {
                command: other as u16,
            });
        }
    };
    if !is_global(frame) {
        return Err(format!(
            "{command:?} in frame {frame:?}, not a global frame"
        ));
    }
    if !point.is_valid() {
        return Err(format!(
            "latitude {} / longitude {} out of range",
            point.lat_deg, point.lon_deg
        ));
    }
    let param1 = f64::from(param1);
    if !param1.is_finite() {
        return Err(format!("{command:?} with a non-finite param1"));
    }
    match command {
        MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION | MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION => {
            let rounded = param1.round();
            if !(0.0..=f64::from(u16::MAX)).contains(&rounded) {
                return Err(format!("vertex count {param1}"));
            }
            Ok(FenceItem::Vertex {
                inclusion,
                vertex_count: rounded as u16,
                point,
            })
        }
        _ => {
            if param1 <= 0.0 {
                return Err(format!("circle radius {param1} m"));
            }
            Ok(FenceItem::Circle {
                inclusion,
                centre: point,
                radius_m: param1,
            })
        }
    }
}

/// Downloads the autopilot's whole fence.
pub async fn read_fence(link: &VehicleLink) -> Result<Vec<FenceItem>, FenceError> {
    read_fence_with(link, &FenceConfig::default())
        .await
        .map(|fence| fence.items)
}

/// Downloads the autopilot's whole fence, with its plan id if it gives one.
pub async fn read_fence_with(
    link: &VehicleLink,
    config: &FenceConfig,
) -> Result<Fence, FenceError> {
    let autopilot = link.autopilot().ok_or(FenceError::NoAutopilot)?;
    let us = (link.config().system_id, ONBOARD_COMPONENT_ID);
    // One mission-protocol transfer at a time: a second download would restart the first.
    let _one_at_a_time = link.mission_lock().lock().await;
    let mut frames = link.frames();
    let (mut download, first) = Download::start(autopilot, us, *config, Instant::now());
    let link_error = |e: super::CommandError| FenceError::Link(e.to_string());
    link.send(&first).await.map_err(link_error)?;
    loop {
        let deadline = tokio::time::Instant::from_std(download.deadline());
        let step = match tokio::time::timeout_at(deadline, frames.recv()).await {
            Err(_elapsed) => download.handle_timeout(Instant::now()),
            Ok(Ok(frame)) => {
                let from = (
                    u8::try_from(frame.header.system_id).unwrap_or(0),
                    frame.header.component_id,
                );
                download.handle(from, &frame.message, Instant::now())
            }
            Ok(Err(broadcast::error::RecvError::Lagged(_))) => continue,
            Ok(Err(broadcast::error::RecvError::Closed)) => {
                return Err(FenceError::Link("link closed".into()));
            }
        };
        if let Some(message) = step.send {
            link.send(&message).await.map_err(link_error)?;
        }
        if let Some(result) = step.done {
            return result;
        }
    }
}

/// Decides when to read the fence again, sans-IO: by the plan id where the autopilot
/// publishes one, by polling otherwise.
#[derive(Debug)]
pub struct ChangeDetector {
    config: FenceConfig,
    /// The fence last read, and its plan id (0: none given).
    held: Option<(Vec<FenceItem>, u32)>,
    /// The autopilot has given a non-zero plan id: it publishes them.
    publishes_ids: bool,
    /// The last MISSION_CURRENT's arrival and fence_id.
    last_current: Option<(Instant, u32)>,
    /// A read wanted now or at this time (the first, a retry, a new plan id, a reconnect).
    wanted_at: Option<Instant>,
    /// When polling reads again, where plan ids are not trusted.
    poll_at: Instant,
}

impl ChangeDetector {
    /// A detector that wants a first read now.
    pub fn new(config: FenceConfig, now: Instant) -> Self {
        Self {
            config,
            held: None,
            publishes_ids: false,
            last_current: None,
            wanted_at: Some(now),
            poll_at: now,
        }
    }

    /// Plan ids are trusted while the autopilot has shown it publishes them and MISSION_CURRENT
    /// keeps coming.
    fn ids_trusted(&self, now: Instant) -> bool {
        self.publishes_ids
            && self.last_current.is_some_and(|(at, _)| {
                now.saturating_duration_since(at) <= self.config.plan_id_silence
            })
    }

    /// A MISSION_CURRENT from the autopilot with its fence_id.
    pub fn on_mission_current(&mut self, fence_id: u32, now: Instant) {
        self.last_current = Some((now, fence_id));
        if fence_id != 0 {
            self.publishes_ids = true;
        }
        let held_id = self.held.as_ref().map(|(_, id)| *id);
        if self.publishes_ids && held_id.is_some_and(|id| id != fence_id) {
            self.wanted_at = Some(self.wanted_at.map_or(now, |at| at.min(now)));
        }
    }

    /// A read finished: whether the fence differs from the one held before (the first read
    /// always does).
    pub fn on_read(&mut self, fence: &Fence, now: Instant) -> bool {
        let id = fence.plan_id.unwrap_or(0);
        if id != 0 {
            self.publishes_ids = true;
        }
        let changed = self
            .held
            .as_ref()
            .is_none_or(|(items, held_id)| *items != fence.items || *held_id != id);
        self.held = Some((fence.items.clone(), id));
        self.wanted_at = None;
        self.poll_at = now + self.config.poll_interval;
        changed
    }

    /// A read failed: try again soon.
    pub fn on_read_failed(&mut self, now: Instant) {
        self.wanted_at = Some(now + self.config.retry_after);
    }

    /// The link came back, or a reload was asked for: read at once.
    pub fn on_reconnect(&mut self, now: Instant) {
        self.wanted_at = Some(now);
    }

    /// Whether a read is due now.
    pub fn read_due(&self, now: Instant) -> bool {
        self.next_check(now) <= now
    }

    /// When to look again: a read wanted, the next poll, or the moment the plan id would go
    /// stale (MISSION_CURRENT silent), after which polling takes over.
    pub fn next_check(&self, now: Instant) -> Instant {
        let wanted = self
            .wanted_at
            .unwrap_or(self.poll_at.max(now) + self.config.poll_interval);
        if self.held.is_none() {
            return wanted;
        }
        if self.ids_trusted(now) {
            let stale_at = self.last_current.map_or(now, |(at, _)| {
                at + self.config.plan_id_silence + Duration::from_millis(1)
            });
            wanted.min(stale_at)
        } else {
            wanted.min(self.poll_at)
        }
    }
}

/// Keeps reading the autopilot's fence and publishes it each time it changes: the first read
/// at once, then as [`ChangeDetector`] decides. Failed reads are logged and tried again; the
/// last good fence stays published.
pub struct FenceWatcher {
    latest: watch::Receiver<Option<Fence>>,
    reload: Arc<Notify>,
    _task: Arc<super::link::TaskGuard>,
}

impl FenceWatcher {
    pub fn start(link: VehicleLink, config: FenceConfig) -> Self {
        let (tx, latest) = watch::channel(None);
        let reload = Arc::new(Notify::new());
        let task = tokio::spawn(watch_fence(link, config, tx, reload.clone()));
        Self {
            latest,
            reload,
            _task: Arc::new(super::link::TaskGuard::one(task)),
        }
    }

    /// The fence last read, if any read has succeeded.
    pub fn latest(&self) -> Option<Fence> {
        self.latest.borrow().clone()
    }

    /// A receiver that wakes on every change.
    pub fn subscribe(&self) -> watch::Receiver<Option<Fence>> {
        self.latest.clone()
    }

    /// Waits for the next change; `None` once the watcher has stopped.
    pub async fn changed(&mut self) -> Option<Fence> {
        self.latest.changed().await.ok()?;
        self.latest.borrow_and_update().clone()
    }

    /// Reads the fence again now (before take-off, on the ground's "reload area").
    pub fn reload(&self) {
        self.reload.notify_one();
    }
}

async fn watch_fence(
    link: VehicleLink,
    config: FenceConfig,
    tx: watch::Sender<Option<Fence>>,
    reload: Arc<Notify>,
) {
    let mut frames = link.frames();
    let mut status = link.status();
    let mut detector = ChangeDetector::new(config, Instant::now());
    let mut last_error: Option<FenceError> = None;
    loop {
        let now = Instant::now();
        if link.autopilot().is_some() && detector.read_due(now) {
            match read_fence_with(&link, &config).await {
                Ok(fence) => {
                    last_error = None;
                    if detector.on_read(&fence, Instant::now()) {
                        info!(
                            "autopilot fence: {} items, plan id {:?}",
                            fence.items.len(),
                            fence.plan_id
                        );
                        tx.send_replace(Some(fence));
                    }
                }
                Err(error) => {
                    if last_error.as_ref() != Some(&error) {
                        warn!("reading the autopilot's fence: {error}; trying again");
                    }
                    last_error = Some(error);
                    detector.on_read_failed(Instant::now());
                }
            }
            continue;
        }
        let wake = detector
            .next_check(now)
            .max(now + Duration::from_millis(10));
        tokio::select! {
            _ = tokio::time::sleep_until(tokio::time::Instant::from_std(wake)) => {}
            _ = reload.notified() => detector.on_reconnect(Instant::now()),
            changed = status.changed() => {
                if changed.is_err() {
                    return;
                }
                if *status.borrow_and_update() == LinkStatus::Up {
                    detector.on_reconnect(Instant::now());
                }
            }
            frame = frames.recv() => match frame {
                Ok(frame) => {
                    let from_autopilot = link.autopilot().is_some_and(|(system, component)| {
                        frame.header.system_id == u32::from(system)
                            && frame.header.component_id == component
                    });
                    if from_autopilot && let Message::MISSION_CURRENT(current) = &frame.message {
                        detector.on_mission_current(current.fence_id, Instant::now());
                    }
                }
                Err(broadcast::error::RecvError::Lagged(_)) => {}
                Err(broadcast::error::RecvError::Closed) => return,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dialect::{MISSION_COUNT_DATA, MissionState};

    const AP: (u8, u8) = (1, 1);
    const US: (u8, u8) = (1, 191);

    fn config() -> FenceConfig {
        FenceConfig::default()
    }

    fn count(n: u16, opaque_id: u32) -> Message {
        Message::MISSION_COUNT(MISSION_COUNT_DATA {
            count: n,
            target_system: 1,
            target_component: 191,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            opaque_id,
        })
    }

    fn vertex(seq: u16, count: f32, lat: f64, lon: f64) -> Message {
        Message::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: count,
            x: (lat * 1e7) as i32,
            y: (lon * 1e7) as i32,
            seq,
            command: MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            target_system: 1,
            target_component: 191,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            ..Default::default()
        })
    }

    fn ack(result: MavMissionResult) -> Message {
        Message::MISSION_ACK(MISSION_ACK_DATA {
            target_system: 1,
            target_component: 191,
            mavtype: result,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            opaque_id: 0,
        })
    }

    fn requested(step: &Step) -> Option<u16> {
        match &step.send {
            Some(Message::MISSION_REQUEST_INT(r)) => Some(r.seq),
            _ => None,
        }
    }

    #[test]
    fn a_download_asks_for_each_item_acknowledges_and_gives_the_items_and_plan_id() {
        let t0 = Instant::now();
        let (mut d, first) = Download::start(AP, US, config(), t0);
        assert!(matches!(first, Message::MISSION_REQUEST_LIST(r)
            if r.mission_type == MavMissionType::MAV_MISSION_TYPE_FENCE && r.target_component == 1));
        assert_eq!(requested(&d.handle(AP, &count(3, 77), t0)), Some(0));
        // Another system's items, and a late duplicate, change nothing.
        assert_eq!(
            d.handle((2, 1), &vertex(0, 3.0, 47.0, 8.0), t0),
            Step::default()
        );
        assert_eq!(
            requested(&d.handle(AP, &vertex(0, 3.0, 47.0, 8.0), t0)),
            Some(1)
        );
        assert_eq!(
            d.handle(AP, &vertex(0, 3.0, 47.0, 8.0), t0),
            Step::default()
        );
        assert_eq!(
            requested(&d.handle(AP, &vertex(1, 3.0, 47.1, 8.0), t0)),
            Some(2)
        );
        let last = d.handle(AP, &vertex(2, 3.0, 47.1, 8.1), t0);
        assert!(matches!(last.send, Some(Message::MISSION_ACK(a))
            if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED
                && a.mission_type == MavMissionType::MAV_MISSION_TYPE_FENCE));
        let fence = last.done.expect("done").expect("read");
        assert_eq!(fence.plan_id, Some(77));
        assert_eq!(fence.items.len(), 3);
        assert!(
            matches!(fence.items[1], FenceItem::Vertex { inclusion: true, vertex_count: 3, point }
            if (point.lat_deg - 47.1).abs() < 1e-6)
        );
    }

    #[test]
    fn a_lost_request_goes_again_and_the_download_gives_up_after_its_attempts() {
        let t0 = Instant::now();
        let (mut d, _) = Download::start(AP, US, config(), t0);
        let step = d.handle(AP, &count(2, 0), t0);
        assert_eq!(requested(&step), Some(0));
        let mut t = t0;
        assert_eq!(d.handle_timeout(t), Step::default(), "not yet due");
        for _ in 1..config().attempts {
            t = d.deadline();
            assert_eq!(requested(&d.handle_timeout(t)), Some(0), "resent");
        }
        t = d.deadline();
        let gave_up = d.handle_timeout(t);
        assert_eq!(
            gave_up.done,
            Some(Err(FenceError::Timeout {
                request: "MISSION_REQUEST_INT 0 (fence)".into(),
                attempts: 5
            }))
        );
        assert!(gave_up.send.is_none(), "no ACK for a failed download");
    }

    #[test]
    fn refusals_are_told_apart() {
        let t0 = Instant::now();
        for (result, error) in [
            (
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                FenceError::Unsupported(MavMissionResult::MAV_MISSION_UNSUPPORTED),
            ),
            (MavMissionResult::MAV_MISSION_DENIED, FenceError::Denied),
            (
                MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                FenceError::Rejected(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE),
            ),
        ] {
            let (mut d, _) = Download::start(AP, US, config(), t0);
            assert_eq!(d.handle(AP, &ack(result), t0).done, Some(Err(error)));
        }
        // An empty fence is read at once, and acknowledged.
        let (mut d, _) = Download::start(AP, US, config(), t0);
        let empty = d.handle(AP, &count(0, 0), t0);
        assert!(matches!(empty.send, Some(Message::MISSION_ACK(_))));
        assert_eq!(
            empty.done,
            Some(Ok(Fence {
                items: vec![],
                plan_id: None
            }))
        );
    }

    #[test]
    fn malformed_items_are_named() {
        let t0 = Instant::now();
        let cases = [
            (vertex(0, f32::NAN, 47.0, 8.0), "non-finite"),
            (vertex(0, -4.0, 47.0, 8.0), "vertex count"),
            (vertex(0, 3.0, 97.0, 8.0), "out of range"),
        ];
        for (message, says) in cases {
            let (mut d, _) = Download::start(AP, US, config(), t0);
            d.handle(AP, &count(1, 0), t0);
            match d.handle(AP, &message, t0).done {
                Some(Err(FenceError::Malformed { seq: 0, reason })) => {
                    assert!(reason.contains(says), "{reason}")
                }
                other => panic!("{other:?}"),
            }
        }
        let local = Message::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            command: MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            param1: 30.0,
            frame: MavFrame::MAV_FRAME_LOCAL_NED,
            target_system: 1,
            target_component: 191,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            ..Default::default()
        });
        let (mut d, _) = Download::start(AP, US, config(), t0);
        d.handle(AP, &count(1, 0), t0);
        assert!(matches!(d.handle(AP, &local, t0).done,
            Some(Err(FenceError::Malformed { reason, .. })) if reason.contains("not a global frame")));
        // The return point is kept as another item, not refused.
        let return_point = Message::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            command: MavCmd::MAV_CMD_NAV_FENCE_RETURN_POINT,
            target_system: 1,
            target_component: 191,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            ..Default::default()
        });
        let (mut d, _) = Download::start(AP, US, config(), t0);
        d.handle(AP, &count(1, 0), t0);
        let fence = d
            .handle(AP, &return_point, t0)
            .done
            .expect("done")
            .expect("ok");
        assert_eq!(fence.items, vec![FenceItem::Other { command: 5000 }]);
    }

    fn fence(lat: f64, plan_id: Option<u32>) -> Fence {
        Fence {
            items: vec![FenceItem::Circle {
                inclusion: false,
                centre: LatLon {
                    lat_deg: lat,
                    lon_deg: 8.0,
                },
                radius_m: 20.0,
            }],
            plan_id,
        }
    }

    #[test]
    fn without_plan_ids_the_fence_is_polled_and_compared() {
        let t0 = Instant::now();
        let mut d = ChangeDetector::new(config(), t0);
        assert!(d.read_due(t0));
        assert!(d.on_read(&fence(47.0, None), t0), "the first read is news");
        // ArduPilot's MISSION_CURRENT (if streamed at all) carries no fence_id.
        d.on_mission_current(0, t0);
        let poll = config().poll_interval;
        assert!(!d.read_due(t0 + poll / 2));
        assert!(d.read_due(t0 + poll));
        assert!(!d.on_read(&fence(47.0, None), t0 + poll), "same fence");
        assert!(
            d.on_read(&fence(47.001, None), t0 + poll * 2),
            "a moved circle"
        );
    }

    #[test]
    fn with_plan_ids_a_new_id_reads_at_once_and_a_silent_stream_falls_back_to_polling() {
        let t0 = Instant::now();
        let mut d = ChangeDetector::new(config(), t0);
        assert!(d.on_read(&fence(47.0, Some(11)), t0));
        let s = Duration::from_secs(1);
        for i in 1..=8 {
            d.on_mission_current(11, t0 + s * i);
            assert!(
                !d.read_due(t0 + s * i),
                "no polling while the ids stream ({i} s)"
            );
        }
        d.on_mission_current(12, t0 + s * 9);
        assert!(d.read_due(t0 + s * 9), "a new fence_id is read at once");
        assert!(d.on_read(&fence(47.0005, Some(12)), t0 + s * 9));
        assert!(!d.read_due(t0 + s * 10));
        // MISSION_CURRENT stops: after plan_id_silence the fence is polled.
        let silent = t0 + s * 9 + config().plan_id_silence + config().poll_interval;
        assert!(d.read_due(silent));
        let _ = MissionState::MISSION_STATE_NO_MISSION;
    }

    #[test]
    fn an_empty_px4_fence_is_polled_until_an_id_appears() {
        let t0 = Instant::now();
        let mut d = ChangeDetector::new(config(), t0);
        assert!(d.on_read(
            &Fence {
                items: vec![],
                plan_id: None
            },
            t0
        ));
        d.on_mission_current(0, t0);
        assert!(d.read_due(t0 + config().poll_interval));
        d.on_mission_current(5, t0 + Duration::from_millis(100));
        assert!(
            d.read_due(t0 + Duration::from_millis(100)),
            "an id where none was"
        );
    }
}
