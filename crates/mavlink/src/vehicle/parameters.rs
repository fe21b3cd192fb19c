//! The autopilot parameters sarpilot relies on and does not set itself: what the user sets on
//! the flight controller before flying, and why. `check-config` prints them; the README has
//! the same list.

use super::Flavour;

/// One parameter: its name, the value or range wanted, and why.
#[derive(Debug, Clone, Copy)]
pub struct Parameter {
    pub name: &'static str,
    pub value: &'static str,
    pub why: &'static str,
}

const PX4: &[Parameter] = &[
    Parameter {
        name: "MAV_n_MODE / MAV_n_RATE",
        value: "Onboard, at least 20000 B/s on the companion's port",
        why: "the companion link carries 20 Hz setpoints and the telemetry sarpilot asks for",
    },
    Parameter {
        name: "MAV_n_FORWARD",
        value: "1 on the companion's and the telemetry radio's ports",
        why: "routes the ground station's COMMAND_INT reports and operator commands to sarpilot",
    },
    Parameter {
        name: "COM_OF_LOSS_T",
        value: "1 s (the default) or a little more",
        why: "how long PX4 waits after sarpilot's setpoints stop (daemon dead, link lost)",
    },
    Parameter {
        name: "COM_OBL_RC_ACT",
        value: "Return",
        why: "what PX4 does then: the only failsafe if the daemon dies in flight",
    },
    Parameter {
        name: "RTL_RETURN_ALT, MPC_XY_CRUISE",
        value: "RTL_RETURN_ALT above the search altitude (a fleet: set to each drone's layer)",
        why: "PX4's RTL flies sarpilot's return; sarpilot reads these to time it",
    },
    Parameter {
        name: "GF_MAX_VER_DIST / MIS_TAKEOFF_ALT",
        value: "above [search] altitude_m",
        why: "a lower cap stops the climb; sarpilot then searches at the height reached",
    },
];

const ARDUPILOT: &[Parameter] = &[
    Parameter {
        name: "SERIALn_PROTOCOL / SERIALn_BAUD",
        value: "2 (MAVLink 2), 921 on the companion's port",
        why: "sarpilot speaks MAVLink 2 only",
    },
    Parameter {
        name: "SRn_* / MAVn_* stream rates",
        value: "any (0 by default)",
        why: "sarpilot asks for each message with SET_MESSAGE_INTERVAL, and again after a reboot",
    },
    Parameter {
        name: "FLTMODEn",
        value: "one switch position GUIDED (4)",
        why: "the pilot takes over with another mode and gives control back with GUIDED",
    },
    Parameter {
        name: "RTL_ALT, RTL_SPEED, LAND_SPEED",
        value: "RTL_ALT above the search altitude (a fleet: set to each drone's layer)",
        why: "sarpilot's return is ArduPilot's RTL; sarpilot reads these to time it",
    },
    Parameter {
        name: "SCR_ENABLE",
        value: "1, with sarpilot_companion_loss.lua in APM/scripts (SARC_TIMEOUT 5 s)",
        why: "a GUIDED position target has no timeout: the script returns the copter if the \
              daemon's heartbeat stops",
    },
];

/// What to set on this autopilot.
pub fn required(flavour: Flavour) -> &'static [Parameter] {
    match flavour {
        Flavour::Px4 => PX4,
        Flavour::ArduPilot => ARDUPILOT,
    }
}
