//! A detection is a question for the operator, end to end: `sarpilot run` over vehicle-sim,
//! a detection published over iceoryx2 as a detector would, MAVProxy with the package's
//! module on the drone's radio link answering it (or nobody answering), and the commands the
//! mission cannot act on refused with their reason.

use crate::common::daemon::{Daemon, Running, SMALL_AREA, VehicleSim, wait_with_timeout};
use crate::common::mavproxy::Console;
use std::time::{Duration, Instant};

/// A detector's placed detections, once the daemon listens (its status arrives).
struct Detector {
    /// The iceoryx2 node the publisher lives on, kept for as long as it.
    _node: Box<dyn std::any::Any>,
    sender: sarpilot::ipc::Sender<sarpilot::report::Detection>,
}

impl Detector {
    fn open(daemon: &Daemon) -> Self {
        let node = sarpilot::ipc::node(&daemon.ipc_directory).expect("node");
        let status =
            sarpilot::ipc::status_subscriber(&node, &daemon.ipc_root).expect("status subscriber");
        let sender = sarpilot::ipc::Sender::<sarpilot::report::Detection>::open(
            &node,
            &daemon.ipc_root,
            "detections",
        )
        .expect("detections publisher");
        let deadline = Instant::now() + Duration::from_secs(20);
        while !matches!(status.receive(), Ok(Some(_))) {
            assert!(Instant::now() < deadline, "no status from the daemon");
            std::thread::sleep(Duration::from_millis(50));
        }
        Self {
            _node: Box::new(node),
            sender,
        }
    }

    /// A detection of `detector` at (east, north) metres from home.
    fn send(&self, detector: u32, east: f64, north: f64) {
        let at = crate::common::near_home(east, north);
        let detection = sarpilot::report::Detection {
            time_usec: sarpilot::clock::utc_now_us(),
            detector_id: detector,
            sequence: 1,
            lat_e7: sarpilot::report::to_e7(at.lat_deg).expect("lat"),
            lon_e7: sarpilot::report::to_e7(at.lon_deg).expect("lon"),
            confidence: 0.9,
            reserved: 0,
        };
        assert_eq!(self.sender.send(detection).expect("sent"), 1);
    }
}

fn phase(daemon: &Daemon) -> Option<String> {
    daemon
        .record()
        .and_then(|r| r["phase"].as_str().map(str::to_string))
}

fn wait_for_phase_in(daemon: &Daemon, phases: &[&str]) -> serde_json::Value {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Some(record) = daemon.record()
            && record["phase"]
                .as_str()
                .is_some_and(|p| phases.contains(&p))
        {
            return record;
        }
        assert!(
            Instant::now() < deadline,
            "never reached {phases:?}; log:\n{}",
            daemon.log()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_false_alarm_rejected_through_mavproxy_is_dropped_and_the_search_finds_the_survivor() {
    let sim = VehicleSim::start("px4", &[]);
    let ground_port = crate::common::free_udp_port();
    // A survivor halfway up the patrol, seen by the virtual camera when flown over (after the
    // ground station has started and the false alarm is answered); no observer reports them.
    let daemon = Daemon::new(
        "detection-reject",
        &sim,
        &format!(
            "{SMALL_AREA}\n[ground]\nurl = \"udpin:127.0.0.1:{ground_port}\"\n\n\
             [virtual_survivor]\nstart_m = [45.0, 9.0]\nheading_deg = 0.0\nspeed_mps = 0.0\n"
        ),
    );
    let _running = Running(daemon.spawn());
    daemon.wait_for_phase("patrol");
    let (mut console, _mavproxy) = Console::start(
        ground_port,
        &daemon.dir.join("mavproxy"),
        "module load sarpilot",
    );
    let log = || daemon.log();
    console.wait_for("sarpilot: drone 1 heard", &log);

    // Commands the mission cannot act on: refused, with the reason printed.
    console.type_line("sar resume");
    let resume = console.wait_for("operator resume: ", &log);
    assert!(
        resume.contains("denied (resume: nothing to resume (patrol))"),
        "{resume}"
    );
    console.type_line("sar confirm 9");
    let confirm = console.wait_for("sarpilot: confirm 9: ", &log);
    assert!(
        confirm.contains("denied (confirm 9: no such detection)"),
        "{confirm}"
    );

    // A false alarm off the patrol's path: the drone goes to look and asks.
    let detector = Detector::open(&daemon);
    detector.send(1, -60.0, -60.0);
    let asked = console.wait_for("sarpilot: detection 1: person 0.90", &log);
    assert!(asked.contains("sar reject 1"), "{asked}");
    assert!(asked.contains("+-5.0 m"), "{asked}");
    wait_for_phase_in(&daemon, &["confirming"]);
    console.type_line("sar reject 1");
    console.wait_for("sarpilot: reject 1: accepted", &log);
    daemon.wait_for_log("detection 1 rejected by ground-link system 255");

    // Seen again inside its zone: logged and dropped, no new question.
    detector.send(2, -58.0, -61.0);
    daemon.wait_for_log("inside the false alarm zone of detection 1: dropped");

    // The search went on where it was, and the camera found the survivor.
    let record = wait_for_phase_in(&daemon, &["found"]);
    let survivors = record["survivors"].as_array().expect("survivors");
    assert_eq!(survivors.len(), 1, "{record}");
    let x = survivors[0]["position"]["x"].as_f64().expect("x");
    assert!((x - 45.0).abs() < 1.0, "{record}");
    assert_eq!(record["detections"][0]["state"], "rejected", "{record}");
    assert_eq!(record["false_alarms"].as_array().map(Vec::len), Some(1));
    let log = daemon.log();
    assert!(log.contains("phase confirming -> patrol"), "{log}");
    assert_eq!(log.matches("asking the operator").count(), 1, "{log}");
    wait_for_phase_in(&daemon, &["returning", "landing", "landed"]);
    assert!(phase(&daemon).is_some());
}

#[test]
fn an_unanswered_detection_under_the_default_policy_is_recorded_and_the_patrol_goes_on() {
    let sim = VehicleSim::start("px4", &[]);
    let daemon = Daemon::new(
        "detection-unanswered",
        &sim,
        &format!("{SMALL_AREA}\n[detection]\nconfirm_timeout_s = 2.0\n"),
    );
    let _running = Running(daemon.spawn());
    daemon.wait_for_phase("patrol");
    let detector = Detector::open(&daemon);
    detector.send(1, 30.0, 30.0);
    wait_for_phase_in(&daemon, &["confirming"]);
    daemon.wait_for_log("detection 1 not answered in 2 s: continue");
    let record = wait_for_phase_in(&daemon, &["patrol"]);
    assert_eq!(record["detections"][0]["state"], "unconfirmed", "{record}");
    assert_eq!(record["survivors"].as_array().map(Vec::len), Some(0));
    // The same thing seen again is not asked about again.
    detector.send(2, 31.0, 29.0);
    daemon.wait_for_log("is detection 1 again (unconfirmed): dropped");
    assert_eq!(phase(&daemon).as_deref(), Some("patrol"));
}

/// A small field with two survivors standing in it, for the daemon's virtual world.
const TWO_STANDING: &str = r#"
name = "two-standing"
description = "two survivors standing in a 144 m x 36 m field"
[area]
width_m = 144
height_m = 36
[uav]
start_m = [9.0, 9.0]
max_speed_mps = 12
max_accel_mps2 = 3
altitude_m = 10
fov_deg = 90
footprint_m = 18
flight_time_s = 900
[survivor]
speed_mps = 0.0
survivors = 2
[observers]
count = 0
radius_m = 30
"#;

/// The detection the drone asks about now, from its record.
fn asking(daemon: &Daemon, not: &[u64]) -> u64 {
    let deadline = Instant::now() + Duration::from_secs(90);
    loop {
        if let Some(record) = daemon.record()
            && let Some(id) = record["detections"].as_array().and_then(|ds| {
                ds.iter()
                    .filter(|d| d["state"] == "confirming")
                    .filter_map(|d| d["id"].as_u64())
                    .find(|id| !not.contains(id))
            })
        {
            return id;
        }
        assert!(
            Instant::now() < deadline,
            "no question asked; log:\n{}",
            daemon.log()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn confirm(id: u64, ground_port: u16) {
    let out = std::process::Command::new(crate::common::daemon::BIN)
        .args([
            "detection",
            "confirm",
            &id.to_string(),
            "--via",
            &format!("udpout:127.0.0.1:{ground_port}"),
        ])
        .output()
        .expect("sarpilot detection runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn survivors_recorded(daemon: &Daemon) -> usize {
    daemon
        .record()
        .and_then(|r| r["survivors"].as_array().map(Vec::len))
        .unwrap_or(0)
}

#[test]
fn two_survivors_found_and_confirmed_in_one_flight_and_the_first_outlives_a_kill_9() {
    // ArduPilot's GUIDED holds the last target while the daemon is dead.
    let sim = VehicleSim::start("ardupilot", &[]);
    let ground_port = crate::common::free_udp_port();
    let scenario_file =
        std::env::temp_dir().join(format!("sarpilot-two-standing-{}.toml", std::process::id()));
    std::fs::write(&scenario_file, TWO_STANDING).unwrap();
    // A world whose two survivors stand apart (two detections, not one seen twice).
    let scenario = sarpilot::sim::Scenario::parse(TWO_STANDING).unwrap();
    let run = (0..100)
        .find(|&run| {
            let world = sarpilot::sim::world(&scenario, 1, run);
            world.survivor.position.distance(world.others[0].position) > 40.0
        })
        .expect("a world with the two apart");
    let daemon = Daemon::new(
        "two-survivors",
        &sim,
        &format!(
            "[search]\norigin_m = [-9.0, -9.0]\nwidth_m = 144.0\nheight_m = 36.0\n\
             cell_m = 18.0\naltitude_m = 10.0\nacceptance_radius_m = 3.0\n\
             found_hover_s = 6.0\nsurvivors = 2\n\n\
             [ground]\nurl = \"udpin:127.0.0.1:{ground_port}\"\n\n\
             [virtual_world]\nscenario = \"{}\"\nseed = 1\nrun = {run}\n",
            scenario_file.display()
        ),
    );
    // The search goes on after a restart.
    let text = std::fs::read_to_string(&daemon.config)
        .unwrap()
        .replace("[state]\n", "[state]\nresume = \"search\"\n");
    std::fs::write(&daemon.config, text).unwrap();

    let mut first_life = Running(daemon.spawn());
    let first = asking(&daemon, &[]);
    confirm(first, ground_port);
    // Killed in the hover over the first (6 s): no question is asked meanwhile.
    let deadline = Instant::now() + Duration::from_secs(20);
    while survivors_recorded(&daemon) < 1 {
        assert!(Instant::now() < deadline, "not recorded:\n{}", daemon.log());
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = first_life.0.kill(); // SIGKILL
    let _ = first_life.0.wait();
    assert_eq!(survivors_recorded(&daemon), 1);

    let mut second_life = daemon.spawn();
    daemon.wait_for_log("found a mission record");
    // The first survivor is still in the record, and the search goes on for the second.
    let second = asking(&daemon, &[first]);
    let record = daemon.record().expect("a record");
    assert_eq!(
        record["survivors"].as_array().map(Vec::len),
        Some(1),
        "{record}"
    );
    assert_eq!(
        record["survivors"][0]["id"].as_u64(),
        Some(first),
        "{record}"
    );
    confirm(second, ground_port);
    let finished = wait_with_timeout(&mut second_life, Duration::from_secs(120));
    let log = daemon.log();
    let _ = std::fs::remove_file(&scenario_file);
    assert!(finished, "the mission did not end:\n{log}");
    assert!(log.contains("all 2 survivors found"), "{log}");
    assert!(log.contains("-> landed"), "{log}");
    assert_eq!(log.matches("confirmed by ground-link").count(), 2, "{log}");
}
