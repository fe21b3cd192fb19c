//! `sarpilot run` end to end against `sarpilot vehicle-sim`: two processes, MAVLink over UDP
//! on 127.0.0.1, the daemon's log read back from its stderr.

use crate::common::daemon::{BIN, Daemon, Running, SMALL_AREA, VehicleSim, wait_with_timeout};
use std::process::Command;
use std::time::{Duration, Instant};

/// A survivor standing at (20, 20), reported there at once, never seen by the camera: a
/// search that goes on until stopped.
const STANDING_SURVIVOR: &str = "[virtual_survivor]
start_m = [20.0, 20.0]
heading_deg = 90.0
speed_mps = 0.0
observer_m = [20.0, 20.0]
visible = false
";

/// SIGTERM, then the daemon's whole log once it has exited.
fn stop_and_read(daemon: &Daemon, child: &mut std::process::Child) -> String {
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let finished = wait_with_timeout(child, Duration::from_secs(30));
    let log = daemon.log();
    assert!(finished, "{log}");
    log
}

/// What the latest start of the daemon logged.
fn last_life(log: &str) -> &str {
    &log[log.rfind("starting, logging").unwrap_or(0)..]
}

fn assert_logged(log: &str, needles: &[&str]) {
    for needle in needles {
        assert!(log.contains(needle), "missing {needle:?} in:\n{log}");
    }
}

#[test]
fn a_report_leads_to_a_find_a_return_and_a_landing() {
    let sim = VehicleSim::start("px4", &[]);
    let daemon = Daemon::new(
        "found",
        &sim,
        &format!(
            "{SMALL_AREA}
[virtual_survivor]
start_m = [40.0, 35.0]
heading_deg = 30.0
speed_mps = 1.0
observer_m = [40.0, 35.0]
observer_radius_m = 10.0
time_scale = 5.0
"
        ),
    );
    let log = daemon.run(Duration::from_secs(90));
    assert_logged(
        &log,
        &[
            "phase preflight -> taking-off",
            "report accepted",
            "-> dash",
            "survivor found at",
            "-> returning: survivor found",
            "-> landed: on the ground and disarmed",
            "mission ended in phase landed",
        ],
    );
    assert!(
        daemon.record().is_none(),
        "a finished mission clears its record"
    );
}

#[test]
fn failsafe_autopilot_link_loss() {
    let sim = VehicleSim::start("px4", &[]);
    let daemon = Daemon::new(
        "link-loss",
        &sim,
        &format!("{SMALL_AREA}\n[failsafe]\nlink_regained_grace_s = 1.0\n"),
    );
    let mut child = daemon.spawn();
    // Wait for the patrol, then freeze the autopilot process for 5 s.
    daemon.wait_for_phase("patrol");
    sim.signal("-STOP");
    std::thread::sleep(Duration::from_secs(5));
    sim.signal("-CONT");
    let finished = wait_with_timeout(&mut child, Duration::from_secs(90));
    let log = daemon.log();
    assert!(finished, "{log}");
    assert_logged(
        &log,
        &[
            "autopilot link lost: setpoints stopped",
            "-> link-lost",
            "-> returning: autopilot link was lost",
            "-> landed",
        ],
    );
}

#[test]
fn operator_abort_returns_home() {
    let sim = VehicleSim::start("px4", &[]);
    let daemon = Daemon::new("abort", &sim, SMALL_AREA);
    let mut child = daemon.spawn();
    daemon.wait_for_phase("patrol");
    let _ = Command::new("kill")
        .args(["-USR1", &child.id().to_string()])
        .status();
    let finished = wait_with_timeout(&mut child, Duration::from_secs(90));
    let log = daemon.log();
    assert!(finished, "{log}");
    assert_logged(
        &log,
        &[
            "operator Abort",
            "-> returning: operator abort",
            "-> landed",
        ],
    );
}

#[test]
fn sighup_reloads_the_failsafe_limits_in_flight() {
    let sim = VehicleSim::start("ardupilot", &[]);
    let daemon = Daemon::new("sighup", &sim, SMALL_AREA);
    let mut child = daemon.spawn();
    daemon.wait_for_phase("patrol");
    // A bad edit is rejected whole; a good one tightens the flight-time limit at once.
    let good = std::fs::read_to_string(&daemon.config).unwrap();
    std::fs::write(
        &daemon.config,
        format!("{good}\n[failsafe]\nflight_time_limit_s = -1.0\n"),
    )
    .unwrap();
    let _ = Command::new("kill")
        .args(["-HUP", &child.id().to_string()])
        .status();
    // The second edit only once the first has been read: two SIGHUPs close together
    // could be handled as one, and the bad file never seen.
    daemon.wait_for_log("rejected, keeping the running configuration");
    std::fs::write(
        &daemon.config,
        format!("{good}\n[failsafe]\nflight_time_limit_s = 1.0\n"),
    )
    .unwrap();
    let _ = Command::new("kill")
        .args(["-HUP", &child.id().to_string()])
        .status();
    let finished = wait_with_timeout(&mut child, Duration::from_secs(90));
    let log = daemon.log();
    assert!(finished, "{log}");
    assert_logged(
        &log,
        &[
            "rejected, keeping the running configuration",
            "failsafe limits reloaded",
            "failsafe flight-time",
            "-> landed",
        ],
    );
}

#[test]
fn kill_9_mid_search_then_restart_resumes_without_reflying_cells() {
    // ArduPilot GUIDED holds the last target while the daemon is dead.
    let sim = VehicleSim::start("ardupilot", &[]);
    let daemon = Daemon::new(
        "restart",
        &sim,
        &format!(
            "{SMALL_AREA}
[state]
resume = \"search\"

{STANDING_SURVIVOR}"
        )
        .replace("[state]\nresume", "[state_extra]\nresume"),
    );
    // The base config already has [state]; put the policy there instead.
    let text = std::fs::read_to_string(&daemon.config)
        .unwrap()
        .replace("[state_extra]\nresume = \"search\"\n", "")
        .replace("[state]\n", "[state]\nresume = \"search\"\n");
    std::fs::write(&daemon.config, text).unwrap();

    let mut first = daemon.spawn();
    // Searching for the survivor's report, then a second report (no phase change) is in the
    // record at once; the cells searched for it are what the restart must keep.
    let searching = |sightings: usize| {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            if let Some(r) = daemon.record()
                && r["phase"] == "search"
                && r["sightings"].as_array().map(Vec::len) == Some(sightings)
                && r["searched"].as_array().is_some_and(|s| s.len() >= 3)
            {
                break r;
            }
            assert!(
                Instant::now() < deadline,
                "no search for {sightings} reports: {:?}",
                daemon.record()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    searching(1);
    let out = Command::new(BIN)
        .args([
            "report",
            "--via",
            "ipc",
            "--ipc-root",
            &daemon.ipc_root,
            "--ipc-directory",
            &daemon.ipc_directory,
            "--observer",
            "77",
            "--lat",
            "47.3978",
            "--lon",
            "8.5457",
            "--heading",
            "180",
        ])
        .output()
        .expect("sarpilot report runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let before = searching(2);
    let _ = first.kill(); // SIGKILL
    let _ = first.wait();
    let cell = |v: &serde_json::Value| (v["col"].as_u64().unwrap(), v["row"].as_u64().unwrap());
    let searched: std::collections::BTreeSet<_> = before["searched"]
        .as_array()
        .unwrap()
        .iter()
        .map(cell)
        .collect();

    let mut second = daemon.spawn();
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut seen_targets = Vec::new();
    let resumed: serde_json::Value;
    loop {
        if let Some(r) = daemon.record()
            && r["searched"]
                .as_array()
                .is_some_and(|s| s.len() >= searched.len() + 4)
        {
            let now: std::collections::BTreeSet<_> =
                r["searched"].as_array().unwrap().iter().map(cell).collect();
            assert!(
                now.is_superset(&searched),
                "the first life's cells are kept"
            );
            assert_eq!(
                r["sightings"].as_array().map(Vec::len),
                Some(2),
                "both reports are kept"
            );
            resumed = r;
            break;
        }
        if let Some(r) = daemon.record()
            && let Some(t) = r["target"].as_object()
        {
            seen_targets.push((t["x"].as_f64().unwrap(), t["y"].as_f64().unwrap()));
        }
        if Instant::now() > deadline {
            let _ = second.kill();
            wait_with_timeout(&mut second, Duration::from_secs(1));
            let log = daemon.log();
            panic!("the search did not resume: {:?}\n{log}", daemon.record());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // No target of the second life is a cell the first life searched (18 m cells from -90).
    for (x, y) in seen_targets {
        let c = (((x + 90.0) / 18.0) as u64, ((y + 90.0) / 18.0) as u64);
        assert!(!searched.contains(&c), "re-flew {c:?}");
    }
    // Stop it: SIGTERM returns the vehicle home.
    let _ = Command::new("kill")
        .args(["-TERM", &second.id().to_string()])
        .status();
    let finished = wait_with_timeout(&mut second, Duration::from_secs(30));
    let log = daemon.log();
    assert!(finished, "{log}");
    // The second life's clock goes on from the first's: its reports keep their ages (on a
    // clock begun again at 0 they were made in the future).
    let r = resumed;
    let clock = |v: &serde_json::Value| v["mission_time_s"].as_f64().unwrap_or(-1.0);
    let latest_report = r["sightings"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|s| s["sighting"]["time_s"].as_f64())
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        clock(&r) > clock(&before) && clock(&r) > latest_report,
        "the clock began again: {} after {}, reports at up to {latest_report}",
        clock(&r),
        clock(&before)
    );
    assert_logged(
        &log,
        &[
            "found a mission record in phase search",
            "resuming the search after a restart",
            "-> returning: daemon shutting down",
        ],
    );
}

/// A daemon restarted over a flying vehicle with its record gone (a wiped or corrupt state
/// folder) must not arm and take off again: it takes control where the vehicle is and, with
/// the default `resume = "search"`, patrols from there; SIGTERM then brings it home.
#[test]
fn restarted_in_the_air_without_a_record_it_never_takes_off_again() {
    let sim = VehicleSim::start("ardupilot", &[]);
    let daemon = Daemon::new("air-restart", &sim, SMALL_AREA);
    let mut first = daemon.spawn();
    daemon.wait_for_phase("patrol");
    let _ = first.kill(); // SIGKILL: GUIDED holds the last target.
    let _ = first.wait();
    std::fs::remove_dir_all(daemon.dir.join("state")).unwrap();

    let mut second = daemon.spawn();
    daemon.wait_for_phase("patrol");
    let log = stop_and_read(&daemon, &mut second);
    let second_life = last_life(&log);
    assert_logged(
        second_life,
        &[
            "vehicle found flying",
            "-> patrol: found flying: patrolling from here",
            "-> returning: daemon shutting down",
        ],
    );
    assert!(!second_life.contains("-> taking-off"), "{second_life}");
    assert!(!second_life.contains("-> preflight"), "{second_life}");
}

/// A record that no longer fits the configuration (its report lies outside a shrunk area)
/// must not make every start fail, a restart loop with the drone in the air: it is set
/// aside and the flying vehicle taken in hand as with no record.
#[test]
fn a_record_that_no_longer_fits_is_set_aside_not_a_crash_loop() {
    let sim = VehicleSim::start("ardupilot", &[]);
    let daemon = Daemon::new(
        "no-fit",
        &sim,
        &format!(
            "{SMALL_AREA}
{STANDING_SURVIVOR}"
        ),
    );
    let mut first = daemon.spawn();
    daemon.wait_for_phase("search");
    let _ = first.kill();
    let _ = first.wait();
    // The area shrinks to its south-west corner: the report at (20, 20) is outside it.
    let text = std::fs::read_to_string(&daemon.config)
        .unwrap()
        .replace("width_m = 180.0", "width_m = 60.0")
        .replace("height_m = 180.0", "height_m = 60.0")
        .replace(STANDING_SURVIVOR, "");
    std::fs::write(&daemon.config, text).unwrap();

    let mut second = daemon.spawn();
    let deadline = Instant::now() + Duration::from_secs(30);
    while !last_life(&daemon.log()).contains("vehicle found flying") {
        assert!(Instant::now() < deadline, "{}", daemon.log());
        assert!(
            second.try_wait().unwrap().is_none(),
            "the daemon exited: {}",
            daemon.log()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        second.try_wait().unwrap().is_none(),
        "the daemon exited: {}",
        daemon.log()
    );
    let log = stop_and_read(&daemon, &mut second);
    let second_life = last_life(&log);
    assert_logged(
        second_life,
        &["does not fit the configuration", "vehicle found flying"],
    );
    assert!(!second_life.contains("-> taking-off"), "{second_life}");
    assert!(
        std::fs::read_dir(daemon.dir.join("state"))
            .unwrap()
            .any(|e| e
                .unwrap()
                .file_name()
                .to_string_lossy()
                .contains("rejected")),
        "the record is kept aside"
    );
}

/// A normal start on an autopilot that is not ready at boot for a while, as both are: the
/// daemon waits for the pre-arm checks in SYS_STATUS, and nothing in its log is an ERROR.
fn a_normal_start_logs_no_error(flavour: &str) {
    let sim = VehicleSim::start(flavour, &["--prearm-delay-s", "15"]);
    let daemon = Daemon::new(
        &format!("no-error-{flavour}"),
        &sim,
        &format!("{SMALL_AREA}\n[failsafe]\nflight_time_limit_s = 8.0\n"),
    );
    let log = daemon.run(Duration::from_secs(90));
    assert_logged(
        &log,
        &[
            "waiting for the autopilot's own pre-arm checks",
            "phase preflight -> taking-off",
            "-> landed",
        ],
    );
    assert!(!log.contains(" ERROR "), "{log}");
    assert!(!log.contains("ARM_REFUSED"), "{log}");
}

#[test]
fn a_normal_start_on_px4_logs_no_error() {
    a_normal_start_logs_no_error("px4");
}

#[test]
fn a_normal_start_on_ardupilot_logs_no_error() {
    a_normal_start_logs_no_error("ardupilot");
}

/// systemd's contract (`Type=notify`): READY as soon as the daemon serves, whether or not the
/// flight controller is on (a start waiting on hardware would be timed out and restarted by
/// systemd every 90 s), and the link's arrival as a STATUS.
#[test]
fn systemd_hears_ready_with_the_autopilot_off_and_the_link_once_it_is_up() {
    use std::os::unix::net::UnixDatagram;
    let sim = VehicleSim::start("px4", &[]);
    // The flight controller off: stopped before the daemon starts.
    sim.signal("-STOP");
    let daemon = Daemon::new("notify", &sim, SMALL_AREA);
    let socket_path = daemon.dir.join("notify.sock");
    let socket = UnixDatagram::bind(&socket_path).expect("notify socket");
    socket
        .set_read_timeout(Some(Duration::from_secs(1)))
        .expect("timeout");
    let mut command = daemon.command();
    command.env("NOTIFY_SOCKET", &socket_path);
    let _running = Running(command.spawn().expect("sarpilot run starts"));
    let mut heard = Vec::new();
    let mut wait_for = |wanted: &str, within: Duration| {
        let deadline = Instant::now() + within;
        let mut buffer = [0u8; 4096];
        while Instant::now() < deadline {
            if let Ok(n) = socket.recv(&mut buffer) {
                let datagram = String::from_utf8_lossy(&buffer[..n]).to_string();
                let found = datagram.contains(wanted);
                heard.push(datagram);
                if found {
                    return heard.clone();
                }
            }
        }
        panic!(
            "no {wanted:?} within {within:?}; heard {heard:?}\n{}",
            daemon.log()
        );
    };
    let before_link = wait_for("READY=1", Duration::from_secs(20));
    let ready = before_link.last().expect("the READY datagram");
    assert!(
        ready.contains("STATUS=waiting for the autopilot link"),
        "{ready}"
    );
    assert!(
        !before_link.iter().any(|d| d.contains("autopilot link up")),
        "{before_link:?}"
    );
    sim.signal("-CONT");
    wait_for("STATUS=autopilot link up", Duration::from_secs(20));
}

/// `level` in the file, applied by SIGHUP, where the log goes to stderr (a daemon run by hand,
/// or `output = "stderr"`): raised from info to debug, the debug lines follow.
#[test]
fn sighup_raises_the_log_level_on_stderr() {
    let sim = VehicleSim::start("px4", &[]);
    let daemon = Daemon::new(
        "sighup-level",
        &sim,
        &format!("{SMALL_AREA}\n[log]\noutput = \"stderr\"\nlevel = \"info\"\n"),
    );
    let mut command = daemon.command();
    command.env_remove("RUST_LOG");
    let mut child = command.spawn().expect("sarpilot run starts");
    daemon.wait_for_phase("patrol");
    assert!(!daemon.log().contains("DEBUG"), "{}", daemon.log());
    let info = std::fs::read_to_string(&daemon.config).unwrap();
    std::fs::write(
        &daemon.config,
        info.replace("level = \"info\"", "level = \"debug\""),
    )
    .unwrap();
    let pid = child.id().to_string();
    let _ = Command::new("kill").args(["-HUP", &pid]).status();
    daemon.wait_for_log("SIGHUP: reloaded");
    // A phase change's text to the ground is a debug line.
    let _ = Command::new("kill").args(["-USR1", &pid]).status();
    crate::common::daemon::wait_for_log(&daemon, "DEBUG", 1, Duration::from_secs(30));
    let log = stop_and_read(&daemon, &mut child);
    let after = &log[log.find("SIGHUP: reloaded").expect("reloaded")..];
    assert!(after.contains("DEBUG"), "{after}");
}
