//! The mission's status on MAVLink: SEARCH_STATUS for a ground station that speaks our
//! dialect, NAMED_VALUE_INT for one that hears us through the autopilot's routing.

use crate::dialect::{
    MavMessage, NAMED_VALUE_INT_DATA, SAR_DETECTION_DATA, SEARCH_STATUS_DATA,
    SarpilotDetectionState, SarpilotPhase,
};
use sarpilot_core::mission::DetectionState;
use sarpilot_core::report::SearchStatus;

/// The NAMED_VALUE_INT names of the status, for links through an autopilot.
/// SAR_PHASE: the SARPILOT_PHASE code.
pub const NAMED_PHASE: &str = "SAR_PHASE";
/// SAR_CELLS: SEARCH_STATUS `cells_searched`, the distinct cells looked at in the current
/// sweep (the patrol's until a report the strategy acts on, then the search's since the
/// latest report).
pub const NAMED_CELLS: &str = "SAR_CELLS";
/// SAR_RPT_OK: observer reports accepted since start.
pub const NAMED_ACCEPTED: &str = "SAR_RPT_OK";
/// SAR_RPT_NO: reports and commands rejected since start.
pub const NAMED_REJECTED: &str = "SAR_RPT_NO";
/// SAR_AREA: the search area flown, square metres.
pub const NAMED_AREA: &str = "SAR_AREA";
/// SAR_ACELLS: its cells that can be searched.
pub const NAMED_AREA_CELLS: &str = "SAR_ACELLS";
/// SAR_DET: the id of the detection asked about now (0: none), for ground stations that
/// hear SAR_DETECTION nowhere (the autopilot does not route it).
pub const NAMED_DETECTION: &str = "SAR_DET";
/// SAR_FOUND: survivors confirmed so far.
pub const NAMED_FOUND: &str = "SAR_FOUND";

/// A detection as the ground is told it: placed in WGS84.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundDetection {
    pub id: u32,
    pub lat_e7: i32,
    pub lon_e7: i32,
    pub sigma_m: f32,
    pub class_id: u32,
    pub confidence: f32,
    pub state: DetectionState,
}

impl GroundDetection {
    pub fn to_mavlink(&self) -> SAR_DETECTION_DATA {
        SAR_DETECTION_DATA {
            id: self.id,
            lat: self.lat_e7,
            lon: self.lon_e7,
            uncertainty: self.sigma_m,
            class_id: self.class_id,
            confidence: self.confidence,
            state: match self.state {
                DetectionState::Confirming => SarpilotDetectionState::SARPILOT_DETECTION_CONFIRMING,
                DetectionState::Unconfirmed => {
                    SarpilotDetectionState::SARPILOT_DETECTION_UNCONFIRMED
                }
                DetectionState::Confirmed => SarpilotDetectionState::SARPILOT_DETECTION_CONFIRMED,
                DetectionState::Rejected => SarpilotDetectionState::SARPILOT_DETECTION_REJECTED,
                DetectionState::Queued => SarpilotDetectionState::SARPILOT_DETECTION_QUEUED,
            },
        }
    }
}

/// The status as the ground is told it: the onboard status plus the search area's size,
/// which the iceoryx2 type leaves out (its layout is fixed for the C programs that read it).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GroundStatus {
    pub search: SearchStatus,
    /// The area flown, square metres; 0 until it is known.
    pub area_m2: u32,
    /// Its cells that can be searched; 0 until it is known.
    pub area_cells: u32,
    /// The detection asked about now, told once a second while it is.
    pub detection: Option<GroundDetection>,
    /// Survivors confirmed so far.
    pub survivors: u32,
}

/// The two MAVLink encodings of a [`GroundStatus`].
pub trait StatusMessages {
    fn to_mavlink(&self) -> SEARCH_STATUS_DATA;

    /// The status as common.xml NAMED_VALUE_INT messages (phase code, cells searched,
    /// reports accepted and rejected, the area's size and cells), which autopilots route to
    /// the ground.
    fn named_values(&self) -> [MavMessage; 8];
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

    fn named_values(&self) -> [MavMessage; 8] {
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
            value(NAMED_DETECTION, self.detection.map_or(0, |d| d.id)),
            value(NAMED_FOUND, self.survivors),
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
            ..GroundStatus::default()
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
