//! Whole missions in memory: the `Mission` that flies, over the simulated autopilot's vehicle
//! (`sim::Pair`), in virtual time. Each flight takes milliseconds; what only processes can
//! show (signals, kill -9, sockets) stays in `daemon_e2e.rs`.

use sarpilot_core::geo::Vec2;
use sarpilot_core::mission::ReturnProfile;
use sarpilot_core::mission::{OperatorCommand, Phase, ResumePolicy};
use sarpilot_core::planner::{Sighting, StrategyKind};
use sarpilot_sim::Scenario;
use sarpilot_sim::pair::Pair;
use sarpilot_sim::sitl::VehicleParams;

/// A 180 m square, 18 m cells, 10 m altitude, home at its south-west corner.
const AREA: &str = r#"
name = "pair-test"
[area]
width_m = 180
height_m = 180
[uav]
start_m = [0.0, 0.0]
max_speed_mps = 10
max_accel_mps2 = 3
altitude_m = 10
fov_deg = 90
footprint_m = 18
flight_time_s = 600
[survivor]
speed_mps = 0.0
[observers]
count = 0
radius_m = 30
[sim]
dt_s = 0.1
"#;

struct Flight {
    pair: Pair,
    now: f64,
    /// Where a survivor stands, for the camera (scenario frame).
    survivor: Option<Vec2>,
    /// Mission phases in the order they came.
    phases: Vec<Phase>,
}

impl Flight {
    fn new(edit: impl FnOnce(&mut Scenario)) -> Self {
        Self::with_vehicle(edit, |_| {})
    }

    /// As `new`, with the simulated autopilot's airframe and parameters edited before the
    /// link comes up (the mission reads them then).
    fn with_vehicle(
        edit: impl FnOnce(&mut Scenario),
        edit_vehicle: impl FnOnce(&mut VehicleParams),
    ) -> Self {
        let mut scenario = Scenario::parse(AREA).expect("scenario");
        edit(&mut scenario);
        let grid = scenario.grid().expect("grid");
        let mut pair = Pair::new(&scenario, &grid, StrategyKind::WeightBased);
        edit_vehicle(&mut pair.vehicle.params);
        pair.keep_notes = true;
        pair.start(0.0);
        Self {
            phases: vec![pair.mission.phase()],
            pair,
            now: 0.0,
            survivor: None,
        }
    }

    /// Flies until `done` holds or `limit_s` of virtual time pass; whether it held.
    fn until(&mut self, limit_s: f64, mut done: impl FnMut(&Pair) -> bool) -> bool {
        let end = self.now + limit_s;
        while self.now < end {
            if done(&self.pair) {
                return true;
            }
            self.now += 0.1;
            self.pair.step(0.1, self.now, true);
            if let Some(at) = self.survivor {
                let d = at - self.pair.position();
                if self.pair.in_air() && d.x.abs() <= 9.0 && d.y.abs() <= 9.0 {
                    self.pair.detection(at, self.now);
                }
            }
            let phase = self.pair.mission.phase();
            if self.phases.last() != Some(&phase) {
                self.phases.push(phase);
            }
        }
        done(&self.pair)
    }

    fn fly_for(&mut self, seconds: f64) {
        self.until(seconds, |_| false);
    }

    fn phase_is(&mut self, phase: Phase, limit_s: f64) {
        let reached = self.until(limit_s, |p| p.mission.phase() == phase);
        assert!(
            reached,
            "no {phase} within {limit_s} s, at {:.1} s in {}; phases {:?}\n{}",
            self.now,
            self.pair.mission.phase(),
            self.phases,
            self.log()
        );
    }

    /// Waits for the return and checks its reason names `why`.
    fn returns_because(&mut self, why: &str, limit_s: f64) {
        self.phase_is(Phase::Returning, limit_s);
        let reason = self.pair.mission.return_reason().unwrap_or_default();
        assert!(reason.contains(why), "returned because {reason}, not {why}");
    }

    fn report(&mut self, x: f64, y: f64, heading_deg: f64) {
        let sighting = Sighting {
            position: Vec2::new(x, y),
            heading_deg,
            time_s: self.now,
            speed_mps: None,
            position_sigma_m: None,
            heading_sigma_deg: None,
        };
        self.pair.sighting(sighting, self.now);
    }

    fn log(&self) -> String {
        self.pair
            .notes
            .iter()
            .map(|(t, line)| format!("{t:8.1} {line}\n"))
            .collect()
    }

    fn landed_at_home(&mut self) {
        self.phase_is(Phase::Landed, 300.0);
        let v = &self.pair.vehicle;
        assert!(v.on_ground() && !v.armed, "{}", self.log());
        let home = self.pair.position();
        assert!(home.length() < 1.0, "landed at {home:?}, not home");
    }
}

#[test]
fn a_report_leads_to_a_find_a_hover_a_return_and_a_landing() {
    let mut f = Flight::new(|_| {});
    f.phase_is(Phase::Patrol, 30.0);
    f.survivor = Some(Vec2::new(120.0, 100.0));
    f.report(120.0, 100.0, 90.0);
    f.phase_is(Phase::Found, 120.0);
    f.landed_at_home();
    for phase in [
        Phase::TakingOff,
        Phase::Patrol,
        Phase::Dash,
        Phase::Found,
        Phase::Returning,
        Phase::Landed,
    ] {
        assert!(f.phases.contains(&phase), "{phase}: {:?}", f.phases);
    }
}

#[test]
fn the_flight_time_limit_brings_it_home() {
    let mut f = Flight::new(|s| s.uav.flight_time_s = 60.0);
    f.returns_because("flight-time", 80.0);
    assert!(f.now >= 60.0, "returned at {:.1} s", f.now);
    f.landed_at_home();
}

#[test]
fn a_battery_that_will_not_last_brings_it_home_with_the_reserve() {
    let mut f = Flight::new(|_| {});
    // 3 minutes of battery in all.
    f.pair.vehicle.params.endurance_s = 180.0;
    f.returns_because("battery", 200.0);
    f.landed_at_home();
    assert!(
        f.pair.vehicle.battery_fraction() > 0.0,
        "landed with an empty battery"
    );
}

/// A long, slow return: a 600 m area, and a PX4 set to return at 3 m/s from 40 m, wait 10 s
/// over home and land at 0.3 m/s. The battery failsafe, timed from those parameters, brings
/// it home with the reserve (15%); timed as if it flew home at cruise and came down at 1 m/s,
/// it would not.
fn slow_return_landing_battery(believe_cruise_home: bool) -> (f64, String) {
    let mut f = Flight::with_vehicle(
        |s| {
            s.area.width_m = 600.0;
            s.area.height_m = 600.0;
            s.uav.flight_time_s = 3600.0;
        },
        |v| {
            v.endurance_s = 900.0;
            for (name, value) in [
                ("MPC_XY_CRUISE", 3.0),
                ("MPC_Z_V_AUTO_UP", 1.5),
                ("MPC_Z_V_AUTO_DN", 1.0),
                ("MPC_LAND_SPEED", 0.3),
                ("RTL_RETURN_ALT", 40.0),
                ("RTL_LAND_DELAY", 10.0),
            ] {
                v.parameters.set(name, value).expect("a PX4 parameter");
            }
        },
    );
    if believe_cruise_home {
        let cruise_home = ReturnProfile {
            speed_mps: 10.0,
            accel_mps2: 3.0,
            climb_mps: 3.0,
            descent_mps: 1.0,
            land_mps: 1.0,
            slow_below_m: 0.0,
            return_altitude_m: 0.0,
            loiter_s: 0.0,
        };
        f.pair.mission.handle(
            sarpilot_core::mission::Event::ReturnProfile(cruise_home),
            f.now,
        );
    }
    f.returns_because("battery", 900.0);
    let returned_at = f.now;
    let from = f.pair.position().length();
    f.until(900.0, |p| !p.in_air());
    let left = 100.0 * f.pair.vehicle.battery_fraction();
    let story = format!(
        "returned at {returned_at:.0} s from {from:.0} m, down at {:.0} s with {left:.1}%\n{}",
        f.now,
        f.log()
    );
    (left, story)
}

#[test]
fn a_long_slow_return_timed_from_the_autopilots_parameters_lands_with_the_reserve() {
    let (left, story) = slow_return_landing_battery(false);
    println!(
        "from the parameters: {}",
        story.lines().next().unwrap_or_default()
    );
    assert!(left >= 15.0, "{story}");
    // The same return timed from cruise speed would start too late.
    let (left, story) = slow_return_landing_battery(true);
    println!(
        "from cruise speed: {}",
        story.lines().next().unwrap_or_default()
    );
    assert!(left < 15.0, "{story}");
}

/// The link to the autopilot dies: the mission stops the setpoints, PX4's own offboard-loss
/// failsafe holds and returns; the vehicle lands at home with nothing from the mission.
#[test]
fn a_lost_link_leaves_the_vehicle_to_its_own_failsafe() {
    let mut f = Flight::new(|_| {});
    f.phase_is(Phase::Patrol, 30.0);
    f.pair.set_link(false, f.now);
    f.phase_is(Phase::LinkLost, 5.0);
    assert!(f.until(120.0, |p| p.vehicle.on_ground() && !p.vehicle.armed));
    assert!(f.pair.position().length() < 1.0, "not home");
}

/// The pilot flips to a stick-flown mode: taken over within a heartbeat, nothing commanded;
/// given back, the search carries on from there.
#[test]
fn a_pilot_takeover_is_followed_and_given_back() {
    let mut f = Flight::new(|_| {});
    f.phase_is(Phase::Patrol, 30.0);
    f.pair.vehicle.pilot_takes_over();
    f.phase_is(Phase::TakenOver, 2.0);
    let mode_before = f.pair.vehicle.custom_mode;
    f.fly_for(10.0);
    assert_eq!(
        f.pair.vehicle.custom_mode, mode_before,
        "the mission commanded a taken-over vehicle"
    );
    assert_eq!(
        f.pair.vehicle.pilot_gives_back(f.now),
        sarpilot_mavlink::dialect::MavResult::MAV_RESULT_ACCEPTED
    );
    f.phase_is(Phase::Patrol, 5.0);
}

/// The daemon dies mid-search and starts again from its record: no second take-off, the
/// cells searched before are not flown again, and the operator's abort still brings it home.
#[test]
fn a_restart_from_the_record_resumes_the_search_in_the_air() {
    let mut f = Flight::new(|_| {});
    f.phase_is(Phase::Patrol, 30.0);
    f.report(100.0, 100.0, 0.0);
    f.phase_is(Phase::Search, 60.0);
    let before = f.pair.mission.searched_cells().len();
    assert!(f.until(60.0, |p| p.mission.searched_cells().len() >= before + 4));
    let record = f.pair.mission.record(f.now);
    let searched = f.pair.mission.searched_cells().clone();
    f.pair
        .restart(Some(record), ResumePolicy::Search, f.now)
        .expect("restored");
    f.phase_is(Phase::Search, 10.0);
    assert!(!f.phases[f.phases.len() - 3..].contains(&Phase::TakingOff));
    // The next targets are not cells of the first life.
    for _ in 0..5 {
        let target = f.pair.mission.target().expect("a target");
        let cell = f.pair.mission.grid().nearest_cell(target);
        assert!(!searched.contains(&cell), "re-flew {cell:?}");
        assert!(f.until(30.0, |p| p.mission.target() != Some(target)));
    }
    f.pair.operator(OperatorCommand::Abort, f.now);
    f.landed_at_home();
}

/// A restart after 39 s down (the issue's): the vehicle flew on alone, holding (PX4's
/// offboard-loss hold, COM_OBL_RC_ACT 5), and the flight-time limit counts those 39 s: it is
/// home-bound when the limit is reached from arming, not 39 s later.
#[test]
fn a_restart_counts_the_time_the_daemon_was_down_in_the_flight_time() {
    let mut f = Flight::with_vehicle(
        |s| s.uav.flight_time_s = 120.0,
        |v| {
            let held = v.parameters.set("COM_OBL_RC_ACT", 5.0);
            assert!(held.is_ok());
        },
    );
    f.phase_is(Phase::TakingOff, 30.0);
    let armed_at = f.now;
    f.phase_is(Phase::Patrol, 30.0);
    f.fly_for(20.0);
    let record = f.pair.mission.record(f.now);
    assert!(record.written_at_s.is_some(), "stamped");
    let down_from = f.now;
    while f.now < down_from + 39.0 {
        f.now += 0.1;
        f.pair.daemon_down(0.1, f.now);
    }
    assert!(
        f.pair.in_air() && f.pair.vehicle.armed,
        "it held in the air"
    );
    f.pair
        .restart(Some(record), ResumePolicy::Search, f.now)
        .expect("restored");
    f.phase_is(Phase::Patrol, 10.0);
    assert!(f.log().contains("the daemon was down 39 s"), "{}", f.log());
    f.returns_because("flight-time", 120.0);
    // The limit from arming (a view or two late at most), not 39 s past it.
    let flown = f.now - armed_at;
    assert!(
        (120.0..123.0).contains(&flown),
        "home-bound {flown:.1} s after arming\n{}",
        f.log()
    );
    f.landed_at_home();
}

/// Restarted over a flying vehicle with the record gone: it takes control where the vehicle
/// is and never takes off again.
#[test]
fn a_restart_without_a_record_over_a_flying_vehicle_never_takes_off_again() {
    let mut f = Flight::new(|_| {});
    f.phase_is(Phase::Patrol, 30.0);
    f.fly_for(10.0);
    f.pair
        .restart(None, ResumePolicy::Return, f.now)
        .expect("fresh");
    let from = f.phases.len();
    f.landed_at_home();
    assert!(
        !f.phases[from..].contains(&Phase::TakingOff),
        "{:?}",
        f.phases
    );
}

/// Home 50 m outside the area, beyond the 20 m geofence margin: it does not take off (the
/// failsafe would turn it round at once), and says why.
#[test]
fn outside_the_geofence_it_does_not_take_off() {
    let mut f = Flight::new(|s| s.uav.start_m = [-50.0, -50.0]);
    f.fly_for(30.0);
    assert_eq!(f.pair.mission.phase(), Phase::Preflight);
    assert!(!f.pair.vehicle.armed);
    assert!(
        f.log()
            .contains("not taking off: the vehicle at (0, 0) is outside"),
        "{}",
        f.log()
    );
}

/// The mean ground speed on the patrol's straight legs (away from the area's edges, where
/// the lanes turn), with the velocity feed-forward on or off.
fn patrol_speed_on_straight_legs(feed_forward: bool) -> f64 {
    let scenario = Scenario::parse(AREA).expect("scenario");
    let grid = scenario.grid().expect("grid");
    let mut config = sarpilot_sim::pair::mission_config(&scenario, &grid, StrategyKind::LawnMower);
    config.search.feed_forward = feed_forward;
    let mut pair = Pair::with_config(&scenario, config).expect("valid mission");
    pair.start(0.0);
    let (mut now, mut speeds) = (0.0, Vec::new());
    while now < 300.0 {
        now += 0.1;
        pair.step(0.1, now, true);
        let p = pair.position();
        let inside = |v: f64| (27.0..=153.0).contains(&v);
        if pair.mission.phase() == Phase::Patrol && inside(p.x) && inside(p.y) {
            let [vn, ve, _] = pair.vehicle.velocity_ned();
            speeds.push(vn.hypot(ve));
        }
    }
    assert!(speeds.len() > 500, "{} samples", speeds.len());
    speeds.iter().sum::<f64>() / speeds.len() as f64
}

#[test]
fn the_patrol_passes_its_waypoints_at_cruise_speed_where_the_lane_goes_straight_on() {
    // The scenario's cruise is 10 m/s; the simulated autopilot brakes on a position-only
    // target (3 m/s^2) and adds a target's velocity to its position loop.
    let smooth = patrol_speed_on_straight_legs(true);
    let stopping = patrol_speed_on_straight_legs(false);
    eprintln!("patrol on straight legs: {smooth:.2} m/s smooth, {stopping:.2} m/s stopping");
    assert!(smooth >= 8.0, "{smooth:.1} m/s with the feed-forward");
    // Position targets only: it brakes toward every cell until the mission moves it on at
    // the acceptance radius.
    assert!(stopping < 7.5, "{stopping:.1} m/s stopping on every cell");
}

/// Mean ground speed over two minutes of a weight-based search around a report in the middle
/// of the area (nobody there: the search goes on).
fn search_speed(feed_forward: bool) -> f64 {
    let scenario = Scenario::parse(AREA).expect("scenario");
    let grid = scenario.grid().expect("grid");
    let mut config =
        sarpilot_sim::pair::mission_config(&scenario, &grid, StrategyKind::WeightBased);
    config.search.feed_forward = feed_forward;
    let mut pair = Pair::with_config(&scenario, config).expect("valid mission");
    pair.start(0.0);
    let (mut now, mut speeds, mut reported) = (0.0, Vec::new(), false);
    while now < 400.0 && speeds.len() < 1200 {
        now += 0.1;
        pair.step(0.1, now, true);
        if !reported && pair.mission.phase() == Phase::Patrol {
            let sighting = Sighting {
                position: Vec2::new(90.0, 90.0),
                heading_deg: 45.0,
                time_s: now,
                speed_mps: None,
                position_sigma_m: None,
                heading_sigma_deg: None,
            };
            pair.sighting(sighting, now);
            reported = true;
        }
        if pair.mission.phase() == Phase::Search {
            let [vn, ve, _] = pair.vehicle.velocity_ned();
            speeds.push(vn.hypot(ve));
        }
    }
    assert!(speeds.len() == 1200, "{} samples in search", speeds.len());
    speeds.iter().sum::<f64>() / speeds.len() as f64
}

#[test]
fn the_search_flies_faster_with_the_feed_forward_where_its_rings_go_straight_on() {
    let smooth = search_speed(true);
    let stopping = search_speed(false);
    println!("weight-based search: {smooth:.2} m/s smooth, {stopping:.2} m/s stopping");
    assert!(
        smooth > stopping,
        "{smooth:.2} m/s smooth, {stopping:.2} m/s stopping"
    );
}

/// The first lawn-mower pass over the paper's ROS area (18 m x 18 m, 1 m cells, a 1 m
/// footprint, 0.2 m acceptance): which of `survivors`, standing still, it sees.
fn first_lawn_mower_pass_sees(survivors: &[Vec2]) -> Vec<bool> {
    let scenario = Scenario::load("paper-ros-18x18-v0.6").expect("shipped scenario");
    let grid = scenario.grid().expect("grid");
    let camera = sarpilot_sim::models::Camera::new(&scenario);
    let mut pair = Pair::new(&scenario, &grid, StrategyKind::LawnMower);
    pair.start(0.0);
    let mut seen = vec![false; survivors.len()];
    let (mut now, mut cells) = (0.0, 0);
    // One pass: until every one of the 324 cells has been a target once.
    while cells < grid.cell_count() as u64 + 1 && now < 3600.0 {
        now += 0.05;
        pair.step(0.05, now, true);
        cells = pair.gotos;
        if !(pair.in_air() && pair.mission.phase() == Phase::Patrol) {
            continue;
        }
        let here = pair.position();
        for (s, seen) in survivors.iter().zip(seen.iter_mut()) {
            *seen |= camera.sees(here, *s);
        }
    }
    seen
}

#[test]
fn survivors_stopped_on_the_areas_boundary_are_seen_on_the_first_pass() {
    // Every 0.5 m of the boundary, corners included: where survivors who walk on stop.
    let mut boundary = Vec::new();
    for i in 0..=36 {
        let t = f64::from(i) * 0.5;
        boundary.extend([
            Vec2::new(t, 0.0),
            Vec2::new(t, 18.0),
            Vec2::new(0.0, t),
            Vec2::new(18.0, t),
        ]);
    }
    let seen = first_lawn_mower_pass_sees(&boundary);
    let missed: Vec<_> = boundary
        .iter()
        .zip(&seen)
        .filter(|(_, seen)| !**seen)
        .map(|(p, _)| (p.x, p.y))
        .collect();
    assert!(
        missed.is_empty(),
        "{} of {} missed: {missed:?}",
        missed.len(),
        boundary.len()
    );
}
