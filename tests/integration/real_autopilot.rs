//! The daemon against autopilots that behave as the real ones do (`vehicle-sim`'s ArduCopter
//! and PX4 rules, from their sources and from flights against them), in one process over
//! real UDP on 127.0.0.1: zero stream rates until asked, no EXTENDED_SYS_STATE unless asked
//! (or at all), an EKF origin away from home, a pilot on the remote, a capped climb, a reboot.

use crate::common::daemon::SMALL_AREA;
use crate::common::free_udp_port;
use sarpilot::daemon::{self, DaemonConfig, HostEvent, RunOptions, RunSummary};
use sarpilot::mission::Phase;
use sarpilot::sitl::{Autopilot, Happening, ModeBehaviour, Sitl, SitlConfig};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

const SPEEDUP: f64 = 5.0;

struct Flight {
    sitl: Sitl,
    logs: mpsc::UnboundedReceiver<HostEvent>,
    seen: Vec<String>,
    run: tokio::task::JoinHandle<anyhow::Result<RunSummary>>,
    _dir: TempDir,
}

struct TempDir(std::path::PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

async fn fly(
    name: &str,
    autopilot: Autopilot,
    sitl_setup: impl FnOnce(&mut SitlConfig),
    sections: &str,
) -> Flight {
    let port = free_udp_port();
    let mut sitl_config = SitlConfig::new(format!("udpin:127.0.0.1:{port}"), autopilot);
    sitl_config.speedup = SPEEDUP;
    sitl_setup(&mut sitl_config);
    let sitl = Sitl::start(sitl_config).await.expect("vehicle-sim starts");
    let dir = std::env::temp_dir().join(format!("sarpilot-real-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("sarpilot.toml");
    let sections = format!("{SMALL_AREA}\n{sections}");
    let text =
        crate::common::daemon::base_config(port, &dir.join("state"), "enabled = false", &sections);
    std::fs::write(&path, text).unwrap();
    let config = DaemonConfig::load(Some(&path)).expect("valid config");
    let (follower, logs) = mpsc::unbounded_channel();
    let run = tokio::spawn(daemon::run(
        config,
        RunOptions {
            exit_when_landed: true,
            events: Some(follower),
            ..RunOptions::default()
        },
    ));
    Flight {
        sitl,
        logs,
        seen: Vec::new(),
        run,
        _dir: TempDir(dir),
    }
}

const SURVIVOR: &str = r#"
[virtual_survivor]
start_m = [40.0, 35.0]
heading_deg = 30.0
speed_mps = 1.0
observer_m = [55.0, 61.0]
observer_radius_m = 5.0
time_scale = 5.0
"#;

impl Flight {
    /// Waits for a mission log line containing `needle`; returns when it came.
    async fn wait_for(&mut self, needle: &str, timeout: Duration) -> Instant {
        if self.seen.iter().any(|line| line.contains(needle)) {
            return Instant::now();
        }
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            match tokio::time::timeout_at(deadline, self.logs.recv()).await {
                Ok(Some(HostEvent::Log { record, .. })) => {
                    let line = record.message.clone();
                    self.seen.push(line.clone());
                    if line.contains(needle) {
                        return Instant::now();
                    }
                }
                Ok(Some(_)) => {}
                _ => panic!(
                    "no {needle:?} within {timeout:?}; logged:\n{}",
                    self.seen.join("\n")
                ),
            }
        }
    }

    /// Waits for the daemon to end, which must be in `landed`.
    async fn finish(mut self, timeout: Duration) -> (RunSummary, Vec<String>, Sitl) {
        let summary = tokio::time::timeout(timeout, &mut self.run)
            .await
            .unwrap_or_else(|_| panic!("no landing; logged:\n{}", self.seen.join("\n")))
            .expect("the daemon task ends")
            .expect("the daemon ends well");
        while let Ok(event) = self.logs.try_recv() {
            if let HostEvent::Log { record, .. } = event {
                self.seen.push(record.message);
            }
        }
        assert_eq!(summary.phase, Phase::Landed, "{}", self.seen.join("\n"));
        (summary, self.seen, self.sitl)
    }
}

fn landed_at_home(sitl: &Sitl) {
    let v = sitl.vehicle().unwrap();
    let [n, e, _] = v.position_ned();
    let [hn, he, _] = v.home_ned();
    assert!(v.on_ground() && !v.armed);
    assert!(
        (n - hn).hypot(e - he) < 2.0,
        "landed at ({n:.1}, {e:.1}), home is ({hn:.1}, {he:.1}) in the EKF frame"
    );
}

async fn whole_mission(name: &str, autopilot: Autopilot) {
    let flight = fly(name, autopilot, |_| {}, SURVIVOR).await;
    let (summary, log, sitl) = flight.finish(Duration::from_secs(120)).await;
    assert!(summary.found.is_some(), "{}", log.join("\n"));
    for needle in [
        "-> taking-off",
        "-> patrol",
        "-> dash",
        "-> search",
        "-> found",
        "-> returning: survivor found",
        "-> landed",
    ] {
        assert!(
            log.iter().any(|l| l.contains(needle)),
            "no {needle:?}:\n{}",
            log.join("\n")
        );
    }
    landed_at_home(&sitl);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_with_default_parameters_flies_the_whole_mission() {
    whole_mission("ardupilot", Autopilot::ArduCopter).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_flies_the_whole_mission_with_home_away_from_the_ekf_origin() {
    whole_mission("px4", Autopilot::Px4).await;
}

/// The daemon reads RTL_SPEED, RTL_ALT, ... with PARAM_REQUEST_READ over the link and times
/// the battery failsafe's return from them (here a slow 3 m/s return from 30 m).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_return_is_timed_from_the_parameters_the_autopilot_answers() {
    let mut flight = fly(
        "rtl-params",
        Autopilot::ArduCopter,
        |c| {
            for (name, value) in [("RTL_SPEED", 300.0), ("RTL_ALT", 3000.0)] {
                c.params
                    .parameters
                    .set(name, value)
                    .expect("an ArduCopter parameter");
            }
        },
        "[failsafe]\nflight_time_limit_s = 6.0\n",
    )
    .await;
    flight
        .wait_for(
            "return from the autopilot's parameters: 3.0 m/s home at 30 m or higher, \
             1.5 / 0.5 m/s down (slow below 10 m), 5 s over home",
            Duration::from_secs(30),
        )
        .await;
    let (_, _, sitl) = flight.finish(Duration::from_secs(120)).await;
    landed_at_home(&sitl);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_extended_sys_state_the_landing_is_still_seen() {
    let flight = fly(
        "no-ess",
        Autopilot::ArduCopter,
        |c| c.unsupported_messages.push(245),
        "[failsafe]\nflight_time_limit_s = 6.0\n",
    )
    .await;
    let (_, _, sitl) = flight.finish(Duration::from_secs(90)).await;
    landed_at_home(&sitl);
}

async fn pilot_takeover(name: &str, autopilot: Autopilot) {
    let mut flight = fly(
        name,
        autopilot,
        |_| {},
        "[failsafe]\nflight_time_limit_s = 25.0\n",
    )
    .await;
    flight.wait_for("-> patrol", Duration::from_secs(40)).await;
    // Under our control and under way (by then the daemon has seen our mode in a heartbeat).
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let v = flight.sitl.vehicle().unwrap();
        let [vn, ve, _] = v.velocity_ned();
        let ours = autopilot.behaviour(v.custom_mode) == Some(ModeBehaviour::FollowTargets);
        if ours && vn.hypot(ve) > 2.0 {
            break;
        }
        assert!(Instant::now() < deadline, "never under way in our mode");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let switched = Instant::now();
    flight.sitl.happen(Happening::PilotTakesOver);
    let noticed = flight
        .wait_for(
            "-> taken-over: the pilot took control",
            Duration::from_secs(5),
        )
        .await;
    let delay = noticed - switched;
    assert!(delay < Duration::from_secs(2), "noticed after {delay:?}");
    // Nothing fights the pilot: the mode stays theirs, whatever the daemon's timers do.
    for _ in 0..30 {
        tokio::time::sleep(Duration::from_millis(100)).await;
        let v = flight.sitl.vehicle().unwrap();
        assert_eq!(
            autopilot.behaviour(v.custom_mode),
            Some(ModeBehaviour::Pilot),
            "mode taken back from the pilot"
        );
    }
    // The pilot flips back: PX4 accepts only with setpoints streaming, which they are.
    flight.sitl.happen(Happening::PilotGivesBack);
    flight
        .wait_for("-> patrol: control given back", Duration::from_secs(5))
        .await;
    flight.finish(Duration::from_secs(90)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_pilot_takeover_on_px4_is_noticed_not_fought_and_given_back() {
    pilot_takeover("takeover-px4", Autopilot::Px4).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_pilot_takeover_on_ardupilot_is_noticed_not_fought_and_given_back() {
    pilot_takeover("takeover-ardupilot", Autopilot::ArduCopter).await;
}

async fn capped_climb(name: &str, autopilot: Autopilot) {
    let flight = fly(
        name,
        autopilot,
        |c| c.params.max_altitude_m = Some(6.0),
        "[failsafe]\nflight_time_limit_s = 20.0\n",
    )
    .await;
    let (_, log, sitl) = flight.finish(Duration::from_secs(120)).await;
    assert!(
        log.iter().any(|l| l.contains("climb stopped at")),
        "{}",
        log.join("\n")
    );
    let take_offs = log.iter().filter(|l| l.contains("-> taking-off")).count();
    assert_eq!(take_offs, 1, "{}", log.join("\n"));
    landed_at_home(&sitl);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_climb_capped_by_a_geofence_on_px4_searches_below_and_never_rearms() {
    capped_climb("capped-px4", Autopilot::Px4).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_climb_capped_by_a_geofence_on_ardupilot_searches_below_and_never_rearms() {
    capped_climb("capped-ardupilot", Autopilot::ArduCopter).await;
}

/// The search area is placed from home, not from the EKF origin: with the two 50 m apart,
/// the patrol's first waypoint is a corner cell of the area around home.
async fn area_around_home(name: &str, autopilot: Autopilot) {
    let mut flight = fly(
        name,
        autopilot,
        |c| c.params.home_ned = [30.0, -40.0],
        "[failsafe]\nflight_time_limit_s = 25.0\n",
    )
    .await;
    flight.wait_for("-> patrol", Duration::from_secs(40)).await;
    let corners = [(-81.0, -81.0), (81.0, -81.0), (-81.0, 81.0), (81.0, 81.0)];
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let v = flight.sitl.vehicle().unwrap();
        let [n, e, _] = v.position_ned();
        let [hn, he, _] = v.home_ned();
        let (east, north) = (e - he, n - hn);
        if corners
            .iter()
            .any(|(x, y)| (east - x).hypot(north - y) < 3.0)
        {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "never at a corner of the area around home; at ({east:.0}, {north:.0}) from home"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let (_, log, sitl) = flight.finish(Duration::from_secs(90)).await;
    assert!(
        !log.iter().any(|l| l.contains("geofence")),
        "{}",
        log.join("\n")
    );
    landed_at_home(&sitl);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_flies_the_area_around_home_not_around_the_ekf_origin() {
    area_around_home("frame-px4", Autopilot::Px4).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_flies_the_area_around_home_not_around_the_ekf_origin() {
    area_around_home("frame-ardupilot", Autopilot::ArduCopter).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_autopilot_reboot_before_take_off_is_asked_again_and_flies() {
    // ArduPilot forgets its stream rates on a reboot; the daemon asked before it.
    let flight = fly(
        "reboot",
        Autopilot::ArduCopter,
        |c| c.script.push((3.0, Happening::Reboot)),
        "[failsafe]\nflight_time_limit_s = 6.0\n",
    )
    .await;
    let (_, _, sitl) = flight.finish(Duration::from_secs(120)).await;
    landed_at_home(&sitl);
}
