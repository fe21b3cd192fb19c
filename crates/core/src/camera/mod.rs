//! The camera: where a pixel seen from the air lies on the ground.
//!
//! Frames (all right-handed):
//! - NED: the autopilot's local frame (x north, y east, z down);
//! - body: forward, right, down (FRD), placed in NED by the vehicle's roll, pitch and yaw
//!   (Z-Y-X Euler angles, as MAVLink's ATTITUDE gives them);
//! - camera: x along the optical axis, y to the image's right, z to the image's bottom. A
//!   camera at roll = pitch = yaw = 0 looks forward, level, image top up; pitch -90 deg looks
//!   straight down with the image's top toward the vehicle's nose. The mount gives the camera
//!   in the body frame; a gimbal's GIMBAL_DEVICE_ATTITUDE_STATUS gives it with roll and pitch
//!   from the horizon, and yaw from the vehicle's heading or from north.
//!
//! A pixel (u right, v down, from the image's top-left corner) becomes the direction
//! `[1, (u - cx) / fx, (v - cy) / fy]` in the camera frame; rotated into NED, it is followed
//! down to a flat ground at home's height. Pure: no clock, no I/O.

pub mod pose;

use crate::geo::Vec2;
use serde::{Deserialize, Serialize};

/// A rotation as a 3 x 3 matrix, rows first: `apply` maps vectors of the inner frame into
/// the outer one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotation(pub [[f64; 3]; 3]);

impl Rotation {
    pub const IDENTITY: Rotation = Rotation([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);

    /// Z-Y-X Euler angles, radians: yaw about z, then pitch about the new y, then roll.
    pub fn from_euler(roll: f64, pitch: f64, yaw: f64) -> Self {
        let (sr, cr) = roll.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        let (sy, cy) = yaw.sin_cos();
        Rotation([
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ])
    }

    /// A unit quaternion `[w, x, y, z]` (MAVLink's order); normalised first. `None` for a
    /// quaternion that is not finite or has no length.
    pub fn from_quaternion(q: [f64; 4]) -> Option<Self> {
        let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        if !norm.is_finite() || norm < 1e-6 {
            return None;
        }
        let [w, x, y, z] = q.map(|c| c / norm);
        Some(Rotation([
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
            ],
            [
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
            ],
            [
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ]))
    }

    pub fn apply(&self, v: [f64; 3]) -> [f64; 3] {
        let m = &self.0;
        [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
    }

    /// The inverse (the transpose: rotations are orthonormal).
    pub fn inverse(&self) -> Self {
        let m = &self.0;
        Rotation([0, 1, 2].map(|r| [m[0][r], m[1][r], m[2][r]]))
    }

    /// `self` after `inner`: maps `inner`'s inner frame into `self`'s outer one.
    pub fn then(&self, inner: &Rotation) -> Self {
        let (a, b) = (&self.0, &inner.0);
        Rotation([0, 1, 2].map(|r| [0, 1, 2].map(|c| (0..3).map(|k| a[r][k] * b[k][c]).sum())))
    }
}

/// Roll, pitch and yaw in radians (MAVLink's ATTITUDE: body FRD in NED, Z-Y-X).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Attitude {
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
}

impl Attitude {
    pub fn from_degrees(roll: f64, pitch: f64, yaw: f64) -> Self {
        Self {
            roll: roll.to_radians(),
            pitch: pitch.to_radians(),
            yaw: yaw.to_radians(),
        }
    }

    pub fn rotation(&self) -> Rotation {
        Rotation::from_euler(self.roll, self.pitch, self.yaw)
    }

    pub fn is_finite(&self) -> bool {
        self.roll.is_finite() && self.pitch.is_finite() && self.yaw.is_finite()
    }
}

/// The pinhole model: focal lengths and principal point in pixels, for an image of
/// `width` x `height` pixels. Lens distortion is left to the detector (undistort first, or
/// accept its error near the corners).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub width_px: u32,
    pub height_px: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// From the horizontal field of view, square pixels, the principal point in the middle.
    pub fn from_horizontal_fov(width_px: u32, height_px: u32, horizontal_fov_deg: f64) -> Self {
        let f = f64::from(width_px) / 2.0 / (horizontal_fov_deg.to_radians() / 2.0).tan();
        Self {
            width_px,
            height_px,
            fx: f,
            fy: f,
            cx: f64::from(width_px) / 2.0,
            cy: f64::from(height_px) / 2.0,
        }
    }

    /// The pixel's direction in the camera frame (not normalised).
    pub fn ray(&self, pixel: [f64; 2]) -> [f64; 3] {
        [
            1.0,
            (pixel[0] - self.cx) / self.fx,
            (pixel[1] - self.cy) / self.fy,
        ]
    }

    /// The pixel a camera-frame direction falls on; `None` behind the camera.
    pub fn pixel(&self, direction: [f64; 3]) -> Option<[f64; 2]> {
        (direction[0] > 1e-9).then(|| {
            [
                self.cx + self.fx * direction[1] / direction[0],
                self.cy + self.fy * direction[2] / direction[0],
            ]
        })
    }

    pub fn contains(&self, pixel: [f64; 2]) -> bool {
        (0.0..=f64::from(self.width_px)).contains(&pixel[0])
            && (0.0..=f64::from(self.height_px)).contains(&pixel[1])
    }

    /// One pixel's angle at the image centre, radians.
    pub fn pixel_angle_rad(&self) -> f64 {
        2.0 / (self.fx + self.fy)
    }
}

/// Where the camera points: fixed on the body, or on a gimbal that reports its attitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pointing {
    /// The camera's orientation in the body frame (the `[camera]` mount).
    Mount(Rotation),
    /// GIMBAL_DEVICE_ATTITUDE_STATUS: roll and pitch from the horizon; yaw from the vehicle's
    /// heading (`yaw_from_north = false`) or from north.
    Gimbal {
        rotation: Rotation,
        yaw_from_north: bool,
    },
}

impl Pointing {
    /// Camera to NED, with the vehicle at `attitude`.
    pub fn camera_to_ned(&self, attitude: &Attitude) -> Rotation {
        match self {
            Pointing::Mount(mount) => attitude.rotation().then(mount),
            Pointing::Gimbal {
                rotation,
                yaw_from_north: true,
            } => *rotation,
            Pointing::Gimbal {
                rotation,
                yaw_from_north: false,
            } => Rotation::from_euler(0.0, 0.0, attitude.yaw).then(rotation),
        }
    }
}

/// The vehicle at the frame's time: mission frame (east, north of home), height above home.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub position: Vec2,
    pub height_m: f64,
    pub attitude: Attitude,
}

/// How well the inputs of a geolocation are known, 1-sigma.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Uncertainty {
    /// The height above the ground: the altitude estimate and how flat the ground is.
    pub height_m: f64,
    /// The camera's pointing: the autopilot's attitude estimate, the mount's calibration.
    pub attitude_rad: f64,
    /// The detection's place in the image, pixels.
    pub pixel_px: f64,
}

/// Where a pixel lies on the ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geolocation {
    /// Mission frame, metres east and north of home.
    pub position: Vec2,
    /// 1-sigma along the line of sight (the larger axis), metres.
    pub sigma_m: f64,
    /// 1-sigma across the line of sight, metres.
    pub sigma_cross_m: f64,
    /// Straight-line distance from the camera, metres.
    pub range_m: f64,
    /// The ray's angle below the horizon, degrees (90: straight down).
    pub depression_deg: f64,
}

/// Why a pixel was not placed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GeolocationError {
    #[error("the ray points {elevation_deg:.1} deg above the horizon: it never meets the ground")]
    AboveHorizon { elevation_deg: f64 },
    #[error(
        "the ray is {depression_deg:.1} deg below the horizon, shallower than the {min_deg:.1} deg limit"
    )]
    TooShallow { depression_deg: f64, min_deg: f64 },
    #[error("the vehicle is {height_m:.1} m above home: too low to place what it sees")]
    TooLow { height_m: f64 },
    #[error("the pose or the pixel is not a finite number")]
    NotFinite,
}

/// Below this height a ray's ground point is within the vehicle's own footprint.
pub const MIN_HEIGHT_M: f64 = 1.0;

/// A calibrated camera on the vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub intrinsics: Intrinsics,
    pub uncertainty: Uncertainty,
    /// Rays shallower than this are refused: their ground point moves by metres per tenth
    /// of a degree.
    pub min_depression_deg: f64,
}

impl Camera {
    /// Places `pixel` on the ground, seen from `pose` through `pointing`.
    pub fn geolocate(
        &self,
        pixel: [f64; 2],
        pose: &Pose,
        pointing: &Pointing,
    ) -> Result<Geolocation, GeolocationError> {
        if !(pixel.iter().all(|p| p.is_finite())
            && pose.position.is_finite()
            && pose.height_m.is_finite()
            && pose.attitude.is_finite())
        {
            return Err(GeolocationError::NotFinite);
        }
        if pose.height_m < MIN_HEIGHT_M {
            return Err(GeolocationError::TooLow {
                height_m: pose.height_m,
            });
        }
        let [north, east, down] = pointing
            .camera_to_ned(&pose.attitude)
            .apply(self.intrinsics.ray(pixel));
        let length = (north * north + east * east + down * down).sqrt();
        let sin_depression = down / length;
        let depression_deg = sin_depression.clamp(-1.0, 1.0).asin().to_degrees();
        if down <= 0.0 {
            return Err(GeolocationError::AboveHorizon {
                elevation_deg: -depression_deg,
            });
        }
        if depression_deg < self.min_depression_deg {
            return Err(GeolocationError::TooShallow {
                depression_deg,
                min_deg: self.min_depression_deg,
            });
        }
        let h = pose.height_m;
        let scale = h / down;
        let offset = Vec2::new(east * scale, north * scale);
        let ground_distance = offset.length();
        let range_m = length * scale;
        // An angular error dδ moves the ground point along the line of sight by
        // h dδ / sin²δ, and across it by range · dδ; a height error dh moves it along by
        // (ground distance / h) dh.
        let u = &self.uncertainty;
        let angle = u
            .attitude_rad
            .hypot(u.pixel_px * self.intrinsics.pixel_angle_rad());
        let along_angle = h * angle / (sin_depression * sin_depression);
        let along_height = ground_distance / h * u.height_m;
        Ok(Geolocation {
            position: pose.position + offset,
            sigma_m: along_angle.hypot(along_height),
            sigma_cross_m: range_m * angle,
            range_m,
            depression_deg,
        })
    }

    /// Where a ground point (mission frame, at home's height) appears in the image, seen
    /// from `pose`; `None` behind the camera. The inverse of [`Camera::geolocate`], for
    /// rendering what a camera would see.
    pub fn project(&self, ground: Vec2, pose: &Pose, pointing: &Pointing) -> Option<[f64; 2]> {
        let d = ground - pose.position;
        let to_camera = pointing.camera_to_ned(&pose.attitude).inverse();
        self.intrinsics
            .pixel(to_camera.apply([d.y, d.x, pose.height_m]))
    }
}

#[cfg(test)]
mod tests;
