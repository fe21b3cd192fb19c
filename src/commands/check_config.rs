//! `sarpilot check-config`: validate the configuration and print the effective one.

use anyhow::Result;
use sarpilot::daemon::DaemonConfig;
use sarpilot::vehicle::Flavour;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct CheckConfigArgs {
    #[arg(long, default_value = "/etc/sarpilot/sarpilot.toml")]
    pub config: PathBuf,
    /// A live autopilot to read the companion-loss parameters from (a MAVLink URL such as
    /// `udpin:0.0.0.0:14540`): what it does if the daemon dies. Fails with exit 78 if it
    /// would not come home and `[control] accept_unsafe_companion_loss` is off.
    #[arg(long)]
    pub vehicle: Option<String>,
}

/// How long `--vehicle` waits for the autopilot's heartbeat.
const VEHICLE_WAIT: std::time::Duration = std::time::Duration::from_secs(15);

pub fn run(args: &CheckConfigArgs) -> Result<(), super::Exit> {
    let config = super::load_config(&args.config)?;
    let text = toml::to_string_pretty(&config).map_err(|e| super::Exit {
        code: 1,
        message: e.to_string(),
    })?;
    println!(
        "# effective configuration: built-in defaults < {} < {}__SECTION__KEY",
        args.config.display(),
        sarpilot::daemon::ENV_PREFIX
    );
    print!("{text}");
    // What sarpilot cannot set itself: the autopilot's side.
    for flavour in [Flavour::Px4, Flavour::ArduPilot] {
        println!("\n# autopilot parameters to set on {flavour:?}:");
        for p in sarpilot::vehicle::parameters::required(flavour) {
            println!("#   {}: {} ({})", p.name, p.value, p.why);
        }
    }
    if let Some(url) = &args.vehicle {
        check_vehicle(&config, url)?;
    }
    Ok(())
}

/// Reads the live autopilot's companion-loss parameters and says what it would do.
fn check_vehicle(config: &DaemonConfig, url: &str) -> Result<(), super::Exit> {
    let failed = |message: String| super::Exit { code: 1, message };
    let runtime = tokio::runtime::Runtime::new().map_err(|e| failed(e.to_string()))?;
    let verdict = runtime.block_on(async {
        let mut link_config = sarpilot::vehicle::LinkConfig::new(url);
        link_config.system_id = config.vehicle.system_id;
        let link = sarpilot::vehicle::VehicleLink::start(link_config);
        let flavour = link
            .wait_for(VEHICLE_WAIT, |s| s.flavour.is_some())
            .await
            .and_then(|s| s.flavour)
            .ok_or_else(|| {
                failed(format!(
                    "--vehicle {url}: no autopilot heartbeat in {} s",
                    VEHICLE_WAIT.as_secs()
                ))
            })?;
        sarpilot::vehicle::companion_loss::read(&link, flavour)
            .await
            .map(|verdict| (flavour, verdict))
            .map_err(|e| failed(format!("--vehicle {url}: {e}")))
    })?;
    let (flavour, verdict) = verdict;
    println!(
        "\n# {flavour:?} at {url}, companion loss: {}",
        verdict.summary
    );
    if verdict.comes_home {
        return Ok(());
    }
    if config.control.accept_unsafe_companion_loss {
        println!("# accepted by [control] accept_unsafe_companion_loss = true");
        return Ok(());
    }
    // The autopilot's configuration is part of the drone's: the same exit as a bad file.
    Err(super::Exit {
        code: super::EX_CONFIG,
        message: format!(
            "the drone would not come home if sarpilot died: {}; auto_start will refuse to \
             take off (or set [control] accept_unsafe_companion_loss = true)",
            verdict.fix
        ),
    })
}
