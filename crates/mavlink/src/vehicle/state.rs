//! The vehicle's state as telemetry tells it: one snapshot, each field with its age.

use super::Message;
use super::flavour::{Flavour, FlightMode};
use crate::dialect::{GpsFixType, MavLandedState, MavModeFlag, MavSysStatusSensor};
use serde::Serialize;
use std::collections::BTreeMap;

/// EXTENDED_SYS_STATE older than this (seconds on the link's clock) no longer says whether
/// the vehicle flies.
const LANDED_STATE_FRESH_S: f64 = 3.0;
/// Above this height over home an armed vehicle is taken to be flying.
const AIRBORNE_HEIGHT_M: f64 = 1.0;

/// Position and velocity in the autopilot's local NED frame (x north, y east, z down).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct LocalNed {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub vx: f32,
    pub vy: f32,
    pub vz: f32,
}

/// A WGS84 position: degrees and metres above mean sea level.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct GlobalPosition {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
    pub relative_alt_m: f64,
}

impl GlobalPosition {
    /// From MAVLink's integers: degrees x 1e7, millimetres.
    pub fn from_mavlink(lat_e7: i32, lon_e7: i32, alt_mm: i32, relative_alt_mm: i32) -> Self {
        Self {
            lat_deg: f64::from(lat_e7) * 1e-7,
            lon_deg: f64::from(lon_e7) * 1e-7,
            alt_m: f64::from(alt_mm) * 1e-3,
            relative_alt_m: f64::from(relative_alt_mm) * 1e-3,
        }
    }
}

/// A value and when it arrived, in seconds on the link's clock (the mission's clock in the
/// daemon, so a simulated vehicle's time at any speed-up).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stamped<T> {
    pub value: T,
    #[serde(skip)]
    pub at: f64,
}

/// `value` as received at `at`.
fn stamp<T>(at: f64, value: T) -> Option<Stamped<T>> {
    Some(Stamped { value, at })
}

impl<T> Stamped<T> {
    /// Seconds since it arrived, at `now` on the same clock.
    pub fn age_s(&self, now: f64) -> f64 {
        (now - self.at).max(0.0)
    }
}

#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct VehicleState {
    /// The autopilot's system id, once its heartbeat was heard.
    pub system_id: Option<u8>,
    pub flavour: Option<Flavour>,
    pub armed: bool,
    pub mode: Option<FlightMode>,
    pub custom_mode: u32,
    pub last_heartbeat: Option<Stamped<()>>,
    /// Any message from the autopilot.
    pub last_heard: Option<Stamped<()>>,
    pub local: Option<Stamped<LocalNed>>,
    pub global: Option<Stamped<GlobalPosition>>,
    pub home: Option<Stamped<GlobalPosition>>,
    /// Home in the local frame (NED metres), from HOME_POSITION.
    pub home_local: Option<Stamped<[f32; 3]>>,
    /// Battery remaining, percent (SYS_STATUS / BATTERY_STATUS), and voltage.
    pub battery_percent: Option<Stamped<f32>>,
    pub battery_voltage: Option<Stamped<f32>>,
    pub landed: Option<Stamped<LandedState>>,
    pub gps_fix: Option<Stamped<u8>>,
    /// The autopilot's own pre-arm checks pass (SYS_STATUS), see [`prearm_ok`].
    pub prearm_ok: Option<Stamped<bool>>,
    pub status_text: Option<Stamped<String>>,
    /// The latest STATUSTEXT telling of a failsafe of the autopilot's own.
    pub failsafe_notice: Option<Stamped<String>>,
    /// The latest mode command to the autopilot from another system (a ground station): one
    /// seen on the link (a SET_MODE or a broadcast command the autopilot forwards, a shared
    /// network), or the autopilot's acknowledgement of one. That system's id.
    pub foreign_mode_command: Option<Stamped<u8>>,
    /// This side's own ids on the link, whose commands are not another system's; `None`:
    /// the autopilot's system id and [`super::ONBOARD_COMPONENT_ID`].
    #[serde(skip)]
    pub companion: Option<(u8, u8)>,
    /// When each message id last came from the autopilot (the link's clock).
    #[serde(skip)]
    pub seen: BTreeMap<u32, f64>,
    /// The autopilot's latest `time_boot_ms`.
    pub boot_ms: Option<u32>,
    /// Reboots seen on this link (`time_boot_ms` went back).
    pub reboots: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum LandedState {
    Unknown,
    OnGround,
    InAir,
    TakingOff,
    Landing,
}

impl VehicleState {
    /// The mission's frame, once the autopilot has told us home (on WGS84 and in its local
    /// frame).
    pub fn mission_frame(&self) -> Option<sarpilot_core::geo::MissionFrame> {
        let home = self.home?.value;
        let [n, e, d] = self.home_local?.value;
        Some(sarpilot_core::geo::MissionFrame::from_home_position(
            sarpilot_core::geo::LatLon {
                lat_deg: home.lat_deg,
                lon_deg: home.lon_deg,
            },
            [f64::from(n), f64::from(e), f64::from(d)],
        ))
    }

    /// Where the vehicle is in the mission's frame, and its altitude above home.
    pub fn mission_position(&self) -> Option<(sarpilot_core::geo::Vec2, f64)> {
        let frame = self.mission_frame()?;
        let l = self.local?.value;
        Some(frame.local_to_mission(f64::from(l.x), f64::from(l.y), f64::from(l.z)))
    }

    /// Whether `(system, component)` is the autopilot this state follows. The first autopilot
    /// heartbeat (component 1) picks it; everything else is another system's business.
    pub fn is_autopilot(&self, system: u8, component: u8) -> bool {
        self.system_id == Some(system) && component == super::AUTOPILOT_COMPONENT_ID
    }

    /// Folds one message from `(system, component)` into the snapshot. Returns whether the
    /// message came from the autopilot.
    pub fn apply(&mut self, system: u8, component: u8, message: &Message, now: f64) -> bool {
        if let Message::HEARTBEAT(hb) = message
            && self.system_id.is_none()
            && component == super::AUTOPILOT_COMPONENT_ID
            && let Some(flavour) = Flavour::from_autopilot(hb.autopilot)
        {
            self.system_id = Some(system);
            self.flavour = Some(flavour);
        }
        if !self.is_autopilot(system, component) {
            if let Some(autopilot) = self.system_id
                && (system, component) != self.companion_ids(autopilot)
                && mode_command_target(message).is_some_and(|t| t == autopilot || t == 0)
            {
                self.foreign_mode_command = stamp(now, system);
            }
            return false;
        }
        self.last_heard = stamp(now, ());
        self.seen.insert(mavlink::Message::message_id(message), now);
        if let Some(boot_ms) = boot_time_ms(message) {
            // A clock that goes back by more than a reordered datagram could explain.
            if self
                .boot_ms
                .is_some_and(|last| boot_ms.saturating_add(2_000) < last)
            {
                self.reboots += 1;
            }
            self.boot_ms = Some(boot_ms);
        }
        match message {
            Message::HEARTBEAT(hb) => {
                self.last_heartbeat = stamp(now, ());
                self.armed = hb
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                self.custom_mode = hb.custom_mode;
                self.mode = self.flavour.map(|f| f.mode_of(hb.custom_mode));
            }
            Message::LOCAL_POSITION_NED(p) => {
                self.local = Some(Stamped {
                    value: LocalNed {
                        x: p.x,
                        y: p.y,
                        z: p.z,
                        vx: p.vx,
                        vy: p.vy,
                        vz: p.vz,
                    },
                    at: now,
                });
            }
            Message::GLOBAL_POSITION_INT(p) => {
                let position = GlobalPosition::from_mavlink(p.lat, p.lon, p.alt, p.relative_alt);
                self.global = stamp(now, position);
            }
            Message::HOME_POSITION(h) => {
                let home = GlobalPosition::from_mavlink(h.latitude, h.longitude, h.altitude, 0);
                self.home = stamp(now, home);
                self.home_local = stamp(now, [h.x, h.y, h.z]);
            }
            Message::SYS_STATUS(s) => {
                if s.battery_remaining >= 0 {
                    self.battery_percent = stamp(now, f32::from(s.battery_remaining));
                }
                if s.voltage_battery != u16::MAX {
                    self.battery_voltage = stamp(now, f32::from(s.voltage_battery) / 1000.0);
                }
                self.prearm_ok = stamp(
                    now,
                    prearm_ok(
                        s.onboard_control_sensors_present,
                        s.onboard_control_sensors_enabled,
                        s.onboard_control_sensors_health,
                    ),
                );
            }
            Message::BATTERY_STATUS(b) if b.battery_remaining >= 0 => {
                self.battery_percent = stamp(now, f32::from(b.battery_remaining));
            }
            Message::EXTENDED_SYS_STATE(e) => {
                self.landed = stamp(
                    now,
                    match e.landed_state {
                        MavLandedState::MAV_LANDED_STATE_ON_GROUND => LandedState::OnGround,
                        MavLandedState::MAV_LANDED_STATE_IN_AIR => LandedState::InAir,
                        MavLandedState::MAV_LANDED_STATE_TAKEOFF => LandedState::TakingOff,
                        MavLandedState::MAV_LANDED_STATE_LANDING => LandedState::Landing,
                        _ => LandedState::Unknown,
                    },
                );
            }
            Message::GPS_RAW_INT(g) => {
                self.gps_fix = stamp(now, g.fix_type as u8);
            }
            Message::STATUSTEXT(t) => {
                let text = t
                    .text
                    .to_str()
                    .unwrap_or("")
                    .trim_end_matches('\0')
                    .to_string();
                if is_failsafe_notice(&text) {
                    self.failsafe_notice = stamp(now, text.clone());
                }
                self.status_text = stamp(now, text);
            }
            Message::COMMAND_ACK(ack)
                if ack.result == crate::dialect::MavResult::MAV_RESULT_ACCEPTED
                    && changes_mode(ack.command)
                    && (ack.target_system, ack.target_component) != self.companion_ids(system) =>
            {
                self.foreign_mode_command = stamp(now, ack.target_system);
            }
            _ => {}
        }
        true
    }

    /// A 3D GPS fix or better.
    pub fn has_3d_fix(&self) -> bool {
        self.gps_fix
            .is_some_and(|f| f.value >= GpsFixType::GPS_FIX_TYPE_3D_FIX as u8)
    }

    /// This side's ids, with the autopilot on `autopilot`.
    fn companion_ids(&self, autopilot: u8) -> (u8, u8) {
        self.companion
            .unwrap_or((autopilot, super::ONBOARD_COMPONENT_ID))
    }

    /// Whether the vehicle flies: EXTENDED_SYS_STATE while it comes, otherwise inferred
    /// (ArduPilot sends it only when asked, older firmware never): disarmed is on the ground,
    /// armed and more than a metre above home is in the air, anything else is unknown.
    pub fn landed_state(&self, now: f64) -> LandedState {
        if let Some(landed) = self.landed
            && landed.age_s(now) <= LANDED_STATE_FRESH_S
        {
            return landed.value;
        }
        if self.last_heartbeat.is_none() {
            return LandedState::Unknown;
        }
        if !self.armed {
            return LandedState::OnGround;
        }
        match self.height_above_home_m() {
            Some(h) if h > AIRBORNE_HEIGHT_M => LandedState::InAir,
            _ => LandedState::Unknown,
        }
    }

    /// Height above home: from the local frame and home's place in it, else
    /// GLOBAL_POSITION_INT's relative altitude, else height over the EKF origin (set where
    /// the vehicle booted).
    pub fn height_above_home_m(&self) -> Option<f64> {
        match (self.local, self.home_local) {
            (Some(l), Some(h)) => Some(f64::from(h.value[2]) - f64::from(l.value.z)),
            _ => self
                .global
                .map(|g| g.value.relative_alt_m)
                .or_else(|| self.local.map(|l| -f64::from(l.value.z))),
        }
    }

    pub fn in_air_at(&self, now: f64) -> bool {
        matches!(
            self.landed_state(now),
            LandedState::InAir | LandedState::TakingOff | LandedState::Landing
        )
    }

    pub fn on_ground_at(&self, now: f64) -> bool {
        self.landed_state(now) == LandedState::OnGround
    }
}

/// A STATUSTEXT that tells of the autopilot's own failsafe: PX4's failsafe framework says
/// "Failsafe activated..." (framework.cpp); ArduPilot names each ("Radio Failsafe",
/// "Battery Failsafe", "GCS Failsafe", "EKF Failsafe") and its fence ("Fence Breach").
fn is_failsafe_notice(text: &str) -> bool {
    let text = text.to_ascii_lowercase();
    text.contains("failsafe") || text.contains("fence breach")
}

/// Commands that set the flight mode.
fn changes_mode(command: crate::dialect::MavCmd) -> bool {
    use crate::dialect::MavCmd::*;
    matches!(
        command,
        MAV_CMD_DO_SET_MODE
            | MAV_CMD_NAV_RETURN_TO_LAUNCH
            | MAV_CMD_NAV_LAND
            | MAV_CMD_NAV_LOITER_UNLIM
            | MAV_CMD_DO_PAUSE_CONTINUE
            | MAV_CMD_DO_REPOSITION
    )
}

/// The system a mode command is addressed to: SET_MODE, or a COMMAND_LONG / COMMAND_INT
/// that sets the mode, to the autopilot or to every component (a component-less SET_MODE
/// and a broadcast command are what an autopilot forwards to the companion's link).
// SET_MODE is deprecated, and ground stations send it still (MAVProxy's `mode`).
#[allow(deprecated)]
fn mode_command_target(message: &Message) -> Option<u8> {
    let to_autopilot = |component: u8| component == super::AUTOPILOT_COMPONENT_ID || component == 0;
    match message {
        Message::SET_MODE(m) => Some(m.target_system),
        Message::COMMAND_LONG(c) if changes_mode(c.command) && to_autopilot(c.target_component) => {
            Some(c.target_system)
        }
        Message::COMMAND_INT(c) if changes_mode(c.command) && to_autopilot(c.target_component) => {
            Some(c.target_system)
        }
        _ => None,
    }
}

/// Whether the autopilot would arm now, from SYS_STATUS's MAV_SYS_STATUS_PREARM_CHECK bit.
/// ArduPilot (GCS_Common.cpp) marks it present always, enabled while any ARMING_CHECK is on,
/// and healthy while armed or while its periodic pre-arm checks pass: present and not enabled
/// means the checks are off, so it arms. PX4 (the SYS_STATUS stream) sets only the health
/// bit, when its health and arming checks allow arming in the current mode.
pub fn prearm_ok(
    present: MavSysStatusSensor,
    enabled: MavSysStatusSensor,
    health: MavSysStatusSensor,
) -> bool {
    let bit = MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
    let checks_off = present.contains(bit) && !enabled.contains(bit);
    checks_off || health.contains(bit)
}

/// The autopilot's boot clock, from the messages that carry it.
fn boot_time_ms(message: &Message) -> Option<u32> {
    match message {
        Message::LOCAL_POSITION_NED(m) => Some(m.time_boot_ms),
        Message::GLOBAL_POSITION_INT(m) => Some(m.time_boot_ms),
        Message::ATTITUDE(m) => Some(m.time_boot_ms),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dialect::*;

    fn heartbeat(autopilot: MavAutopilot, armed: bool, custom_mode: u32) -> Message {
        Message::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot,
            base_mode: if armed {
                MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                    | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            } else {
                MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            },
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    #[test]
    fn the_first_autopilot_heartbeat_picks_the_vehicle() {
        let now = 100.0;
        let mut state = VehicleState::default();
        // A ground station's heartbeat is not an autopilot.
        assert!(!state.apply(
            255,
            190,
            &heartbeat(MavAutopilot::MAV_AUTOPILOT_INVALID, false, 0),
            now
        ));
        assert!(state.apply(
            1,
            1,
            &heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, true, 6 << 16),
            now
        ));
        assert_eq!(state.flavour, Some(Flavour::Px4));
        assert!(state.armed);
        assert_eq!(state.mode, Some(FlightMode::External));
        // Another autopilot on the same link does not take over.
        assert!(!state.apply(
            2,
            1,
            &heartbeat(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, false, 6),
            now
        ));
        assert_eq!(state.system_id, Some(1));
        assert!(state.armed);
    }

    #[test]
    fn telemetry_fills_the_snapshot() {
        let now = 100.0;
        let mut state = VehicleState::default();
        state.apply(
            1,
            1,
            &heartbeat(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, false, 4),
            now,
        );
        state.apply(
            1,
            1,
            &Message::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                lat: 473_977_418,
                lon: 85_455_938,
                alt: 488_000,
                relative_alt: 10_000,
                ..Default::default()
            }),
            now,
        );
        let g = state.global.unwrap().value;
        assert!((g.lat_deg - 47.3977418).abs() < 1e-9);
        assert!((g.relative_alt_m - 10.0).abs() < 1e-9);
        state.apply(
            1,
            1,
            &Message::SYS_STATUS(SYS_STATUS_DATA {
                battery_remaining: 73,
                voltage_battery: 15_800,
                ..Default::default()
            }),
            now,
        );
        assert_eq!(state.battery_percent.unwrap().value, 73.0);
        assert!((state.battery_voltage.unwrap().value - 15.8).abs() < 1e-6);
        // Other systems' telemetry is ignored.
        state.apply(
            7,
            1,
            &Message::SYS_STATUS(SYS_STATUS_DATA {
                battery_remaining: 5,
                ..Default::default()
            }),
            now,
        );
        assert_eq!(state.battery_percent.unwrap().value, 73.0);
    }

    fn local(x: f32, y: f32, z: f32, time_boot_ms: u32) -> Message {
        Message::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms,
            x,
            y,
            z,
            ..Default::default()
        })
    }

    #[test]
    fn without_extended_sys_state_landing_is_inferred_from_disarm_and_height() {
        let now = 100.0;
        let mut state = VehicleState::default();
        let ardupilot = MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA;
        state.apply(1, 1, &heartbeat(ardupilot, false, 4), now);
        assert_eq!(state.landed_state(now), LandedState::OnGround);
        state.apply(1, 1, &heartbeat(ardupilot, true, 4), now);
        state.apply(1, 1, &local(0.0, 0.0, -0.3, 1000), now);
        assert_eq!(state.landed_state(now), LandedState::Unknown);
        state.apply(1, 1, &local(0.0, 0.0, -8.0, 2000), now);
        assert_eq!(state.landed_state(now), LandedState::InAir);
        // A landed state that stopped coming is not believed for ever.
        state.landed = stamp(now, LandedState::OnGround);
        assert_eq!(state.landed_state(now), LandedState::OnGround);
        let later = now + 10.0;
        assert_eq!(state.landed_state(later), LandedState::InAir);
    }

    #[test]
    fn the_mission_position_is_from_home_not_from_the_ekf_origin() {
        let now = 100.0;
        let mut state = VehicleState::default();
        let px4 = MavAutopilot::MAV_AUTOPILOT_PX4;
        state.apply(1, 1, &heartbeat(px4, true, 6 << 16), now);
        let home = Message::HOME_POSITION(HOME_POSITION_DATA {
            latitude: 473_977_420,
            longitude: 85_455_940,
            altitude: 488_000,
            x: 14.0,
            y: -9.0,
            z: -0.5,
            ..Default::default()
        });
        state.apply(1, 1, &home, now);
        state.apply(1, 1, &local(24.0, 1.0, -20.5, 1000), now);
        let (at, altitude) = state.mission_position().unwrap();
        assert!(
            (at.x - 10.0).abs() < 1e-6 && (at.y - 10.0).abs() < 1e-6,
            "{at:?}"
        );
        assert!((altitude - 20.0).abs() < 1e-6);
        let frame = state.mission_frame().unwrap();
        let [n, e, d] = frame.mission_to_local(sarpilot_core::geo::Vec2::ZERO, 20.0);
        assert!((n - 14.0).abs() < 1e-6 && (e + 9.0).abs() < 1e-6 && (d + 20.5).abs() < 1e-6);
    }

    #[test]
    fn the_prearm_bit_reads_as_each_autopilot_sets_it() {
        let bit = MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
        let none = MavSysStatusSensor::empty();
        // ArduPilot: present always; enabled with arming checks on; healthy when they pass.
        assert!(!prearm_ok(bit, bit, none));
        assert!(prearm_ok(bit, bit, bit));
        assert!(
            prearm_ok(bit, none, none),
            "ARMING_CHECK 0: nothing stops arming"
        );
        // PX4: the health bit alone.
        assert!(!prearm_ok(none, none, none));
        assert!(prearm_ok(none, none, bit));
        let mut state = VehicleState::default();
        let px4 = MavAutopilot::MAV_AUTOPILOT_PX4;
        state.apply(1, 1, &heartbeat(px4, false, 0), 1.0);
        assert_eq!(state.prearm_ok, None);
        let status = |health| {
            Message::SYS_STATUS(SYS_STATUS_DATA {
                onboard_control_sensors_health: health,
                battery_remaining: 90,
                ..Default::default()
            })
        };
        state.apply(1, 1, &status(none), 2.0);
        assert_eq!(state.prearm_ok.map(|p| p.value), Some(false));
        state.apply(1, 1, &status(bit), 3.0);
        assert_eq!(state.prearm_ok.map(|p| p.value), Some(true));
    }

    #[test]
    fn failsafe_notices_and_mode_commands_to_others_are_kept() {
        let mut state = VehicleState::default();
        let px4 = MavAutopilot::MAV_AUTOPILOT_PX4;
        state.apply(1, 1, &heartbeat(px4, true, 6 << 16), 1.0);
        let text = |t: &str| {
            Message::STATUSTEXT(STATUSTEXT_DATA {
                severity: MavSeverity::MAV_SEVERITY_CRITICAL,
                text: t.into(),
                ..Default::default()
            })
        };
        state.apply(1, 1, &text("Takeoff detected"), 2.0);
        assert!(state.failsafe_notice.is_none());
        state.apply(
            1,
            1,
            &text("Failsafe activated: entering Hold for 5 seconds"),
            3.0,
        );
        assert_eq!(state.failsafe_notice.as_ref().map(|n| n.at), Some(3.0));
        let ack = |target_system, target_component| {
            Message::COMMAND_ACK(COMMAND_ACK_DATA {
                command: MavCmd::MAV_CMD_DO_SET_MODE,
                result: MavResult::MAV_RESULT_ACCEPTED,
                target_system,
                target_component,
                ..Default::default()
            })
        };
        // Our own command's answer is not someone else's.
        state.apply(1, 1, &ack(1, 191), 4.0);
        assert!(state.foreign_mode_command.is_none());
        state.apply(1, 1, &ack(255, 190), 5.0);
        assert_eq!(state.foreign_mode_command.map(|c| c.value), Some(255));
    }

    #[test]
    fn a_boot_clock_that_goes_back_is_a_reboot() {
        let now = 100.0;
        let mut state = VehicleState::default();
        let px4 = MavAutopilot::MAV_AUTOPILOT_PX4;
        state.apply(1, 1, &heartbeat(px4, true, 6 << 16), now);
        state.apply(1, 1, &local(0.0, 0.0, -8.0, 60_000), now);
        state.apply(1, 1, &local(0.0, 0.0, -8.0, 59_900), now);
        assert_eq!(state.reboots, 0, "a reordered datagram is not a reboot");
        state.apply(1, 1, &local(0.0, 0.0, 0.0, 1_200), now);
        assert_eq!(state.reboots, 1);
    }
}
