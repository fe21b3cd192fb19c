//! Helpers shared by the integration tests: free ports and a raw MAVLink UDP peer.

pub mod daemon;
pub mod detector;
pub mod ground;
pub mod mavproxy;
pub mod track;

use mavlink::MavHeader;
use sarpilot::dialect::*;
use sarpilot::vehicle::Message;
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;

/// The point `east`, `north` metres from vehicle-sim's home.
pub fn near_home(east: f64, north: f64) -> sarpilot::geo::LatLon {
    sarpilot::geo::MissionFrame::new(sarpilot::sitl::DEFAULT_HOME, sarpilot::geo::Vec2::ZERO)
        .to_global(sarpilot::geo::Vec2::new(east, north))
}

/// Runs the sarpilot binary with `args` to completion.
pub fn sarpilot(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_sarpilot"))
        .args(args)
        .output()
        .expect("the sarpilot binary runs")
}

/// Runs the sarpilot binary, asserts it succeeded, and returns its standard output.
pub fn sarpilot_ok(args: &[&str]) -> Vec<u8> {
    let out = sarpilot(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// A loopback port, free for UDP and TCP, for a process the test starts to bind.
///
/// The kernel's own choice (bind to port 0) is no good here: the test must let the port go
/// before the child binds it, and meanwhile the kernel may give the same port to any socket
/// of any process (an outgoing `udpout` link, a connect). So the ports come from below the
/// kernel's ephemeral range, which it never allocates from, and each at most once per test
/// process (tests run side by side); where in that range a process starts depends on its id,
/// so that test runs side by side rarely try the same ports.
pub fn free_udp_port() -> u16 {
    reserve_port()
}

/// A free loopback TCP port (for Zenoh endpoints); see [`free_udp_port`].
pub fn free_tcp_port() -> u16 {
    reserve_port()
}

fn reserve_port() -> u16 {
    use std::sync::atomic::{AtomicU32, Ordering};
    static NEXT: AtomicU32 = AtomicU32::new(0);
    const LOWEST: u32 = 10_000;
    // Linux's default ephemeral range starts at 32768.
    let ephemeral_start = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .ok()
        .and_then(|text| text.split_whitespace().next()?.parse::<u32>().ok())
        .unwrap_or(32_768);
    assert!(
        ephemeral_start > LOWEST + 1_000,
        "an ephemeral range from {ephemeral_start}"
    );
    let span = ephemeral_start - LOWEST;
    let start = std::process::id().wrapping_mul(7_919) % span;
    for _ in 0..span {
        let port = LOWEST + (start + NEXT.fetch_add(1, Ordering::Relaxed)) % span;
        let port = u16::try_from(port).expect("below 65536");
        let free = std::net::UdpSocket::bind(("127.0.0.1", port)).is_ok()
            && std::net::TcpListener::bind(("127.0.0.1", port)).is_ok();
        if free {
            return port;
        }
    }
    panic!("no free loopback port below {ephemeral_start}");
}

pub fn encode(system: u8, component: u8, message: &Message) -> Vec<u8> {
    let mut bytes = Vec::new();
    let header = MavHeader {
        system_id: system.into(),
        component_id: component,
        sequence: 0,
    };
    mavlink::write_v2_msg(&mut bytes, header, message).expect("encodes");
    bytes
}

pub fn decode(bytes: &[u8]) -> Option<(MavHeader, Message)> {
    mavlink::MavlinkReader::new(bytes)
        .read_any_message::<Message>()
        .ok()
}

pub fn px4_heartbeat() -> Message {
    Message::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    })
}

/// A bare UDP socket that plays the autopilot: it learns the daemon's address from the first
/// datagram and records what arrives, with arrival times.
pub struct RawPeer {
    pub socket: UdpSocket,
    pub port: u16,
    pub daemon: Option<SocketAddr>,
}

impl RawPeer {
    pub async fn bind() -> Self {
        let socket = UdpSocket::bind("127.0.0.1:0").await.expect("binds");
        let port = socket.local_addr().expect("address").port();
        Self {
            socket,
            port,
            daemon: None,
        }
    }

    /// The next decodable message, within `timeout`.
    pub async fn recv(&mut self, timeout: Duration) -> Option<(Instant, MavHeader, Message)> {
        let deadline = tokio::time::Instant::now() + timeout;
        let mut buf = [0u8; 2048];
        loop {
            let (len, from) = tokio::time::timeout_at(deadline, self.socket.recv_from(&mut buf))
                .await
                .ok()?
                .ok()?;
            self.daemon = Some(from);
            if let Some((header, message)) = decode(&buf[..len]) {
                return Some((Instant::now(), header, message));
            }
        }
    }

    pub async fn send_bytes(&self, bytes: &[u8]) {
        if let Some(to) = self.daemon {
            self.socket.send_to(bytes, to).await.expect("sends");
        }
    }

    pub async fn send(&self, system: u8, component: u8, message: &Message) {
        self.send_bytes(&encode(system, component, message)).await;
    }
}
