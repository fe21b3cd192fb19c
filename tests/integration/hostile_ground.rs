//! The ground link under attack and misuse, against a running daemon and `vehicle-sim` over
//! loopback UDP: a keyless sender with junk, a signed frame from a clock a year ahead, resends
//! and rate limits, a report inside the area margin, and a flood of observer ids. The
//! expectations are the ground station's: MAVLink's command protocol (an ACK for every
//! command, a resend answered as the first), and the signing protocol (a timestamp only moves
//! a stream forward once it is plausible).

use crate::common::daemon::{Daemon, Running, SMALL_AREA, VehicleSim};
use crate::common::ground::GroundStation;
use mavlink::MavHeader;
use mavlink_core::MAVLinkV2MessageRaw;
use sarpilot::clock::utc_now_us;
use sarpilot::dialect::*;
use sarpilot::report::to_e7;
use sarpilot::vehicle::{Message, ONBOARD_COMPONENT_ID};
use std::os::unix::fs::PermissionsExt;
use std::time::{Duration, Instant};

const KEY: [u8; 32] = [42; 32];

/// MAV_CMD_USER_1 from `observer` at (`east`, `north`) of home, heading east, no sequence.
fn report(observer: u32, east: f64, north: f64) -> Message {
    let at = crate::common::near_home(east, north);
    Message::COMMAND_INT(COMMAND_INT_DATA {
        param1: 90.0,
        param2: f32::NAN,
        param3: observer as f32,
        param4: f32::NAN,
        x: to_e7(at.lat_deg).expect("lat"),
        y: to_e7(at.lon_deg).expect("lon"),
        command: MavCmd::MAV_CMD_USER_1,
        target_system: 1,
        target_component: ONBOARD_COMPONENT_ID,
        frame: MavFrame::MAV_FRAME_GLOBAL,
        ..Default::default()
    })
}

fn heartbeat() -> Message {
    Message::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    })
}

/// `message` signed with the right key but a timestamp `ahead` of the true time, as from a
/// laptop whose clock is wrong.
fn signed_ahead(message: &Message, ahead: Duration) -> Vec<u8> {
    const EPOCH_2015_US: u64 = 1_420_070_400_000_000;
    let stamp = (utc_now_us() + ahead.as_micros() as u64 - EPOCH_2015_US) / 10;
    let mut raw = MAVLinkV2MessageRaw::new();
    let header = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    raw.serialize_message_for_signing(header, message);
    *raw.signature_link_id_mut() = 7;
    raw.signature_timestamp_bytes_mut()
        .copy_from_slice(&stamp.to_le_bytes()[..6]);
    let mut signature = [0u8; 6];
    raw.calculate_signature(&KEY, &mut signature);
    raw.signature_value_mut().copy_from_slice(&signature);
    raw.raw_bytes().to_vec()
}

fn sightings(daemon: &Daemon) -> Vec<serde_json::Value> {
    daemon
        .record()
        .and_then(|r| r["sightings"].as_array().cloned())
        .unwrap_or_default()
}

fn wait_for_sightings(daemon: &Daemon, count: usize) -> Vec<serde_json::Value> {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let now = sightings(daemon);
        if now.len() >= count {
            return now;
        }
        assert!(
            Instant::now() < deadline,
            "{} sightings, not {count}:\n{}",
            now.len(),
            daemon.log()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn the_ground_link_holds_against_junk_wrong_clocks_resends_and_floods() {
    let sim = VehicleSim::start("ardupilot", &[]);
    let port = crate::common::free_udp_port();
    let key_dir = std::env::temp_dir().join(format!("sarpilot-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&key_dir).unwrap();
    let key_file = key_dir.join("ground.key");
    std::fs::write(&key_file, KEY).unwrap();
    std::fs::set_permissions(&key_file, std::fs::Permissions::from_mode(0o600)).unwrap();
    let daemon = Daemon::new(
        "hostile",
        &sim,
        &format!(
            "{SMALL_AREA}\n[ground]\nurl = \"udpin:127.0.0.1:{port}\"\n\
             signing_key_file = \"{}\"\nrequire_signing = true\n\
             [reports]\nmax_senders = 8\n",
            key_file.display()
        ),
    );
    let _running = Running(daemon.spawn());
    daemon.wait_for_phase("patrol");
    let station = GroundStation::signed(port, KEY);
    let attacker = GroundStation::connect(port);

    // A keyless sender with junk and unsigned heartbeats every 0.2 s from another port: the
    // replies stay with the station that signs.
    for tick in 0..20 {
        attacker.send_bytes(&[0x55]);
        attacker.send(&heartbeat());
        if tick % 5 == 0 {
            station.send(&heartbeat());
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let status = station.within(Duration::from_secs(2), |m| match m {
        Message::SEARCH_STATUS(s) => Some(s.clone()),
        _ => None,
    });
    assert!(status.is_some(), "the signing station got no SEARCH_STATUS");
    assert_eq!(
        attacker.count_datagrams(Duration::from_millis(500)),
        0,
        "the keyless sender got the drone's replies"
    );

    // A signed frame from a clock a year ahead is refused and does not lock the real clock
    // out: the station's next report, on the right clock, is accepted.
    let year = Duration::from_secs(365 * 24 * 3600);
    station.send_bytes(&signed_ahead(&report(21, 10.0, 10.0), year));
    station.send(&report(22, 20.0, 20.0));
    assert_eq!(
        station.ack(MavCmd::MAV_CMD_USER_1),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(wait_for_sightings(&daemon, 1).len(), 1);

    // A resend (lost ACK) gets the first answer and is not a second sighting; a report too
    // soon after the last of its observer is TEMPORARILY_REJECTED, and its resend a second
    // later is decided afresh and accepted.
    station.send(&report(22, 20.0, 20.0));
    assert_eq!(
        station.ack(MavCmd::MAV_CMD_USER_1),
        MavResult::MAV_RESULT_ACCEPTED
    );
    station.send(&report(22, -20.0, 30.0));
    assert_eq!(
        station.ack(MavCmd::MAV_CMD_USER_1),
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED
    );
    std::thread::sleep(Duration::from_millis(1_100));
    station.send(&report(22, -20.0, 30.0));
    assert_eq!(
        station.ack(MavCmd::MAV_CMD_USER_1),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(wait_for_sightings(&daemon, 2).len(), 2);

    // 100 m outside the area, inside the margin: accepted, and searched from the area's edge
    // (the ground is told what the planner does).
    station.send(&report(23, 190.0, 0.0));
    assert_eq!(
        station.ack(MavCmd::MAV_CMD_USER_1),
        MavResult::MAV_RESULT_ACCEPTED
    );
    let all = wait_for_sightings(&daemon, 3);
    let x = all[2]["sighting"]["position"]["x"].as_f64().expect("x");
    assert!((x - 90.0).abs() < 0.5, "not on the area's east edge: {x}");

    // Three times as many observer ids as the table holds, then a new observer: heard. Each
    // at its own place, so the mission acts on each (a repeat of a known sighting is refused).
    for observer in 100..124 {
        station.send(&report(
            observer,
            f64::from(observer - 100) * 3.0 - 30.0,
            0.0,
        ));
        assert_eq!(
            station.ack(MavCmd::MAV_CMD_USER_1),
            MavResult::MAV_RESULT_ACCEPTED,
            "observer {observer}"
        );
    }
    station.send(&report(9_999, 30.0, -30.0));
    assert_eq!(
        station.ack(MavCmd::MAV_CMD_USER_1),
        MavResult::MAV_RESULT_ACCEPTED
    );

    // What the ground station is told adds up: 28 accepted; the year-ahead frame, the
    // rate-limited report and the attacker's unsigned heartbeats are not reports, except the
    // two refused ones.
    let status = station.expect(Duration::from_secs(3), |m| match m {
        Message::SEARCH_STATUS(s) if s.reports_accepted == 28 => Some(s.clone()),
        _ => None,
    });
    assert!(status.reports_rejected >= 2, "{status:?}");
}
