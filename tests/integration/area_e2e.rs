//! The search area from the autopilot's geofence, end to end: a pymavlink ground station
//! uploads an L-shaped area with a no-fly circle to `sarpilot vehicle-sim` as QGroundControl
//! does, the daemon (`area = "fence"`) reads it and flies the whole mission inside it, and the
//! simulated autopilot's own flight track shows where the drone really went. A fence changed
//! in flight is flown within 10 s; a fence the daemon cannot fly is refused and the last good
//! one kept.

use crate::common::daemon::{Daemon, VehicleSim};
use crate::common::near_home;
use crate::common::track::{TrackPoint, read_track};
use crate::fence::{CIRCLE_EXCLUSION, Plan, VERTEX_INCLUSION, upload};
use sarpilot::geo::Vec2;
use std::time::{Duration, Instant};

/// The L (east, north of home, metres): a 180 m square less its north-east quadrant.
const L: [(f64, f64); 6] = [
    (-60.0, -60.0),
    (120.0, -60.0),
    (120.0, 30.0),
    (30.0, 30.0),
    (30.0, 120.0),
    (-60.0, 120.0),
];
/// A mast in the north arm, between the survivor and home.
const MAST: (f64, f64) = (-20.0, 70.0);
const MAST_RADIUS_M: f64 = 15.0;
/// The daemon's default margin around a no-fly zone.
const NO_FLY_MARGIN_M: f64 = 10.0;
/// Where the survivor is reported: in the north arm, the mast on the straight way home.
const SURVIVOR: (f64, f64) = (-40.0, 100.0);

fn fence_plan(l: &[(f64, f64)], mast: Option<(f64, f64)>) -> Plan {
    let mut plan: Plan = l
        .iter()
        .map(|&(e, n)| (VERTEX_INCLUSION, l.len() as f32, near_home(e, n)))
        .collect();
    if let Some((e, n)) = mast {
        plan.push((CIRCLE_EXCLUSION, MAST_RADIUS_M as f32, near_home(e, n)));
    }
    plan
}

/// The daemon's search over the fence; the rectangle keys only place the virtual survivor.
fn sections() -> String {
    format!(
        r#"
[search]
area = "fence"
origin_m = [-60.0, -60.0]
width_m = 180.0
height_m = 180.0
cell_m = 18.0
altitude_m = 10.0
acceptance_radius_m = 3.0
found_hover_s = 1.0

[virtual_survivor]
start_m = [{}, {}]
heading_deg = 0.0
speed_mps = 0.0
report_at_s = 4.0
"#,
        SURVIVOR.0, SURVIVOR.1
    )
}

/// Distance from `p` to the polygon's boundary, negative inside (even-odd rule).
fn signed_distance(polygon: &[(f64, f64)], p: Vec2) -> f64 {
    let mut inside = false;
    let mut nearest = f64::INFINITY;
    for i in 0..polygon.len() {
        let a = Vec2::new(polygon[i].0, polygon[i].1);
        let (e, n) = polygon[(i + 1) % polygon.len()];
        let b = Vec2::new(e, n);
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            inside = !inside;
        }
        let ab = b - a;
        let dot = |u: Vec2, v: Vec2| u.x * v.x + u.y * v.y;
        let t = (dot(p - a, ab) / dot(ab, ab)).clamp(0.0, 1.0);
        nearest = nearest.min(p.distance(a + ab * t));
    }
    if inside { -nearest } else { nearest }
}

/// A whole mission over the fence: take-off, lanes, the dash to a report, the search and the
/// flight home, every airborne point of the autopilot's track inside the L (its position
/// control overshoots a corner by a metre or two) and clear of the mast's zone by at least
/// half the margin (the legs keep the margin; a turn may eat into it, never through it).
fn a_mission_over_the_fence(flavour: &str) {
    let telemetry_port = crate::common::free_udp_port();
    let telemetry = format!("udpin:127.0.0.1:{telemetry_port}");
    let dir = std::env::temp_dir().join(format!("sarpilot-area-{flavour}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let track = dir.join("track.csv");
    let sim = VehicleSim::start(
        flavour,
        &[
            "--telemetry",
            &telemetry,
            "--track",
            track.to_str().unwrap(),
        ],
    );
    let runtime = tokio::runtime::Runtime::new().unwrap();
    let acked = runtime.block_on(upload(telemetry_port, &fence_plan(&L, Some(MAST))));
    assert_eq!(acked["ack"], 0, "MAV_MISSION_ACCEPTED: {acked}");

    let daemon = Daemon::new(&format!("area-{flavour}"), &sim, &sections());
    let log = daemon.run(Duration::from_secs(150));
    for needle in [
        "search area from the fence: 0.02 km2, 1 no-fly zones",
        "report accepted",
        "survivor found at",
        "-> landed: on the ground and disarmed",
    ] {
        assert!(log.contains(needle), "never logged {needle:?}:\n{log}");
    }
    let points = read_track(&track);
    let airborne: Vec<&TrackPoint> = points.iter().filter(|p| p.up_m > 1.0).collect();
    assert!(airborne.len() > 100, "{} airborne points", airborne.len());
    let mast = Vec2::new(MAST.0, MAST.1);
    let mut closest = f64::INFINITY;
    let mut farthest_out = f64::NEG_INFINITY;
    for p in &airborne {
        let outside = signed_distance(&L, p.at());
        farthest_out = farthest_out.max(outside);
        assert!(
            outside < 2.0,
            "at {:.1} s the drone was {outside:.1} m outside the area at {:?}:\n{log}",
            p.time_s,
            p.at()
        );
        let clear = p.at().distance(mast) - MAST_RADIUS_M;
        closest = closest.min(clear);
        assert!(
            clear > NO_FLY_MARGIN_M / 2.0,
            "at {:.1} s the drone was {clear:.1} m from the mast's zone at {:?}:\n{log}",
            p.time_s,
            p.at()
        );
    }
    eprintln!(
        "{flavour}: closest to the mast's zone {closest:.1} m (margin {NO_FLY_MARGIN_M} m); nearest the fence {:.1} m {}",
        farthest_out.abs(),
        if farthest_out > 0.0 {
            "outside"
        } else {
            "inside"
        }
    );
    // The straight way home from the survivor crosses the mast: it was flown around.
    assert!(
        log.contains("around the no-fly zones"),
        "the return did not go around the mast:\n{log}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn px4_flies_the_whole_mission_inside_the_fence_and_around_its_no_fly_zone() {
    a_mission_over_the_fence("px4");
}

#[test]
fn ardupilot_flies_the_whole_mission_inside_the_fence_and_around_its_no_fly_zone() {
    a_mission_over_the_fence("ardupilot");
}

/// Waits until the daemon's log holds `needle` `count` times, for at most `within`.
fn wait_for_count(daemon: &Daemon, needle: &str, count: usize, within: Duration) -> Duration {
    let start = Instant::now();
    while daemon.log().matches(needle).count() < count {
        assert!(
            start.elapsed() < within,
            "{needle:?} not logged {count} times within {within:?}:\n{}",
            daemon.log()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    start.elapsed()
}

/// In flight, the ground station moves the fence: the daemon flies the new one within 10 s.
/// Then it uploads a fence the autopilot accepts but the daemon cannot fly (home in a no-fly
/// zone): refused, said, and the last good area kept.
#[test]
fn a_fence_changed_in_flight_is_flown_within_10_s_and_a_bad_one_refused() {
    let telemetry_port = crate::common::free_udp_port();
    let telemetry = format!("udpin:127.0.0.1:{telemetry_port}");
    let sim = VehicleSim::start("px4", &["--telemetry", &telemetry]);
    let runtime = tokio::runtime::Runtime::new().unwrap();
    assert_eq!(
        runtime.block_on(upload(telemetry_port, &fence_plan(&L, None)))["ack"],
        0
    );
    let daemon = Daemon::new(
        "area-change",
        &sim,
        &sections().replace("report_at_s = 4.0", "visible = false"),
    );
    let mut child = crate::common::daemon::Running(daemon.spawn());
    daemon.wait_for_log("phase taking-off -> patrol");
    wait_for_count(
        &daemon,
        "search area from the fence",
        1,
        Duration::from_secs(5),
    );

    // The L's east arm cut short by 45 m. The area may have been taken again already (home
    // set at take-off moves the frame): what counts is one more replanning after the upload.
    let replanned_before = daemon.log().matches("; replanning").count();
    let uploaded_at = Instant::now();
    let mut shorter = L;
    shorter[1].0 = 75.0;
    shorter[2].0 = 75.0;
    assert_eq!(
        runtime.block_on(upload(telemetry_port, &fence_plan(&shorter, None)))["ack"],
        0
    );
    wait_for_count(
        &daemon,
        "; replanning",
        replanned_before + 1,
        Duration::from_secs(10),
    );
    eprintln!(
        "the changed fence was flown {:?} after its upload began",
        uploaded_at.elapsed()
    );
    // The latest area's cells: 45 m by 90 m fewer than the L's 80 (about 2.5 by 5 of 18 m).
    let log = daemon.log();
    let cells = log
        .rsplit("AREA_CELLS=")
        .next()
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse::<usize>().ok());
    assert!(
        cells.is_some_and(|n| (60..80).contains(&n)),
        "the shorter area's cells: {cells:?}\n{log}"
    );

    // Home under a no-fly circle: the autopilot takes it, the daemon does not.
    let mut bad = fence_plan(&shorter, None);
    bad.push((CIRCLE_EXCLUSION, 20.0, near_home(0.0, 0.0)));
    assert_eq!(runtime.block_on(upload(telemetry_port, &bad))["ack"], 0);
    wait_for_count(
        &daemon,
        "area from the fence refused",
        1,
        Duration::from_secs(10),
    );
    let log = daemon.log();
    assert!(log.contains("home"), "the refusal names its reason:\n{log}");
    assert_eq!(
        log.matches("; replanning").count(),
        replanned_before + 1,
        "the refused fence was not flown:\n{log}"
    );
    // Still searching the last good area.
    assert!(
        daemon
            .record()
            .is_some_and(|r| r["phase"].as_str() == Some("patrol")),
        "{log}"
    );
    let _ = child.0.kill();
}
