//! The one door reports, detections and operator commands come through, from every input
//! (iceoryx2, the ground link, the autopilot's routing): validated, counted, logged, then
//! handed to the mission as events.

use crate::clock::utc_now_us;
use crate::ground::Reply;
use crate::mission::{Answer, Candidate, Event, OperatorCommand, Request};
use crate::planner::Sighting;
use crate::report::{Detection, ObserverReport, Rejection, Source, Validator};
use crate::vehicle::VehicleLink;
use std::collections::HashMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::time::Instant;
use tokio::sync::mpsc;

#[derive(Debug, Default)]
pub struct InputCounters {
    pub reports_accepted: AtomicU32,
    pub rejected: AtomicU32,
    pub detections: AtomicU32,
}

pub struct InputGate {
    validator: Mutex<Validator>,
    link: VehicleLink,
    events: mpsc::UnboundedSender<Event>,
    /// Mission time, for the sighting's time.
    clock: super::Clock,
    /// Wall time, for throttling.
    started: Instant,
    counters: InputCounters,
    /// When the ground was last passed on to the mission (microseconds since start).
    ground_heard_us: AtomicU64,
    /// How many rejections may be logged one by one.
    rejection_log: Mutex<LogBudget>,
    /// Requests waiting for the mission's answer, by id.
    waiting: Mutex<HashMap<u64, tokio::sync::oneshot::Sender<Answer>>>,
    next_request: AtomicU64,
    /// The mission's state as the host last summed it up (the ACK cache's "same state").
    mission_state: AtomicU64,
}

/// Lines a flood may write: at most `LINES` a window, the rest counted and summed up in one
/// line when the next window opens. A flood of rejections (100k lines in 10 s were seen)
/// would otherwise push the mission's own lines past journald's rate limit.
#[derive(Debug)]
pub struct LogBudget {
    window_start: Instant,
    logged: u32,
    suppressed: u64,
}

/// What to do with one more line.
#[derive(Debug, PartialEq, Eq)]
pub enum Budgeted {
    /// Log it; first say how many the last window dropped, if any.
    Log {
        suppressed_before: u64,
    },
    Drop,
}

impl LogBudget {
    pub const LINES: u32 = 20;
    pub const WINDOW: std::time::Duration = std::time::Duration::from_secs(10);

    pub fn new(now: Instant) -> Self {
        Self {
            window_start: now,
            logged: 0,
            suppressed: 0,
        }
    }

    pub fn take(&mut self, now: Instant) -> Budgeted {
        let mut suppressed_before = 0;
        if now.saturating_duration_since(self.window_start) >= Self::WINDOW {
            suppressed_before = std::mem::take(&mut self.suppressed);
            self.window_start = now;
            self.logged = 0;
        }
        if self.logged < Self::LINES {
            self.logged += 1;
            Budgeted::Log { suppressed_before }
        } else {
            self.suppressed += 1;
            Budgeted::Drop
        }
    }
}

/// Whether one more line of a possible flood may be logged now, through `budget`; first
/// logs how many lines about `what` the last window dropped. A poisoned lock drops the line.
pub fn budget_allows(budget: &Mutex<LogBudget>, what: &str) -> bool {
    let taken = budget
        .lock()
        .map_or(Budgeted::Drop, |mut b| b.take(Instant::now()));
    let Budgeted::Log { suppressed_before } = taken else {
        return false;
    };
    if suppressed_before > 0 {
        log::warn!(
            target: "sarpilot::reports",
            "{suppressed_before} more {what} in the last {} s not logged one by one",
            LogBudget::WINDOW.as_secs()
        );
    }
    true
}

/// The ground handler delivers to the gate like every other input does.
impl crate::ground::ReportSink for InputGate {
    fn report(&self, report: &ObserverReport, source: Source) -> Result<Reply, Rejection> {
        let sighting = self.check_report(report, source)?;
        let from = format!("observer {}", report.observer_id);
        Ok(self.request(from, Request::Sighting(sighting)))
    }
    fn operator(&self, command: OperatorCommand, source: Source, from: String) -> Reply {
        log::warn!(
            target: "sarpilot::reports",
            REPORT_SOURCE = source.name();
            "operator {} via {} from {from}",
            command.name(),
            source.name()
        );
        self.request(from, Request::Operator(command))
    }
    fn state(&self) -> u64 {
        self.mission_state.load(Ordering::Relaxed)
    }
    fn rejected(&self, rejection: &Rejection, source: Source, what: &str) {
        InputGate::rejected(self, rejection, source, what);
    }
    fn ground_heard(&self) {
        InputGate::ground_heard(self);
    }
}

impl InputGate {
    pub fn new(
        validator: Validator,
        link: VehicleLink,
        events: mpsc::UnboundedSender<Event>,
        clock: super::Clock,
    ) -> Self {
        let started = Instant::now();
        Self {
            validator: Mutex::new(validator),
            link,
            events,
            clock,
            started,
            counters: InputCounters::default(),
            ground_heard_us: AtomicU64::new(0),
            rejection_log: Mutex::new(LogBudget::new(started)),
            waiting: Mutex::new(HashMap::new()),
            next_request: AtomicU64::new(0),
            mission_state: AtomicU64::new(0),
        }
    }

    /// Hands a request to the mission; its answer comes back through [`InputGate::answer`].
    pub fn request(&self, from: String, request: Request) -> Reply {
        let id = self.next_request.fetch_add(1, Ordering::Relaxed) + 1;
        let (sender, receiver) = tokio::sync::oneshot::channel();
        let Ok(mut waiting) = self.waiting.lock() else {
            return Reply::Now(Answer::TemporarilyRejected("busy".into()));
        };
        // Answers nobody waits for any more (a timed-out sender) are not kept.
        waiting.retain(|_, s| !s.is_closed());
        waiting.insert(id, sender);
        drop(waiting);
        if self
            .events
            .send(Event::Request { id, from, request })
            .is_err()
        {
            self.take_waiting(id);
            return Reply::Now(Answer::TemporarilyRejected("mission not running".into()));
        }
        Reply::Later(receiver)
    }

    fn take_waiting(&self, id: u64) -> Option<tokio::sync::oneshot::Sender<Answer>> {
        self.waiting.lock().ok().and_then(|mut w| w.remove(&id))
    }

    /// The mission's answer to request `id`.
    pub fn answer(&self, id: u64, answer: Answer) {
        if let Some(sender) = self.take_waiting(id) {
            let _ = sender.send(answer);
        }
    }

    /// The mission's state after the event just handled.
    pub fn set_mission_state(&self, state: u64) {
        self.mission_state.store(state, Ordering::Relaxed);
    }

    /// A new search area for the reports' checks (the mission took a new one).
    pub fn set_area(&self, area: crate::area::Area) {
        self.validator().set_area(area);
    }

    /// The validator; its state stays consistent even if a holder panicked (each check
    /// updates it last, in one step).
    fn validator(&self) -> std::sync::MutexGuard<'_, Validator> {
        self.validator
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    pub fn counters(&self) -> &InputCounters {
        &self.counters
    }

    /// Validates a report and, if it passes, gives it to the mission.
    pub fn report(&self, report: &ObserverReport, source: Source) -> Result<(), Rejection> {
        let sighting = self.check_report(report, source)?;
        let _ = self.events.send(Event::Sighting(sighting));
        Ok(())
    }

    /// Validates, counts and logs a report as [`InputGate::report`] does, and returns its
    /// sighting for the caller to deliver (a fleet member's report, which the mission must
    /// not pass on again).
    pub fn check_report(
        &self,
        report: &ObserverReport,
        source: Source,
    ) -> Result<Sighting, Rejection> {
        let frame = self.link.snapshot().mission_frame();
        let now_us = utc_now_us();
        let checked = self
            .validator()
            .check_report(report, frame.as_ref(), now_us);
        let accepted = match checked {
            Ok(accepted) => accepted,
            Err(rejection) => {
                self.rejected(&rejection, source, &describe(report));
                return Err(rejection);
            }
        };
        self.counters
            .reports_accepted
            .fetch_add(1, Ordering::Relaxed);
        log::info!(
            target: "sarpilot::reports",
            REPORT_SOURCE = source.name(),
            REPORT_OBSERVER = report.observer_id,
            REPORT_SEQUENCE = report.sequence;
            "{} via {} accepted ({:.1} s old)",
            describe(report),
            source.name(),
            accepted.age_s
        );
        let sighting = Sighting {
            position: accepted.position,
            heading_deg: accepted.heading_deg,
            time_s: self.clock.now_s() - accepted.age_s,
            speed_mps: accepted.speed_mps,
            position_sigma_m: accepted.position_sigma_m,
            heading_sigma_deg: accepted.heading_sigma_deg,
        };
        Ok(sighting)
    }

    /// A detection placed by its detector: no uncertainty given, no class.
    pub fn detection(&self, detection: &Detection, source: Source) -> Result<(), Rejection> {
        self.candidate(detection, source, None, crate::report::class::PERSON)
    }

    /// Validates a detection; if it passes, the mission asks the operator about it.
    pub fn candidate(
        &self,
        detection: &Detection,
        source: Source,
        sigma_m: Option<f64>,
        class_id: u32,
    ) -> Result<(), Rejection> {
        let frame = self.link.snapshot().mission_frame();
        let checked = self
            .validator()
            .check_detection(detection, frame.as_ref(), utc_now_us());
        let what = format!(
            "detection {} of detector {}",
            detection.sequence, detection.detector_id
        );
        match checked {
            Ok(position) => {
                self.counters.detections.fetch_add(1, Ordering::Relaxed);
                log::info!(
                    target: "sarpilot::reports",
                    REPORT_SOURCE = source.name();
                    "{what} via {} accepted (confidence {:.2})",
                    source.name(),
                    detection.confidence
                );
                let _ = self.events.send(Event::Candidate(Candidate {
                    position,
                    sigma_m,
                    class_id,
                    confidence: detection.confidence,
                }));
                Ok(())
            }
            Err(rejection) => {
                self.rejected(&rejection, source, &what);
                Err(rejection)
            }
        }
    }

    pub fn operator(&self, command: OperatorCommand, source: Source) {
        log::warn!(
            target: "sarpilot::reports",
            REPORT_SOURCE = source.name();
            "operator {command:?} via {}",
            source.name()
        );
        let _ = self.events.send(Event::Operator(command));
    }

    /// Something valid arrived from the ground station: it is still there. Passed on at most
    /// twice a second, however chatty the ground station.
    pub fn ground_heard(&self) {
        let now_us = u64::try_from(self.started.elapsed().as_micros()).unwrap_or(u64::MAX);
        let last = self.ground_heard_us.load(Ordering::Relaxed);
        if now_us.saturating_sub(last) >= 500_000
            && self
                .ground_heard_us
                .compare_exchange(last, now_us, Ordering::Relaxed, Ordering::Relaxed)
                .is_ok()
        {
            let _ = self.events.send(Event::GroundHeard);
        }
    }

    /// Counts and logs a rejection found here or by an input (a bad signature).
    pub fn rejected(&self, rejection: &Rejection, source: Source, what: &str) {
        self.counters.rejected.fetch_add(1, Ordering::Relaxed);
        // Every rejection is counted (SEARCH_STATUS); a flood is not logged line by line.
        if !budget_allows(&self.rejection_log, "rejections") {
            return;
        }
        log::warn!(
            target: "sarpilot::reports",
            REJECT_REASON = rejection.kind(),
            REPORT_SOURCE = source.name();
            "{what} via {} rejected: {rejection}",
            source.name()
        );
    }
}

fn describe(report: &ObserverReport) -> String {
    format!(
        "report {} of observer {}",
        report.sequence, report.observer_id
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn a_flood_is_logged_up_to_the_budget_then_summed_up() {
        let t0 = Instant::now();
        let mut budget = LogBudget::new(t0);
        for _ in 0..LogBudget::LINES {
            assert_eq!(
                budget.take(t0),
                Budgeted::Log {
                    suppressed_before: 0
                }
            );
        }
        for _ in 0..1000 {
            assert_eq!(budget.take(t0 + Duration::from_secs(1)), Budgeted::Drop);
        }
        assert_eq!(
            budget.take(t0 + LogBudget::WINDOW),
            Budgeted::Log {
                suppressed_before: 1000
            }
        );
        assert_eq!(
            budget.take(t0 + LogBudget::WINDOW),
            Budgeted::Log {
                suppressed_before: 0
            }
        );
    }
}
