//! MAVLink 2 links over UDP, TCP or serial, on tokio: to the flight controller, and to the
//! ground radio (the same link type, with signing).

pub mod companion_loss;
mod control;
pub mod fence;
mod flavour;
mod frame;
mod link;
pub mod parameters;
pub mod return_parameters;
mod setpoint;
mod signing;
mod state;
pub mod takeoff;
pub mod telemetry;
pub mod transport;

pub use control::{Flight, FlightError, command};
pub use fence::{Fence, FenceConfig, FenceError, FenceWatcher, read_fence, read_fence_with};
pub use flavour::{Flavour, FlightMode};
pub use frame::Frame;
pub use link::{
    CommandError, LinkClock, LinkConfig, LinkStatus, PeerChoice, VehicleLink, monotonic_clock,
};
pub use setpoint::{Setpoint, SetpointStreamer};
pub use signing::{KeyError, Signing, load_key};
pub use state::{GlobalPosition, LandedState, LocalNed, Stamped, VehicleState};
pub use takeoff::{
    CLIMB_DONE_FRACTION, CLIMB_DONE_WITHIN_M, PX4_OFFBOARD_PRESTREAM, TakeOff, climb_done_m,
};

/// The message set spoken on the vehicle link: common.xml and the sarpilot messages, so
/// ground messages the autopilot routes to us are understood.
pub type Message = crate::dialect::MavMessage;

/// MAV_COMP_ID_AUTOPILOT1: the component every autopilot answers as.
pub const AUTOPILOT_COMPONENT_ID: u8 = 1;
/// MAV_COMP_ID_ONBOARD_COMPUTER: the component sarpilot speaks as.
pub const ONBOARD_COMPONENT_ID: u8 = 191;
