//! The simulated autopilots' own flight-mode numbers, as PX4 (`px4_custom_mode.h`) and
//! ArduCopter (`mode.h`) define them. Kept apart from the daemon's `vehicle::Flavour` on
//! purpose: the simulator must not share the daemon's assumptions about what a mode means.

/// Which autopilot the simulator plays (in a scenario: `px4`, the default, or `ardupilot`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Autopilot {
    #[default]
    #[serde(rename = "px4")]
    Px4,
    #[serde(rename = "ardupilot")]
    ArduCopter,
}

impl Autopilot {
    pub const ALL: [Autopilot; 2] = [Autopilot::Px4, Autopilot::ArduCopter];

    /// The name on the command line (`--flavour`), as the daemon's `[vehicle] flavour` says.
    pub fn name(self) -> &'static str {
        match self {
            Autopilot::Px4 => "px4",
            Autopilot::ArduCopter => "ardupilot",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == name)
    }
}

/// PX4: main mode in bits 16-23 of `custom_mode`, AUTO sub mode in bits 24-31.
pub mod px4 {
    pub const MAIN_MANUAL: u32 = 1;
    pub const MAIN_ALTCTL: u32 = 2;
    pub const MAIN_POSCTL: u32 = 3;
    pub const MAIN_AUTO: u32 = 4;
    pub const MAIN_ACRO: u32 = 5;
    pub const MAIN_OFFBOARD: u32 = 6;
    pub const MAIN_STABILIZED: u32 = 7;
    pub const AUTO_READY: u32 = 1;
    pub const AUTO_TAKEOFF: u32 = 2;
    pub const AUTO_LOITER: u32 = 3;
    pub const AUTO_MISSION: u32 = 4;
    pub const AUTO_RTL: u32 = 5;
    pub const AUTO_LAND: u32 = 6;

    pub const fn custom_mode(main: u32, sub: u32) -> u32 {
        (main << 16) | (sub << 24)
    }

    pub const fn main_of(custom_mode: u32) -> u32 {
        (custom_mode >> 16) & 0xff
    }

    pub const fn sub_of(custom_mode: u32) -> u32 {
        (custom_mode >> 24) & 0xff
    }
}

/// ArduCopter's mode numbers (`custom_mode` is the number itself).
pub mod copter {
    pub const STABILIZE: u32 = 0;
    pub const ACRO: u32 = 1;
    pub const ALT_HOLD: u32 = 2;
    pub const AUTO: u32 = 3;
    pub const GUIDED: u32 = 4;
    pub const LOITER: u32 = 5;
    pub const RTL: u32 = 6;
    pub const LAND: u32 = 9;
    pub const POSHOLD: u32 = 16;
    pub const BRAKE: u32 = 17;
    pub const SMART_RTL: u32 = 21;
}

/// What a mode makes the simulated copter do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeBehaviour {
    /// OFFBOARD / GUIDED: fly the companion's position targets.
    FollowTargets,
    /// AUTO.TAKEOFF.
    TakeOff,
    /// AUTO.LOITER / BRAKE: hold the current position, autonomously.
    Hold,
    /// A mode flown by the sticks (POSCTL, LOITER, ALT_HOLD, STABILIZE ...): with the sticks
    /// centred it holds; with no transmitter the throttle reads low and it descends.
    Pilot,
    Return,
    Land,
}

impl Autopilot {
    /// The mode a freshly booted autopilot reports.
    pub fn boot_mode(self) -> u32 {
        match self {
            Autopilot::Px4 => px4::custom_mode(px4::MAIN_AUTO, px4::AUTO_LOITER),
            Autopilot::ArduCopter => copter::STABILIZE,
        }
    }

    pub fn behaviour(self, custom_mode: u32) -> Option<ModeBehaviour> {
        use ModeBehaviour::*;
        match self {
            Autopilot::Px4 => match (px4::main_of(custom_mode), px4::sub_of(custom_mode)) {
                (px4::MAIN_OFFBOARD, _) => Some(FollowTargets),
                (px4::MAIN_AUTO, px4::AUTO_TAKEOFF) => Some(TakeOff),
                (px4::MAIN_AUTO, px4::AUTO_LOITER | px4::AUTO_READY) => Some(Hold),
                (px4::MAIN_AUTO, px4::AUTO_RTL) => Some(Return),
                (px4::MAIN_AUTO, px4::AUTO_LAND) => Some(Land),
                (
                    px4::MAIN_MANUAL
                    | px4::MAIN_ALTCTL
                    | px4::MAIN_POSCTL
                    | px4::MAIN_ACRO
                    | px4::MAIN_STABILIZED,
                    _,
                ) => Some(Pilot),
                _ => None,
            },
            Autopilot::ArduCopter => match custom_mode {
                copter::GUIDED => Some(FollowTargets),
                copter::BRAKE => Some(Hold),
                copter::RTL | copter::SMART_RTL => Some(Return),
                copter::LAND => Some(Land),
                copter::STABILIZE
                | copter::ACRO
                | copter::ALT_HOLD
                | copter::LOITER
                | copter::POSHOLD => Some(Pilot),
                _ => None,
            },
        }
    }

    /// The custom_mode a MAV_CMD_DO_SET_MODE asks for (param2 main mode or mode number,
    /// param3 PX4's sub mode).
    pub fn mode_from_set_mode(self, param2: f32, param3: f32) -> u32 {
        match self {
            Autopilot::Px4 => px4::custom_mode(param2 as u32 & 0xff, param3 as u32 & 0xff),
            Autopilot::ArduCopter => param2 as u32,
        }
    }

    pub fn mode_for(self, behaviour: ModeBehaviour) -> u32 {
        use ModeBehaviour::*;
        match (self, behaviour) {
            (Autopilot::Px4, FollowTargets) => px4::custom_mode(px4::MAIN_OFFBOARD, 0),
            (Autopilot::Px4, TakeOff) => px4::custom_mode(px4::MAIN_AUTO, px4::AUTO_TAKEOFF),
            (Autopilot::Px4, Hold) => px4::custom_mode(px4::MAIN_AUTO, px4::AUTO_LOITER),
            (Autopilot::Px4, Pilot) => px4::custom_mode(px4::MAIN_POSCTL, 0),
            (Autopilot::Px4, Return) => px4::custom_mode(px4::MAIN_AUTO, px4::AUTO_RTL),
            (Autopilot::Px4, Land) => px4::custom_mode(px4::MAIN_AUTO, px4::AUTO_LAND),
            (Autopilot::ArduCopter, FollowTargets | TakeOff) => copter::GUIDED,
            (Autopilot::ArduCopter, Hold) => copter::BRAKE,
            (Autopilot::ArduCopter, Pilot) => copter::LOITER,
            (Autopilot::ArduCopter, Return) => copter::RTL,
            (Autopilot::ArduCopter, Land) => copter::LAND,
        }
    }

    pub fn mav_autopilot(self) -> sarpilot_mavlink::dialect::MavAutopilot {
        match self {
            Autopilot::Px4 => sarpilot_mavlink::dialect::MavAutopilot::MAV_AUTOPILOT_PX4,
            Autopilot::ArduCopter => {
                sarpilot_mavlink::dialect::MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
            }
        }
    }

    /// Whether this autopilot knows a message id (its CRC extra): a message it does not know
    /// is not routed between its ports. Both know common.xml (PX4 is built with its
    /// development set on top of it, ArduPilot with ardupilotmega.xml), and neither knows
    /// sarpilot's own messages. Of the frames the simulated ports carry (sarpilot's dialect,
    /// common.xml and our own), that is all that tells them apart, so the autopilot's wider
    /// sets are not compiled in.
    pub fn knows_message(self, id: u32) -> bool {
        use mavlink::Message;
        sarpilot_mavlink::dialect::MavMessage::default_message_from_id(id).is_some()
            && !sarpilot_mavlink::dialect::OWN_MESSAGE_IDS.contains(&id)
    }
}

/// MAV_COMP_ID_AUTOPILOT1, the component id both autopilots speak as.
const AUTOPILOT_COMPONENT: u8 = 1;

impl Autopilot {
    /// Whether a frame from the ground station's port is routed on to the companion, by its
    /// sender's ids. ArduPilot takes a frame with its own system and component id for its
    /// own, looped back by a miswired port, and keeps it (`MAVLink_routing.cpp`); PX4's
    /// forwarding does not look at the sender.
    pub fn routes_sender(self, system: u8, component: u8, own_system: u8) -> bool {
        match self {
            Autopilot::Px4 => true,
            Autopilot::ArduCopter => !(system == own_system && component == AUTOPILOT_COMPONENT),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ardupilot_keeps_frames_that_claim_its_own_ids() {
        assert!(!Autopilot::ArduCopter.routes_sender(1, 1, 1));
        assert!(Autopilot::ArduCopter.routes_sender(255, 190, 1));
        assert!(Autopilot::ArduCopter.routes_sender(1, 191, 1));
        assert!(Autopilot::Px4.routes_sender(1, 1, 1));
    }

    #[test]
    fn neither_autopilot_knows_the_sarpilot_dialect() {
        for autopilot in [Autopilot::Px4, Autopilot::ArduCopter] {
            assert!(autopilot.knows_message(76), "COMMAND_LONG");
            assert!(autopilot.knows_message(75), "COMMAND_INT");
            assert!(!autopilot.knows_message(42500), "OBSERVER_REPORT");
            assert!(!autopilot.knows_message(42501), "SEARCH_STATUS");
        }
    }

    #[test]
    fn ardupilot_loiter_is_flown_by_the_sticks_and_brake_is_autonomous() {
        let ap = Autopilot::ArduCopter;
        assert_eq!(ap.behaviour(copter::LOITER), Some(ModeBehaviour::Pilot));
        assert_eq!(ap.behaviour(copter::BRAKE), Some(ModeBehaviour::Hold));
        let px4 = Autopilot::Px4;
        let loiter = px4::custom_mode(px4::MAIN_AUTO, px4::AUTO_LOITER);
        assert_eq!(px4.behaviour(loiter), Some(ModeBehaviour::Hold));
        assert_eq!(px4.mode_from_set_mode(4.0, 3.0), loiter);
    }
}
