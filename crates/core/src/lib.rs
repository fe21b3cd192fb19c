//! sarpilot's core: geometry, kinematics, the planners, the mission executive and the
//! observer reports with their checks. Pure and sans-IO: no async runtime, no MAVLink, no
//! IPC, no command line; the daemon, the simulator and the tests drive it.

#![forbid(unsafe_code)]

pub mod area;
pub mod camera;
pub mod fleet;
pub mod geo;
pub mod kinematics;
pub mod mission;
pub mod phase;
pub mod planner;
pub mod report;
pub mod return_profile;
