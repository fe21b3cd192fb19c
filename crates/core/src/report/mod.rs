//! Observer reports and on-board detections, the one shape every input shares (iceoryx2, the
//! ground radio, the autopilot's routing), and the checks they pass before the mission sees
//! them. The types are `#[repr(C)]` plain numbers so other on-board processes, in Rust, C or
//! C++, publish them over iceoryx2 without a copy (the daemon's `ipc` module carries them).

#[cfg(test)]
mod layout_tests;
mod status;
mod validate;

pub use status::{SearchStatus, UNKNOWN_E7};

pub use validate::{Accepted, Rejection, ValidationConfig, Validator};

use std::time::{SystemTime, UNIX_EPOCH};

/// An on-ground observer saw a survivor. Optional values are NaN when not known, as in
/// MAVLink; every other number must be finite.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObserverReport {
    /// UTC time of the sighting, microseconds since the Unix epoch.
    pub time_usec: u64,
    /// Who reports; sequence numbers and rate limits are per observer.
    pub observer_id: u32,
    /// Increases with every report of this observer.
    pub sequence: u32,
    /// Survivor position, WGS84 degrees x 1e7.
    pub lat_e7: i32,
    pub lon_e7: i32,
    /// Direction the survivor moves in: degrees, 0 = north, clockwise, [0, 360).
    pub heading_deg: f32,
    /// Survivor speed, m/s; NaN if not known.
    pub speed_mps: f32,
    /// Standard deviation of the position, metres; NaN if not known.
    pub position_sigma_m: f32,
    /// Standard deviation of the heading, degrees; NaN if not known.
    pub heading_sigma_deg: f32,
}

/// The on-board vision pipeline saw a survivor.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// UTC time of the camera frame, microseconds since the Unix epoch.
    pub time_usec: u64,
    pub detector_id: u32,
    /// Increases with every detection of this detector.
    pub sequence: u32,
    /// Estimated survivor position on the ground, WGS84 degrees x 1e7.
    pub lat_e7: i32,
    pub lon_e7: i32,
    /// The detector's confidence, [0, 1].
    pub confidence: f32,
    pub reserved: u32,
}

/// Where an input came from, for logs and counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// An on-board process over iceoryx2.
    Ipc,
    /// The ground radio's own MAVLink connection.
    GroundLink,
    /// A ground message the autopilot routed to us over the vehicle link.
    VehicleLink,
    /// The fleet bus (Zenoh): another drone, or a ground station on it.
    Fleet,
}

impl Source {
    pub fn name(self) -> &'static str {
        match self {
            Source::Ipc => "ipc",
            Source::GroundLink => "ground-link",
            Source::VehicleLink => "vehicle-link",
            Source::Fleet => "fleet",
        }
    }
}

/// Degrees x 1e7, as MAVLink carries them; `None` for NaN or out of the i32 range.
pub fn to_e7(degrees: f64) -> Option<i32> {
    let scaled = (degrees * 1e7).round();
    (scaled.is_finite() && scaled >= f64::from(i32::MIN) && scaled <= f64::from(i32::MAX))
        .then_some(scaled as i32)
}

/// The companion computer's UTC clock, microseconds since the Unix epoch.
pub fn utc_now_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
}
