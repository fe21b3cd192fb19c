//! The `sarpilot` command line.

#![forbid(unsafe_code)]

mod commands;

use clap::{CommandFactory, Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "sarpilot",
    version,
    about = "On-board survivor search for PX4 and ArduPilot drones",
    long_about = "On-board survivor search for PX4 and ArduPilot drones.\n\n\
        On an observer's report of a survivor (over iceoryx2 on board, or MAVLink from the \
        ground) the daemon, `sarpilot run`, breaks off its lawn-mower patrol and searches \
        around the report in priority order, streaming position setpoints to the flight \
        controller, with a failsafe return home. The service reads \
        /etc/sarpilot/sarpilot.toml (`sarpilot check-config` validates it) and logs to the \
        journal (`journalctl -u sarpilot`). `sarpilot demo` flies the whole system on the \
        built-in simulated vehicle."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The whole system on the built-in simulated vehicle: daemon, autopilot, survivor.
    Demo(commands::demo::DemoArgs),
    /// Print the search plan for one observer report.
    Plan(commands::plan::PlanArgs),
    /// The search area as the daemon flies it: show the configured one, check a GeoJSON file.
    Area(commands::area::AreaArgs),
    /// Monte-Carlo comparison of search strategies on a scenario.
    Sim(commands::sim::SimArgs),
    /// How far from the truth image detections are placed, over altitudes and camera angles.
    CameraAccuracy(commands::camera::CameraAccuracyArgs),
    /// Validate the configuration and print the effective one (exit 78 if invalid).
    CheckConfig(commands::check_config::CheckConfigArgs),
    /// Send an observer report to the daemon (iceoryx2 on board, MAVLink from the ground).
    Report(commands::report::ReportArgs),
    /// Answer a detection the drone asks about: confirm or reject it by id, over the radio.
    Detection(commands::detection::DetectionArgs),
    /// The ground's view of a fleet of drones on the Zenoh bus.
    Fleet(commands::fleet::FleetArgs),
    /// The on-board daemon: flies the search on the vehicle.
    Run(commands::run::RunArgs),
    /// A simulated PX4 or ArduPilot autopilot speaking MAVLink, for the demo and tests.
    VehicleSim(commands::vehicle_sim::VehicleSimArgs),
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell).
    Completions(commands::manuals::CompletionsArgs),
    /// Write the man pages into a folder (the package ships them).
    #[command(hide = true)]
    ManPages(commands::manuals::ManPagesArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // The daemon logs where its configuration says; the demo prints its own timeline.
    match cli.command {
        Command::Run(_) => {}
        Command::Demo(_) => sarpilot::logging::init_stderr(log::LevelFilter::Warn),
        _ => sarpilot::logging::init_stderr(log::LevelFilter::Info),
    }
    let result = match cli.command {
        Command::Demo(args) => commands::demo::run(&args),
        Command::Plan(args) => commands::plan::run(&args),
        Command::Area(args) => commands::area::run(&args).map_err(anyhow::Error::from),
        Command::Sim(args) => commands::sim::run(&args),
        Command::CameraAccuracy(args) => commands::camera::run(&args),
        Command::Run(args) => commands::run::run(&args),
        Command::Report(args) => commands::report::run(&args),
        Command::Detection(args) => commands::detection::run(&args),
        Command::Fleet(args) => commands::fleet::run(&args),
        Command::CheckConfig(args) => {
            commands::check_config::run(&args).map_err(anyhow::Error::from)
        }
        Command::VehicleSim(args) => commands::vehicle_sim::run(&args),
        Command::Completions(args) => commands::manuals::completions(Cli::command(), &args),
        Command::ManPages(args) => commands::manuals::man_pages(Cli::command(), &args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            match error.downcast_ref::<commands::Exit>() {
                Some(exit) => ExitCode::from(exit.code),
                None => ExitCode::FAILURE,
            }
        }
    }
}
