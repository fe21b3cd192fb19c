//! The setpoint stream as a peer on the wire sees it, and what garbage does to the link.

use crate::common::{RawPeer, encode, px4_heartbeat};
use sarpilot::dialect::*;
use sarpilot::vehicle::{LinkConfig, Message, Setpoint, SetpointStreamer, VehicleLink};
use std::time::{Duration, Instant};

async fn link_with_autopilot(peer: &mut RawPeer) -> VehicleLink {
    let link = VehicleLink::start(LinkConfig::new(format!("udpout:127.0.0.1:{}", peer.port)));
    // Our heartbeat arrives first (sent from the start), then we answer as PX4.
    let (_, header, message) = peer
        .recv(Duration::from_secs(5))
        .await
        .expect("our heartbeat");
    assert!(matches!(message, Message::HEARTBEAT(_)));
    assert_eq!(header.component_id, 191);
    peer.send(1, 1, &px4_heartbeat()).await;
    link.wait_for(Duration::from_secs(5), |s| s.system_id == Some(1))
        .await
        .expect("autopilot seen");
    link
}

async fn setpoint_times(peer: &mut RawPeer, window: Duration) -> Vec<Instant> {
    let end = Instant::now() + window;
    let mut times = Vec::new();
    while Instant::now() < end {
        let Some((at, _, message)) = peer.recv(end - Instant::now()).await else {
            break;
        };
        if let Message::SET_POSITION_TARGET_LOCAL_NED(sp) = message {
            assert_eq!(sp.coordinate_frame, MavFrame::MAV_FRAME_LOCAL_NED);
            assert_eq!(
                sp.type_mask.bits(),
                0b0000_1101_1111_1000,
                "position-only mask"
            );
            assert_eq!((sp.target_system, sp.target_component), (1, 1));
            times.push(at);
        }
    }
    times
}

/// The next SET_POSITION_TARGET_LOCAL_NED, checked as every setpoint must be. The timeout
/// is a deadline for a stream that stopped, not a timing.
async fn next_setpoint(peer: &mut RawPeer) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
    loop {
        let (_, _, message) = peer
            .recv(Duration::from_secs(10))
            .await
            .expect("a setpoint within 10 s");
        if let Message::SET_POSITION_TARGET_LOCAL_NED(sp) = message {
            assert_eq!(sp.coordinate_frame, MavFrame::MAV_FRAME_LOCAL_NED);
            assert_eq!(
                sp.type_mask.bits(),
                0b0000_1101_1111_1000,
                "position-only mask"
            );
            assert_eq!((sp.target_system, sp.target_component), (1, 1));
            return sp;
        }
    }
}

/// The stream goes on by itself, every setpoint in the local frame with the target. Its rate
/// and gaps are timings, measured by `cargo bench --bench setpoint`, not asserted here: the
/// other tests load the machine.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_target_streams_on_by_itself() {
    let mut peer = RawPeer::bind().await;
    let link = link_with_autopilot(&mut peer).await;
    let streamer = SetpointStreamer::start(link.clone(), 20.0);
    streamer.set(Some(Setpoint {
        north: 1.0,
        east: 2.0,
        down: -10.0,
        velocity: None,
        yaw_rad: None,
    }));
    // One set, then ten setpoints more from the beat alone.
    for _ in 0..11 {
        let sp = next_setpoint(&mut peer).await;
        assert_eq!((sp.x, sp.y, sp.z), (1.0, 2.0, -10.0));
    }
    assert!(streamer.sent() >= 11);
}

#[test]
fn a_stalled_runtime_does_not_burst_afterwards() {
    // One thread: a blocking stall stops the streamer's timer for 400 ms.
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async {
        let mut peer = RawPeer::bind().await;
        let link = link_with_autopilot(&mut peer).await;
        let streamer = SetpointStreamer::start(link.clone(), 20.0);
        streamer.set(Some(Setpoint {
            north: 0.0,
            east: 0.0,
            down: -5.0,
            velocity: None,
            yaw_rad: None,
        }));
        tokio::time::sleep(Duration::from_millis(300)).await;
        std::thread::sleep(Duration::from_millis(400));
        let before = streamer.sent();
        tokio::time::sleep(Duration::from_millis(120)).await;
        let burst = streamer.sent() - before;
        // Delay behaviour: one late send, then one period later; never the 8 missed ones.
        assert!(burst <= 4, "{burst} sends within 120 ms after the stall");
    });
}

/// A new target replaces the old one: once it is on the wire, the old one never follows.
/// How soon it goes out is a timing, measured by `cargo bench --bench setpoint`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_new_target_replaces_the_old_one() {
    let mut peer = RawPeer::bind().await;
    let link = link_with_autopilot(&mut peer).await;
    let streamer = SetpointStreamer::start(link.clone(), 5.0);
    let at = |north| {
        Some(Setpoint {
            north,
            east: 0.0,
            down: -5.0,
            velocity: None,
            yaw_rad: None,
        })
    };
    streamer.set(at(0.0));
    assert_eq!(next_setpoint(&mut peer).await.x, 0.0);
    streamer.set(at(42.0));
    // Setpoints sent before the change may still be queued on our socket; then the new one.
    while next_setpoint(&mut peer).await.x != 42.0 {}
    for _ in 0..3 {
        assert_eq!(
            next_setpoint(&mut peer).await.x,
            42.0,
            "the old target came back"
        );
    }
}

/// A new target every millisecond (each report of a flood moves the target): the link
/// carries at most four setpoints a period, and the last target still goes out.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flood_of_new_targets_is_coalesced() {
    let mut peer = RawPeer::bind().await;
    let link = link_with_autopilot(&mut peer).await;
    // 5 Hz: a period of 200 ms, at most 4 sends in it.
    let streamer = SetpointStreamer::start(link.clone(), 5.0);
    let flood = async {
        for i in 0..400 {
            streamer.set(Some(Setpoint {
                north: i as f32,
                east: 0.0,
                down: -5.0,
                velocity: None,
                yaw_rad: None,
            }));
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
    };
    let started = Instant::now();
    let (_, times) = tokio::join!(flood, setpoint_times(&mut peer, Duration::from_millis(800)));
    let window_s = started.elapsed().as_secs_f64();
    // Four a period (20 Hz here) and one of slack for the window's edges.
    let bound = (window_s * 20.0).ceil() as usize + 1;
    assert!(
        times.len() <= bound,
        "{} setpoints in {window_s:.2} s, bound {bound}",
        times.len()
    );
    assert!(
        times.len() >= 4,
        "the targets did not go out: {}",
        times.len()
    );
    assert_eq!(streamer.current().map(|s| s.north), Some(399.0));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn garbage_on_the_wire_is_ignored() {
    let mut peer = RawPeer::bind().await;
    let link = link_with_autopilot(&mut peer).await;
    let status = Message::SYS_STATUS(SYS_STATUS_DATA {
        battery_remaining: 64,
        ..Default::default()
    });
    let good = encode(1, 1, &status);
    let mut wrong_crc = good.clone();
    let last = wrong_crc.len() - 1;
    wrong_crc[last] ^= 0xff;
    let mut seed = 0x2545_f491_4f6c_dd1d_u64;
    let mut random = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    for round in 0..200 {
        let noise: Vec<u8> = (0..(random() % 300) as usize)
            .map(|_| random() as u8)
            .collect();
        peer.send_bytes(&noise).await;
        peer.send_bytes(&good[..(round % good.len()).max(1)]).await;
        peer.send_bytes(&wrong_crc).await;
        // Another system's autopilot telemetry must not leak into ours.
        let other = Message::SYS_STATUS(SYS_STATUS_DATA {
            battery_remaining: 3,
            ..Default::default()
        });
        peer.send(42, 1, &other).await;
    }
    // The mavlink crate reads UDP as a byte stream, so a bogus length can swallow the next
    // datagram; the autopilot's steady stream resynchronises it, as on a real link.
    let resend = async {
        loop {
            peer.send_bytes(&good).await;
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    };
    let state = tokio::select! {
        state = link.wait_for(Duration::from_secs(5), |s| s.battery_percent.is_some()) => state,
        _ = resend => None,
    }
    .expect("valid frames still get through");
    assert_eq!(state.battery_percent.unwrap().value, 64.0);
    assert_eq!(state.system_id, Some(1));
}
