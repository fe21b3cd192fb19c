//! One module a subcommand; each parses its arguments with clap and returns `anyhow::Result`.

pub mod area;
pub mod camera;
pub mod check_config;
pub mod demo;
pub mod detection;
pub mod fleet;
pub mod manuals;
pub mod plan;
pub mod report;
pub mod run;
pub mod sim;
pub mod vehicle_sim;

use sarpilot::geo::Vec2;

/// sysexits.h EX_CONFIG: what systemd's ExecStartPre and scripts see for a bad config.
pub const EX_CONFIG: u8 = 78;

/// Loads the layered configuration or fails with one line naming the key, exit code 78.
/// The signing key files are read too (the ground link's and the fleet's): a key others can
/// read is a configuration error.
pub fn load_config(path: &std::path::Path) -> Result<sarpilot::daemon::DaemonConfig, Exit> {
    let invalid = |e: sarpilot::daemon::ConfigError| Exit {
        code: EX_CONFIG,
        message: format!("invalid configuration: {e}"),
    };
    let config = sarpilot::daemon::DaemonConfig::load(Some(path)).map_err(invalid)?;
    config.signing().map_err(invalid)?;
    config.check_state_dir().map_err(invalid)?;
    config.check_fleet().map_err(invalid)?;
    area::check_configured_file(&config.search)?;
    Ok(config)
}

/// A failure with its own exit code (anything else exits 1).
#[derive(Debug)]
pub struct Exit {
    pub code: u8,
    pub message: String,
}

impl std::fmt::Display for Exit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Exit {}

/// Parses `X,Y` (metres) for clap.
pub fn parse_point(text: &str) -> Result<Vec2, String> {
    let (x, y) = text
        .split_once(',')
        .ok_or_else(|| format!("expected X,Y in metres, got {text:?}"))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{v:?} is not a finite number"))
    };
    Ok(Vec2::new(parse(x)?, parse(y)?))
}

/// Parses a finite number for clap (NaN and infinities are refused at the door).
pub fn parse_finite(text: &str) -> Result<f64, String> {
    text.trim()
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| format!("{text:?} is not a finite number"))
}

/// A ground station's MAVLink identity (MAV_COMP_ID_MISSIONPLANNER), as the ground tools send.
pub const GROUND_SYSTEM_ID: u32 = 255;
pub const GROUND_COMPONENT_ID: u8 = 190;

/// `--flavour`: which autopilot the simulator plays.
pub fn autopilot_parser() -> impl clap::builder::TypedValueParser<Value = sarpilot::sitl::Autopilot>
{
    use clap::builder::TypedValueParser;
    use sarpilot::sitl::Autopilot;
    clap::builder::PossibleValuesParser::new(Autopilot::ALL.map(Autopilot::name)).try_map(|name| {
        Autopilot::from_name(&name).ok_or_else(|| format!("unknown autopilot {name:?}"))
    })
}

/// Parses a strategy by its name (the core crate knows nothing of the command line).
pub fn strategy_parser()
-> impl clap::builder::TypedValueParser<Value = sarpilot::planner::StrategyKind> {
    use clap::builder::TypedValueParser;
    use sarpilot::planner::StrategyKind;
    clap::builder::PossibleValuesParser::new(StrategyKind::ALL.map(StrategyKind::name)).try_map(
        |name| StrategyKind::from_name(&name).ok_or_else(|| format!("unknown strategy {name:?}")),
    )
}
