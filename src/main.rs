//! The `sarpilot` command line.

mod commands;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "sarpilot",
    version,
    about = "On-board survivor search for PX4 and ArduPilot drones"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print the search plan for one observer report.
    Plan(commands::plan::PlanArgs),
    /// Monte-Carlo comparison of search strategies on a scenario.
    Sim(commands::sim::SimArgs),
    /// A simulated PX4 or ArduPilot autopilot speaking MAVLink, for the demo and tests.
    VehicleSim(commands::vehicle_sim::VehicleSimArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    let result = match cli.command {
        Command::Plan(args) => commands::plan::run(&args),
        Command::Sim(args) => commands::sim::run(&args),
        Command::VehicleSim(args) => commands::vehicle_sim::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}
