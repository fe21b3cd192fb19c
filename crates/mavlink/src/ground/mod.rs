//! The ground radio: observer reports and operator commands from a ground station, search
//! status back. Frames come over our own link to the radio, or over the vehicle link when the
//! radio sits on the autopilot's telemetry port and the autopilot routes them to us.
//!
//! Reports arrive as the dialect's OBSERVER_REPORT, or, for ground stations without the
//! dialect, as MAV_CMD_USER_1 (COMMAND_INT: x = lat 1e7, y = lon 1e7, param1 = heading,
//! param2 = speed, param3 = observer id, param4 = sequence; COMMAND_LONG: param5/6 = lat/lon
//! degrees). MAV_CMD_USER_2 carries operator commands (param1, SARPILOT_OPERATOR_COMMAND;
//! param2 the detection's id for confirm and reject).
//!
//! Every command is answered with what the mission did: ACCEPTED only when it acted, else
//! TEMPORARILY_REJECTED or DENIED, after a STATUSTEXT that gives the reason.

use crate::clock::utc_now_us;
use crate::dialect::{COMMAND_ACK_DATA, MavCmd, MavResult, OBSERVER_REPORT_DATA};
use crate::vehicle::{Frame, Message, ONBOARD_COMPONENT_ID, Signing, VehicleLink};
use mavlink::MavHeader;
use sarpilot_core::mission::{Answer, OperatorCommand};
use sarpilot_core::report::{ObserverReport, Rejection, Source, to_e7};
use std::sync::atomic::{AtomicU8, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use tokio::sync::broadcast;

/// A command as sent, to answer a resend (lost ACK) with the same result instead of acting
/// twice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandKey {
    system: u32,
    component: u8,
    command: MavCmd,
    params: [u32; 7],
}

/// How long a command waits for the mission's answer before it is told to try again.
const ANSWER_WAIT: std::time::Duration = std::time::Duration::from_secs(2);

/// The mission's answer to a command: at once (the input's own checks), or to come.
pub enum Reply {
    Now(Answer),
    Later(tokio::sync::oneshot::Receiver<Answer>),
}

/// A command waiting for the mission's answer: [`GroundHandler::answer`] awaits it.
pub struct PendingAnswer {
    key: CommandKey,
    header: MavHeader,
    reply: Reply,
}

impl std::fmt::Debug for PendingAnswer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PendingAnswer")
            .field("key", &self.key)
            .finish_non_exhaustive()
    }
}

/// The answer to send back: the ACK, and before it the reason of a refusal.
pub struct Answered {
    pub ack: Message,
    pub reason: Option<String>,
}

/// A ground station resends an unanswered command within about this long (QGroundControl and
/// MAVProxy: a few tries a second or so apart).
const RESEND_WINDOW: std::time::Duration = std::time::Duration::from_secs(5);

/// Where the ground's reports and commands go once their frames are genuine: the daemon's
/// input gate (validation, counters, the mission), or in the fuzzer a validator alone.
pub trait ReportSink: Send + Sync {
    /// Validates a report and, if it passes, hands it to the mission, whose answer comes
    /// in the reply.
    fn report(&self, report: &ObserverReport, source: Source) -> Result<Reply, Rejection>;
    /// An operator's command from `from` (for the record: who confirmed a survivor).
    fn operator(&self, command: OperatorCommand, source: Source, from: String) -> Reply;
    /// A summary of the mission's state: a resent command is answered from the cache only
    /// while it is the same as when the answer was given.
    fn state(&self) -> u64 {
        0
    }
    /// Counts and logs a report or command refused before validation.
    fn rejected(&self, rejection: &Rejection, source: Source, what: &str);
    /// A genuine frame from a ground station arrived (the ground-silence failsafe).
    fn ground_heard(&self);
}

/// What came of one received frame.
#[derive(Debug)]
pub enum Outcome {
    /// Not ground traffic for us, or not genuine (signature missing or wrong).
    Ignored,
    /// A genuine frame from a ground station, and the answer to send back, if any.
    Heard(Option<Box<PendingAnswer>>),
}

#[derive(Debug, Clone)]
struct LastCommand {
    key: CommandKey,
    result: MavResult,
    reason: Option<String>,
    state: u64,
    at: std::time::Instant,
}

/// The ground station's side of the daemon: checks frames, acts, and answers.
pub struct GroundHandler {
    gate: Arc<dyn ReportSink>,
    signing: Arc<Signing>,
    system_id: u8,
    sequence: AtomicU8,
    /// The last command answered, its verdict and reason, the mission's state after it, and
    /// when.
    last_command: Mutex<Option<LastCommand>>,
    /// Sequence numbers for COMMAND forms that carry none: one counter for all observers
    /// still increases for each of them, and stays bounded whatever ids arrive.
    next_sequence: AtomicU32,
}

impl GroundHandler {
    pub fn new(gate: Arc<dyn ReportSink>, signing: Arc<Signing>, system_id: u8) -> Self {
        Self {
            gate,
            signing,
            system_id,
            sequence: AtomicU8::new(0),
            last_command: Mutex::new(None),
            next_sequence: AtomicU32::new(0),
        }
    }

    pub fn signing(&self) -> &Arc<Signing> {
        &self.signing
    }

    /// One received frame: acted on if genuine, with the reply to send back the way it came.
    pub fn handle(&self, frame: &Frame, source: Source) -> Outcome {
        // On the vehicle link, the autopilot and our own system's components are not the
        // ground; they share our system id.
        if source == Source::VehicleLink && frame.header.system_id == u32::from(self.system_id) {
            return Outcome::Ignored;
        }
        let Some(what) = self.relevance(&frame.message) else {
            return Outcome::Ignored;
        };
        if let Err(rejection) = self.signing.check(&frame.raw) {
            // Unsigned heartbeats and the like are dropped quietly; reports and commands
            // are counted, and not answered.
            if let Some(what) = what {
                self.gate.rejected(&rejection, source, what);
            }
            return Outcome::Ignored;
        }
        self.gate.ground_heard();
        Outcome::Heard(self.act(frame, source).map(Box::new))
    }

    fn act(&self, frame: &Frame, source: Source) -> Option<PendingAnswer> {
        match &frame.message {
            Message::OBSERVER_REPORT(r) => {
                let _ = self.gate.report(&from_dialect(r), source);
                None
            }
            Message::COMMAND_INT(c) => {
                let params = [
                    c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
                ];
                Some(self.command(frame.header, c.command, params, source, || (c.x, c.y)))
            }
            Message::COMMAND_LONG(c) => {
                let params = [
                    c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
                ];
                Some(self.command(frame.header, c.command, params, source, || {
                    (
                        to_e7(f64::from(c.param5)).unwrap_or(i32::MAX),
                        to_e7(f64::from(c.param6)).unwrap_or(i32::MAX),
                    )
                }))
            }
            _ => None,
        }
    }

    /// `None`: not for us. `Some(None)`: ground traffic (heartbeats). `Some(Some(what))`: a
    /// report or command for us.
    fn relevance(&self, message: &Message) -> Option<Option<&'static str>> {
        let ours = |system: u8, component: u8| {
            (system == self.system_id || system == 0)
                && (component == ONBOARD_COMPONENT_ID || component == 0)
        };
        // Ours: a report or operator command to us or to everyone; any other command
        // addressed to component 191 itself, which is answered UNSUPPORTED rather than left
        // to time out.
        let ours_command = |command: MavCmd, system: u8, component: u8| {
            let handled = matches!(command, MavCmd::MAV_CMD_USER_1 | MavCmd::MAV_CMD_USER_2);
            (handled && ours(system, component))
                || (system == self.system_id && component == ONBOARD_COMPONENT_ID)
        };
        match message {
            Message::OBSERVER_REPORT(r) if ours(r.target_system, r.target_component) => {
                Some(Some("OBSERVER_REPORT"))
            }
            Message::COMMAND_INT(c)
                if ours_command(c.command, c.target_system, c.target_component) =>
            {
                Some(Some("COMMAND_INT"))
            }
            Message::COMMAND_LONG(c)
                if ours_command(c.command, c.target_system, c.target_component) =>
            {
                Some(Some("COMMAND_LONG"))
            }
            Message::OBSERVER_REPORT(_) | Message::COMMAND_INT(_) | Message::COMMAND_LONG(_) => {
                None
            }
            _ => Some(None),
        }
    }

    fn command(
        &self,
        header: MavHeader,
        command: MavCmd,
        params: [f32; 7],
        source: Source,
        position: impl FnOnce() -> (i32, i32),
    ) -> PendingAnswer {
        let key = CommandKey {
            system: header.system_id,
            component: header.component_id,
            command,
            params: params.map(f32::to_bits),
        };
        let pending = |reply| PendingAnswer { key, header, reply };
        // A resend after a lost ACK (same sender, command and parameters, within the
        // ground station's retry window, the mission in the state the answer left it in)
        // gets the first answer and is not acted on twice. Once the state has moved on, or
        // later, the same command is a new one; a temporary refusal is decided afresh.
        if let Ok(last) = self.last_command.lock()
            && let Some(last) = last.as_ref()
            && last.key == key
            && last.at.elapsed() < RESEND_WINDOW
            && last.result != MavResult::MAV_RESULT_TEMPORARILY_REJECTED
            && last.state == self.gate.state()
        {
            let answer = match (last.result, last.reason.clone()) {
                (MavResult::MAV_RESULT_ACCEPTED, _) => Answer::Accepted,
                (_, reason) => Answer::Denied(reason.unwrap_or_default()),
            };
            return pending(Reply::Now(answer));
        }
        let reply = match command {
            MavCmd::MAV_CMD_USER_1 => {
                let (lat_e7, lon_e7) = position();
                self.command_report(params, lat_e7, lon_e7, source)
            }
            MavCmd::MAV_CMD_USER_2 => {
                let from = format!(
                    "{} system {} component {}",
                    source.name(),
                    header.system_id,
                    header.component_id
                );
                self.operator_command(params, source, from)
            }
            _ => {
                return pending(Reply::Now(Answer::Denied(format!(
                    "{command:?} is not supported"
                ))));
            }
        };
        pending(reply)
    }

    /// Waits for the mission's answer (the resend window's cache is filled here), and
    /// makes the ACK.
    pub async fn answer(&self, pending: PendingAnswer) -> Answered {
        let PendingAnswer { key, header, reply } = pending;
        let unsupported =
            key.command != MavCmd::MAV_CMD_USER_1 && key.command != MavCmd::MAV_CMD_USER_2;
        let answer = match reply {
            Reply::Now(answer) => answer,
            Reply::Later(receiver) => match tokio::time::timeout(ANSWER_WAIT, receiver).await {
                Ok(Ok(answer)) => answer,
                _ => Answer::TemporarilyRejected("no answer from the mission".into()),
            },
        };
        let result = match &answer {
            _ if unsupported => MavResult::MAV_RESULT_UNSUPPORTED,
            Answer::Accepted => MavResult::MAV_RESULT_ACCEPTED,
            Answer::TemporarilyRejected(_) => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            Answer::Denied(_) => MavResult::MAV_RESULT_DENIED,
        };
        let reason = answer.reason().map(str::to_string);
        if !unsupported && let Ok(mut last) = self.last_command.lock() {
            *last = Some(LastCommand {
                key,
                result,
                reason: reason.clone(),
                state: self.gate.state(),
                at: std::time::Instant::now(),
            });
        }
        Answered {
            ack: ack(key.command, result, header),
            reason: reason.filter(|_| !unsupported),
        }
    }

    fn command_report(&self, params: [f32; 7], lat_e7: i32, lon_e7: i32, source: Source) -> Reply {
        // No sequence given: replays are then caught by the signature timestamps (and
        // repeats by the mission).
        let next = || self.next_sequence.fetch_add(1, Ordering::Relaxed) + 1;
        let checked = report_from_command(params, lat_e7, lon_e7, utc_now_us(), next)
            .inspect_err(|rejection| {
                self.gate
                    .rejected(rejection, source, "MAV_CMD_USER_1 report");
            })
            .and_then(|report| self.gate.report(&report, source));
        match checked {
            Ok(reply) => reply,
            Err(r) if r.is_temporary() => {
                Reply::Now(Answer::TemporarilyRejected(format!("report: {r}")))
            }
            Err(r) => Reply::Now(Answer::Denied(format!("report: {r}"))),
        }
    }

    fn operator_command(&self, params: [f32; 7], source: Source, from: String) -> Reply {
        let id = params[1];
        // Ids are whole numbers a float carries exactly (below 2^24).
        let id = (id.is_finite() && (1.0..16_777_216.0).contains(&id) && id.fract() == 0.0)
            .then_some(id as u32);
        let command = match (params[0], id) {
            (1.0, _) => OperatorCommand::Start,
            (2.0, _) => OperatorCommand::Abort,
            (3.0, _) => OperatorCommand::Resume,
            (4.0, _) => OperatorCommand::ReloadArea,
            (5.0, Some(id)) => OperatorCommand::Confirm(id),
            (6.0, Some(id)) => OperatorCommand::Reject(id),
            (5.0 | 6.0, None) => {
                let rejection = Rejection::NotFinite("detection id (param2)");
                self.gate.rejected(&rejection, source, "MAV_CMD_USER_2");
                return Reply::Now(Answer::Denied(format!(
                    "param2 {} is not a detection id",
                    params[1]
                )));
            }
            (other, _) => {
                let rejection = Rejection::UnknownCommand(other);
                self.gate.rejected(&rejection, source, "MAV_CMD_USER_2");
                return Reply::Now(Answer::Denied(format!("unknown command {other}")));
            }
        };
        self.gate.operator(command, source, from)
    }

    /// Our frame for `message`, signed when we have a key.
    pub fn encode(&self, message: &Message) -> mavlink_core::MAVLinkMessageRaw {
        let header = MavHeader {
            system_id: u32::from(self.system_id),
            component_id: ONBOARD_COMPONENT_ID,
            sequence: self.sequence.fetch_add(1, Ordering::Relaxed),
        };
        self.signing.frame(header, message)
    }
}

/// The report a MAV_CMD_USER_1 carries (param1 heading, param2 speed, param3 observer id,
/// param4 sequence or NaN); `next_sequence` numbers reports that carry none.
pub fn report_from_command(
    params: [f32; 7],
    lat_e7: i32,
    lon_e7: i32,
    now_us: u64,
    next_sequence: impl FnOnce() -> u32,
) -> Result<ObserverReport, Rejection> {
    let observer = params[2];
    if !(observer.is_finite() && observer >= 0.0 && observer <= u32::MAX as f32) {
        return Err(Rejection::NotFinite("observer id (param3)"));
    }
    let observer_id = observer as u32;
    let sequence = if params[3].is_finite() && params[3] >= 0.0 {
        params[3] as u32
    } else {
        next_sequence()
    };
    Ok(ObserverReport {
        time_usec: now_us,
        observer_id,
        sequence,
        lat_e7,
        lon_e7,
        heading_deg: params[0],
        speed_mps: params[1],
        position_sigma_m: f32::NAN,
        heading_sigma_deg: f32::NAN,
    })
}

/// What the daemon does with one datagram from the ground radio: framing, decoding, then
/// [`GroundHandler::handle`] (signature, addressing, the report and command forms, the
/// resend window, the sink's validation). For the fuzzer and property tests; returns how
/// many frames were heard as genuine.
pub fn screen_datagram(datagram: &[u8], handler: &GroundHandler) -> usize {
    crate::vehicle::transport::frames_in(datagram)
        .filter_map(|raw| Frame::decode(raw).ok())
        .filter(|frame| matches!(handler.handle(frame, Source::GroundLink), Outcome::Heard(_)))
        .count()
}

/// A sink that validates against a fixed mission frame on the system clock, and counts
/// what passes: the daemon's gate without the mission, for the fuzzer and property tests.
pub struct ValidatingSink {
    validator: Mutex<sarpilot_core::report::Validator>,
    frame: sarpilot_core::geo::MissionFrame,
    accepted: AtomicU32,
}

impl ValidatingSink {
    pub fn new(
        validator: sarpilot_core::report::Validator,
        frame: sarpilot_core::geo::MissionFrame,
    ) -> Self {
        Self {
            validator: Mutex::new(validator),
            frame,
            accepted: AtomicU32::new(0),
        }
    }

    pub fn accepted(&self) -> u32 {
        self.accepted.load(Ordering::Relaxed)
    }
}

impl ReportSink for ValidatingSink {
    fn report(&self, report: &ObserverReport, _: Source) -> Result<Reply, Rejection> {
        let mut validator = self
            .validator
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        validator.check_report(report, Some(&self.frame), utc_now_us())?;
        self.accepted.fetch_add(1, Ordering::Relaxed);
        Ok(Reply::Now(Answer::Accepted))
    }
    fn operator(&self, _: OperatorCommand, _: Source, _: String) -> Reply {
        Reply::Now(Answer::Accepted)
    }
    fn rejected(&self, _: &Rejection, _: Source, _: &str) {}
    fn ground_heard(&self) {}
}

/// COMMAND_ACK addressed to the sender, so an autopilot that routes it sends it to that
/// port only (target 0/0 is broadcast to every port).
fn ack(command: MavCmd, result: MavResult, to: MavHeader) -> Message {
    Message::COMMAND_ACK(COMMAND_ACK_DATA {
        command,
        result,
        target_system: u8::try_from(to.system_id).unwrap_or(0),
        target_component: to.component_id,
        ..Default::default()
    })
}

pub fn from_dialect(r: &OBSERVER_REPORT_DATA) -> ObserverReport {
    ObserverReport {
        time_usec: r.time_usec,
        observer_id: r.observer_id,
        sequence: r.sequence,
        lat_e7: r.lat,
        lon_e7: r.lon,
        heading_deg: r.heading,
        speed_mps: r.speed,
        position_sigma_m: r.position_sigma,
        heading_sigma_deg: r.heading_sigma,
    }
}

pub fn to_dialect(r: &ObserverReport, target_system: u8) -> OBSERVER_REPORT_DATA {
    OBSERVER_REPORT_DATA {
        time_usec: r.time_usec,
        observer_id: r.observer_id,
        sequence: r.sequence,
        lat: r.lat_e7,
        lon: r.lon_e7,
        heading: r.heading_deg,
        speed: r.speed_mps,
        position_sigma: r.position_sigma_m,
        heading_sigma: r.heading_sigma_deg,
        target_system,
        target_component: ONBOARD_COMPONENT_ID,
    }
}

/// Serves one link: every frame through the handler, replies back on the same link.
pub async fn serve(link: VehicleLink, handler: Arc<GroundHandler>, source: Source) {
    let mut frames = link.frames();
    loop {
        let frame = match frames.recv().await {
            Ok(frame) => frame,
            Err(broadcast::error::RecvError::Lagged(missed)) => {
                log::warn!("{}: {missed} frames missed (input backlog)", source.name());
                continue;
            }
            Err(broadcast::error::RecvError::Closed) => return,
        };
        let Outcome::Heard(pending) = handler.handle(&frame, source) else {
            continue;
        };
        // A genuine frame names the ground station to answer: on a UDP server, junk or an
        // unsigned frame from elsewhere must not take the drone's replies.
        if let Some(from) = frame.from {
            link.answer(from);
        }
        let Some(pending) = pending else { continue };
        // The answer comes from the mission's loop: waited for aside, so that the frames
        // after it (and their answers) are not held up.
        let (handler, link) = (handler.clone(), link.clone());
        tokio::spawn(async move {
            let answered = handler.answer(*pending).await;
            // The reason first, so that a ground station has it when the ACK comes.
            if let Some(reason) = &answered.reason {
                let _ = link.send_status_text(&format!("refused: {reason}")).await;
            }
            let raw = handler.encode(&answered.ack);
            if let Err(e) = link.send_raw(&raw).await {
                log::warn!("{}: reply not sent: {e}", source.name());
            }
        });
    }
}
