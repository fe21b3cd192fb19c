//! Observer reports reaching a running daemon: over iceoryx2 from another process, and over
//! the ground link as OBSERVER_REPORT and as COMMAND_INT, with status and ACKs back. The
//! daemon and `sarpilot vehicle-sim` run as processes; MAVLink goes over real UDP sockets.

use crate::common::daemon::{BIN, Daemon, Running, SMALL_AREA, VehicleSim};
use crate::common::ground::GroundStation;
use crate::common::near_home;
use sarpilot::dialect::*;
use sarpilot::vehicle::{Message, ONBOARD_COMPONENT_ID};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn report(args: &[&str]) -> Output {
    Command::new(BIN)
        .arg("report")
        .args(args)
        .output()
        .expect("sarpilot report runs")
}

fn report_at(via: &str, extra: &[&str], east: f64, north: f64, heading: f64) -> Output {
    let at = near_home(east, north);
    let (lat, lon, heading) = (
        at.lat_deg.to_string(),
        at.lon_deg.to_string(),
        heading.to_string(),
    );
    let mut args = vec![
        "--via",
        via,
        "--lat",
        &lat,
        "--lon",
        &lon,
        "--heading",
        &heading,
    ];
    args.extend_from_slice(extra);
    report(&args)
}

fn sightings(daemon: &Daemon) -> usize {
    daemon
        .record()
        .and_then(|r| r["sightings"].as_array().map(Vec::len))
        .unwrap_or(0)
}

/// Waits until the mission record has `count` sightings and is searching for them.
fn wait_for_sightings(daemon: &Daemon, count: usize) {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let record = daemon.record();
        let phase = record
            .as_ref()
            .and_then(|r| r["phase"].as_str().map(str::to_string));
        if sightings(daemon) == count && matches!(phase.as_deref(), Some("dash" | "search")) {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "no search for {count} reports: {record:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn a_report_over_iceoryx2_from_another_process_starts_the_search() {
    let sim = VehicleSim::start("px4", &[]);
    let daemon = Daemon::new("ipc", &sim, SMALL_AREA);
    let _running = Running(daemon.spawn());
    daemon.wait_for_phase("patrol");

    let (root, directory) = (daemon.ipc_root.clone(), daemon.ipc_directory.clone());
    let out = report_at(
        "ipc",
        &[
            "--ipc-root",
            &root,
            "--ipc-directory",
            &directory,
            "--observer",
            "3",
        ],
        50.0,
        40.0,
        90.0,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    wait_for_sightings(&daemon, 1);
    let record = daemon.record().expect("a record");
    let reported = &record["sightings"][0]["sighting"];
    let x = reported["position"]["x"].as_f64().expect("x");
    let y = reported["position"]["y"].as_f64().expect("y");
    assert!(
        (x - 50.0).abs() < 0.5 && (y - 40.0).abs() < 0.5,
        "{reported}"
    );

    // A report the validation refuses is answered as such and changes nothing.
    let out = report_at(
        "ipc",
        &[
            "--ipc-root",
            &root,
            "--ipc-directory",
            &directory,
            "--observer",
            "4",
        ],
        5000.0,
        0.0,
        90.0,
    );
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("rejected"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(sightings(&daemon), 1);

    // The status service shows it, for local tools.
    let node = sarpilot::ipc::node(&directory).expect("node");
    let status = sarpilot::ipc::status_subscriber(&node, &root).expect("status subscriber");
    let deadline = Instant::now() + Duration::from_secs(5);
    let seen = loop {
        if let Ok(Some(sample)) = status.receive() {
            let s = sample.payload().0;
            if s.reports_rejected >= 1 {
                break s;
            }
        }
        assert!(Instant::now() < deadline, "no status on {root}/status");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(seen.reports_accepted, 1);
    let searched = near_home(50.0, 40.0);
    assert!((f64::from(seen.search_lat_e7) * 1e-7 - searched.lat_deg).abs() < 1e-5);
    assert!(seen.lat_e7 != sarpilot::report::UNKNOWN_E7);
    // iceoryx2 keeps the services in the configured directory (the package's is the unit's
    // runtime directory, so /tmp can be private).
    let services = std::fs::read_dir(std::path::Path::new(&directory).join("services"))
        .map(|entries| entries.count())
        .unwrap_or(0);
    assert!(services >= 3, "{services} service files under {directory}");

    // The vision pipeline's detection is a question for the operator.
    let detections =
        sarpilot::ipc::Sender::<sarpilot::report::Detection>::open(&node, &root, "detections")
            .expect("detections publisher");
    let at = near_home(50.0, 40.0);
    let detection = sarpilot::report::Detection {
        time_usec: sarpilot::clock::utc_now_us(),
        detector_id: 1,
        sequence: 1,
        lat_e7: sarpilot::report::to_e7(at.lat_deg).expect("lat"),
        lon_e7: sarpilot::report::to_e7(at.lon_deg).expect("lon"),
        confidence: 0.9,
        reserved: 0,
    };
    assert_eq!(detections.send(detection).expect("sent"), 1);
    let deadline = Instant::now() + Duration::from_secs(20);
    while !matches!(
        daemon
            .record()
            .and_then(|r| r["phase"].as_str().map(str::to_string))
            .as_deref(),
        Some("confirming")
    ) {
        assert!(
            Instant::now() < deadline,
            "the detection was not asked about"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn user_2(code: f32) -> Message {
    Message::COMMAND_INT(COMMAND_INT_DATA {
        param1: code,
        command: MavCmd::MAV_CMD_USER_2,
        target_system: 1,
        target_component: ONBOARD_COMPONENT_ID,
        ..Default::default()
    })
}

#[test]
fn reports_over_the_ground_link_as_message_and_command_with_status_back() {
    let sim = VehicleSim::start("ardupilot", &[]);
    let ground_port = crate::common::free_udp_port();
    let daemon = Daemon::new(
        "ground",
        &sim,
        &format!("{SMALL_AREA}\n[ground]\nurl = \"udpin:127.0.0.1:{ground_port}\"\n"),
    );
    let _running = Running(daemon.spawn());
    daemon.wait_for_phase("patrol");
    let via = format!("udpout:127.0.0.1:{ground_port}");

    // The dialect's OBSERVER_REPORT.
    let out = report_at(&via, &["--observer", "5"], -40.0, 30.0, 45.0);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    wait_for_sightings(&daemon, 1);

    // COMMAND_INT MAV_CMD_USER_1, for ground stations without the dialect: ACKed.
    let out = report_at(
        &via,
        &["--observer", "6", "--form", "command"],
        20.0,
        -30.0,
        200.0,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("accepted"));
    wait_for_sightings(&daemon, 2);

    // A bad one is denied, counted, and leaves the search alone.
    let out = report_at(
        &via,
        &["--observer", "7", "--form", "command"],
        20.0,
        -30.0,
        400.0,
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("DENIED"));
    assert_eq!(sightings(&daemon), 2);

    // SEARCH_STATUS at 1 Hz to whoever talks to the ground port.
    let station = GroundStation::connect(ground_port);
    station.send(&Message::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    }));
    let status = station.expect(Duration::from_secs(3), |m| match m {
        Message::SEARCH_STATUS(s) => Some(s.clone()),
        _ => None,
    });
    assert_eq!(status.reports_accepted, 2);
    assert!(status.reports_rejected >= 1);
    assert!(matches!(
        status.phase,
        SarpilotPhase::SARPILOT_PHASE_DASH | SarpilotPhase::SARPILOT_PHASE_SEARCH
    ));

    // A command sarpilot does not handle, sent to it, is answered UNSUPPORTED.
    station.send(&Message::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        param1: 148.0,
        target_system: 1,
        target_component: ONBOARD_COMPONENT_ID,
        ..Default::default()
    }));
    assert_eq!(
        station.ack(MavCmd::MAV_CMD_REQUEST_MESSAGE),
        MavResult::MAV_RESULT_UNSUPPORTED
    );

    // An unknown operator command is denied; abort is accepted and sends the drone home,
    // with a STATUSTEXT for plain ground stations.
    station.send(&user_2(9.0));
    assert_eq!(
        station.ack(MavCmd::MAV_CMD_USER_2),
        MavResult::MAV_RESULT_DENIED
    );
    station.send(&user_2(2.0));
    // The ACK carries what the mission did, so the mission's STATUSTEXT may come first.
    let (mut ack, mut text) = (None, None);
    station.expect(Duration::from_secs(5), |m| {
        match m {
            Message::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_USER_2 => ack = Some(a.result),
            Message::STATUSTEXT(t) => {
                let said = String::from_utf8_lossy(&t.text.to_vec()).into_owned();
                if said.contains("return") {
                    text = Some(said);
                }
            }
            _ => {}
        }
        (ack.is_some() && text.is_some()).then_some(())
    });
    assert_eq!(ack, Some(MavResult::MAV_RESULT_ACCEPTED));
    assert!(text.is_some_and(|t| t.contains("return")));
    daemon.wait_for_phase("returning");
}

/// The ground radio on the autopilot's telemetry port: the autopilot routes the report to
/// component 191 over the vehicle link, and the ACK back.
#[test]
fn a_report_routed_by_the_autopilot_reaches_the_daemon() {
    let telemetry_port = crate::common::free_udp_port();
    let telemetry = format!("udpin:127.0.0.1:{telemetry_port}");
    let sim = VehicleSim::start("ardupilot", &["--telemetry", &telemetry]);
    let daemon = Daemon::new("routed", &sim, SMALL_AREA);
    let _running = Running(daemon.spawn());
    daemon.wait_for_phase("patrol");

    let station = GroundStation::connect(telemetry_port);
    let at = near_home(30.0, 30.0);
    station.send(&Message::COMMAND_INT(COMMAND_INT_DATA {
        param1: 270.0,
        param2: f32::NAN,
        param3: 9.0,
        param4: f32::NAN,
        x: sarpilot::report::to_e7(at.lat_deg).expect("lat"),
        y: sarpilot::report::to_e7(at.lon_deg).expect("lon"),
        command: MavCmd::MAV_CMD_USER_1,
        target_system: 1,
        target_component: ONBOARD_COMPONENT_ID,
        frame: MavFrame::MAV_FRAME_GLOBAL,
        ..Default::default()
    }));
    // Accepted, and addressed to the ground station: an autopilot routes an ACK to 0/0 to
    // every port.
    let ack = station.expect(Duration::from_secs(3), |m| match m {
        Message::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_USER_1 => Some(a.clone()),
        _ => None,
    });
    assert_eq!(ack.result, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!((ack.target_system, ack.target_component), (255, 190));
    wait_for_sightings(&daemon, 1);

    // The status comes through as NAMED_VALUE_INT (the dialect's SEARCH_STATUS would not).
    let phase = station.expect(Duration::from_secs(3), |m| match m {
        Message::NAMED_VALUE_INT(v) if v.name.to_str().ok() == Some("SAR_PHASE") => Some(v.value),
        _ => None,
    });
    assert!(
        phase == SarpilotPhase::SARPILOT_PHASE_DASH as i32
            || phase == SarpilotPhase::SARPILOT_PHASE_SEARCH as i32,
        "{phase}"
    );
    let accepted = station.expect(Duration::from_secs(3), |m| match m {
        Message::NAMED_VALUE_INT(v) if v.name.to_str().ok() == Some("SAR_RPT_OK") => Some(v.value),
        _ => None,
    });
    assert_eq!(accepted, 1);

    // An OBSERVER_REPORT through the same port is dropped by the autopilot: it does not know
    // the dialect's CRC extra. Only the command form crosses it. The command sent after it
    // arrives after it, so once that is counted the report would have been too.
    let out = report_at(
        &format!("udpout:127.0.0.1:{telemetry_port}"),
        &["--observer", "12"],
        -40.0,
        30.0,
        45.0,
    );
    assert!(out.status.success());
    let out = report_at(
        &format!("udpout:127.0.0.1:{telemetry_port}"),
        &["--observer", "13", "--form", "command"],
        40.0,
        -30.0,
        90.0,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    wait_for_sightings(&daemon, 2);
    assert_eq!(
        sightings(&daemon),
        2,
        "a dialect message crossed the autopilot"
    );
}

/// QGroundControl's Fly View actions (`deploy/qgc/sarpilot-actions.json`), sent as QGC sends
/// them (COMMAND_LONG with the file's command, component and parameters) to a daemon waiting
/// for the operator: each is accepted and does what its label says.
#[test]
fn the_qgroundcontrol_actions_start_abort_and_resume_the_search() {
    let file: serde_json::Value =
        serde_json::from_str(include_str!("../../deploy/qgc/sarpilot-actions.json"))
            .expect("the actions file is JSON");
    assert_eq!(file["fileType"], "MavlinkActions");
    assert_eq!(file["version"], 1);
    let actions = file["actions"].as_array().expect("actions");
    let labels: Vec<&str> = actions.iter().filter_map(|a| a["label"].as_str()).collect();
    assert_eq!(
        labels,
        [
            "sarpilot: start search",
            "sarpilot: abort search",
            "sarpilot: resume search"
        ]
    );
    let command_of = |action: &serde_json::Value| {
        let param = |i: usize| action[format!("param{i}")].as_f64().unwrap_or(0.0) as f32;
        assert_eq!(
            action["compId"].as_u64(),
            Some(u64::from(ONBOARD_COMPONENT_ID))
        );
        // QGC sends the file's number as the command: the one the daemon handles.
        assert_eq!(
            action["mavCmd"].as_u64(),
            Some(MavCmd::MAV_CMD_USER_2 as u64)
        );
        Message::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_USER_2,
            param1: param(1),
            param2: param(2),
            param3: param(3),
            param4: param(4),
            param5: param(5),
            param6: param(6),
            param7: param(7),
            target_system: 1,
            target_component: ONBOARD_COMPONENT_ID,
            ..Default::default()
        })
    };

    let sim = VehicleSim::start("px4", &[]);
    let ground_port = crate::common::free_udp_port();
    let daemon = Daemon::new(
        "qgc",
        &sim,
        &format!("{SMALL_AREA}\n[ground]\nurl = \"udpin:127.0.0.1:{ground_port}\"\n"),
    );
    // Waiting for the operator's start.
    let text = std::fs::read_to_string(&daemon.config)
        .unwrap()
        .replace("auto_start = true", "auto_start = false");
    std::fs::write(&daemon.config, text).unwrap();
    let _running = Running(daemon.spawn());
    daemon.wait_for_phase("preflight");
    let station = GroundStation::connect(ground_port);

    // Start and abort act; a resume while flying home has nothing to resume, and says so.
    let answers = [
        ("patrol", MavResult::MAV_RESULT_ACCEPTED),
        ("returning", MavResult::MAV_RESULT_ACCEPTED),
        ("returning", MavResult::MAV_RESULT_DENIED),
    ];
    for (action, (phase, answer)) in actions.iter().zip(answers) {
        station.send(&command_of(action));
        assert_eq!(
            station.ack(MavCmd::MAV_CMD_USER_2),
            answer,
            "{}",
            action["label"]
        );
        daemon.wait_for_phase(phase);
    }
}

/// SAR_CELLS (SEARCH_STATUS `cells_searched`) counts the patrol's cells too: before any
/// report, an operator sees the patrol's progress, not 0.
#[test]
fn sar_cells_counts_the_cells_of_the_patrol() {
    let telemetry_port = crate::common::free_udp_port();
    let telemetry = format!("udpin:127.0.0.1:{telemetry_port}");
    let sim = VehicleSim::start("ardupilot", &["--telemetry", &telemetry]);
    let daemon = Daemon::new("patrol-cells", &sim, SMALL_AREA);
    let _running = Running(daemon.spawn());
    daemon.wait_for_phase("patrol");
    let station = GroundStation::connect(telemetry_port);
    // The autopilot's telemetry port answers whoever spoke to it.
    station.send(&Message::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    }));
    let cells = station.expect(Duration::from_secs(30), |m| match m {
        Message::NAMED_VALUE_INT(v)
            if v.name.to_str().ok() == Some("SAR_CELLS") && v.value >= 3 =>
        {
            Some(v.value)
        }
        _ => None,
    });
    assert!(cells >= 3, "{cells}");
    assert_eq!(sightings(&daemon), 0, "no report: the patrol's cells");
}
