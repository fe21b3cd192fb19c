//! `sarpilot demo`: the whole system on the built-in simulated vehicle. The simulated
//! autopilot runs in this process on a loopback UDP port; the real daemon code flies it over
//! MAVLink in the vehicle's time (so a speed-up scales nothing by hand); the scenario's
//! survivor walks in the daemon's virtual survivor and an observer reports them once.

use anyhow::{Context, Result, bail};
use sarpilot::daemon::{
    self, Clock, ControlConfig, DaemonConfig, HostEvent, RunOptions, ShutdownAction, StateConfig,
};
use sarpilot::geo::Vec2;
use sarpilot::mission::{FailsafeConfig, ResumePolicy, SearchConfig};
use sarpilot::planner::StrategyKind;
use sarpilot::sim::{self, Scenario};
use sarpilot::sitl::{Autopilot, Sitl, SitlConfig};
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct DemoArgs {
    /// The scenario whose area, vehicle and survivor the demo plays.
    #[arg(long, default_value = "paper-table-1.1-v0.6")]
    scenario: String,
    #[arg(long, value_parser = super::strategy_parser(), default_value = "weight-based")]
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
    /// The observer reports the survivor this many simulated seconds after start.
    #[arg(long, default_value_t = 60.0)]
    report_after: f64,
    /// Draw the flown trajectory and the survivor's to a .png or .svg file.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Drones searching together: one daemon and one simulated autopilot each, a fleet
    /// over Zenoh on loopback; the observer reports to drone 1.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=8))]
    drones: u16,
}

pub fn run(args: &DemoArgs) -> Result<()> {
    if !(args.speedup.is_finite() && args.speedup >= 1.0 && args.speedup <= 50.0) {
        bail!("--speedup must be between 1 and 50");
    }
    let scenario =
        Scenario::load(&args.scenario).with_context(|| format!("--scenario {}", args.scenario))?;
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
        "the observer reports to drone 1 at {:.0} s; times: each vehicle's clock
",
        args.report_after
    );
    let (follower, mut events) = tokio::sync::mpsc::unbounded_channel::<(u16, HostEvent)>();
    let wall = Instant::now();
    let mut tasks = Vec::new();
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
        let mut plan = plan(args, &scenario, port, state_dir)?;
        if let Some(survivor) = &mut plan.config.virtual_survivor
            && index > 0
        {
            // One observer, who calls drone 1: the fleet tells the others.
            survivor.report_at_s = None;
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
    loop {
        tokio::select! {
            event = events.recv() => match event {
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
    survivor_start: Vec2,
    heading_deg: f64,
    speed_mps: f64,
}

/// The daemon's configuration for the scenario: the mission `sim` flies (one
/// `sim::pair::mission_config`), in vehicle time, with the scenario's survivor as the
/// daemon's virtual survivor and an observer who reports them at `--report-after`.
fn plan(args: &DemoArgs, scenario: &Scenario, port: u16, state_dir: PathBuf) -> Result<Plan> {
    let home = Vec2::new(scenario.uav.start_m[0], scenario.uav.start_m[1]);
    let world = sim::world(scenario, args.seed, args.run);
    let survivor = &world.survivor;
    let grid = scenario.grid()?;
    let mission = sim::pair::mission_config(scenario, &grid, args.strategy);
    let from_home = |p: Vec2| [p.x - home.x, p.y - home.y];
    let config = DaemonConfig {
        vehicle: daemon::VehicleConfig {
            url: format!("udpout:127.0.0.1:{port}"),
            ..Default::default()
        },
        search: SearchConfig {
            found_hover_s: 5.0,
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
        virtual_survivor: Some(daemon::VirtualSurvivorConfig {
            start_m: from_home(survivor.position),
            heading_deg: survivor.heading_deg,
            speed_mps: scenario.survivor.speed_mps,
            observer_m: None,
            observer_radius_m: 2.0,
            report_at_s: Some(args.report_after),
            time_scale: 1.0,
            visible: true,
            motion: scenario.survivor.motion,
            heading_noise_deg: scenario.survivor.heading_noise_deg,
            goal_m: scenario
                .survivor
                .goal_m
                .map(|g| from_home(Vec2::new(g[0], g[1]))),
            seed: args.seed ^ args.run.rotate_left(32),
        }),
        log: Default::default(),
        // The virtual observer reports; no other input is needed, and several demos may run
        // side by side.
        ipc: daemon::IpcConfig {
            enabled: false,
            ..Default::default()
        },
        ground: Default::default(),
        fleet: Default::default(),
        camera: Default::default(),
        detection: Default::default(),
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
        survivor_start: survivor.position,
        heading_deg: survivor.heading_deg,
        speed_mps: scenario.survivor.speed_mps,
    })
}

async fn demo(args: &DemoArgs, scenario: Scenario) -> Result<()> {
    let port = std::net::UdpSocket::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let state_dir = std::env::temp_dir().join(format!("sarpilot-demo-{}", std::process::id()));
    let plan = plan(args, &scenario, port, state_dir.clone())?;
    let mut sitl_config = SitlConfig::new(format!("udpin:127.0.0.1:{port}"), args.flavour);
    sitl_config.speedup = args.speedup;
    sitl_config.params = sim::pair::vehicle_params(&scenario, args.flavour);
    let sitl = Sitl::start(sitl_config)
        .await
        .context("starting the simulated autopilot")?;

    println!(
        "sarpilot demo: {} ({}), {} on a simulated {:?} autopilot at {}x speed",
        scenario.name,
        scenario.description,
        args.strategy.name(),
        args.flavour,
        args.speedup
    );
    println!(
        "survivor starts at ({:.0}, {:.0}) m heading {:.0} deg at {} m/s ({:?}); an observer reports them {:.0} s in\n",
        plan.survivor_start.x,
        plan.survivor_start.y,
        plan.heading_deg,
        plan.speed_mps,
        scenario.survivor.motion,
        args.report_after
    );
    println!(
        "times: the simulated vehicle's clock, which the daemon flies by; positions: metres east and north of the area's south-west corner (the daemon's own log: from home)\n"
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

    // Follow the flight: the drone from the simulated autopilot, the survivor from the
    // daemon's own virtual survivor.
    let grid = scenario.grid()?;
    let mut uav_track = Vec::new();
    let mut survivor_track = Vec::new();
    let mut survivor_now = plan.survivor_start;
    let mut flown = 0.0;
    let mut last_drone: Option<Vec2> = None;
    let mut next_status = 0.0;
    let mut phase = sarpilot::mission::Phase::WaitingForVehicle;
    let mut poll = tokio::time::interval(Duration::from_millis(50));
    let daemon_result = loop {
        tokio::select! {
            Some(event) = events.recv() => match event {
                HostEvent::Log { time_s, record } => {
                    println!("{:>8.1}  {:<28} {}", time_s, phase.name(), record.message);
                }
                HostEvent::Phase { phase: now, .. } => phase = now,
                HostEvent::Survivor { at, .. } => {
                    survivor_now = plan.home + at;
                    survivor_track.push(survivor_now);
                }
                HostEvent::Found { .. } => {}
            },
            _ = poll.tick() => {
                let sim_time = clock.now_s();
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
                        println!(
                            "{:>8.1}  {:<28} drone ({:.0}, {:.0}), survivor ({:.0}, {:.0}), {:.0} m apart",
                            sim_time, phase.name(), drone.x, drone.y, survivor_now.x, survivor_now.y,
                            drone.distance(survivor_now)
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
    match summary.found {
        Some((t, at)) => println!(
            "result: survivor FOUND at ({:.0}, {:.0}) m after {:.0} s simulated, {:.0} m flown, ended {} ({} s wall)",
            at.x + plan.home.x,
            at.y + plan.home.y,
            t,
            flown,
            summary.phase,
            wall.elapsed().as_secs()
        ),
        None => println!(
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
