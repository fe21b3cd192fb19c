//! Pure-logic tests of the phases and failsafes: events in, actions out.

use super::*;

/// Time passes to `now` with no event, as a host drives it: the mission is woken at each
/// deadline it announces up to `now`, and at no other time.
fn run_until(m: &mut Mission, now: f64) -> Vec<Action> {
    let mut actions = Vec::new();
    while let Some(due) = m.poll_timeout().filter(|&t| t <= now) {
        actions.extend(m.handle_timeout(due));
    }
    actions
}

fn config() -> MissionConfig {
    MissionConfig {
        search: SearchConfig {
            origin_m: [-100.0, -100.0],
            width_m: 200.0,
            height_m: 200.0,
            cell_m: 20.0,
            altitude_m: 15.0,
            acceptance_radius_m: 2.0,
            found_hover_s: 5.0,
            ..SearchConfig::default()
        },
        failsafe: FailsafeConfig::default(),
        reports: crate::report::ValidationConfig::default(),
    }
}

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
        mode: Some(FlightMode::External),
        reboots: 0,
        prearm_ok: Some(true),
        failsafe_notice_age_s: None,
        ground_mode_command: None,
    }
}

fn on_ground() -> VehicleView {
    VehicleView {
        altitude_m: 0.0,
        armed: false,
        in_air: false,
        on_ground: true,
        mode: Some(FlightMode::Hold),
        ..view(0.0, 0.0)
    }
}

fn goto(actions: &[Action]) -> Option<Vec2> {
    actions.iter().rev().find_map(|a| match a {
        Action::Goto { position, .. } => Some(*position),
        _ => None,
    })
}

fn has(actions: &[Action], wanted: &Action) -> bool {
    actions.contains(wanted)
}

/// A mission patrolling at t = 10 s.
fn patrolling() -> (Mission, f64) {
    let mut m = Mission::new(config(), true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    let a = m.handle(Event::Vehicle(on_ground()), 0.1);
    assert_eq!(m.phase(), Phase::TakingOff);
    assert!(has(&a, &Action::TakeOff { altitude_m: 15.0 }));
    let a = m.handle(Event::TookOff { altitude_m: 15.0 }, 10.0);
    assert_eq!(m.phase(), Phase::Patrol);
    assert!(goto(&a).is_some(), "patrol starts at once: {a:?}");
    (m, 10.0)
}

/// Flies to each target the mission asks for, `steps` times.
fn fly(m: &mut Mission, mut now: f64, steps: usize) -> f64 {
    for _ in 0..steps {
        let Some(t) = m.target() else { break };
        now += 1.0;
        m.handle(Event::Vehicle(view(t.x, t.y)), now);
    }
    now
}

fn sighting(x: f64, y: f64, heading: f64, time_s: f64) -> Sighting {
    Sighting {
        position: Vec2::new(x, y),
        heading_deg: heading,
        time_s,
        speed_mps: None,
        position_sigma_m: None,
        heading_sigma_deg: None,
    }
}

#[test]
fn waits_for_the_vehicle_then_checks_before_take_off() {
    let mut m = Mission::new(config(), true).unwrap();
    assert_eq!(m.phase(), Phase::WaitingForVehicle);
    m.handle(Event::LinkUp, 0.0);
    let no_gps = VehicleView {
        gps_ok: false,
        ..on_ground()
    };
    m.handle(Event::Vehicle(no_gps), 0.1);
    assert_eq!(m.phase(), Phase::Preflight);
    let low = VehicleView {
        battery_percent: Some(20.0),
        ..on_ground()
    };
    m.handle(Event::Vehicle(low), 0.2);
    assert_eq!(m.phase(), Phase::Preflight, "battery too low to start");
    m.handle(Event::Vehicle(on_ground()), 0.3);
    assert_eq!(m.phase(), Phase::TakingOff);
}

#[test]
fn without_auto_start_the_operator_starts_it() {
    let mut m = Mission::new(config(), false).unwrap();
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    assert_eq!(m.phase(), Phase::Preflight);
    run_until(&mut m, 5.0);
    assert_eq!(m.phase(), Phase::Preflight);
    m.handle(Event::Operator(OperatorCommand::Start), 6.0);
    assert_eq!(m.phase(), Phase::TakingOff);
}

#[test]
fn a_failed_take_off_is_retried_from_preflight() {
    let mut m = Mission::new(config(), true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    m.handle(
        Event::CommandFailed(Operation::TakeOff, "denied".into()),
        1.0,
    );
    assert_eq!(m.phase(), Phase::Preflight);
    run_until(&mut m, 2.0);
    assert_eq!(m.phase(), Phase::Preflight, "waits before retrying");
    run_until(&mut m, 6.5);
    assert_eq!(m.phase(), Phase::TakingOff);
}

#[test]
fn report_dash_search_found_return_landed() {
    let (mut m, now) = patrolling();
    let now = fly(&mut m, now, 3);
    let a = m.handle(Event::Sighting(sighting(30.0, 30.0, 45.0, now)), now);
    assert_eq!(m.phase(), Phase::Dash);
    // The dash goes to the reported cell's centre.
    assert_eq!(goto(&a), Some(Vec2::new(30.0, 30.0)));
    let now = fly(&mut m, now, 1);
    assert_eq!(m.phase(), Phase::Search);
    let now = fly(&mut m, now, 5);
    assert!(m.searched_cells().len() >= 5);
    let a = m.handle(Event::Detection(Vec2::new(41.0, 39.0)), now);
    assert_eq!(m.phase(), Phase::Found);
    assert_eq!(goto(&a), Some(Vec2::new(41.0, 39.0)));
    m.handle(Event::Vehicle(view(41.0, 39.0)), now + 2.0);
    run_until(&mut m, now + 2.0);
    assert_eq!(m.phase(), Phase::Found, "hovers over the survivor first");
    m.handle(Event::Vehicle(view(41.0, 39.0)), now + 5.5);
    let a = run_until(&mut m, now + 5.5);
    assert_eq!(m.phase(), Phase::Returning);
    assert!(has(&a, &Action::ReturnToLaunch));
    assert_eq!(m.return_reason(), Some("survivor found"));
    let a = m.handle(Event::Vehicle(on_ground()), now + 60.0);
    assert_eq!(m.phase(), Phase::Landed);
    assert!(has(&a, &Action::StopSetpoints));
}

#[test]
fn every_phase_change_is_logged_with_its_reason_and_persisted() {
    let (mut m, now) = patrolling();
    let a = m.handle(Event::Sighting(sighting(30.0, 30.0, 45.0, now)), now);
    let log = a.iter().find_map(|a| match a {
        Action::Log(r) if r.message.starts_with("phase patrol -> dash") => Some(r),
        _ => None,
    });
    let log = log.expect("phase change logged");
    assert!(
        log.fields
            .contains(&("REASON", "observer report".to_string()))
    );
    assert!(
        a.iter()
            .any(|a| matches!(a, Action::Persist(r) if r.phase == Phase::Dash))
    );
    assert!(
        a.iter()
            .any(|a| matches!(a, Action::Status(s) if s.contains("dash")))
    );
}

#[test]
fn a_second_report_replans_from_the_current_position() {
    let (mut m, now) = patrolling();
    m.handle(Event::Sighting(sighting(30.0, 30.0, 45.0, now)), now);
    let now = fly(&mut m, now, 6);
    let a = m.handle(Event::Sighting(sighting(-50.0, -50.0, 200.0, now)), now);
    assert_eq!(m.phase(), Phase::Dash);
    assert_eq!(goto(&a), Some(Vec2::new(-50.0, -50.0)));
    assert!(
        m.searched_cells().is_empty(),
        "a new plan, nothing of it searched yet"
    );
}

#[test]
fn a_report_outside_the_area_is_rejected_and_the_search_goes_on() {
    let (mut m, now) = patrolling();
    let before = m.target();
    let a = m.handle(Event::Sighting(sighting(500.0, 0.0, 45.0, now)), now);
    assert_eq!(m.phase(), Phase::Patrol);
    assert_eq!(m.target(), before);
    assert!(
        a.iter().any(
            |a| matches!(a, Action::Log(r) if r.fields.iter().any(|f| f.0 == "REJECT_REASON"))
        )
    );
}

fn logged(actions: &[Action], start: &str) -> bool {
    actions
        .iter()
        .any(|a| matches!(a, Action::Log(r) if r.message.starts_with(start)))
}

fn returned_for(m: &Mission, actions: &[Action], failsafe: &str) {
    assert_eq!(m.phase(), Phase::Returning, "{actions:?}");
    assert!(has(actions, &Action::ReturnToLaunch));
    assert!(
        actions.iter().any(|a| matches!(a, Action::Log(r) if r.fields.contains(&("FAILSAFE", failsafe.to_string())))),
        "{actions:?}"
    );
}

#[test]
fn failsafe_flight_time() {
    let (mut m, now) = patrolling();
    let t = m.target().unwrap();
    let a = m.handle(Event::Vehicle(view(t.x + 10.0, t.y)), now + 1800.0);
    returned_for(&m, &a, "flight-time");
}

#[test]
fn failsafe_geofence() {
    let (mut m, now) = patrolling();
    m.handle(Event::Vehicle(view(-115.0, 0.0)), now + 1.0);
    assert_eq!(m.phase(), Phase::Patrol, "inside the 20 m margin");
    let a = m.handle(Event::Vehicle(view(-125.0, 0.0)), now + 2.0);
    returned_for(&m, &a, "geofence");
}

use crate::return_profile::ARDUCOPTER_DEFAULTS as ARDUCOPTER_RETURN;

#[test]
fn failsafe_battery_uses_the_distance_home() {
    let (mut m, now) = patrolling();
    m.handle(Event::ReturnProfile(ARDUCOPTER_RETURN), now);
    // 20% left, near home: enough.
    let near = VehicleView {
        battery_percent: Some(20.0),
        ..view(5.0, 5.0)
    };
    m.handle(Event::Vehicle(near), now + 1.0);
    assert_eq!(m.phase(), Phase::Patrol);
    // The same 20% at the far corner is not (reserve 15% + the flight home).
    let far = VehicleView {
        battery_percent: Some(16.0),
        ..view(95.0, 95.0)
    };
    let a = m.handle(Event::Vehicle(far), now + 2.0);
    returned_for(&m, &a, "battery");
}

#[test]
fn before_the_autopilot_tells_its_return_the_slowest_default_is_assumed() {
    // 20% near home is enough for ArduCopter's 15 m return, not for a climb to 60 m and a
    // slow descent from there (the unknown autopilot).
    let near = VehicleView {
        battery_percent: Some(20.0),
        ..view(5.0, 5.0)
    };
    let (mut m, now) = patrolling();
    let a = m.handle(Event::Vehicle(near), now + 1.0);
    returned_for(&m, &a, "battery");

    let (mut m, now) = patrolling();
    let a = m.handle(Event::ReturnProfile(ARDUCOPTER_RETURN), now);
    assert!(
        logged(&a, "return from the autopilot's parameters: 10.0 m/s home"),
        "{a:?}"
    );
    m.handle(Event::Vehicle(near), now + 1.0);
    assert_eq!(m.phase(), Phase::Patrol);
}

#[test]
fn a_broken_return_profile_is_ignored() {
    let (mut m, now) = patrolling();
    let broken = ReturnProfile {
        land_mps: 0.0,
        ..ARDUCOPTER_RETURN
    };
    let a = m.handle(Event::ReturnProfile(broken), now);
    assert!(
        logged(&a, "ignoring the autopilot's return parameters"),
        "{a:?}"
    );
    let near = VehicleView {
        battery_percent: Some(20.0),
        ..view(5.0, 5.0)
    };
    // Still the unknown autopilot's slow return: a zero landing speed would have made the
    // estimate infinite (or, by a division, NaN and never a return).
    let a = m.handle(Event::Vehicle(near), now + 1.0);
    returned_for(&m, &a, "battery");
}

#[test]
fn failsafe_stale_and_invalid_position() {
    let (mut m, now) = patrolling();
    m.handle(Event::Vehicle(view(0.0, 0.0)), now);
    run_until(&mut m, now + 0.5);
    assert_eq!(m.phase(), Phase::Patrol);
    // A silent vehicle is not a stale estimate (that is the link-loss failsafe's case)...
    run_until(&mut m, now + 1.5);
    assert_eq!(m.phase(), Phase::Patrol);
    // ...a vehicle that talks but whose position is old is.
    let old = VehicleView {
        position_age_s: 1.2,
        velocity: Vec2::ZERO,
        ..view(0.0, 0.0)
    };
    let a = m.handle(Event::Vehicle(old), now + 1.6);
    returned_for(&m, &a, "stale-position");

    // ...nor is one that froze: its last message came a little after its last position
    // (CI caught the stale-position failsafe beating the link-loss one so).
    let (mut m, now) = patrolling();
    m.handle(Event::Vehicle(view(0.0, 0.0)), now);
    let last = VehicleView {
        position_age_s: 0.3,
        velocity: Vec2::ZERO,
        ..view(0.0, 0.0)
    };
    m.handle(Event::Vehicle(last), now + 0.3);
    run_until(&mut m, now + 1.1);
    // The host wakes the mission whenever it likes (its beat, another input).
    m.handle_timeout(now + 1.2);
    assert_eq!(m.phase(), Phase::Patrol);

    let (mut m, now) = patrolling();
    let a = m.handle(Event::Vehicle(view(f64::NAN, 0.0)), now + 0.1);
    returned_for(&m, &a, "invalid-position");
}

#[test]
fn failsafe_ground_link_silence() {
    let mut c = config();
    c.failsafe.ground_link_timeout_s = 30.0;
    let mut m = Mission::new(c, true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    m.handle(Event::TookOff { altitude_m: 15.0 }, 10.0);
    m.handle(Event::Vehicle(view(0.0, 0.0)), 30.0);
    m.handle(Event::GroundHeard, 30.0);
    m.handle(Event::Vehicle(view(0.0, 0.0)), 45.0);
    assert_eq!(m.phase(), Phase::Patrol);
    let a = m.handle(Event::Vehicle(view(0.0, 0.0)), 61.0);
    returned_for(&m, &a, "ground-link");
}

#[test]
fn link_loss_stops_setpoints_and_returns_unless_resumed() {
    let (mut m, now) = patrolling();
    let a = m.handle(Event::LinkLost, now + 1.0);
    assert_eq!(m.phase(), Phase::LinkLost);
    assert!(has(&a, &Action::StopSetpoints));
    m.handle(Event::LinkUp, now + 5.0);
    run_until(&mut m, now + 10.0);
    assert_eq!(m.phase(), Phase::LinkLost, "the operator has 10 s");
    let a = run_until(&mut m, now + 15.5);
    assert_eq!(m.phase(), Phase::Returning);
    assert!(has(&a, &Action::ReturnToLaunch));
}

#[test]
fn the_operator_can_resume_after_a_link_loss() {
    let (mut m, now) = patrolling();
    let target = m.target();
    m.handle(Event::LinkLost, now + 1.0);
    m.handle(Event::LinkUp, now + 3.0);
    let a = m.handle(Event::Operator(OperatorCommand::Resume), now + 4.0);
    assert_eq!(m.phase(), Phase::Patrol);
    assert!(a.iter().any(|a| matches!(a, Action::TakeControl { .. })));
    assert_eq!(goto(&a), target);
}

#[test]
fn operator_abort_and_internal_fault_return_home() {
    let (mut m, now) = patrolling();
    let a = m.handle(Event::Operator(OperatorCommand::Abort), now);
    assert_eq!(m.phase(), Phase::Returning);
    assert!(has(&a, &Action::ReturnToLaunch));
    assert_eq!(m.return_reason(), Some("operator abort"));
    // The daemon shutting down in the climb does not leave the return for later: nobody
    // would fly it.
    let mut m = in_fleet_of_two(2, 1);
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    let a = m.handle(Event::Shutdown { hold: false }, 2.0);
    assert!(has(&a, &Action::ReturnToLaunch), "{a:?}");
    assert_eq!(m.phase(), Phase::Returning);

    let (mut m, now) = patrolling();
    m.handle(Event::Fault("planner task died".into()), now);
    assert_eq!(m.phase(), Phase::Returning);
    assert!(m.return_reason().unwrap().contains("planner task died"));
}

#[test]
fn a_refused_return_flies_home_by_setpoints_and_lands() {
    let (mut m, now) = patrolling();
    m.handle(Event::Operator(OperatorCommand::Abort), now);
    let a = m.handle(
        Event::CommandFailed(Operation::ReturnToLaunch, "timeout".into()),
        now + 3.0,
    );
    assert_eq!(m.phase(), Phase::ReturningBySetpoints);
    assert_eq!(goto(&a), Some(Vec2::ZERO));
    let a = m.handle(Event::Vehicle(view(0.5, 0.5)), now + 20.0);
    assert!(has(&a, &Action::Land));
    assert_eq!(m.phase(), Phase::Landing);
    m.handle(Event::Vehicle(on_ground()), now + 40.0);
    assert_eq!(m.phase(), Phase::Landed);
}

#[test]
fn shutdown_returns_home_or_holds() {
    let (mut m, now) = patrolling();
    let a = m.handle(Event::Shutdown { hold: true }, now);
    assert!(has(&a, &Action::Hold));
    let (mut m, now) = patrolling();
    let a = m.handle(Event::Shutdown { hold: false }, now);
    assert!(has(&a, &Action::ReturnToLaunch));
    // On the ground nothing flies.
    let mut m = Mission::new(config(), true).unwrap();
    assert!(
        m.handle(Event::Shutdown { hold: false }, 0.0)
            .iter()
            .all(|a| !matches!(a, Action::ReturnToLaunch))
    );
}

#[test]
fn a_restart_mid_search_resumes_without_reflying_searched_cells() {
    // A route (weight-based) skips what the record says was searched; a greedy strategy must
    // hear of it as looked at, or it offers the cell again.
    for strategy in [
        crate::planner::StrategyKind::WeightBased,
        crate::planner::StrategyKind::MovingTarget,
        crate::planner::StrategyKind::MovingTargetCoverage,
    ] {
        restart_mid_search_resumes_without_reflying(strategy);
    }
}

fn restart_mid_search_resumes_without_reflying(strategy: crate::planner::StrategyKind) {
    let mut config = config();
    config.search.strategy = strategy;
    let mut m = Mission::new(config.clone(), true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    m.handle(Event::TookOff { altitude_m: 15.0 }, 10.0);
    assert_eq!(m.phase(), Phase::Patrol, "{strategy:?}");
    let now = 10.0;
    m.handle(Event::Sighting(sighting(30.0, 30.0, 45.0, now)), now);
    let now = fly(&mut m, now, 12);
    let record = m.record(now);
    let searched: BTreeSet<Cell> = m.searched_cells().clone();
    assert!(searched.len() >= 10, "{strategy:?}");
    let next_before = m.target();

    let mut resumed = Mission::restore(config, true, record, ResumePolicy::Search).unwrap();
    resumed.handle(Event::LinkUp, now + 5.0);
    // Until the autopilot says whether it is flying, the record waits.
    let unknown = VehicleView {
        in_air: false,
        on_ground: false,
        ..view(0.0, 0.0)
    };
    resumed.handle(Event::Vehicle(unknown), now + 4.0);
    assert_eq!(resumed.phase(), Phase::WaitingForVehicle);
    // In the air but no position estimate yet: still waiting, and no stale-position failsafe.
    let no_position = VehicleView {
        position: None,
        position_age_s: f64::INFINITY,
        velocity: Vec2::ZERO,
        ..view(0.0, 0.0)
    };
    let a = resumed.handle(Event::Vehicle(no_position), now + 4.5);
    assert_eq!(resumed.phase(), Phase::WaitingForVehicle);
    assert!(!has(&a, &Action::ReturnToLaunch));
    let here = next_before.unwrap();
    let a = resumed.handle(Event::Vehicle(view(here.x, here.y)), now + 5.0);
    assert_eq!(resumed.phase(), Phase::Search);
    assert!(a.iter().any(|a| matches!(a, Action::TakeControl { .. })));
    // Fly the rest of the plan: no cell of the first life is visited again.
    let mut t = now + 5.0;
    for _ in 0..60 {
        let Some(target) = resumed.target() else {
            break;
        };
        let cell = resumed.grid().nearest_cell(target);
        assert!(!searched.contains(&cell), "{strategy:?} re-flew {cell:?}");
        t += 1.0;
        resumed.handle(Event::Vehicle(view(target.x, target.y)), t);
        if resumed.phase() != Phase::Search {
            break;
        }
    }
    assert!(
        resumed.flight_time_s(t) >= m.flight_time_s(now),
        "flight time carries over"
    );
}

/// The daemon dies at `died_at` on its clock (its wall clock 1.8e9 + that) and a new one
/// starts with its wall clock at `restart_wall_s`; the vehicle is still in the air. Returns
/// the new mission once it has seen the vehicle (at 2 s on its clock) and what it did.
fn restarted_at_wall(
    limit_s: f64,
    died_at: f64,
    restart_wall_s: Option<f64>,
    stamped: bool,
) -> (Mission, MissionRecord, Vec<Action>) {
    let mut config = config();
    config.failsafe.flight_time_limit_s = limit_s;
    let mut m = Mission::new(config.clone(), true).unwrap();
    m.set_wall_clock(1.8e9);
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    m.handle(Event::TookOff { altitude_m: 15.0 }, 10.0);
    let mut record = m.record(died_at);
    assert_eq!(record.written_at_s, Some(1.8e9 + died_at));
    if !stamped {
        record.written_at_s = None;
    }
    let mut resumed = Mission::restore(config, true, record.clone(), ResumePolicy::Search).unwrap();
    if let Some(wall) = restart_wall_s {
        // The new daemon's mission clock starts at 0.
        resumed.set_wall_clock(wall);
    }
    resumed.handle(Event::LinkUp, 1.0);
    let a = resumed.handle(Event::Vehicle(view(10.0, 10.0)), 2.0);
    (resumed, record, a)
}

#[test]
fn a_restart_in_the_air_counts_the_time_the_daemon_was_down() {
    // Written 40 s into the flight (39.9 s flown, from arming), restarted 39 s later: 2 s
    // after its start the new mission has 39.9 + 39 + 2 s flown.
    let (mut m, record, a) = restarted_at_wall(300.0, 40.0, Some(1.8e9 + 40.0 + 39.0), true);
    assert!((record.flight_time_s - 39.9).abs() < 1e-9);
    assert_eq!(m.phase(), Phase::Patrol);
    assert!(logged(&a, "the daemon was down 41 s"), "{a:?}");
    assert!((m.flight_time_s(2.0) - 80.9).abs() < 1e-6);
    // The limit comes 300 s after arming: 221.1 s on this clock, not 39 s later.
    run_until(&mut m, 220.5);
    m.handle(Event::Vehicle(view(10.0, 10.0)), 220.5);
    assert_eq!(m.phase(), Phase::Patrol);
    run_until(&mut m, 221.5);
    m.handle(Event::Vehicle(view(10.0, 10.0)), 221.5);
    assert_eq!(m.phase(), Phase::Returning);
    assert!(
        m.return_reason()
            .unwrap_or_default()
            .contains("flight-time")
    );
    // The new record carries it on: stamped on the new clock, flight time with the time down.
    let again = m.record(222.0);
    assert_eq!(again.written_at_s, Some(1.8e9 + 40.0 + 39.0 + 222.0));
    assert!((again.flight_time_s - 300.9).abs() < 1e-6);
}

#[test]
fn a_clock_gone_back_or_no_stamp_counts_no_time_down_and_one_far_ahead_sends_it_home() {
    // A reboot set the clock back an hour: the time down cannot be told, nothing counted.
    let (m, _, a) = restarted_at_wall(300.0, 40.0, Some(1.8e9 - 3600.0), true);
    assert!(logged(&a, "the record was written"), "{a:?}");
    assert!((m.flight_time_s(2.0) - 39.9).abs() < 1e-6);
    assert_eq!(m.phase(), Phase::Patrol);
    // A record from before the stamp, or a host with no wall clock: as before.
    for (wall, stamped) in [(Some(1.8e9 + 79.0), false), (None, true)] {
        let (m, _, a) = restarted_at_wall(300.0, 40.0, wall, stamped);
        assert!(logged(&a, "the record has no time written"), "{a:?}");
        assert!((m.flight_time_s(2.0) - 39.9).abs() < 1e-6);
    }
    // A clock a moment behind (read a moment apart): taken as no time down.
    let (m, _, _) = restarted_at_wall(300.0, 40.0, Some(1.8e9 + 40.0 - 2.5), true);
    assert!((m.flight_time_s(2.0) - 39.9).abs() < 1e-6);
    // Jumped a day ahead: counted; past the limit, home at once.
    let (mut m, _, a) = restarted_at_wall(300.0, 40.0, Some(1.8e9 + 86_400.0), true);
    assert!(logged(&a, "the daemon was down"), "{a:?}");
    run_until(&mut m, 3.0);
    m.handle(Event::Vehicle(view(10.0, 10.0)), 3.0);
    assert_eq!(m.phase(), Phase::Returning);
}

#[test]
fn a_restart_with_the_return_policy_goes_home() {
    let (mut m, now) = patrolling();
    m.handle(Event::Sighting(sighting(30.0, 30.0, 45.0, now)), now);
    let record = m.record(now);
    let mut resumed = Mission::restore(config(), true, record, ResumePolicy::Return).unwrap();
    let a = resumed.handle(Event::Vehicle(view(30.0, 30.0)), now + 3.0);
    assert_eq!(resumed.phase(), Phase::Returning);
    assert!(has(&a, &Action::ReturnToLaunch));
}

#[test]
fn a_record_from_a_landed_vehicle_starts_afresh() {
    let (mut m, now) = patrolling();
    let record = m.record(now);
    let mut resumed = Mission::restore(config(), true, record, ResumePolicy::Search).unwrap();
    resumed.handle(Event::LinkUp, 0.0);
    resumed.handle(Event::Vehicle(on_ground()), 1.0);
    assert_eq!(resumed.phase(), Phase::TakingOff);
    let _ = run_until(&mut m, now);
}

#[test]
fn a_repeated_report_keeps_the_plan() {
    let (mut m, now) = patrolling();
    m.handle(Event::Sighting(sighting(30.0, 30.0, 45.0, now)), now);
    let now = fly(&mut m, now, 4);
    let searched = m.searched_cells().len();
    let target = m.target();
    let a = m.handle(
        Event::Sighting(sighting(30.2, 30.1, 45.3, now + 1.0)),
        now + 1.0,
    );
    assert_eq!(m.searched_cells().len(), searched);
    assert_eq!(m.target(), target);
    assert!(
        a.iter()
            .any(|a| matches!(a, Action::Log(r) if r.message.contains("repeats")))
    );
}

/// The log records among `actions`.
fn logs(actions: &[Action]) -> Vec<&LogRecord> {
    actions
        .iter()
        .filter_map(|a| match a {
            Action::Log(r) => Some(r),
            _ => None,
        })
        .collect()
}

fn commands_the_autopilot(actions: &[Action]) -> bool {
    actions.iter().any(|a| {
        matches!(
            a,
            Action::TakeOff { .. }
                | Action::TakeControl { .. }
                | Action::ReturnToLaunch
                | Action::Land
                | Action::Hold
        )
    })
}

fn in_mode(x: f64, y: f64, mode: FlightMode) -> VehicleView {
    VehicleView {
        mode: Some(mode),
        ..view(x, y)
    }
}

#[test]
fn a_pilot_takeover_is_noticed_commands_nothing_and_resumes_when_given_back() {
    let (mut m, now) = patrolling();
    let now = fly(&mut m, now, 3);
    let target = m.target().unwrap();
    let a = m.handle(
        Event::Vehicle(in_mode(5.0, 5.0, FlightMode::Manual)),
        now + 0.1,
    );
    assert_eq!(m.phase(), Phase::TakenOver);
    assert_eq!(m.takeover(), Some(TakeoverCause::Pilot));
    assert!(!commands_the_autopilot(&a), "{a:?}");
    let record = logs(&a)
        .into_iter()
        .find(|r| r.fields.contains(&("FAILSAFE", "takeover".to_string())))
        .expect("a FAILSAFE record");
    assert!(record.fields.contains(&("TAKEOVER", "pilot".to_string())));
    assert!(
        a.iter()
            .any(|x| matches!(x, Action::Status(t) if t.contains("taken-over")))
    );
    // Setpoints shadow the vehicle where the pilot flies it.
    assert_eq!(goto(&a), Some(Vec2::new(5.0, 5.0)));
    // Failsafes, ticks and even the flight-time limit command nothing while taken over.
    let mut later = now;
    for _ in 0..50 {
        later += 1.0;
        let a = run_until(&mut m, later);
        assert!(!commands_the_autopilot(&a), "{a:?}");
        let a = m.handle(
            Event::Vehicle(in_mode(40.0, 5.0, FlightMode::Manual)),
            later,
        );
        assert!(!commands_the_autopilot(&a), "{a:?}");
    }
    // The pilot flips back to OFFBOARD/GUIDED: the search goes on to the same target.
    let a = m.handle(
        Event::Vehicle(in_mode(40.0, 5.0, FlightMode::External)),
        later + 0.1,
    );
    assert_eq!(m.phase(), Phase::Patrol);
    assert_eq!(goto(&a), Some(target));
}

#[test]
fn an_autopilot_failsafe_is_followed_to_the_ground_and_the_record_kept() {
    let (mut m, now) = patrolling();
    m.handle(Event::Vehicle(view(0.0, 0.0)), now);
    let told = VehicleView {
        failsafe_notice_age_s: Some(0.2),
        ..in_mode(0.0, 0.0, FlightMode::Return)
    };
    let a = m.handle(Event::Vehicle(told), now + 1.0);
    assert_eq!(m.phase(), Phase::TakenOver);
    assert_eq!(m.takeover(), Some(TakeoverCause::AutopilotFailsafe));
    assert!(!commands_the_autopilot(&a));
    let landed = VehicleView {
        mode: Some(FlightMode::Return),
        ..on_ground()
    };
    m.handle(Event::Vehicle(landed), now + 60.0);
    assert_eq!(m.phase(), Phase::Landed);
    assert!(m.keep_record());
}

#[test]
fn a_disarm_or_a_reboot_in_flight_is_a_takeover() {
    let (mut m, now) = patrolling();
    m.handle(Event::Vehicle(view(0.0, 0.0)), now);
    let disarmed = VehicleView {
        armed: false,
        ..view(0.0, 0.0)
    };
    m.handle(Event::Vehicle(disarmed), now + 1.0);
    assert_eq!(m.takeover(), Some(TakeoverCause::Disarmed));

    let (mut m, now) = patrolling();
    m.handle(Event::Vehicle(view(0.0, 0.0)), now);
    let rebooted = VehicleView {
        reboots: 1,
        ..on_ground()
    };
    m.handle(Event::Vehicle(rebooted), now + 1.0);
    assert_eq!(m.takeover(), Some(TakeoverCause::Reboot));
    m.handle(Event::Vehicle(rebooted), now + 2.0);
    assert_eq!(m.phase(), Phase::Landed);
}

#[test]
fn the_operator_can_resume_after_a_takeover() {
    let (mut m, now) = patrolling();
    m.handle(Event::Vehicle(view(5.0, 5.0)), now);
    m.handle(
        Event::Vehicle(in_mode(5.0, 5.0, FlightMode::Hold)),
        now + 1.0,
    );
    assert_eq!(m.phase(), Phase::TakenOver);
    let a = m.handle(Event::Operator(OperatorCommand::Resume), now + 2.0);
    assert!(a.iter().any(|x| matches!(x, Action::TakeControl { .. })));
    assert_eq!(m.phase(), Phase::Patrol);
    // Our mode is not back yet (PX4 pre-streams first): still holding is no new takeover.
    m.handle(
        Event::Vehicle(in_mode(5.0, 5.0, FlightMode::Hold)),
        now + 2.5,
    );
    assert_eq!(m.phase(), Phase::Patrol);
}

#[test]
fn px4_climbing_in_its_own_takeoff_mode_is_not_a_takeover_but_a_pilot_switch_is() {
    let mut m = Mission::new(config(), true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    assert_eq!(m.phase(), Phase::TakingOff);
    let climbing = VehicleView {
        altitude_m: 5.0,
        ..in_mode(0.0, 0.0, FlightMode::Takeoff)
    };
    m.handle(Event::Vehicle(climbing), 2.0);
    m.handle(Event::Vehicle(in_mode(0.0, 0.0, FlightMode::Hold)), 6.0);
    assert_eq!(m.phase(), Phase::TakingOff);
    m.handle(Event::Vehicle(in_mode(0.0, 0.0, FlightMode::Manual)), 7.0);
    assert_eq!(m.takeover(), Some(TakeoverCause::Pilot));
}

#[test]
fn a_stalled_climb_searches_at_the_height_reached_and_never_rearms() {
    let mut m = Mission::new(config(), true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    let a = m.handle(Event::TookOff { altitude_m: 11.0 }, 30.0);
    assert_eq!(m.phase(), Phase::Patrol);
    assert!(
        a.iter()
            .any(|x| matches!(x, Action::Goto { altitude_m, .. } if *altitude_m == 11.0)),
        "{a:?}"
    );
    assert!(
        logs(&a)
            .iter()
            .any(|r| r.message.contains("climb stopped at 11.0 m"))
    );
    for t in 0..300 {
        let a = run_until(&mut m, 30.0 + f64::from(t));
        assert!(!a.iter().any(|x| matches!(x, Action::TakeOff { .. })));
    }
}

#[test]
fn a_take_off_that_fails_in_the_air_returns_instead_of_arming_again() {
    let mut m = Mission::new(config(), true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    let up = VehicleView {
        altitude_m: 6.0,
        ..in_mode(0.0, 0.0, FlightMode::External)
    };
    m.handle(Event::Vehicle(up), 5.0);
    let a = m.handle(
        Event::CommandFailed(Operation::TakeOff, "OFFBOARD refused".into()),
        6.0,
    );
    assert!(has(&a, &Action::ReturnToLaunch), "{a:?}");
    assert_eq!(m.phase(), Phase::Returning);
    for t in 0..200 {
        let a = run_until(&mut m, 7.0 + f64::from(t));
        assert!(!a.iter().any(|x| matches!(x, Action::TakeOff { .. })));
    }
}

#[test]
fn a_vehicle_found_flying_at_start_is_never_armed_again() {
    let flying = view(30.0, -20.0);
    // Default policy: take it home.
    let mut m = Mission::new(config(), true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    let a = m.handle(Event::Vehicle(flying), 0.5);
    assert!(has(&a, &Action::ReturnToLaunch), "{a:?}");
    assert!(!a.iter().any(|x| matches!(x, Action::TakeOff { .. })));
    // Search policy: take control in place and patrol from there.
    let mut m = Mission::new(config(), true).unwrap();
    m.set_resume_policy(ResumePolicy::Search);
    m.handle(Event::LinkUp, 0.0);
    let a = m.handle(Event::Vehicle(flying), 0.5);
    assert!(
        a.iter()
            .any(|x| matches!(x, Action::TakeControl { at, .. } if *at == Vec2::new(30.0, -20.0)))
    );
    assert_eq!(m.phase(), Phase::Patrol);
    // Armed but not yet known to fly: wait, do not arm.
    let mut m = Mission::new(config(), true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    let unknown = VehicleView {
        in_air: false,
        on_ground: false,
        ..flying
    };
    let a = m.handle(Event::Vehicle(unknown), 0.5);
    assert!(!commands_the_autopilot(&a));
    assert_eq!(m.phase(), Phase::WaitingForVehicle);
}

#[test]
fn flight_counts_from_arming_and_failsafes_run_during_the_climb() {
    let mut cfg = config();
    cfg.failsafe.flight_time_limit_s = 60.0;
    let mut m = Mission::new(cfg, true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    assert_eq!(m.phase(), Phase::TakingOff);
    assert!((m.flight_time_s(30.1) - 30.0).abs() < 1e-9);
    let climbing = VehicleView {
        altitude_m: 5.0,
        ..in_mode(0.0, 0.0, FlightMode::Takeoff)
    };
    m.handle(Event::Vehicle(climbing), 59.0);
    let a = run_until(&mut m, 60.2);
    assert!(has(&a, &Action::ReturnToLaunch), "{a:?}");
}

#[test]
fn shutdown_during_the_climb_returns_home() {
    let mut m = Mission::new(config(), true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    let a = m.handle(Event::Shutdown { hold: false }, 4.0);
    assert!(has(&a, &Action::ReturnToLaunch), "{a:?}");
    // Held instead, on request.
    let mut m = Mission::new(config(), true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    let a = m.handle(Event::Shutdown { hold: true }, 4.0);
    assert!(has(&a, &Action::Hold), "{a:?}");
}

#[test]
fn a_record_of_a_landed_or_unstarted_flight_is_not_trusted_over_a_flying_vehicle() {
    let (m, now) = patrolling();
    let mut record = m.record(now);
    record.phase = Phase::Landed;
    let mut restored =
        Mission::restore(config(), true, record.clone(), ResumePolicy::Return).unwrap();
    restored.handle(Event::LinkUp, 0.0);
    let a = restored.handle(Event::Vehicle(view(10.0, 10.0)), 0.5);
    assert!(has(&a, &Action::ReturnToLaunch), "{a:?}");
    assert!(!a.iter().any(|x| matches!(x, Action::TakeOff { .. })));
    // A negative flight time is not believed either.
    record.phase = Phase::Search;
    record.flight_time_s = -500.0;
    let mut restored = Mission::restore(config(), true, record, ResumePolicy::Return).unwrap();
    restored.handle(Event::LinkUp, 0.0);
    restored.handle(Event::Vehicle(view(10.0, 10.0)), 0.5);
    assert!(restored.flight_time_s(10.0) >= 0.0);
}

fn persisted(actions: &[Action]) -> Option<&MissionRecord> {
    actions.iter().rev().find_map(|a| match a {
        Action::Persist(r) => Some(r),
        _ => None,
    })
}

#[test]
fn a_second_report_during_the_dash_is_written_and_flight_time_every_few_seconds() {
    let (mut m, now) = patrolling();
    m.handle(Event::Sighting(sighting(50.0, 50.0, 45.0, now)), now);
    assert_eq!(m.phase(), Phase::Dash);
    let a = m.handle(
        Event::Sighting(sighting(-50.0, 20.0, 180.0, now + 1.0)),
        now + 1.0,
    );
    assert_eq!(m.phase(), Phase::Dash);
    let record = persisted(&a).expect("the second report is written");
    assert_eq!(record.sightings.len(), 2);
    // A long patrol with no phase change still writes its flight time.
    let (mut m, now) = patrolling();
    let mut last = None;
    for t in 1..=100 {
        let a = run_until(&mut m, now + f64::from(t) * 0.1);
        if let Some(r) = persisted(&a) {
            last = Some(r.flight_time_s);
        }
    }
    let written = last.expect("written during the patrol");
    assert!(written >= 14.0, "{written}");
}

#[test]
fn a_restart_over_a_found_survivor_hovers_there_and_goes_home() {
    let (mut m, now) = patrolling();
    m.handle(Event::Detection(Vec2::new(30.0, 40.0)), now + 1.0);
    assert_eq!(m.phase(), Phase::Found);
    let record = m.record(now + 2.0);
    let mut restored = Mission::restore(config(), true, record, ResumePolicy::Search).unwrap();
    restored.handle(Event::LinkUp, 0.0);
    let a = restored.handle(Event::Vehicle(view(30.0, 38.0)), 0.5);
    assert_eq!(restored.phase(), Phase::Found);
    assert_eq!(goto(&a), Some(Vec2::new(30.0, 40.0)));
    let a = run_until(&mut restored, 6.0);
    assert!(has(&a, &Action::ReturnToLaunch), "{a:?}");
}

#[test]
fn the_sightings_kept_are_bounded() {
    let (mut m, now) = patrolling();
    for i in 0..200 {
        let t = now + f64::from(i);
        let x = -90.0 + f64::from(i % 180);
        m.handle(Event::Sighting(sighting(x, 10.0, 45.0, t)), t);
    }
    let record = m.record(now + 200.0);
    assert_eq!(record.sightings.len(), MAX_SIGHTINGS);
    // The newest are the ones kept.
    let newest = record.sightings.last().unwrap().sighting.position;
    assert_eq!(newest, Vec2::new(-90.0 + f64::from(199 % 180), 10.0));
}

#[test]
fn a_takeover_before_any_heartbeat_showed_our_mode_is_still_caught() {
    // The pilot flips the switch right after OFFBOARD was acknowledged, before a heartbeat
    // showed it: a stale heartbeat is no takeover at once, the pilot's mode soon after is.
    let (mut m, now) = patrolling();
    m.handle(
        Event::Vehicle(in_mode(0.0, 0.0, FlightMode::Hold)),
        now + 0.5,
    );
    assert_eq!(m.phase(), Phase::Patrol, "a stale heartbeat");
    m.handle(
        Event::Vehicle(in_mode(0.0, 0.0, FlightMode::Manual)),
        now + CONTROL_CONFIRM_S + 0.1,
    );
    assert_eq!(m.takeover(), Some(TakeoverCause::Pilot));
}

/// A strategy that offers cells already looked at since the report (the patrol after an
/// exhausted weighted lawn-mower route, a moving-target belief) is flown there: the mission
/// does not second-guess it and hover. 10 x 10 cells, so the first pass ends after 100
/// targets.
#[test]
fn a_second_pass_over_searched_cells_is_flown_not_hovered() {
    let mut weighted = config();
    weighted.search.strategy = crate::planner::StrategyKind::WeightedLawnMower;
    let mut m = Mission::new(weighted, true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    m.handle(Event::TookOff { altitude_m: 15.0 }, 10.0);
    let now = fly(&mut m, 10.0, 3);
    m.handle(Event::Sighting(sighting(0.0, 0.0, 90.0, now)), now);
    assert!(matches!(m.phase(), Phase::Dash | Phase::Search));
    let now = fly(&mut m, now, 150);
    assert!(
        m.target().is_some(),
        "no target after 150 of 100 cells: the second pass stalled"
    );
    assert!(
        m.searched_cells().len() >= 90,
        "{}",
        m.searched_cells().len()
    );
    assert!(m.phase().is_searching(), "{:?} at {now}", m.phase());
}

fn takeover_record(actions: &[Action]) -> &LogRecord {
    logs(actions)
        .into_iter()
        .find(|r| r.fields.contains(&("FAILSAFE", "takeover".to_string())))
        .expect("a takeover record")
}

/// Who switched the vehicle to Hold, as the autopilot tells it: a failsafe it announced, a
/// ground station's command it was seen to get, or neither (a mode command sarpilot does
/// not see): only the first is the autopilot's failsafe.
#[test]
fn a_hold_is_named_after_who_chose_it() {
    let hold = |told: Option<f64>, ground: Option<(u8, f64)>| VehicleView {
        failsafe_notice_age_s: told,
        ground_mode_command: ground,
        ..in_mode(0.0, 0.0, FlightMode::Hold)
    };
    let cases = [
        (
            hold(Some(0.5), None),
            TakeoverCause::AutopilotFailsafe,
            "failsafe",
        ),
        (
            hold(None, Some((255, 0.3))),
            TakeoverCause::GroundStation,
            "system 255",
        ),
        (
            hold(Some(0.5), Some((255, 0.3))),
            TakeoverCause::GroundStation,
            "system 255",
        ),
        (
            hold(None, None),
            TakeoverCause::ModeCommand,
            "no failsafe told",
        ),
        // News older than the switch explains nothing.
        (
            hold(Some(60.0), Some((255, 60.0))),
            TakeoverCause::ModeCommand,
            "mode command",
        ),
    ];
    for (view_in_hold, cause, says) in cases {
        let (mut m, now) = patrolling();
        m.handle(Event::Vehicle(view(0.0, 0.0)), now);
        let a = m.handle(Event::Vehicle(view_in_hold), now + 1.0);
        assert_eq!(m.takeover(), Some(cause), "{view_in_hold:?}");
        let record = takeover_record(&a);
        assert!(
            record
                .fields
                .contains(&("TAKEOVER", cause.name().to_string())),
            "{record:?}"
        );
        assert!(record.message.contains(says), "{}", record.message);
        assert!(!commands_the_autopilot(&a), "{a:?}");
    }
    assert_ne!(
        TakeoverCause::GroundStation.name(),
        TakeoverCause::AutopilotFailsafe.name()
    );
}

fn lawn_mower() -> MissionConfig {
    let mut config = config();
    config.search.strategy = crate::planner::StrategyKind::LawnMower;
    config
}

/// The README: the lawn-mower ignores reports. A report is kept (and counted), the patrol
/// flies on to the very targets it would have flown without it.
#[test]
fn the_lawn_mower_keeps_a_report_and_patrols_on() {
    let start = |config: MissionConfig| {
        let mut m = Mission::new(config, true).unwrap();
        m.handle(Event::LinkUp, 0.0);
        m.handle(Event::Vehicle(on_ground()), 0.1);
        m.handle(Event::TookOff { altitude_m: 15.0 }, 10.0);
        let now = fly(&mut m, 10.0, 5);
        (m, now)
    };
    let (mut reported, now) = start(lawn_mower());
    let (mut unreported, _) = start(lawn_mower());
    let a = reported.handle(Event::Sighting(sighting(60.0, 60.0, 90.0, now)), now);
    assert_eq!(reported.phase(), Phase::Patrol);
    assert!(!reported.has_search());
    assert_eq!(reported.latest_report(), Some(Vec2::new(60.0, 60.0)));
    assert!(
        logs(&a)
            .iter()
            .any(|r| r.message.contains("does not act on reports")),
        "{a:?}"
    );
    for step in 0..30 {
        assert_eq!(reported.target(), unreported.target(), "step {step}");
        fly(&mut reported, now + f64::from(step), 1);
        fly(&mut unreported, now + f64::from(step), 1);
        assert_eq!(reported.phase(), Phase::Patrol, "step {step}");
    }
    // The weight-based search does act on the same report.
    let mut config = config();
    config.search.strategy = crate::planner::StrategyKind::WeightBased;
    let (mut searching, now) = start(config);
    searching.handle(Event::Sighting(sighting(60.0, 60.0, 90.0, now)), now);
    assert_eq!(searching.phase(), Phase::Dash);
}

/// SAR_CELLS / SEARCH_STATUS `cells_searched`: the distinct cells looked at in the patrol
/// until a report, then the search's since the latest report.
#[test]
fn the_cells_counter_counts_the_patrol_then_the_search() {
    let (mut m, now) = patrolling();
    assert_eq!(m.cells_in_sweep(), 0);
    let now = fly(&mut m, now, 12);
    assert_eq!(m.cells_in_sweep(), 12, "the patrol's cells");
    m.handle(Event::Sighting(sighting(30.0, 30.0, 45.0, now)), now);
    assert_eq!(m.phase(), Phase::Dash);
    assert_eq!(m.cells_in_sweep(), 0, "a new sweep from the report");
    fly(&mut m, now, 4);
    assert_eq!(m.cells_in_sweep(), 4);
    assert_eq!(m.cells_in_sweep(), m.searched_cells().len());
    // A lawn-mower's patrol goes on counting through a report it does not act on, and a
    // second pass over the area counts each cell once (10 x 10 cells).
    let mut m = Mission::new(lawn_mower(), true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    m.handle(Event::TookOff { altitude_m: 15.0 }, 10.0);
    let now = fly(&mut m, 10.0, 20);
    m.handle(Event::Sighting(sighting(0.0, 0.0, 90.0, now)), now);
    let now = fly(&mut m, now, 10);
    assert_eq!(m.cells_in_sweep(), 30);
    fly(&mut m, now, 150);
    assert_eq!(m.cells_in_sweep(), 100);
}

fn unsafe_verdict() -> CompanionLoss {
    CompanionLoss::stays_out(
        "if sarpilot dies, PX4 would not come home: COM_OBL_RC_ACT 0 (Position mode); set \
         COM_OBL_RC_ACT to 3 (Return)",
        "set COM_OBL_RC_ACT 3",
    )
}

fn statuses(actions: &[Action]) -> Vec<&str> {
    actions
        .iter()
        .filter_map(|a| match a {
            Action::Status(t) => Some(t.as_str()),
            _ => None,
        })
        .collect()
}

#[test]
fn an_automatic_start_waits_for_the_companion_loss_verdict_and_refuses_an_unsafe_one() {
    let mut m = Mission::new(config(), true).unwrap();
    m.check_companion_loss(false);
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    assert_eq!(m.phase(), Phase::Preflight, "waits for the parameters");
    let a = m.handle(Event::CompanionLoss(unsafe_verdict()), 0.5);
    assert_eq!(m.phase(), Phase::Preflight);
    let warned: Vec<_> = logs(&a)
        .into_iter()
        .filter(|r| r.level == Level::Warn)
        .collect();
    assert!(
        warned
            .iter()
            .any(|r| r.message.contains("not taking off automatically")
                && r.message.contains("COM_OBL_RC_ACT")),
        "{a:?}"
    );
    assert!(warned.iter().all(|r| {
        r.fields
            .contains(&("COMPANION_LOSS", "no-return".to_string()))
    }));
    let told = statuses(&a);
    assert!(
        told.iter().any(|t| t.contains("set COM_OBL_RC_ACT 3")),
        "{told:?}"
    );
    assert!(told.iter().all(|t| t.len() <= 50), "a STATUSTEXT: {told:?}");
    // Said once, not at every vehicle update; and it does not give in with time.
    for step in 1..100 {
        let a = m.handle(Event::Vehicle(on_ground()), 0.5 + f64::from(step));
        assert!(logs(&a).is_empty() && statuses(&a).is_empty(), "{a:?}");
        run_until(&mut m, 0.5 + f64::from(step));
    }
    assert_eq!(m.phase(), Phase::Preflight);
    // An operator who starts it knowingly is not refused.
    m.handle(Event::Operator(OperatorCommand::Start), 200.0);
    assert_eq!(m.phase(), Phase::TakingOff);
}

#[test]
fn an_unsafe_companion_loss_setting_accepted_by_the_configuration_takes_off_with_a_warning() {
    let mut m = Mission::new(config(), true).unwrap();
    m.check_companion_loss(true);
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::CompanionLoss(unsafe_verdict()), 0.1);
    let a = m.handle(Event::Vehicle(on_ground()), 0.2);
    assert_eq!(m.phase(), Phase::TakingOff);
    assert!(
        logs(&a)
            .iter()
            .any(|r| r.level == Level::Warn && r.message.contains("taking off although")),
        "{a:?}"
    );
    // A safe setting: an info line, and off it goes.
    let mut m = Mission::new(config(), true).unwrap();
    m.check_companion_loss(false);
    m.handle(Event::LinkUp, 0.0);
    let a = m.handle(
        Event::CompanionLoss(CompanionLoss::comes_home("PX4 returns (COM_OBL_RC_ACT 3)")),
        0.1,
    );
    assert!(logs(&a).iter().all(|r| r.level == Level::Info), "{a:?}");
    m.handle(Event::Vehicle(on_ground()), 0.2);
    assert_eq!(m.phase(), Phase::TakingOff);
}

#[test]
fn the_autopilots_prearm_checks_hold_the_take_off_and_a_refused_arm_is_no_error() {
    let mut m = Mission::new(config(), true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    let not_ready = VehicleView {
        prearm_ok: Some(false),
        ..on_ground()
    };
    let a = m.handle(Event::Vehicle(not_ready), 0.1);
    assert_eq!(m.phase(), Phase::Preflight);
    assert!(
        logs(&a)
            .iter()
            .any(|r| r.level == Level::Info && r.message.contains("pre-arm checks")),
        "{a:?}"
    );
    let a = m.handle(Event::Vehicle(not_ready), 3.0);
    assert_eq!(m.phase(), Phase::Preflight);
    assert!(logs(&a).is_empty(), "said once: {a:?}");
    let a = m.handle(Event::Vehicle(on_ground()), 4.0);
    assert_eq!(m.phase(), Phase::TakingOff);
    assert!(has(&a, &Action::TakeOff { altitude_m: 15.0 }));
    // The autopilot refuses the arm all the same: a warning with its words, and a retry.
    let a = m.handle(
        Event::CommandFailed(
            Operation::Arm,
            "the autopilot refused to arm (MAV_RESULT_TEMPORARILY_REJECTED): Arming denied: \
             Resolve system health failures first"
                .into(),
        ),
        4.5,
    );
    let records = logs(&a);
    assert!(records.iter().all(|r| r.level != Level::Error), "{a:?}");
    assert!(
        records.iter().any(|r| r.level == Level::Warn
            && r.message.contains("Arming denied")
            && r.fields.iter().any(|(k, _)| *k == "ARM_REFUSED")),
        "{a:?}"
    );
    assert_eq!(m.phase(), Phase::Preflight);
    run_until(&mut m, 4.5 + RETRY_TAKE_OFF_AFTER_S + 0.1);
    assert_eq!(m.phase(), Phase::TakingOff);
    // An autopilot that never sets the bit (older PX4) is asked after a while all the same.
    let mut m = Mission::new(config(), true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    let silent = VehicleView {
        prearm_ok: Some(false),
        ..on_ground()
    };
    m.handle(Event::Vehicle(silent), 0.1);
    m.handle(Event::Vehicle(silent), PREARM_PATIENCE_S - 1.0);
    assert_eq!(m.phase(), Phase::Preflight);
    m.handle(Event::Vehicle(silent), PREARM_PATIENCE_S + 0.2);
    assert_eq!(m.phase(), Phase::TakingOff);
}

// Detections: a question for the operator.

fn candidate(x: f64, y: f64) -> Event {
    Event::Candidate(Candidate {
        position: Vec2::new(x, y),
        sigma_m: Some(4.0),
        class_id: 0,
        confidence: 0.8,
    })
}

fn ask(m: &mut Mission, id: u64, command: OperatorCommand, now: f64) -> (Answer, Vec<Action>) {
    let a = m.handle(
        Event::Request {
            id,
            from: "ground system 255".into(),
            request: Request::Operator(command),
        },
        now,
    );
    let answers = m.take_answers();
    assert_eq!(answers.len(), 1, "one answer a request: {answers:?}");
    assert_eq!(answers[0].0, id);
    (answers[0].1.clone(), a)
}

fn goto_altitude(actions: &[Action]) -> Option<f64> {
    actions.iter().rev().find_map(|a| match a {
        Action::Goto { altitude_m, .. } => Some(*altitude_m),
        _ => None,
    })
}

#[test]
fn a_detection_is_flown_over_low_and_asked_about_by_its_id() {
    let (mut m, now) = patrolling();
    m.set_detection_config(DetectionConfig {
        confirm_altitude_m: 8.0,
        ..DetectionConfig::default()
    });
    let a = m.handle(candidate(25.0, -12.0), now + 1.0);
    assert_eq!(m.phase(), Phase::Confirming);
    assert_eq!(goto(&a), Some(Vec2::new(25.0, -12.0)));
    assert_eq!(goto_altitude(&a), Some(8.0));
    let asking = m.confirming().expect("a question");
    assert_eq!((asking.id, asking.state), (1, DetectionState::Confirming));
    assert!(
        a.iter()
            .any(|a| matches!(a, Action::Status(t) if t.contains("detection 1") && t.len() <= 50)),
        "{a:?}"
    );
    // The same thing seen again is the same question.
    m.handle(candidate(27.0, -11.0), now + 2.0);
    assert_eq!(m.detections().len(), 1);
}

#[test]
fn an_unanswered_detection_under_the_default_policy_is_recorded_and_the_search_goes_on() {
    let (mut m, now) = patrolling();
    let now = fly(&mut m, now, 3);
    let before = m.target();
    m.handle(candidate(25.0, -12.0), now);
    let timeout = DetectionConfig::default().confirm_timeout_s;
    let a = run_until(&mut m, now + timeout - 1.0);
    assert_eq!(m.phase(), Phase::Confirming, "{a:?}");
    let a = run_until(&mut m, now + timeout + 0.1);
    assert_eq!(m.phase(), Phase::Patrol);
    // Where it was: the same target, at the search altitude.
    assert_eq!(goto(&a), before);
    assert_eq!(goto_altitude(&a), Some(15.0));
    assert_eq!(m.detections()[0].state, DetectionState::Unconfirmed);
    assert!(m.survivors().is_empty());
    assert!(m.record(now + timeout + 1.0).detections[0].state == DetectionState::Unconfirmed);
    // It may still be confirmed by id.
    let (answer, _) = ask(&mut m, 7, OperatorCommand::Confirm(1), now + timeout + 5.0);
    assert_eq!(answer, Answer::Accepted);
    assert_eq!(m.survivors().len(), 1);
}

#[test]
fn the_hold_policy_waits_for_the_answer_and_the_found_policy_takes_it_as_found() {
    let (mut m, now) = patrolling();
    m.set_detection_config(DetectionConfig {
        on_unconfirmed: OnUnconfirmed::Hold,
        ..DetectionConfig::default()
    });
    m.handle(candidate(25.0, -12.0), now);
    run_until(&mut m, now + 1000.0);
    assert_eq!(m.phase(), Phase::Confirming);

    let (mut m, now) = patrolling();
    m.set_detection_config(DetectionConfig {
        on_unconfirmed: OnUnconfirmed::Found,
        confirm_timeout_s: 10.0,
        ..DetectionConfig::default()
    });
    m.handle(candidate(25.0, -12.0), now);
    run_until(&mut m, now + 10.5);
    assert_eq!(m.phase(), Phase::Found);
    assert_eq!(m.survivors()[0].confirmed_by, "policy");
}

#[test]
fn a_rejected_detection_is_a_false_alarm_and_the_search_resumes_where_it_was() {
    let (mut m, now) = patrolling();
    let now = fly(&mut m, now, 2);
    let a = m.handle(Event::Sighting(sighting(30.0, 30.0, 45.0, now)), now);
    assert_eq!(goto(&a), Some(Vec2::new(30.0, 30.0)));
    let now = fly(&mut m, now, 3);
    assert_eq!(m.phase(), Phase::Search);
    let before = m.target();
    let searched = m.searched_cells().len();
    m.handle(candidate(-50.0, -50.0), now);
    assert_eq!(m.phase(), Phase::Confirming);
    let (answer, a) = ask(&mut m, 1, OperatorCommand::Reject(1), now + 3.0);
    assert_eq!(answer, Answer::Accepted);
    assert_eq!(
        m.phase(),
        Phase::Search,
        "the search, not the patrol's start"
    );
    assert_eq!(goto(&a), before, "the same target");
    // The zone's cells (3 sigma of 4 m, at least half a cell) count as searched.
    assert!(
        m.searched_cells().len() > searched,
        "{:?}",
        m.searched_cells()
    );
    assert_eq!(m.false_alarms(now + 3.0).len(), 1);
    // A new detection inside it is dropped, one outside is a new question.
    m.handle(candidate(-48.0, -52.0), now + 4.0);
    assert_eq!(m.phase(), Phase::Search);
    assert_eq!(m.detections().len(), 1);
    m.handle(candidate(60.0, 60.0), now + 5.0);
    assert_eq!(m.phase(), Phase::Confirming);
    assert_eq!(m.confirming().map(|d| d.id), Some(2));
    // The zone lapses after false_alarm_ttl_s.
    let ttl = DetectionConfig::default().false_alarm_ttl_s;
    assert!(m.false_alarms(now + 3.0 + ttl + 1.0).is_empty());
    // An answer twice is refused the second time, with its reason.
    let (answer, _) = ask(&mut m, 2, OperatorCommand::Reject(1), now + 6.0);
    assert_eq!(answer, Answer::Denied("reject 1: already rejected".into()));
}

#[test]
fn a_rejected_zone_is_skipped_by_the_route() {
    let (mut m, now) = patrolling();
    // The lawn-mower's first row runs along the south edge: reject a zone on it.
    let first = m.target().expect("a target");
    m.handle(candidate(first.x + 40.0, first.y), now);
    ask(&mut m, 1, OperatorCommand::Reject(1), now + 1.0);
    let zone = m.false_alarms(now + 1.0)[0].clone();
    let mut t = now + 1.0;
    for _ in 0..30 {
        let Some(target) = m.target() else { break };
        assert!(
            target.distance(zone.centre) > zone.radius_m,
            "{target:?} is in the rejected zone {zone:?}"
        );
        t = fly(&mut m, t, 1);
    }
}

#[test]
fn a_confirmed_survivor_is_recorded_and_with_one_wanted_the_drone_goes_home() {
    let (mut m, now) = patrolling();
    m.handle(candidate(25.0, -12.0), now);
    let (answer, a) = ask(&mut m, 1, OperatorCommand::Confirm(1), now + 2.0);
    assert_eq!(answer, Answer::Accepted);
    assert_eq!(m.phase(), Phase::Found);
    assert_eq!(goto(&a), Some(Vec2::new(25.0, -12.0)));
    let survivor = &m.survivors()[0];
    assert_eq!(survivor.confirmed_by, "ground system 255");
    assert_eq!(survivor.time_s, now + 2.0);
    let written = a.iter().rev().find_map(|a| match a {
        Action::Persist(r) => Some(r.clone()),
        _ => None,
    });
    assert_eq!(written.expect("written").survivors.len(), 1);
    let a = run_until(&mut m, now + 2.0 + 5.5);
    assert!(has(&a, &Action::ReturnToLaunch));
    assert_eq!(m.return_reason(), Some("survivor found"));
}

#[test]
fn with_two_wanted_the_search_goes_on_and_a_report_of_the_found_one_changes_nothing() {
    let mut c = config();
    c.search.survivors = Survivors::Count(2);
    let mut m = Mission::new(c, true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    m.handle(Event::TookOff { altitude_m: 15.0 }, 10.0);
    let now = fly(&mut m, 10.0, 2);
    m.handle(Event::Sighting(sighting(30.0, 30.0, 45.0, now)), now);
    let now = fly(&mut m, now, 3);
    m.handle(candidate(32.0, 28.0), now);
    ask(&mut m, 1, OperatorCommand::Confirm(1), now + 1.0);
    let a = run_until(&mut m, now + 7.0);
    assert_eq!(m.phase(), Phase::Search, "{a:?}");
    assert!(!has(&a, &Action::ReturnToLaunch));
    // A report the found survivor explains does not restart the search...
    let searched = m.searched_cells().len();
    let (answer, _) = {
        let a = m.handle(
            Event::Request {
                id: 9,
                from: "observer".into(),
                request: Request::Sighting(sighting(33.0, 29.0, 90.0, now + 8.0)),
            },
            now + 8.0,
        );
        (m.take_answers().remove(0).1, a)
    };
    assert!(
        matches!(&answer, Answer::Denied(r) if r.contains("survivor 1")),
        "{answer:?}"
    );
    assert_eq!(m.searched_cells().len(), searched);
    // ...a new one does.
    m.handle(
        Event::Sighting(sighting(-60.0, -60.0, 0.0, now + 9.0)),
        now + 9.0,
    );
    assert_eq!(m.phase(), Phase::Dash);
    let now = fly(&mut m, now + 9.0, 2);
    m.handle(candidate(-58.0, -61.0), now);
    ask(&mut m, 2, OperatorCommand::Confirm(2), now + 1.0);
    let a = run_until(&mut m, now + 7.0);
    assert!(has(&a, &Action::ReturnToLaunch), "{a:?}");
    assert_eq!(m.return_reason(), Some("all 2 survivors found"));
}

#[test]
fn survivors_and_false_alarms_outlive_a_restart() {
    let (mut m, now) = patrolling();
    m.handle(candidate(25.0, -12.0), now);
    ask(&mut m, 1, OperatorCommand::Reject(1), now + 1.0);
    m.handle(candidate(-40.0, 40.0), now + 2.0);
    ask(&mut m, 2, OperatorCommand::Confirm(2), now + 3.0);
    let record = m.record(now + 4.0);
    let restored = Mission::restore(config(), true, record, ResumePolicy::Search).unwrap();
    assert_eq!(restored.survivors().len(), 1);
    assert_eq!(restored.survivors()[0].position, Vec2::new(-40.0, 40.0));
    // The host's clock goes on from the record's time: the zone holds from there.
    assert_eq!(restored.false_alarms(now + 4.0).len(), 1);
    assert_eq!(restored.detections().len(), 2);
}

#[test]
fn every_command_is_answered_with_what_the_mission_did() {
    let (mut m, now) = patrolling();
    let (answer, _) = ask(&mut m, 1, OperatorCommand::Resume, now);
    assert_eq!(
        answer,
        Answer::Denied("resume: nothing to resume (patrol)".into())
    );
    let (answer, _) = ask(&mut m, 2, OperatorCommand::Confirm(4), now);
    assert_eq!(
        answer,
        Answer::Denied("confirm 4: no such detection".into())
    );
    let (answer, _) = ask(&mut m, 3, OperatorCommand::ReloadArea, now);
    assert!(matches!(answer, Answer::Denied(_)), "{answer:?}");
    let (answer, _) = ask(&mut m, 4, OperatorCommand::Start, now);
    assert!(matches!(answer, Answer::Denied(_)), "{answer:?}");
    // Link lost: a resume while it is still down is refused for now, not accepted.
    m.handle(Event::LinkLost, now + 1.0);
    let (answer, a) = ask(&mut m, 5, OperatorCommand::Resume, now + 2.0);
    assert_eq!(
        answer,
        Answer::TemporarilyRejected("resume: autopilot link is down".into())
    );
    assert!(!a.iter().any(|a| matches!(a, Action::TakeControl { .. })));
    m.handle(Event::LinkUp, now + 3.0);
    let (answer, a) = ask(&mut m, 6, OperatorCommand::Resume, now + 4.0);
    assert_eq!(answer, Answer::Accepted);
    assert!(a.iter().any(|a| matches!(a, Action::TakeControl { .. })));
    let (answer, _) = ask(&mut m, 7, OperatorCommand::Abort, now + 5.0);
    assert_eq!(answer, Answer::Accepted);
    let (answer, _) = ask(&mut m, 8, OperatorCommand::Abort, now + 6.0);
    assert_eq!(answer, Answer::Denied("abort: already returning".into()));
    // A report while returning is kept, and said to be: flown on a resume.
    let a = m.handle(
        Event::Request {
            id: 9,
            from: "observer".into(),
            request: Request::Sighting(sighting(30.0, 30.0, 45.0, now + 7.0)),
        },
        now + 7.0,
    );
    assert!(!a.iter().any(|a| matches!(a, Action::Goto { .. })));
    assert_eq!(m.take_answers(), vec![(9, Answer::Accepted)]);
    assert!(
        has(
            &a,
            &Action::Status("sarpilot: report kept; flown on resume".into())
        ),
        "{a:?}"
    );
}

/// A report to a drone flying home: answered as kept, nothing flown yet.
fn report_during_the_return(m: &mut Mission, at: Sighting, now: f64) {
    let a = m.handle(
        Event::Request {
            id: 1,
            from: "observer".into(),
            request: Request::Sighting(at),
        },
        now,
    );
    assert_eq!(m.take_answers(), vec![(1, Answer::Accepted)]);
    assert!(logged(&a, "report kept in phase"), "{a:?}");
    assert!(!a.iter().any(|a| matches!(a, Action::Goto { .. })));
}

#[test]
fn a_report_during_a_return_is_flown_when_the_operator_resumes() {
    let (mut m, now) = patrolling();
    let now = fly(&mut m, now, 3);
    m.handle(Event::Operator(OperatorCommand::Abort), now);
    assert_eq!(m.phase(), Phase::Returning);
    m.handle(Event::Vehicle(view(10.0, 10.0)), now + 1.0);
    report_during_the_return(&mut m, sighting(60.0, -50.0, 90.0, now + 2.0), now + 2.0);
    assert_eq!(m.phase(), Phase::Returning, "kept, not flown yet");
    // Resumed: control taken back from the autopilot's return, and the search planned from
    // the new report, not the old plan: the dash heads for it.
    let a = resume_dashes_towards(
        &mut m,
        Vec2::new(60.0, -50.0),
        Vec2::new(10.0, 10.0),
        now + 5.0,
    );
    assert!(
        a.iter().any(|a| matches!(a, Action::TakeControl { .. })),
        "{a:?}"
    );
    assert_eq!(m.return_reason(), None);
    // It is in the record as a report planned from.
    assert_eq!(m.record(now + 5.0).sightings.len(), 1);
}

#[test]
fn a_report_kept_during_a_return_outlives_a_restart_and_is_flown_on_resume() {
    let (mut m, now) = patrolling();
    let now = fly(&mut m, now, 3);
    m.handle(Event::Operator(OperatorCommand::Abort), now);
    m.handle(Event::Vehicle(view(10.0, 10.0)), now + 1.0);
    report_during_the_return(&mut m, sighting(60.0, -50.0, 90.0, now + 2.0), now + 2.0);
    // The daemon dies during the return; the next one reads the record, its clock going
    // on from the record's time, and finds the vehicle still flying home.
    let record = m.record(now + 3.0);
    assert_eq!(record.kept_reports.len(), 1);
    let mut restored = Mission::restore(config(), true, record, ResumePolicy::Return).unwrap();
    restored.handle(Event::LinkUp, now + 10.0);
    restored.handle(Event::Vehicle(view(5.0, 5.0)), now + 10.0);
    assert!(
        matches!(
            restored.phase(),
            Phase::Returning | Phase::ReturningBySetpoints
        ),
        "{}",
        restored.phase()
    );
    resume_dashes_towards(
        &mut restored,
        Vec2::new(60.0, -50.0),
        Vec2::new(5.0, 5.0),
        now + 11.0,
    );
}

/// The operator's resume (request 2) is accepted and dashes from `from` towards `report`;
/// returns what the mission did.
fn resume_dashes_towards(m: &mut Mission, report: Vec2, from: Vec2, now: f64) -> Vec<Action> {
    let (answer, a) = ask(m, 2, OperatorCommand::Resume, now);
    assert_eq!(answer, Answer::Accepted);
    assert_eq!(m.phase(), Phase::Dash);
    let to = goto(&a).expect("a target");
    assert!(
        to.distance(report) < to.distance(from),
        "the dash goes towards the report: {to:?}"
    );
    a
}

#[test]
fn a_stale_report_kept_during_a_return_is_not_flown_and_without_one_nothing_resumes() {
    let (mut m, now) = patrolling();
    m.handle(Event::Operator(OperatorCommand::Abort), now);
    // Nothing kept: a resume is refused, as before.
    let (answer, _) = ask(&mut m, 1, OperatorCommand::Resume, now + 1.0);
    assert_eq!(
        answer,
        Answer::Denied("resume: nothing to resume (returning, no fresh report since)".into())
    );
    // Seen 590 s ago, fresh at its arrival ([reports] max_age_s 600) ...
    let max_age = m.config().reports.max_age_s;
    report_during_the_return(
        &mut m,
        sighting(60.0, -50.0, 90.0, now + 2.0 - (max_age - 10.0)),
        now + 2.0,
    );
    // ... and stale 20 s later: not flown, the return goes on.
    let (answer, a) = ask(&mut m, 2, OperatorCommand::Resume, now + 22.0);
    assert_eq!(
        answer,
        Answer::Denied("resume: nothing to resume (returning, no fresh report since)".into())
    );
    assert!(!commands_the_autopilot(&a), "{a:?}");
    assert_eq!(m.phase(), Phase::Returning);
}

#[test]
fn the_reports_kept_during_a_return_are_bounded_newest_last_and_not_repeated() {
    let (mut m, now) = patrolling();
    m.handle(Event::Operator(OperatorCommand::Abort), now);
    for i in 0..6 {
        let x = -80.0 + 20.0 * f64::from(i);
        report_during_the_return(&mut m, sighting(x, 40.0, 90.0, now + 1.0), now + 1.0);
    }
    // A repeat of one kept is news to nobody.
    let a = m.handle(
        Event::Sighting(sighting(20.0, 40.0, 90.0, now + 2.0)),
        now + 2.0,
    );
    assert!(logged(&a, "report repeats a known sighting"), "{a:?}");
    assert_eq!(m.kept_reports.len(), MAX_KEPT_REPORTS);
    assert_eq!(m.kept_reports.last().map(|s| s.position.x), Some(20.0));
    assert_eq!(m.kept_reports.first().map(|s| s.position.x), Some(-40.0));
    // On the ground after the flight, nothing is kept.
    m.handle(Event::Vehicle(on_ground()), now + 60.0);
    assert_eq!(m.phase(), Phase::Landed);
    let a = m.handle(
        Event::Sighting(sighting(0.0, 0.0, 10.0, now + 61.0)),
        now + 61.0,
    );
    assert!(logged(&a, "report not acted on in phase landed"), "{a:?}");
}

#[test]
fn a_resume_is_refused_when_a_failsafe_would_send_the_drone_home_again() {
    let mut config = config();
    config.failsafe.flight_time_limit_s = 100.0;
    let mut m = Mission::new(config, true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    m.handle(Event::TookOff { altitude_m: 15.0 }, 10.0);
    run_until(&mut m, 101.0);
    m.handle(Event::Vehicle(view(0.0, 0.0)), 101.0);
    assert_eq!(m.phase(), Phase::Returning);
    report_during_the_return(&mut m, sighting(60.0, -50.0, 90.0, 102.0), 102.0);
    let (answer, _) = ask(&mut m, 2, OperatorCommand::Resume, 103.0);
    assert!(
        matches!(&answer, Answer::Denied(r) if r.starts_with("resume: failsafe flight-time")),
        "{answer:?}"
    );
    assert_eq!(m.phase(), Phase::Returning);
}

#[test]
fn a_fleet_sent_home_flies_a_fresh_ground_report_on_resume() {
    // The row: the fleet went home on a detection, and a fresh ground report during
    // the return was ignored. Drone 2 of two layers hears drone 1 found the survivor and
    // flies home by setpoints to land in turn; a report comes; the operator resumes.
    let mut m = in_fleet_of_two(2, 1);
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    m.handle(Event::TookOff { altitude_m: 25.0 }, 10.0);
    assert_eq!(m.phase(), Phase::Patrol);
    m.handle(Event::Vehicle(view(40.0, 40.0)), 11.0);
    m.handle(
        Event::Fleet(FleetMessage {
            from: 1,
            sent_s: 11.0,
            news: FleetNews::Detection(crate::fleet::SharedDetection {
                id: 3,
                position: Vec2::new(-30.0, 30.0),
                sigma_m: 5.0,
                class_id: crate::report::class::PERSON,
                confidence: 0.9,
                state: crate::report::DetectionState::Confirmed,
            }),
        }),
        11.5,
    );
    assert_eq!(m.phase(), Phase::ReturningBySetpoints);
    report_during_the_return(&mut m, sighting(60.0, -50.0, 90.0, 12.0), 12.0);
    // The report goes to the fleet too: the others may still be searching.
    resume_dashes_towards(&mut m, Vec2::new(60.0, -50.0), Vec2::new(40.0, 40.0), 14.0);
}

#[test]
fn survivors_all_found() {
    assert!(Survivors::Count(2).all_found(2));
    assert!(!Survivors::Count(2).all_found(1));
    assert!(!Survivors::Unknown.all_found(100));
}

#[test]
fn in_a_fleet_of_layers_the_autopilot_returns_at_this_drones_layer() {
    // Alone, or in a fleet of one layer, the autopilot's return altitude is the user's.
    let mut m = Mission::new(config(), true).unwrap();
    assert_eq!(m.return_altitude_wanted(), None);
    m.join_fleet(crate::fleet::FleetSettings::new(1));
    assert_eq!(m.return_altitude_wanted(), None);
    // The third of three layers, 10 m apart above the search altitude of 15 m.
    let mut settings = crate::fleet::FleetSettings::new(3);
    settings.layer = 2;
    settings.layers = 3;
    let mut m = Mission::new(config(), true).unwrap();
    m.join_fleet(settings);
    assert_eq!(m.return_altitude_wanted(), Some(35.0));
}

/// A mission in a fleet of two layers, this drone the one in `layer`.
fn in_fleet_of_two(id: crate::fleet::DroneId, layer: u16) -> Mission {
    let mut settings = crate::fleet::FleetSettings::new(id);
    settings.layer = layer;
    settings.layers = 2;
    let mut m = Mission::new(config(), true).unwrap();
    m.join_fleet(settings);
    m
}

fn fleet_statuses(actions: &[Action]) -> Vec<crate::fleet::MemberStatus> {
    actions
        .iter()
        .filter_map(|a| match a {
            Action::Fleet(FleetNews::Status(s)) => Some(*s),
            _ => None,
        })
        .collect()
}

#[test]
fn a_fleet_drone_on_the_ground_tells_the_fleet_of_itself_every_status_period() {
    // The lower layer waits 5 s for its take-off slot, on the ground: the others must know
    // it is there, and where, before it climbs (a drone landing at the launch point waits
    // for a climb it has heard of, and for no other).
    let mut m = in_fleet_of_two(1, 0);
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    assert_eq!(m.phase(), Phase::Preflight);
    let sent = fleet_statuses(&run_until(&mut m, 3.05));
    // One a second (`status_interval_s`) from the first event: at 0, 1, 2 and 3 s.
    assert!(sent.len() >= 3, "{sent:?}");
    assert!(sent.iter().all(|s| s.phase == Phase::Preflight
        && s.position == Some(Vec2::ZERO)
        && s.altitude_m == Some(0.0)));
}

#[test]
fn a_fleet_drone_tells_the_fleet_of_a_new_phase_at_once() {
    // The take-off begins: the others hear of it with the phase change, not a status
    // period later.
    let mut m = in_fleet_of_two(2, 1);
    m.handle(Event::LinkUp, 0.0);
    let a = m.handle(Event::Vehicle(on_ground()), 0.1);
    assert_eq!(m.phase(), Phase::TakingOff);
    assert!(
        fleet_statuses(&a)
            .iter()
            .any(|s| s.phase == Phase::TakingOff),
        "{a:?}"
    );
}

#[test]
fn in_a_fleet_of_layers_a_return_in_the_climb_climbs_to_the_layer_and_lands_in_turn() {
    // The autopilot's return from a climb comes down at once at the launch point, onto a
    // drone climbing below; by setpoints from its layer, the drone lands in its turn.
    let mut m = in_fleet_of_two(2, 1);
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    assert_eq!(m.phase(), Phase::TakingOff);
    let a = m.handle(Event::Operator(OperatorCommand::Abort), 2.0);
    assert!(!has(&a, &Action::ReturnToLaunch), "{a:?}");
    assert_eq!(m.phase(), Phase::TakingOff, "the climb goes on");
    let a = m.handle(Event::TookOff { altitude_m: 25.0 }, 8.0);
    assert_eq!(m.phase(), Phase::ReturningBySetpoints);
    assert!(
        a.iter()
            .any(|a| matches!(a, Action::Goto { position, altitude_m, .. }
            if *position == Vec2::ZERO && *altitude_m == 25.0)),
        "{a:?}"
    );
    assert_eq!(m.return_reason(), Some("operator abort"));
    // The daemon shutting down in the climb does not leave the return for later: nobody
    // would fly it.
    let mut m = in_fleet_of_two(2, 1);
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    let a = m.handle(Event::Shutdown { hold: false }, 2.0);
    assert!(has(&a, &Action::ReturnToLaunch), "{a:?}");
    assert_eq!(m.phase(), Phase::Returning);
    // Alone, the autopilot's return is flown at once, as before.
    let mut alone = Mission::new(config(), true).unwrap();
    alone.handle(Event::LinkUp, 0.0);
    alone.handle(Event::Vehicle(on_ground()), 0.1);
    let a = alone.handle(Event::Operator(OperatorCommand::Abort), 2.0);
    assert!(has(&a, &Action::ReturnToLaunch), "{a:?}");
}

#[test]
fn a_take_off_waits_while_another_drone_lands_at_the_launch_point() {
    // Drone 2 comes down over the launch point; drone 1's slot has come (the top layer, no
    // stagger): it stays on the ground until drone 2 has landed.
    let other = |phase: Phase, altitude_m: f64, t: f64| {
        Event::Fleet(FleetMessage {
            from: 2,
            sent_s: t,
            news: FleetNews::Status(crate::fleet::MemberStatus {
                phase,
                position: Some(Vec2::new(3.0, 1.0)),
                battery_percent: Some(80.0),
                altitude_m: Some(altitude_m),
                target: None,
                cells_searched: 0,
                area: None,
            }),
        })
    };
    let mut m = in_fleet_of_two(1, 1);
    m.handle(Event::LinkUp, 0.0);
    m.handle(other(Phase::Landing, 12.0, 0.0), 0.0);
    let a = m.handle(Event::Vehicle(on_ground()), 0.1);
    assert_eq!(m.phase(), Phase::Preflight, "{a:?}");
    assert!(!a.iter().any(|a| matches!(a, Action::TakeOff { .. })));
    assert!(
        logs(&a)
            .iter()
            .any(|r| r.message.contains("take-off held: drone 2")),
        "{a:?}"
    );
    m.handle(other(Phase::Landing, 0.5, 4.0), 4.0);
    m.handle(Event::Vehicle(on_ground()), 4.1);
    assert_eq!(m.phase(), Phase::Preflight, "still coming down");
    m.handle(other(Phase::Landed, 0.0, 6.0), 6.0);
    let a = m.handle(Event::Vehicle(on_ground()), 6.1);
    assert_eq!(m.phase(), Phase::TakingOff, "{a:?}");
    assert!(
        logs(&a).iter().any(|r| r
            .message
            .contains("drone 2 has landed or moved away: taking off")),
        "{a:?}"
    );
}

// Detections that come while another is asked about.

fn two_wanted_patrolling() -> (Mission, f64) {
    let mut c = config();
    c.search.survivors = Survivors::Count(2);
    let mut m = Mission::new(c, true).unwrap();
    m.handle(Event::LinkUp, 0.0);
    m.handle(Event::Vehicle(on_ground()), 0.1);
    m.handle(Event::TookOff { altitude_m: 15.0 }, 10.0);
    (m, 10.0)
}

#[test]
fn a_detection_while_another_is_asked_about_is_queued_and_asked_next() {
    let (mut m, now) = two_wanted_patrolling();
    let now = fly(&mut m, now, 2);
    m.handle(candidate(25.0, -12.0), now);
    assert_eq!(m.confirming().map(|d| d.id), Some(1));
    // A second one elsewhere waits its turn: recorded, logged, not flown to.
    let a = m.handle(candidate(-50.0, 40.0), now + 1.0);
    assert_eq!(m.phase(), Phase::Confirming);
    assert_eq!(m.confirming().map(|d| d.id), Some(1));
    assert_eq!(m.detections()[1].state, DetectionState::Queued);
    assert!(goto(&a).is_none(), "{a:?}");
    assert!(
        logs(&a)
            .iter()
            .any(|r| r.message.contains("detection 2") && r.message.contains("queued, 1 waiting")),
        "{a:?}"
    );
    // It is in the record, so a crash does not lose it.
    assert!(a.iter().any(|a| matches!(a, Action::Persist(r)
        if r.detections.iter().any(|d| d.id == 2 && d.state == DetectionState::Queued))));
    // The same thing seen again, and the one asked about seen again: one question each.
    m.handle(candidate(-49.0, 41.0), now + 1.5);
    m.handle(candidate(26.0, -12.0), now + 1.6);
    assert_eq!(m.detections().len(), 2);
    // The first is rejected: the search resumes and the queued one is asked at once.
    let (answer, a) = ask(&mut m, 1, OperatorCommand::Reject(1), now + 3.0);
    assert_eq!(answer, Answer::Accepted);
    assert_eq!(m.phase(), Phase::Confirming);
    assert_eq!(m.confirming().map(|d| d.id), Some(2));
    assert_eq!(goto(&a), Some(Vec2::new(-50.0, 40.0)));
    // Confirmed, hovered over; the search goes on for the second survivor.
    ask(&mut m, 2, OperatorCommand::Confirm(2), now + 4.0);
    assert_eq!(m.phase(), Phase::Found);
}

#[test]
fn a_queued_detection_may_be_answered_by_id_and_one_during_a_hover_waits_for_it() {
    let (mut m, now) = two_wanted_patrolling();
    let now = fly(&mut m, now, 2);
    m.handle(candidate(25.0, -12.0), now);
    m.handle(candidate(-50.0, 40.0), now + 0.5);
    assert_eq!(m.detections()[1].state, DetectionState::Queued);
    // The operator saw it on the video already: rejected before its turn.
    let (answer, _) = ask(&mut m, 1, OperatorCommand::Reject(2), now + 1.0);
    assert_eq!(answer, Answer::Accepted);
    assert_eq!(m.confirming().map(|d| d.id), Some(1));
    assert_eq!(m.false_alarms(now + 1.0).len(), 1);
    // The first rejected too: nothing waits, the patrol goes on.
    ask(&mut m, 2, OperatorCommand::Reject(1), now + 2.0);
    assert_eq!(m.phase(), Phase::Patrol);
    assert!(m.confirming().is_none());

    // A detection during the hover over a confirmed survivor waits for the hover.
    let (mut m, now) = two_wanted_patrolling();
    let now = fly(&mut m, now, 2);
    m.handle(candidate(25.0, -12.0), now);
    ask(&mut m, 1, OperatorCommand::Confirm(1), now + 1.0);
    assert_eq!(m.phase(), Phase::Found);
    let a = m.handle(candidate(-50.0, 40.0), now + 2.0);
    assert_eq!(m.detections()[1].state, DetectionState::Queued, "{a:?}");
    let hover = config().search.found_hover_s;
    let a = run_until(&mut m, now + 1.0 + hover + 0.5);
    assert_eq!(m.confirming().map(|d| d.id), Some(2), "{a:?}");
    assert_eq!(m.phase(), Phase::Confirming);
}

#[test]
fn the_queue_is_bounded_and_a_full_one_says_so() {
    let (mut m, now) = two_wanted_patrolling();
    let now = fly(&mut m, now, 2);
    m.handle(candidate(0.0, 0.0), now);
    let mut refused = Vec::new();
    for k in 0..MAX_QUEUED + 3 {
        // Each 20 m from the others: no two the same thing.
        let x = -80.0 + 20.0 * (k % 8) as f64;
        let y = if k < 8 { 40.0 } else { -60.0 };
        let a = m.handle(candidate(x, y), now + 1.0 + k as f64 * 0.1);
        refused.extend(
            logs(&a)
                .into_iter()
                .filter(|r| r.level == Level::Warn && r.message.contains("queue is full"))
                .cloned(),
        );
    }
    let queued = m
        .detections()
        .iter()
        .filter(|d| d.state == DetectionState::Queued)
        .count();
    assert_eq!(queued, MAX_QUEUED);
    assert_eq!(refused.len(), 3, "never silently: {refused:?}");
    // A restart asks none of them again (the drone is elsewhere), but keeps them by id.
    let record = m.record(now + 5.0);
    let restored = Mission::restore(config(), true, record, ResumePolicy::Search).unwrap();
    assert!(
        restored
            .detections()
            .iter()
            .all(|d| d.state == DetectionState::Unconfirmed)
    );
    assert_eq!(restored.detections().len(), MAX_QUEUED + 1);
}

/// Flies a point-mass vehicle (the autopilot's position control, as in the simulator) to
/// the mission's targets for `seconds` from `now`, telling the mission where it is and, if
/// `tell_velocity`, how fast it goes; returns how far outside the 200 m square it went.
fn fly_point_mass(
    m: &mut Mission,
    vehicle: &mut crate::kinematics::PointMass,
    mut now: f64,
    seconds: f64,
    tell_velocity: bool,
) -> f64 {
    let mut outside: f64 = 0.0;
    for _ in 0..(seconds * 10.0) as usize {
        vehicle.step(m.target(), 0.1);
        now += 0.1;
        let p = vehicle.position;
        outside = outside.max((p.x.abs() - 100.0).max(p.y.abs() - 100.0));
        m.handle(Event::Vehicle(point_mass_view(vehicle, tell_velocity)), now);
    }
    outside
}

/// Where a point-mass vehicle is, as the mission hears it: with its velocity, or without.
fn point_mass_view(vehicle: &crate::kinematics::PointMass, tell_velocity: bool) -> VehicleView {
    let p = vehicle.position;
    VehicleView {
        velocity: if tell_velocity {
            vehicle.velocity
        } else {
            Vec2::ZERO
        },
        ..view(p.x, p.y)
    }
}

#[test]
fn a_report_behind_a_drone_at_speed_is_turned_to_from_a_stop_inside_the_area() {
    // Flying south-west at 11.3 m/s, 30 m from the west edge, when a report comes from the
    // north: a turn straight there keeps the westward momentum and swings out of the area.
    let outside = |tell_velocity: bool| {
        let (mut m, now) = patrolling();
        let at = Vec2::new(-70.0, -45.0);
        let mut vehicle = crate::kinematics::PointMass::new(at, 12.0, 2.5);
        vehicle.velocity = Vec2::new(-8.0, -8.0);
        m.handle(
            Event::Vehicle(point_mass_view(&vehicle, tell_velocity)),
            now,
        );
        let a = m.handle(Event::Sighting(sighting(-90.0, 90.0, 0.0, now)), now);
        assert_eq!(m.phase(), Phase::Dash, "{a:?}");
        let first = goto(&a).expect("a target");
        (
            fly_point_mass(&mut m, &mut vehicle, now, 25.0, tell_velocity),
            first,
        )
    };
    let (braked, first) = outside(true);
    // The first target is the stop straight ahead (128 / 5 = 25.6 m on), inside.
    let stop = Vec2::new(-70.0, -45.0) + Vec2::new(-1.0, -1.0) * (25.6 / 2f64.sqrt());
    assert!(first.distance(stop) < 0.1, "{first:?}");
    assert!(braked <= 0.0, "out by {braked:.1} m");
    // Not told the velocity, the mission turns at once, and the vehicle leaves the area.
    let (turned, _) = outside(false);
    assert!(turned > 2.0, "out by {turned:.1} m");
}

#[test]
fn a_stop_before_a_turn_is_never_set_outside_the_area() {
    // 10 m from the west edge at 11.3 m/s: the stop straight ahead would be 8 m beyond it.
    let (mut m, now) = patrolling();
    let at = Vec2::new(-90.0, -45.0);
    let mut vehicle = crate::kinematics::PointMass::new(at, 12.0, 2.5);
    vehicle.velocity = Vec2::new(-8.0, -8.0);
    m.handle(Event::Vehicle(point_mass_view(&vehicle, true)), now);
    let a = m.handle(Event::Sighting(sighting(-90.0, 90.0, 0.0, now)), now);
    for t in a.iter().filter_map(|a| match a {
        Action::Goto { position, .. } => Some(*position),
        _ => None,
    }) {
        assert!(t.x >= -100.0 && t.y >= -100.0, "a target outside: {t:?}");
    }
    assert!(m.target().is_some_and(|t| t.x >= -100.0), "{a:?}");
}

#[test]
fn a_drone_a_little_outside_at_speed_is_not_stopped_where_it_is() {
    // 0.2 m beyond the west edge (within a turn's tolerance), flying on out at 11.3 m/s: no
    // point ahead is inside, and the stop must not be the drone's own position.
    let (mut m, now) = patrolling();
    let mut vehicle = crate::kinematics::PointMass::new(Vec2::new(-100.2, -45.0), 12.0, 2.5);
    vehicle.velocity = Vec2::new(-8.0, -8.0);
    m.handle(Event::Vehicle(point_mass_view(&vehicle, true)), now);
    let a = m.handle(Event::Sighting(sighting(-90.0, 90.0, 0.0, now)), now);
    let targets: Vec<Vec2> = a
        .iter()
        .filter_map(|a| match a {
            Action::Goto { position, .. } => Some(*position),
            _ => None,
        })
        .collect();
    assert!(!targets.is_empty(), "{a:?}");
    for t in targets {
        assert!(t.x >= -100.0 && t.y >= -100.0, "a target outside: {t:?}");
    }
}
