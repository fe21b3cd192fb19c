//! sarpilot on MAVLink: the dialect, the links to the flight controller and the ground radio
//! (transport, signing, telemetry, setpoints, commands), the ground message handler, and the
//! MAVLink encoding of the mission's status.

#![forbid(unsafe_code)]

pub mod clock;
pub mod dialect;
pub mod ground;
pub mod status;
pub mod vehicle;
