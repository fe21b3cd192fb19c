//! Setpoint stream timing on the wire: rate and inter-send gaps at 20 Hz, and the time from
//! a new target to its first MAVLink datagram. Run with `cargo bench --bench setpoint`.

#[path = "../tests/integration/common/mod.rs"]
#[allow(dead_code)]
mod common;

use common::{RawPeer, px4_heartbeat};
use sarpilot::sim::stats::quantile;
use sarpilot::vehicle::{LinkConfig, Message, Setpoint, SetpointStreamer, VehicleLink};
use std::time::{Duration, Instant};

fn main() {
    // `cargo test --benches` runs benches with --bench absent: keep that quick.
    let quick = !std::env::args().any(|a| a == "--bench");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    runtime.block_on(async {
        let mut peer = RawPeer::bind().await;
        let link = VehicleLink::start(LinkConfig::new(format!("udpout:127.0.0.1:{}", peer.port)));
        peer.recv(Duration::from_secs(5)).await.expect("our heartbeat");
        peer.send(1, 1, &px4_heartbeat()).await;
        link.wait_for(Duration::from_secs(5), |s| s.system_id.is_some())
            .await
            .expect("autopilot seen");

        let streamer = SetpointStreamer::start(link.clone(), 20.0);
        let hover = Setpoint { north: 0.0, east: 0.0, down: -10.0, velocity: None, yaw_rad: None };
        streamer.set(Some(hover));
        let window = if quick { Duration::from_secs(1) } else { Duration::from_secs(10) };
        let end = Instant::now() + window;
        let mut times = Vec::new();
        while Instant::now() < end {
            if let Some((at, _, Message::SET_POSITION_TARGET_LOCAL_NED(_))) =
                peer.recv(end.saturating_duration_since(Instant::now())).await
            {
                times.push(at);
            }
        }
        let gaps: Vec<f64> = times.windows(2).map(|w| (w[1] - w[0]).as_secs_f64() * 1e3).collect();
        let span = (*times.last().expect("setpoints") - times[0]).as_secs_f64();
        println!(
            "setpoint stream @ 20 Hz over {:.0} s: {:.2} Hz, gap p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
            span,
            (times.len() - 1) as f64 / span,
            quantile(&gaps, 0.5).unwrap_or(0.0),
            quantile(&gaps, 0.99).unwrap_or(0.0),
            gaps.iter().copied().fold(0.0, f64::max)
        );

        let samples = if quick { 10 } else { 300 };
        let mut latency_us = Vec::new();
        for i in 0..samples {
            let north = 100.0 + i as f32;
            let sent = Instant::now();
            let target = Setpoint { north, east: 0.0, down: -10.0, velocity: None, yaw_rad: None };
            streamer.set(Some(target));
            loop {
                match peer.recv(Duration::from_secs(1)).await {
                    Some((at, _, Message::SET_POSITION_TARGET_LOCAL_NED(sp))) if sp.x == north => {
                        latency_us.push((at - sent).as_secs_f64() * 1e6);
                        break;
                    }
                    Some(_) => {}
                    None => panic!("target {north} never sent"),
                }
            }
            // More than a quarter period apart: closer ones are coalesced (the next bench).
            tokio::time::sleep(Duration::from_millis(15)).await;
        }
        println!(
            "new target (15 ms apart) -> first datagram ({} samples): p50 {:.0} us, p99 {:.0} us, max {:.0} us",
            latency_us.len(),
            quantile(&latency_us, 0.5).unwrap_or(0.0),
            quantile(&latency_us, 0.99).unwrap_or(0.0),
            latency_us.iter().copied().fold(0.0, f64::max)
        );

        // A new target every millisecond for a second (a flood of reports): the link sees
        // at most four setpoints a period.
        let flood_started = Instant::now();
        let mut datagrams = 0u32;
        let mut north = 1_000.0;
        while flood_started.elapsed() < Duration::from_secs(1) {
            north += 1.0;
            let target = Setpoint { north, east: 0.0, down: -10.0, velocity: None, yaw_rad: None };
            streamer.set(Some(target));
            tokio::time::sleep(Duration::from_millis(1)).await;
            while let Some((_, _, message)) = peer.recv(Duration::ZERO).await {
                if matches!(message, Message::SET_POSITION_TARGET_LOCAL_NED(_)) {
                    datagrams += 1;
                }
            }
        }
        println!("a new target every 1 ms for 1 s: {datagrams} setpoints on the link");
    });
}
