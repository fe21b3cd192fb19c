//! sarpilot: an on-board search-and-rescue mission daemon.
//!
//! This crate is the daemon and its host: configuration, the iceoryx2 bridge, logging, and
//! the process that drives the mission over the MAVLink links. The layers below it are
//! crates of their own, re-exported here under the names the rest of the project uses:
//! [`sarpilot_core`] (geometry, planners, mission, reports; no I/O), [`sarpilot_mavlink`]
//! (dialect, links, ground handler) and [`sarpilot_sim`] (simulator, simulated autopilot).

// `unsafe` only where iceoryx2's API asks for it: `ipc::Shared`.
#![deny(unsafe_code)]

pub use sarpilot_core::{area, camera, geo, kinematics, mission, planner, report};
pub use sarpilot_mavlink::{clock, dialect, ground, status, vehicle};
pub use sarpilot_sim as sim;
pub use sarpilot_sim::sitl;

pub mod area_file;
pub mod bounds;
pub mod daemon;
pub mod fleet;
#[allow(unsafe_code)]
pub mod ipc;
pub mod logging;
#[cfg(feature = "plot")]
pub mod plot;
