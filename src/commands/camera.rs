//! `sarpilot camera-accuracy`: how far from the truth image detections are placed, over a
//! sweep of altitudes and camera angles (`daemon::camera::accuracy`).

use super::parse_finite;
use anyhow::{Context, Result};
use sarpilot::daemon::CameraConfig;
use sarpilot::daemon::camera::accuracy::{
    EXPOSURES_AFTER_S, IMAGE_POINTS, error_directions, sweep_one,
};

#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct CameraAccuracyArgs {
    /// Altitudes above the ground, metres.
    #[arg(long, value_delimiter = ',', default_value = "10,20,40,60,100", value_parser = parse_finite)]
    altitudes: Vec<f64>,
    /// Mount pitches, degrees (-90: straight down; -60: 30 deg ahead of nadir).
    #[arg(long, value_delimiter = ',', default_value = "-90,-75,-60,-45", value_parser = parse_finite, allow_hyphen_values = true)]
    pitches: Vec<f64>,
    /// The reported attitude's error, degrees, in each of several directions.
    #[arg(long, default_value = "5", value_parser = parse_finite)]
    attitude_error: f64,
    /// The frame is stamped this long after its exposure, milliseconds.
    #[arg(long, default_value = "8", value_parser = parse_finite)]
    frame_late_ms: f64,
    /// The vehicle's speed, m/s.
    #[arg(long, default_value = "5", value_parser = parse_finite)]
    speed: f64,
    /// Horizontal field of view of the (640 x 512) camera, degrees.
    #[arg(long, default_value = "50", value_parser = parse_finite)]
    fov: f64,
}

pub fn run(args: &CameraAccuracyArgs) -> Result<()> {
    let config = CameraConfig {
        horizontal_fov_deg: args.fov,
        attitude_sigma_deg: args.attitude_error,
        ..CameraConfig::default()
    };
    println!(
        "Placement error of an image detection: {} attitude errors of {} deg x {} places in a \
         {}x{} image ({} deg wide) x {} moments (speeding up, cruising), frame stamped {} ms \
         late, flying at {} m/s; the 1-sigma is the daemon's own, with attitude_sigma_deg = {}",
        error_directions(args.attitude_error).len(),
        args.attitude_error,
        IMAGE_POINTS.len(),
        config.width_px,
        config.height_px,
        args.fov,
        EXPOSURES_AFTER_S.len(),
        args.frame_late_ms,
        args.speed,
        args.attitude_error
    );
    println!("altitude_m  mount_pitch_deg  max_error_m  mean_error_m  mean_sigma_m");
    for &altitude in &args.altitudes {
        for &pitch in &args.pitches {
            let s = sweep_one(
                &config,
                altitude,
                pitch,
                args.attitude_error,
                args.frame_late_ms,
                args.speed,
            )
            .with_context(|| format!("at {altitude} m, mount pitch {pitch} deg"))?;
            println!(
                "{altitude:>10.0}  {pitch:>15.0}  {:>11.2}  {:>12.2}  {:>12.2}",
                s.max_error_m, s.mean_error_m, s.mean_sigma_m
            );
        }
    }
    Ok(())
}
