//! Interoperability with pymavlink, an independent MAVLink implementation.

use sarpilot::vehicle::{LinkConfig, Setpoint, SetpointStreamer, VehicleLink};
use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::Duration;

fn python_script(name: &str) -> String {
    format!("{}/tests/interop/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn run_python(args: &[String]) -> Value {
    let out = Command::new("python3")
        .args(args)
        .stderr(Stdio::piped())
        .output()
        .expect("python3 runs (bash .ci/setup installs pymavlink)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the script prints JSON")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pymavlink_autopilot_sees_our_heartbeat_and_setpoint_stream() {
    let port = crate::common::free_udp_port();
    let script = python_script("fake_autopilot.py");
    let peer =
        tokio::task::spawn_blocking(move || run_python(&[script, port.to_string(), "4".into()]));
    // No wait for the script to bind: our heartbeats go out every second until it answers.
    let link = VehicleLink::start(LinkConfig::new(format!("udpout:127.0.0.1:{port}")));
    link.wait_for(Duration::from_secs(10), |s| s.system_id == Some(1))
        .await
        .expect("pymavlink's PX4 heartbeat understood");
    let streamer = SetpointStreamer::start(link.clone(), 20.0);
    streamer.set(Some(Setpoint {
        north: 5.0,
        east: -3.0,
        down: -12.0,
        velocity: None,
        yaw_rad: None,
    }));
    let report = peer.await.unwrap();

    let hb = &report["heartbeat"];
    assert_eq!(hb["type"], 18, "MAV_TYPE_ONBOARD_CONTROLLER");
    assert_eq!(hb["autopilot"], 8, "MAV_AUTOPILOT_INVALID");
    assert_eq!(hb["component"], 191);
    let setpoints = report["setpoints"].as_array().unwrap();
    assert!(setpoints.len() > 20, "{} setpoints", setpoints.len());
    for sp in setpoints {
        assert_eq!(sp["frame"], 1, "MAV_FRAME_LOCAL_NED");
        assert_eq!(sp["type_mask"], 3576, "position only, yaw ignored");
        assert_eq!(sp["target_system"], 1);
        assert_eq!(
            (sp["x"].as_f64(), sp["z"].as_f64()),
            (Some(5.0), Some(-12.0))
        );
    }
    let t: Vec<f64> = setpoints.iter().map(|s| s["t"].as_f64().unwrap()).collect();
    let rate = (t.len() - 1) as f64 / (t[t.len() - 1] - t[0]);
    assert!((rate - 20.0).abs() < 2.0, "pymavlink measured {rate:.1} Hz");
}

#[test]
fn pymavlink_ground_station_arms_vehicle_sim_and_reads_telemetry() {
    let port = crate::common::free_udp_port();
    let mut sim = Command::new(env!("CARGO_BIN_EXE_sarpilot"))
        .args([
            "vehicle-sim",
            "--listen",
            &format!("udpin:127.0.0.1:{port}"),
            "--speedup",
            "4",
        ])
        .stderr(Stdio::null())
        .spawn()
        .expect("vehicle-sim starts");
    let report = run_python(&[python_script("ground_station.py"), port.to_string()]);
    let _ = sim.kill();
    let _ = sim.wait();
    assert_eq!(report["autopilot"], 12, "MAV_AUTOPILOT_PX4");
    assert_eq!(report["arm_result"], 0, "MAV_RESULT_ACCEPTED");
    assert_eq!(report["armed"], true);
    let telemetry = &report["telemetry"];
    assert!((telemetry["lat"].as_f64().unwrap() - 47.397742).abs() < 1e-4);
    assert_eq!(telemetry["battery_remaining"], 100);
}

/// pymavlink, with code mavgen generates from our dialect file, against a daemon that
/// requires signing: the signed report is accepted, the unsigned, wrongly signed and replayed
/// ones are rejected, and pymavlink accepts the daemon's signed SEARCH_STATUS.
#[test]
fn pymavlink_signed_reports_pass_and_unsigned_ones_are_rejected() {
    use crate::common::daemon::{Daemon, VehicleSim};
    let sim = VehicleSim::start("px4", &[]);
    let key_hex = "5a".repeat(16) + &"c3".repeat(16);
    let (daemon, ground_port) = Daemon::with_signed_ground("signed", &sim, &key_hex);
    let _running = crate::common::daemon::Running(daemon.spawn());
    daemon.wait_for_phase("patrol");

    let outdir = daemon.dir.join("pymavlink");
    std::fs::create_dir_all(&outdir).unwrap();
    let at = crate::common::near_home(-30.0, 45.0);
    let seen = run_python(&[
        python_script("signed_ground_station.py"),
        format!("{}/mavlink/sarpilot.xml", env!("CARGO_MANIFEST_DIR")),
        outdir.display().to_string(),
        ground_port.to_string(),
        key_hex,
        at.lat_deg.to_string(),
        at.lon_deg.to_string(),
    ]);
    let log = daemon.log();

    let status = &seen["status"];
    assert!(status.is_object(), "no signed SEARCH_STATUS: {seen}\n{log}");
    assert_eq!(status["signed"], true);
    assert_eq!(status["reports_accepted"], 1, "{log}");
    assert_eq!(status["reports_rejected"], 3, "{log}");
    for reason in [
        "REJECT_REASON=unsigned",
        "REJECT_REASON=bad-signature",
        "REJECT_REASON=stale-signature",
    ] {
        assert!(log.contains(reason), "{reason} missing from:\n{log}");
    }
    assert!(
        log.contains("report 1 of observer 12 via ground-link accepted"),
        "{log}"
    );
    let record = daemon.record().expect("a record");
    assert_eq!(record["sightings"].as_array().map(Vec::len), Some(1));
}

/// ArduPilot sends only its heartbeat until asked (stream rates 0). The daemon must ask for
/// every message the mission reads, by SET_MESSAGE_INTERVAL, ask HOME_POSITION and
/// AUTOPILOT_VERSION once by REQUEST_MESSAGE, and ask again for what never comes.
#[test]
fn the_daemon_asks_a_silent_ardupilot_for_its_telemetry_and_asks_again() {
    const SET_MESSAGE_INTERVAL: f64 = 511.0;
    const REQUEST_MESSAGE: f64 = 512.0;
    let port = crate::common::free_udp_port();
    let script = python_script("silent_ardupilot.py");
    // No wait for the script to bind: the daemon's heartbeat repeats every second.
    let peer = std::thread::spawn(move || run_python(&[script, port.to_string(), "13".into()]));
    let dir = std::env::temp_dir().join(format!("sarpilot-silent-ap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("sarpilot.toml");
    std::fs::write(
        &config,
        format!(
            "[vehicle]\nurl = \"udpout:127.0.0.1:{port}\"\n[ipc]\nenabled = false\n[state]\ndir = \"{}\"\n",
            dir.join("state").display()
        ),
    )
    .unwrap();
    let daemon = crate::common::daemon::Running(
        Command::new(env!("CARGO_BIN_EXE_sarpilot"))
            .args(["run", "--config", config.to_str().unwrap()])
            .stderr(Stdio::null())
            .spawn()
            .expect("sarpilot run starts"),
    );
    let report = peer.join().unwrap();
    drop(daemon);
    let _ = std::fs::remove_dir_all(&dir);

    let commands = report["commands"].as_array().unwrap();
    let asked = |command: f64, id: f64| -> Vec<f64> {
        commands
            .iter()
            .filter(|c| c["command"].as_f64() == Some(command) && c["param1"].as_f64() == Some(id))
            .map(|c| c["t"].as_f64().unwrap())
            .collect()
    };
    for (id, name) in [
        (32.0, "LOCAL_POSITION_NED"),
        (33.0, "GLOBAL_POSITION_INT"),
        (1.0, "SYS_STATUS"),
        (242.0, "HOME_POSITION"),
        (245.0, "EXTENDED_SYS_STATE"),
        (24.0, "GPS_RAW_INT"),
        (30.0, "ATTITUDE"),
    ] {
        let times = asked(SET_MESSAGE_INTERVAL, id);
        assert!(!times.is_empty(), "never asked for {name}: {commands:?}");
        assert!(times[0] < 4.0, "{name} first asked at {:.1} s", times[0]);
        assert!(times.len() >= 2, "{name} never asked again: {times:?}");
    }
    let interval = commands
        .iter()
        .find(|c| c["command"].as_f64() == Some(SET_MESSAGE_INTERVAL) && c["param1"] == 32.0)
        .unwrap();
    assert_eq!(interval["param2"].as_f64(), Some(50_000.0), "20 Hz");
    assert_eq!(interval["source_component"], 191);
    assert!(!asked(REQUEST_MESSAGE, 242.0).is_empty(), "HOME_POSITION");
    assert!(
        !asked(REQUEST_MESSAGE, 148.0).is_empty(),
        "AUTOPILOT_VERSION"
    );
}
