//! `sarpilot run`: the daemon.

use anyhow::{Context, Result};
use sarpilot::daemon::{self, RunOptions};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct RunArgs {
    /// The configuration file.
    #[arg(long, default_value = "/etc/sarpilot/sarpilot.toml")]
    config: PathBuf,
    /// Exit once the vehicle has landed after its mission (tests, field trials).
    #[arg(long)]
    exit_when_landed: bool,
}

pub fn run(args: &RunArgs) -> Result<()> {
    let config = super::load_config(&args.config)?;
    let output = sarpilot::logging::init(&config.log);
    log::info!(
        "sarpilot {} starting, logging to {output}",
        env!("CARGO_PKG_VERSION")
    );
    // A panic anywhere is logged where the operator looks; the supervisor in the daemon then
    // commands the return before the process exits (and systemd restarts it).
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        log::error!("internal fault: {info}");
        default_hook(info);
    }));
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the runtime")?;
    let summary = runtime.block_on(daemon::run(
        config,
        RunOptions {
            exit_when_landed: args.exit_when_landed,
            config_path: Some(args.config.clone()),
            ..RunOptions::default()
        },
    ))?;
    log::info!(
        "mission ended in phase {}: {}",
        summary.phase,
        summary.return_reason.as_deref().unwrap_or("no return")
    );
    Ok(())
}
