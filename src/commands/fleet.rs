//! `sarpilot fleet`: the ground's view of a fleet on the Zenoh bus.

use anyhow::{Result, bail};
use sarpilot::fleet::ground::{BusArgs, DroneRow, GroundBus, status_table};
use sarpilot::fleet::wire::{Body, Sender};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct FleetArgs {
    #[command(subcommand)]
    command: FleetCommand,
}

#[derive(clap::Subcommand)]
enum FleetCommand {
    /// Print the drones of the fleet: phase, position, battery, cells searched, messages
    /// rejected, last heard.
    Status(StatusArgs),
}

#[derive(clap::Args)]
struct StatusArgs {
    #[command(flatten)]
    bus: BusArgs,
    /// Listen this long before printing, seconds.
    #[arg(long, default_value_t = 3.0)]
    seconds: f64,
    /// Print the table again every `--seconds`, until interrupted.
    #[arg(long)]
    follow: bool,
}

pub fn run(args: &FleetArgs) -> Result<()> {
    let FleetCommand::Status(status) = &args.command;
    if !(status.seconds.is_finite() && status.seconds > 0.0 && status.seconds <= 3600.0) {
        bail!("--seconds must be between 0 and 3600");
    }
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?
        .block_on(show_status(status))
}

async fn show_status(args: &StatusArgs) -> Result<()> {
    let bus = GroundBus::open(&args.bus).await?;
    let mut rows: BTreeMap<u16, DroneRow> = BTreeMap::new();
    loop {
        bus.listen(
            Duration::from_secs_f64(args.seconds),
            async { Ok(()) },
            |envelope, heard| {
                if let (Sender::Drone(id), Body::Status(status)) = (envelope.from, envelope.body) {
                    rows.insert(id, DroneRow { status, heard });
                }
                true
            },
        )
        .await?;
        if rows.is_empty() {
            println!(
                "no drone of fleet {} heard in {} s",
                args.bus.fleet, args.seconds
            );
        } else {
            print!("{}", status_table(&rows, Instant::now()));
        }
        if !args.follow {
            break;
        }
        println!();
    }
    let _ = bus.session.close().await;
    if rows.is_empty() {
        bail!("no drone heard");
    }
    Ok(())
}
