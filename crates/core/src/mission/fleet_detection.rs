//! Detections in a fleet. A drone's question goes to the others as a possible detection,
//! which they note and search on: a false alarm must not send a fleet home. Its answer
//! follows: a false alarm's zone is looked at and empty for every drone, and a confirmed
//! survivor is recorded by every drone, so a report near them no longer restarts a search,
//! and the fleet ends when `[search] survivors` are found between them.

use super::detection::{FalseAlarm, SurvivorRecord, ZONE_SIGMAS};
use super::{Action, Level, Mission, Phase};
use crate::fleet::{DroneId, FleetNews, SharedDetection};
use crate::geo::Vec2;
use crate::report::DetectionState;

impl Mission {
    /// Tells the fleet where this drone's detection `id` stands now (nothing alone).
    pub(super) fn share_detection(&self, id: u32, out: &mut Vec<Action>) {
        if self.fleet.is_none() {
            return;
        }
        if let Some(d) = self.book.get(id) {
            out.push(Action::Fleet(FleetNews::Detection(SharedDetection {
                id: d.id,
                position: d.position,
                sigma_m: d.sigma_m,
                class_id: d.class_id,
                confidence: d.confidence,
                state: d.state,
            })));
        }
    }

    /// Tells the fleet of a survivor this drone found: the zone that explains a report is
    /// `radius_m`, sent as the uncertainty that gives it.
    pub(super) fn share_survivor(&self, id: u32, at: Vec2, radius_m: f64, out: &mut Vec<Action>) {
        if self.fleet.is_none() {
            return;
        }
        let asked = self.book.get(id).filter(|_| id != 0);
        out.push(Action::Fleet(FleetNews::Detection(SharedDetection {
            id,
            position: at,
            sigma_m: radius_m / ZONE_SIGMAS,
            class_id: asked.map_or(crate::report::class::PERSON, |d| d.class_id),
            confidence: asked.map_or(1.0, |d| d.confidence),
            state: DetectionState::Confirmed,
        })));
    }

    /// This drone's answered detections again, now and then (with the latest report): a
    /// drone cut off when they were answered learns them when the link heals. The others
    /// take each once.
    pub(super) fn reannounce_detections(&self, now: f64, out: &mut Vec<Action>) {
        let own_zones: Vec<u32> = self
            .book
            .false_alarms
            .iter()
            .filter(|(z, until)| z.drone.is_none() && now < *until)
            .map(|(z, _)| z.id)
            .collect();
        for id in own_zones {
            self.share_detection(id, out);
        }
        for s in self.book.survivors.iter().filter(|s| s.drone.is_none()) {
            self.share_survivor(s.id, s.position, s.radius_m, out);
        }
    }

    /// Another drone's detection, checked by the host (a member's, signed when the fleet is
    /// signed, inside the area; an unsigned one arrives as a possible detection only).
    pub(super) fn on_fleet_detection(
        &mut self,
        from: DroneId,
        d: SharedDetection,
        now: f64,
        out: &mut Vec<Action>,
    ) {
        let valid = d.position.is_finite()
            && d.sigma_m.is_finite()
            && d.sigma_m >= 0.0
            && d.confidence.is_finite();
        if !valid {
            return;
        }
        let at = d.position;
        let fields = vec![
            ("FLEET_FROM", from.to_string()),
            ("DETECTION_ID", d.id.to_string()),
            ("DETECTION_X", format!("{:.1}", at.x)),
            ("DETECTION_Y", format!("{:.1}", at.y)),
        ];
        let radius_m = (ZONE_SIGMAS * d.sigma_m).max(self.grid.cell_m() / 2.0);
        match d.state {
            DetectionState::Confirming | DetectionState::Unconfirmed | DetectionState::Queued => {
                let text = format!(
                    "drone {from} asks about a possible detection {} at ({:.1}, {:.1}), {} {:.2} ({}): noted, the search goes on",
                    d.id,
                    at.x,
                    at.y,
                    crate::report::class::name(d.class_id),
                    d.confidence,
                    d.state.name()
                );
                self.log(out, Level::Info, text, fields);
            }
            DetectionState::Rejected => {
                let known = self
                    .book
                    .false_alarms
                    .iter()
                    .any(|(z, until)| z.drone == Some(from) && z.id == d.id && now < *until);
                if known {
                    return;
                }
                let ttl = self.book.config.false_alarm_ttl_s;
                self.book.false_alarms.retain(|(_, until)| now < *until);
                self.book.false_alarms.push((
                    FalseAlarm {
                        id: d.id,
                        centre: at,
                        radius_m,
                        holds_for_s: ttl,
                        drone: Some(from),
                    },
                    now + ttl,
                ));
                let cells = self.look_at_zone(at, radius_m, now);
                let text = format!(
                    "drone {from}'s detection {} rejected: a false alarm; {cells} cells within \
                     {radius_m:.0} m of ({:.1}, {:.1}) count as looked at, detections there \
                     dropped for {ttl:.0} s",
                    d.id, at.x, at.y
                );
                self.log(out, Level::Info, text, fields);
                // Flying to a cell in it: that look is done, the next target instead.
                let heading_in = self.target.is_some_and(|t| t.distance(at) <= radius_m);
                if heading_in && matches!(self.phase, Phase::Patrol | Phase::Dash | Phase::Search) {
                    self.advance(now, out);
                }
                self.persist(now, out);
            }
            DetectionState::Confirmed => self.fleet_survivor(from, d, radius_m, now, out, fields),
        }
    }

    /// A survivor another drone found: recorded once (by its sender and id, or where a
    /// survivor is known already), and the end of the search when all wanted are found.
    fn fleet_survivor(
        &mut self,
        from: DroneId,
        d: SharedDetection,
        radius_m: f64,
        now: f64,
        out: &mut Vec<Action>,
        fields: Vec<(&'static str, String)>,
    ) {
        let at = d.position;
        let same = |s: &SurvivorRecord| s.drone == Some(from) && s.id == d.id && d.id != 0;
        if self.book.survivors.iter().any(same) {
            return;
        }
        if let Some(known) = self.book.survivor_near(at) {
            let text = format!(
                "drone {from}'s survivor {} at ({:.1}, {:.1}) is survivor {} found before",
                d.id, at.x, at.y, known.id
            );
            self.log(out, Level::Info, text, fields);
            return;
        }
        self.book.survivors.push(SurvivorRecord {
            id: d.id,
            position: at,
            time_s: now,
            confirmed_by: format!("drone {from}"),
            radius_m,
            drone: Some(from),
        });
        let count = self.book.survivors.len();
        let wanted = self.config.search.survivors;
        let of = match wanted {
            super::Survivors::Count(n) => n.to_string(),
            super::Survivors::Unknown => "unknown".into(),
        };
        let mut fields = fields;
        fields.push(("SURVIVOR_ID", d.id.to_string()));
        self.log(
            out,
            Level::Info,
            format!(
                "drone {from} found survivor {} at ({:.1}, {:.1}): {count} found of {of}",
                d.id, at.x, at.y
            ),
            fields,
        );
        self.persist(now, out);
        if !wanted.all_found(count) {
            return;
        }
        // Over a survivor of its own the hover ends first, and goes home then.
        if matches!(
            self.phase,
            Phase::Patrol | Phase::Dash | Phase::Search | Phase::Confirming
        ) {
            self.book.confirming = None;
            let reason = match wanted {
                super::Survivors::Count(1) => format!("drone {from} found the survivor"),
                _ => format!("all {count} survivors found, the last by drone {from}"),
            };
            self.return_home(&reason, now, out);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fleet::{FleetMessage, FleetSettings, MemberStatus};
    use crate::mission::{
        Answer, Event, FailsafeConfig, MissionConfig, OperatorCommand, Request, SearchConfig,
        Survivors, VehicleView,
    };
    use crate::planner::Sighting;

    fn view(x: f64, y: f64) -> VehicleView {
        VehicleView {
            position: Some(Vec2::new(x, y)),
            altitude_m: 15.0,
            position_age_s: 0.0,
            velocity: Vec2::ZERO,
            armed: true,
            in_air: true,
            on_ground: false,
            gps_ok: true,
            home_set: true,
            battery_percent: Some(90.0),
            mode: Some(crate::mission::FlightMode::External),
            reboots: 0,
            prearm_ok: Some(true),
            failsafe_notice_age_s: None,
            ground_mode_command: None,
        }
    }

    /// Drone 2 of a fleet, patrolling at t = 10 s, looking for `survivors`.
    fn member(survivors: Survivors) -> (Mission, f64) {
        let config = MissionConfig {
            search: SearchConfig {
                origin_m: [-100.0, -100.0],
                width_m: 200.0,
                height_m: 200.0,
                cell_m: 20.0,
                altitude_m: 15.0,
                acceptance_radius_m: 2.0,
                found_hover_s: 5.0,
                survivors,
                ..SearchConfig::default()
            },
            failsafe: FailsafeConfig::default(),
            reports: Default::default(),
        };
        let mut m = Mission::new(config, true).expect("a mission");
        m.join_fleet(FleetSettings::new(2));
        m.handle(Event::LinkUp, 0.0);
        let on_ground = VehicleView {
            altitude_m: 0.0,
            armed: false,
            in_air: false,
            on_ground: true,
            mode: Some(crate::mission::FlightMode::Hold),
            ..view(0.0, 0.0)
        };
        m.handle(Event::Vehicle(on_ground), 0.1);
        m.handle(Event::TookOff { altitude_m: 15.0 }, 10.0);
        assert_eq!(m.phase(), Phase::Patrol);
        (m, 10.0)
    }

    fn news(from: DroneId, id: u32, x: f64, y: f64, state: DetectionState) -> Event {
        Event::Fleet(FleetMessage {
            from,
            sent_s: 0.0,
            news: FleetNews::Detection(SharedDetection {
                id,
                position: Vec2::new(x, y),
                sigma_m: 10.0,
                class_id: crate::report::class::PERSON,
                confidence: 0.8,
                state,
            }),
        })
    }

    fn shared(actions: &[Action]) -> Vec<SharedDetection> {
        actions
            .iter()
            .filter_map(|a| match a {
                Action::Fleet(FleetNews::Detection(d)) => Some(*d),
                _ => None,
            })
            .collect()
    }

    fn sighting(x: f64, y: f64, time_s: f64) -> Sighting {
        Sighting {
            position: Vec2::new(x, y),
            heading_deg: 90.0,
            time_s,
            speed_mps: None,
            position_sigma_m: None,
            heading_sigma_deg: None,
        }
    }

    /// The last position target among `actions`.
    fn goto(actions: &[Action]) -> Option<Vec2> {
        actions.iter().rev().find_map(|a| match a {
            Action::Goto { position, .. } => Some(*position),
            _ => None,
        })
    }

    fn logged(actions: &[Action], text: &str) -> bool {
        actions
            .iter()
            .any(|a| matches!(a, Action::Log(r) if r.message.contains(text)))
    }

    #[test]
    fn a_new_target_while_holding_short_of_a_keep_out_is_held_for_again() {
        let (mut m, now) = member(Survivors::Count(1));
        // Drone 3 comes down over home from above, a column drone 2 keeps out of.
        let landing = MemberStatus {
            phase: Phase::Landing,
            position: Some(Vec2::ZERO),
            battery_percent: Some(80.0),
            altitude_m: Some(30.0),
            target: None,
            cells_searched: 0,
            area: None,
        };
        let heard = |now: f64| {
            Event::Fleet(FleetMessage {
                from: 3,
                sent_s: now,
                news: FleetNews::Status(landing),
            })
        };
        let me = Vec2::new(-40.0, 0.0);
        m.handle(heard(now), now);
        m.handle(Event::Vehicle(view(me.x, me.y)), now);
        // A report across home: the leg there holds short of the column.
        let a = m.handle(Event::Sighting(sighting(40.0, 0.0, now)), now + 0.1);
        assert!(goto(&a).is_some_and(|t| t.x > 30.0), "{a:?}");
        let a = m.handle(Event::Vehicle(view(me.x, me.y)), now + 0.2);
        assert!(logged(&a, "holding at (-40.0, 0.0)"), "{a:?}");
        assert_eq!(goto(&a), Some(me));
        // A second report, still across home: sent there, and held again at once, not left
        // to fly on through the column.
        m.handle(heard(now + 1.0), now + 1.0);
        let a = m.handle(Event::Sighting(sighting(60.0, -10.0, now + 1.0)), now + 1.1);
        assert!(goto(&a).is_some_and(|t| t.x > 30.0), "{a:?}");
        let a = m.handle(Event::Vehicle(view(me.x, me.y)), now + 1.2);
        assert_eq!(goto(&a), Some(me), "{a:?}");
    }

    #[test]
    fn another_drones_possible_detection_is_noted_and_the_search_goes_on() {
        let (mut m, now) = member(Survivors::Count(1));
        let a = m.handle(news(1, 4, 30.0, 30.0, DetectionState::Confirming), now);
        assert_eq!(m.phase(), Phase::Patrol);
        assert!(logged(&a, "possible detection 4"), "{a:?}");
        let a = m.handle(
            news(1, 4, 30.0, 30.0, DetectionState::Unconfirmed),
            now + 1.0,
        );
        assert_eq!(m.phase(), Phase::Patrol, "{a:?}");
        assert!(m.survivors().is_empty() && m.false_alarms(now).is_empty());
    }

    #[test]
    fn another_drones_false_alarm_is_looked_at_and_skipped_here() {
        let (mut m, now) = member(Survivors::Count(1));
        let a = m.handle(news(1, 4, 30.0, 30.0, DetectionState::Rejected), now);
        assert_eq!(m.phase(), Phase::Patrol);
        let zones = m.false_alarms(now);
        assert_eq!(zones.len(), 1);
        assert_eq!((zones[0].drone, zones[0].id), (Some(1), 4));
        assert!(
            (zones[0].radius_m - 30.0).abs() < 1e-9,
            "3 sigma: {zones:?}"
        );
        assert!(logged(&a, "drone 1's detection 4 rejected"), "{a:?}");
        // Heard again (a repeat): taken once.
        let a = m.handle(news(1, 4, 30.0, 30.0, DetectionState::Rejected), now + 1.0);
        assert!(!logged(&a, "rejected"), "{a:?}");
        assert_eq!(m.false_alarms(now + 1.0).len(), 1);
        // This drone's own camera there: dropped, no question.
        m.handle(
            Event::Candidate(crate::mission::Candidate {
                position: Vec2::new(35.0, 25.0),
                sigma_m: Some(3.0),
                class_id: crate::report::class::PERSON,
                confidence: 0.9,
            }),
            now + 2.0,
        );
        assert_eq!(m.phase(), Phase::Patrol);
        assert!(m.detections().is_empty());
        // The patrol never flies into it.
        let zone = m.false_alarms(now + 2.0)[0].clone();
        let mut t = now + 2.0;
        for _ in 0..40 {
            let Some(target) = m.target() else { break };
            assert!(
                target.distance(zone.centre) > zone.radius_m,
                "{target:?} is in {zone:?}"
            );
            t += 1.0;
            m.handle(Event::Vehicle(view(target.x, target.y)), t);
        }
        // It survives a restart as drone 1's.
        let record = m.record(t);
        assert_eq!(record.false_alarms[0].drone, Some(1));
    }

    #[test]
    fn a_survivor_another_drone_found_is_recorded_and_the_fleet_searches_on_for_the_rest() {
        let (mut m, now) = member(Survivors::Count(2));
        let a = m.handle(news(1, 3, 30.0, 30.0, DetectionState::Confirmed), now);
        assert_eq!(m.phase(), Phase::Patrol, "{a:?}");
        assert!(logged(&a, "drone 1 found survivor 3"), "{a:?}");
        assert_eq!(m.survivors().len(), 1);
        assert_eq!(m.survivors()[0].drone, Some(1));
        assert_eq!(m.record(now).survivors[0].confirmed_by, "drone 1");
        // A repeat, and another drone's confirmation of the same person: counted once.
        m.handle(news(1, 3, 30.0, 30.0, DetectionState::Confirmed), now + 1.0);
        m.handle(news(3, 1, 32.0, 28.0, DetectionState::Confirmed), now + 1.0);
        assert_eq!(m.survivors().len(), 1);
        assert_eq!(m.phase(), Phase::Patrol);
        // A report near them no longer restarts a search.
        let near = Sighting {
            position: Vec2::new(35.0, 30.0),
            heading_deg: 90.0,
            time_s: now + 2.0,
            speed_mps: None,
            position_sigma_m: None,
            heading_sigma_deg: None,
        };
        m.handle(
            Event::Request {
                id: 1,
                from: "observer 1".into(),
                request: Request::Sighting(near),
            },
            now + 2.0,
        );
        let answers = m.take_answers();
        assert!(
            matches!(&answers[0].1, Answer::Denied(r) if r.contains("survivor 3")),
            "{answers:?}"
        );
        assert_eq!(m.phase(), Phase::Patrol);
        // The second, found by drone 3: all found, the fleet goes home.
        let a = m.handle(
            news(3, 2, -60.0, -60.0, DetectionState::Confirmed),
            now + 3.0,
        );
        assert_eq!(m.phase(), Phase::Returning, "{a:?}");
        assert!(
            logged(&a, "all 2 survivors found, the last by drone 3"),
            "{a:?}"
        );
    }

    #[test]
    fn with_one_survivor_wanted_another_drones_find_sends_this_one_home() {
        let (mut m, now) = member(Survivors::Count(1));
        let a = m.handle(news(1, 3, 30.0, 30.0, DetectionState::Confirmed), now);
        assert_eq!(m.phase(), Phase::Returning);
        assert!(logged(&a, "drone 1 found the survivor"), "{a:?}");
    }

    #[test]
    fn this_drones_question_and_its_answers_go_to_the_fleet() {
        let (mut m, now) = member(Survivors::Count(2));
        let candidate = |x: f64, y: f64| {
            Event::Candidate(crate::mission::Candidate {
                position: Vec2::new(x, y),
                sigma_m: Some(4.0),
                class_id: crate::report::class::PERSON,
                confidence: 0.7,
            })
        };
        let a = m.handle(candidate(30.0, 30.0), now);
        let told = shared(&a);
        assert_eq!(told.len(), 1, "{a:?}");
        assert_eq!(
            (told[0].id, told[0].state, told[0].sigma_m),
            (1, DetectionState::Confirming, 4.0)
        );
        let ask = |m: &mut Mission, id: u64, command: OperatorCommand, t: f64| {
            let a = m.handle(
                Event::Request {
                    id,
                    from: "ground system 255".into(),
                    request: Request::Operator(command),
                },
                t,
            );
            assert_eq!(m.take_answers()[0].1, Answer::Accepted);
            a
        };
        let a = ask(&mut m, 1, OperatorCommand::Reject(1), now + 1.0);
        assert_eq!(shared(&a)[0].state, DetectionState::Rejected);
        m.handle(candidate(-60.0, -60.0), now + 2.0);
        let a = ask(&mut m, 2, OperatorCommand::Confirm(2), now + 3.0);
        let told = shared(&a);
        assert_eq!(told.len(), 1, "{a:?}");
        assert_eq!((told[0].id, told[0].state), (2, DetectionState::Confirmed));
        assert!((told[0].sigma_m * ZONE_SIGMAS - 12.0).abs() < 1e-9);
        // Repeated with the report: the false alarm and the survivor, never the others'.
        m.handle(news(3, 9, 0.0, 0.0, DetectionState::Confirmed), now + 4.0);
        let mut again = Vec::new();
        m.reannounce_detections(now + 5.0, &mut again);
        let again: Vec<_> = shared(&again).iter().map(|d| (d.id, d.state)).collect();
        assert_eq!(
            again,
            vec![
                (1, DetectionState::Rejected),
                (2, DetectionState::Confirmed)
            ]
        );
    }
}
