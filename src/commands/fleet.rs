//! `sarpilot fleet`: the ground's side of a fleet on the Zenoh bus: its status, a router
//! for the ground station, and the fleet's key.

use anyhow::{Result, bail};
use sarpilot::fleet::ground::{BusArgs, DroneRow, GroundBus, status_table};
use sarpilot::fleet::wire::{Body, Sender};
use sarpilot::fleet::{SessionRole, check_endpoint, zenoh_config};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct FleetArgs {
    #[command(subcommand)]
    command: FleetCommand,
}

#[derive(clap::Subcommand)]
enum FleetCommand {
    /// Print the drones of the fleet: phase, position, altitude, battery, target, the
    /// survivor searched for, cells searched, reports, detections, messages rejected, links,
    /// last heard.
    Status(StatusArgs),
    /// Run a Zenoh router for the fleet (the drones in `mode = "client"` and the ground's
    /// tools connect to it), until interrupted: a ground station needs no zenohd.
    Router(RouterArgs),
    /// Write a new fleet key (32 random bytes in hex, mode 0600) to PATH, for every drone's
    /// `[fleet] signing_key_file` and the ground's `--fleet-key`. Never overwrites a file.
    Keygen(KeygenArgs),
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

#[derive(clap::Args)]
struct RouterArgs {
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447`.
    #[arg(long, default_value = "tcp/0.0.0.0:7447")]
    listen: Vec<String>,
    /// A Zenoh configuration file (JSON5) for what these options do not set (user and
    /// password, ...).
    #[arg(long)]
    zenoh_config: Option<PathBuf>,
}

#[derive(clap::Args)]
struct KeygenArgs {
    /// Where to write the key.
    path: PathBuf,
}

fn runtime() -> Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?)
}

pub fn run(args: &FleetArgs) -> Result<()> {
    match &args.command {
        FleetCommand::Status(status) => {
            if !(status.seconds.is_finite() && status.seconds > 0.0 && status.seconds <= 3600.0) {
                bail!("--seconds must be between 0 and 3600");
            }
            runtime()?.block_on(show_status(status))
        }
        FleetCommand::Router(router) => runtime()?.block_on(serve_router(router)),
        FleetCommand::Keygen(keygen) => {
            sarpilot::fleet::write_key(&keygen.path)?;
            println!(
                "fleet key written to {} (mode 0600): copy it to every drone's [fleet] \
                 signing_key_file and give it to the ground's tools with --fleet-key",
                keygen.path.display()
            );
            Ok(())
        }
    }
}

async fn serve_router(args: &RouterArgs) -> Result<()> {
    for endpoint in &args.listen {
        check_endpoint(endpoint).map_err(|e| anyhow::anyhow!("--listen: {e}"))?;
    }
    let config = zenoh_config(
        SessionRole::Router,
        &args.listen,
        &[],
        false,
        args.zenoh_config.as_deref(),
    )?;
    let session = zenoh::open(config)
        .await
        .map_err(|e| anyhow::anyhow!("zenoh router: {e}"))?;
    // Tests and scripts wait for this line.
    println!("zenoh router listening on {}", args.listen.join(", "));
    log::info!(
        "zenoh router {} listening on {:?}",
        session.zid(),
        args.listen
    );
    use tokio::signal::unix::{SignalKind, signal};
    let mut terminate = signal(SignalKind::terminate())?;
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = terminate.recv() => {}
    }
    let _ = session.close().await;
    Ok(())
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
        let reached = if args.bus.connect.is_empty() {
            String::new()
        } else {
            format!(" ({} reached)", args.bus.connect.join(", "))
        };
        bail!(
            "no drone heard on fleet {} in {} s{reached}: are the drones on, in this fleet, with this key?",
            args.bus.fleet,
            args.seconds
        );
    }
    Ok(())
}
