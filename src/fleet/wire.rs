//! The fleet's messages on the wire: JSON under `sarpilot/<fleet>/...`, versioned, with
//! positions in WGS84 and times in UNIX seconds, so any Zenoh client (a Python ground
//! station, a ROS 2 bridge) reads and writes them. A signed fleet puts the HMAC-SHA256 of
//! the payload, in hex, in the Zenoh attachment.
//!
//! Every message carries its sender's boot epoch and a sequence counted from 0 in that boot,
//! and its send time: a receiver takes a message only within `Checks::max_offset_s` of its
//! own clock, and each `(epoch, seq)` of a sender once (`super::Replays`). So a message
//! recorded in one flight is refused in every later one, and no choice of numbers by one
//! sender can make another's messages look old.
//!
//! Key expressions: `sarpilot/<fleet>/drone/<id>/<kind>` for a drone's news (`kind`: status,
//! report, looked, claim, detection, answer) and `sarpilot/<fleet>/ground/<name>/<kind>` for
//! a ground station's report and its commands (`report`, `command`).

use crate::fleet::{DroneId, FleetNews, MemberStatus, SharedDetection};
use crate::geo::{LatLon, MissionFrame};
use crate::mission::{Answer, DetectionState, Phase};
use crate::report::ObserverReport;
use hmac::{KeyInit, Mac};
use serde::{Deserialize, Serialize};

/// 2: the boot epoch, a send time that is checked, and the richer status.
/// 3: a detection is a question and its answer (id, uncertainty, class, confidence, state),
/// no longer a survivor found; a ground station's confirm or reject, and the drone's answer.
/// A version 2 drone took any detection as the survivor found: it must not hear version 3.
pub const WIRE_VERSION: u16 = 3;
/// A fleet message is small; anything larger is refused before it is parsed.
pub const MAX_PAYLOAD: usize = 4096;
/// A shared detection's 1-sigma uncertainty at most, metres: a false alarm's zone is three
/// of it across, and a larger one would blank out most of an area on one answer.
pub const MAX_DETECTION_SIGMA_M: f64 = 100.0;
/// The first part of every key expression.
pub const KEY_ROOT: &str = "sarpilot";

type HmacSha256 = hmac::Hmac<sha2::Sha256>;

/// One message of the fleet bus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Envelope {
    pub version: u16,
    pub fleet: String,
    pub from: Sender,
    /// The sender's boot: UTC microseconds at its start, kept increasing across restarts.
    pub epoch: u64,
    /// Counts this boot's messages from 0: `(epoch, seq)` names one message.
    pub seq: u64,
    /// When it was sent: a message outside the receiver's window is refused (a replay from
    /// another flight). Receivers still time news by its arrival.
    pub sent_unix_s: f64,
    pub body: Body,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Sender {
    Drone(DroneId),
    Ground(String),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Body {
    Status(WireStatus),
    Report(WireReport),
    Looked(LatLon),
    Claim(LatLon),
    Detection(WireDetection),
    /// A ground station's confirm or reject of a drone's detection.
    Command(WireCommand),
    /// A drone's answer to a ground station's command.
    Answer(WireAnswer),
}

impl Body {
    /// The last part of the key expression it is published under.
    pub fn kind(&self) -> &'static str {
        match self {
            Body::Status(_) => "status",
            Body::Report(_) => "report",
            Body::Looked(_) => "looked",
            Body::Claim(_) => "claim",
            Body::Detection(_) => "detection",
            Body::Command(_) => "command",
            Body::Answer(_) => "answer",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WireStatus {
    pub phase: Phase,
    pub position: Option<LatLon>,
    pub battery_percent: Option<f64>,
    pub target: Option<LatLon>,
    pub cells_searched: u32,
    /// Fleet messages this drone has rejected (bad signature, malformed, ...).
    pub rejected: u64,
    /// Height above this drone's home, metres.
    pub altitude_m: Option<f64>,
    /// The reported survivor position this drone searches for, if any.
    pub survivor: Option<LatLon>,
    /// Reports this drone has accepted, from every input.
    pub reports_accepted: u32,
    /// Its camera's (or its virtual survivor's) detections.
    pub detections: u32,
    /// Zenoh sessions it has (peers and routers): 0 is a drone cut off from the fleet.
    pub links: u32,
    /// The fingerprint of the search area it flies, 16 hex digits (a JSON number would
    /// lose bits in most readers); absent until it has an area.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub area: Option<String>,
}

/// A detection as a drone tells the fleet of it: its id on that drone, where, the 1-sigma
/// uncertainty in metres, the class and confidence, and where its question stands
/// (`confirming` or `unconfirmed`: a possible detection; `rejected`: a false alarm;
/// `confirmed`: a survivor).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WireDetection {
    pub id: u32,
    pub position: LatLon,
    pub sigma_m: f64,
    pub class_id: u32,
    pub confidence: f64,
    pub state: DetectionState,
}

/// What a ground station asks a drone over the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WireVerb {
    Confirm,
    Reject,
}

/// A ground station's answer to drone `drone`'s detection `detection`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WireCommand {
    pub drone: DroneId,
    pub verb: WireVerb,
    pub detection: u32,
}

/// How the mission took a command, as the radio's MAV_RESULT says it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WireResult {
    Accepted,
    TemporarilyRejected,
    Denied,
}

/// A drone's answer to the command `(epoch, seq)` of ground station `ground`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WireAnswer {
    pub ground: String,
    pub epoch: u64,
    pub seq: u64,
    pub result: WireResult,
    pub reason: Option<String>,
}

impl WireAnswer {
    /// The mission's answer to a ground station's command.
    pub fn of(ground: &str, epoch: u64, seq: u64, answer: &Answer) -> Self {
        let result = match answer {
            Answer::Accepted => WireResult::Accepted,
            Answer::TemporarilyRejected(_) => WireResult::TemporarilyRejected,
            Answer::Denied(_) => WireResult::Denied,
        };
        Self {
            ground: ground.to_string(),
            epoch,
            seq,
            result,
            reason: answer.reason().map(str::to_string),
        }
    }
}

/// An area fingerprint as the status carries it.
pub fn area_hex(fingerprint: u64) -> String {
    format!("{fingerprint:016x}")
}

/// The fingerprint from a status's `area`: 16 hex digits.
pub fn parse_area(hex: &str) -> Result<u64, WireError> {
    if hex.len() != 16 {
        return Err(WireError::Invalid("area"));
    }
    u64::from_str_radix(hex, 16).map_err(|_| WireError::Invalid("area"))
}

/// An observer report, as on the radio and over iceoryx2 (`ObserverReport`), with unknown
/// values as `null`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WireReport {
    pub time_unix_s: f64,
    pub observer_id: u32,
    pub sequence: u32,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub heading_deg: f64,
    pub speed_mps: Option<f64>,
    pub position_sigma_m: Option<f64>,
    pub heading_sigma_deg: Option<f64>,
}

impl WireReport {
    /// The report for the input gate, which checks it as any other.
    pub fn to_observer_report(&self) -> Result<ObserverReport, WireError> {
        let e7 = |deg: f64, name: &'static str| -> Result<i32, WireError> {
            let v = (deg * 1e7).round();
            if v.is_finite() && v >= f64::from(i32::MIN) && v <= f64::from(i32::MAX) {
                Ok(v as i32)
            } else {
                Err(WireError::Invalid(name))
            }
        };
        if !(self.time_unix_s.is_finite() && self.time_unix_s >= 0.0) {
            return Err(WireError::Invalid("time_unix_s"));
        }
        let unknown = |v: Option<f64>| v.map_or(f32::NAN, |v| v as f32);
        Ok(ObserverReport {
            time_usec: (self.time_unix_s * 1e6) as u64,
            observer_id: self.observer_id,
            sequence: self.sequence,
            lat_e7: e7(self.lat_deg, "lat_deg")?,
            lon_e7: e7(self.lon_deg, "lon_deg")?,
            heading_deg: self.heading_deg as f32,
            speed_mps: unknown(self.speed_mps),
            position_sigma_m: unknown(self.position_sigma_m),
            heading_sigma_deg: unknown(self.heading_sigma_deg),
        })
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    #[error("payload of {0} bytes, the limit is {MAX_PAYLOAD}")]
    TooLarge(usize),
    #[error("not a fleet message: {0}")]
    Malformed(String),
    #[error("wire version {0}, this drone speaks {WIRE_VERSION}")]
    Version(u16),
    #[error("for fleet {0:?}")]
    OtherFleet(String),
    #[error("published under {key}, which is not where its sender publishes")]
    WrongKey { key: String },
    #[error("unsigned, and this fleet requires signing")]
    Unsigned,
    #[error("bad signature")]
    BadSignature,
    #[error("invalid {0}")]
    Invalid(&'static str),
    #[error(
        "sent {offset_s:.0} s from this drone's clock (window {window_s:.0} s): a replay or a wrong clock"
    )]
    OutsideWindow { offset_s: f64, window_s: f64 },
    #[error("drone {0} is not a member of this fleet")]
    NotMember(DroneId),
    #[error("already received (epoch {epoch}, sequence {seq})")]
    Replayed { epoch: u64, seq: u64 },
    #[error("of boot {epoch}, before this sender's latest boot {latest}: a replay")]
    OldBoot { epoch: u64, latest: u64 },
    #[error("more messages from one sender than the replay memory holds")]
    Flood,
    #[error("{what} {distance_m:.0} m outside the search area (margin {margin_m:.0} m)")]
    OutsideArea {
        what: &'static str,
        distance_m: f64,
        margin_m: f64,
    },
}

impl WireError {
    /// A short name for counters and logs.
    pub fn kind(&self) -> &'static str {
        match self {
            WireError::TooLarge(_) => "too-large",
            WireError::Malformed(_) => "malformed",
            WireError::Version(_) => "version",
            WireError::OtherFleet(_) => "other-fleet",
            WireError::WrongKey { .. } => "wrong-key-expression",
            WireError::Unsigned => "unsigned",
            WireError::BadSignature => "bad-signature",
            WireError::Invalid(_) => "invalid",
            WireError::OutsideWindow { .. } => "outside-window",
            WireError::NotMember(_) => "not-member",
            WireError::Replayed { .. } => "replayed",
            WireError::OldBoot { .. } => "old-boot",
            WireError::Flood => "flood",
            WireError::OutsideArea { .. } => "outside-area",
        }
    }
}

/// The key expression a sender publishes a body under.
pub fn key_expr(fleet: &str, from: &Sender, kind: &str) -> String {
    match from {
        Sender::Drone(id) => format!("{KEY_ROOT}/{fleet}/drone/{id}/{kind}"),
        Sender::Ground(name) => format!("{KEY_ROOT}/{fleet}/ground/{name}/{kind}"),
    }
}

/// Everything of one fleet.
pub fn fleet_key_expr(fleet: &str) -> String {
    format!("{KEY_ROOT}/{fleet}/**")
}

/// A fleet or ground-station name: one key-expression chunk of letters, digits, `-` and `_`.
pub fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

/// The HMAC of a payload, as the attachment carries it.
pub fn sign(key: &[u8; 32], payload: &[u8]) -> String {
    let Some(mut mac) = keyed(key) else {
        return String::new();
    };
    mac.update(payload);
    hex::encode(mac.finalize().into_bytes())
}

/// HMAC takes a key of any length, so this is always `Some`.
fn keyed(key: &[u8; 32]) -> Option<HmacSha256> {
    HmacSha256::new_from_slice(key).ok()
}

fn verify(key: &[u8; 32], payload: &[u8], attachment: &[u8]) -> bool {
    let Ok(tag) = hex::decode(attachment) else {
        return false;
    };
    let Some(mut mac) = keyed(key) else {
        return false;
    };
    mac.update(payload);
    // Constant time.
    mac.verify_slice(&tag).is_ok()
}

/// How a receiver checks what arrives.
pub struct Checks<'a> {
    pub fleet: &'a str,
    pub key: Option<&'a [u8; 32]>,
    pub require_signing: bool,
    /// The receiver's clock, UNIX seconds.
    pub now_unix_s: f64,
    /// How far a send time may be from `now_unix_s`, either way.
    pub max_offset_s: f64,
}

/// Parses and checks one message: its size, signature, version, fleet, send time, and that
/// its sender publishes where it arrived.
pub fn decode(
    key_expr_received: &str,
    payload: &[u8],
    attachment: Option<&[u8]>,
    checks: &Checks<'_>,
) -> Result<Envelope, WireError> {
    decode_signed(key_expr_received, payload, attachment, checks).map(|(envelope, _)| envelope)
}

/// As [`decode`], and whether the message was signed with the fleet's key: what a member
/// may only say signed (a detection's answer, a command) is told apart from what anyone
/// on an unsigned fleet's network could have sent.
pub fn decode_signed(
    key_expr_received: &str,
    payload: &[u8],
    attachment: Option<&[u8]>,
    checks: &Checks<'_>,
) -> Result<(Envelope, bool), WireError> {
    if payload.len() > MAX_PAYLOAD {
        return Err(WireError::TooLarge(payload.len()));
    }
    let signed = match (checks.key, attachment) {
        (Some(key), Some(tag)) if !verify(key, payload, tag) => {
            return Err(WireError::BadSignature);
        }
        (Some(_), Some(_)) => true,
        (Some(_), None) if checks.require_signing => return Err(WireError::Unsigned),
        (None, _) if checks.require_signing => return Err(WireError::Unsigned),
        _ => false,
    };
    let envelope: Envelope =
        serde_json::from_slice(payload).map_err(|e| WireError::Malformed(e.to_string()))?;
    if envelope.version != WIRE_VERSION {
        return Err(WireError::Version(envelope.version));
    }
    if envelope.fleet != checks.fleet {
        return Err(WireError::OtherFleet(envelope.fleet));
    }
    let offset_s = envelope.sent_unix_s - checks.now_unix_s;
    if !(offset_s.is_finite() && offset_s.abs() <= checks.max_offset_s) {
        return Err(WireError::OutsideWindow {
            offset_s,
            window_s: checks.max_offset_s,
        });
    }
    if key_expr(&envelope.fleet, &envelope.from, envelope.body.kind()) != key_expr_received {
        return Err(WireError::WrongKey {
            key: key_expr_received.to_string(),
        });
    }
    match (&envelope.from, &envelope.body) {
        (Sender::Ground(name), Body::Report(_) | Body::Command(_)) if valid_name(name) => {}
        (Sender::Ground(_), _) => return Err(WireError::Invalid("ground message")),
        // A drone does not command another.
        (Sender::Drone(_), Body::Command(_)) => return Err(WireError::Invalid("drone command")),
        (Sender::Drone(_), Body::Answer(a)) if !valid_name(&a.ground) => {
            return Err(WireError::Invalid("answer"));
        }
        _ => {}
    }
    Ok((envelope, signed))
}

/// Serialises a message, and its signature when a key is given.
pub fn encode(envelope: &Envelope, key: Option<&[u8; 32]>) -> (Vec<u8>, Option<String>) {
    // Serialising plain data with finite or null numbers cannot fail; an empty payload
    // would be refused by every receiver.
    let payload = serde_json::to_vec(envelope).unwrap_or_default();
    let signature = key.map(|k| sign(k, &payload));
    (payload, signature)
}

fn point(frame: &MissionFrame, at: crate::geo::Vec2) -> Option<LatLon> {
    at.is_finite().then(|| frame.to_global(at))
}

/// A mission's news as a wire body, in WGS84 (`frame`: this drone's home); `None` for a
/// position that is not a number.
pub fn body_of(news: &FleetNews, frame: &MissionFrame, report: Option<WireReport>) -> Option<Body> {
    Some(match *news {
        FleetNews::Status(s) => Body::Status(WireStatus {
            phase: s.phase,
            position: s.position.and_then(|p| point(frame, p)),
            battery_percent: s.battery_percent.filter(|b| b.is_finite()),
            target: s.target.and_then(|p| point(frame, p)),
            cells_searched: s.cells_searched,
            rejected: 0,
            altitude_m: s.altitude_m.filter(|a| a.is_finite()),
            survivor: None,
            reports_accepted: 0,
            detections: 0,
            links: 0,
            area: s.area.map(area_hex),
        }),
        FleetNews::Report(_) => Body::Report(report?),
        FleetNews::Looked { centre } => Body::Looked(point(frame, centre)?),
        FleetNews::Claim { centre } => Body::Claim(point(frame, centre)?),
        FleetNews::Detection(d) => Body::Detection(WireDetection {
            id: d.id,
            position: point(frame, d.position)?,
            sigma_m: d.sigma_m,
            class_id: d.class_id,
            confidence: f64::from(d.confidence),
            state: d.state,
        }),
    })
}

/// A wire body as news in this drone's frame; reports go through the input gate instead.
pub fn news_of(body: &Body, frame: &MissionFrame) -> Result<Option<FleetNews>, WireError> {
    let local = |p: &LatLon, name: &'static str| {
        if p.is_valid() {
            Ok(frame.to_mission(*p))
        } else {
            Err(WireError::Invalid(name))
        }
    };
    Ok(Some(match body {
        Body::Status(s) => FleetNews::Status(MemberStatus {
            phase: s.phase,
            position: s
                .position
                .as_ref()
                .map(|p| local(p, "position"))
                .transpose()?,
            battery_percent: s.battery_percent.filter(|b| b.is_finite()),
            altitude_m: s.altitude_m.filter(|a| a.is_finite()),
            target: s.target.as_ref().map(|p| local(p, "target")).transpose()?,
            cells_searched: s.cells_searched,
            area: s.area.as_deref().map(parse_area).transpose()?,
        }),
        Body::Looked(p) => FleetNews::Looked {
            centre: local(p, "looked")?,
        },
        Body::Claim(p) => FleetNews::Claim {
            centre: local(p, "claim")?,
        },
        Body::Detection(d) => {
            let plausible = d.sigma_m.is_finite()
                && (0.0..=MAX_DETECTION_SIGMA_M).contains(&d.sigma_m)
                && d.confidence.is_finite()
                && (0.0..=1.0).contains(&d.confidence);
            if !plausible {
                return Err(WireError::Invalid("detection: uncertainty or confidence"));
            }
            FleetNews::Detection(SharedDetection {
                id: d.id,
                position: local(&d.position, "detection")?,
                sigma_m: d.sigma_m,
                class_id: d.class_id,
                confidence: d.confidence as f32,
                state: d.state,
            })
        }
        Body::Report(_) | Body::Command(_) | Body::Answer(_) => return Ok(None),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::Vec2;

    const KEY: [u8; 32] = [7; 32];

    fn envelope(body: Body) -> Envelope {
        Envelope {
            version: WIRE_VERSION,
            fleet: "alpha".into(),
            from: Sender::Drone(2),
            epoch: 1_700_000_000_000_000,
            seq: 5,
            sent_unix_s: 1.7e9,
            body,
        }
    }

    fn checks(key: Option<&[u8; 32]>, require_signing: bool) -> Checks<'_> {
        Checks {
            fleet: "alpha",
            key,
            require_signing,
            now_unix_s: 1.7e9 + 10.0,
            max_offset_s: 30.0,
        }
    }

    fn looked() -> Body {
        Body::Looked(LatLon {
            lat_deg: 47.4,
            lon_deg: 8.5,
        })
    }

    #[test]
    fn a_signed_message_round_trips_and_a_wrong_key_is_refused() {
        let e = envelope(looked());
        let (payload, tag) = encode(&e, Some(&KEY));
        let tag = tag.unwrap_or_default();
        let key = key_expr("alpha", &e.from, "looked");
        assert_eq!(key, "sarpilot/alpha/drone/2/looked");
        let got = decode(
            &key,
            &payload,
            Some(tag.as_bytes()),
            &checks(Some(&KEY), true),
        );
        assert_eq!(got, Ok(e.clone()));
        let other = [8u8; 32];
        let (_, wrong) = encode(&e, Some(&other));
        let got = decode(
            &key,
            &payload,
            wrong.as_deref().map(str::as_bytes),
            &checks(Some(&KEY), true),
        );
        assert_eq!(got, Err(WireError::BadSignature));
        assert_eq!(
            decode(&key, &payload, None, &checks(Some(&KEY), true)),
            Err(WireError::Unsigned)
        );
        // A tampered payload under a good tag.
        let mut tampered = payload.clone();
        if let Some(b) = tampered.iter_mut().find(|b| **b == b'5') {
            *b = b'6';
        }
        assert_eq!(
            decode(
                &key,
                &tampered,
                Some(tag.as_bytes()),
                &checks(Some(&KEY), true)
            ),
            Err(WireError::BadSignature)
        );
    }

    #[test]
    fn hostile_messages_get_a_named_rejection() {
        let key = "sarpilot/alpha/drone/2/looked";
        let c = checks(None, false);
        let cases: Vec<(Vec<u8>, &str)> = vec![
            (vec![b' '; MAX_PAYLOAD + 1], "too-large"),
            (b"{not json".to_vec(), "malformed"),
            (b"{\"version\":1}".to_vec(), "malformed"),
            (
                encode(&Envelope { version: 9, ..envelope(looked()) }, None).0,
                "version",
            ),
            (
                encode(&Envelope { fleet: "beta".into(), ..envelope(looked()) }, None).0,
                "other-fleet",
            ),
            // Drone 3 cannot speak for drone 2.
            (
                encode(&Envelope { from: Sender::Drone(3), ..envelope(looked()) }, None).0,
                "wrong-key-expression",
            ),
            (
                br#"{"version":2,"fleet":"alpha","from":{"drone":2},"epoch":1,"seq":1,"sent_unix_s":1.7e9,"body":{"looked":{"lat_deg":1e999,"lon_deg":0}}}"#.to_vec(),
                "malformed",
            ),
            // Version 1, without an epoch: refused whole.
            (
                br#"{"version":1,"fleet":"alpha","from":{"drone":2},"seq":1,"sent_unix_s":1.7e9,"body":{"looked":{"lat_deg":1,"lon_deg":0}}}"#.to_vec(),
                "malformed",
            ),
            // Recorded an hour earlier, or stamped in the future.
            (
                encode(&Envelope { sent_unix_s: 1.7e9 - 3600.0, ..envelope(looked()) }, None).0,
                "outside-window",
            ),
            (
                encode(&Envelope { sent_unix_s: 1.7e9 + 60.0, ..envelope(looked()) }, None).0,
                "outside-window",
            ),
        ];
        for (payload, kind) in cases {
            let got = decode(key, &payload, None, &c);
            assert_eq!(got.map_err(|e| e.kind()), Err(kind));
        }
        // A position out of range is caught when it is placed.
        let frame = MissionFrame::new(
            LatLon {
                lat_deg: 47.0,
                lon_deg: 8.0,
            },
            Vec2::ZERO,
        );
        let bad = Body::Looked(LatLon {
            lat_deg: 91.0,
            lon_deg: 0.0,
        });
        assert_eq!(news_of(&bad, &frame), Err(WireError::Invalid("looked")));
    }

    #[test]
    fn news_round_trips_through_two_homes() {
        // Two drones with homes 100 m apart agree on where a cell is.
        let a = MissionFrame::new(
            LatLon {
                lat_deg: 47.0,
                lon_deg: 8.0,
            },
            Vec2::ZERO,
        );
        let b_home = a.to_global(Vec2::new(100.0, 0.0));
        let b = MissionFrame::new(b_home, Vec2::ZERO);
        let news = FleetNews::Looked {
            centre: Vec2::new(150.0, 40.0),
        };
        let body = body_of(&news, &a, None);
        let got = body.as_ref().map(|body| news_of(body, &b));
        let Some(Ok(Some(FleetNews::Looked { centre }))) = got else {
            panic!("{got:?}");
        };
        assert!(centre.distance(Vec2::new(50.0, 40.0)) < 0.05, "{centre:?}");
    }

    #[test]
    fn a_status_carries_its_area_fingerprint_whole() {
        let frame = MissionFrame::new(
            LatLon {
                lat_deg: 47.0,
                lon_deg: 8.0,
            },
            Vec2::ZERO,
        );
        // Above 2^53: a JSON number would lose its low bits in most readers.
        let fingerprint = 0xF00D_0000_0000_0001_u64;
        let news = FleetNews::Status(MemberStatus {
            phase: Phase::Patrol,
            position: Some(Vec2::new(10.0, 20.0)),
            battery_percent: Some(80.0),
            altitude_m: Some(20.0),
            target: None,
            cells_searched: 3,
            area: Some(fingerprint),
        });
        let Some(body) = body_of(&news, &frame, None) else {
            panic!("a status has a body")
        };
        let e = envelope(body);
        let (payload, _) = encode(&e, None);
        let text = String::from_utf8_lossy(&payload).into_owned();
        assert!(text.contains("\"area\":\"f00d000000000001\""), "{text}");
        let got = decode(
            "sarpilot/alpha/drone/2/status",
            &payload,
            None,
            &checks(None, false),
        );
        let Ok(got) = got else { panic!("{got:?}") };
        let Ok(Some(FleetNews::Status(status))) = news_of(&got.body, &frame) else {
            panic!("{:?}", got.body)
        };
        assert_eq!(status.area, Some(fingerprint));
        // Before its area is known a drone sends none; a bad one is refused by name.
        let Body::Status(mut wire) = got.body else {
            panic!("a status")
        };
        wire.area = Some("xyz".into());
        assert_eq!(
            news_of(&Body::Status(wire.clone()), &frame),
            Err(WireError::Invalid("area"))
        );
        wire.area = None;
        let (payload, _) = encode(&envelope(Body::Status(wire)), None);
        assert!(!String::from_utf8_lossy(&payload).contains("area"));
    }

    fn frame() -> MissionFrame {
        MissionFrame::new(
            LatLon {
                lat_deg: 47.0,
                lon_deg: 8.0,
            },
            Vec2::ZERO,
        )
    }

    fn detection(state: DetectionState) -> WireDetection {
        WireDetection {
            id: 4,
            position: frame().to_global(Vec2::new(30.0, -20.0)),
            sigma_m: 6.0,
            class_id: 0,
            confidence: 0.75,
            state,
        }
    }

    #[test]
    fn a_detection_carries_its_question_and_its_answer() {
        let e = envelope(Body::Detection(detection(DetectionState::Rejected)));
        let (payload, tag) = encode(&e, Some(&KEY));
        let text = String::from_utf8_lossy(&payload).into_owned();
        assert!(text.contains("\"state\":\"rejected\""), "{text}");
        let key = "sarpilot/alpha/drone/2/detection";
        let got = decode_signed(
            key,
            &payload,
            tag.as_deref().map(str::as_bytes),
            &checks(Some(&KEY), false),
        );
        let Ok((got, true)) = got else {
            panic!("{got:?}")
        };
        let Ok(Some(FleetNews::Detection(d))) = news_of(&got.body, &frame()) else {
            panic!("{:?}", got.body)
        };
        assert_eq!(
            (d.id, d.state, d.sigma_m),
            (4, DetectionState::Rejected, 6.0)
        );
        assert!(d.position.distance(Vec2::new(30.0, -20.0)) < 0.05);
        // Unsigned, where the fleet takes unsigned messages: taken, and said to be unsigned.
        let got = decode_signed(key, &payload, None, &checks(Some(&KEY), false));
        assert!(matches!(got, Ok((_, false))), "{got:?}");
        let got = decode_signed(key, &payload, None, &checks(None, false));
        assert!(matches!(got, Ok((_, false))), "{got:?}");
        // An uncertainty that would blank out the area, a confidence past 1: refused.
        for bad in [
            WireDetection {
                sigma_m: 5000.0,
                ..detection(DetectionState::Rejected)
            },
            WireDetection {
                confidence: 3.0,
                ..detection(DetectionState::Confirmed)
            },
            WireDetection {
                sigma_m: f64::NAN,
                ..detection(DetectionState::Confirmed)
            },
        ] {
            assert!(news_of(&Body::Detection(bad), &frame()).is_err());
        }
    }

    #[test]
    fn a_ground_station_commands_and_a_drone_answers_never_the_other_way() {
        let command = Body::Command(WireCommand {
            drone: 2,
            verb: WireVerb::Reject,
            detection: 4,
        });
        let from_ground = Envelope {
            from: Sender::Ground("gcs".into()),
            ..envelope(command.clone())
        };
        let c = checks(None, false);
        let (payload, _) = encode(&from_ground, None);
        let got = decode("sarpilot/alpha/ground/gcs/command", &payload, None, &c);
        assert_eq!(got, Ok(from_ground));
        // A drone does not command another; a ground station says no detection.
        let (payload, _) = encode(&envelope(command), None);
        let got = decode("sarpilot/alpha/drone/2/command", &payload, None, &c);
        assert_eq!(got, Err(WireError::Invalid("drone command")));
        let forged = Envelope {
            from: Sender::Ground("gcs".into()),
            ..envelope(Body::Detection(detection(DetectionState::Confirmed)))
        };
        let (payload, _) = encode(&forged, None);
        let got = decode("sarpilot/alpha/ground/gcs/detection", &payload, None, &c);
        assert_eq!(got, Err(WireError::Invalid("ground message")));
        // The answer names the command it answers and says why not.
        let answer = WireAnswer::of(
            "gcs",
            9,
            0,
            &Answer::Denied("reject 4: already rejected".into()),
        );
        assert_eq!(answer.result, WireResult::Denied);
        let (payload, _) = encode(&envelope(Body::Answer(answer.clone())), None);
        let got = decode("sarpilot/alpha/drone/2/answer", &payload, None, &c);
        assert_eq!(got.map(|e| e.body), Ok(Body::Answer(answer)));
    }

    #[test]
    fn a_wire_report_becomes_an_observer_report() {
        let r = WireReport {
            time_unix_s: 1_700_000_000.5,
            observer_id: 4,
            sequence: 9,
            lat_deg: 47.1234567,
            lon_deg: 8.7654321,
            heading_deg: 90.0,
            speed_mps: None,
            position_sigma_m: Some(5.0),
            heading_sigma_deg: None,
        };
        let o = r.to_observer_report();
        let Ok(o) = o else { panic!("{o:?}") };
        assert_eq!((o.lat_e7, o.lon_e7), (471_234_567, 87_654_321));
        assert_eq!(o.time_usec, 1_700_000_000_500_000);
        assert!(o.speed_mps.is_nan() && o.position_sigma_m == 5.0);
        let bad = WireReport {
            lat_deg: 1e300,
            ..r
        };
        assert_eq!(bad.to_observer_report(), Err(WireError::Invalid("lat_deg")));
    }
}
