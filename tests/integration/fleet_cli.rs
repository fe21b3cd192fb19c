//! The ground's tools on the fleet bus against a real daemon over Zenoh: `sarpilot fleet
//! status` shows it, `sarpilot report --via zenoh` reaches it and is confirmed, and a flood
//! of reports on the bus is held in bounded memory while the drone keeps talking.

use crate::common::daemon::{Daemon, Running, SMALL_AREA, VehicleSim};
use crate::common::{free_tcp_port, near_home, sarpilot};
use std::time::{Duration, Instant};

fn rss_kb(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0)
}

#[test]
fn the_ground_sees_the_fleet_reports_to_it_and_a_flood_is_held() {
    let fleet = format!("cli{}", std::process::id());
    let port = free_tcp_port();
    let sim = VehicleSim::start("px4", &[]);
    let daemon = Daemon::new(
        "fleetcli",
        &sim,
        &format!(
            "{SMALL_AREA}\n[fleet]\nenabled = true\nname = \"{fleet}\"\ndrone_id = 4\n\
             listen = [\"tcp/127.0.0.1:{port}\"]\nrequire_signing = false\n"
        ),
    );
    let child = Running(daemon.spawn());
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let bus = ["--fleet", &fleet, "--zenoh-connect", &endpoint];

    // The status table, once the drone has a home and says so.
    let deadline = Instant::now() + Duration::from_secs(30);
    let table = loop {
        let out = sarpilot(&[&["fleet", "status", "--seconds", "1.5"][..], &bus[..]].concat());
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        if out.status.success() && text.contains("patrol") {
            break text;
        }
        assert!(
            Instant::now() < deadline,
            "no patrol in the table: {text}\n{}",
            daemon.log()
        );
    };
    let row = table
        .lines()
        .find(|l| l.trim_start().starts_with('4'))
        .unwrap_or("");
    assert!(row.contains("patrol") && row.contains('%'), "{table}");

    // A report on the bus: the drone takes it and passes it on, which the tool confirms.
    let at = near_home(30.0, 30.0);
    let (lat, lon) = (at.lat_deg.to_string(), at.lon_deg.to_string());
    let report = |heading: &str, observer: &str| {
        sarpilot(
            &[
                &[
                    "report",
                    "--via",
                    "zenoh",
                    "--lat",
                    &lat,
                    "--lon",
                    &lon,
                    "--heading",
                    heading,
                    "--observer",
                    observer,
                ][..],
                &bus[..],
            ]
            .concat(),
        )
    };
    let out = report("45", "3");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("accepted by drone 4"), "{stdout}");
    assert!(daemon.log().contains("via fleet accepted"));
    // The table shows where it flies, how high, to what and for whom: the position, the
    // target and the survivor searched for as points, the altitude, the counts.
    let points = |row: &str| {
        row.split_whitespace()
            .filter(|t| t.split(',').count() == 2 && t.split(',').all(|v| v.parse::<f64>().is_ok()))
            .count()
    };
    let deadline = Instant::now() + Duration::from_secs(30);
    let (table, row) = loop {
        let out = sarpilot(&[&["fleet", "status", "--seconds", "1.5"][..], &bus[..]].concat());
        let table = String::from_utf8_lossy(&out.stdout).to_string();
        let row = table
            .lines()
            .find(|l| l.trim_start().starts_with('4'))
            .unwrap_or("")
            .to_string();
        if points(&row) == 3 {
            break (table, row);
        }
        assert!(
            Instant::now() < deadline,
            "no survivor in the table: {table}"
        );
    };
    for column in ["alt", "target", "survivor", "reports", "detections"] {
        assert!(
            table.lines().next().unwrap_or("").contains(column),
            "{table}"
        );
    }
    assert!(row.contains(" m "), "{table}");
    // Out of the area: refused, and the tool says it was not confirmed.
    let far = near_home(5000.0, 0.0);
    let out = sarpilot(
        &[
            &[
                "report",
                "--via",
                "zenoh",
                "--lat",
                &far.lat_deg.to_string(),
                "--lon",
                &far.lon_deg.to_string(),
                "--heading",
                "10",
                "--observer",
                "5",
            ][..],
            &bus[..],
        ]
        .concat(),
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no drone passed it on"));

    // 100 reports a second for 3 s from one hostile ground station.
    let before = rss_kb(child.0.id());
    let flood = std::thread::spawn({
        let fleet = fleet.clone();
        let endpoint = endpoint.clone();
        move || {
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(1)
                .enable_all()
                .build()
                .unwrap();
            runtime.block_on(async {
                let args = sarpilot::fleet::ground::BusArgs {
                    fleet,
                    connect: vec![endpoint],
                    listen: vec![],
                    mode: sarpilot::fleet::ground::BusMode::Peer,
                    key: None,
                };
                let bus = sarpilot::fleet::ground::GroundBus::open(&args)
                    .await
                    .unwrap();
                assert!(bus.connected(Duration::from_secs(10)).await);
                let mut tick = tokio::time::interval(Duration::from_millis(10));
                for seq in 0..300u32 {
                    tick.tick().await;
                    let report = sarpilot::fleet::wire::WireReport {
                        time_unix_s: sarpilot::clock::utc_now_us() as f64 / 1e6,
                        observer_id: 9,
                        sequence: seq,
                        lat_deg: at.lat_deg,
                        lon_deg: at.lon_deg,
                        heading_deg: f64::from(seq % 360),
                        speed_mps: None,
                        position_sigma_m: None,
                        heading_sigma_deg: None,
                    };
                    bus.report("flood", 1, u64::from(seq), report)
                        .await
                        .unwrap();
                }
                // Three payloads of 32 MB: Zenoh drops each before reassembling it.
                for seq in 0..3u64 {
                    let huge = vec![b' '; 32 << 20];
                    let _ = bus
                        .session
                        .put(
                            sarpilot::fleet::wire::key_expr(
                                &bus.fleet,
                                &sarpilot::fleet::wire::Sender::Drone(7),
                                "status",
                            ),
                            huge,
                        )
                        .await;
                    let _ = seq;
                }
            });
        }
    });
    flood.join().unwrap();
    // Still talking on the bus, memory bounded, and the flood throttled by the gate.
    let out = sarpilot(&[&["fleet", "status", "--seconds", "1.5"][..], &bus[..]].concat());
    assert!(out.status.success(), "{}", daemon.log());
    let after = rss_kb(child.0.id());
    assert!(
        after < before + 20_000,
        "RSS grew from {before} kB to {after} kB"
    );
    let log = daemon.log();
    // None of the 32 MB payloads reached sarpilot's own size check.
    assert!(!log.contains("bytes, the limit is"), "{log}");
    let accepted = log.matches("of observer 9 via fleet accepted").count();
    assert!(
        (1..=10).contains(&accepted),
        "{accepted} of 300 flood reports accepted"
    );
    drop(child);
}

#[test]
fn a_drone_whose_fleet_cannot_open_searches_alone() {
    // Something else holds the port the fleet would listen on.
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    let sim = VehicleSim::start("px4", &[]);
    let daemon = Daemon::new(
        "fleetdown",
        &sim,
        &format!(
            "{SMALL_AREA}\n[virtual_survivor]\nstart_m = [20.0, 20.0]\nheading_deg = 90.0\n\
             speed_mps = 0.0\nobserver_m = [20.0, 20.0]\n\n[fleet]\nenabled = true\n\
             listen = [\"tcp/127.0.0.1:{port}\"]\nrequire_signing = false\n"
        ),
    );
    let mut child = daemon.spawn();
    crate::common::daemon::wait_for_log(
        &daemon,
        "fleet unavailable, searching alone",
        1,
        Duration::from_secs(30),
    );
    // The port freed, the open is retried and the fleet comes up in the same flight.
    drop(taken);
    crate::common::daemon::wait_for_log(&daemon, "open, listening on", 1, Duration::from_secs(30));
    assert!(
        crate::common::daemon::wait_with_timeout(&mut child, Duration::from_secs(90)),
        "did not land:\n{}",
        daemon.log()
    );
    let log = daemon.log();
    assert!(log.contains("survivor found"), "{log}");
}

#[test]
fn check_config_refuses_bad_fleet_settings_and_keygen_writes_a_private_key() {
    use std::os::unix::fs::PermissionsExt;
    let dir = std::env::temp_dir().join(format!("sarpilot-fleetcheck-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let key = dir.join("fleet.key");
    let out = sarpilot(&["fleet", "keygen", key.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mode = std::fs::metadata(&key).unwrap().permissions().mode();
    assert_eq!(mode & 0o777, 0o600);
    // Never over an existing key.
    assert!(
        !sarpilot(&["fleet", "keygen", key.to_str().unwrap()])
            .status
            .success()
    );
    let short = dir.join("short.key");
    std::fs::write(&short, [1u8; 16]).unwrap();
    std::fs::set_permissions(&short, std::fs::Permissions::from_mode(0o600)).unwrap();
    let open = dir.join("open.key");
    std::fs::copy(&key, &open).unwrap();
    std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o644)).unwrap();
    let check = |fleet: &str| {
        let path = dir.join("sarpilot.toml");
        std::fs::write(
            &path,
            format!(
                "[state]\ndir = \"{}\"\n\n[fleet]\nenabled = true\n{fleet}\n",
                dir.join("state").display()
            ),
        )
        .unwrap();
        let out = sarpilot(&["check-config", "--config", path.to_str().unwrap()]);
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    };
    let peer = "connect = [\"tcp/10.0.0.2:7447\"]";
    let good = format!("{peer}\nsigning_key_file = \"{}\"", key.display());
    let (code, stderr) = check(&good);
    assert_eq!(code, Some(0), "{stderr}");
    let cases = [
        (peer.to_string(), "sarpilot fleet keygen"),
        (format!("{peer}\nsigning_key_file = \"{}\"", short.display()), "fleet.signing_key_file"),
        (format!("{peer}\nsigning_key_file = \"{}\"", open.display()), "fleet.signing_key_file"),
        (
            format!("{peer}\nsigning_key_file = \"{}\"", dir.join("none.key").display()),
            "fleet.signing_key_file",
        ),
        (
            "connect = [\"tcp/10.0.0.2:99999\"]\nrequire_signing = false".to_string(),
            "1-65535",
        ),
        ("connect = [\"garbage\"]\nrequire_signing = false".into(), "only tcp"),
        ("connect = [\"quic/10.0.0.2:7447\"]\nrequire_signing = false".into(), "only tcp"),
        (
            "mode = \"client\"\nconnect = [\"tcp/10.0.0.2:7447\"]\nlisten = [\"tcp/127.0.0.1:7447\"]\nrequire_signing = false".into(),
            "a client does not listen",
        ),
        (
            format!("{peer}\nrequire_signing = false\nzenoh_config = \"{}\"", dir.join("none.json5").display()),
            "fleet.zenoh_config",
        ),
    ];
    for (fleet, reason) in cases {
        let (code, stderr) = check(&fleet);
        assert_eq!(code, Some(78), "{fleet}: {stderr}");
        assert!(stderr.contains(reason), "{fleet}: {stderr}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
