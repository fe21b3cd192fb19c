//! How far from the truth an image detection is placed: a survivor at a known place is seen
//! through the camera model from the simulated vehicle's own pose, and the daemon's
//! [`CameraPose`] places it from the telemetry the simulated autopilot sends (ATTITUDE at
//! 50 Hz, LOCAL_POSITION_NED at 20 Hz, arriving after a varying transport delay), with an
//! attitude error and a frame stamped late. `sarpilot camera-accuracy` prints the sweep.

use super::{CameraPose, Refusal};
use crate::camera::{Attitude, Pointing, Pose};
use crate::daemon::CameraConfig;
use crate::dialect::{ATTITUDE_DATA, LOCAL_POSITION_NED_DATA, MavCmd};
use crate::geo::{LatLon, MissionFrame, Vec2};
use crate::report::{ImageDetection, class};
use crate::sim::sitl::{Autopilot, SimVehicle, VehicleParams};
use crate::vehicle::Message;

/// The simulated autopilot's physics step, seconds.
const STEP_S: f64 = 0.02;
/// Host CLOCK_MONOTONIC minus the autopilot's boot clock: any value, the daemon finds it.
const CLOCK_OFFSET_US: u64 = 987_654_321;

/// One rendering: where the vehicle flies, how the camera looks, what is wrong with the
/// telemetry and the frame's stamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trial {
    pub altitude_m: f64,
    /// The mount's pitch, degrees: -90 straight down, -60 looks 30 deg ahead.
    pub mount_pitch_deg: f64,
    /// Where the survivor appears, as a fraction of the image (0.5, 0.5: the centre).
    pub image_point: [f64; 2],
    /// The reported attitude's error: roll, pitch, yaw, degrees.
    pub attitude_error_deg: [f64; 3],
    /// The frame is stamped this long after its exposure.
    pub frame_late_ms: f64,
    /// The vehicle flies north at this speed when the frame is taken (at most 30 m/s).
    pub speed_mps: f64,
    /// The frame is exposed this long after the vehicle set off: within the first seconds
    /// it is still speeding up, tilted by up to 17 deg (3 m/s²).
    pub exposure_after_s: f64,
}

/// The trial's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    pub truth: Vec2,
    pub placed: Vec2,
    /// Metres between the two.
    pub error_m: f64,
    /// The uncertainty the daemon gave, 1-sigma along and across the line of sight.
    pub sigma_m: f64,
    pub sigma_cross_m: f64,
    /// The vehicle's ground speed at the exposure.
    pub speed_mps: f64,
}

/// Why a trial gave no placement.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrialError {
    #[error("the simulated vehicle did not reach {0} m")]
    NoFlight(f64),
    #[error("the survivor is outside the image")]
    OutOfImage,
    #[error("not placed: {0}")]
    Refused(#[from] Refusal),
}

/// Renders `trial` with `config`'s camera (its mount pitch replaced by the trial's).
pub fn run(config: &CameraConfig, trial: &Trial) -> Result<Outcome, TrialError> {
    let config = CameraConfig {
        mount_pitch_deg: trial.mount_pitch_deg,
        gimbal: false,
        ..config.clone()
    };
    let camera = config.camera();
    let pointing = Pointing::Mount(config.mount());
    let daemon = CameraPose::new(&config);
    let mut vehicle = flying(trial.altitude_m)?;
    let home = LatLon {
        lat_deg: 47.397_742,
        lon_deg: 8.545_594,
    };
    let frame = MissionFrame::from_home_position(home, vehicle.home_ned());

    // Fly north: the vehicle accelerates (and tilts), then cruises.
    let mut wall_s = vehicle.time_s;
    let mut telemetry = Telemetry::default();
    let exposure_at_s = vehicle.time_s + trial.exposure_after_s;
    let [n0, e0, d0] = vehicle.position_ned();
    // A target far north, the airframe's top speed the trial's: it speeds up (tilting), then
    // cruises at that speed.
    let target = if trial.speed_mps > 0.0 {
        vehicle.params.max_speed_mps = trial.speed_mps;
        [n0 + 100_000.0, e0, d0]
    } else {
        [n0, e0, d0]
    };
    let exposure_s = loop {
        wall_s += STEP_S;
        vehicle.setpoint(target, [0.0; 2], wall_s);
        vehicle.step(STEP_S, wall_s);
        telemetry.send(&vehicle, &daemon, trial.attitude_error_deg);
        if vehicle.time_s >= exposure_at_s {
            break vehicle.time_s;
        }
    };

    // The truth at the exposure: the survivor where the image point looks.
    let [n, e, d] = vehicle.position_ned();
    let (position, height_m) = frame.local_to_mission(n, e, d);
    let [roll, pitch, yaw] = vehicle.attitude();
    let [vn, ve, _] = vehicle.velocity_ned();
    let speed_mps = vn.hypot(ve);
    let true_pose = Pose {
        position,
        height_m,
        attitude: Attitude { roll, pitch, yaw },
    };
    let i = camera.intrinsics;
    let pixel = [
        trial.image_point[0] * f64::from(i.width_px),
        trial.image_point[1] * f64::from(i.height_px),
    ];
    let truth = camera
        .geolocate(pixel, &true_pose, &pointing)
        .map_err(|_| TrialError::OutOfImage)?
        .position;
    // The truth seen through the model again, as a detector would find it.
    let seen = camera
        .project(truth, &true_pose, &pointing)
        .filter(|p| i.contains(*p))
        .ok_or(TrialError::OutOfImage)?;

    // The detector takes a while; telemetry goes on meanwhile.
    let stamp_us = host_us(exposure_s) + (trial.frame_late_ms * 1_000.0) as u64;
    for _ in 0..5 {
        wall_s += STEP_S;
        vehicle.step(STEP_S, wall_s);
        telemetry.send(&vehicle, &daemon, trial.attitude_error_deg);
    }
    let half = 2.0_f32;
    let detection = ImageDetection {
        frame_time_us: stamp_us,
        detector_id: 1,
        sequence: 1,
        x_min_px: seen[0] as f32 - half,
        y_min_px: seen[1] as f32 - half,
        x_max_px: seen[0] as f32 + half,
        y_max_px: seen[1] as f32 + half,
        image_width_px: i.width_px,
        image_height_px: i.height_px,
        class_id: class::PERSON,
        confidence: 0.9,
    };
    // Boxes are whole-pixel-ish f32: clamp the rounding at an edge back inside.
    let detection = ImageDetection {
        x_min_px: detection.x_min_px.max(0.0),
        y_min_px: detection.y_min_px.max(0.0),
        x_max_px: detection.x_max_px.min(i.width_px as f32),
        y_max_px: detection.y_max_px.min(i.height_px as f32),
        ..detection
    };
    let placed = daemon.place(&detection, Some(&frame), host_us(vehicle.time_s))?;
    let g = placed.geolocation;
    Ok(Outcome {
        truth,
        placed: g.position,
        error_m: g.position.distance(truth),
        sigma_m: g.sigma_m,
        sigma_cross_m: g.sigma_cross_m,
        speed_mps,
    })
}

/// The host's clock at a boot time of the simulated autopilot, seconds.
fn host_us(boot_s: f64) -> u64 {
    (boot_s * 1e6) as u64 + CLOCK_OFFSET_US
}

/// An ArduCopter in GUIDED at `altitude_m` over home.
fn flying(altitude_m: f64) -> Result<SimVehicle, TrialError> {
    let mut v = SimVehicle::new(VehicleParams::new(Autopilot::ArduCopter));
    let mut wall_s = 0.0;
    // Armed once the autopilot's pre-arm checks pass, as the daemon waits for them.
    while !(v.ready() && v.prearm_ok()) {
        wall_s += STEP_S;
        v.step(STEP_S, wall_s);
    }
    let guided = [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    v.command(MavCmd::MAV_CMD_DO_SET_MODE, guided, wall_s);
    v.command(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        wall_s,
    );
    let takeoff = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, altitude_m as f32];
    v.command(MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff, wall_s);
    let give_up_s = v.time_s + altitude_m / v.params.climb_rate_mps + 30.0;
    while v.altitude_m() < altitude_m - 0.1 {
        if v.time_s > give_up_s {
            return Err(TrialError::NoFlight(altitude_m));
        }
        wall_s += STEP_S;
        v.step(STEP_S, wall_s);
    }
    Ok(v)
}

/// The simulated autopilot's ATTITUDE and LOCAL_POSITION_NED streams, arriving at the
/// daemon after a transport delay of 3 to 40 ms.
#[derive(Default)]
struct Telemetry {
    count: u64,
}

impl Telemetry {
    fn send(&mut self, v: &SimVehicle, daemon: &CameraPose, error_deg: [f64; 3]) {
        self.count += 1;
        let time_boot_ms = (v.time_s * 1_000.0).round() as u32;
        // A fixed pattern of delays, not a random one: the figure is the same every run.
        let delay_us = 3_000 + (self.count * 7_919 % 38) * 1_000;
        let arrival_us = host_us(v.time_s) + delay_us;
        let [roll, pitch, yaw] = v.attitude();
        let [er, ep, ey] = error_deg.map(f64::to_radians);
        let [rr, pr, yr] = v.attitude_rates();
        let attitude = Message::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms,
            roll: (roll + er) as f32,
            pitch: (pitch + ep) as f32,
            yaw: (yaw + ey) as f32,
            rollspeed: rr as f32,
            pitchspeed: pr as f32,
            yawspeed: yr as f32,
        });
        daemon.observe(&attitude, true, arrival_us);
        // LOCAL_POSITION_NED at every third step (16.7 Hz), close to the 20 Hz asked for.
        if self.count.is_multiple_of(3) {
            let [n, e, d] = v.position_ned();
            let [vn, ve, vd] = v.velocity_ned();
            let position = Message::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms,
                x: n as f32,
                y: e as f32,
                z: d as f32,
                vx: vn as f32,
                vy: ve as f32,
                vz: vd as f32,
            });
            daemon.observe(&position, true, arrival_us);
        }
    }
}

/// The error directions of a sweep: `magnitude_deg` about each axis both ways, and tilted
/// both ways on the diagonals.
pub fn error_directions(magnitude_deg: f64) -> Vec<[f64; 3]> {
    let m = magnitude_deg;
    let d = m / std::f64::consts::SQRT_2;
    vec![
        [m, 0.0, 0.0],
        [-m, 0.0, 0.0],
        [0.0, m, 0.0],
        [0.0, -m, 0.0],
        [0.0, 0.0, m],
        [0.0, 0.0, -m],
        [d, d, 0.0],
        [d, -d, 0.0],
        [-d, d, 0.0],
        [-d, -d, 0.0],
    ]
}

/// Where the survivor appears in a sweep: the centre and four points halfway to the corners.
pub const IMAGE_POINTS: [[f64; 2]; 5] = [
    [0.5, 0.5],
    [0.25, 0.25],
    [0.75, 0.25],
    [0.25, 0.75],
    [0.75, 0.75],
];

/// The worst and the mean error over the error directions and image points, and the mean
/// 1-sigma (along the line of sight) the daemon gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    pub trials: usize,
    pub max_error_m: f64,
    pub mean_error_m: f64,
    pub mean_sigma_m: f64,
}

/// When the frames of a sweep are exposed: speeding up (tilted), and cruising.
pub const EXPOSURES_AFTER_S: [f64; 2] = [1.0, 8.0];

/// Every error direction at every image point, speeding up and cruising, at one altitude
/// and mount pitch.
pub fn sweep_one(
    config: &CameraConfig,
    altitude_m: f64,
    mount_pitch_deg: f64,
    attitude_error_deg: f64,
    frame_late_ms: f64,
    speed_mps: f64,
) -> Result<Summary, TrialError> {
    let mut errors = Vec::new();
    let mut sigmas = Vec::new();
    for exposure_after_s in EXPOSURES_AFTER_S {
        for image_point in IMAGE_POINTS {
            for attitude_error_deg in error_directions(attitude_error_deg) {
                let outcome = run(
                    config,
                    &Trial {
                        altitude_m,
                        mount_pitch_deg,
                        image_point,
                        attitude_error_deg,
                        frame_late_ms,
                        speed_mps,
                        exposure_after_s,
                    },
                )?;
                errors.push(outcome.error_m);
                sigmas.push(outcome.sigma_m);
            }
        }
    }
    let n = errors.len() as f64;
    Ok(Summary {
        trials: errors.len(),
        max_error_m: errors.iter().copied().fold(0.0, f64::max),
        mean_error_m: errors.iter().sum::<f64>() / n,
        mean_sigma_m: sigmas.iter().sum::<f64>() / n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_20_m_with_5_deg_of_attitude_error_and_a_late_frame_it_is_within_3_m() {
        let config = CameraConfig::default();
        let summary = sweep_one(&config, 20.0, -90.0, 5.0, 8.0, 5.0).expect("placed");
        assert_eq!(summary.trials, 100);
        assert!(summary.max_error_m < 3.0, "{summary:?}");
        // Not by luck: the error is there, and the daemon's own 1-sigma is of its size.
        assert!(summary.mean_error_m > 1.0, "{summary:?}");
        assert!(summary.mean_sigma_m > 0.5, "{summary:?}");
    }

    #[test]
    fn without_errors_the_survivor_is_placed_where_it_is() {
        let config = CameraConfig::default();
        for mount_pitch_deg in [-90.0, -60.0] {
            for image_point in IMAGE_POINTS {
                let outcome = run(
                    &config,
                    &Trial {
                        altitude_m: 20.0,
                        mount_pitch_deg,
                        image_point,
                        attitude_error_deg: [0.0; 3],
                        frame_late_ms: 0.0,
                        speed_mps: 5.0,
                        exposure_after_s: 1.0,
                    },
                )
                .expect("placed");
                // The clock's alignment (the shortest transport delay, 3 ms at 5 m/s) and
                // the f32 telemetry: centimetres.
                assert!(
                    outcome.error_m < 0.1,
                    "{mount_pitch_deg} {image_point:?} {outcome:?}"
                );
            }
        }
    }

    #[test]
    fn a_frame_stamped_a_tenth_of_a_second_late_is_placed_where_the_vehicle_had_flown_to() {
        let config = CameraConfig::default();
        let trial = Trial {
            altitude_m: 20.0,
            mount_pitch_deg: -90.0,
            image_point: [0.5, 0.5],
            attitude_error_deg: [0.0; 3],
            frame_late_ms: 100.0,
            speed_mps: 8.0,
            exposure_after_s: 8.0,
        };
        let outcome = run(&config, &trial).expect("placed");
        // 100 ms at the vehicle's speed (less the clock's 3 ms of transport delay).
        assert!((outcome.speed_mps - 8.0).abs() < 0.5, "{outcome:?}");
        let flown = outcome.speed_mps * 0.097;
        assert!((outcome.error_m - flown).abs() < 0.05, "{outcome:?}");
        assert!(outcome.placed.y > outcome.truth.y, "{outcome:?}");
    }
}
