//! What the daemon is doing, for local tools (iceoryx2 `sarpilot/status`) and the ground
//! (MAVLink SEARCH_STATUS): one snapshot, two encodings.

use crate::dialect::{SEARCH_STATUS_DATA, SarpilotPhase};
use crate::mission::Phase;
use iceoryx2::prelude::ZeroCopySend;

/// MAVLink's "not known" for an integer coordinate.
pub const UNKNOWN_E7: i32 = i32::MAX;

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("sarpilot::SearchStatus")]
pub struct SearchStatus {
    /// Milliseconds since the daemon started.
    pub time_boot_ms: u32,
    /// SARPILOT_PHASE of `mavlink/sarpilot.xml`.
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
    pub cells_searched: u32,
    pub reports_accepted: u32,
    pub reports_rejected: u32,
    pub detections: u32,
    pub flight_time_s: f32,
}

impl Default for SearchStatus {
    fn default() -> Self {
        Self {
            time_boot_ms: 0,
            phase: phase_code(Phase::WaitingForVehicle),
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

/// The dialect's SARPILOT_PHASE value of a phase.
pub fn phase_code(phase: Phase) -> u8 {
    use SarpilotPhase::*;
    let code = match phase {
        Phase::WaitingForVehicle => SARPILOT_PHASE_WAITING_FOR_VEHICLE,
        Phase::Preflight => SARPILOT_PHASE_PREFLIGHT,
        Phase::TakingOff => SARPILOT_PHASE_TAKING_OFF,
        Phase::Patrol => SARPILOT_PHASE_PATROL,
        Phase::Dash => SARPILOT_PHASE_DASH,
        Phase::Search => SARPILOT_PHASE_SEARCH,
        Phase::Found => SARPILOT_PHASE_FOUND,
        Phase::LinkLost => SARPILOT_PHASE_LINK_LOST,
        Phase::Returning => SARPILOT_PHASE_RETURNING,
        Phase::ReturningBySetpoints => SARPILOT_PHASE_RETURNING_BY_SETPOINTS,
        Phase::Landing => SARPILOT_PHASE_LANDING,
        Phase::Landed => SARPILOT_PHASE_LANDED,
        Phase::TakenOver => SARPILOT_PHASE_TAKEN_OVER,
    };
    code as u8
}

/// The NAMED_VALUE_INT names of the status, for links through an autopilot.
pub const NAMED_PHASE: &str = "SAR_PHASE";
pub const NAMED_CELLS: &str = "SAR_CELLS";
pub const NAMED_ACCEPTED: &str = "SAR_RPT_OK";
pub const NAMED_REJECTED: &str = "SAR_RPT_NO";

impl SearchStatus {
    /// The status as common.xml NAMED_VALUE_INT messages (phase code, cells searched,
    /// reports accepted and rejected), which autopilots route to the ground.
    pub fn named_values(&self) -> [crate::dialect::MavMessage; 4] {
        let value = |name: &str, value: u32| {
            crate::dialect::MavMessage::NAMED_VALUE_INT(crate::dialect::NAMED_VALUE_INT_DATA {
                time_boot_ms: self.time_boot_ms,
                value: i32::try_from(value).unwrap_or(i32::MAX),
                name: name.into(),
            })
        };
        [
            value(NAMED_PHASE, u32::from(self.phase)),
            value(NAMED_CELLS, self.cells_searched),
            value(NAMED_ACCEPTED, self.reports_accepted),
            value(NAMED_REJECTED, self.reports_rejected),
        ]
    }

    pub fn to_mavlink(&self) -> SEARCH_STATUS_DATA {
        SEARCH_STATUS_DATA {
            time_boot_ms: self.time_boot_ms,
            phase: num_traits::FromPrimitive::from_u8(self.phase)
                .unwrap_or(SarpilotPhase::SARPILOT_PHASE_WAITING_FOR_VEHICLE),
            lat: self.lat_e7,
            lon: self.lon_e7,
            relative_alt: self.relative_alt_m,
            search_lat: self.search_lat_e7,
            search_lon: self.search_lon_e7,
            cells_searched: self.cells_searched,
            reports_accepted: self.reports_accepted,
            reports_rejected: self.reports_rejected,
            detections: self.detections,
            flight_time: self.flight_time_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_past_u16_reach_the_ground_whole() {
        let status = SearchStatus {
            reports_accepted: 70_000,
            reports_rejected: 100_000,
            detections: 65_536,
            ..SearchStatus::default()
        };
        let sent = status.to_mavlink();
        assert_eq!(
            (
                sent.reports_accepted,
                sent.reports_rejected,
                sent.detections
            ),
            (70_000, 100_000, 65_536)
        );
    }
}
