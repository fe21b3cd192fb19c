//! How long the autopilot's own return (RTL) takes, from the parameters that set how it flies
//! it: climb to the return altitude, fly home, wait over home, descend fast, land slowly.

/// The autopilot's return, in SI units. The host reads it from the autopilot's parameters;
/// until then the mission assumes [`ReturnProfile::UNKNOWN_AUTOPILOT`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReturnProfile {
    /// Horizontal speed home (ArduPilot RTL_SPEED or WPNAV_SPEED; PX4 MPC_XY_CRUISE).
    pub speed_mps: f64,
    /// Horizontal acceleration (WPNAV_ACCEL; MPC_ACC_HOR).
    pub accel_mps2: f64,
    /// Climb to the return altitude (WPNAV_SPEED_UP; MPC_Z_V_AUTO_UP).
    pub climb_mps: f64,
    /// Descent above `slow_below_m` (LAND_SPEED_HIGH or WPNAV_SPEED_DN; MPC_Z_V_AUTO_DN).
    pub descent_mps: f64,
    /// The final descent (LAND_SPEED; MPC_LAND_SPEED).
    pub land_mps: f64,
    /// Height above home below which the final descent speed applies (LAND_ALT_LOW;
    /// MPC_LAND_ALT1, where PX4 starts slowing down).
    pub slow_below_m: f64,
    /// The return altitude above home; a vehicle higher up returns at its height (RTL_ALT;
    /// RTL_RETURN_ALT).
    pub return_altitude_m: f64,
    /// Wait over home before the descent (RTL_LOIT_TIME; RTL_LAND_DELAY).
    pub loiter_s: f64,
}

impl ReturnProfile {
    /// The slower of each of ArduCopter's and PX4's defaults: what is assumed before the
    /// autopilot's parameters have been read.
    pub const UNKNOWN_AUTOPILOT: ReturnProfile = ReturnProfile {
        speed_mps: 5.0,
        accel_mps2: 2.5,
        climb_mps: 2.5,
        descent_mps: 1.5,
        land_mps: 0.5,
        slow_below_m: 10.0,
        return_altitude_m: 60.0,
        loiter_s: 5.0,
    };

    /// Whether every figure is finite and the speeds positive (a profile from a broken
    /// parameter is not used).
    pub fn is_valid(&self) -> bool {
        let speeds = [
            self.speed_mps,
            self.accel_mps2,
            self.climb_mps,
            self.descent_mps,
            self.land_mps,
        ];
        let lengths = [self.slow_below_m, self.return_altitude_m, self.loiter_s];
        speeds.iter().all(|v| v.is_finite() && *v > 0.0)
            && lengths.iter().all(|v| v.is_finite() && *v >= 0.0)
    }

    /// Seconds from the start of the return `distance_m` from home at `altitude_m` above it
    /// to touching down.
    pub fn time_home_s(&self, distance_m: f64, altitude_m: f64) -> f64 {
        let altitude_m = altitude_m.max(0.0);
        let cruise_altitude = altitude_m.max(self.return_altitude_m);
        let climb = (cruise_altitude - altitude_m) / self.climb_mps;
        let fast = (cruise_altitude - self.slow_below_m).max(0.0) / self.descent_mps;
        let slow = cruise_altitude.min(self.slow_below_m) / self.land_mps;
        climb
            + leg_time_s(distance_m, self.speed_mps, self.accel_mps2)
            + self.loiter_s
            + fast
            + slow
    }
}

/// A straight leg from rest to rest: accelerate, cruise, brake (a triangle when it is short).
fn leg_time_s(distance_m: f64, speed_mps: f64, accel_mps2: f64) -> f64 {
    let distance_m = distance_m.max(0.0);
    let ramp_m = speed_mps * speed_mps / accel_mps2;
    if distance_m >= ramp_m {
        distance_m / speed_mps + speed_mps / accel_mps2
    } else {
        2.0 * (distance_m / accel_mps2).sqrt()
    }
}

/// ArduCopter's defaults: WPNAV_SPEED 10 m/s, WPNAV_ACCEL 2.5, WPNAV_SPEED_UP 2.5,
/// WPNAV_SPEED_DN 1.5, LAND_SPEED 0.5, LAND_ALT_LOW 10 m, RTL_ALT 15 m, RTL_LOIT_TIME 5 s.
#[cfg(test)]
pub(crate) const ARDUCOPTER_DEFAULTS: ReturnProfile = ReturnProfile {
    speed_mps: 10.0,
    accel_mps2: 2.5,
    climb_mps: 2.5,
    descent_mps: 1.5,
    land_mps: 0.5,
    slow_below_m: 10.0,
    return_altitude_m: 15.0,
    loiter_s: 5.0,
};

#[cfg(test)]
mod tests {
    use super::*;
    const ARDUCOPTER: ReturnProfile = ARDUCOPTER_DEFAULTS;

    #[test]
    fn arducopter_from_221_m_at_20_m_takes_about_the_measured_minute() {
        // 221/10 + 10/2.5 = 26.1 s home, 5 s over it, 10 m at 1.5 and 10 m at 0.5 m/s.
        let t = ARDUCOPTER.time_home_s(221.0, 20.0);
        assert!((t - (26.1 + 5.0 + 10.0 / 1.5 + 20.0)).abs() < 1e-9, "{t}");
        // A real ArduCopter took 65 s; cruise and a 1 m/s descent alone would say 38 s.
        assert!(t > 55.0 && t < 65.0, "{t}");
    }

    #[test]
    fn below_the_return_altitude_it_climbs_first() {
        let low = ARDUCOPTER.time_home_s(100.0, 5.0);
        let at = ARDUCOPTER.time_home_s(100.0, 15.0);
        // 10 m up at 2.5 m/s, then the same descent from 15 m.
        assert!((low - at - 4.0).abs() < 1e-9, "{low} {at}");
    }

    #[test]
    fn a_short_leg_never_reaches_cruise() {
        // 10 m at 2.5 m/s²: 2 * sqrt(4) = 4 s, not 10/10 + 4 = 5 s.
        assert!((leg_time_s(10.0, 10.0, 2.5) - 4.0).abs() < 1e-9);
        assert!(leg_time_s(0.0, 10.0, 2.5).abs() < 1e-12);
    }

    #[test]
    fn the_unknown_autopilot_is_slower_than_either_default() {
        let px4 = ReturnProfile {
            speed_mps: 5.0,
            accel_mps2: 3.0,
            climb_mps: 3.0,
            descent_mps: 1.5,
            land_mps: 0.7,
            slow_below_m: 10.0,
            return_altitude_m: 60.0,
            loiter_s: 0.0,
        };
        for (d, h) in [(0.0, 20.0), (221.0, 20.0), (900.0, 80.0)] {
            let unknown = ReturnProfile::UNKNOWN_AUTOPILOT.time_home_s(d, h);
            assert!(unknown >= ARDUCOPTER.time_home_s(d, h) && unknown >= px4.time_home_s(d, h));
        }
    }

    #[test]
    fn broken_figures_are_not_valid() {
        assert!(ARDUCOPTER.is_valid() && ReturnProfile::UNKNOWN_AUTOPILOT.is_valid());
        for broken in [
            ReturnProfile {
                land_mps: 0.0,
                ..ARDUCOPTER
            },
            ReturnProfile {
                speed_mps: f64::NAN,
                ..ARDUCOPTER
            },
            ReturnProfile {
                loiter_s: -1.0,
                ..ARDUCOPTER
            },
            ReturnProfile {
                return_altitude_m: f64::INFINITY,
                ..ARDUCOPTER
            },
        ] {
            assert!(!broken.is_valid(), "{broken:?}");
        }
    }
}
