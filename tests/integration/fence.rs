//! The autopilot's geofence over the mission protocol, end to end on real UDP: a pymavlink
//! ground station uploads to `sarpilot vehicle-sim` as QGroundControl does, and the daemon's
//! client reads it back and notices when it changes.

use crate::common::daemon::VehicleSim;
use crate::common::near_home;
use sarpilot::geo::LatLon;
use sarpilot::vehicle::fence::FenceItem;
use sarpilot::vehicle::{FenceConfig, FenceWatcher, LinkConfig, VehicleLink, read_fence_with};
use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::Duration;

pub(crate) const VERTEX_INCLUSION: u16 = 5001;
pub(crate) const VERTEX_EXCLUSION: u16 = 5002;
pub(crate) const CIRCLE_EXCLUSION: u16 = 5004;

/// What the ground station uploads: (command, param1, point).
pub(crate) type Plan = Vec<(u16, f32, LatLon)>;

/// An L-shaped river bank (six vertices), a mast's square (four) and a landing site's circle.
fn l_shaped_fence(shift_east_m: f64) -> Plan {
    let l = [
        (-200.0, -200.0),
        (200.0, -200.0),
        (200.0, -50.0),
        (-50.0, -50.0),
        (-50.0, 250.0),
        (-200.0, 250.0),
    ];
    let mast = [
        (60.0, -150.0),
        (100.0, -150.0),
        (100.0, -110.0),
        (60.0, -110.0),
    ];
    let mut plan: Plan = l
        .iter()
        .map(|&(e, n)| (VERTEX_INCLUSION, 6.0, near_home(e + shift_east_m, n)))
        .collect();
    plan.extend(
        mast.iter()
            .map(|&(e, n)| (VERTEX_EXCLUSION, 4.0, near_home(e, n))),
    );
    plan.push((CIRCLE_EXCLUSION, 30.0, near_home(-125.0, 150.0)));
    plan
}

/// The items the autopilot should give back: the plan at the 1e-7 degree of MISSION_ITEM_INT.
fn expected(plan: &Plan) -> Vec<FenceItem> {
    let e7 = |deg: f64| (deg * 1e7).round() * 1e-7;
    plan.iter()
        .map(|&(command, param1, p)| {
            let point = LatLon {
                lat_deg: e7(p.lat_deg),
                lon_deg: e7(p.lon_deg),
            };
            match command {
                CIRCLE_EXCLUSION => FenceItem::Circle {
                    inclusion: false,
                    centre: point,
                    radius_m: f64::from(param1),
                },
                _ => FenceItem::Vertex {
                    inclusion: command == VERTEX_INCLUSION,
                    vertex_count: param1 as u16,
                    point,
                },
            }
        })
        .collect()
}

fn same_items(got: &[FenceItem], want: &[FenceItem]) -> bool {
    let close = |a: LatLon, b: LatLon| {
        (a.lat_deg - b.lat_deg).abs() < 1e-9 && (a.lon_deg - b.lon_deg).abs() < 1e-9
    };
    got.len() == want.len()
        && got.iter().zip(want).all(|pair| match pair {
            (
                FenceItem::Vertex {
                    inclusion: a,
                    vertex_count: n,
                    point: p,
                },
                FenceItem::Vertex {
                    inclusion: b,
                    vertex_count: m,
                    point: q,
                },
            ) => a == b && n == m && close(*p, *q),
            (
                FenceItem::Circle {
                    inclusion: a,
                    centre: p,
                    radius_m: r,
                },
                FenceItem::Circle {
                    inclusion: b,
                    centre: q,
                    radius_m: s,
                },
            ) => a == b && r == s && close(*p, *q),
            _ => false,
        })
}

/// Uploads `plan` from a pymavlink ground station on the telemetry port.
pub(crate) async fn upload(port: u16, plan: &Plan) -> Value {
    let items: Vec<Value> = plan
        .iter()
        .map(|&(c, p, at)| serde_json::json!([c, p, at.lat_deg, at.lon_deg]))
        .collect();
    let script = format!(
        "{}/tests/interop/fence_ground_station.py",
        env!("CARGO_MANIFEST_DIR")
    );
    let items = Value::Array(items).to_string();
    tokio::task::spawn_blocking(move || {
        let out = Command::new("python3")
            .args([script, port.to_string(), items])
            .stderr(Stdio::piped())
            .output()
            .expect("python3 runs (bash .ci/setup installs pymavlink)");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice::<Value>(&out.stdout).expect("the script prints JSON")
    })
    .await
    .expect("the ground station ran")
}

/// Upload, read back, change in flight, refusal: one simulated autopilot of each flavour.
async fn fence_round_trip(flavour: &str) {
    let telemetry_port = crate::common::free_udp_port();
    let telemetry = format!("udpin:127.0.0.1:{telemetry_port}");
    let sim = VehicleSim::start(flavour, &["--telemetry", &telemetry]);
    let link = VehicleLink::start(LinkConfig::new(format!("udpout:127.0.0.1:{}", sim.port)));
    link.wait_for(Duration::from_secs(10), |s| s.system_id.is_some())
        .await
        .expect("the simulated autopilot's heartbeat");
    let px4 = flavour == "px4";

    let first = l_shaped_fence(0.0);
    let acked = upload(telemetry_port, &first).await;
    assert_eq!(acked["ack"], 0, "MAV_MISSION_ACCEPTED: {acked}");
    // PX4 asks with MISSION_REQUEST until it hears MISSION_ITEM_INT; ArduPilot always does.
    let requests = acked["requests"].as_array().unwrap();
    assert_eq!(requests.len(), first.len(), "{acked}");
    assert_eq!(requests[0][0], "MISSION_REQUEST");
    let later = if px4 {
        "MISSION_REQUEST_INT"
    } else {
        "MISSION_REQUEST"
    };
    assert_eq!(requests[1][0], later, "{acked}");

    let config = FenceConfig::default();
    let fence = read_fence_with(&link, &config)
        .await
        .expect("the fence reads");
    assert!(
        same_items(&fence.items, &expected(&first)),
        "{:?}",
        fence.items
    );
    let opaque_id = acked["opaque_id"].as_u64();
    if px4 {
        assert!(fence.plan_id.is_some(), "PX4 gives a plan id");
        if opaque_id.is_some() {
            assert_eq!(fence.plan_id.map(u64::from), opaque_id, "MISSION_ACK's");
        }
    } else {
        assert_eq!(fence.plan_id, None, "ArduPilot has no plan ids");
    }

    // A fence changed in flight: the same items with the L moved 40 m east (so the count
    // alone says nothing), seen within the 10 s the mission allows.
    let mut watcher = FenceWatcher::start(link.clone(), config);
    let initial = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            if let Some(fence) = watcher.latest() {
                return fence;
            }
            watcher.changed().await;
        }
    })
    .await
    .expect("the watcher's first read");
    assert!(same_items(&initial.items, &expected(&first)));
    let moved = l_shaped_fence(40.0);
    assert_eq!(upload(telemetry_port, &moved).await["ack"], 0);
    let seen = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            if let Some(fence) = watcher.changed().await
                && same_items(&fence.items, &expected(&moved))
            {
                return fence;
            }
        }
    })
    .await
    .expect("the changed fence seen within 10 s");
    assert_eq!(seen.plan_id.is_some(), px4);

    // A polygon of two vertices is refused as the autopilot refuses it, and the fence stays.
    let bad: Plan = vec![
        (VERTEX_EXCLUSION, 2.0, near_home(0.0, 0.0)),
        (VERTEX_EXCLUSION, 2.0, near_home(10.0, 0.0)),
    ];
    let refused = upload(telemetry_port, &bad).await;
    assert_eq!(refused["ack"], 1, "MAV_MISSION_ERROR: {refused}");
    let asked = refused["requests"].as_array().unwrap().len();
    let texts = refused["texts"].to_string();
    if px4 {
        assert_eq!(asked, 1, "PX4 refuses at the first vertex: {refused}");
    } else {
        assert_eq!(asked, 2, "ArduPilot validates the whole fence: {refused}");
        assert!(texts.contains("Invalid vertex count (2)"), "{texts}");
    }
    let kept = read_fence_with(&link, &config)
        .await
        .expect("the fence reads");
    assert!(
        same_items(&kept.items, &expected(&moved)),
        "{:?}",
        kept.items
    );
    drop(sim);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_fence_uploaded_by_a_ground_station_is_read_back_and_its_change_seen() {
    fence_round_trip("px4").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_fence_uploaded_by_a_ground_station_is_read_back_and_its_change_seen() {
    fence_round_trip("ardupilot").await;
}
