//! Whether the autopilot flies home by itself when sarpilot dies, from its parameters.
//!
//! PX4 (commander_params.c, failsafe.cpp): COM_OF_LOSS_T seconds after the offboard setpoints
//! stop, it takes COM_OBL_RC_ACT: 0 Position mode (the default), 1 Altitude, 2 Stabilized,
//! 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm. Only Return brings it home; with no
//! remote, Position mode descends where it is.
//!
//! ArduCopter holds a GUIDED position target for ever: only the companion-loss Lua script
//! (deploy/ardupilot/sarpilot_companion_loss.lua) returns it. Scripts run with SCR_ENABLE 1;
//! the script's SARC_ parameters exist only while it runs, and it acts with SARC_ENABLE 1,
//! SARC_TIMEOUT seconds after the heartbeat of component SARC_COMPID stops (SARC_ACTION 1
//! brakes first, any other value returns at once): a SARC_COMPID other than sarpilot's own
//! component watches nobody.

use super::{CommandError, Flavour, ONBOARD_COMPONENT_ID, VehicleLink, return_parameters};
use sarpilot_core::mission::CompanionLoss;

/// The parameters read for `flavour`.
pub fn names(flavour: Flavour) -> &'static [&'static str] {
    match flavour {
        Flavour::Px4 => &["COM_OF_LOSS_T", "COM_OBL_RC_ACT"],
        Flavour::ArduPilot => &[
            "SCR_ENABLE",
            "SARC_ENABLE",
            "SARC_COMPID",
            "SARC_TIMEOUT",
            "SARC_ACTION",
        ],
    }
}

const PX4_RETURN: i64 = 3;

fn px4_action(value: i64) -> &'static str {
    match value {
        0 => "Position mode: with no remote it descends where it is",
        1 => "Altitude mode: with no remote it descends where it is",
        2 => "Stabilized: with no remote it descends where it is",
        3 => "Return",
        4 => "Land: it lands where it is",
        5 => "Hold: it hovers until the battery runs out",
        6 => "Terminate: it falls",
        7 => "Disarm: it falls",
        _ => "an action PX4 does not define (it takes Position mode)",
    }
}

/// The verdict from the parameters' values (`value(name)`, `None` when the autopilot has no
/// such parameter).
pub fn judge(flavour: Flavour, value: impl Fn(&str) -> Option<f64>) -> CompanionLoss {
    match flavour {
        Flavour::Px4 => {
            let after = value("COM_OF_LOSS_T").map_or_else(
                || "after COM_OF_LOSS_T".to_string(),
                |t| format!("{t:.1} s"),
            );
            match value("COM_OBL_RC_ACT").map(|v| v.round() as i64) {
                Some(PX4_RETURN) => CompanionLoss::comes_home(format!(
                    "if sarpilot dies, PX4 returns home {after} after the setpoints stop \
                     (COM_OBL_RC_ACT 3, COM_OF_LOSS_T)"
                )),
                Some(action) => CompanionLoss::stays_out(
                    format!(
                        "if sarpilot dies, PX4 would not come home: COM_OBL_RC_ACT {action} ({}); \
                     set COM_OBL_RC_ACT to 3 (Return)",
                        px4_action(action)
                    ),
                    "set COM_OBL_RC_ACT 3",
                ),
                None => CompanionLoss::stays_out(
                    "PX4 did not give COM_OBL_RC_ACT: nothing says it would come home if \
                     sarpilot dies; set COM_OBL_RC_ACT to 3 (Return)",
                    "set COM_OBL_RC_ACT 3",
                ),
            }
        }
        Flavour::ArduPilot => {
            let holds = "if sarpilot dies, ArduPilot would hold its last GUIDED target until \
                         the battery runs out";
            match value("SCR_ENABLE").map(|v| v.round() as i64) {
                Some(1) => {}
                Some(v) => {
                    return CompanionLoss::stays_out(
                        format!(
                            "{holds}: SCR_ENABLE {v}; set SCR_ENABLE to 1, install \
                         sarpilot_companion_loss.lua in APM/scripts and reboot"
                        ),
                        "set SCR_ENABLE 1",
                    );
                }
                None => {
                    return CompanionLoss::stays_out(
                        format!("{holds}: this firmware has no SCR_ENABLE (no Lua scripting)"),
                        "needs Lua scripting",
                    );
                }
            }
            let Some(enabled) = value("SARC_ENABLE") else {
                return CompanionLoss::stays_out(
                    format!(
                        "{holds}: the companion-loss script is not running (no SARC_ENABLE \
                     parameter); install sarpilot_companion_loss.lua in APM/scripts and reboot"
                    ),
                    "install the SARC script",
                );
            };
            if enabled.round() as i64 != 1 {
                return CompanionLoss::stays_out(
                    format!("{holds}: SARC_ENABLE {enabled}; set SARC_ENABLE to 1"),
                    "set SARC_ENABLE 1",
                );
            }
            if let Some(component) = value("SARC_COMPID")
                && component.round() as i64 != i64::from(ONBOARD_COMPONENT_ID)
            {
                return CompanionLoss::stays_out(
                    format!(
                        "{holds}: SARC_COMPID {component} watches another component than \
                         sarpilot's {ONBOARD_COMPONENT_ID}; set SARC_COMPID to \
                         {ONBOARD_COMPONENT_ID}"
                    ),
                    format!("set SARC_COMPID {ONBOARD_COMPONENT_ID}"),
                );
            }
            let timeout = value("SARC_TIMEOUT")
                .map_or_else(|| "SARC_TIMEOUT".to_string(), |t| format!("{t:.0} s"));
            let how = if value("SARC_ACTION").is_some_and(|a| a.round() as i64 == 1) {
                "brakes, then returns (SARC_ACTION 1)"
            } else {
                "returns (RTL)"
            };
            CompanionLoss::comes_home(format!(
                "if sarpilot dies, the companion-loss script {how} {timeout} after its \
                 heartbeat stops (SCR_ENABLE 1, SARC_ENABLE 1)"
            ))
        }
    }
}

/// Reads the parameters and judges them. A parameter the autopilot does not answer for
/// counts as absent (ArduPilot does not answer for a name it lacks; the SARC_ parameters
/// exist only while the script runs); a lost link is an error.
pub async fn read(link: &VehicleLink, flavour: Flavour) -> Result<CompanionLoss, CommandError> {
    let mut values = Vec::new();
    for name in names(flavour) {
        let value = return_parameters::read_optional(link, name).await?;
        if let Some(value) = value {
            values.push((*name, value));
        }
        // On ArduPilot the rest means nothing without scripting on and the script running
        // (and each absent name costs a few unanswered requests).
        let scripts_off = *name == "SCR_ENABLE" && value.is_some_and(|v| v.round() as i64 != 1);
        if flavour == Flavour::ArduPilot && (value.is_none() || scripts_off) {
            break;
        }
    }
    Ok(judge(flavour, |name| {
        values.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with<'a>(values: &'a [(&'a str, f64)]) -> impl Fn(&str) -> Option<f64> + 'a {
        move |name| values.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
    }

    #[test]
    fn px4_comes_home_only_on_return() {
        let default = judge(
            Flavour::Px4,
            with(&[("COM_OF_LOSS_T", 1.0), ("COM_OBL_RC_ACT", 0.0)]),
        );
        assert!(!default.comes_home);
        assert!(
            default.summary.contains("set COM_OBL_RC_ACT to 3"),
            "{default:?}"
        );
        for action in [1.0, 2.0, 4.0, 5.0, 6.0, 7.0] {
            let set = [("COM_OF_LOSS_T", 1.0), ("COM_OBL_RC_ACT", action)];
            assert!(!judge(Flavour::Px4, with(&set)).comes_home, "{action}");
        }
        let set = [("COM_OF_LOSS_T", 1.0), ("COM_OBL_RC_ACT", 3.0)];
        let home = judge(Flavour::Px4, with(&set));
        assert!(home.comes_home, "{home:?}");
        assert!(!judge(Flavour::Px4, with(&[])).comes_home);
    }

    #[test]
    fn ardupilot_comes_home_only_with_the_script_running_and_enabled() {
        let running = [
            ("SCR_ENABLE", 1.0),
            ("SARC_ENABLE", 1.0),
            ("SARC_TIMEOUT", 5.0),
            ("SARC_ACTION", 0.0),
        ];
        assert!(judge(Flavour::ArduPilot, with(&running)).comes_home);
        let off = judge(Flavour::ArduPilot, with(&[("SCR_ENABLE", 0.0)]));
        assert!(!off.comes_home && off.summary.contains("set SCR_ENABLE to 1"));
        let not_running = judge(Flavour::ArduPilot, with(&[("SCR_ENABLE", 1.0)]));
        assert!(!not_running.comes_home && not_running.summary.contains("not running"));
        let disabled = [("SCR_ENABLE", 1.0), ("SARC_ENABLE", 0.0)];
        let disabled = judge(Flavour::ArduPilot, with(&disabled));
        assert!(!disabled.comes_home && disabled.summary.contains("set SARC_ENABLE to 1"));
        let elsewhere = [
            ("SCR_ENABLE", 1.0),
            ("SARC_ENABLE", 1.0),
            ("SARC_COMPID", 190.0),
        ];
        let elsewhere = judge(Flavour::ArduPilot, with(&elsewhere));
        assert!(!elsewhere.comes_home && elsewhere.fix == "set SARC_COMPID 191");
    }
}
