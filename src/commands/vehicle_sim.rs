//! `sarpilot vehicle-sim`: the simulated autopilot as its own process.

use anyhow::{Context, Result};
use sarpilot::geo::LatLon;
use sarpilot::sitl::{Sitl, SitlConfig};
use sarpilot::vehicle::Flavour;

#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct VehicleSimArgs {
    /// MAVLink endpoint to serve.
    #[arg(long, default_value = "udpin:127.0.0.1:14540")]
    listen: String,
    #[arg(long, value_enum, default_value = "px4")]
    flavour: Flavour,
    /// Home position LAT,LON in degrees.
    #[arg(long, value_parser = parse_lat_lon, allow_hyphen_values = true)]
    home: Option<LatLon>,
    /// Simulated seconds per wall-clock second.
    #[arg(long, default_value_t = 1.0)]
    speedup: f64,
    /// Flight time on a full battery, simulated seconds.
    #[arg(long, default_value_t = 1500.0)]
    endurance_s: f64,
    /// A telemetry port for a ground station (e.g. `udpin:127.0.0.1:14550`), routed to and
    /// from the companion computer.
    #[arg(long)]
    telemetry: Option<String>,
    /// MAVLink system id of the simulated autopilot.
    #[arg(long, default_value_t = 1)]
    system_id: u8,
}

fn parse_lat_lon(text: &str) -> Result<LatLon, String> {
    let point = super::parse_point(text)?;
    let lat_lon = LatLon {
        lat_deg: point.x,
        lon_deg: point.y,
    };
    lat_lon.is_valid().then_some(lat_lon).ok_or_else(|| {
        format!("{text:?} is not a latitude in [-90, 90] and a longitude in [-180, 180]")
    })
}

pub fn run(args: &VehicleSimArgs) -> Result<()> {
    anyhow::ensure!(
        args.speedup.is_finite() && args.speedup > 0.0 && args.speedup <= 100.0,
        "--speedup must be in (0, 100]"
    );
    let mut config = SitlConfig::new(args.listen.clone(), args.flavour);
    if let Some(home) = args.home {
        config.home = home;
    }
    config.speedup = args.speedup;
    anyhow::ensure!(
        args.endurance_s.is_finite() && args.endurance_s > 0.0,
        "--endurance-s must be above 0"
    );
    config.params.endurance_s = args.endurance_s;
    config.system_id = args.system_id;
    config.telemetry = args.telemetry.clone();
    let runtime = tokio::runtime::Runtime::new()?;
    runtime.block_on(async {
        let sitl = Sitl::start(config)
            .await
            .with_context(|| format!("--listen {}", args.listen))?;
        tokio::select! {
            _ = sitl.run_forever() => {}
            _ = tokio::signal::ctrl_c() => {}
        }
        Ok(())
    })
}
