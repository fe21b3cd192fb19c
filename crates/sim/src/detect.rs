//! A detection is a question, not an answer: the confirming detour, the operator's answer,
//! and the false alarms that make the question worth asking.
//!
//! A detection starts a detour: the drone flies over the point at the confirm altitude and
//! holds there up to the confirm timeout for the operator. A confirmed survivor is recorded,
//! the drone hovers `found_hover_s` over them and searches on for the others; a rejected
//! detection is a false alarm, whose zone is not flown to again within the ttl, and the
//! search carries on where it was. While it holds over a point the mission goes on hearing
//! the vehicle, and its planner goes on hearing the camera's empty looks there: that is the
//! strong empty look over a false alarm's zone. The host flies the detour in place of the
//! mission's target ([`Pair::set_detour`](crate::pair::Pair::set_detour)) and streams the
//! mission's target again once it is over.

use crate::models::Camera;
use crate::scenario::{DetectionConfig, Scenario, Unconfirmed};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Poisson};
use sarpilot_core::geo::Vec2;

/// What the camera took for a survivor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seen {
    /// A survivor, by the world's index.
    Survivor(usize),
    /// A false alarm, by its place's index.
    FalseAlarm(usize),
}

/// Where false alarms wait: fixed places (debris, an animal, a warm stone) drawn for a run
/// from their own stream, so every strategy flies over the same ones (common random
/// numbers) and the world's draws do not move. The count is Poisson with the scenario's
/// density over the area's rectangle, so that first passes over a km² meet
/// `false_alarms_per_km2` of them on average.
pub fn false_alarm_sites(scenario: &Scenario, seed: u64, run: u64) -> Vec<Vec2> {
    let density = scenario.uav.false_alarms_per_km2;
    if density <= 0.0 {
        return Vec::new();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xFA15_E0A1_A4A5);
    rng.set_stream(run);
    let (w, h) = (scenario.area.width_m, scenario.area.height_m);
    let mean = density * w * h / 1e6;
    let count = Poisson::new(mean).map_or(0.0, |p| p.sample(&mut rng));
    (0..count as u64)
        .map(|_| Vec2::new(rng.random_range(0.0..=w), rng.random_range(0.0..=h)))
        .collect()
}

/// A detour in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detour {
    pub seen: Seen,
    /// The detection's point, scenario frame.
    pub at: Vec2,
    pub began_s: f64,
    /// When the drone got over the point (within the acceptance radius, at the confirm
    /// altitude): the hold's timeout counts from then.
    arrived_s: Option<f64>,
    /// When the operator's answer reaches the drone; `None`: never.
    answer_s: Option<f64>,
    /// Confirmed (by the operator, or by `on_unconfirmed = "found"`): hovering for the
    /// ground team until then (set once over the point).
    hover_until: Option<f64>,
    confirmed: bool,
}

/// What a detour came to at one step, for the host to record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Answer {
    /// Taken as a survivor: by the operator, or at the timeout under `on_unconfirmed =
    /// "found"` (`by_operator` false). A false alarm may be taken so, never by the operator.
    Confirmed {
        seen: Seen,
        at: Vec2,
        by_operator: bool,
    },
    /// The operator rejected it: a false alarm.
    Rejected { seen: Seen, at: Vec2 },
    /// Nobody answered within the timeout; recorded, and the search goes on.
    Unconfirmed { seen: Seen, at: Vec2 },
    /// The detour is over (the answer given, the hover done): the search resumes. `lost_s`
    /// is the time since the detection.
    Over { seen: Seen, lost_s: f64 },
}

/// Which false alarms one drone's camera has in view: a place sets the detector off as it
/// comes into view, once.
#[derive(Debug, Clone, Default)]
pub struct View {
    in_view: Vec<bool>,
}

impl View {
    pub fn new(false_alarm_sites: usize) -> Self {
        Self {
            in_view: vec![false; false_alarm_sites],
        }
    }

    /// The false alarms that came into the camera's view this step, first to last. Call it
    /// every step the camera is in the air, whether or not a detour is flown, so that a place
    /// in view all along does not fire again.
    pub fn false_alarms_in_view(
        &mut self,
        sites: &[Vec2],
        camera: &Camera,
        from: Vec2,
        out: &mut Vec<usize>,
    ) {
        for (index, (&site, was)) in sites.iter().zip(&mut self.in_view).enumerate() {
            let now_in = camera.sees(from, site);
            if now_in && !*was {
                out.push(index);
            }
            *was = now_in;
        }
    }
}

/// One drone's side of the loop: its detour and the zones it ignores.
#[derive(Debug, Clone, Default)]
pub struct Confirmer {
    pub detour: Option<Detour>,
    /// Zones not flown to again: centre, radius and until when.
    zones: Vec<(Vec2, f64, f64)>,
    /// Unanswered survivors whose answer comes after the drone gave up waiting: the answer
    /// still records them (when it comes), though the drone has gone on.
    late: Vec<(f64, Seen, Vec2)>,
}

impl Confirmer {
    pub fn busy(&self) -> bool {
        self.detour.is_some()
    }

    /// Whether a detection at `at` falls in a zone still ignored at `now`.
    pub fn ignores(&self, at: Vec2, now: f64) -> bool {
        self.zones
            .iter()
            .any(|&(centre, radius, until)| now < until && at.distance(centre) <= radius)
    }

    /// Starts the detour for a detection at `at`.
    pub fn start(&mut self, seen: Seen, at: Vec2, now: f64, config: &DetectionConfig) {
        self.detour = Some(Detour {
            seen,
            at,
            began_s: now,
            arrived_s: None,
            answer_s: config
                .operator_answers
                .then_some(now + config.operator_delay_s),
            hover_until: None,
            confirmed: false,
        });
    }

    /// The detour was cut short (a failsafe, a return): nothing more of it.
    pub fn cancel(&mut self) {
        self.detour = None;
    }

    /// Where the host flies instead of the mission's target, and how high.
    pub fn hold_point(&self, altitude_m: f64) -> Option<(Vec2, f64)> {
        self.detour.map(|d| (d.at, altitude_m))
    }

    /// One step of the loop at `now`, the drone at `position` and `altitude_m`: answers due,
    /// arrival over the point, the timeout, the hover. `zone_m` is the radius of the zone a
    /// false alarm leaves ignored.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        now: f64,
        position: Vec2,
        altitude_m: f64,
        config: &DetectionConfig,
        confirm_altitude_m: f64,
        acceptance_m: f64,
        zone_m: f64,
        out: &mut Vec<Answer>,
    ) {
        let late = std::mem::take(&mut self.late);
        for (due, seen, at) in late {
            if now >= due {
                if matches!(seen, Seen::Survivor(_)) {
                    out.push(Answer::Confirmed {
                        seen,
                        at,
                        by_operator: true,
                    });
                }
            } else {
                self.late.push((due, seen, at));
            }
        }
        let Some(mut d) = self.detour else {
            return;
        };
        let over_point = position.distance(d.at) <= acceptance_m
            && (altitude_m - confirm_altitude_m).abs() <= 1.0;
        if d.arrived_s.is_none() && over_point {
            d.arrived_s = Some(now);
        }
        if !d.confirmed && d.answer_s.is_some_and(|t| now >= t) {
            d.answer_s = None;
            match d.seen {
                Seen::Survivor(_) => {
                    d.confirmed = true;
                    out.push(Answer::Confirmed {
                        seen: d.seen,
                        at: d.at,
                        by_operator: true,
                    });
                }
                Seen::FalseAlarm(_) => {
                    self.zones
                        .push((d.at, zone_m, now + config.false_alarm_ttl_s));
                    out.push(Answer::Rejected {
                        seen: d.seen,
                        at: d.at,
                    });
                    return self.over(d, now, out);
                }
            }
        }
        if !d.confirmed
            && let Some(arrived) = d.arrived_s
            && now - arrived >= config.confirm_timeout_s
        {
            match config.on_unconfirmed {
                Unconfirmed::Hold => {}
                Unconfirmed::Continue => {
                    // Its zone is left alone for the ttl too: flying back to it to ask again
                    // an operator who does not answer would eat the flight.
                    self.zones
                        .push((d.at, zone_m, now + config.false_alarm_ttl_s));
                    if let Some(due) = d.answer_s {
                        self.late.push((due, d.seen, d.at));
                    }
                    out.push(Answer::Unconfirmed {
                        seen: d.seen,
                        at: d.at,
                    });
                    return self.over(d, now, out);
                }
                Unconfirmed::Found => {
                    d.confirmed = true;
                    out.push(Answer::Confirmed {
                        seen: d.seen,
                        at: d.at,
                        by_operator: false,
                    });
                }
            }
        }
        if d.confirmed {
            if d.hover_until.is_none()
                && let Some(arrived) = d.arrived_s
            {
                d.hover_until = Some(arrived.max(now) + config.found_hover_s);
            }
            if d.hover_until.is_some_and(|until| now >= until) {
                // The survivor's zone is theirs: no detour to them again.
                self.zones.push((d.at, zone_m, f64::INFINITY));
                return self.over(d, now, out);
            }
        }
        self.detour = Some(d);
    }

    fn over(&mut self, d: Detour, now: f64, out: &mut Vec<Answer>) {
        self.detour = None;
        out.push(Answer::Over {
            seen: d.seen,
            lost_s: now - d.began_s,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::BUILT_IN;

    fn scenario() -> Scenario {
        Scenario::parse(BUILT_IN[0].1).unwrap()
    }

    fn config(delay_s: f64) -> DetectionConfig {
        DetectionConfig {
            operator_delay_s: delay_s,
            ..DetectionConfig::default()
        }
    }

    /// Steps the confirmer with the drone already over the point, until the detour is over.
    fn fly(c: &mut Confirmer, config: &DetectionConfig, from: f64, at: Vec2) -> Vec<(f64, Answer)> {
        let mut all = Vec::new();
        let mut now = from;
        while c.busy() && now < from + 1000.0 {
            let mut out = Vec::new();
            c.step(now, at, 9.0, config, 9.0, 3.0, 9.0, &mut out);
            all.extend(out.into_iter().map(|a| (now, a)));
            now += 0.1;
        }
        all
    }

    #[test]
    fn the_false_alarm_count_matches_its_density() {
        // 20 per km² over 0.36 km²: 7.2 a run. Over 2000 runs the mean is within 0.15 of it
        // (the standard error is sqrt(7.2 / 2000) = 0.06: 2.5 sigma), and the variance is
        // the Poisson's (the mean again) within 15%.
        let mut s = scenario();
        s.uav.false_alarms_per_km2 = 20.0;
        let counts: Vec<f64> = (0..2000)
            .map(|run| false_alarm_sites(&s, 1, run).len() as f64)
            .collect();
        let mean = counts.iter().sum::<f64>() / counts.len() as f64;
        let variance =
            counts.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / (counts.len() - 1) as f64;
        assert!((mean - 7.2).abs() < 0.15, "mean {mean}");
        assert!((variance / 7.2 - 1.0).abs() < 0.15, "variance {variance}");
        // Inside the area, and the same for every strategy (a function of seed and run).
        for site in false_alarm_sites(&s, 1, 3) {
            assert!((0.0..=600.0).contains(&site.x) && (0.0..=600.0).contains(&site.y));
        }
        assert_eq!(false_alarm_sites(&s, 1, 3), false_alarm_sites(&s, 1, 3));
        s.uav.false_alarms_per_km2 = 0.0;
        assert!(false_alarm_sites(&s, 1, 3).is_empty());
    }

    #[test]
    fn a_place_fires_as_it_comes_into_view_not_while_it_stays() {
        let s = scenario();
        let camera = Camera::new(&s);
        let sites = [Vec2::new(100.0, 100.0)];
        let mut c = View::new(sites.len());
        let mut fired = Vec::new();
        for x in 0..40 {
            // Across it at 1 m a step, the footprint 18 m wide: in view for 19 steps.
            let from = Vec2::new(80.0 + f64::from(x), 100.0);
            c.false_alarms_in_view(&sites, &camera, from, &mut fired);
        }
        assert_eq!(fired, vec![0]);
        // Back over it: it fires again (the zone rule is the host's, through `ignores`).
        c.false_alarms_in_view(&sites, &camera, Vec2::new(100.0, 100.0), &mut fired);
        assert_eq!(fired, vec![0, 0]);
    }

    #[test]
    fn a_rejected_false_alarm_is_ignored_within_the_ttl_and_the_search_resumes() {
        let config = config(20.0);
        let at = Vec2::new(50.0, 50.0);
        let mut c = Confirmer::default();
        c.start(Seen::FalseAlarm(0), at, 100.0, &config);
        let answers = fly(&mut c, &config, 100.0, at);
        let rejected = answers
            .iter()
            .find(|(_, a)| matches!(a, Answer::Rejected { .. }))
            .map(|(t, _)| *t)
            .unwrap();
        assert!((rejected - 120.0).abs() < 0.11, "{rejected}");
        let Some((_, Answer::Over { lost_s, .. })) = answers.last() else {
            panic!("{answers:?}");
        };
        assert!((lost_s - 20.0).abs() < 0.11, "{lost_s}");
        assert!(!c.busy());
        // Within the ttl (300 s) and within the zone: ignored. Outside either: not.
        assert!(c.ignores(at + Vec2::new(5.0, 0.0), 400.0));
        assert!(!c.ignores(at + Vec2::new(10.0, 0.0), 400.0));
        assert!(!c.ignores(at, 120.0 + 300.1));
    }

    #[test]
    fn nobody_answering_times_out_and_the_late_answer_still_records_the_survivor() {
        let mut config = config(200.0);
        config.confirm_timeout_s = 30.0;
        let at = Vec2::new(50.0, 50.0);
        let mut c = Confirmer::default();
        c.start(Seen::Survivor(0), at, 0.0, &config);
        let answers = fly(&mut c, &config, 0.0, at);
        assert!(
            matches!(answers[0], (_, Answer::Unconfirmed { .. })),
            "{answers:?}"
        );
        assert!((answers[0].0 - 30.0).abs() < 0.11);
        // The operator's confirm at 200 s reaches the record though the drone went on.
        let mut out = Vec::new();
        c.step(199.0, Vec2::ZERO, 9.0, &config, 9.0, 3.0, 9.0, &mut out);
        assert!(out.is_empty());
        c.step(200.0, Vec2::ZERO, 9.0, &config, 9.0, 3.0, 9.0, &mut out);
        assert!(
            matches!(
                out[..],
                [Answer::Confirmed {
                    by_operator: true,
                    ..
                }]
            ),
            "{out:?}"
        );
        // With no operator at all, "found" takes it at the timeout and hovers over it.
        config.operator_answers = false;
        config.on_unconfirmed = Unconfirmed::Found;
        c.start(Seen::Survivor(0), at, 0.0, &config);
        let answers = fly(&mut c, &config, 0.0, at);
        assert!(matches!(
            answers[0].1,
            Answer::Confirmed {
                by_operator: false,
                ..
            }
        ));
        let (over_at, _) = answers.last().unwrap();
        assert!(
            (over_at - 30.0 - config.found_hover_s).abs() < 0.11,
            "{answers:?}"
        );
        // And "hold" holds for as long as nobody answers.
        config.on_unconfirmed = Unconfirmed::Hold;
        c.start(Seen::FalseAlarm(0), at, 0.0, &config);
        assert!(fly(&mut c, &config, 0.0, at).is_empty());
        assert!(c.busy());
    }

    #[test]
    fn the_hold_counts_from_arrival_over_the_point() {
        let mut config = config(0.0);
        config.operator_answers = false;
        config.confirm_timeout_s = 10.0;
        let at = Vec2::new(50.0, 50.0);
        let mut c = Confirmer::default();
        c.start(Seen::FalseAlarm(0), at, 0.0, &config);
        let mut out = Vec::new();
        // 20 s away from the point (or at the wrong height): no timeout yet.
        for step in 0..200 {
            let now = f64::from(step) * 0.1;
            c.step(now, Vec2::ZERO, 9.0, &config, 9.0, 3.0, 9.0, &mut out);
            c.step(now, at, 20.0, &config, 9.0, 3.0, 9.0, &mut out);
        }
        assert!(out.is_empty() && c.busy());
        let answers = fly(&mut c, &config, 20.0, at);
        assert!((answers[0].0 - 30.0).abs() < 0.11, "{answers:?}");
    }
}
