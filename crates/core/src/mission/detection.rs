//! A detection is a question for the operator: the drone flies over it, asks the ground by
//! the detection's id, and waits a while for a confirm or a reject. A confirmed one is a
//! survivor, recorded; a rejected one is a false alarm, whose zone is looked at and empty
//! for a while; one nobody answers is handled by `[detection] on_unconfirmed`.

use super::{Action, Level, Mission, OperatorCommand, Phase, PhaseTimer};
use crate::fleet::FleetNews;
use crate::geo::Vec2;
use serde::{Deserialize, Serialize};

/// What the mission does with a detection nobody answered within `confirm_timeout_s`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OnUnconfirmed {
    /// Record it (the operator may still answer it by id) and go on searching.
    #[default]
    Continue,
    /// Stay over it until the operator answers (the failsafes still apply).
    Hold,
    /// Take it as a survivor found, as a detection did before there was confirmation.
    Found,
}

impl OnUnconfirmed {
    pub fn name(self) -> &'static str {
        match self {
            OnUnconfirmed::Continue => "continue",
            OnUnconfirmed::Hold => "hold",
            OnUnconfirmed::Found => "found",
        }
    }
}

/// `[detection]`: how a detection is confirmed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectionConfig {
    /// The height above home the drone looks at a detection from (lower than the search
    /// altitude: a closer look for the camera and the operator's video).
    pub confirm_altitude_m: f64,
    /// How long the drone holds over a detection for the operator's answer.
    pub confirm_timeout_s: f64,
    /// What happens when nobody answers in time.
    pub on_unconfirmed: OnUnconfirmed,
    /// How long a rejected detection's zone stays a false alarm: new detections inside it are
    /// logged and dropped, and its cells count as looked at and empty.
    pub false_alarm_ttl_s: f64,
    /// The 1-sigma uncertainty given to a detection that came placed by its detector, which
    /// says none, metres.
    pub placed_sigma_m: f64,
}

impl Default for DetectionConfig {
    fn default() -> Self {
        Self {
            confirm_altitude_m: 10.0,
            confirm_timeout_s: 60.0,
            on_unconfirmed: OnUnconfirmed::Continue,
            false_alarm_ttl_s: 600.0,
            placed_sigma_m: 5.0,
        }
    }
}

/// A zone is this many sigmas of the detection's uncertainty across: a second look at the
/// same thing lands inside it (99% of a 2-D normal lies within 3 sigma).
pub const ZONE_SIGMAS: f64 = 3.0;

/// A detection as the input gate hands it over: placed in the mission's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    pub position: Vec2,
    /// 1-sigma horizontal uncertainty, metres; `None` when the detector placed it itself.
    pub sigma_m: Option<f64>,
    /// [`crate::report::class`] values.
    pub class_id: u32,
    pub confidence: f32,
}

/// Where a detection's question stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DetectionState {
    /// The drone is over it, waiting for the answer.
    Confirming,
    /// Nobody answered in time; it may still be answered by id.
    Unconfirmed,
    Confirmed,
    Rejected,
    /// It came while another was asked about: asked next, once the search is back (it may
    /// be answered by id before).
    Queued,
}

impl DetectionState {
    pub fn name(self) -> &'static str {
        match self {
            DetectionState::Confirming => "confirming",
            DetectionState::Unconfirmed => "unconfirmed",
            DetectionState::Confirmed => "confirmed",
            DetectionState::Rejected => "rejected",
            DetectionState::Queued => "queued",
        }
    }

    /// Still a question: asked now, waiting its turn, or unanswered.
    pub fn is_open(self) -> bool {
        matches!(
            self,
            DetectionState::Confirming | DetectionState::Queued | DetectionState::Unconfirmed
        )
    }
}

/// One detection asked about, as the record keeps it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectionRecord {
    pub id: u32,
    pub position: Vec2,
    pub sigma_m: f64,
    pub class_id: u32,
    pub confidence: f32,
    /// Mission time it arrived.
    pub time_s: f64,
    pub state: DetectionState,
}

impl DetectionRecord {
    /// The zone a new detection of the same thing lands in.
    pub fn radius_m(&self, cell_m: f64) -> f64 {
        (ZONE_SIGMAS * self.sigma_m).max(cell_m / 2.0)
    }
}

/// A survivor confirmed by the operator (or taken as found by the policy or the camera).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurvivorRecord {
    /// The detection's id; 0 for a survivor the simulated camera found without asking.
    pub id: u32,
    pub position: Vec2,
    /// Mission time of the confirmation.
    pub time_s: f64,
    /// Who confirmed: the ground station that answered, "policy" or "camera".
    pub confirmed_by: String,
    /// A report within this distance is explained by this survivor, metres.
    pub radius_m: f64,
}

/// A rejected detection's zone, for a while.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FalseAlarm {
    pub id: u32,
    pub centre: Vec2,
    pub radius_m: f64,
    /// Seconds it still holds when the record was written (mission time does not survive a
    /// restart, a duration does).
    pub holds_for_s: f64,
}

/// How many survivors the search is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Survivors {
    Count(u32),
    /// Search on until a flight limit or the operator ends it.
    Unknown,
}

impl Default for Survivors {
    fn default() -> Self {
        Survivors::Count(1)
    }
}

impl Survivors {
    pub fn all_found(self, found: usize) -> bool {
        match self {
            Survivors::Count(n) => found >= n as usize,
            Survivors::Unknown => false,
        }
    }
}

impl Serialize for Survivors {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Survivors::Count(n) => s.serialize_u32(*n),
            Survivors::Unknown => s.serialize_str("unknown"),
        }
    }
}

impl<'de> Deserialize<'de> for Survivors {
    /// A whole number of at least 1, or "unknown"; a number in a string too (environment
    /// variables arrive as strings).
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = Survivors;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number of survivors (1 or more) or \"unknown\"")
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Survivors, E> {
                match u32::try_from(v) {
                    Ok(n) if n >= 1 => Ok(Survivors::Count(n)),
                    _ => Err(E::custom(format!(
                        "{v} survivors: must be 1 or more, or \"unknown\""
                    ))),
                }
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Survivors, E> {
                match u64::try_from(v) {
                    Ok(v) => self.visit_u64(v),
                    Err(_) => Err(E::custom(format!(
                        "{v} survivors: must be 1 or more, or \"unknown\""
                    ))),
                }
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Survivors, E> {
                if v.trim().eq_ignore_ascii_case("unknown") {
                    return Ok(Survivors::Unknown);
                }
                match v.trim().parse::<u64>() {
                    Ok(n) => self.visit_u64(n),
                    Err(_) => Err(E::custom(format!(
                        "survivors = {v:?}: must be a number (1 or more) or \"unknown\""
                    ))),
                }
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// The mission's answer to an operator's command or a report: what it did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Answer {
    /// It acted on it.
    Accepted,
    /// Not now; the same request may work later (the link is down, say).
    TemporarilyRejected(String),
    /// It will not act on it in this state.
    Denied(String),
}

impl Answer {
    pub fn reason(&self) -> Option<&str> {
        match self {
            Answer::Accepted => None,
            Answer::TemporarilyRejected(r) | Answer::Denied(r) => Some(r),
        }
    }
}

/// Where the search was when a detection interrupted it, to go on from there.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct ResumePoint {
    pub phase: Phase,
    pub target: Option<Vec2>,
    pub passing: Option<Vec2>,
    pub leg: super::area::Leg,
}

/// Everything the mission knows of detections.
#[derive(Debug, Clone, Default)]
pub(super) struct Book {
    pub config: DetectionConfig,
    pub next_id: u32,
    pub detections: Vec<DetectionRecord>,
    pub survivors: Vec<SurvivorRecord>,
    /// Rejected zones and when (mission time) each lapses.
    pub false_alarms: Vec<(FalseAlarm, f64)>,
    /// The detection flown over now, and when its question times out (`None`: held until
    /// answered).
    pub confirming: Option<(u32, Option<f64>)>,
    /// The search to go back to after a confirmation or a hover.
    pub resume: Option<ResumePoint>,
}

/// Detections kept in the record at most; the oldest answered ones go first.
pub const MAX_DETECTIONS: usize = 64;

/// Detections waiting while another is asked about, at most: beyond, a new one is refused
/// with a warning (a detector that floods the drone gets its first ones asked, not its last).
pub const MAX_QUEUED: usize = 8;

impl Book {
    pub fn get(&self, id: u32) -> Option<&DetectionRecord> {
        self.detections.iter().find(|d| d.id == id)
    }

    fn get_mut(&mut self, id: u32) -> Option<&mut DetectionRecord> {
        self.detections.iter_mut().find(|d| d.id == id)
    }

    /// The false-alarm zone still holding around `at`, if any.
    pub fn false_alarm_at(&self, at: Vec2, now: f64) -> Option<u32> {
        self.false_alarms
            .iter()
            .find(|(z, until)| now < *until && z.centre.distance(at) <= z.radius_m)
            .map(|(z, _)| z.id)
    }

    pub fn survivor_near(&self, at: Vec2) -> Option<&SurvivorRecord> {
        self.survivors
            .iter()
            .find(|s| s.position.distance(at) <= s.radius_m)
    }

    /// The detections waiting their turn, first come first.
    pub fn queued(&self) -> impl Iterator<Item = &DetectionRecord> {
        self.detections
            .iter()
            .filter(|d| d.state == DetectionState::Queued)
    }

    fn push(&mut self, record: DetectionRecord) {
        self.detections.push(record);
        while self.detections.len() > MAX_DETECTIONS {
            // The question in flight and those waiting stay; the oldest other goes.
            let Some(oldest) = self.detections.iter().position(|d| {
                !matches!(d.state, DetectionState::Confirming | DetectionState::Queued)
            }) else {
                break;
            };
            self.detections.remove(oldest);
        }
    }
}

impl Mission {
    /// `[detection]` and `[search] survivors`, which the host sets after building the
    /// mission (the simulator flies the defaults).
    pub fn set_detection_config(&mut self, config: DetectionConfig) {
        self.book.config = config;
    }

    pub fn set_survivors_wanted(&mut self, survivors: Survivors) {
        self.config.search.survivors = survivors;
    }

    /// A summary of what decides the answer to a command (the phase, the autopilot link,
    /// the detections and survivors): an answer given in one state is repeated to a resend
    /// only in the same state.
    pub fn answer_state(&self) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        (
            self.phase.code(),
            self.link_up,
            self.start_requested,
            self.book.confirming.map(|(id, _)| id),
            self.book.detections.len(),
            self.book.survivors.len(),
            self.book
                .detections
                .iter()
                .map(|d| d.state.name())
                .collect::<Vec<_>>(),
            self.sightings.len(),
        )
            .hash(&mut h);
        h.finish()
    }

    /// The detection the drone is asking about now.
    pub fn confirming(&self) -> Option<&DetectionRecord> {
        self.book.confirming.and_then(|(id, _)| self.book.get(id))
    }

    /// The detections asked about, oldest first.
    pub fn detections(&self) -> &[DetectionRecord] {
        &self.book.detections
    }

    pub fn survivors(&self) -> &[SurvivorRecord] {
        &self.book.survivors
    }

    /// The false-alarm zones still holding at `now`.
    pub fn false_alarms(&self, now: f64) -> Vec<FalseAlarm> {
        self.book
            .false_alarms
            .iter()
            .filter(|(_, until)| now < *until)
            .map(|(z, until)| FalseAlarm {
                holds_for_s: until - now,
                ..z.clone()
            })
            .collect()
    }

    pub(super) fn confirm_deadline(&self) -> Option<f64> {
        self.book.confirming.and_then(|(_, until)| until)
    }

    fn where_search_was(&self) -> ResumePoint {
        ResumePoint {
            phase: self.phase,
            target: self.target,
            passing: self.passing,
            leg: self.leg.clone(),
        }
    }

    /// A detection from the camera: a question for the operator, unless a false alarm or a
    /// found survivor explains it.
    pub(super) fn on_candidate(&mut self, candidate: Candidate, now: f64, out: &mut Vec<Action>) {
        let at = candidate.position;
        let fields = vec![
            ("DETECTION_X", format!("{:.1}", at.x)),
            ("DETECTION_Y", format!("{:.1}", at.y)),
        ];
        if !at.is_finite() {
            return;
        }
        if !matches!(
            self.phase,
            Phase::Patrol | Phase::Dash | Phase::Search | Phase::Confirming | Phase::Found
        ) {
            self.log(
                out,
                Level::Info,
                format!(
                    "detection at ({:.1}, {:.1}) not acted on in phase {}",
                    at.x, at.y, self.phase
                ),
                fields,
            );
            return;
        }
        let cell_m = self.grid.cell_m();
        if let Some(id) = self.book.false_alarm_at(at, now) {
            self.log(
                out,
                Level::Info,
                format!(
                    "detection at ({:.1}, {:.1}) inside the false alarm zone of detection {id}: dropped",
                    at.x, at.y
                ),
                fields,
            );
            return;
        }
        if let Some(s) = self.book.survivor_near(at) {
            let text = format!(
                "detection at ({:.1}, {:.1}) is survivor {} found before: dropped",
                at.x, at.y, s.id
            );
            self.log(out, Level::Info, text, fields);
            return;
        }
        // The same thing seen again while it is asked about, or already asked about.
        if let Some(known) = self
            .book
            .detections
            .iter()
            .find(|d| d.state.is_open() && d.position.distance(at) <= d.radius_m(cell_m))
        {
            let text = format!(
                "detection at ({:.1}, {:.1}) is detection {} again ({}): dropped",
                at.x,
                at.y,
                known.id,
                known.state.name()
            );
            self.log(out, Level::Info, text, fields);
            return;
        }
        // Busy with another question, or hovering over a survivor: this one waits its turn.
        let busy = match self.book.confirming {
            Some((id, _)) => Some(format!("while detection {id} is asked about")),
            None if self.phase == Phase::Found => Some("while hovering over a survivor".into()),
            None => None,
        };
        if let Some(busy) = &busy
            && self.book.queued().count() >= MAX_QUEUED
        {
            let text = format!(
                "detection at ({:.1}, {:.1}) {busy}, {MAX_QUEUED} waiting already: \
                 the queue is full, dropped",
                at.x, at.y
            );
            self.log(out, Level::Warn, text, fields);
            return;
        }
        self.book.next_id = self.book.next_id.max(1);
        let id = self.book.next_id;
        self.book.next_id += 1;
        let sigma_m = candidate
            .sigma_m
            .filter(|s| s.is_finite() && *s >= 0.0)
            .unwrap_or(self.book.config.placed_sigma_m);
        self.book.push(DetectionRecord {
            id,
            position: at,
            sigma_m,
            class_id: candidate.class_id,
            confidence: candidate.confidence,
            time_s: now,
            state: if busy.is_some() {
                DetectionState::Queued
            } else {
                DetectionState::Confirming
            },
        });
        if let Some(busy) = busy {
            let mut fields = fields;
            fields.push(("DETECTION_ID", id.to_string()));
            let waiting = self.book.queued().count();
            self.log(
                out,
                Level::Info,
                format!(
                    "detection {id} at ({:.1}, {:.1}) {busy}: queued, {waiting} waiting",
                    at.x, at.y
                ),
                fields,
            );
            self.persist(now, out);
            return;
        }
        self.ask(id, now, out);
    }

    /// Asks the operator about detection `id`: flies over it and holds for the answer.
    fn ask(&mut self, id: u32, now: f64, out: &mut Vec<Action>) {
        let Some(detection) = self.book.get_mut(id) else {
            return;
        };
        detection.state = DetectionState::Confirming;
        let detection = detection.clone();
        let (at, sigma_m) = (detection.position, detection.sigma_m);
        let fields = vec![
            ("DETECTION_X", format!("{:.1}", at.x)),
            ("DETECTION_Y", format!("{:.1}", at.y)),
        ];
        let until = match self.book.config.on_unconfirmed {
            OnUnconfirmed::Hold => None,
            _ => Some(now + self.book.config.confirm_timeout_s),
        };
        self.book.resume = Some(self.where_search_was());
        self.book.confirming = Some((id, until));
        let mut fields = fields;
        fields.push(("DETECTION_ID", id.to_string()));
        fields.push(("DETECTION_SIGMA_M", format!("{sigma_m:.1}")));
        self.log(
            out,
            Level::Info,
            format!(
                "detection {id} at ({:.1}, {:.1}), 1-sigma {sigma_m:.1} m, {} {:.2}: asking the operator",
                at.x,
                at.y,
                crate::report::class::name(detection.class_id),
                detection.confidence
            ),
            fields,
        );
        self.leg = super::area::Leg::default();
        let altitude = self.book.config.confirm_altitude_m;
        self.fly_to_at(at, altitude, out);
        self.set_phase(Phase::Confirming, &format!("detection {id}"), now, out);
        // STATUSTEXT holds 50 characters: the id and the commands, the rest is in the
        // dialect's SAR_DETECTION.
        out.push(Action::Status(format!(
            "sarpilot: detection {id}: sar confirm|reject {id}"
        )));
    }

    /// The camera found the survivor without asking (the simulated camera, which knows).
    pub(super) fn on_certain_detection(&mut self, at: Vec2, now: f64, out: &mut Vec<Action>) {
        if !matches!(self.phase, Phase::Patrol | Phase::Dash | Phase::Search) || !at.is_finite() {
            return;
        }
        if let Some(s) = self.book.survivor_near(at) {
            let text = format!("survivor {} seen again: search goes on", s.id);
            self.log(out, Level::Info, text, vec![]);
            return;
        }
        self.book.resume = Some(self.where_search_was());
        let radius_m = self.grid.cell_m();
        self.survivor_found(0, at, radius_m, "camera", now, out);
    }

    /// Records a survivor, hovers over them, and tells the fleet when the search is over.
    fn survivor_found(
        &mut self,
        id: u32,
        at: Vec2,
        radius_m: f64,
        by: &str,
        now: f64,
        out: &mut Vec<Action>,
    ) {
        self.book.survivors.push(SurvivorRecord {
            id,
            position: at,
            time_s: now,
            confirmed_by: by.to_string(),
            radius_m,
        });
        let count = self.book.survivors.len();
        self.log(
            out,
            Level::Info,
            format!(
                "survivor found at ({:.1}, {:.1}), {count} found so far, confirmed by {by}",
                at.x, at.y
            ),
            vec![
                ("FOUND_X", format!("{:.1}", at.x)),
                ("FOUND_Y", format!("{:.1}", at.y)),
                ("SURVIVOR_ID", id.to_string()),
                ("CONFIRMED_BY", by.to_string()),
            ],
        );
        // The fleet's news of a detection sends the others home: told once all are found.
        if self.fleet.is_some() && self.config.search.survivors.all_found(count) {
            out.push(Action::Fleet(FleetNews::Detection { at }));
        }
        self.goto(at, out);
        self.set_phase(Phase::Found, &format!("survivor {count} found"), now, out);
        self.phase_timer = Some(PhaseTimer::HoverUntil {
            at: now + self.config.search.found_hover_s,
        });
        // Written whatever the phase did: the survivor must outlive a crash.
        self.persist(now, out);
    }

    /// The hover over a survivor is over: home when all are found, else search on.
    pub(super) fn hover_done(&mut self, now: f64, out: &mut Vec<Action>) {
        let found = self.book.survivors.len().max(1);
        if self.config.search.survivors.all_found(found) {
            let reason = match self.config.search.survivors {
                Survivors::Count(1) => "survivor found".to_string(),
                _ => format!("all {found} survivors found"),
            };
            let waiting: Vec<String> = self.book.queued().map(|d| d.id.to_string()).collect();
            if !waiting.is_empty() {
                // Kept in the record, and still answerable by id.
                self.log(
                    out,
                    Level::Info,
                    format!(
                        "queued detection(s) {} not asked: {reason}",
                        waiting.join(", ")
                    ),
                    vec![],
                );
            }
            self.return_home(&reason, now, out);
            return;
        }
        self.resume_search(
            &format!("{found} survivor(s) found, searching on"),
            now,
            out,
        );
    }

    /// Back to the search where it was before the detection: the same target and sweep.
    fn resume_search(&mut self, reason: &str, now: f64, out: &mut Vec<Action>) {
        let fallback = if self.has_search() {
            Phase::Search
        } else {
            Phase::Patrol
        };
        let point = self.book.resume.take();
        let phase = point
            .as_ref()
            .map(|p| p.phase)
            .filter(|p| matches!(p, Phase::Patrol | Phase::Dash | Phase::Search))
            .unwrap_or(fallback);
        self.set_phase(phase, reason, now, out);
        match point {
            Some(ResumePoint {
                target: Some(target),
                passing,
                leg,
                ..
            }) => {
                self.leg = leg;
                self.target = Some(target);
                // Back at the search altitude, toward the target it was flying to; passed at
                // speed as before (its feed-forward comes again with the next target).
                out.push(Action::Goto {
                    position: target,
                    altitude_m: self.altitude(),
                    velocity: Vec2::ZERO,
                });
                self.passing = passing;
            }
            _ => self.advance(now, out),
        }
        self.ask_next_queued(now, out);
    }

    /// Back in the search with detections waiting: the first still worth asking is asked
    /// now. One a false alarm or a found survivor now explains (the answer just given may
    /// be about the same thing) is dropped, with its reason in the log and the record.
    fn ask_next_queued(&mut self, now: f64, out: &mut Vec<Action>) {
        let cell_m = self.grid.cell_m();
        while self.book.confirming.is_none()
            && matches!(self.phase, Phase::Patrol | Phase::Dash | Phase::Search)
        {
            let Some(next) = self.book.queued().next().cloned() else {
                return;
            };
            let at = next.position;
            let explained = if let Some(zone) = self.book.false_alarm_at(at, now) {
                Some(format!("inside the false alarm zone of detection {zone}"))
            } else if let Some(s) = self.book.survivor_near(at) {
                Some(format!("survivor {} found before", s.id))
            } else {
                self.book
                    .detections
                    .iter()
                    .find(|d| {
                        d.id != next.id
                            && d.state == DetectionState::Unconfirmed
                            && d.position.distance(at) <= d.radius_m(cell_m)
                    })
                    .map(|d| format!("detection {} again (unconfirmed)", d.id))
            };
            let Some(reason) = explained else {
                self.ask(next.id, now, out);
                return;
            };
            // Its zone is answered: recorded as such, not asked.
            if let Some(d) = self.book.get_mut(next.id) {
                d.state = DetectionState::Rejected;
            }
            self.log(
                out,
                Level::Info,
                format!("queued detection {} is {reason}: not asked", next.id),
                vec![("DETECTION_ID", next.id.to_string())],
            );
            self.persist(now, out);
        }
    }

    /// The operator's answer to a detection.
    pub(super) fn on_answer(
        &mut self,
        command: OperatorCommand,
        now: f64,
        out: &mut Vec<Action>,
    ) -> super::Answer {
        let (id, confirm) = match command {
            OperatorCommand::Confirm(id) => (id, true),
            OperatorCommand::Reject(id) => (id, false),
            _ => return super::Answer::Denied("not an answer".into()),
        };
        let verb = if confirm { "confirm" } else { "reject" };
        let Some(state) = self.book.get(id).map(|d| d.state) else {
            return super::Answer::Denied(format!("{verb} {id}: no such detection"));
        };
        match state {
            DetectionState::Confirmed | DetectionState::Rejected => {
                return super::Answer::Denied(format!("{verb} {id}: already {}", state.name()));
            }
            DetectionState::Confirming | DetectionState::Unconfirmed | DetectionState::Queued => {}
        }
        let by = self.requester.clone().unwrap_or_else(|| "operator".into());
        let cell_m = self.grid.cell_m();
        let asked_now = self.book.confirming.map(|(c, _)| c) == Some(id);
        if asked_now {
            self.book.confirming = None;
        }
        let Some(detection) = self.book.get_mut(id) else {
            return super::Answer::Denied(format!("{verb} {id}: no such detection"));
        };
        detection.state = if confirm {
            DetectionState::Confirmed
        } else {
            DetectionState::Rejected
        };
        let detection = detection.clone();
        let radius_m = detection.radius_m(cell_m);
        if confirm {
            let flying = matches!(
                self.phase,
                Phase::Confirming | Phase::Patrol | Phase::Dash | Phase::Search
            );
            if flying {
                if !asked_now {
                    self.book.resume = Some(self.where_search_was());
                }
                self.survivor_found(id, detection.position, radius_m, &by, now, out);
            } else {
                // Answered late (on the way home, say): recorded, nothing flown.
                self.book.survivors.push(SurvivorRecord {
                    id,
                    position: detection.position,
                    time_s: now,
                    confirmed_by: by.clone(),
                    radius_m,
                });
                self.log(
                    out,
                    Level::Info,
                    format!(
                        "detection {id} confirmed by {by} in phase {}: recorded",
                        self.phase
                    ),
                    vec![("SURVIVOR_ID", id.to_string())],
                );
                self.persist(now, out);
            }
            return super::Answer::Accepted;
        }
        self.false_alarm(&detection, radius_m, &by, now, out);
        if asked_now && self.phase == Phase::Confirming {
            self.resume_search(&format!("detection {id} rejected"), now, out);
        }
        self.persist(now, out);
        super::Answer::Accepted
    }

    /// A rejected detection: its zone is looked at and empty for `false_alarm_ttl_s`.
    fn false_alarm(
        &mut self,
        detection: &DetectionRecord,
        radius_m: f64,
        by: &str,
        now: f64,
        out: &mut Vec<Action>,
    ) {
        let ttl = self.book.config.false_alarm_ttl_s;
        self.book.false_alarms.retain(|(_, until)| now < *until);
        self.book.false_alarms.push((
            FalseAlarm {
                id: detection.id,
                centre: detection.position,
                radius_m,
                holds_for_s: ttl,
            },
            now + ttl,
        ));
        let cells = self.look_at_zone(detection.position, radius_m, now);
        self.log(
            out,
            Level::Info,
            format!(
                "detection {} rejected by {by}: a false alarm; {cells} cells within {radius_m:.0} m \
                 of it count as looked at, detections there dropped for {ttl:.0} s",
                detection.id
            ),
            vec![
                ("DETECTION_ID", detection.id.to_string()),
                ("FALSE_ALARM_RADIUS_M", format!("{radius_m:.1}")),
            ],
        );
    }

    /// The cells whose centres lie in the zone: the planner hears the operator's answer as a
    /// strong empty look over the zone and each cell as looked at, and the search counts them
    /// as searched. Returns how many.
    fn look_at_zone(&mut self, centre: Vec2, radius_m: f64, now: f64) -> usize {
        let ctx = self.context(now);
        self.strategy.on_empty_zone(centre, radius_m, &ctx);
        let cells: Vec<_> = self
            .grid
            .searchable_cells()
            .filter(|&c| self.grid.center(c).distance(centre) <= radius_m)
            .collect();
        for &cell in &cells {
            self.strategy.on_looked(self.grid.center(cell), &ctx);
            if self.has_search() {
                self.searched.insert(cell);
            }
        }
        cells.len()
    }

    /// Whether a route's cell lies in a false-alarm zone still holding: looked at, and
    /// skipped as a restart skips the cells searched before.
    pub(super) fn in_false_alarm(&self, centre: Vec2, now: f64) -> bool {
        self.book.false_alarm_at(centre, now).is_some()
    }

    /// The question timed out.
    pub(super) fn confirm_timed_out(&mut self, now: f64, out: &mut Vec<Action>) {
        let Some((id, Some(until))) = self.book.confirming else {
            return;
        };
        if now < until {
            return;
        }
        self.book.confirming = None;
        let policy = self.book.config.on_unconfirmed;
        let cell_m = self.grid.cell_m();
        let Some(detection) = self.book.get_mut(id) else {
            return;
        };
        detection.state = DetectionState::Unconfirmed;
        let detection = detection.clone();
        self.log(
            out,
            Level::Warn,
            format!(
                "detection {id} not answered in {:.0} s: {}",
                self.book.config.confirm_timeout_s,
                policy.name()
            ),
            vec![("DETECTION_ID", id.to_string())],
        );
        match policy {
            OnUnconfirmed::Found => {
                if let Some(d) = self.book.get_mut(id) {
                    d.state = DetectionState::Confirmed;
                }
                let radius_m = detection.radius_m(cell_m);
                self.survivor_found(id, detection.position, radius_m, "policy", now, out);
            }
            OnUnconfirmed::Continue | OnUnconfirmed::Hold => {
                out.push(Action::Status(format!(
                    "sarpilot: detection {id} unanswered, searching on"
                )));
                self.resume_search(&format!("detection {id} unanswered"), now, out);
                self.persist(now, out);
            }
        }
    }

    /// A restored record's detections: the question in flight is asked no more (the drone
    /// is elsewhere by now), but may still be answered by id.
    pub(super) fn restore_detections(&mut self, record: &super::MissionRecord, now: f64) {
        self.book.next_id = record.next_detection_id;
        self.book.detections = record.detections.clone();
        for d in &mut self.book.detections {
            // Nor those waiting: by now the drone is elsewhere too.
            if matches!(d.state, DetectionState::Confirming | DetectionState::Queued) {
                d.state = DetectionState::Unconfirmed;
            }
        }
        self.book.survivors = record.survivors.clone();
        self.book.false_alarms = record
            .false_alarms
            .iter()
            .filter(|z| z.holds_for_s.is_finite() && z.holds_for_s > 0.0)
            .map(|z| (z.clone(), now + z.holds_for_s))
            .collect();
    }
}
