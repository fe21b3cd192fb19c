//! The simulated autopilot's own parameters, by name, with the autopilots' documented
//! defaults (ArduCopter's Parameters.cpp and AC_WPNav; PX4's parameter reference): what it
//! answers to PARAM_REQUEST_READ and PARAM_SET, and how it flies its return and its landing.

use super::modes::Autopilot;

const ARDUCOPTER: &[(&str, f32)] = &[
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
    // Lua scripting off (AP_Scripting).
    ("SCR_ENABLE", 0.0),
];

/// The companion-loss script's own parameters and the defaults it declares
/// (deploy/ardupilot/sarpilot_companion_loss.lua): they exist only while it runs.
const COMPANION_LOSS_SCRIPT: &[(&str, f32)] = &[
    ("SARC_ENABLE", 1.0),
    ("SARC_TIMEOUT", 5.0),
    ("SARC_ACTION", 0.0),
    ("SARC_BRAKE_S", 3.0),
    ("SARC_COMPID", 191.0),
];

const PX4: &[(&str, f32)] = &[
    ("MPC_XY_CRUISE", 5.0),
    ("MPC_ACC_HOR", 3.0),
    ("MPC_Z_V_AUTO_UP", 3.0),
    ("MPC_Z_V_AUTO_DN", 1.5),
    ("MPC_LAND_SPEED", 0.7),
    ("MPC_LAND_ALT1", 10.0),
    ("MPC_LAND_ALT2", 5.0),
    ("RTL_RETURN_ALT", 60.0),
    ("RTL_LAND_DELAY", 0.0),
    // commander_params.c: the offboard-loss timeout and action (0 Position mode).
    ("COM_OF_LOSS_T", 1.0),
    ("COM_OBL_RC_ACT", 0.0),
];

#[derive(Debug, Clone, PartialEq)]
pub struct Parameters {
    autopilot: Autopilot,
    values: Vec<(&'static str, f32)>,
}

impl Parameters {
    pub fn defaults(autopilot: Autopilot) -> Self {
        let table = match autopilot {
            Autopilot::ArduCopter => ARDUCOPTER,
            Autopilot::Px4 => PX4,
        };
        Self {
            autopilot,
            values: table.to_vec(),
        }
    }

    /// The companion-loss Lua script installed on the SD card, with scripting on (ArduCopter):
    /// its parameters appear once it runs, after the boot.
    pub fn install_companion_loss_script(&mut self) {
        if self.autopilot != Autopilot::ArduCopter {
            return;
        }
        for &(name, value) in COMPANION_LOSS_SCRIPT {
            if self.get(name).is_none() {
                self.values.push((name, value));
            }
        }
        let _ = self.set("SCR_ENABLE", 1.0);
    }

    /// What a boot makes of them: with scripting off no script runs, so its parameters are
    /// gone.
    pub fn boot(&mut self) {
        if self.get("SCR_ENABLE").is_some_and(|v| v != 1.0) {
            self.values.retain(|(name, _)| !name.starts_with("SARC_"));
        }
    }

    pub fn get(&self, name: &str) -> Option<f32> {
        self.values
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
    }

    /// Sets a parameter this autopilot has; an unknown name is refused, as the autopilots do.
    pub fn set(&mut self, name: &str, value: f32) -> Result<(), String> {
        match self.values.iter_mut().find(|(n, _)| *n == name) {
            Some((_, v)) if value.is_finite() => {
                *v = value;
                Ok(())
            }
            Some(_) => Err(format!("{name}: {value} is not a number")),
            None => Err(format!("{name}: no such parameter on {:?}", self.autopilot)),
        }
    }

    /// (index, name, value) of the parameter with this name, or at this index.
    pub fn lookup(&self, name: Option<&str>, index: i16) -> Option<(u16, &'static str, f32)> {
        let position = match name {
            Some(name) if index < 0 => self.values.iter().position(|(n, _)| *n == name)?,
            _ => usize::try_from(index).ok()?,
        };
        let (n, v) = *self.values.get(position)?;
        Some((u16::try_from(position).ok()?, n, v))
    }

    pub fn count(&self) -> u16 {
        u16::try_from(self.values.len()).unwrap_or(u16::MAX)
    }

    fn value(&self, name: &str) -> f64 {
        // Every name asked for below is in the autopilot's table.
        f64::from(self.get(name).unwrap_or(0.0))
    }

    /// The return's horizontal speed, m/s: ArduCopter RTL_SPEED (0: WPNAV_SPEED), PX4
    /// MPC_XY_CRUISE.
    pub fn return_speed_mps(&self) -> f64 {
        match self.autopilot {
            Autopilot::ArduCopter => {
                let rtl = self.value("RTL_SPEED");
                0.01 * if rtl > 0.0 {
                    rtl
                } else {
                    self.value("WPNAV_SPEED")
                }
            }
            Autopilot::Px4 => self.value("MPC_XY_CRUISE"),
        }
    }

    /// The return's climb rate, m/s.
    pub fn return_climb_mps(&self) -> f64 {
        match self.autopilot {
            Autopilot::ArduCopter => 0.01 * self.value("WPNAV_SPEED_UP"),
            Autopilot::Px4 => self.value("MPC_Z_V_AUTO_UP"),
        }
    }

    /// The return altitude above home, metres.
    pub fn return_altitude_m(&self) -> f64 {
        match self.autopilot {
            Autopilot::ArduCopter => 0.01 * self.value("RTL_ALT"),
            Autopilot::Px4 => self.value("RTL_RETURN_ALT"),
        }
    }

    /// The wait over home before the descent, seconds (PX4's -1, for ever, is held a day).
    pub fn return_loiter_s(&self) -> f64 {
        match self.autopilot {
            Autopilot::ArduCopter => 0.001 * self.value("RTL_LOIT_TIME"),
            Autopilot::Px4 => {
                let delay = self.value("RTL_LAND_DELAY");
                if delay < 0.0 { 86_400.0 } else { delay }
            }
        }
    }

    /// The landing's descent rate at `height_m` above ground. ArduCopter descends at
    /// LAND_SPEED_HIGH (0: WPNAV_SPEED_DN) down to LAND_ALT_LOW, then at LAND_SPEED; PX4 at
    /// MPC_Z_V_AUTO_DN above MPC_LAND_ALT1, at MPC_LAND_SPEED below MPC_LAND_ALT2, and in
    /// between on a straight line from one to the other.
    pub fn landing_descent_mps(&self, height_m: f64) -> f64 {
        match self.autopilot {
            Autopilot::ArduCopter => {
                if height_m > 0.01 * self.value("LAND_ALT_LOW") {
                    let high = self.value("LAND_SPEED_HIGH");
                    0.01 * if high > 0.0 {
                        high
                    } else {
                        self.value("WPNAV_SPEED_DN")
                    }
                } else {
                    0.01 * self.value("LAND_SPEED")
                }
            }
            Autopilot::Px4 => {
                let (fast, slow) = (self.value("MPC_Z_V_AUTO_DN"), self.value("MPC_LAND_SPEED"));
                let (alt1, alt2) = (self.value("MPC_LAND_ALT1"), self.value("MPC_LAND_ALT2"));
                if height_m >= alt1 {
                    fast
                } else if height_m <= alt2 || alt1 <= alt2 {
                    slow
                } else {
                    slow + (fast - slow) * (height_m - alt2) / (alt1 - alt2)
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arducopter_defaults_fly_home_at_wpnav_speed_and_land_in_two_stages() {
        let p = Parameters::defaults(Autopilot::ArduCopter);
        assert_eq!(p.return_speed_mps(), 10.0);
        assert_eq!(p.return_altitude_m(), 15.0);
        assert_eq!(p.return_loiter_s(), 5.0);
        assert_eq!(p.landing_descent_mps(12.0), 1.5);
        assert_eq!(p.landing_descent_mps(8.0), 0.5);
    }

    #[test]
    fn px4_slows_down_between_land_alt1_and_alt2() {
        let p = Parameters::defaults(Autopilot::Px4);
        assert_eq!(p.landing_descent_mps(20.0), 1.5);
        assert!((p.landing_descent_mps(7.5) - 1.1).abs() < 1e-6);
        assert!((p.landing_descent_mps(2.0) - 0.7).abs() < 1e-6);
    }

    #[test]
    fn the_companion_loss_script_parameters_exist_only_while_it_runs() {
        let mut p = Parameters::defaults(Autopilot::ArduCopter);
        assert_eq!(p.get("SCR_ENABLE"), Some(0.0));
        assert_eq!(p.get("SARC_ENABLE"), None);
        p.install_companion_loss_script();
        p.boot();
        assert_eq!(
            (p.get("SCR_ENABLE"), p.get("SARC_ENABLE")),
            (Some(1.0), Some(1.0))
        );
        p.set("SCR_ENABLE", 0.0).expect("known");
        p.boot();
        assert_eq!(p.get("SARC_TIMEOUT"), None);
        let px4 = Parameters::defaults(Autopilot::Px4);
        assert_eq!(px4.get("COM_OBL_RC_ACT"), Some(0.0), "PX4's default");
    }

    #[test]
    fn unknown_or_broken_values_are_refused_and_lookup_works_both_ways() {
        let mut p = Parameters::defaults(Autopilot::Px4);
        assert!(p.set("WPNAV_SPEED", 1.0).is_err());
        assert!(p.set("MPC_XY_CRUISE", f32::NAN).is_err());
        p.set("MPC_XY_CRUISE", 8.0).expect("known");
        let (index, name, value) = p.lookup(Some("MPC_XY_CRUISE"), -1).expect("by name");
        assert_eq!((name, value), ("MPC_XY_CRUISE", 8.0));
        assert_eq!(p.lookup(None, index as i16).map(|(_, n, _)| n), Some(name));
        assert!(p.lookup(Some("NOPE"), -1).is_none());
        assert!(p.lookup(None, p.count() as i16).is_none());
    }
}
