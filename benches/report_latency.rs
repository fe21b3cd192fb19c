//! Report latency: from an observer report leaving its sender to the daemon's first setpoint
//! toward it on the MAVLink link, over iceoryx2 and over the ground link (UDP MAVLink).
//! The daemon and the simulated autopilot run in this process; a UDP relay between them
//! timestamps every setpoint datagram on the wire. Run with `cargo bench --bench
//! report_latency`.

use sarpilot::daemon::{self, DaemonConfig, RunOptions};
use sarpilot::geo::{LatLon, MissionFrame, Vec2};
use sarpilot::ground::to_dialect;
use sarpilot::report::{ObserverReport, SearchStatus, phase_code, to_e7, utc_now_us};
use sarpilot::sim::stats::quantile;
use sarpilot::sitl::{Autopilot, Sitl, SitlConfig};
use sarpilot::vehicle::{Message, Signing};
use std::net::UdpSocket;
use std::sync::mpsc;
use std::time::{Duration, Instant};

const HOME: LatLon = LatLon {
    lat_deg: 47.397_742,
    lon_deg: 8.545_594,
};

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// Relays datagrams between the daemon and the autopilot; sends the time and target of every
/// setpoint from the daemon.
fn relay(listen: u16, autopilot: u16, setpoints: mpsc::Sender<(Instant, Vec2)>) {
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

fn main() {
    let quick = !std::env::args().any(|a| a == "--bench");
    let samples = if quick { 5 } else { 200 };
    let sim_port = free_port();
    let relay_port = free_port();
    let ground_port = free_port();
    let (setpoint_tx, setpoints) = mpsc::channel();
    relay(relay_port, sim_port, setpoint_tx);

    let root = format!("sarpilot-bench-{}", std::process::id());
    let state = std::env::temp_dir().join(format!("sarpilot-bench-{}", std::process::id()));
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
service_root = "{root}"
[reports]
min_interval_s = 0.0
max_senders = 1024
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
            let mut sitl = SitlConfig::new(format!("udpin:127.0.0.1:{sim_port}"), Autopilot::Px4);
            sitl.speedup = 10.0;
            let _sitl = Sitl::start(sitl).await.expect("simulated autopilot");
            let _ = daemon::run(config, RunOptions::default()).await;
        });
    });

    let node = sarpilot::ipc::node().expect("iceoryx2 node");
    let status = sarpilot::ipc::status_subscriber(&node, &root).expect("status");
    let deadline = Instant::now() + Duration::from_secs(60);
    let patrol = phase_code(sarpilot::mission::Phase::Patrol);
    loop {
        let latest: Option<SearchStatus> = status.receive().ok().flatten().map(|s| *s.payload());
        if latest.is_some_and(|s| s.phase == patrol) {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the daemon never started patrolling"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let reports = sarpilot::ipc::Sender::<ObserverReport>::open(&node, &root, "observer-reports")
        .expect("reports publisher");
    let ground = UdpSocket::bind("127.0.0.1:0").expect("ground binds");
    ground
        .connect(("127.0.0.1", ground_port))
        .expect("ground connects");
    let frame = MissionFrame::new(HOME, Vec2::ZERO);
    let unsigned = Signing::none();

    let measure = |name: &str, first_observer: u32, send: &mut dyn FnMut(ObserverReport)| {
        let mut latency_us = Vec::new();
        for i in 0..samples {
            // Two points far apart, so every report moves the target; the heading changes so
            // no report repeats an earlier one.
            let at = Vec2::new(if i % 2 == 0 { -200.0 } else { 200.0 }, 50.0);
            let global = frame.to_global(at);
            let report = ObserverReport {
                time_usec: utc_now_us(),
                // Observers are per input series: a sequence is not replayed across them.
                observer_id: first_observer + i,
                sequence: 1,
                lat_e7: to_e7(global.lat_deg).expect("lat"),
                lon_e7: to_e7(global.lon_deg).expect("lon"),
                heading_deg: ((first_observer + i) as f32 * 0.85) % 360.0,
                speed_mps: f32::NAN,
                position_sigma_m: f32::NAN,
                heading_sigma_deg: f32::NAN,
            };
            while setpoints.try_recv().is_ok() {}
            let sent = Instant::now();
            send(report);
            loop {
                let (arrived, target) = setpoints
                    .recv_timeout(Duration::from_secs(2))
                    .expect("a setpoint toward the report");
                if target.distance(at) < 30.0 {
                    latency_us.push((arrived - sent).as_secs_f64() * 1e6);
                    break;
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        println!(
            "report via {name} -> first setpoint toward it ({} samples): p50 {:.0} us, p99 {:.0} us, max {:.0} us",
            latency_us.len(),
            quantile(&latency_us, 0.5).unwrap_or(0.0),
            quantile(&latency_us, 0.99).unwrap_or(0.0),
            latency_us.iter().copied().fold(0.0, f64::max)
        );
    };
    measure("iceoryx2", 0, &mut |report| {
        assert_eq!(reports.send(report).expect("sent"), 1);
    });
    measure("UDP MAVLink (ground link)", samples, &mut |report| {
        let header = mavlink::MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        };
        let raw = unsigned.frame(header, &Message::OBSERVER_REPORT(to_dialect(&report, 1)));
        let bytes = match &raw {
            mavlink_core::MAVLinkMessageRaw::V2(v2) => v2.raw_bytes().to_vec(),
            mavlink_core::MAVLinkMessageRaw::V1(v1) => v1.raw_bytes().to_vec(),
        };
        ground.send(&bytes).expect("sent");
    });
    let _ = std::fs::remove_dir_all(&state);
}
