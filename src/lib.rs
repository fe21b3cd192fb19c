//! sarpilot: an on-board search-and-rescue mission daemon.
//!
//! The planners are pure and shared by the daemon, the simulator and the tests.

pub mod daemon;
pub mod dialect;
pub mod geo;
pub mod ground;
pub mod ipc;
pub mod kinematics;
pub mod logging;
pub mod mission;
pub mod planner;
#[cfg(feature = "plot")]
pub mod plot;
pub mod report;
pub mod sim;
pub mod sitl;
pub mod vehicle;
