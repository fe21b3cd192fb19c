//! `sarpilot detection confirm|reject ID` against a real daemon, over both of its paths: the
//! radio (MAV_CMD_USER_2) and the fleet bus (a ground station's command over Zenoh, through
//! `sarpilot fleet router`). Each prints the drone's own answer, a refusal with its reason,
//! and an unsigned command on a signed fleet changes nothing.

use crate::common::daemon::{Daemon, FleetRouter, Running, SMALL_AREA, VehicleSim, wait_for_log};
use crate::common::detector::Detector;
use crate::common::{free_tcp_port, free_udp_port, sarpilot};
use std::time::Duration;

const KEY_HEX: &str = "4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d4d";

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn a_detection_is_answered_over_the_radio_and_over_the_fleet_bus() {
    let fleet = format!("answer{}", std::process::id());
    let router = FleetRouter::start(free_tcp_port());
    let radio = free_udp_port();
    let sim = VehicleSim::start("px4", &[]);
    // Two survivors wanted: the confirmed one leaves the drone searching, and talking.
    let daemon = Daemon::new(
        "detectioncli",
        &sim,
        &format!(
            "{SMALL_AREA}survivors = 2\n\n[ground]\nurl = \"udpin:127.0.0.1:{radio}\"\n\n\
             [fleet]\nenabled = true\nname = \"{fleet}\"\ndrone_id = 1\nmode = \"client\"\n\
             connect = [\"{}\"]\nsigning_key_file = \"KEYFILE\"\nmembers = [1]\n",
            router.endpoint
        ),
    );
    let key_file = daemon.with_fleet_key(KEY_HEX);
    let _running = Running(daemon.spawn());
    daemon.wait_for_phase("patrol");
    wait_for_log(&daemon, "fleet link up", 1, Duration::from_secs(30));
    let detector = Detector::open(&daemon);

    // Over the radio: the first answer is taken, a second one refused with its reason (the
    // same command again within 5 s would be a resend, answered as the first).
    let radio_via = format!("udpout:127.0.0.1:{radio}");
    detector.send(1, -60.0, -60.0);
    daemon.wait_for_log("detection 1 at");
    let out = sarpilot(&["detection", "reject", "1", "--via", &radio_via]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(text(&out.stdout).trim(), "reject 1: accepted by the drone");
    daemon.wait_for_log("detection 1 rejected by ground-link system 255");
    let out = sarpilot(&["detection", "confirm", "1", "--via", &radio_via]);
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).contains(
            "confirm 1: refused by the drone: MAV_RESULT_DENIED (confirm 1: already rejected)"
        ),
        "{}",
        text(&out.stderr)
    );

    // Over the fleet bus, signed with the fleet's key, as ground station "gcs1".
    detector.send(2, 40.0, 50.0);
    daemon.wait_for_log("detection 2 at");
    let key = key_file.display().to_string();
    let zenoh = |verb: &str, id: &str, key: Option<&str>| {
        let mut args = vec![
            "detection",
            verb,
            id,
            "--via",
            "zenoh",
            "--fleet",
            &fleet,
            "--zenoh-mode",
            "client",
            "--zenoh-connect",
            &router.endpoint,
            "--ground-name",
            "gcs1",
        ];
        if let Some(key) = key {
            args.extend(["--fleet-key", key]);
        }
        sarpilot(&args)
    };
    // Unsigned, on a signed fleet: the drone takes nothing, and the tool says no answer came.
    let out = zenoh("confirm", "2", None);
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).contains("confirm 2: sent to drone 1 of fleet")
            && text(&out.stderr).contains("no answer within 5 s"),
        "{}",
        text(&out.stderr)
    );
    wait_for_log(
        &daemon,
        "unsigned, and this fleet requires signing",
        1,
        Duration::from_secs(10),
    );
    let out = zenoh("confirm", "2", Some(&key));
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(text(&out.stdout).trim(), "confirm 2: accepted by drone 1");
    let out = zenoh("confirm", "2", Some(&key));
    assert!(!out.status.success());
    assert!(
        text(&out.stderr)
            .contains("confirm 2: refused by drone 1: denied (confirm 2: already confirmed)"),
        "{}",
        text(&out.stderr)
    );
    let out = zenoh("reject", "9", Some(&key));
    assert!(
        text(&out.stderr).contains("refused by drone 1: denied (reject 9: no such detection)"),
        "{}",
        text(&out.stderr)
    );
    // A drone of the fleet that is not there.
    let out = sarpilot(&[
        "detection",
        "confirm",
        "2",
        "--via",
        "zenoh",
        "--fleet",
        &fleet,
        "--zenoh-mode",
        "client",
        "--zenoh-connect",
        &router.endpoint,
        "--fleet-key",
        &key,
        "--drone",
        "7",
    ]);
    assert!(
        text(&out.stderr).contains("drone 7 not heard on fleet")
            && text(&out.stderr).contains("(heard: 1)"),
        "{}",
        text(&out.stderr)
    );

    // Recorded with who answered, and the drone searches on for the second survivor.
    let record = daemon.record().expect("a record");
    assert_eq!(record["detections"][0]["state"], "rejected", "{record}");
    assert_eq!(record["detections"][1]["state"], "confirmed", "{record}");
    let survivors = record["survivors"].as_array().expect("survivors");
    assert_eq!(survivors.len(), 1, "{record}");
    assert_eq!(
        survivors[0]["confirmed_by"], "fleet ground station gcs1",
        "{record}"
    );
    daemon.wait_for_log("1 survivor(s) found, searching on");
}
