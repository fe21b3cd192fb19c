//! `sarpilot demo`: the whole system on the built-in simulated vehicle. The simulated
//! autopilot runs in this process on a loopback UDP port; the real daemon code flies it over
//! MAVLink in the vehicle's time (so a speed-up scales nothing by hand); the daemon's virtual
//! world plays the simulator's world of the run (`sim --seed --run`): its survivors, all its
//! observers and their reports, its false alarms and its camera rule. The demo plays the
//! operator, who answers each detection over the radio (MAV_CMD_USER_2) as the scenario's
//! operator does: after its delay, a survivor confirmed and a false alarm rejected.

use anyhow::{Context, Result, bail};
use sarpilot::daemon::{
    self, Clock, ControlConfig, DaemonConfig, HostEvent, RunOptions, ShutdownAction, StateConfig,
};
use sarpilot::geo::Vec2;
use sarpilot::mission::{
    DetectionConfig, FailsafeConfig, OnUnconfirmed, ResumePolicy, SearchConfig, Survivors,
};
use sarpilot::planner::StrategyKind;
use sarpilot::sim::scenario::Unconfirmed;
use sarpilot::sim::{self, Scenario};
use sarpilot::sitl::{Autopilot, Sitl, SitlConfig};
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct DemoArgs {
    /// The scenario whose area, vehicle and survivor the demo plays.
    #[arg(long, default_value = "paper-table-1.1-v0.6")]
    scenario: String,
    /// The strategy flown; by default the daemon's (`[search] strategy`).
    #[arg(long, value_parser = super::strategy_parser(), default_value = "moving-target-coverage")]
    strategy: StrategyKind,
    #[arg(long, value_parser = super::autopilot_parser(), default_value = "px4")]
    flavour: Autopilot,
    /// Which random survivor of the scenario (as `sim --seed --run`).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long, default_value_t = 0)]
    run: u64,
    /// Simulated seconds per wall-clock second.
    #[arg(long, default_value_t = 10.0)]
    speedup: f64,
    /// Survivors in the world, all to be found and confirmed (the scenario's number when
    /// absent); the first is the one of `sim --survivors 1`'s world.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=20))]
    survivors: Option<u32>,
    /// Draw the flown trajectory and the survivor's to a .png or .svg file.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Drones searching together: one daemon and one simulated autopilot each, a fleet
    /// over Zenoh on loopback; observer k calls drone k mod N + 1, as in `sim --drones`.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=8))]
    drones: u16,
}

pub fn run(args: &DemoArgs) -> Result<()> {
    if !(args.speedup.is_finite() && args.speedup >= 1.0 && args.speedup <= 50.0) {
        bail!("--speedup must be between 1 and 50");
    }
    let mut scenario =
        Scenario::load(&args.scenario).with_context(|| format!("--scenario {}", args.scenario))?;
    if let Some(n) = args.survivors {
        scenario.survivor.survivors = n;
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    if args.drones > 1 {
        return runtime.block_on(fleet_demo(args, scenario));
    }
    runtime.block_on(demo(args, scenario))
}

/// A free loopback port of `kind` (the OS picks, the socket is closed again).
fn free_port(tcp: bool) -> Result<u16> {
    Ok(if tcp {
        std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port()
    } else {
        std::net::UdpSocket::bind("127.0.0.1:0")?
            .local_addr()?
            .port()
    })
}

/// Several daemons over Zenoh on loopback, each flying its own simulated autopilot from the
/// same take-off point, one survivor: prints the fleet's timeline and who searched what.
async fn fleet_demo(args: &DemoArgs, scenario: Scenario) -> Result<()> {
    let drones = usize::from(args.drones);
    let zenoh_ports: Vec<u16> = (0..drones)
        .map(|_| free_port(true))
        .collect::<Result<_>>()?;
    let fleet_name = format!("demo-{}", std::process::id());
    println!(
        "sarpilot demo: {} drones over Zenoh on loopback (fleet {fleet_name}), {} on {}, {} simulated {:?} autopilots at {}x speed",
        drones,
        args.strategy.name(),
        scenario.name,
        drones,
        args.flavour,
        args.speedup
    );
    println!(
        "the observers call drone k mod {drones} + 1; times: each vehicle's clock
"
    );
    let (follower, mut events) = tokio::sync::mpsc::unbounded_channel::<(u16, HostEvent)>();
    let wall = Instant::now();
    let mut tasks = Vec::new();
    let mut operators = Vec::new();
    let mut state_dirs = Vec::new();
    // The demo's fleet is signed, as every fleet is by default: one new key for all.
    let key_dir = std::env::temp_dir().join(format!("sarpilot-demo-{}-key", std::process::id()));
    let _ = std::fs::remove_dir_all(&key_dir);
    std::fs::create_dir_all(&key_dir)?;
    state_dirs.push(key_dir.clone());
    let key_file = key_dir.join("fleet.key");
    sarpilot::fleet::write_key(&key_file)?;
    for index in 0..drones {
        let id = u16::try_from(index + 1).unwrap_or(u16::MAX);
        let port = free_port(false)?;
        let state_dir =
            std::env::temp_dir().join(format!("sarpilot-demo-{}-{id}", std::process::id()));
        state_dirs.push(state_dir.clone());
        let ground_port = free_port(false)?;
        let mut plan = plan(args, &scenario, port, Some(ground_port), state_dir)?;
        if let Some(world) = &mut plan.config.virtual_world {
            // Each drone's own observers call it; the fleet tells the others.
            world.drone_rank = u32::try_from(index).unwrap_or(u32::MAX);
            world.fleet_size = u32::from(args.drones);
        }
        plan.config.vehicle.system_id = u8::try_from(id).unwrap_or(u8::MAX);
        plan.config.fleet = sarpilot::fleet::FleetConfig {
            enabled: true,
            name: fleet_name.clone(),
            drone_id: id,
            listen: vec![format!("tcp/127.0.0.1:{}", zenoh_ports[index])],
            connect: zenoh_ports
                .iter()
                .enumerate()
                .filter(|&(other, _)| other != index)
                .map(|(_, port)| format!("tcp/127.0.0.1:{port}"))
                .collect(),
            signing_key_file: key_file.clone(),
            // Each its own altitude layer, the take-offs in turn.
            members: (1..=drones).filter_map(|m| u16::try_from(m).ok()).collect(),
            ..Default::default()
        };
        plan.config.validate()?;
        let mut sitl_config = SitlConfig::new(format!("udpin:127.0.0.1:{port}"), args.flavour);
        sitl_config.speedup = args.speedup;
        sitl_config.params = sim::pair::vehicle_params(&scenario, args.flavour);
        let sitl = Sitl::start(sitl_config)
            .await
            .context("starting a simulated autopilot")?;
        let (own_follower, mut own_events) = tokio::sync::mpsc::unbounded_channel::<HostEvent>();
        let relay = follower.clone();
        tokio::spawn(async move {
            while let Some(event) = own_events.recv().await {
                let _ = relay.send((id, event));
            }
        });
        operators.push((
            Operator::new(
                format!("udpout:127.0.0.1:{ground_port}"),
                plan.config.vehicle.system_id,
                &scenario,
            ),
            Clock::Source(sitl.clock()),
        ));
        let options = RunOptions {
            exit_when_landed: true,
            events: Some(own_follower),
            clock: Some(Clock::Source(sitl.clock())),
            time_scale: args.speedup,
            config_path: None,
        };
        let config = plan.config.clone();
        tasks.push((
            id,
            plan.home,
            sitl,
            tokio::spawn(daemon::run(config, options)),
        ));
    }
    drop(follower);
    println!("{:>8}  {:>5}  {:<22} event", "sim s", "drone", "phase");
    let mut phases = vec![sarpilot::mission::Phase::WaitingForVehicle; drones];
    let interesting = |message: &str| {
        ["phase ", "report", "found", "fleet", "survivor", "failsafe"]
            .iter()
            .any(|w| message.contains(w))
    };
    let timeout = tokio::time::sleep(Duration::from_secs(300));
    tokio::pin!(timeout);
    let mut poll = tokio::time::interval(Duration::from_millis(20));
    loop {
        tokio::select! {
            _ = poll.tick() => {
                for (index, (operator, clock)) in operators.iter_mut().enumerate() {
                    operator.answer(clock.now_s(), &format!("drone {}: ", index + 1));
                }
            }
            event = events.recv() => match event.inspect(|(id, event)| {
                if let Some((operator, _)) = operators.get_mut(usize::from(*id) - 1) {
                    operator.heard(event);
                }
            }) {
                Some((id, HostEvent::Log { time_s, record })) if interesting(&record.message) => {
                    let phase = phases[usize::from(id) - 1];
                    println!("{time_s:>8.1}  {id:>5}  {:<22} {}", phase.name(), record.message);
                }
                Some((id, HostEvent::Phase { phase, .. })) => phases[usize::from(id) - 1] = phase,
                Some(_) => {}
                None => break,
            },
            () = &mut timeout => bail!("the fleet demo did not finish in 5 minutes of wall time"),
        }
        if tasks.iter().all(|(_, _, _, task)| task.is_finished()) {
            break;
        }
    }
    println!();
    let mut found = None;
    for (id, home, _sitl, task) in tasks {
        let summary = task.await.context("a daemon task")??;
        println!(
            "drone {id}: looked at {} cells ({} after the report), {:.0} s flown, ended {}{}",
            summary.cells_looked,
            summary.cells_searched,
            summary.flight_time_s,
            summary.phase,
            summary
                .return_reason
                .as_deref()
                .map_or(String::new(), |r| format!(" ({r})"))
        );
        if let Some((t, at)) = summary.found {
            found = Some((id, t, home + at));
        }
    }
    for dir in state_dirs {
        let _ = std::fs::remove_dir_all(dir);
    }
    match found {
        Some((id, t, at)) => println!(
            "result: survivor FOUND by drone {id} at ({:.0}, {:.0}) m after {t:.0} s simulated ({} s wall)",
            at.x,
            at.y,
            wall.elapsed().as_secs()
        ),
        None => bail!("result: survivor not found"),
    }
    Ok(())
}

struct Plan {
    config: DaemonConfig,
    /// Scenario-frame position of home (the take-off point).
    home: Vec2,
    /// The world's survivors' starts and headings, its observers and false alarm places.
    survivors: Vec<(Vec2, f64)>,
    observers: usize,
    false_alarms: usize,
}

/// The daemon's configuration for the scenario: the mission `sim` flies (one
/// `sim::pair::mission_config`, the observers listed as `sim` lists them), in vehicle time,
/// with the simulator's world of the run as the daemon's virtual world, the scenario's
/// detection rules and, given `ground_port`, a ground radio the demo's operator answers on.
fn plan(
    args: &DemoArgs,
    scenario: &Scenario,
    port: u16,
    ground_port: Option<u16>,
    state_dir: PathBuf,
) -> Result<Plan> {
    let home = Vec2::new(scenario.uav.start_m[0], scenario.uav.start_m[1]);
    let stage = sim::Stage::new(scenario, args.seed, args.run, 1)?;
    let grid = scenario.grid()?;
    let mission = sim::pair::mission_config(scenario, &grid, args.strategy);
    let d = &scenario.detection;
    let survivors = scenario.survivor.survivors;
    let config = DaemonConfig {
        vehicle: daemon::VehicleConfig {
            url: format!("udpout:127.0.0.1:{port}"),
            ..Default::default()
        },
        search: SearchConfig {
            found_hover_s: d.found_hover_s,
            observers: sim::stage::observer_configs(stage.observers(), home),
            survivors: Survivors::Count(survivors),
            ..mission.search
        },
        failsafe: FailsafeConfig {
            link_regained_grace_s: 10.0,
            ..mission.failsafe
        },
        state: StateConfig {
            dir: state_dir,
            resume: ResumePolicy::Return,
        },
        control: ControlConfig {
            auto_start: true,
            on_shutdown: ShutdownAction::Return,
            // The simulated autopilot is set as deploy/sarpilot.toml asks: it comes home.
            accept_unsafe_companion_loss: false,
        },
        virtual_survivor: None,
        virtual_world: Some(daemon::VirtualWorldConfig {
            scenario: args.scenario.clone(),
            seed: args.seed,
            run: args.run,
            survivors: Some(survivors),
            drone_rank: 0,
            fleet_size: 1,
        }),
        log: Default::default(),
        // The virtual world reports and detects; no other input is needed, and several demos
        // may run side by side.
        ipc: daemon::IpcConfig {
            enabled: false,
            ..Default::default()
        },
        ground: match ground_port {
            Some(port) => daemon::GroundConfig {
                url: format!("udpin:127.0.0.1:{port}"),
                ..Default::default()
            },
            None => Default::default(),
        },
        fleet: Default::default(),
        camera: Default::default(),
        // The scenario's question: asked from its height, held as long, its policy.
        detection: DetectionConfig {
            confirm_altitude_m: scenario.confirm_altitude_m(),
            confirm_timeout_s: d.confirm_timeout_s,
            false_alarm_ttl_s: d.false_alarm_ttl_s,
            on_unconfirmed: match d.on_unconfirmed {
                Unconfirmed::Continue => OnUnconfirmed::Continue,
                Unconfirmed::Hold => OnUnconfirmed::Hold,
                Unconfirmed::Found => OnUnconfirmed::Found,
            },
            ..Default::default()
        },
        reports: Default::default(),
    };
    // A polygon scenario's area comes to the daemon as a team's file would.
    let mut config = config;
    if scenario.has_polygon() {
        let area = scenario.area_from(home)?;
        let frame = sarpilot::geo::MissionFrame::new(sarpilot::sitl::DEFAULT_HOME, Vec2::ZERO);
        std::fs::create_dir_all(&config.state.dir)
            .with_context(|| format!("creating {}", config.state.dir.display()))?;
        let file = config.state.dir.join("area.geojson");
        std::fs::write(&file, sarpilot::area_file::to_geojson(&area.to_geo(&frame)))
            .with_context(|| format!("writing {}", file.display()))?;
        config.search.area_file = file.display().to_string();
    }
    config.validate()?;
    Ok(Plan {
        config,
        home,
        survivors: stage
            .survivors()
            .iter()
            .map(|s| (s.position, s.heading_deg))
            .collect(),
        observers: stage.observers().len(),
        false_alarms: stage.sites.len(),
    })
}

/// The operator the demo plays, as the scenario's: answers each detection the drone asks
/// about after the scenario's delay (or never), over the radio as a ground station does, and
/// is never wrong (a survivor confirmed, a false alarm rejected).
struct Operator {
    /// The drone's radio, and its system id.
    via: String,
    system_id: u8,
    delay_s: f64,
    answers: bool,
    /// What the virtual world's camera told the mission: where, and whether a survivor.
    sighted: Vec<(Vec2, bool)>,
    /// Answers due: when (mission time), the detection's id, confirm or reject.
    due: Vec<(f64, u32, bool)>,
}

impl Operator {
    fn new(via: String, system_id: u8, scenario: &Scenario) -> Self {
        Self {
            via,
            system_id,
            delay_s: scenario.detection.operator_delay_s,
            answers: scenario.detection.operator_answers,
            sighted: Vec::new(),
            due: Vec::new(),
        }
    }

    /// Reads the drone's questions from its log (the SAR_DETECTION's fields).
    fn heard(&mut self, event: &HostEvent) {
        match event {
            HostEvent::Sighted { at, survivor, .. } => self.sighted.push((*at, *survivor)),
            HostEvent::Log { time_s, record } if record.message.contains("asking the operator") => {
                let field = |key: &str| {
                    record
                        .fields
                        .iter()
                        .find(|(k, _)| *k == key)
                        .and_then(|(_, v)| v.parse::<f64>().ok())
                };
                let (Some(id), Some(x), Some(y)) = (
                    field("DETECTION_ID"),
                    field("DETECTION_X"),
                    field("DETECTION_Y"),
                ) else {
                    return;
                };
                // The log gives the place to 0.1 m.
                let at = Vec2::new(x, y);
                let survivor = self
                    .sighted
                    .iter()
                    .rev()
                    .find(|(p, _)| p.distance(at) <= 1.0)
                    .is_some_and(|&(_, s)| s);
                if self.answers {
                    self.due.push((time_s + self.delay_s, id as u32, survivor));
                }
            }
            _ => {}
        }
    }

    /// Sends the answers due at `now`, each in a task of its own; prints what it sent.
    fn answer(&mut self, now: f64, prefix: &str) {
        let (due, later): (Vec<_>, Vec<_>) = self.due.drain(..).partition(|d| d.0 <= now);
        self.due = later;
        for (_, id, confirm) in due {
            println!(
                "{now:>8.1}  {prefix}operator: {} {id} over the radio",
                if confirm { "sar confirm" } else { "sar reject" }
            );
            let (via, system_id) = (self.via.clone(), self.system_id);
            tokio::spawn(async move {
                if let Err(e) = super::detection::answer(&via, system_id, id, confirm).await {
                    println!("operator: answer to detection {id}: {e:#}");
                }
            });
        }
    }
}

async fn demo(args: &DemoArgs, scenario: Scenario) -> Result<()> {
    let port = free_port(false)?;
    let ground_port = free_port(false)?;
    let state_dir = std::env::temp_dir().join(format!("sarpilot-demo-{}", std::process::id()));
    let plan = plan(args, &scenario, port, Some(ground_port), state_dir.clone())?;
    let mut sitl_config = SitlConfig::new(format!("udpin:127.0.0.1:{port}"), args.flavour);
    sitl_config.speedup = args.speedup;
    sitl_config.params = sim::pair::vehicle_params(&scenario, args.flavour);
    let sitl = Sitl::start(sitl_config)
        .await
        .context("starting the simulated autopilot")?;
    let mut operator = Operator::new(
        format!("udpout:127.0.0.1:{ground_port}"),
        plan.config.vehicle.system_id,
        &scenario,
    );

    println!(
        "sarpilot demo: {} ({}), {} on a simulated {:?} autopilot at {}x speed",
        scenario.name,
        scenario.description,
        args.strategy.name(),
        args.flavour,
        args.speedup
    );
    println!(
        "the world of `sim --scenario {} --seed {} --run {}`: {} observer(s), {} false alarm place(s)",
        args.scenario, args.seed, args.run, plan.observers, plan.false_alarms
    );
    for (index, (start, heading)) in plan.survivors.iter().enumerate() {
        println!(
            "survivor {index} starts at ({:.0}, {:.0}) m heading {heading:.0} deg at {} m/s ({:?})",
            start.x, start.y, scenario.survivor.speed_mps, scenario.survivor.motion,
        );
    }
    println!(
        "\ntimes: the simulated vehicle's clock, which the daemon flies by; positions: metres east and north of the area's south-west corner (the daemon's own log: from home)\n"
    );
    println!("{:>8}  {:<28} event", "sim s", "phase");

    let (follower, mut events) = tokio::sync::mpsc::unbounded_channel::<HostEvent>();
    let clock = Clock::Source(sitl.clock());
    let wall = Instant::now();
    let daemon_task = tokio::spawn(daemon::run(
        plan.config.clone(),
        RunOptions {
            exit_when_landed: true,
            events: Some(follower),
            clock: Some(clock.clone()),
            time_scale: args.speedup,
            config_path: None,
        },
    ));

    // Follow the flight: the drone from the simulated autopilot, the survivors from the
    // daemon's virtual world.
    let grid = scenario.grid()?;
    let mut uav_track = Vec::new();
    let mut survivor_track = Vec::new();
    let mut survivor_now = plan.survivors.first().map_or(Vec2::ZERO, |s| s.0);
    let mut finds: Vec<(f64, Vec2)> = Vec::new();
    let mut flown = 0.0;
    let mut last_drone: Option<Vec2> = None;
    let mut next_status = 0.0;
    let mut phase = sarpilot::mission::Phase::WaitingForVehicle;
    let mut poll = tokio::time::interval(Duration::from_millis(20));
    let daemon_result = loop {
        tokio::select! {
            Some(event) = events.recv() => {
                operator.heard(&event);
                match event {
                    HostEvent::Log { time_s, record } => {
                        println!("{:>8.1}  {:<28} {}", time_s, phase.name(), record.message);
                    }
                    HostEvent::Phase { phase: now, .. } => phase = now,
                    HostEvent::Survivor { index: 0, at, .. } => {
                        survivor_now = plan.home + at;
                        survivor_track.push(survivor_now);
                    }
                    HostEvent::Found { time_s, at } => finds.push((time_s, plan.home + at)),
                    HostEvent::Survivor { .. } | HostEvent::Sighted { .. } => {}
                }
            },
            _ = poll.tick() => {
                let sim_time = clock.now_s();
                operator.answer(sim_time, &format!("{:<28} ", phase.name()));
                if let Some(v) = sitl.vehicle() {
                    // The simulator speaks its EKF frame; the plan is drawn from home.
                    let [n, e, _] = v.position_ned();
                    let [hn, he, _] = v.home_ned();
                    let drone = plan.home + Vec2::new(e - he, n - hn);
                    if let Some(last) = last_drone {
                        flown += last.distance(drone);
                    }
                    last_drone = Some(drone);
                    uav_track.push(drone);
                    if sim_time >= next_status {
                        next_status += 60.0;
                        let apart = drone.distance(survivor_now);
                        let (name, s) = (phase.name(), survivor_now);
                        println!(
                            "{sim_time:>8.1}  {name:<28} drone ({:.0}, {:.0}), survivor ({:.0}, {:.0}), {apart:.0} m apart",
                            drone.x, drone.y, s.x, s.y
                        );
                    }
                }
                if daemon_task.is_finished() {
                    break daemon_task.await;
                }
                if wall.elapsed() > Duration::from_secs(1_800) {
                    bail!("the demo did not finish in 30 minutes of wall time");
                }
            }
        }
    };
    let summary = daemon_result.context("the daemon task")??;
    let _ = std::fs::remove_dir_all(&state_dir);
    println!();
    let wanted = plan.survivors.len();
    match (summary.found, finds.last()) {
        (Some((t, at)), Some(&(last_s, _))) => {
            let all = if wanted > 1 {
                format!(
                    "; {} of {wanted} survivors found and confirmed, the last after {last_s:.0} s",
                    finds.len()
                )
            } else {
                String::new()
            };
            println!(
                "result: survivor FOUND at ({:.0}, {:.0}) m after {:.0} s simulated{all}, {:.0} m flown, ended {} ({} s wall)",
                at.x + plan.home.x,
                at.y + plan.home.y,
                t,
                flown,
                summary.phase,
                wall.elapsed().as_secs()
            );
        }
        _ => println!(
            "result: survivor not found ({}), {:.0} m flown, ended {}",
            summary.return_reason.as_deref().unwrap_or("no return"),
            flown,
            summary.phase
        ),
    }
    if let Some(path) = &args.plot {
        plot(path, &grid, &uav_track, &survivor_track, &scenario, args)?;
        println!("trajectories drawn to {}", path.display());
    }
    Ok(())
}

#[cfg(feature = "plot")]
fn plot(
    path: &std::path::Path,
    grid: &sarpilot::planner::Grid,
    uav: &[Vec2],
    survivor: &[Vec2],
    scenario: &Scenario,
    args: &DemoArgs,
) -> Result<()> {
    use plotters::style::{BLUE, RED};
    use sarpilot::plot::{Track, plot_tracks};
    let mut markers = Vec::new();
    if let Some(end) = survivor.last() {
        markers.push(("survivor", *end));
    }
    plot_tracks(
        path,
        &format!("demo: {} on {}", args.strategy.name(), scenario.name),
        grid,
        &[
            Track {
                label: "drone (flown over MAVLink)",
                points: uav,
                colour: BLUE,
            },
            Track {
                label: "survivor",
                points: survivor,
                colour: RED,
            },
        ],
        &markers,
    )
}

#[cfg(not(feature = "plot"))]
fn plot(
    path: &std::path::Path,
    _: &sarpilot::planner::Grid,
    _: &[Vec2],
    _: &[Vec2],
    _: &Scenario,
    _: &DemoArgs,
) -> Result<()> {
    bail!(
        "--plot {}: this build has no plotting (feature `plot`)",
        path.display()
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Demo {
        #[command(flatten)]
        args: DemoArgs,
    }

    #[test]
    fn the_demo_flies_the_daemons_default_strategy() {
        let demo = Demo::try_parse_from(["demo"]).unwrap();
        assert_eq!(demo.args.strategy, SearchConfig::default().strategy);
    }
}
