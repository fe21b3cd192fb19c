use super::*;
use crate::report::to_e7;

const NOW_US: u64 = 1_800_000_000_000_000;
const HOME: LatLon = LatLon {
    lat_deg: 47.397_742,
    lon_deg: 8.545_594,
};

fn frame() -> MissionFrame {
    MissionFrame::new(HOME, Vec2::ZERO)
}

/// A 600 m square around home.
fn validator() -> Validator {
    let area = Area::rectangle(Vec2::new(-300.0, -300.0), 600.0, 600.0).expect("valid area");
    Validator::new(ValidationConfig::default(), area)
}

/// A valid report of a survivor `east`, `north` metres from home.
fn report_at(east: f64, north: f64) -> ObserverReport {
    let at = frame().to_global(Vec2::new(east, north));
    ObserverReport {
        time_usec: NOW_US - 2_000_000,
        observer_id: 7,
        sequence: 1,
        lat_e7: to_e7(at.lat_deg).expect("in range"),
        lon_e7: to_e7(at.lon_deg).expect("in range"),
        heading_deg: 90.0,
        speed_mps: f32::NAN,
        position_sigma_m: f32::NAN,
        heading_sigma_deg: f32::NAN,
    }
}

#[test]
fn a_valid_report_is_placed_in_the_mission_frame() {
    let mut v = validator();
    let mut report = report_at(120.0, -40.0);
    report.speed_mps = 0.6;
    let accepted = v
        .check_report(&report, Some(&frame()), NOW_US)
        .expect("valid report");
    assert!(accepted.position.distance(Vec2::new(120.0, -40.0)) < 0.05);
    assert!((accepted.age_s - 2.0).abs() < 1e-6);
    assert_eq!(accepted.heading_deg, 90.0);
    assert_eq!(accepted.speed_mps, Some(f64::from(0.6f32)));
    assert_eq!(accepted.position_sigma_m, None);
}

#[test]
fn reports_are_placed_from_home_whatever_the_ekf_origin() {
    // The mission's frame is home's: an EKF origin elsewhere moves setpoints, not reports.
    let mut v = validator();
    let shifted = MissionFrame::new(HOME, Vec2::new(10.0, -5.0));
    let accepted = v
        .check_report(&report_at(50.0, 50.0), Some(&shifted), NOW_US)
        .expect("valid report");
    assert!(accepted.position.distance(Vec2::new(50.0, 50.0)) < 0.05);
    let [north, east, _] = shifted.mission_to_local(accepted.position, 20.0);
    assert!((north - 45.0).abs() < 0.05 && (east - 60.0).abs() < 0.05);
}

#[test]
fn bad_reports_are_rejected_with_their_reason() {
    type Edit = fn(&mut ObserverReport);
    let cases: &[(&str, Edit, &str)] = &[
        ("NaN heading", |r| r.heading_deg = f32::NAN, "not-finite"),
        (
            "infinite heading",
            |r| r.heading_deg = f32::INFINITY,
            "not-finite",
        ),
        (
            "heading 360",
            |r| r.heading_deg = 360.0,
            "heading-out-of-range",
        ),
        (
            "negative heading",
            |r| r.heading_deg = -1.0,
            "heading-out-of-range",
        ),
        (
            "infinite speed",
            |r| r.speed_mps = f32::INFINITY,
            "not-finite",
        ),
        (
            "negative speed",
            |r| r.speed_mps = -0.5,
            "value-out-of-range",
        ),
        (
            "speed of a car",
            |r| r.speed_mps = 30.0,
            "value-out-of-range",
        ),
        (
            "negative position sigma",
            |r| r.position_sigma_m = -3.0,
            "value-out-of-range",
        ),
        (
            "heading sigma 400",
            |r| r.heading_sigma_deg = 400.0,
            "value-out-of-range",
        ),
        (
            "latitude 91",
            |r| r.lat_e7 = 910_000_000,
            "coordinate-out-of-range",
        ),
        (
            "latitude i32::MIN",
            |r| r.lat_e7 = i32::MIN,
            "coordinate-out-of-range",
        ),
        (
            "longitude 181",
            |r| r.lon_e7 = 1_810_000_000,
            "coordinate-out-of-range",
        ),
        (
            "other side of the world",
            |r| r.lon_e7 = -r.lon_e7,
            "outside-area",
        ),
        (
            "1 km north",
            |r| *r = report_at(0.0, 1000.0),
            "outside-area",
        ),
        (
            "10 s in the future",
            |r| r.time_usec = NOW_US + 10_000_000,
            "in-future",
        ),
        (
            "an hour old",
            |r| r.time_usec = NOW_US - 3_600_000_000,
            "too-old",
        ),
        ("time zero", |r| r.time_usec = 0, "too-old"),
        ("time u64::MAX", |r| r.time_usec = u64::MAX, "in-future"),
    ];
    for (what, edit, kind) in cases {
        let mut v = validator();
        let mut report = report_at(10.0, 10.0);
        edit(&mut report);
        let rejection = v
            .check_report(&report, Some(&frame()), NOW_US)
            .expect_err(what);
        assert_eq!(rejection.kind(), *kind, "{what}: {rejection}");
        assert!(!rejection.to_string().is_empty());
    }
}

#[test]
fn a_report_just_inside_the_margin_passes_and_just_outside_fails() {
    let margin = ValidationConfig::default().area_margin_m;
    let mut v = validator();
    let near = v
        .check_report(
            &report_at(300.0 + margin - 1.0, 0.0),
            Some(&frame()),
            NOW_US,
        )
        .expect("inside the margin");
    // Taken to the area's edge, where the planner accepts it: what the ground is told was
    // accepted is searched.
    assert!(
        (near.position.x - 300.0).abs() < 1e-9,
        "{:?}",
        near.position
    );
    let grid = v.area().grid(18.0, 0.0).expect("grid");
    let mut planner = crate::planner::StrategyKind::WeightBased.build(grid, &[]);
    let sighting = crate::planner::Sighting {
        position: near.position,
        heading_deg: 90.0,
        time_s: 0.0,
        speed_mps: None,
        position_sigma_m: None,
        heading_sigma_deg: None,
    };
    let ctx = crate::planner::Context {
        now_s: 0.0,
        uav: Vec2::ZERO,
        cruise_speed_mps: 12.0,
    };
    assert!(planner.on_sighting(&sighting, &ctx).is_ok());
    let mut v = validator();
    let far = v.check_report(
        &report_at(300.0 + margin + 1.0, 0.0),
        Some(&frame()),
        NOW_US,
    );
    assert_eq!(far.map_err(|r| r.kind()), Err("outside-area"));
}

#[test]
fn without_home_a_report_cannot_be_placed() {
    let mut v = validator();
    let rejection = v
        .check_report(&report_at(0.0, 0.0), None, NOW_US)
        .expect_err("no home");
    assert_eq!(rejection, Rejection::NoHome);
    assert!(rejection.is_temporary());
}

#[test]
fn sequences_must_increase_per_observer() {
    let mut v = validator();
    let first = report_at(0.0, 0.0);
    assert!(v.check_report(&first, Some(&frame()), NOW_US).is_ok());
    let later = NOW_US + 5_000_000;
    let replay = v.check_report(&first, Some(&frame()), later);
    assert_eq!(replay.map_err(|r| r.kind()), Err("sequence-replayed"));
    // Another observer has its own sequence.
    let mut other = first;
    other.observer_id = 8;
    assert!(v.check_report(&other, Some(&frame()), later).is_ok());
    let mut next = first;
    next.sequence = 2;
    assert!(v.check_report(&next, Some(&frame()), later).is_ok());
}

#[test]
fn observers_are_rate_limited_and_a_rejected_report_can_come_again() {
    let mut v = validator();
    let mut report = report_at(0.0, 0.0);
    assert!(v.check_report(&report, Some(&frame()), NOW_US).is_ok());
    report.sequence = 2;
    let soon = v.check_report(&report, Some(&frame()), NOW_US + 200_000);
    assert_eq!(soon.map_err(|r| r.kind()), Err("rate-limited"));
    // The rate-limited report was not recorded: the same sequence passes a second later.
    assert!(
        v.check_report(&report, Some(&frame()), NOW_US + 1_200_000)
            .is_ok()
    );
}

#[test]
fn a_flood_of_observer_ids_neither_grows_the_table_nor_locks_out_a_new_observer() {
    let mut v = validator();
    let limit = v.config().max_senders;
    let mut real = report_at(0.0, 0.0);
    real.observer_id = 7;
    assert!(v.check_report(&real, Some(&frame()), NOW_US).is_ok());
    for id in 1_000..1_000 + 4 * limit as u32 {
        let mut report = report_at(0.0, 0.0);
        report.observer_id = id;
        assert!(v.check_report(&report, Some(&frame()), NOW_US + 1).is_ok());
        assert!(v.senders() <= limit);
    }
    // A new observer, during the flood, is heard.
    let mut new = report_at(0.0, 0.0);
    new.observer_id = u32::MAX;
    let heard = v.check_report(&new, Some(&frame()), NOW_US + 2);
    assert!(heard.is_ok(), "{heard:?}");
    assert_eq!(v.senders(), limit);
}

#[test]
fn an_observer_that_sent_sequence_u32_max_is_not_locked_out_for_good() {
    let mut v = validator();
    let mut report = report_at(0.0, 0.0);
    report.sequence = u32::MAX;
    assert!(v.check_report(&report, Some(&frame()), NOW_US).is_ok());
    report.sequence = 1;
    report.time_usec = NOW_US + 9_000_000;
    let locked = v.check_report(&report, Some(&frame()), NOW_US + 10_000_000);
    assert_eq!(locked.map_err(|r| r.kind()), Err("sequence-replayed"));
    // Silent past the age window: forgotten, and its next report counts again.
    let later = NOW_US + ((v.config().max_age_s + v.config().max_future_s + 1.0) * 1e6) as u64;
    report.time_usec = later - 1_000_000;
    let again = v.check_report(&report, Some(&frame()), later);
    assert!(again.is_ok(), "{again:?}");
}

#[test]
fn detections_are_checked_for_confidence_and_place() {
    let mut v = validator();
    let at = frame().to_global(Vec2::new(30.0, 40.0));
    let mut detection = Detection {
        time_usec: NOW_US,
        detector_id: 1,
        sequence: 1,
        lat_e7: to_e7(at.lat_deg).expect("in range"),
        lon_e7: to_e7(at.lon_deg).expect("in range"),
        confidence: 0.9,
        reserved: 0,
    };
    let position = v
        .check_detection(&detection, Some(&frame()), NOW_US)
        .expect("valid detection");
    assert!(position.distance(Vec2::new(30.0, 40.0)) < 0.05);
    detection.sequence = 2;
    for (confidence, kind) in [
        (0.2, "low-confidence"),
        (f32::NAN, "not-finite"),
        (1.5, "value-out-of-range"),
    ] {
        detection.confidence = confidence;
        let rejection = v.check_detection(&detection, Some(&frame()), NOW_US + 2_000_000);
        assert_eq!(rejection.map_err(|r| r.kind()), Err(kind));
    }
}

#[test]
fn a_turned_area_is_checked_and_clamped_in_its_own_frame() {
    // A 600 m square whose columns run north-east from its corner 300 m south of home.
    let area = crate::planner::Grid::oriented(Vec2::new(0.0, -300.0), 45.0, 600.0, 600.0, 18.0)
        .expect("grid");
    let corners = [(0.0, 0.0), (600.0, 0.0), (600.0, 600.0), (0.0, 600.0)]
        .map(|(x, y)| area.from_grid_frame(Vec2::new(x, y)));
    let polygon = Area::new(corners.to_vec(), Vec::new(), None).expect("turned square");
    let mut v = Validator::new(ValidationConfig::default(), polygon);
    let mut check = |grid_x: f64, grid_y: f64, sequence: u32| {
        let p = area.from_grid_frame(Vec2::new(grid_x, grid_y));
        let mut report = report_at(p.x, p.y);
        report.sequence = sequence;
        report.time_usec = NOW_US - 2_000_000 + u64::from(sequence) * 1_000_000;
        v.check_report(
            &report,
            Some(&frame()),
            NOW_US + u64::from(sequence) * 1_000_000,
        )
    };
    // Inside the turned square, far outside the unturned one.
    let inside = check(100.0, 590.0, 1).expect("inside the turned area");
    assert!(
        inside
            .position
            .distance(area.from_grid_frame(Vec2::new(100.0, 590.0)))
            < 0.05
    );
    // 50 m past its far edge: taken to the edge.
    let near = check(300.0, 650.0, 2).expect("within the margin");
    assert!(
        near.position
            .distance(area.from_grid_frame(Vec2::new(300.0, 600.0)))
            < 0.05
    );
    // Inside the unturned square, 424 m outside the turned one.
    let outside = area.to_grid_frame(Vec2::new(600.0, -300.0));
    assert!(matches!(
        check(outside.x, outside.y, 3),
        Err(Rejection::OutsideArea { distance_m, .. }) if (distance_m - 424.26).abs() < 0.1
    ));
}
