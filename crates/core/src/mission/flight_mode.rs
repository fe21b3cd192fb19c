//! The autopilot's flight mode as the mission sees it, whichever autopilot flies.

use serde::Serialize;

/// The flight modes sarpilot cares about, whatever the autopilot calls them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum FlightMode {
    /// PX4 OFFBOARD, ArduPilot GUIDED: following our position targets.
    External,
    /// PX4 AUTO.TAKEOFF (ArduPilot takes off in GUIDED).
    Takeoff,
    /// An autonomous hold: PX4 AUTO.LOITER, ArduPilot BRAKE. (ArduPilot's LOITER takes its
    /// altitude from the throttle stick: with no transmitter it descends, so it is `Manual`.)
    Hold,
    /// A mode flown from the remote: PX4 MANUAL/ALTCTL/POSCTL/ACRO/STABILIZED, ArduPilot
    /// STABILIZE/ACRO/ALT_HOLD/LOITER/POSHOLD and the like. Seen, never commanded.
    Manual,
    /// PX4 AUTO.RTL, ArduPilot RTL.
    Return,
    /// PX4 AUTO.LAND, ArduPilot LAND.
    Land,
    /// Anything else, by its raw `custom_mode`.
    Other(u32),
}
