//! Image detections placed on the ground: the vehicle's recent pose from the autopilot's
//! telemetry (ATTITUDE, LOCAL_POSITION_NED, a gimbal's GIMBAL_DEVICE_ATTITUDE_STATUS), the
//! autopilot's boot clock aligned with the host's CLOCK_MONOTONIC, and the core's geometry.

pub mod accuracy;

use super::config::CameraConfig;
use super::inputs::{LogBudget, budget_allows};
use crate::camera::pose::{BootClock, PoseError, PoseHistory};
use crate::camera::{Attitude, Camera, Geolocation, GeolocationError, Pointing, Pose, Rotation};
use crate::geo::MissionFrame;
use crate::report::ImageDetection;
use crate::vehicle::{Message, VehicleLink};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Instant;

/// A gimbal's attitude older than this is not used: the mount is.
const GIMBAL_FRESH_US: u64 = 1_000_000;
/// A frame stamped further ahead of the host's clock than this is refused.
const MAX_FUTURE_US: u64 = 100_000;

/// Why an image detection was not placed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    #[error("[camera] is disabled")]
    Disabled,
    #[error("bad box: {0}")]
    BadBox(String),
    #[error("no home position yet: nothing to place it from")]
    NoHome,
    #[error("no timed telemetry from the autopilot yet: its clock is not aligned")]
    NoClock,
    #[error("the frame is {ms:.0} ms in the future")]
    InFuture { ms: f64 },
    #[error("{0}")]
    Pose(#[from] PoseError),
    #[error("{0}")]
    Geometry(#[from] GeolocationError),
}

impl Refusal {
    /// A short name for logs and counters.
    pub fn kind(&self) -> &'static str {
        match self {
            Refusal::Disabled => "camera-disabled",
            Refusal::BadBox(_) => "bad-box",
            Refusal::NoHome => "no-home",
            Refusal::NoClock => "no-clock",
            Refusal::InFuture { .. } => "in-future",
            Refusal::Pose(_) => "no-pose",
            Refusal::Geometry(_) => "geometry",
        }
    }
}

/// A placed detection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placed {
    pub geolocation: Geolocation,
    /// How old the frame is by the host's clock, seconds.
    pub age_s: f64,
    /// The vehicle when the frame was taken.
    pub pose: Pose,
    /// Pointed by the gimbal (else by the mount).
    pub by_gimbal: bool,
}

#[derive(Debug, Default)]
struct Telemetry {
    clock: BootClock,
    history: PoseHistory,
    /// The gimbal's latest attitude, whether its yaw is from north, and when it came.
    gimbal: Option<(Rotation, bool, u64)>,
}

/// The camera and what it needs to place a detection.
pub struct CameraPose {
    config: CameraConfig,
    camera: Camera,
    mount: Rotation,
    telemetry: Mutex<Telemetry>,
    refusals: Mutex<LogBudget>,
    pub placed: AtomicU32,
    pub refused: AtomicU32,
}

impl CameraPose {
    pub fn new(config: &CameraConfig) -> Self {
        Self {
            config: config.clone(),
            camera: config.camera(),
            mount: config.mount(),
            telemetry: Mutex::new(Telemetry::default()),
            refusals: Mutex::new(LogBudget::new(Instant::now())),
            placed: AtomicU32::new(0),
            refused: AtomicU32::new(0),
        }
    }

    fn telemetry(&self) -> std::sync::MutexGuard<'_, Telemetry> {
        self.telemetry
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// One message from the autopilot (`gimbal_component`: from another component of its
    /// system, where a gimbal is), arrived at `arrival_us` on the host's monotonic clock.
    pub fn observe(&self, message: &Message, from_autopilot: bool, arrival_us: u64) {
        let mut t = self.telemetry();
        match message {
            Message::ATTITUDE(a) if from_autopilot => {
                t.clock.observe(a.time_boot_ms, arrival_us);
                t.history.push_attitude(
                    a.time_boot_ms,
                    Attitude {
                        roll: f64::from(a.roll),
                        pitch: f64::from(a.pitch),
                        yaw: f64::from(a.yaw),
                    },
                    [a.rollspeed, a.pitchspeed, a.yawspeed].map(f64::from),
                );
            }
            Message::LOCAL_POSITION_NED(p) if from_autopilot => {
                t.clock.observe(p.time_boot_ms, arrival_us);
                t.history.push_position(
                    p.time_boot_ms,
                    [p.x, p.y, p.z].map(f64::from),
                    [p.vx, p.vy, p.vz].map(f64::from),
                );
            }
            Message::GIMBAL_DEVICE_ATTITUDE_STATUS(g) if self.config.gimbal => {
                // Yaw from north: the earth-frame flag, or (older gimbals, neither frame
                // flag) the yaw lock.
                use crate::dialect::GimbalDeviceFlags as F;
                let from_north = g.flags.contains(F::GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME)
                    || (!g
                        .flags
                        .contains(F::GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME)
                        && g.flags.contains(F::GIMBAL_DEVICE_FLAGS_YAW_LOCK));
                if let Some(rotation) = Rotation::from_quaternion(g.q.map(f64::from)) {
                    t.gimbal = Some((rotation, from_north, arrival_us));
                }
            }
            _ => {}
        }
    }

    /// Places a detection seen at `now_us` (host monotonic clock), in the mission's frame.
    pub fn place(
        &self,
        detection: &ImageDetection,
        frame: Option<&MissionFrame>,
        now_us: u64,
    ) -> Result<Placed, Refusal> {
        if !self.config.enabled {
            return Err(Refusal::Disabled);
        }
        let pixel = self.pixel(detection)?;
        let frame = frame.ok_or(Refusal::NoHome)?;
        if detection.frame_time_us > now_us.saturating_add(MAX_FUTURE_US) {
            return Err(Refusal::InFuture {
                ms: (detection.frame_time_us - now_us) as f64 / 1_000.0,
            });
        }
        let t = self.telemetry();
        let boot_ms = t
            .clock
            .boot_ms_at(detection.frame_time_us)
            .ok_or(Refusal::NoClock)?;
        let local = t.history.at(boot_ms)?;
        let [n, e, d] = local.ned;
        let (position, height_m) = frame.local_to_mission(n, e, d);
        let pose = Pose {
            position,
            height_m,
            attitude: local.attitude,
        };
        let gimbal = t
            .gimbal
            .filter(|&(_, _, at)| now_us.saturating_sub(at) <= GIMBAL_FRESH_US);
        drop(t);
        let pointing = match gimbal {
            Some((rotation, yaw_from_north, _)) => Pointing::Gimbal {
                rotation,
                yaw_from_north,
            },
            None => Pointing::Mount(self.mount),
        };
        let geolocation = self.camera.geolocate(pixel, &pose, &pointing)?;
        Ok(Placed {
            geolocation,
            age_s: now_us.saturating_sub(detection.frame_time_us) as f64 / 1e6,
            pose,
            by_gimbal: gimbal.is_some(),
        })
    }

    /// The box's centre in the calibrated image.
    fn pixel(&self, d: &ImageDetection) -> Result<[f64; 2], Refusal> {
        let bad = |why: String| Err(Refusal::BadBox(why));
        let corners = [d.x_min_px, d.y_min_px, d.x_max_px, d.y_max_px];
        if !corners.iter().all(|c| c.is_finite()) {
            return bad("a corner is not a finite number".into());
        }
        if d.image_width_px == 0 || d.image_height_px == 0 {
            return bad("the image size is 0".into());
        }
        let (w, h) = (f64::from(d.image_width_px), f64::from(d.image_height_px));
        let i = self.camera.intrinsics;
        let (cw, ch) = (f64::from(i.width_px), f64::from(i.height_px));
        if ((w / h) / (cw / ch) - 1.0).abs() > 0.01 {
            return bad(format!(
                "a {}x{} image is not the camera's {}x{} scaled",
                d.image_width_px, d.image_height_px, i.width_px, i.height_px
            ));
        }
        let [x0, y0, x1, y1] = corners.map(f64::from);
        if !(0.0 <= x0 && x0 <= x1 && x1 <= w && 0.0 <= y0 && y0 <= y1 && y1 <= h) {
            return bad(format!(
                "({x0}, {y0})-({x1}, {y1}) is not a box inside {w}x{h}"
            ));
        }
        let scale = cw / w;
        Ok(d.centre_px().map(|c| c * scale))
    }

    /// Counts a refusal and logs it, a flood at most [`LogBudget::LINES`] lines a window.
    pub fn refused(&self, refusal: &Refusal, detection: &ImageDetection) {
        self.refused.fetch_add(1, Ordering::Relaxed);
        if !budget_allows(&self.refusals, "image detections refused") {
            return;
        }
        log::warn!(
            target: "sarpilot::reports",
            REJECT_REASON = refusal.kind(),
            REPORT_SOURCE = "ipc";
            "image detection {} of detector {} not placed: {refusal}",
            detection.sequence,
            detection.detector_id
        );
    }
}

/// Feeds the pose history from the vehicle link's frames, for the life of the link.
pub async fn follow_pose(link: VehicleLink, camera: std::sync::Arc<CameraPose>) {
    use tokio::sync::broadcast::error::RecvError;
    let mut frames = link.frames();
    // The autopilot's system id, once its heartbeat picked it (it stays for the link's life).
    let mut system = None;
    loop {
        let frame = match frames.recv().await {
            Ok(frame) => frame,
            // Behind by a burst: the next frames are as good.
            Err(RecvError::Lagged(_)) => continue,
            Err(RecvError::Closed) => return,
        };
        let arrival_us = crate::ipc::monotonic_us();
        if system.is_none() {
            system = link.snapshot().system_id;
        }
        if system.map(u32::from) != Some(frame.header.system_id) {
            continue;
        }
        let from_autopilot = frame.header.component_id == crate::vehicle::AUTOPILOT_COMPONENT_ID;
        camera.observe(&frame.message, from_autopilot, arrival_us);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dialect::{
        ATTITUDE_DATA, GIMBAL_DEVICE_ATTITUDE_STATUS_DATA, GimbalDeviceFlags,
        LOCAL_POSITION_NED_DATA,
    };
    use crate::geo::LatLon;

    const OFFSET_US: u64 = 50_000_000;

    fn frame() -> MissionFrame {
        let home = LatLon {
            lat_deg: 47.0,
            lon_deg: 8.0,
        };
        MissionFrame::from_home_position(home, [0.0, 0.0, 0.0])
    }

    /// Level, heading north, 20 m over (30 m east, 40 m north of) home, for a second.
    fn hovering(camera: &CameraPose) {
        for k in 0..50u32 {
            let time_boot_ms = 1_000 + k * 20;
            let arrival = u64::from(time_boot_ms) * 1_000 + OFFSET_US + 4_000;
            let attitude = Message::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms,
                ..Default::default()
            });
            camera.observe(&attitude, true, arrival);
            let position = Message::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms,
                x: 40.0,
                y: 30.0,
                z: -20.0,
                ..Default::default()
            });
            camera.observe(&position, true, arrival);
        }
    }

    fn centre_box(width: u32, height: u32) -> ImageDetection {
        let (w, h) = (width as f32, height as f32);
        ImageDetection {
            frame_time_us: 1_900_000 + OFFSET_US,
            detector_id: 7,
            sequence: 1,
            x_min_px: w / 2.0 - 4.0,
            y_min_px: h / 2.0 - 4.0,
            x_max_px: w / 2.0 + 4.0,
            y_max_px: h / 2.0 + 4.0,
            image_width_px: width,
            image_height_px: height,
            class_id: crate::report::class::PERSON,
            confidence: 0.8,
        }
    }

    const NOW_US: u64 = 2_000_000 + OFFSET_US;

    #[test]
    fn a_box_in_the_middle_of_a_nadir_image_is_below_the_vehicle() {
        let camera = CameraPose::new(&CameraConfig::default());
        hovering(&camera);
        let placed = camera
            .place(&centre_box(640, 512), Some(&frame()), NOW_US)
            .expect("placed");
        let p = placed.geolocation.position;
        assert!(p.distance(Vec2::new(30.0, 40.0)) < 1e-3, "{placed:?}");
        assert!((placed.pose.height_m - 20.0).abs() < 1e-9);
        assert!((placed.age_s - 0.1).abs() < 1e-9);
        assert!(!placed.by_gimbal);
        // The same box in an image half the size (the detector downscaled) is the same spot.
        let half = camera
            .place(&centre_box(320, 256), Some(&frame()), NOW_US)
            .expect("placed");
        assert!(half.geolocation.position.distance(p) < 1e-3);
    }

    use crate::geo::Vec2;

    #[test]
    fn what_cannot_be_placed_is_refused_with_its_reason() {
        let camera = CameraPose::new(&CameraConfig::default());
        let good = centre_box(640, 512);
        assert_eq!(
            camera.place(&good, Some(&frame()), NOW_US),
            Err(Refusal::NoClock)
        );
        assert_eq!(camera.place(&good, None, NOW_US), Err(Refusal::NoHome));
        hovering(&camera);
        let refused = |d: ImageDetection| camera.place(&d, Some(&frame()), NOW_US);
        for bad in [
            ImageDetection {
                x_min_px: f32::NAN,
                ..good
            },
            ImageDetection {
                image_width_px: 0,
                ..good
            },
            // Not the camera's aspect ratio.
            ImageDetection {
                image_width_px: 640,
                image_height_px: 480,
                ..good
            },
            // Inverted, and outside the image.
            ImageDetection {
                x_min_px: 400.0,
                x_max_px: 300.0,
                ..good
            },
            ImageDetection {
                x_max_px: 641.0,
                ..good
            },
        ] {
            assert!(
                matches!(refused(bad), Err(Refusal::BadBox(_))),
                "{bad:?}: {:?}",
                refused(bad)
            );
        }
        assert!(matches!(
            refused(ImageDetection {
                frame_time_us: NOW_US + 500_000,
                ..good
            }),
            Err(Refusal::InFuture { .. })
        ));
        // Older than the history (5 s).
        assert!(matches!(
            refused(ImageDetection {
                frame_time_us: OFFSET_US,
                ..good
            }),
            Err(Refusal::Pose(PoseError::TooOld { .. }))
        ));
        let off = CameraPose::new(&CameraConfig {
            enabled: false,
            ..CameraConfig::default()
        });
        hovering(&off);
        assert_eq!(
            off.place(&good, Some(&frame()), NOW_US),
            Err(Refusal::Disabled)
        );
        // A camera looking at the horizon places nothing in the image's middle.
        let level = CameraPose::new(&CameraConfig {
            mount_pitch_deg: 0.0,
            ..CameraConfig::default()
        });
        hovering(&level);
        assert!(matches!(
            level.place(&good, Some(&frame()), NOW_US),
            Err(Refusal::Geometry(_))
        ));
    }

    #[test]
    fn a_gimbal_heard_points_the_camera_and_one_gone_quiet_does_not() {
        let camera = CameraPose::new(&CameraConfig {
            gimbal: true,
            ..CameraConfig::default()
        });
        hovering(&camera);
        // Pitched 45 deg down, yaw 90 deg from north (earth frame): it looks east.
        let (pitch, yaw) = ((-45f64).to_radians(), 90f64.to_radians());
        let (sp, cp) = (pitch / 2.0).sin_cos();
        let (sy, cy) = (yaw / 2.0).sin_cos();
        let q = [cy * cp, -sy * sp, cy * sp, sy * cp].map(|c| c as f32);
        let status = Message::GIMBAL_DEVICE_ATTITUDE_STATUS(GIMBAL_DEVICE_ATTITUDE_STATUS_DATA {
            q,
            flags: GimbalDeviceFlags::GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME,
            ..Default::default()
        });
        camera.observe(&status, false, NOW_US - 200_000);
        let placed = camera
            .place(&centre_box(640, 512), Some(&frame()), NOW_US)
            .expect("placed");
        assert!(placed.by_gimbal);
        let p = placed.geolocation.position;
        assert!(p.distance(Vec2::new(50.0, 40.0)) < 1e-2, "{placed:?}");
        // Two seconds on, silent: the mount (straight down) again.
        let later = camera
            .place(&centre_box(640, 512), Some(&frame()), NOW_US + 1_500_000)
            .expect("placed");
        assert!(!later.by_gimbal);
        // Without `gimbal = true` its messages are ignored.
        let fixed = CameraPose::new(&CameraConfig::default());
        hovering(&fixed);
        fixed.observe(&status, false, NOW_US - 200_000);
        assert!(
            !fixed
                .place(&centre_box(640, 512), Some(&frame()), NOW_US)
                .expect("placed")
                .by_gimbal
        );
    }
}
