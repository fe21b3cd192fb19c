//! MAVProxy with the package's sarpilot module, driven through its console as an operator
//! types into it.

use super::daemon::Running;
use std::io::{BufRead, BufReader, Write};
use std::process::{ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

const MODULE_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/mavproxy");

/// MAVProxy's console, line by line.
pub struct Console {
    stdin: ChildStdin,
    lines: Receiver<String>,
    seen: Vec<String>,
}

impl Console {
    /// MAVProxy on `udpout:127.0.0.1:port`, running `commands` at start (they load the module).
    pub fn start(port: u16, state_dir: &std::path::Path, commands: &str) -> (Self, Running) {
        let mut mavproxy = Command::new("python3")
            .args([
                "-m",
                "MAVProxy.mavproxy",
                &format!("--master=udpout:127.0.0.1:{port}"),
                "--mav20",
                "--state-basedir",
                state_dir.to_str().expect("a UTF-8 path"),
                "--default-modules=signing",
                "--cmd",
                commands,
            ])
            .env("PYTHONPATH", MODULE_DIR)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("MAVProxy runs (bash .ci/setup installs it)");
        let stdout = mavproxy.stdout.take().expect("stdout");
        let stdin = mavproxy.stdin.take().expect("stdin");
        let (sender, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                // The prompt shares the line with what follows it.
                if sender.send(line.replace("MAV> ", "")).is_err() {
                    break;
                }
            }
        });
        let console = Self {
            stdin,
            lines,
            seen: Vec::new(),
        };
        (console, Running(mavproxy))
    }

    pub fn type_line(&mut self, line: &str) {
        writeln!(self.stdin, "{line}").expect("MAVProxy reads its prompt");
    }

    /// Waits for a console line containing `text`; returns it. `log` is the daemon's log,
    /// shown when the line never comes.
    pub fn wait_for(&mut self, text: &str, log: &dyn Fn() -> String) -> String {
        let deadline = Instant::now() + Duration::from_secs(40);
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    self.seen.push(line.clone());
                    if line.contains(text) {
                        return line;
                    }
                }
                Err(_) => break,
            }
        }
        panic!(
            "MAVProxy never printed {text:?}; it printed:\n{}\ndaemon log:\n{}",
            self.seen.join("\n"),
            log()
        );
    }
}
