//! A daemon started while its vehicle may be flying: a record of an earlier run continued
//! (or not) as the vehicle is found, or a flying vehicle with no record taken in hand where
//! it is, never armed or taken off again in the air.

use super::{
    Action, Level, Mission, MissionConfig, MissionRecord, PhaseTimer, ResumePolicy, TakeoverCause,
    VehicleView,
};
use crate::geo::Vec2;
use crate::phase::Phase;
use crate::planner::{Context, PlanError};

/// A record stamped this little after now is taken as written now: clocks read a moment
/// apart.
const CLOCK_SLACK_S: f64 = 1.0;

impl Mission {
    /// A mission continuing from a record a previous run left. The record is applied when
    /// the first vehicle view arrives: in flight, per `policy`; on the ground, from scratch.
    pub fn restore(
        config: MissionConfig,
        auto_start: bool,
        record: MissionRecord,
        policy: ResumePolicy,
    ) -> Result<Self, PlanError> {
        let mut mission = Self::new(config, auto_start)?;
        mission.resume_policy = policy;
        // The host's clock goes on from the record's time (the daemon's `Clock::continuing`,
        // the simulator's world): what the record holds is placed on it from there.
        let written = record
            .mission_time_s
            .filter(|t| t.is_finite() && *t >= 0.0)
            .unwrap_or(0.0);
        let ctx = mission.context(written);
        for s in &record.sightings {
            let at = Context {
                uav: s.uav_at,
                ..ctx
            };
            // The record's sightings were valid when first planned; the strategy re-derives
            // the same plan from them (planning is deterministic).
            mission.strategy.on_sighting(&s.sighting, &at)?;
        }
        mission.sightings = record.sightings.clone();
        // Newest last, as many as a flight keeps.
        let kept = &record.kept_reports;
        mission.kept_reports = kept[kept.len().saturating_sub(super::MAX_KEPT_REPORTS)..].to_vec();
        mission.searched = record.searched.iter().copied().collect();
        mission.searched_before_restart = mission.searched.clone();
        mission.record_area = Some(record.area_fingerprint);
        mission.restore_detections(&record, written);
        mission.restored = Some((record, policy));
        Ok(mission)
    }

    /// The first view at start: a vehicle on the ground goes to preflight; one already flying
    /// (a restart with no usable record) is taken in hand where it is, never armed again.
    pub(super) fn first_view(&mut self, view: VehicleView, now: f64, out: &mut Vec<Action>) {
        if view.in_air {
            self.adopt_flying(view, now, out);
            return;
        }
        // Armed, and not known to be on the ground nor in the air: wait until it is known.
        if view.armed && !view.on_ground {
            return;
        }
        self.set_phase(Phase::Preflight, "autopilot heard", now, out);
        self.preflight(now, out);
    }

    /// A vehicle flying when there is no flight to continue: take it in hand where it is.
    fn adopt_flying(&mut self, view: VehicleView, now: f64, out: &mut Vec<Action>) {
        let Some(here) = view.position else { return };
        self.airborne_since = Some(now);
        self.last_ground_heard = now;
        self.armed_seen = view.armed;
        self.flight_altitude_m = view.altitude_m.max(1.0).min(self.search_altitude());
        self.log(
            out,
            Level::Warn,
            format!(
                "vehicle found flying at ({:.0}, {:.0}) m, {:.0} m up, with no mission record",
                here.x, here.y, view.altitude_m
            ),
            vec![],
        );
        match self.resume_policy {
            ResumePolicy::Search => {
                self.take_control(here, out);
                self.set_phase(
                    Phase::Patrol,
                    "found flying: patrolling from here",
                    now,
                    out,
                );
                self.advance(now, out);
            }
            ResumePolicy::Return => {
                self.enter(Phase::Patrol);
                self.return_home("found flying at start", now, out);
            }
        }
    }

    pub(super) fn apply_restored(
        &mut self,
        record: MissionRecord,
        policy: ResumePolicy,
        view: VehicleView,
        now: f64,
        out: &mut Vec<Action>,
    ) {
        if !view.in_air {
            // The previous flight is over.
            self.forget_restored_plan();
            self.log(
                out,
                Level::Info,
                "previous mission ended on the ground; starting afresh".into(),
                vec![],
            );
            return;
        }
        // A record of a flight that had not started or had ended cannot describe a vehicle in
        // the air: trust the vehicle.
        let flew = !matches!(
            record.phase,
            Phase::WaitingForVehicle | Phase::Preflight | Phase::Landed
        );
        let believable = flew && record.flight_time_s.is_finite() && record.flight_time_s >= 0.0;
        if !believable {
            self.log(
                out,
                Level::Warn,
                format!(
                    "the record (phase {}, {:.0} s flown) does not match a vehicle in the air; ignored",
                    record.phase, record.flight_time_s
                ),
                vec![],
            );
            self.forget_restored_plan();
            self.enter(Phase::WaitingForVehicle);
            self.adopt_flying(view, now, out);
            return;
        }
        if self.area_ready
            && let Some(fingerprint) = self.record_area.take()
            && fingerprint != Some(self.flown.fingerprint)
            && !self.searched.is_empty()
        {
            self.searched.clear();
            self.searched_before_restart.clear();
            self.log_area_mismatch(out);
        }
        self.flight_time_before_s = record.flight_time_s + self.time_down_s(&record, now, out);
        self.airborne_since = Some(now);
        self.last_ground_heard = now;
        self.return_reason = record.return_reason.clone();
        let flying_search = record.phase.is_searching() || record.phase == Phase::LinkLost;
        let here = view.position.unwrap_or(Vec2::ZERO);
        let search_phase = if !self.has_search() {
            Phase::Patrol
        } else {
            Phase::Search
        };
        if record.phase == Phase::TakenOver {
            // The pilot or the autopilot had it: still theirs until given back.
            self.enter(Phase::TakenOver);
            self.takeover = Some((TakeoverCause::ModeChange, search_phase));
            self.log(
                out,
                Level::Warn,
                "restarted while the vehicle was taken over: standing by".into(),
                vec![],
            );
            return;
        }
        if record.phase == Phase::Found
            && let Some(at) = record.target
        {
            // The survivor was found: hover over them again, then go home.
            self.enter(Phase::Found);
            self.phase_timer = Some(PhaseTimer::HoverUntil {
                at: now + self.config.search.found_hover_s,
            });
            self.take_control(here, out);
            self.goto(at, out);
            self.log(
                out,
                Level::Warn,
                format!(
                    "restarted over a found survivor at ({:.1}, {:.1})",
                    at.x, at.y
                ),
                vec![],
            );
            self.persist(now, out);
            return;
        }
        match (flying_search, policy) {
            (true, ResumePolicy::Search) => {
                self.enter(search_phase);
                self.take_control(here, out);
                self.log(
                    out,
                    Level::Warn,
                    format!(
                        "resuming the {} after a restart, {} cells already searched",
                        self.phase,
                        self.searched.len()
                    ),
                    vec![],
                );
                self.advance(now, out);
                self.persist(now, out);
            }
            _ => {
                self.enter(record.phase);
                let reason = record
                    .return_reason
                    .clone()
                    .unwrap_or_else(|| "restarted in flight".to_string());
                self.return_home(&reason, now, out);
            }
        }
    }

    /// How long the vehicle flew without this daemon, from the record's stamp to `now` on
    /// the wall clock: it stayed armed and in the air (the record is trusted only then), so
    /// it all counts as flight time. The clock is the daemon's; a restart of the daemon does
    /// not change it, a reboot of the computer can (a Raspberry Pi has no clock of its own
    /// until GPS or NTP sets it):
    /// - a clock that went back (the record written "later" than now, beyond a second): the
    ///   time down cannot be told, and is not counted (logged; the battery failsafe, the
    ///   autopilot's own reading, is unaffected);
    /// - a clock that jumped ahead: counted, however long; past the flight-time limit it
    ///   sends the drone home at once. Early is the safe side of a limit, and a vehicle that
    ///   really hovered alone that long must come home;
    /// - no stamp (an older record) or no wall clock: not counted, as before.
    fn time_down_s(&self, record: &MissionRecord, now: f64, out: &mut Vec<Action>) -> f64 {
        let (Some(written), Some(wall)) = (record.written_at_s, self.wall_clock_s(now)) else {
            self.log(
                out,
                Level::Info,
                "the record has no time written, or there is no wall clock: the time the daemon was down is not counted in the flight time".into(),
                vec![],
            );
            return 0.0;
        };
        let down = wall - written;
        if !down.is_finite() {
            return 0.0;
        }
        if down < -CLOCK_SLACK_S {
            self.log(
                out,
                Level::Warn,
                format!(
                    "the record was written {:.0} s after now by the wall clock (the clock went back): the time the daemon was down is not counted",
                    -down
                ),
                vec![("DOWN_S", format!("{down:.1}"))],
            );
            return 0.0;
        }
        let down = down.max(0.0);
        let limit = self.config.failsafe.flight_time_limit_s;
        let flown = record.flight_time_s + down;
        let text = if flown >= limit {
            format!(
                "the daemon was down {down:.0} s by the wall clock: {flown:.0} s flown, past the {limit:.0} s limit (or the clock jumped ahead)"
            )
        } else {
            format!(
                "the daemon was down {down:.0} s: counted in the flight time, {flown:.0} s flown"
            )
        };
        self.log(
            out,
            Level::Warn,
            text,
            vec![("DOWN_S", format!("{down:.1}"))],
        );
        down
    }

    /// Drops the sightings, the searched cells and the plan a record brought: a fresh
    /// strategy, as `Mission::new` builds it.
    fn forget_restored_plan(&mut self) {
        self.strategy = self
            .config
            .search
            .strategy
            .build(self.grid.clone(), &self.config.search.observer_posts());
        self.sightings.clear();
        self.searched.clear();
        self.searched_before_restart.clear();
    }
}
