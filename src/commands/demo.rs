//! `sarpilot demo`: the whole system on the built-in simulated vehicle. The simulated
//! autopilot runs in this process on a loopback UDP port; the real daemon code flies it over
//! MAVLink; a simulated survivor walks and an observer reports them once.

use anyhow::{Context, Result, bail};
use sarpilot::daemon::{
    self, ControlConfig, DaemonConfig, RunOptions, ShutdownAction, StateConfig,
};
use sarpilot::geo::Vec2;
use sarpilot::mission::{FailsafeConfig, LogRecord, ResumePolicy, SearchConfig};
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
    #[arg(long, value_enum, default_value = "weight-based")]
    strategy: StrategyKind,
    #[arg(long, value_enum, default_value = "px4")]
    flavour: Autopilot,
    /// Which random survivor of the scenario (as `sim --seed --run`).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long, default_value_t = 0)]
    run: u64,
    /// Simulated seconds per wall-clock second.
    #[arg(long, default_value_t = 10.0)]
    speedup: f64,
    /// The observer sees the survivor this many simulated seconds after take-off.
    #[arg(long, default_value_t = 60.0)]
    report_after: f64,
    /// Draw the flown trajectory and the survivor's to a .png or .svg file.
    #[arg(long)]
    plot: Option<PathBuf>,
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
    runtime.block_on(demo(args, scenario))
}

struct Plan {
    config: DaemonConfig,
    /// Scenario-frame position of home (the take-off point).
    home: Vec2,
    survivor_start: Vec2,
    heading_deg: f64,
    speed_mps: f64,
}

fn plan(args: &DemoArgs, scenario: &Scenario, port: u16, state_dir: PathBuf) -> Result<Plan> {
    let home = Vec2::new(scenario.uav.start_m[0], scenario.uav.start_m[1]);
    let world = sim::world(scenario, args.seed, args.run);
    let survivor_start = world.survivor.position;
    let heading_deg = world.survivor.heading_deg;
    let speed_mps = scenario.survivor.speed_mps;
    // The observer stands where the survivor will be `report_after` seconds in.
    let grid = scenario.grid()?;
    let mut walker = world.survivor.clone();
    let mut rng = world.rng.clone();
    let steps = (args.report_after / 0.1).round() as usize;
    for _ in 0..steps {
        walker.step(&grid, 0.1, &mut rng);
    }
    let observer = walker.position - home;
    let k = args.speedup;
    let config = DaemonConfig {
        vehicle: daemon::VehicleConfig {
            url: format!("udpout:127.0.0.1:{port}"),
            ..Default::default()
        },
        search: SearchConfig {
            origin_m: [-home.x, -home.y],
            width_m: scenario.area.width_m,
            height_m: scenario.area.height_m,
            cell_m: scenario.footprint_m(),
            altitude_m: scenario.uav.altitude_m.max(5.0),
            strategy: args.strategy,
            cruise_speed_mps: scenario.uav.max_speed_mps,
            acceptance_radius_m: scenario.acceptance_radius_m(),
            found_hover_s: 5.0 / k,
        },
        failsafe: FailsafeConfig {
            // The mission runs on the wall clock, the vehicle k times faster.
            flight_time_limit_s: scenario.uav.flight_time_s / k,
            battery_drain_percent_per_min: 4.0 * k,
            link_regained_grace_s: 10.0,
            ..FailsafeConfig::default()
        },
        state: StateConfig {
            dir: state_dir,
            resume: ResumePolicy::Return,
        },
        control: ControlConfig {
            auto_start: true,
            on_shutdown: ShutdownAction::Return,
        },
        virtual_survivor: Some(daemon::VirtualSurvivorConfig {
            start_m: [survivor_start.x - home.x, survivor_start.y - home.y],
            heading_deg,
            speed_mps,
            observer_m: Some([observer.x, observer.y]),
            observer_radius_m: 2.0,
            time_scale: k,
            visible: true,
        }),
        log: Default::default(),
        // The virtual observer reports; no other input is needed, and several demos may run
        // side by side.
        ipc: daemon::IpcConfig {
            enabled: false,
            ..Default::default()
        },
        ground: Default::default(),
        reports: Default::default(),
    };
    config.validate()?;
    Ok(Plan {
        config,
        home,
        survivor_start,
        heading_deg,
        speed_mps,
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
    sitl_config.params.max_speed_mps = scenario.uav.max_speed_mps;
    sitl_config.params.max_accel_mps2 = scenario.uav.max_accel_mps2;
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
        "survivor starts at ({:.0}, {:.0}) m heading {:.0} deg at {} m/s; an observer will see them about {:.0} s in\n",
        plan.survivor_start.x,
        plan.survivor_start.y,
        plan.heading_deg,
        plan.speed_mps,
        args.report_after
    );
    println!(
        "positions: metres east and north of the area's south-west corner; the daemon's own log uses metres from home\n"
    );
    println!("{:>8}  {:<28} event", "sim s", "phase");

    let (log_copy, mut logs) = tokio::sync::mpsc::unbounded_channel::<(f64, LogRecord)>();
    let wall = Instant::now();
    let daemon_task = tokio::spawn(daemon::run(
        plan.config.clone(),
        RunOptions {
            exit_when_landed: true,
            log_copy: Some(log_copy),
            config_path: None,
        },
    ));

    // Follow the flight: the drone from the simulated autopilot, the survivor from the same
    // deterministic model the daemon's virtual survivor runs.
    let grid = scenario.grid()?;
    let mut survivor = sim::world(&scenario, args.seed, args.run).survivor;
    let mut rng = sim::world(&scenario, args.seed, args.run).rng;
    let mut uav_track = Vec::new();
    let mut survivor_track = Vec::new();
    let mut flown = 0.0;
    let mut last_drone: Option<Vec2> = None;
    let mut sim_time = 0.0;
    let step = Duration::from_millis(50);
    let mut next_status = 0.0;
    let mut phase = String::from("waiting-for-vehicle");
    let mut survivor_found = false;
    let daemon_result = loop {
        tokio::select! {
            Some((_, record)) = logs.recv() => {
                if let Some((_, p)) = record.fields.iter().find(|(k, _)| *k == "SARPILOT_PHASE") {
                    phase = p.clone();
                }
                if record.fields.iter().any(|(k, _)| *k == "FOUND_X") {
                    survivor_found = true;
                }
                println!("{:>8.1}  {:<28} {}", sim_time, phase, record.message);
            }
            _ = tokio::time::sleep(step) => {
                sim_time = wall.elapsed().as_secs_f64() * args.speedup;
                while !survivor_found && (survivor_track.len() as f64) < sim_time {
                    for _ in 0..10 {
                        survivor.step(&grid, 0.1, &mut rng);
                    }
                    survivor_track.push(survivor.position);
                }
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
                            sim_time, phase, drone.x, drone.y, survivor.position.x, survivor.position.y,
                            drone.distance(survivor.position)
                        );
                    }
                }
                if daemon_task.is_finished() {
                    break daemon_task.await;
                }
                if wall.elapsed() > Duration::from_secs(600) {
                    bail!("the demo did not finish in 10 minutes");
                }
            }
        }
    };
    let summary = daemon_result.context("the daemon task")??;
    let _ = std::fs::remove_dir_all(&state_dir);
    println!();
    match summary.found {
        Some((t, at)) => println!(
            "result: survivor FOUND at ({:.0}, {:.0}) m after {:.0} s simulated, {:.0} m flown, landed back home ({} s wall)",
            at.x + plan.home.x,
            at.y + plan.home.y,
            t * args.speedup,
            flown,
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
