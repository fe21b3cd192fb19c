//! The autopilot's parameters that set how it flies its return (RTL), read with
//! PARAM_REQUEST_READ, and the [`ReturnProfile`] they make. Names, units and the "0 means
//! another parameter" rules are the autopilots' own (ArduCopter's Parameters.cpp and
//! AC_WPNav, PX4's mc_pos_control and RTL parameter files).

use super::{CommandError, Flavour, Message, VehicleLink};
use crate::dialect::{MavParamType, PARAM_REQUEST_READ_DATA, PARAM_SET_DATA};
use sarpilot_core::mission::ReturnProfile;
use std::time::Duration;

/// How long one PARAM_VALUE is waited for, and how often it is asked.
const READ_TIMEOUT: Duration = Duration::from_millis(1000);
const READ_ATTEMPTS: u8 = 3;

/// Every parameter the profile of `flavour` is made from.
pub fn names(flavour: Flavour) -> &'static [&'static str] {
    match flavour {
        Flavour::ArduPilot => &[
            "WPNAV_SPEED",
            "RTL_SPEED",
            "WPNAV_ACCEL",
            "WPNAV_SPEED_UP",
            "WPNAV_SPEED_DN",
            "LAND_SPEED_HIGH",
            "LAND_SPEED",
            "LAND_ALT_LOW",
            "RTL_ALT",
            "RTL_LOIT_TIME",
        ],
        Flavour::Px4 => &[
            "MPC_XY_CRUISE",
            "MPC_ACC_HOR",
            "MPC_Z_V_AUTO_UP",
            "MPC_Z_V_AUTO_DN",
            "MPC_LAND_SPEED",
            "MPC_LAND_ALT1",
            "RTL_RETURN_ALT",
            "RTL_LAND_DELAY",
        ],
    }
}

/// The profile from the parameters' values (`value(name)`), or the first one missing.
pub fn profile(
    flavour: Flavour,
    value: impl Fn(&str) -> Option<f64>,
) -> Result<ReturnProfile, &'static str> {
    let get = |name: &'static str| value(name).ok_or(name);
    // ArduPilot: a zero in these means "the other one".
    let or = |preferred: f64, fallback: f64| if preferred > 0.0 { preferred } else { fallback };
    const CM: f64 = 0.01;
    let profile = match flavour {
        Flavour::ArduPilot => ReturnProfile {
            speed_mps: or(get("RTL_SPEED")?, get("WPNAV_SPEED")?) * CM,
            accel_mps2: get("WPNAV_ACCEL")? * CM,
            climb_mps: get("WPNAV_SPEED_UP")? * CM,
            descent_mps: or(get("LAND_SPEED_HIGH")?, get("WPNAV_SPEED_DN")?) * CM,
            land_mps: get("LAND_SPEED")? * CM,
            slow_below_m: get("LAND_ALT_LOW")? * CM,
            return_altitude_m: get("RTL_ALT")? * CM,
            loiter_s: get("RTL_LOIT_TIME")? / 1000.0,
        },
        Flavour::Px4 => ReturnProfile {
            speed_mps: get("MPC_XY_CRUISE")?,
            accel_mps2: get("MPC_ACC_HOR")?,
            climb_mps: get("MPC_Z_V_AUTO_UP")?,
            descent_mps: get("MPC_Z_V_AUTO_DN")?,
            land_mps: get("MPC_LAND_SPEED")?,
            slow_below_m: get("MPC_LAND_ALT1")?,
            return_altitude_m: get("RTL_RETURN_ALT")?,
            // -1 waits over home for ever (until the battery failsafe lands it): the estimate
            // cannot hold that, and counts no wait.
            loiter_s: get("RTL_LAND_DELAY")?.max(0.0),
        },
    };
    Ok(profile)
}

/// The parameter that sets the return altitude, and its value for `metres` above home:
/// ArduCopter's RTL_ALT is in centimetres (an integer parameter: whole centimetres), PX4's
/// RTL_RETURN_ALT in metres. Either is the least height the return flies home at: a vehicle
/// higher up returns at its height (ArduCopter ModeRTL::compute_return_target, PX4
/// RTL::findRtlDestination).
pub fn return_altitude_setting(flavour: Flavour, metres: f64) -> (&'static str, f32) {
    match flavour {
        Flavour::ArduPilot => ("RTL_ALT", (metres * 100.0).round() as f32),
        Flavour::Px4 => ("RTL_RETURN_ALT", metres as f32),
    }
}

/// Sets one parameter (PARAM_SET) and waits for the autopilot to answer with the value it
/// now holds (both answer a PARAM_SET with PARAM_VALUE); asked again if no answer comes.
/// Returns the value held, which an autopilot that refused the value gives unchanged.
pub async fn set(link: &VehicleLink, name: &str, value: f32) -> Result<f64, CommandError> {
    let (system, component) = link.autopilot().ok_or(CommandError::NoAutopilot)?;
    let request = Message::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: system,
        target_component: component,
        param_id: name.into(),
        // Both take the value as a float whatever the parameter's own type (ArduPilot
        // converts it to the parameter's type; PX4's return altitude is a float).
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    });
    ask(link, system, &request, name).await?.ok_or_else(|| {
        CommandError::Link(format!(
            "no PARAM_VALUE for {name} after {READ_ATTEMPTS} PARAM_SETs"
        ))
    })
}

/// Sets the autopilot's return altitude to `metres` above home; the error says what was
/// held instead, or that nothing answered.
pub async fn set_return_altitude(
    link: &VehicleLink,
    flavour: Flavour,
    metres: f64,
) -> Result<(), String> {
    let (name, value) = return_altitude_setting(flavour, metres);
    match set(link, name, value).await {
        Ok(held) if (held - f64::from(value)).abs() <= 0.01 * f64::from(value).abs() + 0.01 => {
            Ok(())
        }
        Ok(held) => Err(format!("{name} is {held} after setting {value}")),
        Err(e) => Err(format!("{name}: {e}")),
    }
}

/// One parameter's value, asked for by name. Both autopilots send these parameters' values
/// as floats (PX4's are float parameters; ArduPilot casts every value to float).
pub async fn read(link: &VehicleLink, name: &str) -> Result<f64, CommandError> {
    read_optional(link, name).await?.ok_or_else(|| {
        CommandError::Link(format!(
            "no PARAM_VALUE for {name} after {READ_ATTEMPTS} requests"
        ))
    })
}

/// One parameter's value, or `None` if the autopilot never answers for it (ArduPilot does
/// not answer for a name it lacks, nor PX4 before PARAM_ERROR).
pub async fn read_optional(link: &VehicleLink, name: &str) -> Result<Option<f64>, CommandError> {
    let (system, component) = link.autopilot().ok_or(CommandError::NoAutopilot)?;
    let request = Message::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: system,
        target_component: component,
        param_id: name.into(),
    });
    ask(link, system, &request, name).await
}

/// Sends `request` and waits for the PARAM_VALUE of `name` from `system`, up to
/// `READ_ATTEMPTS` times; `None` if none came.
async fn ask(
    link: &VehicleLink,
    system: u8,
    request: &Message,
    name: &str,
) -> Result<Option<f64>, CommandError> {
    for _ in 0..READ_ATTEMPTS {
        let mut frames = link.frames();
        link.send(request).await?;
        let answer = tokio::time::timeout(READ_TIMEOUT, async {
            loop {
                match frames.recv().await {
                    Ok(frame) => {
                        if frame.header.system_id != u32::from(system) {
                            continue;
                        }
                        if let Message::PARAM_VALUE(v) = &frame.message
                            && v.param_id.to_str().is_ok_and(|id| id == name)
                        {
                            return Some(f64::from(v.param_value));
                        }
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => continue,
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => return None,
                }
            }
        })
        .await;
        if let Ok(Some(value)) = answer {
            return Ok(Some(value));
        }
    }
    Ok(None)
}

/// Reads every parameter of the profile and builds it.
pub async fn read_profile(link: &VehicleLink, flavour: Flavour) -> Result<ReturnProfile, String> {
    let mut values = std::collections::BTreeMap::new();
    for name in names(flavour) {
        match read(link, name).await {
            Ok(value) => {
                values.insert(*name, value);
            }
            Err(e) => return Err(format!("{name}: {e}")),
        }
    }
    profile(flavour, |name| values.get(name).copied()).map_err(|missing| missing.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arducopter_defaults_make_its_documented_return() {
        let defaults = [
            ("WPNAV_SPEED", 1000.0),
            ("RTL_SPEED", 0.0),
            ("WPNAV_ACCEL", 250.0),
            ("WPNAV_SPEED_UP", 250.0),
            ("WPNAV_SPEED_DN", 150.0),
            ("LAND_SPEED_HIGH", 0.0),
            ("LAND_SPEED", 50.0),
            ("LAND_ALT_LOW", 1000.0),
            ("RTL_ALT", 1500.0),
            ("RTL_LOIT_TIME", 5000.0),
        ];
        let p = profile(Flavour::ArduPilot, |n| {
            defaults.iter().find(|(k, _)| *k == n).map(|(_, v)| *v)
        })
        .expect("all there");
        // RTL_SPEED 0 flies at WPNAV_SPEED, LAND_SPEED_HIGH 0 descends at WPNAV_SPEED_DN.
        assert_eq!(p.speed_mps, 10.0);
        assert_eq!(p.descent_mps, 1.5);
        assert_eq!(
            (p.land_mps, p.slow_below_m, p.return_altitude_m),
            (0.5, 10.0, 15.0)
        );
        assert_eq!((p.climb_mps, p.accel_mps2, p.loiter_s), (2.5, 2.5, 5.0));
        let set = [("RTL_SPEED", 500.0), ("LAND_SPEED_HIGH", 300.0)];
        let q = profile(Flavour::ArduPilot, |n| {
            set.iter()
                .chain(defaults.iter())
                .find(|(k, _)| *k == n)
                .map(|(_, v)| *v)
        })
        .expect("all there");
        assert_eq!((q.speed_mps, q.descent_mps), (5.0, 3.0));
    }

    #[test]
    fn the_return_altitude_is_set_in_each_autopilots_own_name_and_unit() {
        assert_eq!(
            return_altitude_setting(Flavour::ArduPilot, 20.0),
            ("RTL_ALT", 2000.0)
        );
        assert_eq!(
            return_altitude_setting(Flavour::ArduPilot, 12.345),
            ("RTL_ALT", 1235.0)
        );
        assert_eq!(
            return_altitude_setting(Flavour::Px4, 20.0),
            ("RTL_RETURN_ALT", 20.0)
        );
        // Read back, either gives the profile's return altitude in metres.
        for flavour in [Flavour::ArduPilot, Flavour::Px4] {
            let (name, value) = return_altitude_setting(flavour, 30.0);
            let p = profile(flavour, |n| {
                Some(if n == name { f64::from(value) } else { 1000.0 })
            })
            .expect("all there");
            assert!((p.return_altitude_m - 30.0).abs() < 1e-9, "{flavour:?}");
        }
    }

    #[test]
    fn px4_waiting_for_ever_counts_no_wait_and_a_missing_parameter_is_named() {
        let values = [
            ("MPC_XY_CRUISE", 5.0),
            ("MPC_ACC_HOR", 3.0),
            ("MPC_Z_V_AUTO_UP", 3.0),
            ("MPC_Z_V_AUTO_DN", 1.5),
            ("MPC_LAND_SPEED", 0.7),
            ("MPC_LAND_ALT1", 10.0),
            ("RTL_RETURN_ALT", 60.0),
            ("RTL_LAND_DELAY", -1.0),
        ];
        let get = |n: &str| values.iter().find(|(k, _)| *k == n).map(|(_, v)| *v);
        let p = profile(Flavour::Px4, get).expect("all there");
        assert_eq!(
            (p.speed_mps, p.return_altitude_m, p.loiter_s),
            (5.0, 60.0, 0.0)
        );
        assert!(p.is_valid());
        let without = |n: &str| if n == "MPC_LAND_SPEED" { None } else { get(n) };
        assert_eq!(profile(Flavour::Px4, without), Err("MPC_LAND_SPEED"));
    }
}
