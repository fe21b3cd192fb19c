//! Report latency: from an observer report leaving its sender to the daemon's first setpoint
//! toward it on the MAVLink link, over iceoryx2 and over the ground link (UDP MAVLink).
//! The daemon and the simulated autopilot run in this process; a UDP relay between them
//! timestamps every setpoint datagram on the wire. Run with `cargo bench --bench
//! report_latency`.

#[path = "support/mod.rs"]
mod support;

use sarpilot::clock::utc_now_us;
use sarpilot::geo::{MissionFrame, Vec2};
use sarpilot::ground::to_dialect;
use sarpilot::report::{ObserverReport, to_e7};
use sarpilot::sim::stats::quantile;
use sarpilot::vehicle::{Message, Signing};
use std::net::UdpSocket;
use std::time::{Duration, Instant};
use support::{Bench, HOME};

fn main() {
    let quick = !std::env::args().any(|a| a == "--bench");
    let samples = if quick { 5 } else { 200 };
    let bench = Bench::start(
        "latency",
        "[reports]\nmin_interval_s = 0.0\nmax_senders = 1024\n",
    );
    let setpoints = &bench.setpoints;
    let (node, root, ground_port) = (&bench.node, &bench.ipc_root, bench.ground_port);
    let reports = sarpilot::ipc::Sender::<ObserverReport>::open(node, root, "observer-reports")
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
}
