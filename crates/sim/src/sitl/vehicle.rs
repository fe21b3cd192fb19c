//! The simulated autopilot's vehicle and its rules, without I/O: arming checks, take-off,
//! external control with PX4's pre-stream and offboard-loss rules, autonomous and stick-flown
//! holds, return and land, an EKF origin away from home, a pilot on the remote, a capped
//! climb and a reboot.

use super::modes::{Autopilot, ModeBehaviour};
use super::parameters::Parameters;
use sarpilot_core::geo::Vec2;
use sarpilot_core::kinematics::PointMass;
use sarpilot_mavlink::dialect::{MavCmd, MavResult};

#[derive(Debug, Clone)]
pub struct VehicleParams {
    pub autopilot: Autopilot,
    pub max_speed_mps: f64,
    pub max_accel_mps2: f64,
    pub climb_rate_mps: f64,
    /// Descent toward a lower target (not a landing: the parameters set that).
    pub land_rate_mps: f64,
    /// Sim seconds from boot until GPS has a fix and the EKF an origin: arming is refused,
    /// and there is no local position nor home, before.
    pub startup_s: f64,
    /// Flight time on a full battery, sim seconds.
    pub endurance_s: f64,
    /// PX4 COM_OF_LOSS_T: setpoint silence that ends OFFBOARD.
    pub offboard_loss_s: f64,
    /// PX4 refuses OFFBOARD until setpoints have streamed this long.
    pub offboard_prestream_s: f64,
    /// After offboard loss PX4 holds this long (COM_FAIL_ACT_T), then takes COM_OBL_RC_ACT.
    pub failsafe_hold_s: f64,
    /// The autopilot's own pre-arm checks pass this long after GPS and the EKF are ready
    /// (a real one converges its estimator, checks its sensors): arming is refused before,
    /// and SYS_STATUS says so.
    pub prearm_delay_s: f64,
    /// The autopilot's parameters: the return's speeds, altitude and wait, the landing's
    /// descent.
    pub parameters: Parameters,
    /// PX4 MIS_TAKEOFF_ALT, taken when NAV_TAKEOFF's altitude is NaN.
    pub default_takeoff_altitude_m: f64,
    /// Home altitude above mean sea level (PX4's take-off altitude is AMSL).
    pub home_alt_m: f64,
    /// Where the vehicle stands in the EKF frame (north, east metres from the EKF origin,
    /// the first GPS fix): home is set there at arming, so home is not the origin.
    pub home_ned: [f64; 2],
    /// A vertical geofence (GF_MAX_VER_DIST, FENCE_ALT_MAX): no climb above this, metres
    /// above home.
    pub max_altitude_m: Option<f64>,
    /// A stick-flown mode with no transmitter reads a low throttle: the descent rate
    /// (ArduCopter PILOT_SPEED_DN, 2.5 m/s by default).
    pub no_rc_descent_mps: f64,
    /// The next take-offs that stall on the ground: NAV_TAKEOFF is accepted and the motors
    /// spin, but the vehicle does not lift off (a failed motor, a prop, a tether).
    pub take_off_stalls: u32,
    /// An armed vehicle that has not left the ground is disarmed by the autopilot after this
    /// long (PX4 COM_DISARM_PRFLT, ArduCopter DISARM_DELAY: 10 s by default).
    pub ground_disarm_s: f64,
}

impl VehicleParams {
    pub fn new(autopilot: Autopilot) -> Self {
        Self {
            autopilot,
            max_speed_mps: 12.0,
            max_accel_mps2: 3.0,
            climb_rate_mps: 3.0,
            land_rate_mps: 1.0,
            startup_s: match autopilot {
                Autopilot::Px4 => 2.0,
                // SITL takes about 40 s to an EKF origin; a shorter wait keeps tests quick
                // while still making "ask again" necessary.
                Autopilot::ArduCopter => 8.0,
            },
            endurance_s: 25.0 * 60.0,
            offboard_loss_s: 1.0,
            offboard_prestream_s: 1.0,
            failsafe_hold_s: 3.0,
            prearm_delay_s: 2.0,
            parameters: {
                let mut parameters = Parameters::defaults(autopilot);
                // Set as the README asks (above the search altitude, a return when the
                // companion dies), lower than PX4's 60 m default; ArduCopter's WPNAV_SPEED
                // matches the airframe's 12 m/s, and it runs the companion-loss script.
                let set = match autopilot {
                    Autopilot::Px4 => parameters
                        .set("RTL_RETURN_ALT", 15.0)
                        .and_then(|()| parameters.set("COM_OBL_RC_ACT", 3.0)),
                    Autopilot::ArduCopter => {
                        parameters.install_companion_loss_script();
                        parameters.set("WPNAV_SPEED", 1200.0)
                    }
                };
                debug_assert!(set.is_ok());
                parameters
            },
            default_takeoff_altitude_m: 2.5,
            home_alt_m: 0.0,
            home_ned: [14.0, -9.0],
            max_altitude_m: None,
            no_rc_descent_mps: 2.5,
            take_off_stalls: 0,
            ground_disarm_s: 10.0,
        }
    }
}

/// What the vehicle is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Activity {
    OnGround,
    TakingOff {
        altitude_m: f64,
    },
    /// Following position targets (OFFBOARD / GUIDED).
    External,
    Holding,
    /// In a stick-flown mode.
    PilotFlying,
    Returning,
    /// Over home at the end of the return, waiting before the descent.
    ReturnLoiter {
        until_s: f64,
    },
    Landing,
}

/// The simulated vehicle. Positions are local NED metres from the EKF origin.
#[derive(Debug, Clone)]
pub struct SimVehicle {
    pub params: VehicleParams,
    /// Sim seconds since boot.
    pub time_s: f64,
    pub armed: bool,
    /// The autopilot's own mode number, as HEARTBEAT carries it.
    pub custom_mode: u32,
    /// A transmitter is on and the pilot has the sticks (centred: the vehicle holds).
    pub rc_present: bool,
    horizontal: PointMass,
    pub down_m: f64,
    pub vertical_mps: f64,
    target: Option<[f64; 3]>,
    /// The target's velocity feed-forward, north and east (zero for a position-only one).
    target_velocity: [f64; 2],
    hold_point: [f64; 3],
    activity: Activity,
    flight_time_s: f64,
    /// Wall-clock setpoint stream: when it started and the latest one, seconds.
    stream_started: Option<f64>,
    last_setpoint: Option<f64>,
    failsafe_since: Option<f64>,
    /// Armed on the ground since then (sim seconds), for the autopilot's own disarm.
    armed_on_ground_since: Option<f64>,
    /// STATUSTEXT lines waiting to be sent.
    pub notices: Vec<String>,
    /// Roll, pitch, yaw (rad) and their rates (rad/s), as ATTITUDE carries them.
    attitude: [f64; 3],
    attitude_rates: [f64; 3],
}

impl SimVehicle {
    pub fn new(mut params: VehicleParams) -> Self {
        params.parameters.boot();
        let [n, e] = params.home_ned;
        let horizontal =
            PointMass::new(Vec2::new(n, e), params.max_speed_mps, params.max_accel_mps2);
        Self {
            custom_mode: params.autopilot.boot_mode(),
            params,
            time_s: 0.0,
            armed: false,
            rc_present: false,
            horizontal,
            down_m: 0.0,
            vertical_mps: 0.0,
            target: None,
            target_velocity: [0.0; 2],
            hold_point: [0.0; 3],
            activity: Activity::OnGround,
            flight_time_s: 0.0,
            stream_started: None,
            last_setpoint: None,
            failsafe_since: None,
            armed_on_ground_since: None,
            notices: Vec::new(),
            attitude: [0.0; 3],
            attitude_rates: [0.0; 3],
        }
    }

    /// The same airframe after a power cycle: on the ground where it was, disarmed, in the
    /// boot mode, the EKF starting again. Battery use is kept.
    pub fn rebooted(&self) -> Self {
        let mut params = self.params.clone();
        let [n, e, _] = self.position_ned();
        params.home_ned = [n, e];
        let mut fresh = Self::new(params);
        fresh.flight_time_s = self.flight_time_s;
        fresh
    }

    /// GPS has a fix and the EKF an origin.
    pub fn ready(&self) -> bool {
        self.time_s >= self.params.startup_s
    }

    /// The autopilot's own pre-arm checks pass (always while armed, as both report it).
    pub fn prearm_ok(&self) -> bool {
        self.armed
            || (self.time_s >= self.params.startup_s + self.params.prearm_delay_s
                && self.battery_fraction() > 0.05)
    }

    /// The offboard-loss timeout: PX4's COM_OF_LOSS_T.
    fn offboard_loss_s(&self) -> f64 {
        match self.params.autopilot {
            Autopilot::Px4 => self
                .params
                .parameters
                .get("COM_OF_LOSS_T")
                .map_or(self.params.offboard_loss_s, f64::from),
            Autopilot::ArduCopter => self.params.offboard_loss_s,
        }
    }

    fn behaviour(&self) -> Option<ModeBehaviour> {
        self.params.autopilot.behaviour(self.custom_mode)
    }

    /// North, east, down from the EKF origin.
    pub fn position_ned(&self) -> [f64; 3] {
        // The point mass's Vec2 here is (x north, y east), to keep NED in one place.
        [
            self.horizontal.position.x,
            self.horizontal.position.y,
            self.down_m,
        ]
    }

    /// Home in the EKF frame: north, east, down.
    pub fn home_ned(&self) -> [f64; 3] {
        let [n, e] = self.params.home_ned;
        [n, e, 0.0]
    }

    pub fn velocity_ned(&self) -> [f64; 3] {
        [
            self.horizontal.velocity.x,
            self.horizontal.velocity.y,
            self.vertical_mps,
        ]
    }

    pub fn altitude_m(&self) -> f64 {
        -self.down_m
    }

    /// Roll, pitch and yaw, radians: a multicopter tilts toward its horizontal acceleration
    /// (pitch nose down to speed up northward, roll right wing down eastward); the nose stays
    /// north, as the daemon's setpoints leave yaw to the autopilot.
    pub fn attitude(&self) -> [f64; 3] {
        self.attitude
    }

    /// The attitude's rates, rad/s.
    pub fn attitude_rates(&self) -> [f64; 3] {
        self.attitude_rates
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

    fn enter(&mut self, behaviour: ModeBehaviour, activity: Activity) {
        self.enter_mode(self.params.autopilot.mode_for(behaviour), activity);
    }

    fn enter_mode(&mut self, custom_mode: u32, activity: Activity) {
        if self.custom_mode != custom_mode {
            self.notice(format!("mode {custom_mode}"));
        }
        self.custom_mode = custom_mode;
        self.activity = activity;
        // LAND lands where it is (both autopilots hold that point horizontally while they
        // descend); a hold or a stick-flown mode holds where it was entered.
        if matches!(
            activity,
            Activity::Holding | Activity::PilotFlying | Activity::Landing
        ) {
            self.hold_point = self.position_ned();
        }
    }

    /// The pilot flips the mode switch on the remote: a stick-flown mode, sticks centred.
    pub fn pilot_takes_over(&mut self) {
        self.rc_present = true;
        let mode = self.params.autopilot.mode_for(ModeBehaviour::Pilot);
        let activity = if self.on_ground() {
            Activity::OnGround
        } else {
            Activity::PilotFlying
        };
        self.notice("RC: pilot took control");
        self.enter_mode(mode, activity);
    }

    /// The pilot flips the switch back to OFFBOARD / GUIDED. PX4 refuses without a setpoint
    /// stream, as it would a companion's request.
    pub fn pilot_gives_back(&mut self, wall_s: f64) -> MavResult {
        let mode = self.params.autopilot.mode_for(ModeBehaviour::FollowTargets);
        self.set_mode(mode, wall_s)
    }

    /// A SET_POSITION_TARGET_LOCAL_NED, at wall-clock time `wall_s`: a position, and a
    /// velocity feed-forward north and east (zero when the message ignores velocity).
    pub fn setpoint(&mut self, ned: [f64; 3], velocity_ne: [f64; 2], wall_s: f64) {
        if !(ned.iter().chain(&velocity_ne).all(|v| v.is_finite())) {
            return;
        }
        let continuing = self
            .last_setpoint
            .is_some_and(|last| wall_s - last <= self.offboard_loss_s());
        if !continuing {
            self.stream_started = Some(wall_s);
        }
        self.last_setpoint = Some(wall_s);
        // Outside OFFBOARD / GUIDED a target is not flown; GUIDED takes the latest when
        // entered, PX4 only what streams after.
        self.target = Some(ned);
        self.target_velocity = velocity_ne;
    }

    /// A COMMAND_LONG; the result goes back in COMMAND_ACK.
    pub fn command(&mut self, command: MavCmd, params: [f32; 7], wall_s: f64) -> MavResult {
        use MavCmd::*;
        match command {
            MAV_CMD_COMPONENT_ARM_DISARM => self.arm_disarm(params[0] >= 0.5),
            MAV_CMD_NAV_TAKEOFF => self.take_off(params[6]),
            MAV_CMD_DO_SET_MODE => {
                let mode = self
                    .params
                    .autopilot
                    .mode_from_set_mode(params[1], params[2]);
                self.set_mode(mode, wall_s)
            }
            MAV_CMD_NAV_RETURN_TO_LAUNCH => {
                let mode = self.params.autopilot.mode_for(ModeBehaviour::Return);
                self.set_mode(mode, wall_s)
            }
            MAV_CMD_NAV_LAND => {
                let mode = self.params.autopilot.mode_for(ModeBehaviour::Land);
                self.set_mode(mode, wall_s)
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        }
    }

    fn refuse(&mut self, why: &str) -> MavResult {
        self.notice(why.to_string());
        MavResult::MAV_RESULT_DENIED
    }

    fn arm_disarm(&mut self, arm: bool) -> MavResult {
        if arm {
            if self.armed {
                return MavResult::MAV_RESULT_ACCEPTED;
            }
            if !self.prearm_ok() {
                // As each says it: PX4's commander answers TEMPORARILY_REJECTED after its
                // health report, ArduPilot FAILED after its "PreArm:" lines.
                let (why, result) = match (self.params.autopilot, self.ready()) {
                    (_, _) if self.battery_fraction() <= 0.05 => {
                        ("Arming denied: battery low", MavResult::MAV_RESULT_DENIED)
                    }
                    (Autopilot::Px4, _) => (
                        "Arming denied: Resolve system health failures first",
                        MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                    ),
                    (Autopilot::ArduCopter, false) => {
                        ("PreArm: GPS 1: Need 3D Fix", MavResult::MAV_RESULT_FAILED)
                    }
                    (Autopilot::ArduCopter, true) => (
                        "PreArm: Need Position Estimate",
                        MavResult::MAV_RESULT_FAILED,
                    ),
                };
                self.notice(why);
                return result;
            }
            // Home is where the vehicle is armed.
            let [n, e, _] = self.position_ned();
            self.params.home_ned = [n, e];
            self.armed = true;
            self.armed_on_ground_since = Some(self.time_s);
            self.notice("Armed");
            MavResult::MAV_RESULT_ACCEPTED
        } else {
            if !self.on_ground() {
                return self.refuse("Disarm denied: in the air");
            }
            self.armed = false;
            MavResult::MAV_RESULT_ACCEPTED
        }
    }

    fn capped(&self, altitude_m: f64) -> f64 {
        self.params
            .max_altitude_m
            .map_or(altitude_m, |cap| altitude_m.min(cap))
    }

    fn take_off(&mut self, param7: f32) -> MavResult {
        // ArduCopter answers FAILED where `do_user_takeoff` says no (GCS_MAVLink_Copter.cpp),
        // PX4's Commander TEMPORARILY_REJECTED where the take-off mode cannot be entered.
        let autopilot = self.params.autopilot;
        let refused = match autopilot {
            Autopilot::ArduCopter => MavResult::MAV_RESULT_FAILED,
            Autopilot::Px4 => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        };
        if !self.armed {
            self.notice("Takeoff denied: not armed");
            return refused;
        }
        if !self.on_ground() {
            self.notice("Takeoff denied: already flying");
            return refused;
        }
        if autopilot == Autopilot::ArduCopter
            && self.behaviour() != Some(ModeBehaviour::FollowTargets)
        {
            self.notice("Takeoff denied: not in GUIDED");
            return refused;
        }
        // ArduPilot: altitude above home. PX4: above mean sea level, NaN for the default.
        let requested = match autopilot {
            Autopilot::ArduCopter => f64::from(param7),
            Autopilot::Px4 => f64::from(param7) - self.params.home_alt_m,
        };
        let altitude_m = if requested.is_finite() && requested > 0.0 {
            requested
        } else {
            self.params.default_takeoff_altitude_m
        };
        let behaviour = match autopilot {
            Autopilot::Px4 => ModeBehaviour::TakeOff,
            Autopilot::ArduCopter => ModeBehaviour::FollowTargets,
        };
        if self.params.take_off_stalls > 0 {
            // Accepted and spinning, in the take-off mode, but still on the ground.
            self.params.take_off_stalls -= 1;
            self.enter(behaviour, Activity::OnGround);
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        let [n, e, _] = self.position_ned();
        let altitude_m = self.capped(altitude_m);
        self.target = Some([n, e, -altitude_m]);
        self.target_velocity = [0.0; 2];
        self.enter(behaviour, Activity::TakingOff { altitude_m });
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// A SET_MODE (no acknowledgement: the message has none).
    pub fn set_mode_from_ground(&mut self, custom_mode: u32, wall_s: f64) {
        let _ = self.set_mode(custom_mode, wall_s);
    }

    fn set_mode(&mut self, custom_mode: u32, wall_s: f64) -> MavResult {
        let Some(behaviour) = self.params.autopilot.behaviour(custom_mode) else {
            return self.refuse("Mode change denied: unsupported mode");
        };
        let on_ground = self.on_ground();
        let activity = match behaviour {
            ModeBehaviour::FollowTargets => {
                if self.params.autopilot == Autopilot::Px4 {
                    let streaming = match (self.stream_started, self.last_setpoint) {
                        (Some(start), Some(last)) => {
                            wall_s - last <= self.offboard_loss_s()
                                && last - start >= self.params.offboard_prestream_s
                        }
                        _ => false,
                    };
                    if !streaming {
                        // Commander: a mode whose requirements fail is TEMPORARILY_REJECTED.
                        self.notice("Offboard denied: no setpoint stream");
                        return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
                    }
                } else {
                    // GUIDED starts by holding where it is.
                    self.target = None;
                }
                self.failsafe_since = None;
                if on_ground {
                    Activity::OnGround
                } else {
                    Activity::External
                }
            }
            ModeBehaviour::TakeOff => return MavResult::MAV_RESULT_UNSUPPORTED,
            ModeBehaviour::Hold if on_ground => Activity::OnGround,
            ModeBehaviour::Hold => Activity::Holding,
            ModeBehaviour::Pilot => {
                if self.params.autopilot == Autopilot::Px4 && !self.rc_present {
                    return self.refuse("Mode change denied: no manual control input");
                }
                if on_ground {
                    Activity::OnGround
                } else {
                    Activity::PilotFlying
                }
            }
            ModeBehaviour::Return if on_ground => {
                return self.refuse("Return denied: on the ground");
            }
            ModeBehaviour::Return => Activity::Returning,
            ModeBehaviour::Land if on_ground => return self.refuse("Land denied: on the ground"),
            ModeBehaviour::Land => Activity::Landing,
        };
        self.enter_mode(custom_mode, activity);
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// Advances sim time by `dt`; `wall_s` is the wall clock for the setpoint-stream rules.
    pub fn step(&mut self, dt: f64, wall_s: f64) {
        self.time_s += dt;
        if self.armed && !self.on_ground() {
            self.flight_time_s += dt;
        }
        self.ground_disarm_rule();
        self.offboard_loss_rule(wall_s);
        let [n, e, d] = self.position_ned();
        let here = Vec2::new(n, e);
        let mut descent_rate = self.params.land_rate_mps;
        let (horizontal_target, down_target) = match self.activity {
            Activity::OnGround => (None, 0.0),
            Activity::TakingOff { altitude_m } => {
                if -d >= altitude_m - 0.1 {
                    match self.params.autopilot {
                        Autopilot::Px4 => self.enter(ModeBehaviour::Hold, Activity::Holding),
                        Autopilot::ArduCopter => {
                            self.target = None;
                            self.enter(ModeBehaviour::FollowTargets, Activity::External);
                        }
                    }
                }
                (Some(here), -altitude_m)
            }
            Activity::External => match self.target {
                Some([tn, te, td]) => (Some(Vec2::new(tn, te)), -self.capped(-td)),
                None => (Some(here), d),
            },
            Activity::Holding => {
                let [hn, he, hd] = self.hold_point;
                (Some(Vec2::new(hn, he)), hd)
            }
            Activity::PilotFlying if self.rc_present => {
                let [hn, he, hd] = self.hold_point;
                (Some(Vec2::new(hn, he)), hd)
            }
            Activity::PilotFlying => {
                // Throttle stick absent: the climb-rate demand is the full descent rate.
                descent_rate = self.params.no_rc_descent_mps;
                let [hn, he, _] = self.hold_point;
                (Some(Vec2::new(hn, he)), 0.0)
            }
            Activity::Returning => {
                let [hn, he, _] = self.home_ned();
                let home = Vec2::new(hn, he);
                let altitude = (-d).max(self.capped(self.params.parameters.return_altitude_m()));
                if -d < altitude - 0.5 {
                    (Some(here), -altitude)
                } else if here.distance(home) > 0.5 {
                    (Some(home), -altitude)
                } else {
                    // The return's descent is flown over home (ArduPilot's RTL lands on its
                    // return target, PX4's RTL on the home position), not where it drifts;
                    // first it waits there (RTL_LOIT_TIME, RTL_LAND_DELAY).
                    self.activity = Activity::ReturnLoiter {
                        until_s: self.time_s + self.params.parameters.return_loiter_s(),
                    };
                    self.hold_point = [hn, he, d];
                    (Some(home), d)
                }
            }
            Activity::ReturnLoiter { until_s } => {
                if self.time_s >= until_s {
                    self.activity = Activity::Landing;
                }
                let [hn, he, hd] = self.hold_point;
                (Some(Vec2::new(hn, he)), hd)
            }
            Activity::Landing => {
                descent_rate = self.params.parameters.landing_descent_mps(-d);
                let [hn, he, _] = self.hold_point;
                (Some(Vec2::new(hn, he)), 0.0)
            }
        };
        // The return flies at its own speed (RTL_SPEED, MPC_XY_CRUISE), everything else up
        // to the airframe's.
        self.horizontal.max_speed = match self.activity {
            Activity::Returning => self
                .params
                .max_speed_mps
                .min(self.params.parameters.return_speed_mps()),
            _ => self.params.max_speed_mps,
        };
        // A position controller adds the target's velocity to its position loop (PX4
        // PositionControl, ArduPilot AC_PosControl): only in OFFBOARD / GUIDED, on our target.
        let feed_forward = match (self.activity, self.target) {
            (Activity::External, Some(_)) => {
                let [n, e] = self.target_velocity;
                Vec2::new(n, e)
            }
            _ => Vec2::ZERO,
        };
        let velocity_before = self.horizontal.velocity;
        self.horizontal
            .step_following(horizontal_target, feed_forward, dt);
        self.tilt(
            (self.horizontal.velocity - velocity_before) * (1.0 / dt),
            dt,
        );
        let rate = if down_target > self.down_m {
            descent_rate
        } else if self.activity == Activity::Returning {
            self.params.parameters.return_climb_mps()
        } else {
            self.params.climb_rate_mps
        };
        let climb = (down_target - self.down_m).clamp(-rate * dt, rate * dt);
        self.vertical_mps = climb / dt;
        self.down_m = (self.down_m + climb).min(0.0);
        let descending = matches!(self.activity, Activity::Landing | Activity::PilotFlying);
        if self.armed && !self.on_ground() && descending && self.down_m >= -0.05 {
            let hard = self.vertical_mps > 1.5;
            self.down_m = 0.0;
            self.horizontal.velocity = Vec2::ZERO;
            self.vertical_mps = 0.0;
            self.activity = Activity::OnGround;
            // The land detector disarms.
            self.armed = false;
            self.notice(if hard {
                "Crashed: hit the ground, disarmed"
            } else {
                "Landed, disarmed"
            });
        }
        if self.armed && self.battery_fraction() <= 0.0 && !self.is_landing() && !self.on_ground() {
            self.notice("Battery empty: landing");
            self.enter(ModeBehaviour::Land, Activity::Landing);
        }
    }

    /// Both autopilots disarm an armed vehicle that has not taken off within a while (PX4
    /// Commander's auto preflight disarm, ArduCopter's `auto_disarm_check`).
    fn ground_disarm_rule(&mut self) {
        if !(self.armed && self.on_ground()) {
            self.armed_on_ground_since = None;
            return;
        }
        let since = *self.armed_on_ground_since.get_or_insert(self.time_s);
        if self.time_s - since >= self.params.ground_disarm_s {
            self.armed = false;
            self.armed_on_ground_since = None;
            self.notice(match self.params.autopilot {
                Autopilot::Px4 => "Disarmed by auto preflight disarming",
                Autopilot::ArduCopter => "Disarming motors",
            });
        }
    }

    /// Toward the attitude that gives the horizontal acceleration `a` (north, east), yaw
    /// held: an attitude loop takes a fraction of a second, it does not jump.
    fn tilt(&mut self, a: Vec2, dt: f64) {
        const G: f64 = 9.806_65;
        const TIME_CONSTANT_S: f64 = 0.15;
        let pitch = -a.x.atan2(G);
        let roll = (a.y * pitch.cos()).atan2(G);
        let k = (dt / TIME_CONSTANT_S).min(1.0);
        let [r, p, y] = self.attitude;
        let next = [r + (roll - r) * k, p + (pitch - p) * k, y];
        for ((rate, to), from) in self.attitude_rates.iter_mut().zip(next).zip(self.attitude) {
            *rate = (to - from) / dt;
        }
        self.attitude = next;
    }

    /// PX4: setpoints silent for COM_OF_LOSS_T in OFFBOARD means hold, then COM_OBL_RC_ACT
    /// (failsafe.cpp), each told in a STATUSTEXT as PX4's failsafe framework does.
    fn offboard_loss_rule(&mut self, wall_s: f64) {
        if self.params.autopilot != Autopilot::Px4 {
            return;
        }
        if self.activity == Activity::External {
            let silent = self
                .last_setpoint
                .is_none_or(|last| wall_s - last > self.offboard_loss_s());
            if silent {
                self.notice(format!(
                    "Failsafe activated: entering Hold for {:.0} seconds",
                    self.params.failsafe_hold_s
                ));
                self.failsafe_since = Some(self.time_s);
                self.enter(ModeBehaviour::Hold, Activity::Holding);
            }
        }
        if let Some(since) = self.failsafe_since
            && self.activity == Activity::Holding
            && self.time_s - since >= self.params.failsafe_hold_s
        {
            self.failsafe_since = None;
            self.notice("Failsafe activated");
            let action = self.params.parameters.get("COM_OBL_RC_ACT").unwrap_or(0.0);
            match action as i32 {
                3 => self.enter(ModeBehaviour::Return, Activity::Returning),
                // Land; Terminate and Disarm are not modelled beyond coming down.
                4 | 6 | 7 => self.enter(ModeBehaviour::Land, Activity::Landing),
                5 => {}
                // Position, Altitude, Stabilized: stick-flown, and with no remote it descends.
                _ => self.enter(ModeBehaviour::Pilot, Activity::PilotFlying),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::modes::{copter, px4};
    use super::*;

    const PX4_OFFBOARD: [f32; 7] = [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    const COPTER_GUIDED: [f32; 7] = [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0];

    fn ready(autopilot: Autopilot) -> SimVehicle {
        let mut v = SimVehicle::new(VehicleParams::new(autopilot));
        while !v.prearm_ok() {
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
                v.setpoint(sp, [0.0; 2], *wall);
            }
            v.step(0.02, *wall);
        }
    }

    /// An ArduCopter in GUIDED, armed and at `altitude` m.
    fn copter_flying(altitude: f32, wall: &mut f64) -> SimVehicle {
        let mut v = ready(Autopilot::ArduCopter);
        v.command(MavCmd::MAV_CMD_DO_SET_MODE, COPTER_GUIDED, *wall);
        arm(&mut v, *wall);
        let takeoff = [0., 0., 0., 0., 0., 0., altitude];
        assert_eq!(
            v.command(MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff, *wall),
            MavResult::MAV_RESULT_ACCEPTED
        );
        run(&mut v, f64::from(altitude) / 2.0 + 2.0, wall, None);
        v
    }

    #[test]
    fn arming_waits_for_the_prearm_checks_after_gps_and_refuses_as_each_autopilot() {
        let mut v = SimVehicle::new(VehicleParams::new(Autopilot::Px4));
        assert_eq!(arm(&mut v, 0.0), MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
        assert!(v.notices.iter().any(|n| n.starts_with("Arming denied")));
        // GPS and home, but the checks still running: refused, and SYS_STATUS says so.
        while !v.ready() {
            v.step(0.02, 0.0);
        }
        assert!(!v.prearm_ok());
        assert_eq!(arm(&mut v, 0.0), MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
        let mut v = ready(Autopilot::Px4);
        assert_eq!(arm(&mut v, 0.0), MavResult::MAV_RESULT_ACCEPTED);
        assert!(v.armed && v.prearm_ok());
        let mut copter = SimVehicle::new(VehicleParams::new(Autopilot::ArduCopter));
        assert_eq!(arm(&mut copter, 0.0), MavResult::MAV_RESULT_FAILED);
        assert!(copter.notices.iter().any(|n| n.starts_with("PreArm:")));
    }

    #[test]
    fn px4_offboard_needs_a_prestream_and_falls_back_on_loss() {
        let mut v = ready(Autopilot::Px4);
        let home = v.home_ned();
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
        assert_eq!(
            v.custom_mode,
            px4::custom_mode(px4::MAIN_AUTO, px4::AUTO_LOITER)
        );
        assert_eq!(
            v.command(MavCmd::MAV_CMD_DO_SET_MODE, PX4_OFFBOARD, wall),
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        );
        run(&mut v, 0.5, &mut wall, Some([0.0, 0.0, -10.0]));
        assert_eq!(
            v.command(MavCmd::MAV_CMD_DO_SET_MODE, PX4_OFFBOARD, wall),
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        );
        run(&mut v, 0.7, &mut wall, Some([0.0, 0.0, -10.0]));
        assert_eq!(
            v.command(MavCmd::MAV_CMD_DO_SET_MODE, PX4_OFFBOARD, wall),
            MavResult::MAV_RESULT_ACCEPTED
        );
        run(&mut v, 10.0, &mut wall, Some([50.0, 20.0, -10.0]));
        let [n, e, _] = v.position_ned();
        assert!((n - 50.0).abs() < 1.0 && (e - 20.0).abs() < 1.0, "{n} {e}");
        // Stop streaming: hold after 1 s, return after 3 s more, land at home, disarm.
        run(&mut v, 1.5, &mut wall, None);
        assert_eq!(v.behaviour(), Some(ModeBehaviour::Hold));
        run(&mut v, 3.0, &mut wall, None);
        assert_eq!(v.behaviour(), Some(ModeBehaviour::Return));
        run(&mut v, 60.0, &mut wall, None);
        assert!(v.on_ground() && !v.armed);
        let [n, e, _] = v.position_ned();
        assert!(Vec2::new(n - home[0], e - home[1]).length() < 1.0);
    }

    #[test]
    fn home_is_away_from_the_ekf_origin_and_return_goes_home() {
        let mut wall = 0.0;
        let mut v = copter_flying(10.0, &mut wall);
        let home = v.home_ned();
        assert!(Vec2::new(home[0], home[1]).length() > 5.0, "{home:?}");
        v.setpoint([-30.0, 10.0, -10.0], [0.0; 2], wall);
        run(&mut v, 12.0, &mut wall, None);
        v.command(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [0.0; 7], wall);
        run(&mut v, 60.0, &mut wall, None);
        let [n, e, _] = v.position_ned();
        assert!(v.on_ground() && !v.armed);
        assert!((n - home[0]).abs() < 1.0 && (e - home[1]).abs() < 1.0);
    }

    #[test]
    fn ardupilot_takes_off_in_guided_and_follows_targets() {
        let mut wall = 0.0;
        let mut v = copter_flying(8.0, &mut wall);
        assert!((v.down_m + 8.0).abs() < 0.2);
        // GUIDED keeps the last target with no stream (no offboard-loss rule).
        v.setpoint([-30.0, 10.0, -8.0], [0.0; 2], wall);
        run(&mut v, 12.0, &mut wall, None);
        let [n, e, _] = v.position_ned();
        assert!((n + 30.0).abs() < 1.0 && (e - 10.0).abs() < 1.0);
    }

    #[test]
    fn ardupilot_loiter_with_no_transmitter_descends_and_brake_holds() {
        let mut wall = 0.0;
        let mut v = copter_flying(20.0, &mut wall);
        let loiter = [1.0, copter::LOITER as f32, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(
            v.command(MavCmd::MAV_CMD_DO_SET_MODE, loiter, wall),
            MavResult::MAV_RESULT_ACCEPTED
        );
        run(&mut v, 2.0, &mut wall, None);
        assert!(v.altitude_m() < 16.0, "{}", v.altitude_m());
        run(&mut v, 10.0, &mut wall, None);
        assert!(v.on_ground());
        assert!(v.notices.iter().any(|n| n.contains("Crashed")));

        let mut v = copter_flying(20.0, &mut wall);
        let brake = [1.0, copter::BRAKE as f32, 0.0, 0.0, 0.0, 0.0, 0.0];
        v.command(MavCmd::MAV_CMD_DO_SET_MODE, brake, wall);
        run(&mut v, 10.0, &mut wall, None);
        assert!((v.altitude_m() - 20.0).abs() < 0.2);
    }

    #[test]
    fn a_pilot_takeover_holds_on_the_sticks_and_px4_wants_a_stream_to_give_back() {
        let mut v = ready(Autopilot::Px4);
        let mut wall = 0.0;
        arm(&mut v, wall);
        v.command(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0., 0., 0., f32::NAN, f32::NAN, f32::NAN, 10.0],
            wall,
        );
        run(&mut v, 6.0, &mut wall, Some([0.0, 0.0, -10.0]));
        v.command(MavCmd::MAV_CMD_DO_SET_MODE, PX4_OFFBOARD, wall);
        v.pilot_takes_over();
        assert_eq!(v.behaviour(), Some(ModeBehaviour::Pilot));
        run(&mut v, 5.0, &mut wall, None);
        assert!((v.altitude_m() - 10.0).abs() < 0.3, "sticks centred hold");
        assert_eq!(
            v.pilot_gives_back(wall),
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        );
        run(&mut v, 1.5, &mut wall, Some([0.0, 0.0, -10.0]));
        assert_eq!(v.pilot_gives_back(wall), MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(v.behaviour(), Some(ModeBehaviour::FollowTargets));
    }

    #[test]
    fn a_vertical_geofence_caps_the_climb() {
        let mut params = VehicleParams::new(Autopilot::Px4);
        params.max_altitude_m = Some(12.0);
        let mut v = SimVehicle::new(params);
        while !v.prearm_ok() {
            v.step(0.02, 0.0);
        }
        let mut wall = 0.0;
        arm(&mut v, wall);
        v.command(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0., 0., 0., f32::NAN, f32::NAN, f32::NAN, 20.0],
            wall,
        );
        run(&mut v, 15.0, &mut wall, None);
        assert!((v.altitude_m() - 12.0).abs() < 0.2, "{}", v.altitude_m());
        assert_eq!(v.behaviour(), Some(ModeBehaviour::Hold));
    }

    #[test]
    fn a_reboot_forgets_everything_but_where_it_stands() {
        let mut wall = 0.0;
        let v = copter_flying(10.0, &mut wall);
        let rebooted = v.rebooted();
        assert!(!rebooted.armed && rebooted.on_ground() && !rebooted.ready());
        assert_eq!(rebooted.custom_mode, copter::STABILIZE);
    }

    #[test]
    fn battery_drains_with_flight_time() {
        let mut wall = 0.0;
        let mut v = ready(Autopilot::ArduCopter);
        v.params.endurance_s = 100.0;
        v.command(MavCmd::MAV_CMD_DO_SET_MODE, COPTER_GUIDED, wall);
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
