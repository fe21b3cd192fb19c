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

/// What a camera-side detector saw, in the image: the daemon places it on the ground from
/// the vehicle's pose at the frame's time (`[camera]`), then checks it as a [`Detection`].
///
/// As a C publisher declares it (48 bytes, 8-byte aligned, no padding):
/// ```c
/// struct ImageDetection {       /* offset */
///     uint64_t frame_time_us;   /*  0 */
///     uint32_t detector_id;     /*  8 */
///     uint32_t sequence;        /* 12 */
///     float x_min_px;           /* 16 */
///     float y_min_px;           /* 20 */
///     float x_max_px;           /* 24 */
///     float y_max_px;           /* 28 */
///     uint32_t image_width_px;  /* 32 */
///     uint32_t image_height_px; /* 36 */
///     uint32_t class_id;        /* 40 */
///     float confidence;         /* 44 */
/// };
/// ```
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageDetection {
    /// When the frame was exposed: the host's CLOCK_MONOTONIC, microseconds. V4L2 stamps its
    /// buffers on this clock (`V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC`), so a detector passes the
    /// buffer's timestamp on as it is; every process on the board shares it, and it does not
    /// jump when NTP or GPS sets the date.
    pub frame_time_us: u64,
    pub detector_id: u32,
    /// Increases with every detection of this detector.
    pub sequence: u32,
    /// The bounding box in pixels of the image the detector saw: x right, y down, from the
    /// top-left corner.
    pub x_min_px: f32,
    pub y_min_px: f32,
    pub x_max_px: f32,
    pub y_max_px: f32,
    /// The size of that image: a box found in a resized copy is scaled to the camera's
    /// calibrated resolution (the aspect ratio must be the same).
    pub image_width_px: u32,
    pub image_height_px: u32,
    /// What was seen: [`class::PERSON`], [`class::HOT_SPOT`], or the detector's own numbers.
    pub class_id: u32,
    /// The detector's confidence, [0, 1].
    pub confidence: f32,
}

/// [`ImageDetection::class_id`] values.
pub mod class {
    /// A person, by a trained detector.
    pub const PERSON: u32 = 0;
    /// A warm blob in a thermal image, not classified.
    pub const HOT_SPOT: u32 = 1;

    pub fn name(class_id: u32) -> &'static str {
        match class_id {
            PERSON => "person",
            HOT_SPOT => "hot spot",
            _ => "other",
        }
    }
}

impl ImageDetection {
    /// The box's centre, where the detection is placed.
    pub fn centre_px(&self) -> [f64; 2] {
        [
            (f64::from(self.x_min_px) + f64::from(self.x_max_px)) / 2.0,
            (f64::from(self.y_min_px) + f64::from(self.y_max_px)) / 2.0,
        ]
    }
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

#[cfg(test)]
mod image_detection_layout {
    use super::*;
    use std::mem::{align_of, offset_of, size_of};

    #[test]
    fn an_image_detection_is_laid_out_as_the_c_declaration_says() {
        assert_eq!(size_of::<ImageDetection>(), 48);
        assert_eq!(align_of::<ImageDetection>(), 8);
        let offsets = [
            offset_of!(ImageDetection, frame_time_us),
            offset_of!(ImageDetection, detector_id),
            offset_of!(ImageDetection, sequence),
            offset_of!(ImageDetection, x_min_px),
            offset_of!(ImageDetection, y_min_px),
            offset_of!(ImageDetection, x_max_px),
            offset_of!(ImageDetection, y_max_px),
            offset_of!(ImageDetection, image_width_px),
            offset_of!(ImageDetection, image_height_px),
            offset_of!(ImageDetection, class_id),
            offset_of!(ImageDetection, confidence),
        ];
        assert_eq!(offsets, [0, 8, 12, 16, 20, 24, 28, 32, 36, 40, 44]);
    }
}
