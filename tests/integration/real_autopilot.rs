//! The daemon against autopilots that behave as the real ones do (`vehicle-sim`'s ArduCopter
//! and PX4 rules, from their sources and from flights against them), in one process over
//! real UDP on 127.0.0.1: zero stream rates until asked, no EXTENDED_SYS_STATE unless asked
//! (or at all), an EKF origin away from home, a pilot on the remote, a capped climb, a reboot.

use crate::common::daemon::SMALL_AREA;
use crate::common::free_udp_port;
use sarpilot::daemon::{self, Clock, DaemonConfig, HostEvent, RunOptions, RunSummary};
use sarpilot::mission::{Level, LogRecord, Phase};
use sarpilot::sitl::{Autopilot, Happening, ModeBehaviour, Sitl, SitlConfig};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

const SPEEDUP: f64 = 5.0;

struct Flight {
    sitl: Sitl,
    logs: mpsc::UnboundedReceiver<HostEvent>,
    seen: Vec<String>,
    /// Every record so far, with its mission time.
    records: Vec<(f64, LogRecord)>,
    run: tokio::task::JoinHandle<anyhow::Result<RunSummary>>,
    _dir: TempDir,
}

struct TempDir(std::path::PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// How a flight's daemon runs, besides its sections.
struct Options {
    speedup: f64,
    /// The daemon flies by the simulated vehicle's clock, as the demo does (else by the
    /// system's, as `sarpilot run` does).
    vehicle_clock: bool,
    /// Edits of the base configuration, `(text, replacement)`: its keys changed, others
    /// added to its sections.
    edits: &'static [(&'static str, &'static str)],
}

const DEFAULT: Options = Options {
    speedup: SPEEDUP,
    vehicle_clock: false,
    edits: &[],
};

async fn fly(
    name: &str,
    autopilot: Autopilot,
    sitl_setup: impl FnOnce(&mut SitlConfig),
    sections: &str,
) -> Flight {
    fly_with(name, autopilot, sitl_setup, sections, DEFAULT).await
}

async fn fly_with(
    name: &str,
    autopilot: Autopilot,
    sitl_setup: impl FnOnce(&mut SitlConfig),
    sections: &str,
    options: Options,
) -> Flight {
    let port = free_udp_port();
    let mut sitl_config = SitlConfig::new(format!("udpin:127.0.0.1:{port}"), autopilot);
    sitl_config.speedup = options.speedup;
    sitl_setup(&mut sitl_config);
    let sitl = Sitl::start(sitl_config).await.expect("vehicle-sim starts");
    let dir = std::env::temp_dir().join(format!("sarpilot-real-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("sarpilot.toml");
    let sections = format!("{SMALL_AREA}\n{sections}");
    let mut text =
        crate::common::daemon::base_config(port, &dir.join("state"), "enabled = false", &sections);
    for (from, to) in options.edits {
        assert!(
            text.contains(from),
            "{from:?} is not in the base configuration"
        );
        text = text.replacen(from, to, 1);
    }
    std::fs::write(&path, text).unwrap();
    let config = DaemonConfig::load(Some(&path)).expect("valid config");
    let (follower, logs) = mpsc::unbounded_channel();
    let (clock, time_scale) = if options.vehicle_clock {
        (Some(Clock::Source(sitl.clock())), options.speedup)
    } else {
        (None, 1.0)
    };
    let run = tokio::spawn(daemon::run(
        config,
        RunOptions {
            exit_when_landed: true,
            events: Some(follower),
            clock,
            time_scale,
            ..RunOptions::default()
        },
    ));
    Flight {
        sitl,
        logs,
        seen: Vec::new(),
        records: Vec::new(),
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
        self.wait_for_record(needle, timeout).await;
        Instant::now()
    }

    /// Waits for a mission log record whose message contains `needle`; returns its mission
    /// time and the record.
    async fn wait_for_record(&mut self, needle: &str, timeout: Duration) -> (f64, LogRecord) {
        if let Some(found) = self
            .records
            .iter()
            .find(|(_, r)| r.message.contains(needle))
        {
            return found.clone();
        }
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            match tokio::time::timeout_at(deadline, self.logs.recv()).await {
                Ok(Some(HostEvent::Log { time_s, record })) => {
                    self.keep(time_s, record.clone());
                    if record.message.contains(needle) {
                        return (time_s, record);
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
        self.drain();
        assert_eq!(summary.phase, Phase::Landed, "{}", self.seen.join("\n"));
        (summary, self.seen, self.sitl)
    }

    fn keep(&mut self, time_s: f64, record: LogRecord) {
        self.seen.push(record.message.clone());
        self.records.push((time_s, record));
    }

    /// Takes in what was logged so far.
    fn drain(&mut self) {
        while let Ok(event) = self.logs.try_recv() {
            if let HostEvent::Log { time_s, record } = event {
                self.keep(time_s, record);
            }
        }
    }

    /// Waits until the simulated vehicle's clock has run `seconds` on, for what must not
    /// happen in that time.
    async fn let_vehicle_time_pass(&self, seconds: f64) {
        let clock = self.sitl.clock();
        let until = clock() + seconds;
        while clock() < until {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    /// Stops the daemon that is not to land by itself.
    fn stop(mut self) -> Vec<(f64, LogRecord)> {
        self.run.abort();
        self.drain();
        self.records
    }

    /// Waits until the vehicle flies under our control and is under way (by then the daemon
    /// has seen our mode in a heartbeat, and watches for another).
    async fn under_way(&self, autopilot: Autopilot) {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let v = self.sitl.vehicle().unwrap();
            let [vn, ve, _] = v.velocity_ned();
            let ours = autopilot.behaviour(v.custom_mode) == Some(ModeBehaviour::FollowTargets);
            if ours && vn.hypot(ve) > 2.0 {
                return;
            }
            assert!(Instant::now() < deadline, "never under way in our mode");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
}

fn errors(records: &[(f64, LogRecord)]) -> Vec<&str> {
    records
        .iter()
        .filter(|(_, r)| r.level == Level::Error)
        .map(|(_, r)| r.message.as_str())
        .collect()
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
    flight.under_way(autopilot).await;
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

/// A take-off the autopilot accepts and that never lifts off (vehicle-sim's first take-off
/// stalls, and it disarms itself 10 s later) is given up after the 8 s stall watch and flown
/// again from preflight; the watch runs on the mission's clock, here ten times the wall's.
async fn stalled_take_off(name: &str, autopilot: Autopilot) {
    let flight = fly_with(
        name,
        autopilot,
        |c| c.params.take_off_stalls = 1,
        "[failsafe]\nflight_time_limit_s = 20.0\n",
        Options {
            speedup: 10.0,
            vehicle_clock: true,
            edits: &[("heartbeat_timeout_s = 1.5", "heartbeat_timeout_s = 5.0")],
        },
    )
    .await;
    let (_, log, sitl) = flight.finish(Duration::from_secs(120)).await;
    assert!(
        log.iter()
            .any(|l| l.contains("the climb stalled at 0.0 m, still near the ground")),
        "{}",
        log.join("\n")
    );
    let take_offs = log.iter().filter(|l| l.contains("-> taking-off")).count();
    assert_eq!(take_offs, 2, "{}", log.join("\n"));
    assert!(
        log.iter().any(|l| l.contains("-> patrol")),
        "{}",
        log.join("\n")
    );
    landed_at_home(&sitl);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_take_off_stalled_on_the_ground_on_px4_is_flown_again() {
    stalled_take_off("stalled-px4", Autopilot::Px4).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_take_off_stalled_on_the_ground_on_ardupilot_is_flown_again() {
    stalled_take_off("stalled-ardupilot", Autopilot::ArduCopter).await;
}

/// The search area is placed from home, not from the EKF origin: with the two 50 m apart,
/// the patrol's first waypoint is a corner of the area around home: the corner cell of the
/// lawn-mower's lanes, or the corner of the coverage patrol's, one cell in from the edge
/// (the edge is its edge passes' to fly).
async fn area_around_home(name: &str, autopilot: Autopilot) {
    let mut flight = fly(
        name,
        autopilot,
        |c| c.params.home_ned = [30.0, -40.0],
        "[failsafe]\nflight_time_limit_s = 25.0\n",
    )
    .await;
    flight.wait_for("-> patrol", Duration::from_secs(40)).await;
    let corners = [81.0, 63.0].map(|c| [(-c, -c), (c, -c), (-c, c), (c, c)]);
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let v = flight.sitl.vehicle().unwrap();
        let [n, e, _] = v.position_ned();
        let [hn, he, _] = v.home_ned();
        let (east, north) = (e - he, n - hn);
        if corners
            .iter()
            .flatten()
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

/// A normal start: the autopilot is not ready for a while after boot (PX4 converges its
/// estimator and runs its health checks, ArduPilot its pre-arm checks) and says so in
/// SYS_STATUS. The daemon waits for it instead of being refused, and logs no error.
async fn waits_for_the_prearm_checks(name: &str, autopilot: Autopilot) {
    let mut flight = fly(
        name,
        autopilot,
        |c| c.params.prearm_delay_s = 20.0,
        "[failsafe]\nflight_time_limit_s = 6.0\n",
    )
    .await;
    flight
        .wait_for(
            "waiting for the autopilot's own pre-arm checks",
            Duration::from_secs(30),
        )
        .await;
    let (_, _, sitl) = flight.finish(Duration::from_secs(120)).await;
    landed_at_home(&sitl);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_not_ready_at_boot_is_waited_for_and_nothing_is_an_error() {
    let mut flight = fly(
        "prearm-px4",
        Autopilot::Px4,
        |c| c.params.prearm_delay_s = 20.0,
        "[failsafe]\nflight_time_limit_s = 6.0\n",
    )
    .await;
    flight.wait_for("-> landed", Duration::from_secs(120)).await;
    flight.drain();
    let records = flight.records.clone();
    let (_, log, sitl) = flight.finish(Duration::from_secs(30)).await;
    assert!(errors(&records).is_empty(), "{}", log.join("\n"));
    for refused in ["ARM_REFUSED", "TakeOff failed", "refused to arm"] {
        assert!(
            !log.iter().any(|l| l.contains(refused)),
            "{refused}:\n{}",
            log.join("\n")
        );
    }
    assert!(
        log.iter().any(|l| l.contains("pre-arm checks")),
        "{}",
        log.join("\n")
    );
    landed_at_home(&sitl);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_not_ready_at_boot_is_waited_for() {
    waits_for_the_prearm_checks("prearm-ardupilot", Autopilot::ArduCopter).await;
}

/// The autopilot set so that it would not come home if the daemon died: `auto_start`
/// refuses to take off and names the parameter to set.
async fn refuses_an_unsafe_companion_loss(
    name: &str,
    autopilot: Autopilot,
    parameter: &'static str,
    value: f32,
) {
    let mut flight = fly(
        name,
        autopilot,
        |c| {
            c.params
                .parameters
                .set(parameter, value)
                .expect("a parameter of this autopilot");
        },
        "",
    )
    .await;
    let (_, refusal) = flight
        .wait_for_record("not taking off automatically", Duration::from_secs(30))
        .await;
    assert_eq!(refusal.level, Level::Warn);
    assert!(
        refusal.message.contains(&format!("set {parameter} to")),
        "{}",
        refusal.message
    );
    // It does not give in: a minute of the vehicle's time later, still on the ground.
    flight.let_vehicle_time_pass(60.0).await;
    let v = flight.sitl.vehicle().unwrap();
    assert!(!v.armed && v.on_ground());
    let records = flight.stop();
    assert!(errors(&records).is_empty(), "{records:?}");
    assert!(
        !records
            .iter()
            .any(|(_, r)| r.message.contains("-> taking-off")),
        "{records:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn px4_on_its_default_offboard_loss_action_is_not_taken_off_automatically() {
    refuses_an_unsafe_companion_loss("unsafe-px4", Autopilot::Px4, "COM_OBL_RC_ACT", 0.0).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_without_scripting_is_not_taken_off_automatically() {
    refuses_an_unsafe_companion_loss("unsafe-ardupilot", Autopilot::ArduCopter, "SCR_ENABLE", 0.0)
        .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unsafe_companion_loss_setting_accepted_by_the_configuration_flies() {
    let mut flight = fly_with(
        "unsafe-accepted",
        Autopilot::ArduCopter,
        |c| {
            c.params
                .parameters
                .set("SARC_ENABLE", 0.0)
                .expect("the script's parameter");
        },
        "[failsafe]\nflight_time_limit_s = 6.0\n",
        Options {
            edits: &[(
                "auto_start = true",
                "auto_start = true\naccept_unsafe_companion_loss = true",
            )],
            ..DEFAULT
        },
    )
    .await;
    let (_, warning) = flight
        .wait_for_record("taking off although", Duration::from_secs(30))
        .await;
    assert!(
        warning.message.contains("SARC_ENABLE"),
        "{}",
        warning.message
    );
    let (_, _, sitl) = flight.finish(Duration::from_secs(120)).await;
    landed_at_home(&sitl);
}

/// A ground station puts the vehicle in Hold on the autopilot's telemetry port. The
/// takeover is the ground station's (seen in a forwarded SET_MODE) or a mode command that
/// sarpilot does not see (a COMMAND_LONG to the autopilot, which neither autopilot forwards),
/// never the autopilot's failsafe, which the autopilot would have announced.
async fn a_ground_station_holds(name: &str, autopilot: Autopilot, set_mode: bool, says: &str) {
    let telemetry = free_udp_port();
    let mut flight = fly(
        name,
        autopilot,
        |c| c.telemetry = Some(format!("udpin:127.0.0.1:{telemetry}")),
        "",
    )
    .await;
    flight.wait_for("-> patrol", Duration::from_secs(40)).await;
    flight.under_way(autopilot).await;
    let station = crate::common::ground::GroundStation::connect(telemetry);
    let hold = autopilot.mode_for(ModeBehaviour::Hold);
    let command = if set_mode {
        set_mode_message(hold)
    } else {
        let (main, sub) = match autopilot {
            Autopilot::Px4 => ((hold >> 16) & 0xff, hold >> 24),
            Autopilot::ArduCopter => (hold, 0),
        };
        sarpilot::vehicle::Message::COMMAND_LONG(sarpilot::dialect::COMMAND_LONG_DATA {
            command: sarpilot::dialect::MavCmd::MAV_CMD_DO_SET_MODE,
            param1: 1.0,
            param2: main as f32,
            param3: sub as f32,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    };
    station.send(&command);
    let (_, takeover) = flight
        .wait_for_record("-> taken-over", Duration::from_secs(10))
        .await;
    assert!(takeover.message.contains(says), "{}", takeover.message);
    flight.drain();
    let records = flight.stop();
    let named = records
        .iter()
        .find_map(|(_, r)| {
            r.fields
                .iter()
                .find(|(k, _)| *k == "TAKEOVER")
                .map(|(_, v)| v.clone())
        })
        .expect("a TAKEOVER field");
    assert_ne!(named, "autopilot-failsafe", "{records:?}");
}

/// A SET_MODE to system 1, as MAVProxy's `mode` sends it (deprecated, and still sent).
#[allow(deprecated)]
fn set_mode_message(custom_mode: u32) -> sarpilot::vehicle::Message {
    sarpilot::vehicle::Message::SET_MODE(sarpilot::dialect::SET_MODE_DATA {
        custom_mode,
        target_system: 1,
        base_mode: sarpilot::dialect::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ground_stations_set_mode_hold_on_ardupilot_is_the_ground_stations() {
    a_ground_station_holds(
        "gcs-hold-ardupilot",
        Autopilot::ArduCopter,
        true,
        "a ground station (system 255) commanded Hold",
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_ground_stations_hold_command_on_px4_is_no_failsafe() {
    a_ground_station_holds(
        "gcs-hold-px4",
        Autopilot::Px4,
        false,
        "by a mode command (a ground station or the remote), no failsafe told",
    )
    .await;
}

/// One clock: at a tenfold speed-up, on the vehicle's clock, the estimate that stops
/// updating is stale after `position_timeout_s` of mission time, not ten times that.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_stale_position_failsafe_triggers_on_mission_time_at_a_speedup() {
    const TIMEOUT_S: f64 = 2.0;
    let mut flight = fly_with(
        "stale-speedup",
        Autopilot::Px4,
        |_| {},
        "[failsafe]\nposition_timeout_s = 2.0\n",
        Options {
            speedup: 10.0,
            vehicle_clock: true,
            // The heartbeat timeout is on mission time too: 5 s of it is half a second of a
            // busy machine's scheduling at ten times the speed.
            edits: &[("heartbeat_timeout_s = 1.5", "heartbeat_timeout_s = 5.0")],
        },
    )
    .await;
    flight.wait_for("-> patrol", Duration::from_secs(40)).await;
    let lost_at = (flight.sitl.clock())();
    flight.sitl.happen(Happening::PositionLost);
    let (at, record) = flight
        .wait_for_record("stale-position", Duration::from_secs(30))
        .await;
    // The age counts from the last position heard, up to one sample (LOCAL_POSITION_NED at
    // 20 Hz) before the loss was made to happen.
    const SAMPLE_S: f64 = 0.05;
    let after = at - lost_at;
    assert!(
        (TIMEOUT_S - SAMPLE_S..TIMEOUT_S + 1.5).contains(&after),
        "stale after {after:.2} s of mission time, not {TIMEOUT_S} s: {}",
        record.message
    );
    flight.stop();
}
