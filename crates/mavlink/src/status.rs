//! The mission's status on MAVLink: SEARCH_STATUS for a ground station that speaks our
//! dialect, NAMED_VALUE_INT for one that hears us through the autopilot's routing.

use crate::dialect::{MavMessage, NAMED_VALUE_INT_DATA, SEARCH_STATUS_DATA, SarpilotPhase};
use sarpilot_core::report::SearchStatus;

/// The NAMED_VALUE_INT names of the status, for links through an autopilot.
/// SAR_PHASE: the SARPILOT_PHASE code.
pub const NAMED_PHASE: &str = "SAR_PHASE";
/// SAR_CELLS: SEARCH_STATUS `cells_searched`, the cells looked at in the current sweep (the
/// patrol's since take-off until a report, then the search's since the latest report).
pub const NAMED_CELLS: &str = "SAR_CELLS";
/// SAR_RPT_OK: observer reports accepted since start.
pub const NAMED_ACCEPTED: &str = "SAR_RPT_OK";
/// SAR_RPT_NO: reports and commands rejected since start.
pub const NAMED_REJECTED: &str = "SAR_RPT_NO";

/// The two MAVLink encodings of a [`SearchStatus`].
pub trait StatusMessages {
    fn to_mavlink(&self) -> SEARCH_STATUS_DATA;

    /// The status as common.xml NAMED_VALUE_INT messages (phase code, cells searched,
    /// reports accepted and rejected), which autopilots route to the ground.
    fn named_values(&self) -> [MavMessage; 4];
}

impl StatusMessages for SearchStatus {
    fn to_mavlink(&self) -> SEARCH_STATUS_DATA {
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

    fn named_values(&self) -> [MavMessage; 4] {
        let value = |name: &str, value: u32| {
            MavMessage::NAMED_VALUE_INT(NAMED_VALUE_INT_DATA {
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use sarpilot_core::mission::Phase;

    #[test]
    fn every_phase_code_is_the_dialects_value_of_that_name() {
        for phase in Phase::ALL {
            let sent = SearchStatus {
                phase: phase.code(),
                ..SearchStatus::default()
            }
            .to_mavlink();
            // SARPILOT_PHASE_TAKEN_OVER <-> "taken-over"
            let dialect_name = format!("{:?}", sent.phase)
                .trim_start_matches("SARPILOT_PHASE_")
                .to_lowercase()
                .replace('_', "-");
            assert_eq!(dialect_name, phase.name(), "code {}", phase.code());
            assert_eq!(sent.phase as u8, phase.code());
        }
    }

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
