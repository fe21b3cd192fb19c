//! `sarpilot run` and `sarpilot vehicle-sim` as processes, for the end-to-end tests.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub const BIN: &str = env!("CARGO_BIN_EXE_sarpilot");

pub struct VehicleSim {
    pub child: Child,
    pub port: u16,
}

impl VehicleSim {
    pub fn start(flavour: &str, extra: &[&str]) -> Self {
        let port = super::free_udp_port();
        let listen = format!("udpin:127.0.0.1:{port}");
        let mut args = vec![
            "vehicle-sim",
            "--listen",
            &listen,
            "--flavour",
            flavour,
            "--speedup",
            "5",
        ];
        args.extend_from_slice(extra);
        let child = Command::new(BIN)
            .args(&args)
            .stderr(Stdio::null())
            .spawn()
            .expect("vehicle-sim starts");
        Self { child, port }
    }

    pub fn signal(&self, signal: &str) {
        let status = Command::new("kill")
            .args([signal, &self.child.id().to_string()])
            .status()
            .expect("kill runs");
        assert!(status.success());
    }
}

impl Drop for VehicleSim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub struct Daemon {
    pub dir: PathBuf,
    pub config: PathBuf,
    pub ipc_root: String,
    /// iceoryx2's files, as the package keeps them under the unit's runtime directory.
    pub ipc_directory: String,
}

impl Daemon {
    /// A state folder and config for one test; `sections` are appended to the base config.
    pub fn new(name: &str, sim: &VehicleSim, sections: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("sarpilot-e2e-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let config = dir.join("sarpilot.toml");
        // Each test its own iceoryx2 services: tests run side by side.
        let ipc_root = format!("sarpilot-test-{name}-{}", std::process::id());
        let ipc_directory = dir.join("iceoryx2").display().to_string();
        let text = base_config(
            sim.port,
            &dir.join("state"),
            &format!("service_root = \"{ipc_root}\"\ndirectory = \"{ipc_directory}\""),
            sections,
        );
        std::fs::write(&config, text).unwrap();
        Self {
            dir,
            config,
            ipc_root,
            ipc_directory,
        }
    }

    /// A daemon over `SMALL_AREA` whose ground link listens on a free port and requires
    /// frames signed with `key_hex` (its key file, mode 0600, in the test's folder). Returns
    /// the daemon and the ground port.
    pub fn with_signed_ground(name: &str, sim: &VehicleSim, key_hex: &str) -> (Self, u16) {
        use std::os::unix::fs::PermissionsExt;
        let ground_port = super::free_udp_port();
        let daemon = Self::new(name, sim, "");
        let key_file = daemon.dir.join("ground.key");
        std::fs::write(&key_file, key_hex).unwrap();
        std::fs::set_permissions(&key_file, std::fs::Permissions::from_mode(0o600)).unwrap();
        let config = std::fs::read_to_string(&daemon.config).unwrap();
        std::fs::write(
            &daemon.config,
            format!(
                "{config}\n{SMALL_AREA}\n[ground]\nurl = \"udpin:127.0.0.1:{ground_port}\"\n\
                 signing_key_file = \"{}\"\nrequire_signing = true\n",
                key_file.display()
            ),
        )
        .unwrap();
        (daemon, ground_port)
    }

    /// Writes the fleet's key (mode 0600) into the test's folder and names it where the config
    /// says `signing_key_file = "KEYFILE"`; returns the key file.
    pub fn with_fleet_key(&self, key_hex: &str) -> PathBuf {
        let key_file = fleet_key_file(&self.dir, key_hex);
        let text = std::fs::read_to_string(&self.config).unwrap();
        std::fs::write(
            &self.config,
            text.replace("KEYFILE", &key_file.display().to_string()),
        )
        .unwrap();
        key_file
    }

    /// Starts `sarpilot run`; its log goes to a file (appended across restarts), which never
    /// fills up and blocks the daemon as an unread pipe would.
    pub fn spawn(&self) -> Child {
        self.command().spawn().expect("sarpilot run starts")
    }

    /// The command [`Daemon::spawn`] runs, for a test that adds to its environment.
    pub fn command(&self) -> Command {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(self.log_path())
            .expect("log file");
        let mut command = Command::new(BIN);
        command
            .args([
                "run",
                "--config",
                self.config.to_str().unwrap(),
                "--exit-when-landed",
            ])
            .env("RUST_LOG", "info")
            .stderr(Stdio::from(log))
            .stdout(Stdio::null());
        command
    }

    fn log_path(&self) -> PathBuf {
        self.dir.join("daemon.log")
    }

    /// Everything the daemon (every life of it) logged so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self.log_path()).unwrap_or_default()
    }

    /// Runs to the end; returns the log.
    pub fn run(&self, timeout: Duration) -> String {
        let mut child = self.spawn();
        let finished = wait_with_timeout(&mut child, timeout);
        let log = self.log();
        assert!(
            finished,
            "sarpilot run did not finish in {timeout:?}:\n{log}"
        );
        log
    }

    /// Waits until the mission record shows `phase`.
    pub fn wait_for_phase(&self, phase: &str) {
        let deadline = Instant::now() + Duration::from_secs(60);
        while self
            .record()
            .and_then(|r| r["phase"].as_str().map(str::to_string))
            .as_deref()
            != Some(phase)
        {
            assert!(
                Instant::now() < deadline,
                "never reached phase {phase}; log:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Waits until the daemon has logged `text`.
    pub fn wait_for_log(&self, text: &str) {
        let deadline = Instant::now() + Duration::from_secs(60);
        while !self.log().contains(text) {
            assert!(
                Instant::now() < deadline,
                "never logged {text:?}; log:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    pub fn record(&self) -> Option<serde_json::Value> {
        let text = std::fs::read_to_string(self.dir.join("state/mission.json")).ok()?;
        serde_json::from_str(&text).ok()
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        // A failed test keeps its daemon's log and record to be read.
        if std::thread::panicking() {
            eprintln!("the daemon's files are kept in {}", self.dir.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// A process killed (and reaped) when the test ends, passed or not.
pub struct Running(pub Child);

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Waits for the child; kills it at the timeout. Returns whether it finished in time.
pub fn wait_with_timeout(child: &mut Child, timeout: Duration) -> bool {
    let deadline = Instant::now() + timeout;
    loop {
        if let Ok(Some(_)) = child.try_wait() {
            return true;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            return false;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The daemon configuration every end-to-end test starts from: the vehicle on `port`, state
/// in `state`, auto start, then the `[ipc]` keys and the test's own `sections`.
pub fn base_config(port: u16, state: &std::path::Path, ipc: &str, sections: &str) -> String {
    format!(
        r#"
[vehicle]
url = "udpout:127.0.0.1:{port}"
heartbeat_timeout_s = 1.5

[state]
dir = "{state}"

[control]
auto_start = true

[ipc]
{ipc}

{sections}
"#,
        state = state.display(),
    )
}

pub const SMALL_AREA: &str = r#"
[search]
origin_m = [-90.0, -90.0]
width_m = 180.0
height_m = 180.0
cell_m = 18.0
altitude_m = 10.0
acceptance_radius_m = 3.0
found_hover_s = 1.0
"#;

/// `sarpilot fleet router` on a loopback port, killed when dropped.
pub struct FleetRouter {
    pub child: Running,
    pub endpoint: String,
}

impl FleetRouter {
    /// Starts the router on `port` and waits until it says it listens.
    pub fn start(port: u16) -> Self {
        use std::io::BufRead;
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let mut child = Command::new(BIN)
            .args(["fleet", "router", "--listen", &endpoint])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("sarpilot fleet router starts");
        let stdout = child.stdout.take().expect("piped");
        let child = Running(child);
        let mut line = String::new();
        let read = std::io::BufReader::new(stdout).read_line(&mut line);
        assert!(
            matches!(read, Ok(n) if n > 0) && line.contains("listening"),
            "the router did not start: {line:?}"
        );
        Self { child, endpoint }
    }
}

/// Writes `key_hex` as a fleet key file (mode 0600) in `dir`, and returns its path.
pub fn fleet_key_file(dir: &std::path::Path, key_hex: &str) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let path = dir.join("fleet.key");
    std::fs::write(&path, key_hex).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    path
}

/// Waits until the daemon's log holds `text` at least `count` times.
pub fn wait_for_log(daemon: &Daemon, text: &str, count: usize, timeout: Duration) {
    let deadline = Instant::now() + timeout;
    while daemon.log().matches(text).count() < count {
        assert!(
            Instant::now() < deadline,
            "{text:?} not logged {count} time(s):\n{}",
            daemon.log()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}
