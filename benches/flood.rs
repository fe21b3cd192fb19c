//! A hostile radio: the ground link's UDP port flooded for 10 s, as fast as one sender can,
//! with a mix of valid reports from ever new observer ids, junk bytes, reports with a NaN
//! heading and reports 5 km away (no signing: anyone may report). Measures what the daemon
//! handled, its memory, and whether its setpoints to the autopilot kept their 20 Hz.
//! `cargo bench --bench flood` (without `--bench`, a 1 s smoke run).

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

/// This process's resident memory, kB (the daemon runs in it).
fn rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse().ok())
        })
        .unwrap_or(0)
}

fn datagram(report: &ObserverReport) -> Vec<u8> {
    let header = mavlink::MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    let raw = Signing::none().frame(header, &Message::OBSERVER_REPORT(to_dialect(report, 1)));
    sarpilot::vehicle::transport::raw_bytes(&raw).to_vec()
}

/// The largest gap between consecutive setpoints in `arrivals`, and the 99th percentile, ms.
fn gaps_ms(arrivals: &[Instant]) -> (f64, f64) {
    let gaps: Vec<f64> = arrivals
        .windows(2)
        .map(|w| (w[1] - w[0]).as_secs_f64() * 1e3)
        .collect();
    (
        gaps.iter().copied().fold(0.0, f64::max),
        quantile(&gaps, 0.99).unwrap_or(0.0),
    )
}

fn main() {
    let quick = !std::env::args().any(|a| a == "--bench");
    // FLOOD_S=30 floods longer, to see whether memory keeps growing.
    let seconds = std::env::var("FLOOD_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(if quick { 1 } else { 10 });
    let flood_for = Duration::from_secs(seconds);
    let bench = Bench::start("flood", "");
    let frame = MissionFrame::new(HOME, Vec2::ZERO);
    let ground = UdpSocket::bind("127.0.0.1:0").expect("binds");
    ground
        .connect(("127.0.0.1", bench.ground_port))
        .expect("connects");

    let before = bench.latest_status();
    let rss_before = rss_kb();
    while bench.setpoints.try_recv().is_ok() {}
    let started = Instant::now();
    let mut sent = 0u64;
    let mut observer = 1_000u32;
    while started.elapsed() < flood_for {
        observer += 1;
        let at = frame.to_global(Vec2::new(f64::from(observer % 200) - 100.0, 40.0));
        let valid = ObserverReport {
            time_usec: utc_now_us(),
            observer_id: observer,
            sequence: 1,
            lat_e7: to_e7(at.lat_deg).expect("lat"),
            lon_e7: to_e7(at.lon_deg).expect("lon"),
            heading_deg: (observer % 360) as f32,
            speed_mps: f32::NAN,
            position_sigma_m: f32::NAN,
            heading_sigma_deg: f32::NAN,
        };
        let far = frame.to_global(Vec2::new(5_000.0, 0.0));
        let outside = ObserverReport {
            lat_e7: to_e7(far.lat_deg).expect("lat"),
            lon_e7: to_e7(far.lon_deg).expect("lon"),
            ..valid
        };
        let nan = ObserverReport {
            heading_deg: f32::NAN,
            ..valid
        };
        for bytes in [
            datagram(&valid),
            vec![0xFD, 0x09, 0x00],
            datagram(&nan),
            datagram(&outside),
        ] {
            if ground.send(&bytes).is_ok() {
                sent += 1;
            }
        }
    }
    let flooded_s = started.elapsed().as_secs_f64();
    let arrivals: Vec<Instant> = bench.setpoints.try_iter().map(|(at, _)| at).collect();
    let rss_after = rss_kb();
    // What the daemon got through, once it has caught up.
    std::thread::sleep(Duration::from_secs(1));
    let after = bench.latest_status();
    let rss_settled = rss_kb();
    let handled = u64::from(after.reports_accepted - before.reports_accepted)
        + u64::from(after.reports_rejected - before.reports_rejected);
    let (gap_max, gap_p99) = gaps_ms(&arrivals);
    println!(
        "flood: {sent} datagrams in {flooded_s:.1} s ({:.0}/s); reports handled {handled} ({:.0}/s: {} accepted, {} rejected); \
         RSS {rss_before} kB before, {rss_after} kB at its end, {rss_settled} kB 2 s later; setpoints during the flood: {} ({:.1} Hz), gap max {gap_max:.1} ms, p99 {gap_p99:.1} ms; phase after {}",
        sent as f64 / flooded_s,
        handled as f64 / flooded_s,
        after.reports_accepted - before.reports_accepted,
        after.reports_rejected - before.reports_rejected,
        arrivals.len(),
        arrivals.len() as f64 / flooded_s,
        after.phase,
    );
}
