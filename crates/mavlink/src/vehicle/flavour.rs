//! Autopilot flavours: how PX4 and ArduPilot copter encode flight modes in `custom_mode`.

use crate::dialect::MavAutopilot;
pub use sarpilot_core::mission::FlightMode;
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Flavour {
    Px4,
    ArduPilot,
}

/// PX4 main modes (custom_mode bits 16-23) and AUTO sub-modes (bits 24-31).
mod px4 {
    pub const MAIN_MANUAL: u32 = 1;
    pub const MAIN_ALTCTL: u32 = 2;
    pub const MAIN_POSCTL: u32 = 3;
    pub const MAIN_AUTO: u32 = 4;
    pub const MAIN_ACRO: u32 = 5;
    pub const MAIN_STABILIZED: u32 = 7;
    pub const MAIN_RATTITUDE: u32 = 8;
    pub const MAIN_OFFBOARD: u32 = 6;
    pub const AUTO_TAKEOFF: u32 = 2;
    pub const AUTO_LOITER: u32 = 3;
    pub const AUTO_RTL: u32 = 5;
    pub const AUTO_LAND: u32 = 6;
}

/// ArduCopter mode numbers (custom_mode).
mod copter {
    pub const STABILIZE: u32 = 0;
    pub const ACRO: u32 = 1;
    pub const ALT_HOLD: u32 = 2;
    pub const GUIDED: u32 = 4;
    pub const LOITER: u32 = 5;
    pub const RTL: u32 = 6;
    pub const LAND: u32 = 9;
    pub const DRIFT: u32 = 11;
    pub const SPORT: u32 = 13;
    pub const POSHOLD: u32 = 16;
    pub const BRAKE: u32 = 17;
    pub const SMART_RTL: u32 = 21;
    pub const FLOWHOLD: u32 = 22;
}

impl Flavour {
    pub fn from_autopilot(autopilot: MavAutopilot) -> Option<Self> {
        match autopilot {
            MavAutopilot::MAV_AUTOPILOT_PX4 => Some(Flavour::Px4),
            MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => Some(Flavour::ArduPilot),
            _ => None,
        }
    }

    pub fn autopilot(self) -> MavAutopilot {
        match self {
            Flavour::Px4 => MavAutopilot::MAV_AUTOPILOT_PX4,
            Flavour::ArduPilot => MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        }
    }

    pub fn custom_mode(self, mode: FlightMode) -> u32 {
        let px4 = |main: u32, sub: u32| (main << 16) | (sub << 24);
        match (self, mode) {
            (_, FlightMode::Other(raw)) => raw,
            (Flavour::Px4, FlightMode::External) => px4(px4::MAIN_OFFBOARD, 0),
            (Flavour::Px4, FlightMode::Takeoff) => px4(px4::MAIN_AUTO, px4::AUTO_TAKEOFF),
            (Flavour::Px4, FlightMode::Hold) => px4(px4::MAIN_AUTO, px4::AUTO_LOITER),
            (Flavour::Px4, FlightMode::Return) => px4(px4::MAIN_AUTO, px4::AUTO_RTL),
            (Flavour::Px4, FlightMode::Land) => px4(px4::MAIN_AUTO, px4::AUTO_LAND),
            (Flavour::Px4, FlightMode::Manual) => px4(px4::MAIN_POSCTL, 0),
            (Flavour::ArduPilot, FlightMode::External | FlightMode::Takeoff) => copter::GUIDED,
            (Flavour::ArduPilot, FlightMode::Hold) => copter::BRAKE,
            (Flavour::ArduPilot, FlightMode::Manual) => copter::LOITER,
            (Flavour::ArduPilot, FlightMode::Return) => copter::RTL,
            (Flavour::ArduPilot, FlightMode::Land) => copter::LAND,
        }
    }

    pub fn mode_of(self, custom_mode: u32) -> FlightMode {
        match self {
            Flavour::Px4 => {
                let main = (custom_mode >> 16) & 0xff;
                let sub = (custom_mode >> 24) & 0xff;
                match (main, sub) {
                    (px4::MAIN_OFFBOARD, _) => FlightMode::External,
                    (px4::MAIN_AUTO, px4::AUTO_TAKEOFF) => FlightMode::Takeoff,
                    (px4::MAIN_AUTO, px4::AUTO_LOITER) => FlightMode::Hold,
                    (px4::MAIN_AUTO, px4::AUTO_RTL) => FlightMode::Return,
                    (px4::MAIN_AUTO, px4::AUTO_LAND) => FlightMode::Land,
                    (
                        px4::MAIN_MANUAL
                        | px4::MAIN_ALTCTL
                        | px4::MAIN_POSCTL
                        | px4::MAIN_ACRO
                        | px4::MAIN_STABILIZED
                        | px4::MAIN_RATTITUDE,
                        _,
                    ) => FlightMode::Manual,
                    _ => FlightMode::Other(custom_mode),
                }
            }
            Flavour::ArduPilot => match custom_mode {
                copter::GUIDED => FlightMode::External,
                copter::BRAKE => FlightMode::Hold,
                copter::STABILIZE
                | copter::ACRO
                | copter::ALT_HOLD
                | copter::LOITER
                | copter::DRIFT
                | copter::SPORT
                | copter::POSHOLD
                | copter::FLOWHOLD => FlightMode::Manual,
                copter::RTL | copter::SMART_RTL => FlightMode::Return,
                copter::LAND => FlightMode::Land,
                other => FlightMode::Other(other),
            },
        }
    }

    /// MAV_CMD_DO_SET_MODE parameters 2 and 3 for a mode.
    pub fn set_mode_params(self, mode: FlightMode) -> (f32, f32) {
        let custom = self.custom_mode(mode);
        match self {
            Flavour::Px4 => (
                ((custom >> 16) & 0xff) as f32,
                ((custom >> 24) & 0xff) as f32,
            ),
            Flavour::ArduPilot => (custom as f32, 0.0),
        }
    }

    /// The mode number a DO_SET_MODE with these parameters asks for.
    pub fn custom_mode_from_params(self, param2: f32, param3: f32) -> u32 {
        match self {
            Flavour::Px4 => ((param2 as u32 & 0xff) << 16) | ((param3 as u32 & 0xff) << 24),
            Flavour::ArduPilot => param2 as u32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_modes_use_the_main_and_sub_mode_bytes() {
        assert_eq!(Flavour::Px4.custom_mode(FlightMode::External), 6 << 16);
        assert_eq!(
            Flavour::Px4.custom_mode(FlightMode::Return),
            (4 << 16) | (5 << 24)
        );
        assert_eq!(Flavour::Px4.set_mode_params(FlightMode::Land), (4.0, 6.0));
    }

    #[test]
    fn ardupilot_copter_mode_numbers() {
        assert_eq!(Flavour::ArduPilot.custom_mode(FlightMode::External), 4);
        assert_eq!(Flavour::ArduPilot.custom_mode(FlightMode::Return), 6);
        assert_eq!(Flavour::ArduPilot.mode_of(17), FlightMode::Hold);
    }

    #[test]
    fn the_hold_we_command_is_autonomous_and_stick_modes_are_manual() {
        // ArduPilot LOITER hands altitude to the throttle stick: our hold is BRAKE.
        assert_eq!(Flavour::ArduPilot.custom_mode(FlightMode::Hold), 17);
        assert_eq!(Flavour::ArduPilot.mode_of(5), FlightMode::Manual);
        assert_eq!(Flavour::ArduPilot.mode_of(0), FlightMode::Manual);
        assert_eq!(Flavour::Px4.mode_of(3 << 16), FlightMode::Manual);
        assert_eq!(
            Flavour::Px4.custom_mode(FlightMode::Hold),
            (4 << 16) | (3 << 24)
        );
    }

    #[test]
    fn modes_round_trip_through_custom_mode_and_set_mode_params() {
        for flavour in [Flavour::Px4, Flavour::ArduPilot] {
            for mode in [
                FlightMode::External,
                FlightMode::Hold,
                FlightMode::Return,
                FlightMode::Land,
            ] {
                assert_eq!(flavour.mode_of(flavour.custom_mode(mode)), mode);
                let (p2, p3) = flavour.set_mode_params(mode);
                assert_eq!(
                    flavour.custom_mode_from_params(p2, p3),
                    flavour.custom_mode(mode)
                );
            }
        }
    }
}
