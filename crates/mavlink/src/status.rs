//! The mission's status on MAVLink: SEARCH_STATUS for a ground station that speaks our
//! dialect, NAMED_VALUE_INT for one that hears us through the autopilot's routing.

use crate::dialect::{MavMessage, NAMED_VALUE_INT_DATA, SEARCH_STATUS_DATA, SarpilotPhase};
use sarpilot_core::report::SearchStatus;

/// The NAMED_VALUE_INT names of the status, for links through an autopilot.
pub const NAMED_PHASE: &str = "SAR_PHASE";
pub const NAMED_CELLS: &str = "SAR_CELLS";
pub const NAMED_ACCEPTED: &str = "SAR_RPT_OK";
pub const NAMED_REJECTED: &str = "SAR_RPT_NO";
pub const NAMED_AREA: &str = "SAR_AREA";
pub const NAMED_AREA_CELLS: &str = "SAR_ACELLS";

/// The status as the ground is told it: the onboard status plus the search area's size,
/// which the iceoryx2 type leaves out (its layout is fixed for the C programs that read it).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GroundStatus {
    pub search: SearchStatus,
    /// The area flown, square metres; 0 until it is known.
    pub area_m2: u32,
    /// Its cells that can be searched; 0 until it is known.
    pub area_cells: u32,
}

/// The two MAVLink encodings of a [`GroundStatus`].
pub trait StatusMessages {
    fn to_mavlink(&self) -> SEARCH_STATUS_DATA;

    /// The status as common.xml NAMED_VALUE_INT messages (phase code, cells searched,
    /// reports accepted and rejected, the area's size and cells), which autopilots route to
    /// the ground.
    fn named_values(&self) -> [MavMessage; 6];
}

impl StatusMessages for GroundStatus {
    fn to_mavlink(&self) -> SEARCH_STATUS_DATA {
        let area_m2 = self.area_m2;
        let area_cells = self.area_cells;
        let status = &self.search;
        SEARCH_STATUS_DATA {
            time_boot_ms: status.time_boot_ms,
            phase: num_traits::FromPrimitive::from_u8(status.phase)
                .unwrap_or(SarpilotPhase::SARPILOT_PHASE_WAITING_FOR_VEHICLE),
            lat: status.lat_e7,
            lon: status.lon_e7,
            relative_alt: status.relative_alt_m,
            search_lat: status.search_lat_e7,
            search_lon: status.search_lon_e7,
            cells_searched: status.cells_searched,
            reports_accepted: status.reports_accepted,
            reports_rejected: status.reports_rejected,
            detections: status.detections,
            flight_time: status.flight_time_s,
            area: area_m2,
            area_cells,
        }
    }

    fn named_values(&self) -> [MavMessage; 6] {
        let status = &self.search;
        let value = |name: &str, value: u32| {
            MavMessage::NAMED_VALUE_INT(NAMED_VALUE_INT_DATA {
                time_boot_ms: status.time_boot_ms,
                value: i32::try_from(value).unwrap_or(i32::MAX),
                name: name.into(),
            })
        };
        [
            value(NAMED_PHASE, u32::from(status.phase)),
            value(NAMED_CELLS, status.cells_searched),
            value(NAMED_ACCEPTED, status.reports_accepted),
            value(NAMED_REJECTED, status.reports_rejected),
            value(NAMED_AREA, self.area_m2),
            value(NAMED_AREA_CELLS, self.area_cells),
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
            let sent = GroundStatus {
                search: SearchStatus {
                    phase: phase.code(),
                    ..SearchStatus::default()
                },
                ..GroundStatus::default()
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
        let sent = GroundStatus {
            search: status,
            area_m2: 4_000_000,
            area_cells: 12_345,
        }
        .to_mavlink();
        assert_eq!((sent.area, sent.area_cells), (4_000_000, 12_345));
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
