//! The daemon's configuration file (TOML). Every key has a default; unknown keys are errors.

use crate::logging::LogConfig;
use crate::mission::{FailsafeConfig, MissionConfig, ResumePolicy, SearchConfig};
use crate::report::ValidationConfig;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleConfig {
    /// MAVLink URL of the flight controller.
    pub url: String,
    /// Our MAVLink system id (the autopilot's, on a companion computer).
    pub system_id: u8,
    pub setpoint_rate_hz: f64,
    pub heartbeat_timeout_s: f64,
    pub command_timeout_s: f64,
    pub command_retries: u8,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self {
            url: "udpin:0.0.0.0:14540".into(),
            system_id: 1,
            setpoint_rate_hz: 20.0,
            heartbeat_timeout_s: 3.0,
            command_timeout_s: 1.0,
            command_retries: 3,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StateConfig {
    /// Where the mission record lives (systemd's StateDirectory).
    pub dir: PathBuf,
    /// A daemon restarted in flight carries on searching or returns home.
    pub resume: ResumePolicy,
}

impl Default for StateConfig {
    fn default() -> Self {
        Self {
            dir: PathBuf::from("/var/lib/sarpilot"),
            resume: ResumePolicy::Search,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShutdownAction {
    Return,
    Hold,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// Take off as soon as the preflight checks pass (field tests, simulation). Off, an
    /// operator's start command is needed.
    pub auto_start: bool,
    /// What a drone in the air is told when the daemon is stopped.
    pub on_shutdown: ShutdownAction,
    /// Let `auto_start` take off although the autopilot would not come home by itself if
    /// the daemon died (PX4 COM_OBL_RC_ACT not Return; ArduPilot without the companion-loss
    /// script running). Off, such a start is refused and the parameter to set is named.
    pub accept_unsafe_companion_loss: bool,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            auto_start: false,
            on_shutdown: ShutdownAction::Return,
            accept_unsafe_companion_loss: false,
        }
    }
}

/// The ground radio: a MAVLink connection of its own, the autopilot's routing, or both.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GroundConfig {
    /// MAVLink URL of the ground radio (`serial:/dev/ttyUSB0:57600` for a SiK radio,
    /// `udpin:0.0.0.0:14560`); empty for none.
    pub url: String,
    /// Take reports and commands the autopilot routes to us (component 191) over the
    /// vehicle link, for a radio on the autopilot's telemetry port.
    pub via_vehicle_link: bool,
    /// A 32-byte MAVLink 2 signing key (raw or 64 hex digits), mode 0600; empty for none.
    pub signing_key_file: PathBuf,
    /// Reject unsigned frames (needs a key). Wrongly signed and replayed frames are always
    /// rejected when there is a key.
    pub require_signing: bool,
    /// The link id in our signatures.
    pub signing_link_id: u8,
    /// SEARCH_STATUS to the ground, per second.
    pub status_rate_hz: f64,
}

impl Default for GroundConfig {
    fn default() -> Self {
        Self {
            url: String::new(),
            via_vehicle_link: true,
            signing_key_file: PathBuf::new(),
            require_signing: false,
            signing_link_id: 1,
            status_rate_hz: 1.0,
        }
    }
}

/// On-board inputs and outputs over iceoryx2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IpcConfig {
    pub enabled: bool,
    /// Services are `<root>/observer-reports`, `<root>/detections`, `<root>/image-detections`
    /// and `<root>/status`.
    pub service_root: String,
    /// Where iceoryx2 keeps its files; empty: its default, `/tmp/iceoryx2`.
    #[serde(default)]
    pub directory: String,
}

impl Default for IpcConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            service_root: "sarpilot".into(),
            directory: String::new(),
        }
    }
}

/// The world of one run of a simulator scenario, played beside the daemon (`sarpilot demo`):
/// the scenario's survivors and observers, their reports, its false alarms and its camera
/// rule, stepped as `sim` steps them (`sim::Stage`), so that the daemon flies over the very
/// world `sim --seed --run` does. The scenario's area must be the one the daemon searches,
/// with home at the scenario's take-off point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VirtualWorldConfig {
    /// A shipped scenario's name, or a scenario file (`.toml`).
    pub scenario: String,
    /// Which world: as `sim --seed N` and the run's number.
    #[serde(default)]
    pub seed: u64,
    #[serde(default)]
    pub run: u64,
    /// Survivors in the world; the scenario's number when absent.
    #[serde(default)]
    pub survivors: Option<u32>,
    /// In a fleet of `fleet_size` drones, observer k calls the drone of rank k mod
    /// `fleet_size` (as in `sim --drones`); this drone's rank, from 0.
    #[serde(default)]
    pub drone_rank: u32,
    #[serde(default = "one_u32")]
    pub fleet_size: u32,
}

fn one_u32() -> u32 {
    1
}

/// A simulated survivor and observer for field tests and the demo, as in the paper's physical
/// tests: seen by the camera when inside the footprint, reported by the observer when inside
/// its circle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VirtualSurvivorConfig {
    /// Start, metres east and north of home.
    #[serde(deserialize_with = "crate::geo::exactly_two")]
    pub start_m: [f64; 2],
    pub heading_deg: f64,
    pub speed_mps: f64,
    /// Observer position (east, north of home) and radius; no observer, no report.
    #[serde(default, deserialize_with = "crate::geo::maybe_exactly_two")]
    pub observer_m: Option<[f64; 2]>,
    #[serde(default = "default_observer_radius")]
    pub observer_radius_m: f64,
    /// Or: an observer reports the survivor, wherever they are, at this mission time.
    #[serde(default)]
    pub report_at_s: Option<f64>,
    /// Survivor seconds per mission second.
    #[serde(default = "one")]
    pub time_scale: f64,
    /// Whether the camera can see them; `false` exercises a search that finds nobody.
    #[serde(default = "yes")]
    pub visible: bool,
    /// How they move: the simulator's survivor model (`straight`, `wandering`, `drifting`).
    #[serde(default = "straight")]
    pub motion: crate::sim::scenario::Motion,
    /// Wandering: the heading's random walk, degrees per square root of a second.
    #[serde(default)]
    pub heading_noise_deg: f64,
    /// Drifting: where to (east, north of home).
    #[serde(default, deserialize_with = "crate::geo::maybe_exactly_two")]
    pub goal_m: Option<[f64; 2]>,
    /// Seed of the wandering's random walk.
    #[serde(default)]
    pub seed: u64,
}

fn straight() -> crate::sim::scenario::Motion {
    crate::sim::scenario::Motion::Straight
}

fn yes() -> bool {
    true
}

fn default_observer_radius() -> f64 {
    30.0
}

fn one() -> f64 {
    1.0
}

/// The on-board camera whose detections arrive as boxes in an image
/// (`<root>/image-detections`): its calibration, how it is mounted, and how well the pose
/// it is placed from is known.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Place image detections on the ground; off, they are dropped with a log line.
    pub enabled: bool,
    /// The calibrated resolution.
    pub width_px: u32,
    pub height_px: u32,
    /// Horizontal field of view, used when `fx_px` is 0 (square pixels, centred).
    pub horizontal_fov_deg: f64,
    /// Focal lengths and principal point from a calibration, pixels; 0: from the field of
    /// view and the image's centre.
    pub fx_px: f64,
    pub fy_px: f64,
    pub cx_px: f64,
    pub cy_px: f64,
    /// The camera on the body (forward, right, down): Z-Y-X Euler angles, degrees. Pitch -90
    /// looks straight down, the image's top toward the nose.
    pub mount_roll_deg: f64,
    pub mount_pitch_deg: f64,
    pub mount_yaw_deg: f64,
    /// Point the camera by GIMBAL_DEVICE_ATTITUDE_STATUS while one is heard (within 1 s);
    /// the mount otherwise.
    pub gimbal: bool,
    /// 1-sigma of the height above the ground: the altitude estimate and the terrain.
    pub altitude_sigma_m: f64,
    /// 1-sigma of the camera's pointing: the autopilot's attitude and the mount's calibration.
    pub attitude_sigma_deg: f64,
    /// 1-sigma of the detection's place in the image.
    pub pixel_sigma_px: f64,
    /// Rays shallower than this below the horizon are refused.
    pub min_depression_deg: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            width_px: 640,
            height_px: 512,
            horizontal_fov_deg: 50.0,
            fx_px: 0.0,
            fy_px: 0.0,
            cx_px: 0.0,
            cy_px: 0.0,
            mount_roll_deg: 0.0,
            mount_pitch_deg: -90.0,
            mount_yaw_deg: 0.0,
            gimbal: false,
            altitude_sigma_m: 1.0,
            attitude_sigma_deg: 2.0,
            pixel_sigma_px: 2.0,
            min_depression_deg: 10.0,
        }
    }
}

impl CameraConfig {
    /// The pinhole model: the calibration if given, else from the field of view.
    pub fn intrinsics(&self) -> crate::camera::Intrinsics {
        let mut i = crate::camera::Intrinsics::from_horizontal_fov(
            self.width_px,
            self.height_px,
            self.horizontal_fov_deg,
        );
        if self.fx_px > 0.0 {
            i.fx = self.fx_px;
            i.fy = if self.fy_px > 0.0 {
                self.fy_px
            } else {
                self.fx_px
            };
        }
        if self.cx_px > 0.0 {
            i.cx = self.cx_px;
        }
        if self.cy_px > 0.0 {
            i.cy = self.cy_px;
        }
        i
    }

    pub fn camera(&self) -> crate::camera::Camera {
        crate::camera::Camera {
            intrinsics: self.intrinsics(),
            uncertainty: crate::camera::Uncertainty {
                height_m: self.altitude_sigma_m,
                attitude_rad: self.attitude_sigma_deg.to_radians(),
                pixel_px: self.pixel_sigma_px,
            },
            min_depression_deg: self.min_depression_deg,
        }
    }

    /// The camera in the body frame.
    pub fn mount(&self) -> crate::camera::Rotation {
        crate::camera::Attitude::from_degrees(
            self.mount_roll_deg,
            self.mount_pitch_deg,
            self.mount_yaw_deg,
        )
        .rotation()
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let within = within_range;
        within("camera.width_px", f64::from(self.width_px), 16.0, 16_384.0)?;
        within(
            "camera.height_px",
            f64::from(self.height_px),
            16.0,
            16_384.0,
        )?;
        within(
            "camera.horizontal_fov_deg",
            self.horizontal_fov_deg,
            1.0,
            170.0,
        )?;
        let (w, h) = (f64::from(self.width_px), f64::from(self.height_px));
        for (key, v, hi) in [
            ("camera.fx_px", self.fx_px, 100.0 * w),
            ("camera.fy_px", self.fy_px, 100.0 * w),
            ("camera.cx_px", self.cx_px, w),
            ("camera.cy_px", self.cy_px, h),
        ] {
            within(key, v, 0.0, hi)?;
        }
        if self.fy_px > 0.0 && self.fx_px == 0.0 {
            return Err(ConfigError::Invalid {
                key: "camera.fy_px",
                reason: "needs fx_px: a calibration gives both (fy_px = 0: square pixels)".into(),
            });
        }
        within("camera.mount_roll_deg", self.mount_roll_deg, -180.0, 180.0)?;
        within("camera.mount_pitch_deg", self.mount_pitch_deg, -90.0, 90.0)?;
        within("camera.mount_yaw_deg", self.mount_yaw_deg, -180.0, 180.0)?;
        within("camera.altitude_sigma_m", self.altitude_sigma_m, 0.0, 100.0)?;
        within(
            "camera.attitude_sigma_deg",
            self.attitude_sigma_deg,
            0.0,
            30.0,
        )?;
        within("camera.pixel_sigma_px", self.pixel_sigma_px, 0.0, 100.0)?;
        within(
            "camera.min_depression_deg",
            self.min_depression_deg,
            1.0,
            89.0,
        )
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DaemonConfig {
    #[serde(default)]
    pub vehicle: VehicleConfig,
    #[serde(default)]
    pub search: SearchConfig,
    #[serde(default)]
    pub failsafe: FailsafeConfig,
    #[serde(default)]
    pub state: StateConfig,
    #[serde(default)]
    pub control: ControlConfig,
    #[serde(default)]
    pub log: LogConfig,
    #[serde(default)]
    pub ground: GroundConfig,
    #[serde(default)]
    pub ipc: IpcConfig,
    #[serde(default)]
    pub reports: ValidationConfig,
    /// Searching with other drones over Zenoh; off by default.
    #[serde(default)]
    pub fleet: crate::fleet::FleetConfig,
    #[serde(default)]
    pub camera: CameraConfig,
    /// How a detection is confirmed by the operator.
    #[serde(default)]
    pub detection: crate::mission::DetectionConfig,
    pub virtual_survivor: Option<VirtualSurvivorConfig>,
    pub virtual_world: Option<VirtualWorldConfig>,
}

fn key_error(error: config::ConfigError) -> ConfigError {
    ConfigError::Layer(
        error
            .to_string()
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" "),
    )
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A wrong type or an unknown key, as the `config` crate names it.
    #[error("{0}")]
    Layer(String),
    #[error("{path}: {reason}")]
    File { path: String, reason: String },
    #[error("{key}: {reason}")]
    Invalid { key: &'static str, reason: String },
}

/// `key`'s value within its plausible range ([`crate::bounds::within`]).
fn within_range(key: &'static str, value: f64, low: f64, high: f64) -> Result<(), ConfigError> {
    crate::bounds::within(value, low, high).map_err(|reason| ConfigError::Invalid { key, reason })
}

/// The environment prefix: `SARPILOT__SECTION__KEY=value` overrides `[section] key`.
pub const ENV_PREFIX: &str = "SARPILOT";

impl DaemonConfig {
    /// Built-in defaults, then the file (if any), then `SARPILOT__SECTION__KEY` variables.
    pub fn load(path: Option<&std::path::Path>) -> Result<Self, ConfigError> {
        let text = match path {
            Some(path) => Some(
                std::fs::read_to_string(path).map_err(|e| ConfigError::File {
                    path: path.display().to_string(),
                    reason: e.to_string(),
                })?,
            ),
            None => None,
        };
        Self::layered(text.as_deref(), std::env::vars())
    }

    /// A config from TOML text alone (no environment).
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        Self::layered(Some(text), std::iter::empty())
    }

    /// The layering itself, with the environment given explicitly (for tests).
    pub fn layered(
        text: Option<&str>,
        env: impl IntoIterator<Item = (String, String)>,
    ) -> Result<Self, ConfigError> {
        use config::{Config, Environment, File, FileFormat};
        let defaults = Config::try_from(&DaemonConfig::default()).map_err(key_error)?;
        let mut builder = Config::builder().add_source(defaults);
        if let Some(text) = text {
            builder = builder.add_source(File::from_str(text, FileFormat::Toml));
        }
        let env: config::Map<String, String> = env
            .into_iter()
            .filter(|(k, _)| k.starts_with(&format!("{ENV_PREFIX}__")))
            .collect();
        builder = builder.add_source(
            Environment::with_prefix(ENV_PREFIX)
                .prefix_separator("__")
                .separator("__")
                .try_parsing(true)
                .source(Some(env)),
        );
        let config: DaemonConfig = builder
            .build()
            .and_then(|c| c.try_deserialize())
            .map_err(key_error)?;
        config.validate()?;
        Ok(config)
    }

    /// The ground link's signing, from the key file if one is set (it must be mode 0600).
    pub fn signing(&self) -> Result<crate::vehicle::Signing, ConfigError> {
        let g = &self.ground;
        if g.signing_key_file.as_os_str().is_empty() {
            return Ok(crate::vehicle::Signing::none());
        }
        let key =
            crate::vehicle::load_key(&g.signing_key_file).map_err(|e| ConfigError::Invalid {
                key: "ground.signing_key_file",
                reason: e.to_string(),
            })?;
        Ok(crate::vehicle::Signing::new(
            key,
            g.signing_link_id,
            g.require_signing,
        ))
    }

    pub fn mission(&self) -> MissionConfig {
        MissionConfig {
            search: self.search.clone(),
            failsafe: self.failsafe.clone(),
            reports: self.reports.clone(),
        }
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let invalid = |key, reason: &str| ConfigError::Invalid {
            key,
            reason: reason.to_string(),
        };
        let within = within_range;
        let v = &self.vehicle;
        within(
            "vehicle.heartbeat_timeout_s",
            v.heartbeat_timeout_s,
            0.5,
            60.0,
        )?;
        within("vehicle.command_timeout_s", v.command_timeout_s, 0.05, 30.0)?;
        if v.system_id == 0 {
            return Err(invalid(
                "vehicle.system_id",
                "must be between 1 and 255 (0 is broadcast)",
            ));
        }
        if !(5.0..=50.0).contains(&v.setpoint_rate_hz) {
            return Err(invalid(
                "vehicle.setpoint_rate_hz",
                "must be between 5 and 50",
            ));
        }
        within(
            "vehicle.command_retries",
            f64::from(v.command_retries),
            0.0,
            10.0,
        )?;
        if let Err(reason) = check_link_url(&v.url) {
            return Err(invalid("vehicle.url", &reason));
        }
        let s = &self.search;
        within("search.max_area_km2", s.max_area_km2, 0.001, 1000.0)?;
        within("search.max_transit_m", s.max_transit_m, 0.0, 50_000.0)?;
        within("search.no_fly_margin_m", s.no_fly_margin_m, 0.0, 200.0)?;
        if s.area == crate::mission::AreaSource::File && s.area_file.trim().is_empty() {
            return Err(invalid(
                "search.area_file",
                "must name the GeoJSON file when area = \"file\"",
            ));
        }
        if !s
            .origin_m
            .iter()
            .all(|v| v.is_finite() && v.abs() <= 100_000.0)
        {
            return Err(invalid(
                "search.origin_m",
                "must be within 100 km of home, east and north",
            ));
        }
        within("search.width_m", s.width_m, 1.0, 100_000.0)?;
        within("search.height_m", s.height_m, 1.0, 100_000.0)?;
        within("search.cell_m", s.cell_m, 0.5, 1_000.0)?;
        // A drawn area (fence, file) is checked when it arrives; the configured rectangle is
        // known now, and held to the same limits, so a slip in `origin_m` cannot send the
        // drone kilometres away.
        if s.area == crate::mission::AreaSource::Rectangle {
            s.rectangle()
                .and_then(|area| area.check_site(crate::geo::Vec2::ZERO, &s.area_limits()))
                .map_err(|e| invalid("search", &e.to_string()))?;
        }
        within("search.altitude_m", s.altitude_m, 1.0, 500.0)?;
        within("search.cruise_speed_mps", s.cruise_speed_mps, 0.5, 40.0)?;
        within(
            "search.acceptance_radius_m",
            s.acceptance_radius_m,
            0.1,
            50.0,
        )?;
        within("search.turn_accel_mps2", s.turn_accel_mps2, 0.1, 20.0)?;
        within("search.found_hover_s", s.found_hover_s, 0.0, 3_600.0)?;
        if let crate::mission::Survivors::Count(n) = s.survivors
            && !(1..=10_000).contains(&n)
        {
            return Err(invalid(
                "search.survivors",
                "must be between 1 and 10000, or \"unknown\"",
            ));
        }
        let d = &self.detection;
        within(
            "detection.confirm_altitude_m",
            d.confirm_altitude_m,
            2.0,
            500.0,
        )?;
        within(
            "detection.confirm_timeout_s",
            d.confirm_timeout_s,
            1.0,
            3_600.0,
        )?;
        within(
            "detection.false_alarm_ttl_s",
            d.false_alarm_ttl_s,
            0.0,
            86_400.0,
        )?;
        within("detection.placed_sigma_m", d.placed_sigma_m, 0.1, 1_000.0)?;
        if s.observers.len() > crate::mission::MAX_OBSERVERS {
            return Err(invalid("search.observers", "lists more than 256 observers"));
        }
        for o in &s.observers {
            if !o
                .position_m
                .iter()
                .all(|v| v.is_finite() && v.abs() <= 100_000.0)
            {
                return Err(invalid(
                    "search.observers",
                    "a position_m is not within 100 km of home",
                ));
            }
            within("search.observers", o.radius_m, 1.0, 10_000.0)?;
        }
        s.belief
            .validate()
            .map_err(|(key, reason)| ConfigError::Invalid { key, reason })?;
        s.grid().map_err(|e| ConfigError::Invalid {
            key: "search",
            reason: e.to_string(),
        })?;
        let f = &self.failsafe;
        within(
            "failsafe.flight_time_limit_s",
            f.flight_time_limit_s,
            1.0,
            86_400.0,
        )?;
        within(
            "failsafe.position_timeout_s",
            f.position_timeout_s,
            0.1,
            60.0,
        )?;
        within(
            "failsafe.geofence_margin_m",
            f.geofence_margin_m,
            0.0,
            10_000.0,
        )?;
        if !(0.0..100.0).contains(&f.battery_reserve_percent) {
            return Err(invalid(
                "failsafe.battery_reserve_percent",
                "must be in [0, 100)",
            ));
        }
        if !matches!(
            self.log.level.as_str(),
            "error" | "warn" | "info" | "debug" | "trace"
        ) {
            return Err(invalid(
                "log.level",
                "must be error, warn, info, debug or trace",
            ));
        }
        within(
            "failsafe.link_regained_grace_s",
            f.link_regained_grace_s,
            0.0,
            600.0,
        )?;
        // 0 disables it.
        within(
            "failsafe.ground_link_timeout_s",
            f.ground_link_timeout_s,
            0.0,
            3_600.0,
        )?;
        within(
            "failsafe.battery_drain_percent_per_min",
            f.battery_drain_percent_per_min,
            0.1,
            100.0,
        )?;
        let g = &self.ground;
        if !g.url.is_empty()
            && let Err(reason) = check_link_url(&g.url)
        {
            return Err(invalid("ground.url", &reason));
        }
        if g.require_signing && g.signing_key_file.as_os_str().is_empty() {
            return Err(invalid(
                "ground.require_signing",
                "needs ground.signing_key_file",
            ));
        }
        if !(0.1..=10.0).contains(&g.status_rate_hz) {
            return Err(invalid(
                "ground.status_rate_hz",
                "must be between 0.1 and 10",
            ));
        }
        if self.ipc.enabled
            && (self.ipc.service_root.trim().is_empty()
                || iceoryx2::prelude::ServiceName::new(&format!(
                    "{}/status",
                    self.ipc.service_root
                ))
                .is_err())
        {
            return Err(invalid(
                "ipc.service_root",
                "not a valid iceoryx2 service name",
            ));
        }
        if !(self.ipc.directory.is_empty() || self.ipc.directory.starts_with('/')) {
            return Err(invalid(
                "ipc.directory",
                "must be an absolute path, or empty",
            ));
        }
        let r = &self.reports;
        for (key, value, lo, hi) in [
            ("reports.area_margin_m", r.area_margin_m, 0.0, 10_000.0),
            ("reports.max_future_s", r.max_future_s, 0.0, 60.0),
            ("reports.max_age_s", r.max_age_s, 1.0, 86_400.0),
            ("reports.min_interval_s", r.min_interval_s, 0.0, 600.0),
            ("reports.max_speed_mps", r.max_speed_mps, 0.0, 50.0),
        ] {
            within(key, value, lo, hi)?;
        }
        if !(0.0..=1.0).contains(&r.min_detection_confidence) {
            return Err(invalid(
                "reports.min_detection_confidence",
                "must be between 0 and 1",
            ));
        }
        // A full table is searched for the sender silent longest on every new one.
        if !(1..=65_536).contains(&r.max_senders) {
            return Err(invalid(
                "reports.max_senders",
                "must be between 1 and 65536",
            ));
        }
        if let Some(vs) = &self.virtual_survivor {
            for (key, [east, north]) in [
                ("virtual_survivor.start_m", vs.start_m),
                (
                    "virtual_survivor.observer_m",
                    vs.observer_m.unwrap_or_default(),
                ),
                ("virtual_survivor.goal_m", vs.goal_m.unwrap_or_default()),
            ] {
                within(key, east, -100_000.0, 100_000.0)?;
                within(key, north, -100_000.0, 100_000.0)?;
            }
            within("virtual_survivor.heading_deg", vs.heading_deg, 0.0, 360.0)?;
            within("virtual_survivor.speed_mps", vs.speed_mps, 0.0, 50.0)?;
            within(
                "virtual_survivor.observer_radius_m",
                vs.observer_radius_m,
                0.1,
                100_000.0,
            )?;
            within("virtual_survivor.time_scale", vs.time_scale, 0.01, 1_000.0)?;
            if let Some(at_s) = vs.report_at_s {
                within("virtual_survivor.report_at_s", at_s, 0.0, 86_400.0)?;
            }
            within(
                "virtual_survivor.heading_noise_deg",
                vs.heading_noise_deg,
                0.0,
                180.0,
            )?;
        }
        if let Some(world) = &self.virtual_world {
            if let Err(e) = crate::sim::Scenario::load(&world.scenario) {
                return Err(invalid("virtual_world.scenario", &e.to_string()));
            }
            if let Some(n) = world.survivors
                && !(1..=100).contains(&n)
            {
                return Err(invalid(
                    "virtual_world.survivors",
                    "must be between 1 and 100",
                ));
            }
            if !(1..=64).contains(&world.fleet_size) || world.drone_rank >= world.fleet_size {
                return Err(invalid(
                    "virtual_world.drone_rank",
                    "must be below fleet_size, which is 1 to 64",
                ));
            }
            if self.virtual_survivor.is_some() {
                return Err(invalid(
                    "virtual_world",
                    "plays its own survivors: not with [virtual_survivor]",
                ));
            }
        }
        self.camera.validate()?;
        if self.fleet.enabled {
            self.fleet
                .validate()
                .map_err(|reason| ConfigError::Invalid {
                    key: "fleet",
                    reason,
                })?;
        }
        Ok(())
    }

    /// The fleet's files, when it is on: its key (readable by sarpilot alone, 32 bytes) and
    /// its Zenoh configuration file. Checked on the real file system, apart from
    /// [`Self::validate`].
    pub fn check_fleet(&self) -> Result<(), ConfigError> {
        if !self.fleet.enabled {
            return Ok(());
        }
        self.fleet
            .check_files()
            .map_err(|(key, reason)| ConfigError::Invalid { key, reason })
    }

    /// The state directory must be one sarpilot can write its record into: an existing
    /// directory we can create a file in, or a path whose nearest existing ancestor is one
    /// (the record store creates the rest). Checked on the real file system, so apart from
    /// [`Self::validate`].
    pub fn check_state_dir(&self) -> Result<(), ConfigError> {
        let dir = &self.state.dir;
        let unwritable = |reason: String| ConfigError::Invalid {
            key: "state.dir",
            reason,
        };
        if dir.as_os_str().is_empty() {
            return Err(unwritable("must be a directory".into()));
        }
        let existing = dir
            .ancestors()
            .find(|a| a.exists())
            .unwrap_or(std::path::Path::new("/"));
        if !existing.is_dir() {
            return Err(unwritable(format!(
                "{} is not a directory",
                existing.display()
            )));
        }
        let probe = existing.join(format!(".sarpilot-write-check-{}", std::process::id()));
        std::fs::write(&probe, b"")
            .and_then(|()| std::fs::remove_file(&probe))
            .map_err(|e| unwritable(format!("cannot write in {}: {e}", existing.display())))
    }
}

/// A link URL as the mavlink crate spells it, with a real port or baud rate: the crate
/// accepts `udpout:127.0.0.1:99999` and `udpin::`, then retries them for ever.
fn check_link_url(url: &str) -> Result<(), String> {
    const FORMS: &str = "udpin:HOST:PORT, udpout:HOST:PORT, tcpin:HOST:PORT, tcpout:HOST:PORT or serial:DEVICE:BAUD";
    let (kind, rest) = url
        .split_once(':')
        .ok_or_else(|| format!("not a MAVLink address ({FORMS})"))?;
    let (place, number) = rest
        .rsplit_once(':')
        .ok_or_else(|| format!("{url}: no port or baud rate ({FORMS})"))?;
    match kind {
        "udpin" | "udpout" | "udpbcast" | "tcpin" | "tcpout" => {
            if place.is_empty() {
                return Err(format!("{url}: no host"));
            }
            match number.parse::<u16>() {
                Ok(port) if port > 0 => {}
                _ => return Err(format!("{url}: the port must be 1 to 65535")),
            }
        }
        "serial" => {
            if place.is_empty() {
                return Err(format!("{url}: no device"));
            }
            match number.parse::<u32>() {
                Ok(baud) if (1_200..=12_000_000).contains(&baud) => {}
                _ => return Err(format!("{url}: the baud rate must be 1200 to 12000000")),
            }
        }
        _ => return Err(format!("not a MAVLink address ({FORMS})")),
    }
    mavlink::ConnectionAddress::parse_address(url)
        .map(drop)
        .map_err(|e| format!("{url}: {e}"))
}
