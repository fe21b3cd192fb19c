//! Detections in a fleet, end to end: three daemons over three simulated autopilots, a
//! signed fleet over Zenoh on loopback, and the operator answering drone 1's detections with
//! `sarpilot detection confirm|reject --via zenoh`. Drone 1's false alarm leaves drones 2
//! and 3 searching, and they skip its zone; detections forged by a non-member, signed with
//! another key or with none, change nothing on any drone; a confirmed survivor, with two
//! wanted, is recorded by every drone and leaves the fleet searching.

use crate::common::daemon::{Daemon, Running, SMALL_AREA, VehicleSim, wait_for_log};
use crate::common::detector::Detector;
use crate::common::{free_tcp_port, near_home, sarpilot};
use sarpilot::fleet::wire::{Body, Envelope, Sender, WIRE_VERSION, WireDetection};
use sarpilot::geo::{MissionFrame, Vec2};
use sarpilot::mission::DetectionState;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const KEY_HEX: &str = "6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e6e";

/// Everything the drones say on the bus, as a signed ground station hears it.
struct Tap {
    heard: Arc<Mutex<Vec<(Instant, Envelope)>>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Tap {
    /// Listens on `endpoint`, which the drones connect to.
    fn listen(fleet: &str, endpoint: &str, key: &std::path::Path) -> Self {
        let heard = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let args = sarpilot::fleet::ground::BusArgs {
            fleet: fleet.to_string(),
            connect: vec![],
            listen: vec![endpoint.to_string()],
            mode: sarpilot::fleet::ground::BusMode::Peer,
            key: Some(key.to_path_buf()),
        };
        let (into, until) = (heard.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(1)
                .enable_all()
                .build()
                .expect("a runtime");
            runtime.block_on(async {
                let bus = sarpilot::fleet::ground::GroundBus::open(&args)
                    .await
                    .expect("the tap opens");
                let _ = bus
                    .listen(Duration::from_secs(180), async { Ok(()) }, |e, at| {
                        if let Ok(mut heard) = into.lock() {
                            heard.push((at, e));
                        }
                        !until.load(Ordering::Relaxed)
                    })
                    .await;
                let _ = bus.session.close().await;
            });
        });
        Self {
            heard,
            stop,
            thread: Some(thread),
        }
    }

    fn heard(&self) -> Vec<(Instant, Envelope)> {
        self.heard.lock().map(|h| h.clone()).unwrap_or_default()
    }

    /// The latest phase each drone told.
    fn phase(&self, drone: u16) -> Option<String> {
        self.heard()
            .iter()
            .rev()
            .find_map(|(_, e)| match (&e.from, &e.body) {
                (Sender::Drone(id), Body::Status(s)) if *id == drone => Some(s.phase.name().into()),
                _ => None,
            })
    }

    /// The cells drone `drone` looked at, heard after `since`, in metres from home.
    fn looks_after(&self, drone: u16, since: Instant) -> Vec<Vec2> {
        let home = MissionFrame::new(sarpilot::sitl::DEFAULT_HOME, Vec2::ZERO);
        self.heard()
            .iter()
            .filter(|(at, _)| *at > since)
            .filter_map(|(_, e)| match (&e.from, &e.body) {
                (Sender::Drone(id), Body::Looked(p)) if *id == drone => Some(home.to_mission(*p)),
                _ => None,
            })
            .collect()
    }
}

impl Drop for Tap {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

fn searching(phase: Option<&str>) -> bool {
    matches!(
        phase,
        Some("patrol" | "dash" | "search" | "confirming" | "found")
    )
}

/// Waits until `daemon` has logged `text`; returns when this test saw it.
fn logged_at(daemon: &Daemon, text: &str) -> Instant {
    wait_for_log(daemon, text, 1, Duration::from_secs(60));
    Instant::now()
}

#[test]
fn a_false_alarm_leaves_the_fleet_searching_forgeries_change_nothing_and_survivors_are_shared() {
    let fleet = format!("fd{}", std::process::id());
    let ports: Vec<u16> = (0..4).map(|_| free_tcp_port()).collect();
    let endpoint = |i: usize| format!("tcp/127.0.0.1:{}", ports[i]);
    let sims: Vec<VehicleSim> = (0..3).map(|_| VehicleSim::start("px4", &[])).collect();
    let mut daemons = Vec::new();
    for (index, sim) in sims.iter().enumerate() {
        let id = index + 1;
        let connect: Vec<String> = (0..4)
            .filter(|&other| other != index)
            .map(|other| format!("\"{}\"", endpoint(other)))
            .collect();
        // Drone 1's detector places its detections with a 12 m uncertainty: a false alarm's
        // zone is 36 m across, a dozen cells.
        let daemon = Daemon::new(
            &format!("fleetdet{id}"),
            sim,
            &format!(
                "{SMALL_AREA}survivors = 2\n\n[detection]\nplaced_sigma_m = 12.0\n\n\
                 [fleet]\nenabled = true\nname = \"{fleet}\"\ndrone_id = {id}\n\
                 listen = [\"{}\"]\nconnect = [{}]\nsilence_timeout_s = 3.0\n\
                 signing_key_file = \"KEYFILE\"\nmembers = [1, 2, 3]\n\
                 take_off_stagger_s = 2.0\nstatus_interval_s = 0.2\n",
                endpoint(index),
                connect.join(", ")
            ),
        );
        daemon.with_fleet_key(KEY_HEX);
        daemons.push(daemon);
    }
    let key_file = daemons[0].dir.join("fleet.key");
    let _children: Vec<Running> = daemons.iter().map(|d| Running(d.spawn())).collect();
    // After the daemons, so that it ends first (at their next message) when the test does.
    let tap = Tap::listen(&fleet, &endpoint(3), &key_file);
    let deadline = Instant::now() + Duration::from_secs(60);
    while !(1..=3).all(|id| tap.phase(id).as_deref() == Some("patrol")) {
        assert!(
            Instant::now() < deadline,
            "the fleet is not patrolling; drone 1 log:\n{}",
            daemons[0].log()
        );
        std::thread::sleep(Duration::from_millis(50));
    }

    // Forgeries, to every drone: a non-member's survivors and false alarm, signed with
    // another key, unsigned, and signed with the fleet's key; a member's id signed with
    // another key. Two survivors are wanted: were any taken, the fleet would go home.
    let forged = |from: u16, seq: u64, east: f64, north: f64, state| Envelope {
        version: WIRE_VERSION,
        fleet: fleet.clone(),
        from: Sender::Drone(from),
        epoch: 1,
        seq,
        sent_unix_s: sarpilot::clock::utc_now_us() as f64 / 1e6,
        body: Body::Detection(WireDetection {
            id: 1 + (seq % 10) as u32,
            position: near_home(east, north),
            sigma_m: 30.0,
            class_id: 0,
            confidence: 0.95,
            state,
        }),
    };
    let fleet_key = [0x6e; 32];
    let other_key = [0x11; 32];
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let args = sarpilot::fleet::ground::BusArgs {
        fleet: fleet.clone(),
        connect: (0..3).map(endpoint).collect(),
        listen: vec![],
        mode: sarpilot::fleet::ground::BusMode::Peer,
        key: None,
    };
    let bus = runtime
        .block_on(sarpilot::fleet::ground::GroundBus::open(&args))
        .expect("the forger's session");
    let refused_everywhere = || {
        daemons.iter().all(|d| {
            let log = d.log();
            log.matches("bad signature").count() >= 2
                && log
                    .matches("unsigned, and this fleet requires signing")
                    .count()
                    >= 2
                && log.contains("drone 99 is not a member")
        })
    };
    // Sent again (as new messages) until every drone has heard them: the forger's session
    // may not have reached all three drones when it first puts.
    for round in 0..5u64 {
        let seq = |i: u64| round * 10 + i;
        runtime.block_on(async {
            for (envelope, key) in [
                (
                    forged(99, seq(0), 20.0, 20.0, DetectionState::Confirmed),
                    Some(&other_key),
                ),
                (
                    forged(99, seq(1), -40.0, 40.0, DetectionState::Confirmed),
                    None,
                ),
                (forged(99, seq(2), 0.0, 0.0, DetectionState::Rejected), None),
                (
                    forged(99, seq(3), 20.0, 20.0, DetectionState::Confirmed),
                    Some(&fleet_key),
                ),
                (
                    forged(2, seq(4), -40.0, 40.0, DetectionState::Confirmed),
                    Some(&other_key),
                ),
            ] {
                sarpilot::fleet::put(&bus.session, &envelope, key)
                    .await
                    .expect("put");
            }
        });
        let until = Instant::now() + Duration::from_secs(3);
        while !refused_everywhere() && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(50));
        }
        if refused_everywhere() {
            break;
        }
    }
    assert!(
        refused_everywhere(),
        "the forgeries were not all heard and refused; drone 2 log:\n{}",
        daemons[1].log()
    );
    let _ = runtime.block_on(async { bus.session.close().await });

    // Drone 1's detector sees something in drone 3's patrol block: drone 1 asks, and the
    // others note a possible detection and search on.
    let grid = sarpilot::planner::Grid::new(Vec2::new(-90.0, -90.0), 180.0, 180.0, 18.0)
        .expect("the small area");
    let block: Vec<Vec2> = grid
        .searchable_cells()
        .filter(|&c| sarpilot::fleet::allocation::patrol_owner(&grid, c, &[1, 2, 3]) == Some(3))
        .map(|c| grid.center(c))
        .collect();
    let mean = block.iter().fold(Vec2::ZERO, |sum, &p| sum + p) * (1.0 / block.len() as f64);
    let zone = block
        .iter()
        .copied()
        .min_by(|a, b| a.distance(mean).total_cmp(&b.distance(mean)))
        .expect("drone 3 has a block");
    let radius_m = 36.0;
    let detector = Detector::open(&daemons[0]);
    detector.send(1, zone.x, zone.y);
    daemons[0].wait_for_log("detection 1 at");
    for daemon in &daemons[1..] {
        daemon.wait_for_log("drone 1 asks about a possible detection 1");
    }
    let answer = |verb: &str, id: &str| {
        let out = sarpilot(&[
            "detection",
            verb,
            id,
            "--via",
            "zenoh",
            "--fleet",
            &fleet,
            "--zenoh-connect",
            &endpoint(0),
            "--fleet-key",
            key_file.to_str().unwrap(),
            "--ground-name",
            "gcs",
        ]);
        assert!(
            out.status.success(),
            "{verb} {id}: {}\n{}",
            String::from_utf8_lossy(&out.stderr),
            daemons[0].log()
        );
    };
    answer("reject", "1");
    let rejected: Vec<Instant> = daemons[1..]
        .iter()
        .map(|d| logged_at(d, "drone 1's detection 1 rejected: a false alarm"))
        .collect();

    // A second detection elsewhere, confirmed: every drone records drone 1's survivor.
    detector.send(2, -50.0, -40.0);
    daemons[0].wait_for_log("detection 2 at");
    answer("confirm", "2");
    for daemon in &daemons[1..] {
        daemon.wait_for_log("drone 1 found survivor 2 at (-50.0, -40.0): 1 found of 2");
    }
    daemons[0].wait_for_log("1 survivor(s) found, searching on");

    // Drones 2 and 3 fly on: 20 more cells each, none in the zone.
    let deadline = Instant::now() + Duration::from_secs(90);
    for (drone, since) in [(2u16, rejected[0]), (3, rejected[1])] {
        // What was on the way when the zone came is not counted.
        let since = since + Duration::from_millis(300);
        loop {
            let looks = tap.looks_after(drone, since);
            let inside: Vec<_> = looks
                .iter()
                // A cell centre on the zone's edge is in or out by the detection's rounding.
                .filter(|p| p.distance(zone) < radius_m - 1.0)
                .collect();
            assert!(
                inside.is_empty(),
                "drone {drone} looked inside the false alarm zone at {zone:?}: {inside:?}"
            );
            if looks.len() >= 20 {
                break;
            }
            assert!(
                Instant::now() < deadline,
                "drone {drone} stopped searching ({} looks); log:\n{}",
                looks.len(),
                daemons[usize::from(drone) - 1].log()
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    for id in 1..=3u16 {
        let phase = tap.phase(id);
        assert!(searching(phase.as_deref()), "drone {id}: {phase:?}");
    }
    // Each drone's record: drone 1's false alarm and its survivor, nothing of the forger's.
    for (index, daemon) in daemons.iter().enumerate() {
        let record = daemon.record().expect("a record");
        let survivors = record["survivors"].as_array().expect("survivors");
        assert_eq!(survivors.len(), 1, "drone {}: {record}", index + 1);
        let zones = record["false_alarms"].as_array().expect("false alarms");
        assert_eq!(zones.len(), 1, "drone {}: {record}", index + 1);
        if index > 0 {
            assert_eq!(survivors[0]["drone"], 1, "{record}");
            assert_eq!(survivors[0]["confirmed_by"], "drone 1", "{record}");
            assert_eq!(zones[0]["drone"], 1, "{record}");
        }
        let log = daemon.log();
        for forged in [
            "drone 99 found",
            "drone 99's detection",
            "drone 99 asks",
            "drone 2 found survivor",
        ] {
            assert!(
                !log.contains(forged),
                "drone {}: {forged}:\n{log}",
                index + 1
            );
        }
    }
}
