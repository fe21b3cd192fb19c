//! The simulated autopilot's geofence and the mission protocol that carries it (mission type
//! FENCE), sans I/O: messages and the wall clock in, replies out. Each flavour keeps the rules
//! of its own source, and nothing here is shared with the daemon's fence client:
//! - PX4 (`src/modules/mavlink/mavlink_mission.cpp`): at most 64 items (dataman's
//!   DM_KEY_FENCE_POINTS_MAX); a polygon vertex with a vertex count below 3 is refused at that
//!   item with MAV_MISSION_ERROR; the item request is resent every 250 ms and a transfer
//!   silent for 5 s is dropped ("Operation timeout", no ACK); a download is a transfer too
//!   (the state machine answers item requests only after MISSION_REQUEST_LIST, until the
//!   ground's MISSION_ACK); the plan id is a CRC32 of the items, returned in MISSION_ACK's and
//!   MISSION_COUNT's opaque_id and streamed in MISSION_CURRENT's fence_id at 1 Hz.
//! - ArduPilot (`libraries/GCS_MAVLink/MissionItemProtocol*.cpp`, `AC_PolyFence_loader.cpp`):
//!   at most 84 items; items are requested with the legacy MISSION_REQUEST, resent after 1 s,
//!   the upload cancelled after 8 s of silence (OPERATION_CANCELLED); items are converted as
//!   they come (frame, finite param1, vertex count 0..255) but the fence is validated only
//!   when complete (vertex count below 3, a polygon's vertices not in a row, a non-positive
//!   radius: MAV_MISSION_ERROR, with the reason as STATUSTEXT); downloads are stateless and
//!   refused with DENIED while an upload runs; no plan id (its MAVLink has no opaque_id nor
//!   fence_id).

// MISSION_REQUEST and MISSION_ITEM are deprecated in common.xml, but both autopilots still
// speak them (ArduPilot requests upload items with MISSION_REQUEST), so they are handled.
#![allow(deprecated)]

use super::Autopilot;
use sarpilot_mavlink::dialect::*;
use sarpilot_mavlink::vehicle::Message;

/// Which port a message came in on, and a reply goes out of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// The companion computer's port (`--listen`).
    Companion,
    /// The ground station's telemetry port (`--telemetry`).
    Ground,
}

impl Channel {
    fn index(self) -> usize {
        match self {
            Channel::Companion => 0,
            Channel::Ground => 1,
        }
    }
}

/// The system and component a message came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Peer {
    pub system: u8,
    pub component: u8,
}

/// A message to send, and where.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    pub channel: Channel,
    pub message: Message,
}

/// One stored fence item, as the autopilot keeps it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StoredItem {
    pub command: MavCmd,
    pub frame: MavFrame,
    pub param1: f32,
    /// Latitude and longitude, degrees x 1e7.
    pub lat_e7: i32,
    pub lon_e7: i32,
    pub alt: f32,
}

const MISSION_PLANNER_COMPONENT: u8 = 190;

struct Rules {
    max_items: u16,
    /// Resend the item request when no item came for this long.
    request_resend_s: f64,
    /// Drop a transfer silent for this long.
    transfer_timeout_s: f64,
}

fn rules(autopilot: Autopilot) -> Rules {
    match autopilot {
        Autopilot::Px4 => Rules {
            max_items: 64,
            request_resend_s: 0.25,
            transfer_timeout_s: 5.0,
        },
        Autopilot::ArduCopter => Rules {
            max_items: 84,
            request_resend_s: 1.0,
            transfer_timeout_s: 8.0,
        },
    }
}

struct Upload {
    partner: Peer,
    channel: Channel,
    count: u16,
    next: u16,
    items: Vec<StoredItem>,
    last_received_s: f64,
    last_request_s: f64,
}

/// PX4's download state (SENDLIST); ArduPilot keeps none.
struct Download {
    partner: Peer,
    channel: Channel,
    next: u16,
    count: u16,
    last_received_s: f64,
}

/// The fence an autopilot holds, and its side of the mission protocol for it.
pub struct FenceServer {
    autopilot: Autopilot,
    system_id: u8,
    rules: Rules,
    stored: Vec<StoredItem>,
    plan_id: u32,
    upload: Option<Upload>,
    download: Option<Download>,
    /// PX4 answers in MISSION_ITEM_INT / MISSION_REQUEST_INT once a peer on that port spoke
    /// the int messages, in the float ones before (one mission manager per MAVLink instance).
    int_mode: [bool; 2],
    /// PX4 acknowledges the last item again when it comes twice (its ACK was lost).
    last_upload: Option<(Peer, u16)>,
    legacy_request_warned: bool,
}

impl FenceServer {
    pub fn new(autopilot: Autopilot, system_id: u8) -> Self {
        Self {
            autopilot,
            system_id,
            rules: rules(autopilot),
            stored: Vec::new(),
            plan_id: 0,
            upload: None,
            download: None,
            int_mode: [false; 2],
            last_upload: None,
            legacy_request_warned: false,
        }
    }

    /// The fence held now.
    pub fn items(&self) -> &[StoredItem] {
        &self.stored
    }

    /// The id the autopilot publishes for its fence: PX4's CRC32, 0 for no fence, and always
    /// 0 for ArduPilot (which has no plan ids).
    pub fn plan_id(&self) -> u32 {
        self.plan_id
    }

    /// Replaces the fence outright (a fence already on the SD card at boot).
    pub fn load(&mut self, items: Vec<StoredItem>) {
        self.stored = items;
        self.plan_id = self.id_of_stored();
    }

    /// A reboot: transfers are gone, the stored fence stays.
    pub fn reboot(&mut self) {
        self.upload = None;
        self.download = None;
        self.int_mode = [false; 2];
        self.last_upload = None;
    }

    /// MISSION_CURRENT as this autopilot streams it (no mission loaded).
    pub fn mission_current(&self) -> Message {
        Message::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: 0,
            total: u16::MAX,
            mission_state: MissionState::MISSION_STATE_NO_MISSION,
            fence_id: self.plan_id,
            ..Default::default()
        })
    }

    fn addressed_to_us(&self, system: u8, component: u8) -> bool {
        let own = sarpilot_mavlink::vehicle::AUTOPILOT_COMPONENT_ID;
        match self.autopilot {
            Autopilot::Px4 => {
                system == self.system_id && [own, MISSION_PLANNER_COMPONENT, 0].contains(&component)
            }
            Autopilot::ArduCopter => {
                (system == self.system_id || system == 0) && (component == own || component == 0)
            }
        }
    }

    /// One received message. Anything that is not the fence's mission protocol is ignored.
    pub fn handle(
        &mut self,
        channel: Channel,
        from: Peer,
        message: &Message,
        now_s: f64,
    ) -> Vec<Reply> {
        use MavMissionType::MAV_MISSION_TYPE_FENCE as FENCE;
        let mut out = Vec::new();
        match message {
            Message::MISSION_COUNT(m)
                if m.mission_type == FENCE
                    && self.addressed_to_us(m.target_system, m.target_component) =>
            {
                self.on_count(channel, from, m.count, now_s, &mut out);
            }
            Message::MISSION_ITEM_INT(m)
                if m.mission_type == FENCE
                    && self.addressed_to_us(m.target_system, m.target_component) =>
            {
                self.int_mode[channel.index()] = true;
                self.on_item(channel, from, item_of_int(m), m.seq, now_s, &mut out);
            }
            Message::MISSION_ITEM(m)
                if m.mission_type == FENCE
                    && self.addressed_to_us(m.target_system, m.target_component) =>
            {
                self.int_mode[channel.index()] = false;
                self.on_item(channel, from, item_of_float(m), m.seq, now_s, &mut out);
            }
            Message::MISSION_REQUEST_LIST(m)
                if m.mission_type == FENCE
                    && self.addressed_to_us(m.target_system, m.target_component) =>
            {
                self.on_request_list(channel, from, now_s, &mut out);
            }
            Message::MISSION_REQUEST_INT(m)
                if m.mission_type == FENCE
                    && self.addressed_to_us(m.target_system, m.target_component) =>
            {
                self.int_mode[channel.index()] = true;
                self.on_request(channel, from, m.seq, true, now_s, &mut out);
            }
            Message::MISSION_REQUEST(m)
                if m.mission_type == FENCE
                    && self.addressed_to_us(m.target_system, m.target_component) =>
            {
                self.int_mode[channel.index()] = false;
                self.on_request(channel, from, m.seq, false, now_s, &mut out);
            }
            Message::MISSION_ACK(m)
                if m.mission_type == FENCE
                    && self.addressed_to_us(m.target_system, m.target_component)
                    && self.download.as_ref().is_some_and(|d| d.partner == from) =>
            {
                self.download = None;
            }
            Message::MISSION_CLEAR_ALL(m)
                if self.addressed_to_us(m.target_system, m.target_component)
                    && (m.mission_type == FENCE
                        || m.mission_type == MavMissionType::MAV_MISSION_TYPE_ALL) =>
            {
                self.on_clear(channel, from, &mut out);
            }
            _ => {}
        }
        out
    }

    /// Resends and timeouts; call often (every physics step).
    pub fn poll(&mut self, now_s: f64) -> Vec<Reply> {
        let mut out = Vec::new();
        if let Some(d) = &self.download
            && now_s - d.last_received_s > self.rules.transfer_timeout_s
        {
            let channel = d.channel;
            self.download = None;
            out.push(text(
                channel,
                MavSeverity::MAV_SEVERITY_CRITICAL,
                "Operation timeout",
            ));
        }
        let Some(u) = &mut self.upload else {
            return out;
        };
        if now_s - u.last_received_s > self.rules.transfer_timeout_s {
            let (channel, partner) = (u.channel, u.partner);
            self.upload = None;
            match self.autopilot {
                Autopilot::Px4 => out.push(text(
                    channel,
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    "Operation timeout",
                )),
                Autopilot::ArduCopter => {
                    out.push(text(
                        channel,
                        MavSeverity::MAV_SEVERITY_WARNING,
                        "Fence upload timeout",
                    ));
                    out.push(ack(
                        channel,
                        partner,
                        MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
                        0,
                    ));
                }
            }
        } else if now_s - u.last_request_s > self.rules.request_resend_s {
            u.last_request_s = now_s;
            let (channel, partner, seq) = (u.channel, u.partner, u.next);
            out.push(self.request(channel, partner, seq));
        }
        out
    }

    fn request(&self, channel: Channel, to: Peer, seq: u16) -> Reply {
        let int = match self.autopilot {
            Autopilot::Px4 => self.int_mode[channel.index()],
            // ArduPilot's queued_request_send only ever sends MISSION_REQUEST.
            Autopilot::ArduCopter => false,
        };
        let message = if int {
            Message::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: to.system,
                target_component: to.component,
                mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            })
        } else {
            Message::MISSION_REQUEST(MISSION_REQUEST_DATA {
                seq,
                target_system: to.system,
                target_component: to.component,
                mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            })
        };
        Reply { channel, message }
    }

    fn on_count(
        &mut self,
        channel: Channel,
        from: Peer,
        count: u16,
        now_s: f64,
        out: &mut Vec<Reply>,
    ) {
        match self.autopilot {
            Autopilot::Px4 => {
                if self.download.is_some() {
                    out.push(text(
                        channel,
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        "WPM: IGN MISSION_COUNT: Busy",
                    ));
                    out.push(ack(channel, from, MavMissionResult::MAV_MISSION_ERROR, 0));
                    return;
                }
                if let Some(u) = &mut self.upload {
                    if u.partner != from {
                        out.push(ack(channel, from, MavMissionResult::MAV_MISSION_ERROR, 0));
                    } else if u.next == 0 {
                        // Our first request was lost: ask again.
                        u.last_received_s = now_s;
                        u.last_request_s = now_s;
                        let (c, p) = (u.channel, u.partner);
                        out.push(self.request(c, p, 0));
                    } else {
                        out.push(text(
                            channel,
                            MavSeverity::MAV_SEVERITY_CRITICAL,
                            "WPM: REJ. CMD: Busy",
                        ));
                        out.push(ack(channel, from, MavMissionResult::MAV_MISSION_ERROR, 0));
                    }
                    return;
                }
            }
            Autopilot::ArduCopter => {
                if let Some(u) = &self.upload
                    && u.partner != from
                {
                    out.push(ack(channel, from, MavMissionResult::MAV_MISSION_DENIED, 0));
                    return;
                }
                // The same partner may restart its upload.
                self.upload = None;
            }
        }
        if count > self.rules.max_items {
            out.push(ack(
                channel,
                from,
                MavMissionResult::MAV_MISSION_NO_SPACE,
                0,
            ));
            if self.autopilot == Autopilot::ArduCopter {
                let says = format!("Only {} items are supported", self.rules.max_items);
                out.push(text(channel, MavSeverity::MAV_SEVERITY_WARNING, &says));
            }
            return;
        }
        if count == 0 {
            self.load(Vec::new());
            out.push(ack(
                channel,
                from,
                MavMissionResult::MAV_MISSION_ACCEPTED,
                0,
            ));
            return;
        }
        self.last_upload = None;
        self.upload = Some(Upload {
            partner: from,
            channel,
            count,
            next: 0,
            items: Vec::with_capacity(usize::from(count)),
            last_received_s: now_s,
            last_request_s: now_s,
        });
        out.push(self.request(channel, from, 0));
    }

    fn on_item(
        &mut self,
        channel: Channel,
        from: Peer,
        item: StoredItem,
        seq: u16,
        now_s: f64,
        out: &mut Vec<Reply>,
    ) {
        let autopilot = self.autopilot;
        let Some(upload) = &mut self.upload else {
            match autopilot {
                Autopilot::Px4 if self.last_upload == Some((from, seq)) => {
                    out.push(ack(
                        channel,
                        from,
                        MavMissionResult::MAV_MISSION_ACCEPTED,
                        self.plan_id,
                    ));
                }
                Autopilot::Px4 => {
                    out.push(text(
                        channel,
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        "IGN MISSION_ITEM: No transfer",
                    ));
                    out.push(ack(channel, from, MavMissionResult::MAV_MISSION_ERROR, 0));
                }
                Autopilot::ArduCopter => {
                    out.push(ack(channel, from, MavMissionResult::MAV_MISSION_ERROR, 0));
                }
            }
            return;
        };
        match autopilot {
            Autopilot::Px4 => {
                if upload.partner != from {
                    out.push(text(
                        channel,
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        "REJ. MIS ITEM: partner id mismatch",
                    ));
                    return;
                }
                upload.last_received_s = now_s;
                if seq != upload.next {
                    // Not the one asked for: ignored, the request is resent on time.
                    return;
                }
            }
            Autopilot::ArduCopter => {
                if seq != upload.next {
                    out.push(ack(
                        channel,
                        from,
                        MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                        0,
                    ));
                    return;
                }
                if upload.partner != from {
                    out.push(ack(channel, from, MavMissionResult::MAV_MISSION_DENIED, 0));
                    return;
                }
            }
        }
        let verdict = match autopilot {
            Autopilot::Px4 => px4_item_verdict(&item),
            Autopilot::ArduCopter => ardupilot_item_verdict(&item),
        };
        if verdict != MavMissionResult::MAV_MISSION_ACCEPTED {
            // PX4 says an unparsable item as text; its vertex-count check only logs on the
            // console ("Fence: too few vertices") and answers MAV_MISSION_ERROR.
            if autopilot == Autopilot::Px4 && verdict != MavMissionResult::MAV_MISSION_ERROR {
                out.push(text(
                    channel,
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    "IGN MISSION_ITEM: Invalid item",
                ));
            }
            out.push(ack(channel, from, verdict, 0));
            self.upload = None;
            return;
        }
        upload.items.push(item);
        upload.next += 1;
        upload.last_received_s = now_s;
        upload.last_request_s = now_s;
        if upload.next < upload.count {
            let next = upload.next;
            out.push(self.request(channel, from, next));
            return;
        }
        let Some(done) = self.upload.take() else {
            return;
        };
        if autopilot == Autopilot::ArduCopter
            && let Err(reason) = ardupilot_validate(&done.items)
        {
            out.push(text(channel, MavSeverity::MAV_SEVERITY_WARNING, &reason));
            out.push(text(
                channel,
                MavSeverity::MAV_SEVERITY_WARNING,
                "Fence validation failed",
            ));
            out.push(ack(channel, from, MavMissionResult::MAV_MISSION_ERROR, 0));
            return;
        }
        self.load(done.items);
        self.last_upload = Some((from, seq));
        out.push(ack(
            channel,
            from,
            MavMissionResult::MAV_MISSION_ACCEPTED,
            self.plan_id,
        ));
    }

    fn on_request_list(&mut self, channel: Channel, from: Peer, now_s: f64, out: &mut Vec<Reply>) {
        let count = self.stored.len() as u16;
        match self.autopilot {
            Autopilot::Px4 => {
                if self.download.as_ref().is_some_and(|d| d.next == d.count) {
                    // Everything was sent but the ACK never came: a new download may start.
                    self.download = None;
                }
                let busy = self.upload.is_some()
                    || self.download.as_ref().is_some_and(|d| d.partner != from);
                if busy {
                    out.push(text(
                        channel,
                        MavSeverity::MAV_SEVERITY_INFO,
                        "Mission download request ignored, already active",
                    ));
                    return;
                }
                self.download = Some(Download {
                    partner: from,
                    channel,
                    next: 0,
                    count,
                    last_received_s: now_s,
                });
            }
            Autopilot::ArduCopter => {
                if self.upload.is_some() {
                    out.push(ack(channel, from, MavMissionResult::MAV_MISSION_DENIED, 0));
                    return;
                }
            }
        }
        out.push(Reply {
            channel,
            message: Message::MISSION_COUNT(MISSION_COUNT_DATA {
                count,
                target_system: from.system,
                target_component: from.component,
                mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
                opaque_id: self.plan_id,
            }),
        });
    }

    fn on_request(
        &mut self,
        channel: Channel,
        from: Peer,
        seq: u16,
        int: bool,
        now_s: f64,
        out: &mut Vec<Reply>,
    ) {
        match self.autopilot {
            Autopilot::Px4 => {
                let Some(d) = &mut self.download else {
                    // "Silently ignore this as some OSDs have buggy mission protocol
                    // implementations"; busy with an upload is said as text.
                    if self.upload.is_some() {
                        out.push(text(
                            channel,
                            MavSeverity::MAV_SEVERITY_CRITICAL,
                            "WPM: REJ. CMD: Busy",
                        ));
                    }
                    return;
                };
                if d.partner != from {
                    out.push(text(
                        channel,
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        "WPM: REJ. CMD: partner id mismatch",
                    ));
                    return;
                }
                d.last_received_s = now_s;
                if seq == d.next && d.next < d.count {
                    d.next += 1;
                } else if d.next == 0 || seq != d.next - 1 {
                    self.download = None;
                    out.push(ack(channel, from, MavMissionResult::MAV_MISSION_ERROR, 0));
                    out.push(text(
                        channel,
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        "WPM: REJ. CMD: Req. WP was unexpected",
                    ));
                    return;
                }
            }
            Autopilot::ArduCopter => {
                if self.upload.is_some() {
                    out.push(ack(channel, from, MavMissionResult::MAV_MISSION_DENIED, 0));
                    return;
                }
                if usize::from(seq) >= self.stored.len() {
                    out.push(ack(
                        channel,
                        from,
                        MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                        0,
                    ));
                    return;
                }
                if !int && !self.legacy_request_warned {
                    self.legacy_request_warned = true;
                    out.push(text(
                        channel,
                        MavSeverity::MAV_SEVERITY_WARNING,
                        "got MISSION_REQUEST; use MISSION_REQUEST_INT!",
                    ));
                }
            }
        }
        let Some(stored) = self.stored.get(usize::from(seq)).copied() else {
            out.push(ack(channel, from, MavMissionResult::MAV_MISSION_ERROR, 0));
            return;
        };
        // ArduPilot answers in MAV_FRAME_GLOBAL at altitude 0, whatever was uploaded.
        let (frame, alt) = match self.autopilot {
            Autopilot::Px4 => (stored.frame, stored.alt),
            Autopilot::ArduCopter => (MavFrame::MAV_FRAME_GLOBAL, 0.0),
        };
        let message = if int {
            Message::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                param1: stored.param1,
                x: stored.lat_e7,
                y: stored.lon_e7,
                z: alt,
                seq,
                command: stored.command,
                target_system: from.system,
                target_component: from.component,
                frame,
                mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
                ..Default::default()
            })
        } else {
            Message::MISSION_ITEM(MISSION_ITEM_DATA {
                param1: stored.param1,
                x: (f64::from(stored.lat_e7) * 1e-7) as f32,
                y: (f64::from(stored.lon_e7) * 1e-7) as f32,
                z: alt,
                seq,
                command: stored.command,
                target_system: from.system,
                target_component: from.component,
                frame,
                mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
                ..Default::default()
            })
        };
        out.push(Reply { channel, message });
    }

    fn on_clear(&mut self, channel: Channel, from: Peer, out: &mut Vec<Reply>) {
        let busy = self.upload.is_some() || self.download.is_some();
        match self.autopilot {
            Autopilot::Px4 if busy => {
                out.push(text(
                    channel,
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    "WPM: IGN CLEAR CMD: Busy",
                ));
            }
            Autopilot::ArduCopter if self.upload.is_some() => {
                out.push(ack(channel, from, MavMissionResult::MAV_MISSION_ERROR, 0));
            }
            _ => {
                self.load(Vec::new());
                out.push(ack(
                    channel,
                    from,
                    MavMissionResult::MAV_MISSION_ACCEPTED,
                    0,
                ));
            }
        }
    }

    fn id_of_stored(&self) -> u32 {
        match self.autopilot {
            Autopilot::Px4 if !self.stored.is_empty() => plan_crc(&self.stored),
            _ => 0,
        }
    }
}

fn item_of_int(m: &MISSION_ITEM_INT_DATA) -> StoredItem {
    StoredItem {
        command: m.command,
        frame: m.frame,
        param1: m.param1,
        lat_e7: m.x,
        lon_e7: m.y,
        alt: m.z,
    }
}

fn item_of_float(m: &MISSION_ITEM_DATA) -> StoredItem {
    StoredItem {
        command: m.command,
        frame: m.frame,
        param1: m.param1,
        lat_e7: (f64::from(m.x) * 1e7).round() as i32,
        lon_e7: (f64::from(m.y) * 1e7).round() as i32,
        alt: m.z,
    }
}

fn is_vertex(command: MavCmd) -> bool {
    matches!(
        command,
        MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
            | MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    )
}

fn is_circle(command: MavCmd) -> bool {
    matches!(
        command,
        MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION | MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
    )
}

/// PX4's parse_mavlink_mission_item and its fence check, item by item.
fn px4_item_verdict(item: &StoredItem) -> MavMissionResult {
    use MavFrame::*;
    if !matches!(
        item.frame,
        MAV_FRAME_GLOBAL
            | MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MAV_FRAME_GLOBAL_INT
            | MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    ) {
        return MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME;
    }
    if is_vertex(item.command) {
        // vertex_count = (uint16_t)(param1 + 0.5f); fewer than 3 fails the feasibility check.
        if (item.param1 + 0.5) < 3.0 || item.param1.is_nan() {
            return MavMissionResult::MAV_MISSION_ERROR;
        }
        return MavMissionResult::MAV_MISSION_ACCEPTED;
    }
    if is_circle(item.command) || item.command == MavCmd::MAV_CMD_NAV_FENCE_RETURN_POINT {
        return MavMissionResult::MAV_MISSION_ACCEPTED;
    }
    MavMissionResult::MAV_MISSION_UNSUPPORTED
}

/// ArduPilot's convert_MISSION_ITEM_INT_to_AC_PolyFenceItem, item by item.
fn ardupilot_item_verdict(item: &StoredItem) -> MavMissionResult {
    use MavFrame::*;
    if !matches!(
        item.frame,
        MAV_FRAME_GLOBAL
            | MAV_FRAME_GLOBAL_INT
            | MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            | MAV_FRAME_GLOBAL_TERRAIN_ALT
            | MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
    ) {
        return MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME;
    }
    if !item.param1.is_finite() {
        return MavMissionResult::MAV_MISSION_INVALID_PARAM1;
    }
    if is_vertex(item.command) {
        if !(0.0..=255.0).contains(&item.param1) {
            return MavMissionResult::MAV_MISSION_INVALID_PARAM1;
        }
        return MavMissionResult::MAV_MISSION_ACCEPTED;
    }
    if is_circle(item.command) || item.command == MavCmd::MAV_CMD_NAV_FENCE_RETURN_POINT {
        return MavMissionResult::MAV_MISSION_ACCEPTED;
    }
    MavMissionResult::MAV_MISSION_UNSUPPORTED
}

/// AC_PolyFence_loader::validate_fence on the whole upload; the reason as ArduPilot says it.
fn ardupilot_validate(items: &[StoredItem]) -> Result<(), String> {
    let mut expecting: Option<(MavCmd, u8)> = None;
    let mut left = 0u8;
    let mut return_points = 0;
    for item in items {
        if is_vertex(item.command) {
            // The vertex count is stored as a uint8_t, truncated.
            let count = item.param1 as u8;
            if count < 3 {
                return Err(format!("Invalid vertex count ({count})"));
            }
            match expecting {
                Some((command, want)) if left > 0 => {
                    if command != item.command {
                        return Err(format!(
                            "Received incorrect vertex type (want={} got={})",
                            command as u32, item.command as u32
                        ));
                    }
                    if want != count {
                        return Err(format!("Unexpected vertex count want={want} got={count}"));
                    }
                }
                _ => {
                    expecting = Some((item.command, count));
                    left = count;
                }
            }
            left -= 1;
        } else {
            if left > 0 {
                return Err("Received incorrect type".into());
            }
            // NaN is not a positive radius either.
            if is_circle(item.command)
                && item.param1.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
            {
                return Err("Non-positive circle radius".into());
            }
            if item.command == MavCmd::MAV_CMD_NAV_FENCE_RETURN_POINT {
                return_points += 1;
                if return_points > 1 {
                    return Err("Multiple return points".into());
                }
            }
        }
        if item.lat_e7.unsigned_abs() > 900_000_000 || item.lon_e7.unsigned_abs() > 1_800_000_000 {
            return Err("Bad lat or lon".into());
        }
    }
    if left > 0 {
        return Err("Incorrect item count".into());
    }
    Ok(())
}

/// A CRC-32 (IEEE) over the items, as PX4's plan id is one over its items: the same fence
/// gives the same id, any change another.
fn plan_crc(items: &[StoredItem]) -> u32 {
    let mut crc = !0u32;
    for item in items {
        let mut bytes = Vec::with_capacity(24);
        bytes.extend_from_slice(&(item.command as u32).to_le_bytes());
        bytes.extend_from_slice(&(item.frame as u32).to_le_bytes());
        bytes.extend_from_slice(&item.param1.to_le_bytes());
        bytes.extend_from_slice(&item.lat_e7.to_le_bytes());
        bytes.extend_from_slice(&item.lon_e7.to_le_bytes());
        bytes.extend_from_slice(&item.alt.to_le_bytes());
        for byte in bytes {
            crc ^= u32::from(byte);
            for _ in 0..8 {
                let mask = (crc & 1).wrapping_neg();
                crc = (crc >> 1) ^ (0xEDB8_8320 & mask);
            }
        }
    }
    // 0 means "no fence" on the wire.
    (!crc).max(1)
}

fn ack(channel: Channel, to: Peer, result: MavMissionResult, opaque_id: u32) -> Reply {
    Reply {
        channel,
        message: Message::MISSION_ACK(MISSION_ACK_DATA {
            target_system: to.system,
            target_component: to.component,
            mavtype: result,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            opaque_id,
        }),
    }
}

fn text(channel: Channel, severity: MavSeverity, says: &str) -> Reply {
    Reply {
        channel,
        message: Message::STATUSTEXT(STATUSTEXT_DATA {
            severity,
            text: says.into(),
            ..Default::default()
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GROUND: Peer = Peer {
        system: 255,
        component: 190,
    };
    const OTHER: Peer = Peer {
        system: 254,
        component: 190,
    };

    fn vertex(inclusion: bool, count: f32, lat_e7: i32, lon_e7: i32) -> StoredItem {
        StoredItem {
            command: if inclusion {
                MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
            } else {
                MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
            },
            frame: MavFrame::MAV_FRAME_GLOBAL_INT,
            param1: count,
            lat_e7,
            lon_e7,
            alt: 0.0,
        }
    }

    fn circle(radius: f32) -> StoredItem {
        StoredItem {
            command: MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            frame: MavFrame::MAV_FRAME_GLOBAL_INT,
            param1: radius,
            lat_e7: 473_977_000,
            lon_e7: 85_456_000,
            alt: 0.0,
        }
    }

    fn triangle() -> Vec<StoredItem> {
        (0..3)
            .map(|i| vertex(true, 3.0, 473_970_000 + i * 1000, 85_450_000 + i * 700))
            .collect()
    }

    fn count(n: u16) -> Message {
        Message::MISSION_COUNT(MISSION_COUNT_DATA {
            count: n,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            opaque_id: 0,
        })
    }

    fn item(seq: u16, i: &StoredItem) -> Message {
        Message::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: i.param1,
            x: i.lat_e7,
            y: i.lon_e7,
            z: i.alt,
            seq,
            command: i.command,
            target_system: 1,
            target_component: 1,
            frame: i.frame,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            ..Default::default()
        })
    }

    fn acks(replies: &[Reply]) -> Vec<(MavMissionResult, u32)> {
        replies
            .iter()
            .filter_map(|r| match &r.message {
                Message::MISSION_ACK(a) => Some((a.mavtype, a.opaque_id)),
                _ => None,
            })
            .collect()
    }

    fn requested(replies: &[Reply]) -> Vec<(u16, bool)> {
        replies
            .iter()
            .filter_map(|r| match &r.message {
                Message::MISSION_REQUEST(m) => Some((m.seq, false)),
                Message::MISSION_REQUEST_INT(m) => Some((m.seq, true)),
                _ => None,
            })
            .collect()
    }

    /// Uploads `items` from the ground as QGroundControl does; the replies of the last item.
    fn upload(server: &mut FenceServer, items: &[StoredItem], t: f64) -> Vec<Reply> {
        let mut replies = server.handle(Channel::Ground, GROUND, &count(items.len() as u16), t);
        for (seq, i) in items.iter().enumerate() {
            assert_eq!(requested(&replies).last().map(|r| r.0), Some(seq as u16));
            replies = server.handle(Channel::Ground, GROUND, &item(seq as u16, i), t);
        }
        replies
    }

    #[test]
    fn px4_accepts_a_fence_and_publishes_a_plan_id_that_changes_with_it() {
        let mut px4 = FenceServer::new(Autopilot::Px4, 1);
        let replies = px4.handle(Channel::Ground, GROUND, &count(3), 0.0);
        // PX4 starts in float mode and switches to the int messages once it hears them.
        assert_eq!(requested(&replies), vec![(0, false)]);
        let replies = px4.handle(Channel::Ground, GROUND, &item(0, &triangle()[0]), 0.1);
        assert_eq!(requested(&replies), vec![(1, true)]);
        // A second MISSION_COUNT in the middle of the upload is refused as busy.
        let busy = px4.handle(Channel::Ground, GROUND, &count(3), 0.2);
        assert_eq!(acks(&busy), vec![(MavMissionResult::MAV_MISSION_ERROR, 0)]);
        px4.handle(Channel::Ground, GROUND, &item(1, &triangle()[1]), 0.3);
        let done = px4.handle(Channel::Ground, GROUND, &item(2, &triangle()[2]), 0.4);
        assert_eq!(
            acks(&done),
            vec![(MavMissionResult::MAV_MISSION_ACCEPTED, px4.plan_id())]
        );
        let mut fence = triangle();
        fence.push(circle(30.0));
        let replies = upload(&mut px4, &fence, 1.0);
        let id = px4.plan_id();
        assert_ne!(id, 0);
        assert_eq!(
            acks(&replies),
            vec![(MavMissionResult::MAV_MISSION_ACCEPTED, id)]
        );
        let Message::MISSION_CURRENT(current) = px4.mission_current() else {
            panic!("MISSION_CURRENT")
        };
        assert_eq!(current.fence_id, id);
        // The same fence again keeps its id; a moved vertex changes it.
        upload(&mut px4, &fence, 2.0);
        assert_eq!(px4.plan_id(), id);
        fence[1].lat_e7 += 10;
        upload(&mut px4, &fence, 3.0);
        assert_ne!(px4.plan_id(), id);
        assert_eq!(px4.items(), fence.as_slice());
    }

    #[test]
    fn px4_refuses_a_polygon_of_two_vertices_at_its_first_vertex() {
        let mut px4 = FenceServer::new(Autopilot::Px4, 1);
        px4.load(triangle());
        let before = px4.plan_id();
        px4.handle(Channel::Ground, GROUND, &count(2), 0.0);
        let replies = px4.handle(
            Channel::Ground,
            GROUND,
            &item(0, &vertex(true, 2.0, 1, 1)),
            0.1,
        );
        assert_eq!(
            acks(&replies),
            vec![(MavMissionResult::MAV_MISSION_ERROR, 0)]
        );
        assert_eq!(px4.items(), triangle().as_slice(), "the old fence stays");
        assert_eq!(px4.plan_id(), before);
        let too_many = px4.handle(Channel::Ground, GROUND, &count(65), 1.0);
        assert_eq!(
            acks(&too_many),
            vec![(MavMissionResult::MAV_MISSION_NO_SPACE, 0)]
        );
    }

    #[test]
    fn ardupilot_refuses_a_bad_vertex_count_only_when_the_fence_is_complete() {
        let mut ap = FenceServer::new(Autopilot::ArduCopter, 1);
        let bad = vec![vertex(false, 2.0, 1, 1), vertex(false, 2.0, 2, 2)];
        let replies = upload(&mut ap, &bad, 0.0);
        assert_eq!(
            acks(&replies),
            vec![(MavMissionResult::MAV_MISSION_ERROR, 0)]
        );
        assert!(replies.iter().any(|r| matches!(&r.message,
            Message::STATUSTEXT(t) if t.text.to_str().is_ok_and(|s| s == "Invalid vertex count (2)"))));
        // Vertices of one polygon must agree on the count.
        let mixed = vec![
            vertex(true, 3.0, 1, 1),
            vertex(true, 4.0, 2, 2),
            vertex(true, 3.0, 3, 3),
        ];
        assert_eq!(
            acks(&upload(&mut ap, &mixed, 1.0)),
            vec![(MavMissionResult::MAV_MISSION_ERROR, 0)]
        );
        assert!(ap.items().is_empty());
        let good = upload(&mut ap, &triangle(), 2.0);
        assert_eq!(
            acks(&good),
            vec![(MavMissionResult::MAV_MISSION_ACCEPTED, 0)]
        );
        assert_eq!(ap.plan_id(), 0, "ArduPilot has no plan ids");
        let nan = StoredItem {
            param1: f32::NAN,
            ..circle(1.0)
        };
        ap.handle(Channel::Ground, GROUND, &count(1), 3.0);
        let replies = ap.handle(Channel::Ground, GROUND, &item(0, &nan), 3.0);
        assert_eq!(
            acks(&replies),
            vec![(MavMissionResult::MAV_MISSION_INVALID_PARAM1, 0)]
        );
    }

    #[test]
    fn ardupilot_requests_with_mission_request_resends_after_a_second_and_cancels_after_eight() {
        let mut ap = FenceServer::new(Autopilot::ArduCopter, 1);
        let replies = ap.handle(Channel::Ground, GROUND, &count(3), 0.0);
        assert_eq!(requested(&replies), vec![(0, false)]);
        assert!(ap.poll(0.9).is_empty());
        assert_eq!(requested(&ap.poll(1.1)), vec![(0, false)]);
        // Downloads are denied while the upload runs, from anyone.
        let list = Message::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        });
        let denied = ap.handle(Channel::Companion, OTHER, &list, 2.0);
        assert_eq!(
            acks(&denied),
            vec![(MavMissionResult::MAV_MISSION_DENIED, 0)]
        );
        let cancelled = ap.poll(8.1);
        assert_eq!(
            acks(&cancelled),
            vec![(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED, 0)]
        );
        let counted = ap.handle(Channel::Companion, OTHER, &list, 9.0);
        assert!(matches!(&counted[0].message, Message::MISSION_COUNT(c) if c.count == 0));
    }

    #[test]
    fn px4_serves_a_download_only_as_a_transfer_and_ardupilot_statelessly() {
        let request = |seq| {
            Message::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: 1,
                target_component: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            })
        };
        let list = Message::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        });
        let mut px4 = FenceServer::new(Autopilot::Px4, 1);
        px4.load(triangle());
        assert!(
            px4.handle(Channel::Companion, OTHER, &request(0), 0.0)
                .is_empty()
        );
        let counted = px4.handle(Channel::Companion, OTHER, &list, 0.0);
        assert!(matches!(&counted[0].message,
            Message::MISSION_COUNT(c) if c.count == 3 && c.opaque_id == px4.plan_id()));
        let first = px4.handle(Channel::Companion, OTHER, &request(0), 0.1);
        assert!(matches!(&first[0].message, Message::MISSION_ITEM_INT(i) if i.seq == 0));
        // A ground station's upload meanwhile is refused as busy.
        let busy = px4.handle(Channel::Ground, GROUND, &count(3), 0.2);
        assert_eq!(acks(&busy), vec![(MavMissionResult::MAV_MISSION_ERROR, 0)]);
        // Skipping an item ends the transfer.
        let skipped = px4.handle(Channel::Companion, OTHER, &request(2), 0.3);
        assert_eq!(
            acks(&skipped),
            vec![(MavMissionResult::MAV_MISSION_ERROR, 0)]
        );

        let mut ap = FenceServer::new(Autopilot::ArduCopter, 1);
        ap.load(triangle());
        let item = ap.handle(Channel::Companion, OTHER, &request(2), 0.0);
        assert!(matches!(&item[0].message,
            Message::MISSION_ITEM_INT(i) if i.seq == 2 && i.frame == MavFrame::MAV_FRAME_GLOBAL));
        let beyond = ap.handle(Channel::Companion, OTHER, &request(3), 0.0);
        assert_eq!(
            acks(&beyond),
            vec![(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, 0)]
        );
        let counted = ap.handle(Channel::Companion, OTHER, &list, 0.0);
        assert!(matches!(&counted[0].message,
            Message::MISSION_COUNT(c) if c.count == 3 && c.opaque_id == 0));
    }

    #[test]
    fn clear_all_empties_the_fence() {
        for autopilot in [Autopilot::Px4, Autopilot::ArduCopter] {
            let mut server = FenceServer::new(autopilot, 1);
            server.load(triangle());
            let clear = Message::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
                target_system: 1,
                target_component: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
            });
            let replies = server.handle(Channel::Ground, GROUND, &clear, 0.0);
            assert_eq!(
                acks(&replies),
                vec![(MavMissionResult::MAV_MISSION_ACCEPTED, 0)]
            );
            assert!(server.items().is_empty());
            assert_eq!(server.plan_id(), 0);
        }
    }
}
