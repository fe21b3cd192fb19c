//! sarpilot's integration tests, one binary: it links once, and its tests (most of which
//! wait on sockets, processes and simulated flights, not on the CPU) run side by side
//! instead of one test binary after another.

// Helpers some modules use and others do not.
#[allow(dead_code)]
mod common;

mod ardupilot_script;
mod area_e2e;
mod camera_e2e;
mod config_cli;
mod daemon_e2e;
mod demo_cli;
mod detection_cli;
mod detection_config;
mod detection_e2e;
mod detector_e2e;
mod fence;
mod fleet_cli;
mod fleet_detection_e2e;
mod fleet_e2e;
mod fleet_router;
mod fleet_sim;
mod hostile_ground;
mod mavproxy_module;
mod plan_cli;
mod pymavlink_interop;
mod real_autopilot;
mod reports_e2e;
mod setpoint_stream;
mod sim;
mod sim_cli;
mod vehicle_link;
