//! `sarpilot check-config`: validate the configuration and print the effective one.

use anyhow::Result;
use sarpilot::daemon::DaemonConfig;
use sarpilot::vehicle::Flavour;
use std::path::PathBuf;

/// sysexits.h EX_CONFIG: what systemd's ExecStartPre and scripts see for a bad config.
pub const EX_CONFIG: u8 = 78;

#[derive(clap::Args)]
pub struct CheckConfigArgs {
    #[arg(long, default_value = "/etc/sarpilot/sarpilot.toml")]
    pub config: PathBuf,
}

/// Loads the layered configuration or fails with one line naming the key, exit code 78.
/// The signing key file is read too: a key others can read is a configuration error.
pub fn load(path: &std::path::Path) -> Result<DaemonConfig, super::Exit> {
    let invalid = |e: sarpilot::daemon::ConfigError| super::Exit {
        code: EX_CONFIG,
        message: format!("invalid configuration: {e}"),
    };
    let config = DaemonConfig::load(Some(path)).map_err(invalid)?;
    config.signing().map_err(invalid)?;
    config.check_state_dir().map_err(invalid)?;
    super::area::check_configured_file(&config.search)?;
    Ok(config)
}

pub fn run(args: &CheckConfigArgs) -> Result<(), super::Exit> {
    let config = load(&args.config)?;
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
    Ok(())
}
