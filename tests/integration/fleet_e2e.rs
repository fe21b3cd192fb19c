//! Three daemons, three simulated autopilots and one survivor, as a fleet over Zenoh on
//! loopback through `sarpilot fleet router` (the drones and the ground its clients, as at a
//! ground station), with a ground station on the fleet bus written in Python
//! (eclipse-zenoh): the wire format is usable from outside Rust, and what the drones tell
//! each other is read by an independent client. A report by radio to drone 1 reaches the
//! others, drone 3 is killed once the search is on, the survivor is still found, no cell is
//! looked at by two drones, and a report signed with a wrong key is refused and counted.
//! From the first arming to the last disarming, the killed drone's own return included, no
//! two drones in the air come within the keep-out less than a layer apart.

use crate::common::daemon::{Daemon, FleetRouter, Running, VehicleSim};
use crate::common::track::{TrackPoint, read_track};
use crate::common::{free_tcp_port, near_home};
use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const KEY_HEX: &str = "5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a5a";

#[test]
fn three_drones_share_a_report_lose_one_and_still_find_the_survivor() {
    let fleet = format!("e2e{}", std::process::id());
    // Every message goes through the router: a drone hears the others only by it.
    let router = FleetRouter::start(free_tcp_port());
    let radio = crate::common::free_udp_port();
    // Each autopilot's own flight track, for the separation between them.
    let tracks: Vec<std::path::PathBuf> = (1..=3)
        .map(|id| std::env::temp_dir().join(format!("{fleet}-track{id}.csv")))
        .collect();
    let sims: Vec<VehicleSim> = tracks
        .iter()
        .map(|track| VehicleSim::start("px4", &["--track", track.to_str().unwrap()]))
        .collect();
    let mut daemons = Vec::new();
    // The simulators fly 5x faster than the wall clock: the fleet's statuses go out 5x as
    // often (0.2 s), so a drone's keep-out sees the others as often, in simulated time, as
    // at its 1 Hz in a real flight. The daemons' clocks are the wall's while the return
    // profile they read is in the autopilot's (simulated) seconds: a silent drone is kept out
    // of over home for 15 s (75 simulated), more than drone 3's return takes (about 57 simulated from the far corner).
    for (index, sim) in sims.iter().enumerate() {
        let id = index + 1;
        // Only drone 1 has a radio to the ground: the fleet tells the others.
        let ground = if id == 1 {
            format!("[ground]\nurl = \"udpin:127.0.0.1:{radio}\"\n")
        } else {
            String::new()
        };
        let daemon = Daemon::new(
            &format!("fleet{id}"),
            sim,
            &format!(
                "{}\n{ground}\n[virtual_survivor]\nstart_m = [60.0, 70.0]\nheading_deg = 45.0\n\
                 speed_mps = 0.0\ntime_scale = 5.0\n\n[fleet]\nenabled = true\nname = \"{fleet}\"\n\
                 drone_id = {id}\nmode = \"client\"\nconnect = [\"{}\"]\n\
                 silence_timeout_s = 3.0\nrequire_signing = true\nsigning_key_file = \"KEYFILE\"\n\
                 members = [1, 2, 3]\ntake_off_stagger_s = 2.0\nstatus_interval_s = 0.2\n\
                 silent_return_s = 15.0\n",
                crate::common::daemon::SMALL_AREA,
                router.endpoint
            ),
        );
        daemon.with_fleet_key(KEY_HEX);
        daemons.push(daemon);
    }
    // The ground station is the router's client too. The report puts the survivor 57 m
    // south-west of where the drones stand, heading north-east; the survivor stands 150 m
    // further on, at (60, 70).
    let report = near_home(-40.0, -40.0);
    let mut ground = Running(
        Command::new("python3")
            .arg(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/tests/python/fleet_ground.py"
            ))
            .args([
                &fleet,
                KEY_HEX,
                &router.endpoint,
                &report.lat_deg.to_string(),
                &report.lon_deg.to_string(),
                "45",
                "3",
                "client",
            ])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("python3 runs (bash .ci/setup installs eclipse-zenoh)"),
    );
    let mut children: Vec<Option<Running>> =
        daemons.iter().map(|d| Some(Running(d.spawn()))).collect();
    let stdout = ground.0.stdout.take().expect("piped");
    let mut to_ground = ground.0.stdin.take().expect("piped");
    let mut lines = BufReader::new(stdout).lines();
    let mut next_line = || match lines.next() {
        Some(Ok(line)) => line,
        _ => panic!("the ground station ended early"),
    };
    // Every drone is heard on the fleet bus: the observer calls drone 1 by radio.
    while next_line() != "ready" {}
    crate::common::sarpilot_ok(&[
        "report",
        "--via",
        &format!("udpout:127.0.0.1:{radio}"),
        "--lat",
        &report.lat_deg.to_string(),
        "--lon",
        &report.lon_deg.to_string(),
        "--heading",
        "45",
    ]);
    // Then the Python ground station's own reports on the bus: one with a wrong key, one
    // good (the same sighting again).
    let reached = Instant::now() + Duration::from_secs(30);
    while !daemons[1..]
        .iter()
        .all(|d| d.log().contains("report from drone 1 of the fleet"))
    {
        assert!(
            Instant::now() < reached,
            "the report did not reach the fleet:\n{}",
            daemons[1].log()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    writeln!(to_ground, "go").expect("the ground station reads");

    let deadline = Instant::now() + Duration::from_secs(150);
    let mut killed_at: Option<Instant> = None;
    let mut killed_unix_s = f64::INFINITY;
    let mut phases: BTreeMap<u64, String> = BTreeMap::new();
    let mut looks: Vec<(u64, (i64, i64), bool)> = Vec::new();
    let mut detection_by = None;
    let mut rejected_seen = 0;
    while detection_by.is_none() {
        assert!(
            Instant::now() < deadline,
            "no detection in time; drone 1 log:\n{}",
            daemons[0].log()
        );
        let Some(Ok(line)) = lines.next() else {
            panic!(
                "the ground station ended early; drone 1 log:\n{}",
                daemons[0].log()
            );
        };
        if line == "sent" {
            continue;
        }
        let v: serde_json::Value = serde_json::from_str(&line).expect("JSON from the ground");
        let m = &v["message"];
        let Some(from) = m["from"]["drone"].as_u64() else {
            continue;
        };
        let body = &m["body"];
        if let Some(status) = body.get("status") {
            phases.insert(from, status["phase"].as_str().unwrap_or("").to_string());
            rejected_seen = rejected_seen.max(status["rejected"].as_u64().unwrap_or(0));
        }
        if let Some(at) = body.get("looked") {
            // Cell centres, the same point for every drone (one home): to about a metre.
            let cell = (
                (at["lat_deg"].as_f64().unwrap() * 1e5).round() as i64,
                (at["lon_deg"].as_f64().unwrap() * 1e5).round() as i64,
            );
            looks.push((from, cell, killed_at.is_some()));
        }
        if body["detection"]["state"] == "confirmed" {
            detection_by = Some(from);
        }
        // Drone 3 dies by kill -9 once the search is on and it has looked at a cell: it has
        // its share, which the others must take over. (Killed at the very moment its
        // status says it searches, which now goes out with the phase change, it died over
        // the launch point 2 m short of its layer as drone 2 climbed to its own beneath:
        // the gap docs/fleet.md describes.)
        let searching = phases.get(&3).is_some_and(|p| p == "dash" || p == "search");
        let looked = looks.iter().any(|&(from, _, _)| from == 3);
        if killed_at.is_none() && searching && looked {
            children[2] = None;
            killed_at = Some(Instant::now());
            killed_unix_s = sarpilot::clock::utc_now_us() as f64 / 1e6;
        }
    }
    let found_by = detection_by.unwrap();
    assert!(killed_at.is_some(), "drone 3 was never seen searching");
    assert_ne!(found_by, 3, "the dead drone cannot find anyone");
    // The report signed with the wrong key was refused, and counted in a status.
    let log = daemons[0].log();
    assert!(log.contains("bad signature"), "{log}");
    assert!(rejected_seen >= 1, "no status counted the rejection");
    // The ground's good report passed the drones' input gate.
    assert!(log.contains("report 2 of observer 7 via fleet"), "{log}");
    // No cell looked at by two drones.
    let mut by_cell: BTreeMap<(i64, i64), BTreeSet<u64>> = BTreeMap::new();
    for (from, cell, _) in &looks {
        by_cell.entry(*cell).or_default().insert(*from);
    }
    let shared: Vec<_> = by_cell.iter().filter(|(_, who)| who.len() > 1).collect();
    assert!(
        shared.is_empty(),
        "cells looked at by two drones: {shared:?}"
    );
    // The two left searched on after drone 3 died.
    assert!(looks.iter().any(|(from, _, after)| *after && *from != 3));
    // The others carry on: drone 1 and 2 return home after the find and land.
    for (daemon, child) in daemons.iter().zip(children.iter_mut()).take(2) {
        let Some(Running(child)) = child.as_mut() else {
            continue;
        };
        assert!(
            crate::common::daemon::wait_with_timeout(child, Duration::from_secs(90)),
            "did not land:\n{}",
            daemon.log()
        );
    }
    drop(ground);
    // Each daemon set its autopilot's return altitude to its own layer at link-up, a link to
    // the router and to no peer: the router carried the fleet.
    for (daemon, layer) in daemons.iter().zip([10, 20, 30]) {
        let log = daemon.log();
        assert!(
            log.contains("fleet link up: 0 peer(s), 1 router(s)"),
            "{log}"
        );
        assert!(
            log.contains(&format!(
                "return altitude set to this drone's layer, {layer} m (RTL_RETURN_ALT)"
            )),
            "{log}"
        );
    }
    // The separation is checked to the last disarming: drone 3's autopilot may still be on
    // its own return when the others have landed, and a landing is where drones meet.
    let landed = |track: &[TrackPoint]| {
        track.iter().any(TrackPoint::airborne)
            && track.last().is_some_and(|p| !p.armed && !p.airborne())
    };
    let deadline = Instant::now() + Duration::from_secs(90);
    while !tracks.iter().all(|t| landed(&read_track(t))) {
        assert!(
            Instant::now() < deadline,
            "not every autopilot landed and disarmed"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    // From arming to disarming, the autopilots' tracks (all three share one home): no two
    // airborne vehicles within the keep-out horizontally less than a layer apart vertically.
    // Drone 3 counts throughout: once its daemon is killed its autopilot flies its own
    // return, at its layer, and the others keep out of over home until it would be down.
    let tracks_paths = tracks;
    let tracks: Vec<Vec<TrackPoint>> = tracks_paths.iter().map(|t| read_track(t)).collect();
    let (keep_out_m, same_layer_m) = (15.0, 8.0);
    let mut least_horizontal = f64::INFINITY;
    // Where the closest approach under a layer apart was, for the figure.
    let mut closest = String::new();
    let mut least_vertical = f64::INFINITY;
    let mut least_3d = f64::INFINITY;
    let mut pairs = 0;
    let mut violations = Vec::new();
    for a in 0..3 {
        for b in a + 1..3 {
            for p in tracks[a].iter().filter(|p| p.airborne()) {
                let Some(q) = at_time(&tracks[b], p.unix_s).filter(|q| q.airborne()) else {
                    continue;
                };
                let horizontal = (p.north_m - q.north_m).hypot(p.east_m - q.east_m);
                let vertical = (p.up_m - q.up_m).abs();
                pairs += 1;
                least_3d = least_3d.min(horizontal.hypot(vertical));
                if vertical < same_layer_m && horizontal < least_horizontal {
                    least_horizontal = horizontal;
                    closest = format!(
                        "drones {} and {} at {:.1} m and {:.1} m up, {:.1} s after the kill",
                        a + 1,
                        b + 1,
                        p.up_m,
                        q.up_m,
                        p.unix_s - killed_unix_s
                    );
                }
                if horizontal < keep_out_m {
                    least_vertical = least_vertical.min(vertical);
                }
                if horizontal < keep_out_m && vertical < same_layer_m {
                    violations.push(format!(
                        "drones {} and {} at {:.1} m horizontally, {:.1} m vertically ({:.1} m and {:.1} m up), {:.2} s after the kill",
                        a + 1,
                        b + 1,
                        horizontal,
                        vertical,
                        p.up_m,
                        q.up_m,
                        p.unix_s - killed_unix_s
                    ));
                }
            }
        }
    }
    assert!(pairs > 100, "the tracks hardly overlap: {pairs} points");
    println!(
        "separation over {pairs} samples of two drones in the air: closest {least_horizontal:.1} m horizontally while under {same_layer_m} m apart vertically ({closest}), least {least_vertical:.1} m vertically while within {keep_out_m} m horizontally; least 3-D distance {least_3d:.1} m"
    );
    assert!(
        violations.is_empty(),
        "{} samples within the keep-out and less than a layer apart, first: {:?}; drone 1 log:\n{}\ndrone 2 log:\n{}",
        violations.len(),
        violations.first(),
        daemons[0].log(),
        daemons[1].log()
    );
    for track in &tracks_paths {
        let _ = std::fs::remove_file(track);
    }
}

/// The point of `track` nearest in time to `unix_s`, within a track period of it.
fn at_time(track: &[TrackPoint], unix_s: f64) -> Option<&TrackPoint> {
    let i = track.partition_point(|p| p.unix_s < unix_s);
    [i.checked_sub(1), Some(i)]
        .into_iter()
        .flatten()
        .filter_map(|i| track.get(i))
        .min_by(|a, b| {
            (a.unix_s - unix_s)
                .abs()
                .total_cmp(&(b.unix_s - unix_s).abs())
        })
        .filter(|p| (p.unix_s - unix_s).abs() <= 0.1)
}
