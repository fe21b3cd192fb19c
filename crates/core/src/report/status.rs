//! What the daemon is doing, for local tools (iceoryx2 `sarpilot/status`) and the ground
//! (MAVLink SEARCH_STATUS, encoded by the MAVLink crate): one snapshot, two encodings.

use crate::phase::Phase;

/// MAVLink's "not known" for an integer coordinate.
pub const UNKNOWN_E7: i32 = i32::MAX;

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchStatus {
    /// Milliseconds since the daemon started.
    pub time_boot_ms: u32,
    /// SARPILOT_PHASE of `mavlink/sarpilot.xml`: [`Phase::code`].
    pub phase: u8,
    pub reserved: [u8; 3],
    /// Vehicle position, degrees x 1e7; UNKNOWN_E7 if not known.
    pub lat_e7: i32,
    pub lon_e7: i32,
    /// Altitude above home, metres.
    pub relative_alt_m: f32,
    /// The report being searched, degrees x 1e7; UNKNOWN_E7 if none.
    pub search_lat_e7: i32,
    pub search_lon_e7: i32,
    /// Cells the camera has looked at in the current sweep: before any report, the patrol's
    /// since take-off; from a report on, those searched since the latest report (0 again
    /// at each new one).
    pub cells_searched: u32,
    /// Observer reports accepted since start.
    pub reports_accepted: u32,
    /// Reports and commands rejected since start (invalid, unsigned, replayed, too many).
    pub reports_rejected: u32,
    /// Detections received since start.
    pub detections: u32,
    /// Flight time of this mission, seconds.
    pub flight_time_s: f32,
}

impl Default for SearchStatus {
    fn default() -> Self {
        Self {
            time_boot_ms: 0,
            phase: Phase::WaitingForVehicle.code(),
            reserved: [0; 3],
            lat_e7: UNKNOWN_E7,
            lon_e7: UNKNOWN_E7,
            relative_alt_m: 0.0,
            search_lat_e7: UNKNOWN_E7,
            search_lon_e7: UNKNOWN_E7,
            cells_searched: 0,
            reports_accepted: 0,
            reports_rejected: 0,
            detections: 0,
            flight_time_s: 0.0,
        }
    }
}
