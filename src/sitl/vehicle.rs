//! The simulated autopilot's vehicle and its rules, without I/O: arming checks, take-off,
//! external control with PX4's pre-stream and offboard-loss rules, hold, return and land.

use crate::dialect::{MavCmd, MavResult};
use crate::geo::Vec2;
use crate::kinematics::PointMass;
use crate::vehicle::{Flavour, FlightMode};

#[derive(Debug, Clone)]
pub struct VehicleParams {
    pub flavour: Flavour,
    pub max_speed_mps: f64,
    pub max_accel_mps2: f64,
    pub climb_rate_mps: f64,
    pub land_rate_mps: f64,
    /// Sim seconds until GPS and EKF are ready and arming is allowed.
    pub startup_s: f64,
    /// Flight time on a full battery, sim seconds.
    pub endurance_s: f64,
    /// PX4 COM_OF_LOSS_T: setpoint silence that ends OFFBOARD.
    pub offboard_loss_s: f64,
    /// PX4 refuses OFFBOARD until setpoints have streamed this long.
    pub offboard_prestream_s: f64,
    /// After offboard loss PX4 holds this long, then returns.
    pub failsafe_hold_s: f64,
    pub return_altitude_m: f64,
    pub default_takeoff_altitude_m: f64,
    /// Home altitude above mean sea level (PX4's take-off altitude is AMSL).
    pub home_alt_m: f64,
}

impl VehicleParams {
    pub fn new(flavour: Flavour) -> Self {
        Self {
            flavour,
            max_speed_mps: 12.0,
            max_accel_mps2: 3.0,
            climb_rate_mps: 3.0,
            land_rate_mps: 1.0,
            startup_s: 2.0,
            endurance_s: 25.0 * 60.0,
            offboard_loss_s: 1.0,
            offboard_prestream_s: 1.0,
            failsafe_hold_s: 3.0,
            return_altitude_m: 15.0,
            default_takeoff_altitude_m: 10.0,
            home_alt_m: 0.0,
        }
    }
}

/// What the autopilot is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Activity {
    OnGround,
    TakingOff {
        altitude_m: f64,
    },
    /// Following position targets (OFFBOARD / GUIDED).
    External,
    Holding,
    Returning,
    Landing,
}

/// The simulated vehicle. Positions are local NED metres from home.
#[derive(Debug, Clone)]
pub struct SimVehicle {
    pub params: VehicleParams,
    pub time_s: f64,
    pub armed: bool,
    pub mode: FlightMode,
    horizontal: PointMass,
    pub down_m: f64,
    pub vertical_mps: f64,
    target: Option<[f64; 3]>,
    hold_point: [f64; 3],
    activity: Activity,
    flight_time_s: f64,
    /// Wall-clock setpoint stream: when it started and the latest one, seconds.
    stream_started: Option<f64>,
    last_setpoint: Option<f64>,
    failsafe_since: Option<f64>,
    /// STATUSTEXT lines waiting to be sent.
    pub notices: Vec<String>,
}

impl SimVehicle {
    pub fn new(params: VehicleParams) -> Self {
        let horizontal = PointMass::new(Vec2::ZERO, params.max_speed_mps, params.max_accel_mps2);
        let mode = match params.flavour {
            Flavour::Px4 => FlightMode::Hold,
            Flavour::ArduPilot => FlightMode::Other(0),
        };
        Self {
            params,
            time_s: 0.0,
            armed: false,
            mode,
            horizontal,
            down_m: 0.0,
            vertical_mps: 0.0,
            target: None,
            hold_point: [0.0; 3],
            activity: Activity::OnGround,
            flight_time_s: 0.0,
            stream_started: None,
            last_setpoint: None,
            failsafe_since: None,
            notices: Vec::new(),
        }
    }

    pub fn ready(&self) -> bool {
        self.time_s >= self.params.startup_s
    }

    /// North, east, down.
    pub fn position_ned(&self) -> [f64; 3] {
        // Local frame Vec2 here is (x north, y east) to keep NED in one place.
        [
            self.horizontal.position.x,
            self.horizontal.position.y,
            self.down_m,
        ]
    }

    pub fn velocity_ned(&self) -> [f64; 3] {
        [
            self.horizontal.velocity.x,
            self.horizontal.velocity.y,
            self.vertical_mps,
        ]
    }

    pub fn battery_fraction(&self) -> f64 {
        (1.0 - self.flight_time_s / self.params.endurance_s).clamp(0.0, 1.0)
    }

    pub fn on_ground(&self) -> bool {
        self.activity == Activity::OnGround
    }

    pub fn is_landing(&self) -> bool {
        self.activity == Activity::Landing
    }

    pub fn is_taking_off(&self) -> bool {
        matches!(self.activity, Activity::TakingOff { .. })
    }

    fn notice(&mut self, text: impl Into<String>) {
        self.notices.push(text.into());
    }

    fn enter(&mut self, mode: FlightMode, activity: Activity) {
        if self.mode != mode {
            self.notice(format!("mode {mode:?}"));
        }
        self.mode = mode;
        self.activity = activity;
        if activity == Activity::Holding {
            self.hold_point = self.position_ned();
        }
    }

    /// A SET_POSITION_TARGET_LOCAL_NED, at wall-clock time `wall_s`.
    pub fn setpoint(&mut self, ned: [f64; 3], wall_s: f64) {
        if !ned.iter().all(|v| v.is_finite()) {
            return;
        }
        let continuing = self
            .last_setpoint
            .is_some_and(|last| wall_s - last <= self.params.offboard_loss_s);
        if !continuing {
            self.stream_started = Some(wall_s);
        }
        self.last_setpoint = Some(wall_s);
        self.target = Some(ned);
    }

    /// A COMMAND_LONG; the result goes back in COMMAND_ACK.
    pub fn command(&mut self, command: MavCmd, params: [f32; 7], wall_s: f64) -> MavResult {
        use MavCmd::*;
        match command {
            MAV_CMD_COMPONENT_ARM_DISARM => self.arm_disarm(params[0] >= 0.5),
            MAV_CMD_NAV_TAKEOFF => self.take_off(params[6]),
            MAV_CMD_DO_SET_MODE => {
                let custom = self
                    .params
                    .flavour
                    .custom_mode_from_params(params[1], params[2]);
                let mode = self.params.flavour.mode_of(custom);
                self.set_mode(mode, wall_s)
            }
            MAV_CMD_NAV_RETURN_TO_LAUNCH => self.set_mode(FlightMode::Return, wall_s),
            MAV_CMD_NAV_LAND => self.set_mode(FlightMode::Land, wall_s),
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        }
    }

    fn refuse(&mut self, why: &str) -> MavResult {
        self.notice(why.to_string());
        MavResult::MAV_RESULT_DENIED
    }

    fn arm_disarm(&mut self, arm: bool) -> MavResult {
        if arm {
            if !self.ready() {
                return self.refuse("Arming denied: GPS and EKF not ready");
            }
            if self.battery_fraction() <= 0.05 {
                return self.refuse("Arming denied: battery low");
            }
            if !self.armed {
                self.armed = true;
                self.notice("Armed");
            }
            MavResult::MAV_RESULT_ACCEPTED
        } else {
            if !self.on_ground() {
                return self.refuse("Disarm denied: in the air");
            }
            self.armed = false;
            MavResult::MAV_RESULT_ACCEPTED
        }
    }

    fn take_off(&mut self, param7: f32) -> MavResult {
        if !self.armed {
            return self.refuse("Takeoff denied: not armed");
        }
        if self.params.flavour == Flavour::ArduPilot && self.mode != FlightMode::External {
            return self.refuse("Takeoff denied: not in GUIDED");
        }
        // ArduPilot: altitude above home. PX4: above mean sea level, NaN for the default.
        let requested = match self.params.flavour {
            Flavour::ArduPilot => f64::from(param7),
            Flavour::Px4 => f64::from(param7) - self.params.home_alt_m,
        };
        let altitude_m = if requested.is_finite() && requested > 0.0 {
            requested
        } else {
            self.params.default_takeoff_altitude_m
        };
        let mode = match self.params.flavour {
            Flavour::Px4 => FlightMode::Takeoff,
            Flavour::ArduPilot => FlightMode::External,
        };
        let [n, e, _] = self.position_ned();
        self.target = Some([n, e, -altitude_m]);
        self.enter(mode, Activity::TakingOff { altitude_m });
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn set_mode(&mut self, mode: FlightMode, wall_s: f64) -> MavResult {
        match mode {
            FlightMode::External => {
                if self.params.flavour == Flavour::Px4 {
                    let streaming = match (self.stream_started, self.last_setpoint) {
                        (Some(start), Some(last)) => {
                            wall_s - last <= self.params.offboard_loss_s
                                && last - start >= self.params.offboard_prestream_s
                        }
                        _ => false,
                    };
                    if !streaming {
                        return self.refuse("Offboard denied: no setpoint stream");
                    }
                }
                let activity = if self.on_ground() {
                    Activity::OnGround
                } else {
                    Activity::External
                };
                self.failsafe_since = None;
                self.enter(FlightMode::External, activity);
            }
            FlightMode::Hold => {
                let activity = if self.on_ground() {
                    Activity::OnGround
                } else {
                    Activity::Holding
                };
                self.enter(FlightMode::Hold, activity);
            }
            FlightMode::Return => {
                if self.on_ground() {
                    return self.refuse("Return denied: on the ground");
                }
                self.enter(FlightMode::Return, Activity::Returning);
            }
            FlightMode::Land => {
                if self.on_ground() {
                    return self.refuse("Land denied: on the ground");
                }
                self.enter(FlightMode::Land, Activity::Landing);
            }
            FlightMode::Takeoff | FlightMode::Other(_) => {
                return MavResult::MAV_RESULT_UNSUPPORTED;
            }
        }
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// Advances sim time by `dt`; `wall_s` is the wall clock for the setpoint-stream rules.
    pub fn step(&mut self, dt: f64, wall_s: f64) {
        self.time_s += dt;
        if self.armed && !self.on_ground() {
            self.flight_time_s += dt;
        }
        self.offboard_loss_rule(wall_s);
        let [n, e, d] = self.position_ned();
        let (horizontal_target, down_target) = match self.activity {
            Activity::OnGround => (None, 0.0),
            Activity::TakingOff { altitude_m } => {
                if -d >= altitude_m - 0.1 {
                    match self.params.flavour {
                        Flavour::Px4 => self.enter(FlightMode::Hold, Activity::Holding),
                        Flavour::ArduPilot => self.enter(FlightMode::External, Activity::External),
                    }
                }
                (Some(Vec2::new(n, e)), -altitude_m)
            }
            Activity::External => match self.target {
                Some([tn, te, td]) => (Some(Vec2::new(tn, te)), td),
                None => (Some(Vec2::new(n, e)), d),
            },
            Activity::Holding => {
                let [hn, he, hd] = self.hold_point;
                (Some(Vec2::new(hn, he)), hd)
            }
            Activity::Returning => {
                let altitude = (-d).max(self.params.return_altitude_m);
                if -d < altitude - 0.5 {
                    (Some(Vec2::new(n, e)), -altitude)
                } else if Vec2::new(n, e).length() > 0.5 {
                    (Some(Vec2::ZERO), -altitude)
                } else {
                    self.enter(FlightMode::Land, Activity::Landing);
                    (Some(Vec2::ZERO), d)
                }
            }
            Activity::Landing => (Some(Vec2::new(n, e)), 0.0),
        };
        self.horizontal.step(horizontal_target, dt);
        let rate = if self.activity == Activity::Landing {
            self.params.land_rate_mps
        } else {
            self.params.climb_rate_mps
        };
        let climb = (down_target - self.down_m).clamp(-rate * dt, rate * dt);
        self.vertical_mps = climb / dt;
        self.down_m = (self.down_m + climb).min(0.0);
        if self.armed
            && !self.on_ground()
            && self.down_m >= -0.05
            && self.activity == Activity::Landing
        {
            self.down_m = 0.0;
            self.horizontal.velocity = Vec2::ZERO;
            self.vertical_mps = 0.0;
            self.activity = Activity::OnGround;
            self.armed = false;
            self.notice("Landed, disarmed");
        }
        if self.armed && self.battery_fraction() <= 0.0 && !self.is_landing() && !self.on_ground() {
            self.notice("Battery empty: landing");
            self.enter(FlightMode::Land, Activity::Landing);
        }
    }

    /// PX4: setpoints silent for COM_OF_LOSS_T in OFFBOARD means hold, then return.
    fn offboard_loss_rule(&mut self, wall_s: f64) {
        if self.params.flavour != Flavour::Px4 {
            return;
        }
        if self.mode == FlightMode::External && self.activity == Activity::External {
            let silent = self
                .last_setpoint
                .is_none_or(|last| wall_s - last > self.params.offboard_loss_s);
            if silent {
                self.notice("Failsafe: offboard lost, holding");
                self.failsafe_since = Some(self.time_s);
                self.enter(FlightMode::Hold, Activity::Holding);
            }
        }
        if let Some(since) = self.failsafe_since
            && self.activity == Activity::Holding
            && self.time_s - since >= self.params.failsafe_hold_s
        {
            self.failsafe_since = None;
            self.notice("Failsafe: returning");
            self.enter(FlightMode::Return, Activity::Returning);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ready(flavour: Flavour) -> SimVehicle {
        let mut v = SimVehicle::new(VehicleParams::new(flavour));
        for _ in 0..150 {
            v.step(0.02, 0.0);
        }
        v
    }

    fn arm(v: &mut SimVehicle, wall: f64) -> MavResult {
        v.command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0., 0., 0., 0., 0., 0.],
            wall,
        )
    }

    fn run(v: &mut SimVehicle, seconds: f64, wall: &mut f64, stream: Option<[f64; 3]>) {
        let steps = (seconds / 0.02) as usize;
        for i in 0..steps {
            *wall += 0.02;
            if let Some(sp) = stream
                && i % 2 == 0
            {
                v.setpoint(sp, *wall);
            }
            v.step(0.02, *wall);
        }
    }

    #[test]
    fn arming_waits_for_gps() {
        let mut v = SimVehicle::new(VehicleParams::new(Flavour::Px4));
        assert_eq!(
            v.command(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0., 0., 0., 0., 0., 0.],
                0.0
            ),
            MavResult::MAV_RESULT_DENIED
        );
        assert!(v.notices.iter().any(|n| n.contains("GPS")));
        let mut v = ready(Flavour::Px4);
        assert_eq!(
            v.command(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0., 0., 0., 0., 0., 0.],
                0.0
            ),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert!(v.armed);
    }

    #[test]
    fn px4_offboard_needs_a_prestream_and_falls_back_on_loss() {
        let mut v = ready(Flavour::Px4);
        let mut wall = 0.0;
        arm(&mut v, wall);
        assert_eq!(
            v.command(
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                [0., 0., 0., f32::NAN, f32::NAN, f32::NAN, 10.0],
                wall
            ),
            MavResult::MAV_RESULT_ACCEPTED
        );
        run(&mut v, 6.0, &mut wall, None);
        assert!((v.down_m + 10.0).abs() < 0.2, "{}", v.down_m);
        assert_eq!(v.mode, FlightMode::Hold);
        let (main, sub) = Flavour::Px4.set_mode_params(FlightMode::External);
        let offboard = [1.0, main, sub, 0., 0., 0., 0.];
        assert_eq!(
            v.command(MavCmd::MAV_CMD_DO_SET_MODE, offboard, wall),
            MavResult::MAV_RESULT_DENIED
        );
        run(&mut v, 0.5, &mut wall, Some([0.0, 0.0, -10.0]));
        assert_eq!(
            v.command(MavCmd::MAV_CMD_DO_SET_MODE, offboard, wall),
            MavResult::MAV_RESULT_DENIED
        );
        run(&mut v, 0.7, &mut wall, Some([0.0, 0.0, -10.0]));
        assert_eq!(
            v.command(MavCmd::MAV_CMD_DO_SET_MODE, offboard, wall),
            MavResult::MAV_RESULT_ACCEPTED
        );
        run(&mut v, 10.0, &mut wall, Some([50.0, 20.0, -10.0]));
        let [n, e, _] = v.position_ned();
        assert!((n - 50.0).abs() < 1.0 && (e - 20.0).abs() < 1.0, "{n} {e}");
        // Stop streaming: hold after 1 s, return after 3 s more, land at home, disarm.
        run(&mut v, 1.5, &mut wall, None);
        assert_eq!(v.mode, FlightMode::Hold);
        run(&mut v, 3.0, &mut wall, None);
        assert!(matches!(v.mode, FlightMode::Return | FlightMode::Land));
        run(&mut v, 60.0, &mut wall, None);
        assert!(v.on_ground() && !v.armed);
        assert!(Vec2::new(v.position_ned()[0], v.position_ned()[1]).length() < 1.0);
    }

    #[test]
    fn ardupilot_takes_off_in_guided_and_follows_targets() {
        let mut v = ready(Flavour::ArduPilot);
        let mut wall = 0.0;
        let (p2, p3) = Flavour::ArduPilot.set_mode_params(FlightMode::External);
        assert_eq!(
            v.command(
                MavCmd::MAV_CMD_DO_SET_MODE,
                [1.0, p2, p3, 0., 0., 0., 0.],
                wall
            ),
            MavResult::MAV_RESULT_ACCEPTED
        );
        arm(&mut v, wall);
        assert_eq!(
            v.command(
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                [0., 0., 0., 0., 0., 0., 8.0],
                wall
            ),
            MavResult::MAV_RESULT_ACCEPTED
        );
        run(&mut v, 4.0, &mut wall, None);
        assert!((v.down_m + 8.0).abs() < 0.2);
        // GUIDED keeps the last target with no stream (no offboard-loss rule).
        v.setpoint([-30.0, 10.0, -8.0], wall);
        run(&mut v, 12.0, &mut wall, None);
        let [n, e, _] = v.position_ned();
        assert!((n + 30.0).abs() < 1.0 && (e - 10.0).abs() < 1.0);
        assert_eq!(
            v.command(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7], wall),
            MavResult::MAV_RESULT_ACCEPTED
        );
        run(&mut v, 60.0, &mut wall, None);
        assert!(v.on_ground() && !v.armed);
    }

    #[test]
    fn battery_drains_with_flight_time() {
        let mut v = ready(Flavour::ArduPilot);
        let mut wall = 0.0;
        v.params.endurance_s = 100.0;
        let (p2, p3) = Flavour::ArduPilot.set_mode_params(FlightMode::External);
        v.command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, p2, p3, 0., 0., 0., 0.],
            wall,
        );
        arm(&mut v, wall);
        v.command(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0., 0., 0., 0., 0., 0., 5.0],
            wall,
        );
        run(&mut v, 50.0, &mut wall, None);
        assert!(
            (v.battery_fraction() - 0.5).abs() < 0.02,
            "{}",
            v.battery_fraction()
        );
    }
}
