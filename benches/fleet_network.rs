//! The fleet's network never holds the flight: with the router down a daemon at power-on
//! takes off as fast as one with the fleet off, and one restarted in flight streams
//! setpoints as soon; once the router is back, the drone joins and the ground sees it.
//!
//! Processes, as on board: `sarpilot vehicle-sim` (PX4, at the wall clock's speed), `sarpilot
//! run` with the fleet off or a client of a router that is down (signed, as shipped), and
//! `sarpilot fleet router`. A UDP relay between the daemon and the autopilot timestamps
//! every setpoint on the wire; the phase is read from the mission record, which the daemon
//! writes at each change. Measured:
//! - power-on (the daemon's process start, the autopilot up) to the first setpoint and to
//!   the patrol, the fleet off and the router down;
//! - `kill -9` in flight and a restart, the router down (and the fleet off, to compare):
//!   the process start to the first setpoint;
//! - the router's start to the daemon's `fleet link up` and to the ground's first status of
//!   the drone, through the router (the session `sarpilot fleet status` opens), the router
//!   having been down long enough for the daemon to log the loss.
//!
//! Run with `cargo bench --bench fleet_network` (two samples of each without `--bench`).

#[path = "support/mod.rs"]
mod support;

use sarpilot::sim::stats::quantile;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_sarpilot");
const KEY_HEX: &str = "6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b6b";

/// A process killed (SIGKILL) and reaped when dropped.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// One simulated autopilot behind a relay, and the folder of the daemon that flies it.
struct Vehicle {
    _sim: Killed,
    setpoints: mpsc::Receiver<(Instant, sarpilot::geo::Vec2)>,
    dir: std::path::PathBuf,
    config: std::path::PathBuf,
}

/// How the daemon's fleet is set.
#[derive(Clone, Copy, PartialEq)]
enum Fleet {
    Off,
    /// A client of the router on this port.
    Client(u16),
}

impl Vehicle {
    fn start(name: &str, fleet: Fleet) -> Self {
        let sim_port = support::free_port();
        let relay_port = support::free_port();
        let (setpoint_tx, setpoints) = mpsc::channel();
        support::relay(relay_port, sim_port, setpoint_tx);
        let sim = Killed(
            Command::new(BIN)
                .args(["vehicle-sim", "--flavour", "px4", "--speedup", "1"])
                .args(["--listen", &format!("udpin:127.0.0.1:{sim_port}")])
                .stderr(Stdio::null())
                .spawn()
                .expect("vehicle-sim starts"),
        );
        let root = format!("sarpilot-bench-fleet-{name}-{}", std::process::id());
        let dir = std::env::temp_dir().join(&root);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("state folder");
        let fleet = match fleet {
            Fleet::Off => String::new(),
            Fleet::Client(port) => {
                use std::os::unix::fs::PermissionsExt;
                let key = dir.join("fleet.key");
                std::fs::write(&key, KEY_HEX).expect("key file");
                std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600))
                    .expect("key mode");
                format!(
                    "[fleet]\nenabled = true\nname = \"bench\"\ndrone_id = 1\nmode = \"client\"\n\
                     connect = [\"tcp/127.0.0.1:{port}\"]\nsigning_key_file = \"{}\"\n",
                    key.display()
                )
            }
        };
        let config = dir.join("sarpilot.toml");
        // The shipped configuration's defaults, but for where the autopilot and the state are.
        std::fs::write(
            &config,
            format!(
                "[vehicle]\nurl = \"udpout:127.0.0.1:{relay_port}\"\n[state]\ndir = \"{}\"\n\
                 [control]\nauto_start = true\n[ipc]\nservice_root = \"{root}\"\n{fleet}",
                dir.join("state").display()
            ),
        )
        .expect("config");
        // The autopilot is up before the companion computer's daemon starts.
        std::thread::sleep(Duration::from_millis(500));
        Self {
            _sim: sim,
            setpoints,
            dir,
            config,
        }
    }

    fn log_path(&self) -> std::path::PathBuf {
        self.dir.join("daemon.log")
    }

    /// `sarpilot run`, its log appended to the folder's.
    fn run(&self) -> Killed {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(self.log_path())
            .expect("log file");
        Killed(
            Command::new(BIN)
                .args(["run", "--config", self.config.to_str().expect("utf-8 path")])
                .env("RUST_LOG", "info")
                .stdout(Stdio::null())
                .stderr(Stdio::from(log))
                .spawn()
                .expect("sarpilot run starts"),
        )
    }

    fn log(&self) -> String {
        std::fs::read_to_string(self.log_path()).unwrap_or_default()
    }

    fn phase(&self) -> Option<String> {
        let text = std::fs::read_to_string(self.dir.join("state/mission.json")).ok()?;
        let record: serde_json::Value = serde_json::from_str(&text).ok()?;
        record["phase"].as_str().map(str::to_string)
    }

    /// When the record first says `phase`, polled every 5 ms.
    fn wait_for_phase(&self, phase: &str) -> Instant {
        let deadline = Instant::now() + Duration::from_secs(120);
        while self.phase().as_deref() != Some(phase) {
            assert!(Instant::now() < deadline, "no {phase} within 120 s");
            std::thread::sleep(Duration::from_millis(5));
        }
        Instant::now()
    }

    /// When the log first holds `text` `count` times, polled every 5 ms.
    fn wait_for_log(&self, text: &str, count: usize) -> Instant {
        let deadline = Instant::now() + Duration::from_secs(60);
        while self.log().matches(text).count() < count {
            assert!(
                Instant::now() < deadline,
                "{text:?} not logged {count} times:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        Instant::now()
    }

    /// The first setpoint on the wire at or after `after`.
    fn first_setpoint_after(&self, after: Instant) -> Instant {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let (at, _) = self
                .setpoints
                .recv_timeout(left)
                .expect("setpoints within 60 s");
            if at >= after {
                return at;
            }
        }
    }
}

impl Drop for Vehicle {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// `sarpilot fleet router` on `port`, once it says it listens.
fn router(port: u16) -> Killed {
    use std::io::BufRead;
    let mut child = Command::new(BIN)
        .args([
            "fleet",
            "router",
            "--listen",
            &format!("tcp/127.0.0.1:{port}"),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("sarpilot fleet router starts");
    let stdout = child.stdout.take().expect("piped");
    let child = Killed(child);
    let mut line = String::new();
    let _ = std::io::BufReader::new(stdout).read_line(&mut line);
    assert!(line.contains("listening"), "the router: {line:?}");
    child
}

/// The ground's first status from drone 1 through the router on `port`, as `sarpilot fleet
/// status` opens its session (signed, a client); `None` if none in `window`.
fn ground_hears_drone(port: u16, window: Duration) -> Option<Instant> {
    let dir = std::env::temp_dir().join(format!(
        "sarpilot-bench-fleet-ground-{}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).ok()?;
    let key = dir.join("fleet.key");
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::write(&key, KEY_HEX).ok()?;
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).ok()?;
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .ok()?;
    let heard = runtime.block_on(async {
        let args = sarpilot::fleet::ground::BusArgs {
            fleet: "bench".into(),
            connect: vec![format!("tcp/127.0.0.1:{port}")],
            listen: vec![],
            mode: sarpilot::fleet::ground::BusMode::Client,
            key: Some(key.clone()),
        };
        let bus = sarpilot::fleet::ground::GroundBus::open(&args).await.ok()?;
        let mut heard = None;
        let _ = bus
            .listen(window, async { anyhow::Ok(()) }, |envelope, at| {
                let status = matches!(envelope.body, sarpilot::fleet::wire::Body::Status(_));
                if status && envelope.from == sarpilot::fleet::wire::Sender::Drone(1) {
                    heard = Some(at);
                }
                heard.is_none()
            })
            .await;
        let _ = bus.session.close().await;
        heard
    });
    let _ = std::fs::remove_dir_all(&dir);
    heard
}

fn seconds(from: Instant, to: Instant) -> f64 {
    to.saturating_duration_since(from).as_secs_f64()
}

fn report(name: &str, mut v: Vec<f64>) {
    v.sort_by(f64::total_cmp);
    println!(
        "fleet_network/{name}: median {:.2} s, min {:.2} s, max {:.2} s over {} runs",
        quantile(&v, 0.5).unwrap_or(f64::NAN),
        v.first().copied().unwrap_or(f64::NAN),
        v.last().copied().unwrap_or(f64::NAN),
        v.len()
    );
}

fn main() {
    let quick = !std::env::args().any(|a| a == "--bench");
    let samples: u32 = if quick { 2 } else { 5 };
    // Nothing listens here while the router is down.
    let router_port = support::free_port();

    // Power-on: a fresh autopilot on the ground each run, the fleet off and then a client
    // of the router that is down, in turn so that the machine's load falls alike on both.
    let mut power_on: [(Vec<f64>, Vec<f64>); 2] = Default::default();
    for i in 0..samples {
        for (which, fleet) in [Fleet::Off, Fleet::Client(router_port)]
            .into_iter()
            .enumerate()
        {
            let vehicle = Vehicle::start(&format!("poweron{i}-{which}"), fleet);
            let started = Instant::now();
            let _daemon = vehicle.run();
            let setpoint = vehicle.first_setpoint_after(started);
            let patrol = vehicle.wait_for_phase("patrol");
            power_on[which].0.push(seconds(started, setpoint));
            power_on[which].1.push(seconds(started, patrol));
            if fleet != Fleet::Off {
                assert!(
                    !vehicle.log().contains("fleet link up"),
                    "nothing listens on the router's port"
                );
            }
        }
    }

    // In flight: kill -9 and restart at once, the router down (and the fleet off).
    let mut restart: [Vec<f64>; 2] = Default::default();
    for (which, fleet) in [Fleet::Off, Fleet::Client(router_port)]
        .into_iter()
        .enumerate()
    {
        let vehicle = Vehicle::start(&format!("restart{which}"), fleet);
        let mut daemon = vehicle.run();
        vehicle.wait_for_phase("patrol");
        for i in 0..samples {
            // Kills spread over the autopilot's 1 Hz heartbeat, which a new daemon waits
            // for: a fixed cadence would lock onto its phase.
            std::thread::sleep(Duration::from_secs_f64(3.0 + (f64::from(i) * 0.37) % 1.0));
            drop(daemon); // SIGKILL
            let started = Instant::now();
            daemon = vehicle.run();
            restart[which].push(seconds(started, vehicle.first_setpoint_after(started)));
        }
        drop(daemon);
    }

    // The router's return: the drone patrols with the router down, the router starts, the
    // daemon links up and the ground hears it; then the router goes down again until the
    // daemon has logged the loss, for the next sample.
    let (mut link_up, mut ground_sees) = (Vec::new(), Vec::new());
    {
        let vehicle = Vehicle::start("router", Fleet::Client(router_port));
        let _daemon = vehicle.run();
        vehicle.wait_for_phase("patrol");
        for i in 0..samples {
            // Down a while longer each time: the client's retry backs off to once a second.
            std::thread::sleep(Duration::from_secs_f64(1.0 + 0.6 * f64::from(i)));
            let nth = link_up.len() + 1;
            let started = Instant::now();
            let up = router(router_port);
            let heard = std::thread::scope(|s| {
                let ground = s.spawn(|| ground_hears_drone(router_port, Duration::from_secs(30)));
                link_up.push(seconds(started, vehicle.wait_for_log("fleet link up", nth)));
                ground.join().expect("the ground's thread")
            });
            ground_sees.push(seconds(started, heard.expect("the ground hears the drone")));
            drop(up);
            vehicle.wait_for_log("fleet link lost", nth);
        }
    }

    report(
        "power-on to the first setpoint, fleet off",
        power_on[0].0.clone(),
    );
    report(
        "power-on to the first setpoint, router down",
        power_on[1].0.clone(),
    );
    report("power-on to patrol, fleet off", power_on[0].1.clone());
    report("power-on to patrol, router down", power_on[1].1.clone());
    report(
        "restart in flight to the first setpoint, fleet off",
        restart[0].clone(),
    );
    report(
        "restart in flight to the first setpoint, router down",
        restart[1].clone(),
    );
    report("router start to fleet link up", link_up);
    report("router start to the ground hearing the drone", ground_sees);
}
