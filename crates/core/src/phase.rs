//! The mission's phase: where it is, as SARPILOT_PHASE tells the ground. Its own module, because
//! the fleet's statuses carry it as well as the mission.

use serde::{Deserialize, Serialize};
use std::fmt;

/// Where the mission is. The discriminants are the SARPILOT_PHASE values of
/// `mavlink/sarpilot.xml`, which local tools read in [`SearchStatus`](crate::report::SearchStatus)
/// (the MAVLink crate's tests hold the two to each other).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[repr(u8)]
pub enum Phase {
    WaitingForVehicle = 0,
    Preflight = 1,
    TakingOff = 2,
    Patrol = 3,
    Dash = 4,
    Search = 5,
    Found = 6,
    /// The autopilot link is down: setpoints stopped, the autopilot's own failsafe acts.
    LinkLost = 7,
    Returning = 8,
    /// The autopilot refused or ignored RETURN_TO_LAUNCH: flying home by setpoints.
    ReturningBySetpoints = 9,
    Landing = 10,
    Landed = 11,
    /// The pilot or the autopilot's own logic took the vehicle out of our mode: nothing is
    /// commanded that would fight it; the search resumes when control is given back.
    TakenOver = 12,
    /// A detection: over its estimated point at the confirmation altitude, waiting for the
    /// operator's confirm or reject.
    Confirming = 13,
}

impl Phase {
    pub const ALL: [Phase; 14] = [
        Phase::WaitingForVehicle,
        Phase::Preflight,
        Phase::TakingOff,
        Phase::Patrol,
        Phase::Dash,
        Phase::Search,
        Phase::Found,
        Phase::LinkLost,
        Phase::Returning,
        Phase::ReturningBySetpoints,
        Phase::Landing,
        Phase::Landed,
        Phase::TakenOver,
        Phase::Confirming,
    ];

    /// The SARPILOT_PHASE value.
    pub fn code(self) -> u8 {
        self as u8
    }

    pub fn name(self) -> &'static str {
        match self {
            Phase::WaitingForVehicle => "waiting-for-vehicle",
            Phase::Preflight => "preflight",
            Phase::TakingOff => "taking-off",
            Phase::Patrol => "patrol",
            Phase::Dash => "dash",
            Phase::Search => "search",
            Phase::Found => "found",
            Phase::TakenOver => "taken-over",
            Phase::LinkLost => "link-lost",
            Phase::Returning => "returning",
            Phase::ReturningBySetpoints => "returning-by-setpoints",
            Phase::Landing => "landing",
            Phase::Landed => "landed",
            Phase::Confirming => "confirming",
        }
    }

    /// Flying the search under our control.
    pub fn is_searching(self) -> bool {
        matches!(
            self,
            Phase::Patrol | Phase::Dash | Phase::Search | Phase::Found | Phase::Confirming
        )
    }
}

impl fmt::Display for Phase {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
