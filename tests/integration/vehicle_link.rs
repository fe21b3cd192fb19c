//! The vehicle link against the simulated autopilot over real UDP sockets on 127.0.0.1.

use crate::common::{encode, free_udp_port};
use sarpilot::dialect::LOCAL_POSITION_NED_DATA;
use sarpilot::mission::Event;
use sarpilot::sitl::{Autopilot, Sitl, SitlConfig};
use sarpilot::vehicle::{
    Flavour, Flight, FlightMode, LinkConfig, LinkStatus, Message, Setpoint, VehicleLink,
};
use std::time::Duration;

fn autopilot(flavour: Flavour) -> Autopilot {
    match flavour {
        Flavour::Px4 => Autopilot::Px4,
        Flavour::ArduPilot => Autopilot::ArduCopter,
    }
}

async fn sitl(flavour: Flavour, speedup: f64) -> (Sitl, u16) {
    let port = free_udp_port();
    let mut config = SitlConfig::new(format!("udpin:127.0.0.1:{port}"), autopilot(flavour));
    config.speedup = speedup;
    (Sitl::start(config).await.expect("vehicle-sim starts"), port)
}

fn link(port: u16) -> VehicleLink {
    let mut config = LinkConfig::new(format!("udpout:127.0.0.1:{port}"));
    config.heartbeat_timeout = Duration::from_millis(1500);
    VehicleLink::start(config)
}

const WAIT: Duration = Duration::from_secs(20);

async fn full_flight(flavour: Flavour) {
    let (sim, port) = sitl(flavour, 4.0).await;
    let flight = Flight::new(link(port), 20.0);
    assert_eq!(flight.wait_for_autopilot(WAIT).await.unwrap(), flavour);
    // Nothing asked by hand: the flight's telemetry keeper asks ArduPilot, whose stream
    // rates are 0, and asks again until the EKF has an origin and home comes.
    flight
        .link
        .wait_for(WAIT, |s| {
            s.has_3d_fix() && s.home.is_some() && s.prearm_ok.is_some_and(|p| p.value)
        })
        .await
        .expect("GPS fix, home and the pre-arm checks passed");
    // The take-off machine's whole sequence: arm, climb, hold streamed, external control.
    let took_off = flight.take_off(10.0).await;
    assert!(
        matches!(took_off, Event::TookOff { altitude_m } if altitude_m >= 9.0),
        "{took_off:?}"
    );
    flight
        .link
        .wait_for(WAIT, |s| s.mode == Some(FlightMode::External))
        .await
        .expect("external control mode");
    for (north, east) in [(30.0, 0.0), (30.0, 25.0), (-10.0, 15.0)] {
        flight.go_to(Setpoint {
            north,
            east,
            down: -10.0,
            velocity: None,
            yaw_rad: None,
        });
        flight
            .link
            .wait_for(WAIT, |s| {
                s.local
                    .is_some_and(|l| (l.value.x - north).hypot(l.value.y - east) < 1.0)
            })
            .await
            .unwrap_or_else(|| panic!("reached ({north}, {east})"));
    }
    flight.return_to_launch().await.unwrap();
    flight
        .wait_landed_and_disarmed(Duration::from_secs(60))
        .await
        .unwrap();
    let v = sim.vehicle().unwrap();
    let [n, e, _] = v.position_ned();
    let [hn, he, _] = v.home_ned();
    assert!(
        (n - hn).hypot(e - he) < 1.5,
        "landed at home ({hn}, {he}), not ({n}, {e})"
    );
    assert!(sim.setpoints_received() > 20);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_full_flight() {
    full_flight(Flavour::Px4).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_full_flight() {
    full_flight(Flavour::ArduPilot).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_sends_only_its_heartbeat_until_asked() {
    let (_sim, port) = sitl(Flavour::ArduPilot, 4.0).await;
    let unasked = link(port);
    // Three frames heard: a real ArduPilot sends a heartbeat a second and nothing more.
    let received = || {
        unasked
            .counters()
            .received
            .load(std::sync::atomic::Ordering::Relaxed)
    };
    let deadline = tokio::time::Instant::now() + WAIT;
    while received() < 3 {
        assert!(tokio::time::Instant::now() < deadline, "no heartbeats");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let state = unasked.snapshot();
    assert!(state.last_heartbeat.is_some());
    assert!(state.global.is_none() && state.battery_percent.is_none());
    assert_eq!(state.seen.keys().copied().collect::<Vec<_>>(), vec![0]);
    // Asked (by the flight's telemetry keeper), it streams.
    let flight = Flight::new(unasked, 20.0);
    flight
        .link
        .wait_for(WAIT, |s| s.global.is_some() && s.seen.contains_key(&245))
        .await
        .expect("GLOBAL_POSITION_INT and EXTENDED_SYS_STATE once asked");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_refuses_offboard_without_a_setpoint_stream() {
    let (_sim, port) = sitl(Flavour::Px4, 4.0).await;
    let flight = Flight::new(link(port), 20.0);
    flight.wait_for_autopilot(WAIT).await.unwrap();
    let error = flight.set_mode(FlightMode::External).await.unwrap_err();
    // As PX4's Commander answers a mode whose requirements fail.
    assert!(
        error.to_string().contains("TEMPORARILY_REJECTED"),
        "{error}"
    );
    let text = flight
        .link
        .wait_for(WAIT, |s| s.status_text.is_some())
        .await
        .and_then(|s| s.status_text)
        .unwrap();
    assert!(text.value.contains("Offboard denied"), "{}", text.value);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn link_loss_is_reported_and_recovers() {
    let (sim, port) = sitl(Flavour::Px4, 1.0).await;
    let link = link(port);
    let mut status = link.status();
    tokio::time::timeout(WAIT, status.wait_for(|s| *s == LinkStatus::Up))
        .await
        .unwrap()
        .unwrap();
    sim.set_silent(true);
    tokio::time::timeout(
        Duration::from_secs(5),
        status.wait_for(|s| *s == LinkStatus::Lost),
    )
    .await
    .expect("loss reported within 5 s")
    .unwrap();
    sim.set_silent(false);
    tokio::time::timeout(
        Duration::from_secs(5),
        status.wait_for(|s| *s == LinkStatus::Up),
    )
    .await
    .expect("link back once the autopilot answers")
    .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_command_nobody_answers_times_out_after_its_retries() {
    let (sim, port) = sitl(Flavour::ArduPilot, 1.0).await;
    let mut config = LinkConfig::new(format!("udpout:127.0.0.1:{port}"));
    config.command_timeout = Duration::from_millis(150);
    config.command_retries = 2;
    let flight = Flight::new(VehicleLink::start(config), 20.0);
    flight.wait_for_autopilot(WAIT).await.unwrap();
    sim.set_silent(true);
    let started = std::time::Instant::now();
    let error = flight.arm().await.unwrap_err().to_string();
    assert!(error.contains("3 attempts"), "{error}");
    assert!(started.elapsed() >= Duration::from_millis(440));
}

fn local_position(x: f32) -> Message {
    Message::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: 1_000,
        x,
        y: 0.0,
        z: -10.0,
        ..Default::default()
    })
}

/// The link on a UDP server (`udpin`), as with an autopilot that sends to the companion:
/// another host on the network that claims the autopilot's ids is not believed, and junk
/// from it does not take our replies.
#[tokio::test]
async fn on_udpin_only_the_autopilots_address_speaks_for_it() {
    let port = free_udp_port();
    let mut config = LinkConfig::new(format!("udpin:127.0.0.1:{port}"));
    config.heartbeat_timeout = Duration::from_millis(1500);
    let link = VehicleLink::start(config);
    let to = format!("127.0.0.1:{port}");
    let autopilot = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let impostor = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();

    // The link opens in the background: the autopilot beats until it is heard.
    let heard = async {
        loop {
            autopilot
                .send_to(&encode(1, 1, &crate::common::px4_heartbeat()), &to)
                .await
                .unwrap();
            autopilot
                .send_to(&encode(1, 1, &local_position(10.0)), &to)
                .await
                .unwrap();
            if link.snapshot().local.is_some() {
                return;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    };
    tokio::time::timeout(WAIT, heard)
        .await
        .expect("autopilot heard");

    // 5 km away, with the autopilot's ids, from another port; then junk from there.
    for _ in 0..5 {
        impostor
            .send_to(&encode(1, 1, &local_position(5_000.0)), &to)
            .await
            .unwrap();
        impostor.send_to(&[0x55], &to).await.unwrap();
    }
    // The autopilot's next frame arrives after them; once it is in, they were seen.
    autopilot
        .send_to(&encode(1, 1, &local_position(11.0)), &to)
        .await
        .unwrap();
    link.wait_for(WAIT, |s| s.local.is_some_and(|l| l.value.x == 11.0))
        .await
        .expect("the autopilot's position");
    assert!(
        link.counters()
            .impostors
            .load(std::sync::atomic::Ordering::Relaxed)
            >= 5
    );

    // Our heartbeat goes to the autopilot, none to the impostor.
    let mut buffer = [0u8; 300];
    let beat = tokio::time::timeout(Duration::from_secs(3), autopilot.recv(&mut buffer)).await;
    assert!(beat.is_ok(), "no heartbeat reached the autopilot");
    let stolen =
        tokio::time::timeout(Duration::from_millis(1500), impostor.recv(&mut buffer)).await;
    assert!(stolen.is_err(), "the impostor got our frames");
}
