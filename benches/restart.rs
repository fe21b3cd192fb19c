//! Restart window: from `kill -9` of a daemon that streams setpoints to a flying ArduCopter
//! (simulated, GUIDED, holding the last target meanwhile) to the first setpoint of the daemon
//! systemd starts again under the unit's restart policy: `RestartSec` (read from
//! `systemd/sarpilot.service`), its `ExecStartPre` check of the configuration, then `run`.
//! systemd is done by hand here (no PID 1 systemd on a build machine), the daemon and the
//! simulated autopilot are processes, and a UDP relay between them timestamps every setpoint.
//! Run with `cargo bench --bench restart`.

#[path = "support/mod.rs"]
mod support;

use sarpilot::sim::stats::quantile;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_sarpilot");
const UNIT: &str = include_str!("../systemd/sarpilot.service");

/// `RestartSec=` of the unit, in seconds (systemd's default 100 ms if it is not set).
fn restart_sec() -> f64 {
    UNIT.lines()
        .find_map(|l| l.strip_prefix("RestartSec="))
        .map_or(0.1, |v| v.trim().parse().expect("RestartSec in seconds"))
}

struct Service {
    config: std::path::PathBuf,
    dir: std::path::PathBuf,
}

impl Service {
    /// ExecStartPre, then ExecStart, as the unit runs them.
    fn start(&self) -> Child {
        let config = self.config.to_str().expect("utf-8 path");
        let checked = Command::new(BIN)
            .args(["check-config", "--config", config])
            .stdout(Stdio::null())
            .status()
            .expect("check-config runs");
        assert!(checked.success(), "the configuration is valid");
        Command::new(BIN)
            .args(["run", "--config", config])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("sarpilot run starts")
    }
}

impl Drop for Service {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Waits for the first setpoint sent at or after `after`.
fn first_setpoint_after(
    setpoints: &mpsc::Receiver<(Instant, sarpilot::geo::Vec2)>,
    after: Instant,
) -> Instant {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let (at, _) = setpoints.recv_timeout(left).expect("setpoints within 60 s");
        if at >= after {
            return at;
        }
    }
}

fn main() {
    let quick = !std::env::args().any(|a| a == "--bench");
    let samples = if quick { 2 } else { 10 };
    let sim_port = support::free_port();
    let relay_port = support::free_port();
    let (setpoint_tx, setpoints) = mpsc::channel();
    support::relay(relay_port, sim_port, setpoint_tx);
    let mut sim = Command::new(BIN)
        .args(["vehicle-sim", "--flavour", "ardupilot", "--speedup", "1"])
        .args(["--listen", &format!("udpin:127.0.0.1:{sim_port}")])
        .stderr(Stdio::null())
        .spawn()
        .expect("vehicle-sim starts");

    let name = format!("sarpilot-bench-restart-{}", std::process::id());
    let dir = std::env::temp_dir().join(&name);
    std::fs::create_dir_all(&dir).expect("state folder");
    let config = dir.join("sarpilot.toml");
    // The shipped configuration's defaults, but for where the autopilot and the state are.
    std::fs::write(
        &config,
        format!(
            "[vehicle]\nurl = \"udpout:127.0.0.1:{relay_port}\"\n[state]\ndir = \"{}\"\n\
             [control]\nauto_start = true\n[ipc]\nservice_root = \"{name}\"\n",
            dir.join("state").display()
        ),
    )
    .expect("config");
    let service = Service { config, dir };

    let restart = Duration::from_secs_f64(restart_sec());
    let mut daemon = service.start();
    // Airborne and patrolling (its status over iceoryx2), then streaming.
    let node = sarpilot::ipc::node("").expect("iceoryx2 node");
    let status = sarpilot::ipc::status_subscriber(&node, &name).expect("status");
    let patrol = sarpilot::mission::Phase::Patrol.code();
    let deadline = Instant::now() + Duration::from_secs(60);
    'patrolling: loop {
        while let Ok(Some(sample)) = status.receive() {
            if sample.payload().0.phase == patrol {
                break 'patrolling;
            }
        }
        assert!(Instant::now() < deadline, "no patrol within 60 s");
        std::thread::sleep(Duration::from_millis(20));
    }
    first_setpoint_after(&setpoints, Instant::now());

    let (mut window_s, mut start_s) = (Vec::new(), Vec::new());
    for i in 0..samples {
        // Kills spread over the autopilot's 1 Hz heartbeat, which a new daemon waits for: a
        // fixed cadence would lock onto its phase.
        std::thread::sleep(Duration::from_secs_f64(3.0 + (f64::from(i) * 0.37) % 1.0));
        let _ = daemon.kill(); // SIGKILL
        let killed = Instant::now();
        let _ = daemon.wait();
        // Restart=on-failure: systemd waits RestartSec, then starts the unit again.
        std::thread::sleep(restart);
        let started = Instant::now();
        daemon = service.start();
        let streaming = first_setpoint_after(&setpoints, started);
        window_s.push((streaming - killed).as_secs_f64());
        start_s.push((streaming - started).as_secs_f64());
    }
    let _ = daemon.kill();
    let _ = daemon.wait();
    let _ = sim.kill();
    let _ = sim.wait();

    let report = |name: &str, mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        println!(
            "restart/{name}: median {:.2} s, min {:.2} s, max {:.2} s over {} restarts",
            quantile(&v, 0.5).unwrap_or(f64::NAN),
            v.first().copied().unwrap_or(f64::NAN),
            v.last().copied().unwrap_or(f64::NAN),
            v.len()
        );
    };
    println!(
        "restart/RestartSec: {:.1} s (systemd/sarpilot.service)",
        restart.as_secs_f64()
    );
    report("kill -9 to streaming", window_s);
    report("process start to streaming", start_s);
}
