//! What the end-to-end benches share: the daemon and the simulated autopilot in this process,
//! a UDP relay between them that timestamps every setpoint on the wire, and the daemon's
//! status over iceoryx2.
#![allow(dead_code)]

use sarpilot::daemon::{self, DaemonConfig, RunOptions};
use sarpilot::geo::{LatLon, Vec2};
use sarpilot::report::SearchStatus;
use sarpilot::sitl::{Autopilot, Sitl, SitlConfig};
use sarpilot::vehicle::Message;
use std::net::UdpSocket;
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// vehicle-sim's home.
pub const HOME: LatLon = LatLon {
    lat_deg: 47.397_742,
    lon_deg: 8.545_594,
};

pub fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// Relays datagrams between the daemon and the autopilot; sends the time and target of every
/// setpoint from the daemon.
pub fn relay(listen: u16, autopilot: u16, setpoints: mpsc::Sender<(Instant, Vec2)>) {
    let socket = UdpSocket::bind(("127.0.0.1", listen)).expect("relay binds");
    let upstream = UdpSocket::bind("127.0.0.1:0").expect("relay upstream binds");
    upstream
        .connect(("127.0.0.1", autopilot))
        .expect("relay connects");
    let downstream = socket.try_clone().expect("clone");
    let back = upstream.try_clone().expect("clone");
    let daemon = std::sync::Arc::new(std::sync::Mutex::new(None));
    let daemon_for_back = daemon.clone();
    std::thread::spawn(move || {
        let mut buf = [0u8; 2048];
        while let Ok(len) = back.recv(&mut buf) {
            let to = *daemon_for_back.lock().expect("lock");
            if let Some(to) = to {
                let _ = downstream.send_to(&buf[..len], to);
            }
        }
    });
    std::thread::spawn(move || {
        let mut buf = [0u8; 2048];
        while let Ok((len, from)) = socket.recv_from(&mut buf) {
            let at = Instant::now();
            *daemon.lock().expect("lock") = Some(from);
            let _ = upstream.send(&buf[..len]);
            if let Ok((_, Message::SET_POSITION_TARGET_LOCAL_NED(sp))) =
                mavlink::MavlinkReader::new(&buf[..len]).read_any_message::<Message>()
            {
                let _ = setpoints.send((at, Vec2::new(f64::from(sp.y), f64::from(sp.x))));
            }
        }
    });
}

/// A daemon patrolling over a simulated PX4, ready for a bench.
pub struct Bench {
    pub ground_port: u16,
    pub ipc_root: String,
    pub setpoints: mpsc::Receiver<(Instant, Vec2)>,
    pub node: iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    status: sarpilot::ipc::StatusSubscriber,
    state: std::path::PathBuf,
}

impl Bench {
    /// Starts both with the ground link on a UDP server and `sections` appended to the
    /// configuration; returns once the daemon patrols.
    pub fn start(name: &str, sections: &str) -> Self {
        let sim_port = free_port();
        let relay_port = free_port();
        let ground_port = free_port();
        let (setpoint_tx, setpoints) = mpsc::channel();
        relay(relay_port, sim_port, setpoint_tx);
        let ipc_root = format!("sarpilot-bench-{name}-{}", std::process::id());
        let state = std::env::temp_dir().join(&ipc_root);
        let config = DaemonConfig::parse(&format!(
            r#"
[vehicle]
url = "udpout:127.0.0.1:{relay_port}"
[state]
dir = "{state}"
[control]
auto_start = true
[ground]
url = "udpin:127.0.0.1:{ground_port}"
[ipc]
service_root = "{ipc_root}"
{sections}
"#,
            state = state.display()
        ))
        .expect("bench config");
        std::thread::spawn(move || {
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .expect("runtime");
            runtime.block_on(async move {
                let mut sitl =
                    SitlConfig::new(format!("udpin:127.0.0.1:{sim_port}"), Autopilot::Px4);
                sitl.speedup = 10.0;
                let _sitl = Sitl::start(sitl).await.expect("simulated autopilot");
                let _ = daemon::run(config, RunOptions::default()).await;
            });
        });
        let node = sarpilot::ipc::node("").expect("iceoryx2 node");
        let status = sarpilot::ipc::status_subscriber(&node, &ipc_root).expect("status");
        let bench = Self {
            ground_port,
            ipc_root,
            setpoints,
            node,
            status,
            state,
        };
        let patrol = sarpilot::mission::Phase::Patrol.code();
        bench.wait_for_status(Duration::from_secs(60), |s| s.phase == patrol);
        bench
    }

    /// The latest status that `pred` accepts, within `timeout`.
    pub fn wait_for_status(
        &self,
        timeout: Duration,
        mut pred: impl FnMut(&SearchStatus) -> bool,
    ) -> SearchStatus {
        let deadline = Instant::now() + timeout;
        loop {
            while let Ok(Some(sample)) = self.status.receive() {
                let status = sample.payload().0;
                if pred(&status) {
                    return status;
                }
            }
            assert!(Instant::now() < deadline, "no such status in {timeout:?}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Bench {
    /// The newest status: what is queued is dropped, then the next one (1 Hz) is waited for.
    pub fn latest_status(&self) -> SearchStatus {
        while let Ok(Some(_)) = self.status.receive() {}
        self.wait_for_status(Duration::from_secs(3), |_| true)
    }
}

impl Drop for Bench {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.state);
    }
}
