//! `sarpilot vehicle-sim`: the simulated autopilot as its own process.

use anyhow::{Context, Result};
use sarpilot::geo::LatLon;
use sarpilot::sitl::{Autopilot, Happening, Sitl, SitlConfig};

#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct VehicleSimArgs {
    /// MAVLink endpoint to serve.
    #[arg(long, default_value = "udpin:127.0.0.1:14540")]
    listen: String,
    #[arg(long, value_parser = super::autopilot_parser(), default_value = "px4")]
    flavour: Autopilot,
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
    /// Where home is in the EKF frame, NORTH,EAST metres from the EKF origin (the first GPS
    /// fix); real vehicles are moved between the two.
    #[arg(long, value_parser = super::parse_point, allow_hyphen_values = true)]
    home_offset: Option<sarpilot::geo::Vec2>,
    /// A vertical geofence: the vehicle climbs no higher than this, metres above home.
    #[arg(long)]
    max_altitude_m: Option<f64>,
    /// The first N take-offs stall on the ground: NAV_TAKEOFF is accepted, nothing lifts off,
    /// and the autopilot disarms 10 s later (the daemon gives up after 8 s and tries again).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=100))]
    take_off_stalls: u32,
    /// The pilot switches to a stick-flown mode this many simulated seconds after start.
    #[arg(long)]
    pilot_takeover_at: Option<f64>,
    /// ... and back to OFFBOARD / GUIDED this many simulated seconds later.
    #[arg(long, requires = "pilot_takeover_at")]
    pilot_gives_back_after: Option<f64>,
    /// The autopilot reboots this many simulated seconds after start.
    #[arg(long)]
    reboot_at: Option<f64>,
    /// The autopilot's own pre-arm checks pass this many simulated seconds after GPS and the
    /// EKF are ready, as a real one's do at boot; until then SYS_STATUS says not ready and an
    /// arm is refused ("Arming denied" on PX4, "PreArm:" on ArduPilot).
    #[arg(long)]
    prearm_delay_s: Option<f64>,
    /// Firmware without EXTENDED_SYS_STATE (no landed state, even when asked).
    #[arg(long)]
    no_extended_sys_state: bool,
    /// Sets one of the autopilot's parameters, NAME=VALUE in its own units (e.g.
    /// `RTL_SPEED=300` on ArduPilot, `MPC_XY_CRUISE=3` on PX4); repeatable.
    #[arg(long = "param", value_parser = parse_param)]
    params: Vec<(String, f32)>,
    /// Writes the flight track to this CSV file (time, north, east, up from home, armed),
    /// five lines a simulated second.
    #[arg(long)]
    track: Option<std::path::PathBuf>,
}

fn parse_param(text: &str) -> Result<(String, f32), String> {
    let (name, value) = text
        .split_once('=')
        .ok_or_else(|| format!("{text:?} is not NAME=VALUE"))?;
    let value: f32 = value.trim().parse().map_err(|e| format!("{text:?}: {e}"))?;
    Ok((name.trim().to_string(), value))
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
    for (name, value) in &args.params {
        config
            .params
            .parameters
            .set(name, *value)
            .map_err(anyhow::Error::msg)
            .context("--param")?;
    }
    config.system_id = args.system_id;
    config.telemetry = args.telemetry.clone();
    if let Some(offset) = args.home_offset {
        config.params.home_ned = [offset.x, offset.y];
    }
    config.params.max_altitude_m = args.max_altitude_m;
    config.params.take_off_stalls = args.take_off_stalls;
    if let Some(delay) = args.prearm_delay_s {
        anyhow::ensure!(
            delay.is_finite() && (0.0..=3600.0).contains(&delay),
            "--prearm-delay-s must be in [0, 3600]"
        );
        config.params.prearm_delay_s = delay;
    }
    if let Some(at) = args.pilot_takeover_at {
        config.script.push((at, Happening::PilotTakesOver));
        if let Some(after) = args.pilot_gives_back_after {
            config.script.push((at + after, Happening::PilotGivesBack));
        }
    }
    if let Some(at) = args.reboot_at {
        config.script.push((at, Happening::Reboot));
    }
    config.track = args.track.clone();
    if args.no_extended_sys_state {
        config.unsupported_messages.push(245);
    }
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
