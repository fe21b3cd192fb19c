//! The fleet over `sarpilot fleet router`: the network never holds the flight (a daemon
//! takes off and resumes after a restart with the router down, and joins when it comes),
//! forged and replayed messages change nothing, and the ground's tools say what is wrong
//! instead of hanging.

use crate::common::daemon::{Daemon, FleetRouter, Running, SMALL_AREA, VehicleSim, wait_for_log};
use crate::common::{free_tcp_port, near_home, sarpilot};
use sarpilot::fleet::wire::{Body, Envelope, Sender, WIRE_VERSION, WireReport};
use sarpilot::geo::LatLon;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const KEY_HEX: &str = "3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c3c";

fn key() -> [u8; 32] {
    [0x3c; 32]
}

#[test]
fn the_router_down_holds_nothing_and_the_fleet_rejoins_when_it_returns() {
    let fleet = format!("net{}", std::process::id());
    let port = free_tcp_port();
    let sim = VehicleSim::start("px4", &[]);
    let daemon = Daemon::new(
        "fleetnet",
        &sim,
        &format!(
            "{SMALL_AREA}\n[fleet]\nenabled = true\nname = \"{fleet}\"\ndrone_id = 1\n\
             mode = \"client\"\nconnect = [\"tcp/127.0.0.1:{port}\"]\nrequire_signing = false\n"
        ),
    );
    // systemd's notify socket: READY must not wait for the fleet either.
    let socket_path = daemon.dir.join("notify.sock");
    let socket = std::os::unix::net::UnixDatagram::bind(&socket_path).expect("notify socket");
    socket.set_nonblocking(true).expect("non-blocking");
    let mut command = daemon.command();
    command.env("NOTIFY_SOCKET", &socket_path);
    // Power-on with no router: the take-off does not wait for it.
    let started = Instant::now();
    let mut first = Running(command.spawn().expect("sarpilot run starts"));
    daemon.wait_for_phase("patrol");
    eprintln!(
        "router down: patrol {:.1} s after start",
        started.elapsed().as_secs_f64()
    );
    wait_for_log(&daemon, "fleet link not up yet", 1, Duration::from_secs(10));
    let mut buffer = [0u8; 4096];
    let mut ready = false;
    while let Ok(n) = socket.recv(&mut buffer) {
        ready |= String::from_utf8_lossy(&buffer[..n]).contains("READY=1");
    }
    assert!(ready, "no READY with the router down:\n{}", daemon.log());
    assert!(
        !daemon.log().contains("fleet link up"),
        "nothing listens on the router's port: {}",
        daemon.log()
    );
    let log = daemon.log();
    assert!(
        log.contains("is unsigned"),
        "an unsigned fleet is warned about: {log}"
    );

    // kill -9 in flight, and a restart, the router still down: it flies on.
    let _ = first.0.kill();
    let _ = first.0.wait();
    let restarted = Instant::now();
    let _second = Running(daemon.spawn());
    wait_for_log(&daemon, "after a restart", 1, Duration::from_secs(30));
    eprintln!(
        "router down: back in control {:.1} s after the restart",
        restarted.elapsed().as_secs_f64()
    );
    wait_for_log(&daemon, "is unsigned", 2, Duration::from_secs(5));

    // The router comes: the drone joins, and the ground sees it through the router.
    let router_up = Instant::now();
    let router = FleetRouter::start(port);
    wait_for_log(&daemon, "fleet link up", 1, Duration::from_secs(30));
    eprintln!(
        "fleet link up {:.1} s after the router",
        router_up.elapsed().as_secs_f64()
    );
    let bus = [
        "--fleet",
        &fleet,
        "--zenoh-mode",
        "client",
        "--zenoh-connect",
        &router.endpoint,
    ];
    // The ground asks until it hears the drone through the router: how long that takes
    // after the router's return is the rejoin figure.
    let deadline = Instant::now() + Duration::from_secs(30);
    let (table, row) = loop {
        let out = sarpilot(&[&["fleet", "status", "--seconds", "1"][..], &bus[..]].concat());
        let table = String::from_utf8_lossy(&out.stdout).to_string();
        let row = table
            .lines()
            .find(|l| l.trim_start().starts_with('1'))
            .map(str::to_string);
        if let (true, Some(row)) = (out.status.success(), row) {
            break (table, row);
        }
        assert!(
            Instant::now() < deadline,
            "{table}{}\n{}",
            String::from_utf8_lossy(&out.stderr),
            daemon.log()
        );
    };
    eprintln!(
        "the ground hears the drone {:.1} s after the router",
        router_up.elapsed().as_secs_f64()
    );
    assert!(row.contains("patrol") && row.contains(" m "), "{table}");

    // Lost, logged; back on the same port, logged again.
    drop(router);
    wait_for_log(&daemon, "fleet link lost", 1, Duration::from_secs(30));
    let back = Instant::now();
    let _router = FleetRouter::start(port);
    wait_for_log(&daemon, "fleet link up", 2, Duration::from_secs(30));
    eprintln!(
        "fleet link up again {:.1} s after the router's return",
        back.elapsed().as_secs_f64()
    );
    assert!(
        daemon.record().is_some_and(|r| r["phase"] == "patrol"),
        "still patrolling: {:?}",
        daemon.record()
    );
}

/// A message as a drone of `fleet` would send it.
fn envelope(fleet: &str, from: u16, sent_unix_s: f64, body: Body) -> Envelope {
    Envelope {
        version: WIRE_VERSION,
        fleet: fleet.to_string(),
        from: Sender::Drone(from),
        epoch: 1,
        seq: sent_unix_s.to_bits(),
        sent_unix_s,
        body,
    }
}

/// A member's survivor, confirmed: with one wanted, every drone that takes it goes home.
fn survivor(at: LatLon) -> Body {
    Body::Detection(sarpilot::fleet::wire::WireDetection {
        id: 1,
        position: at,
        sigma_m: 5.0,
        class_id: 0,
        confidence: 0.9,
        state: sarpilot::mission::DetectionState::Confirmed,
    })
}

fn now_s() -> f64 {
    sarpilot::clock::utc_now_us() as f64 / 1e6
}

#[test]
fn forged_and_replayed_messages_change_nothing() {
    let fleet = format!("trust{}", std::process::id());
    let port = free_tcp_port();
    let router = FleetRouter::start(port);
    let sim = VehicleSim::start("px4", &[]);
    let daemon = Daemon::new(
        "fleettrust",
        &sim,
        &format!(
            "{SMALL_AREA}\n[fleet]\nenabled = true\nname = \"{fleet}\"\ndrone_id = 1\n\
             mode = \"client\"\nconnect = [\"{}\"]\nsigning_key_file = \"KEYFILE\"\n\
             members = [1, 2]\nmax_clock_offset_s = 1.0\n",
            router.endpoint
        ),
    );
    daemon.with_fleet_key(KEY_HEX);
    // A genuine member's detection, signed, recorded before this flight.
    let inside = near_home(10.0, 10.0);
    let recorded = envelope(&fleet, 2, now_s(), survivor(inside));
    let _child = Running(daemon.spawn());
    daemon.wait_for_phase("patrol");
    wait_for_log(&daemon, "fleet link up", 1, Duration::from_secs(30));

    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let far: LatLon = near_home(16_000.0, 0.0);
    runtime.block_on(async {
        let args = sarpilot::fleet::ground::BusArgs {
            fleet: fleet.clone(),
            connect: vec![router.endpoint.clone()],
            listen: vec![],
            mode: sarpilot::fleet::ground::BusMode::Client,
            key: None,
        };
        let bus = sarpilot::fleet::ground::GroundBus::open(&args)
            .await
            .unwrap();
        let put = |e: Envelope, signed: bool| {
            let session = bus.session.clone();
            async move {
                let key = key();
                sarpilot::fleet::put(&session, &e, signed.then_some(&key))
                    .await
                    .unwrap();
            }
        };
        // Unsigned, from non-member "drone 99", 16 km away: a detection, a claim, a look.
        put(envelope(&fleet, 99, now_s(), survivor(far)), false).await;
        put(envelope(&fleet, 99, now_s(), Body::Claim(inside)), false).await;
        put(envelope(&fleet, 99, now_s(), Body::Looked(inside)), false).await;
        // Signed with the fleet's key, but not a member: a detection, a claim and a look,
        // each refused before it is read.
        put(envelope(&fleet, 99, now_s(), survivor(inside)), true).await;
        put(envelope(&fleet, 99, now_s(), Body::Claim(inside)), true).await;
        put(envelope(&fleet, 99, now_s(), Body::Looked(inside)), true).await;
        // A member, signed, 16 km outside the area.
        put(envelope(&fleet, 2, now_s(), survivor(far)), true).await;
        // The member's detection from before this flight, replayed.
        put(recorded.clone(), true).await;
    });
    wait_for_log(
        &daemon,
        "unsigned, and this fleet requires signing",
        3,
        Duration::from_secs(10),
    );
    wait_for_log(
        &daemon,
        "drone 99 is not a member",
        3,
        Duration::from_secs(10),
    );
    wait_for_log(
        &daemon,
        "outside the search area",
        1,
        Duration::from_secs(10),
    );
    wait_for_log(
        &daemon,
        "from this drone's clock",
        1,
        Duration::from_secs(10),
    );
    let log = daemon.log();
    assert!(!log.contains("found the survivor"), "{log}");
    assert!(
        daemon.record().is_some_and(|r| r["phase"] == "patrol"),
        "still patrolling: {:?}",
        daemon.record()
    );

    // The same channel carries a genuine one: a fresh signed detection from drone 2 counts.
    runtime.block_on(async {
        let args = sarpilot::fleet::ground::BusArgs {
            fleet: fleet.clone(),
            connect: vec![router.endpoint.clone()],
            listen: vec![],
            mode: sarpilot::fleet::ground::BusMode::Client,
            key: None,
        };
        let bus = sarpilot::fleet::ground::GroundBus::open(&args)
            .await
            .unwrap();
        let fresh = envelope(&fleet, 2, now_s(), survivor(inside));
        sarpilot::fleet::put(&bus.session, &fresh, Some(&key()))
            .await
            .unwrap();
    });
    wait_for_log(
        &daemon,
        "drone 2 found the survivor",
        1,
        Duration::from_secs(10),
    );
}

/// A genuine signed report from a member, taken once, recorded off the bus, and replayed
/// into the receiving daemon after it restarted (its replay memory gone, the message still
/// inside the time window): refused, and said why.
#[test]
fn a_message_recorded_before_a_restart_is_refused_after_it() {
    let fleet = format!("restart{}", std::process::id());
    let port = free_tcp_port();
    let router = FleetRouter::start(port);
    let sim = VehicleSim::start("px4", &[]);
    let daemon = Daemon::new(
        "fleetrestart",
        &sim,
        &format!(
            "{SMALL_AREA}\n[fleet]\nenabled = true\nname = \"{fleet}\"\ndrone_id = 1\n\
             mode = \"client\"\nconnect = [\"{}\"]\nsigning_key_file = \"KEYFILE\"\n\
             members = [1, 2]\n",
            router.endpoint
        ),
    );
    daemon.with_fleet_key(KEY_HEX);
    let child = Running(daemon.spawn());
    daemon.wait_for_phase("patrol");
    wait_for_log(&daemon, "fleet link up", 1, Duration::from_secs(30));
    let at = near_home(20.0, 30.0);
    let recorded = envelope(
        &fleet,
        2,
        now_s(),
        Body::Report(WireReport {
            time_unix_s: now_s(),
            observer_id: sarpilot::fleet::FLEET_OBSERVER_BASE + 2,
            sequence: 1,
            lat_deg: at.lat_deg,
            lon_deg: at.lon_deg,
            heading_deg: 90.0,
            speed_mps: None,
            position_sigma_m: None,
            heading_sigma_deg: None,
        }),
    );
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let send = |e: Envelope| {
        runtime.block_on(async {
            let args = sarpilot::fleet::ground::BusArgs {
                fleet: fleet.clone(),
                connect: vec![router.endpoint.clone()],
                listen: vec![],
                mode: sarpilot::fleet::ground::BusMode::Client,
                key: None,
            };
            let bus = sarpilot::fleet::ground::GroundBus::open(&args)
                .await
                .unwrap();
            sarpilot::fleet::put(&bus.session, &e, Some(&key()))
                .await
                .unwrap();
        })
    };
    // Genuine: taken.
    send(recorded.clone());
    wait_for_log(
        &daemon,
        "report from drone 2 of the fleet",
        1,
        Duration::from_secs(10),
    );
    // The daemon restarts (killed, as a crash would), well inside the 30 s window.
    drop(child);
    let _child = Running(daemon.spawn());
    wait_for_log(&daemon, "fleet link up", 2, Duration::from_secs(30));
    send(recorded);
    wait_for_log(
        &daemon,
        "before this drone started",
        1,
        Duration::from_secs(10),
    );
    let log = daemon.log();
    assert_eq!(
        log.matches("report from drone 2 of the fleet").count(),
        1,
        "{log}"
    );
}

/// Runs the binary, killed if it has not ended in `timeout`: (ended, exit code, stderr).
fn run_bounded(args: &[&str], timeout: Duration) -> (bool, Option<i32>, String) {
    let mut child = Command::new(crate::common::daemon::BIN)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sarpilot runs");
    let ended = crate::common::daemon::wait_with_timeout(&mut child, timeout);
    let mut stderr = String::new();
    if let Some(mut pipe) = child.stderr.take() {
        use std::io::Read;
        let _ = pipe.read_to_string(&mut stderr);
    }
    let code = child.try_wait().ok().flatten().and_then(|s| s.code());
    (ended, code, stderr)
}

#[test]
fn the_ground_tools_say_what_is_wrong() {
    let dead = format!("tcp/127.0.0.1:{}", free_tcp_port());
    let fleet = format!("tools{}", std::process::id());
    let status = |mode: &str, endpoint: &str| {
        run_bounded(
            &[
                "fleet",
                "status",
                "--fleet",
                &fleet,
                "--zenoh-mode",
                mode,
                "--zenoh-connect",
                endpoint,
            ],
            Duration::from_secs(30),
        )
    };
    let (ended, code, stderr) = status("client", &dead);
    assert!(ended, "fleet status hung on a dead router");
    assert_ne!(code, Some(0));
    assert!(
        stderr.contains(&format!("router unreachable at {dead}")),
        "{stderr}"
    );
    let (ended, _, stderr) = status("peer", &dead);
    assert!(
        ended && stderr.contains("no drone or router reachable"),
        "{stderr}"
    );
    let (ended, code, stderr) = run_bounded(
        &[
            "report",
            "--via",
            "zenoh",
            "--lat",
            "47.4",
            "--lon",
            "8.5",
            "--heading",
            "10",
            "--fleet",
            &fleet,
            "--zenoh-mode",
            "client",
            "--zenoh-connect",
            &dead,
        ],
        Duration::from_secs(30),
    );
    assert!(ended && code != Some(0), "{stderr}");
    assert!(stderr.contains("router unreachable at"), "{stderr}");
    let answer = |endpoint: &str| {
        run_bounded(
            &[
                "detection",
                "confirm",
                "3",
                "--via",
                "zenoh",
                "--fleet",
                &fleet,
                "--zenoh-mode",
                "client",
                "--zenoh-connect",
                endpoint,
            ],
            Duration::from_secs(30),
        )
    };
    let (ended, code, stderr) = answer(&dead);
    assert!(ended && code != Some(0), "{stderr}");
    assert!(stderr.contains("router unreachable at"), "{stderr}");
    // A router with no drone: the drones are not heard, and it says so.
    let router = FleetRouter::start(free_tcp_port());
    let (ended, code, stderr) = status("client", &router.endpoint);
    assert!(ended && code != Some(0), "{stderr}");
    assert!(stderr.contains("no drone heard"), "{stderr}");
    let (ended, code, stderr) = answer(&router.endpoint);
    assert!(ended && code != Some(0), "{stderr}");
    assert!(stderr.contains("no drone heard on fleet"), "{stderr}");
}
