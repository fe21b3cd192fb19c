//! Scenario files: TOML, every key checked, errors name the key and the reason.

use sarpilot_core::area::{Area, Zone};
use sarpilot_core::geo::Vec2;
use sarpilot_core::planner::{Grid, camera_footprint_m};
use serde::{Deserialize, Serialize};

/// Scenarios shipped inside the binary, by name.
pub const BUILT_IN: &[(&str, &str)] = &[
    (
        "paper-table-1.1-v0.6",
        include_str!("../../../scenarios/paper-table-1.1-v0.6.toml"),
    ),
    (
        "paper-table-1.1-v2.0",
        include_str!("../../../scenarios/paper-table-1.1-v2.0.toml"),
    ),
    (
        "paper-ros-18x18-v0.6",
        include_str!("../../../scenarios/paper-ros-18x18-v0.6.toml"),
    ),
    (
        "paper-ros-20x20-v0.6",
        include_str!("../../../scenarios/paper-ros-20x20-v0.6.toml"),
    ),
    (
        "paper-ros-18x18-v0.3",
        include_str!("../../../scenarios/paper-ros-18x18-v0.3.toml"),
    ),
    (
        "paper-ros-20x20-v0.3",
        include_str!("../../../scenarios/paper-ros-20x20-v0.3.toml"),
    ),
    (
        "noisy-reports-v2.0",
        include_str!("../../../scenarios/noisy-reports-v2.0.toml"),
    ),
    (
        "wandering-v1.0",
        include_str!("../../../scenarios/wandering-v1.0.toml"),
    ),
    (
        "far-start-a-v2.0",
        include_str!("../../../scenarios/far-start-a-v2.0.toml"),
    ),
    (
        "far-start-b-v2.0",
        include_str!("../../../scenarios/far-start-b-v2.0.toml"),
    ),
    (
        "drift-to-centre-v2.0",
        include_str!("../../../scenarios/drift-to-centre-v2.0.toml"),
    ),
    (
        "strong-wandering-v0.6",
        include_str!("../../../scenarios/strong-wandering-v0.6.toml"),
    ),
    (
        "stranded-v0.0",
        include_str!("../../../scenarios/stranded-v0.0.toml"),
    ),
    (
        "large-errors-v2.0",
        include_str!("../../../scenarios/large-errors-v2.0.toml"),
    ),
    (
        "few-observers-v0.6",
        include_str!("../../../scenarios/few-observers-v0.6.toml"),
    ),
    (
        "large-area-v2.0",
        include_str!("../../../scenarios/large-area-v2.0.toml"),
    ),
    (
        "river-bank-l-v1.0",
        include_str!("../../../scenarios/river-bank-l-v1.0.toml"),
    ),
    (
        "river-corridor-2km-v1.0",
        include_str!("../../../scenarios/river-corridor-2km-v1.0.toml"),
    ),
    (
        "no-fly-centre-v2.0",
        include_str!("../../../scenarios/no-fly-centre-v2.0.toml"),
    ),
    (
        "false-alarms-v0.6",
        include_str!("../../../scenarios/false-alarms-v0.6.toml"),
    ),
    (
        "three-survivors-v0.6",
        include_str!("../../../scenarios/three-survivors-v0.6.toml"),
    ),
];

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    #[error("{0}")]
    Syntax(String),
    #[error("{key}: {reason}")]
    Invalid { key: &'static str, reason: String },
    #[error("no built-in scenario {0:?} (built in: {1})")]
    Unknown(String, String),
}

/// At most this many survivors a scenario.
pub const MAX_SURVIVORS: u32 = 100;
/// At most this many false alarms expected over a run's area.
pub const MAX_FALSE_ALARMS: f64 = 100_000.0;

fn invalid(key: &'static str, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        key,
        reason: reason.into(),
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub area: AreaConfig,
    pub uav: UavConfig,
    pub survivor: SurvivorConfig,
    pub observers: ObserversConfig,
    /// What follows a detection: the confirming detour and the operator's answer.
    #[serde(default)]
    pub detection: DetectionConfig,
    #[serde(default)]
    pub sim: SimConfig,
}

/// The area: a rectangle `width_m` x `height_m` from (0, 0), or a polygon inside it with
/// no-fly zones, in metres from the rectangle's south-west corner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AreaConfig {
    pub width_m: f64,
    pub height_m: f64,
    /// The polygon searched, inside the rectangle; the whole rectangle when absent.
    #[serde(default)]
    pub polygon_m: Option<Vec<[f64; 2]>>,
    /// Where the drone must not fly.
    #[serde(default)]
    pub no_fly: Vec<NoFlyConfig>,
}

/// A no-fly zone: a polygon, or a circle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoFlyConfig {
    #[serde(default)]
    pub polygon_m: Option<Vec<[f64; 2]>>,
    #[serde(default)]
    pub centre_m: Option<[f64; 2]>,
    #[serde(default)]
    pub radius_m: Option<f64>,
}

/// How far the drone's legs keep from a no-fly zone in the simulator: the daemon's default.
pub fn no_fly_margin_m() -> f64 {
    sarpilot_core::mission::SearchConfig::default().no_fly_margin_m
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UavConfig {
    /// Take-off point, metres from the area's south-west corner.
    pub start_m: [f64; 2],
    pub max_speed_mps: f64,
    pub max_accel_mps2: f64,
    pub altitude_m: f64,
    pub fov_deg: f64,
    /// Ground footprint side; when absent, `2 * altitude * tan(fov / 2)`.
    pub footprint_m: Option<f64>,
    pub flight_time_s: f64,
    /// Chance that one look at a survivor inside the footprint sees them (0: never).
    #[serde(default = "one")]
    pub detection_probability: f64,
    /// False alarms per km² of ground the footprint passes over: debris, animals, warm
    /// stones the detector takes for a person. They lie at fixed places, drawn for each run
    /// (the same for every strategy), so flying over one again sees it again.
    #[serde(default)]
    pub false_alarms_per_km2: f64,
    /// Looks a second while the survivor is in the footprint.
    #[serde(default = "one")]
    pub looks_per_s: f64,
    /// A waypoint counts as reached within this distance; default half a footprint.
    pub acceptance_radius_m: Option<f64>,
    /// The autopilot the simulated vehicle plays, with its take-off and hand-over
    /// (`sarpilot sim --flavour` sets it for a whole comparison).
    #[serde(default)]
    pub autopilot: crate::sitl::Autopilot,
    /// The chance that one take-off stalls on the ground: the autopilot accepts NAV_TAKEOFF
    /// and spins up, the vehicle does not lift off, and the autopilot disarms it 10 s later.
    /// The mission gives the climb up after 8 s and tries again from preflight, as the daemon
    /// does. Drawn for each take-off from its own random stream.
    #[serde(default)]
    pub take_off_stall_probability: f64,
    /// A vertical geofence (PX4 GF_MAX_VER_DIST, ArduPilot FENCE_ALT_MAX), metres above home:
    /// a search altitude above it stalls the climb there, and the search flies below.
    #[serde(default)]
    pub ceiling_m: Option<f64>,
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Motion {
    /// Straight on the heading, stopping at the area's edge (the paper's model).
    Straight,
    /// Like straight, with the heading doing a random walk.
    Wandering,
    /// Toward `goal_m` (dry land), stopping there.
    Drifting,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurvivorConfig {
    /// Start point; random in the area when absent (or at an observer, see below).
    pub start_m: Option<[f64; 2]>,
    /// Start at the first observer's position (the paper's ROS setup).
    #[serde(default)]
    pub start_at_observer: bool,
    /// Heading; uniformly random when absent.
    pub heading_deg: Option<f64>,
    pub speed_mps: f64,
    #[serde(default = "straight")]
    pub motion: Motion,
    /// Wandering: standard deviation of the heading change over one second.
    #[serde(default)]
    pub heading_noise_deg: f64,
    /// Drifting: where the survivor heads for.
    pub goal_m: Option<[f64; 2]>,
    /// How many survivors; each is drawn as the first (a fixed start, goal or heading is
    /// every survivor's), and the search goes on until all are found.
    #[serde(default = "one_survivor")]
    pub survivors: u32,
}

fn one_survivor() -> u32 {
    1
}

/// What a nobody-answered detection becomes at the timeout (the daemon's
/// `[detection] on_unconfirmed`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Unconfirmed {
    /// Recorded, and the search goes on; its zone is not flown to again within the ttl.
    Continue,
    /// The drone holds over it until an answer comes (or the flight ends).
    Hold,
    /// Taken as a survivor found.
    Found,
}

/// A detection is a question to the operator: the drone flies over the point at
/// `confirm_altitude_m` and holds up to `confirm_timeout_s` for the answer. The defaults (an
/// operator who answers at once) make a detection a find at the moment it is seen, as
/// before the loop existed, so the scenarios that set none of this keep their figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectionConfig {
    /// The height of the confirming hold; the search altitude when absent.
    #[serde(default)]
    pub confirm_altitude_m: Option<f64>,
    /// How long the drone holds over a detection, once there, for the operator's answer.
    #[serde(default = "default_confirm_timeout")]
    pub confirm_timeout_s: f64,
    /// The hover over a confirmed survivor, for the ground team, before searching on.
    #[serde(default = "default_found_hover")]
    pub found_hover_s: f64,
    /// A rejected (or unanswered) detection's zone is not flown to again for this long.
    #[serde(default = "default_false_alarm_ttl")]
    pub false_alarm_ttl_s: f64,
    #[serde(default = "default_unconfirmed")]
    pub on_unconfirmed: Unconfirmed,
    /// Whether the operator answers at all.
    #[serde(default = "yes")]
    pub operator_answers: bool,
    /// From the detection reaching the ground to the operator's confirm or reject. The
    /// operator is never wrong: a survivor is confirmed, a false alarm rejected.
    #[serde(default)]
    pub operator_delay_s: f64,
}

impl Default for DetectionConfig {
    fn default() -> Self {
        Self {
            confirm_altitude_m: None,
            confirm_timeout_s: default_confirm_timeout(),
            found_hover_s: default_found_hover(),
            false_alarm_ttl_s: default_false_alarm_ttl(),
            on_unconfirmed: default_unconfirmed(),
            operator_answers: true,
            operator_delay_s: 0.0,
        }
    }
}

fn default_confirm_timeout() -> f64 {
    60.0
}

/// The daemon's own default.
fn default_found_hover() -> f64 {
    sarpilot_core::mission::SearchConfig::default().found_hover_s
}

fn default_false_alarm_ttl() -> f64 {
    300.0
}

fn default_unconfirmed() -> Unconfirmed {
    Unconfirmed::Continue
}

fn yes() -> bool {
    true
}

fn straight() -> Motion {
    Motion::Straight
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObserversConfig {
    /// Fixed positions; the random ones (`count`) come on top.
    #[serde(default)]
    pub positions_m: Vec<[f64; 2]>,
    /// Observers at uniformly random positions.
    #[serde(default)]
    pub count: u32,
    pub radius_m: f64,
    /// Standard deviation of the reported position, metres.
    #[serde(default)]
    pub position_error_m: f64,
    /// Standard deviation of the reported heading, degrees.
    #[serde(default)]
    pub heading_error_deg: f64,
    /// Time from the sighting to the report reaching the drone.
    #[serde(default)]
    pub delay_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    #[serde(default = "default_dt")]
    pub dt_s: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self { dt_s: default_dt() }
    }
}

fn default_dt() -> f64 {
    0.1
}

impl Scenario {
    /// A built-in scenario by name, or a file.
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        if let Some((_, text)) = BUILT_IN.iter().find(|(name, _)| *name == name_or_path) {
            return Self::parse(text);
        }
        if name_or_path.ends_with(".toml") {
            let text = std::fs::read_to_string(name_or_path)
                .map_err(|e| ScenarioError::Syntax(format!("{name_or_path}: {e}")))?;
            return Self::parse(&text);
        }
        let names: Vec<&str> = BUILT_IN.iter().map(|(n, _)| *n).collect();
        Err(ScenarioError::Unknown(
            name_or_path.to_string(),
            names.join(", "),
        ))
    }

    pub fn parse(text: &str) -> Result<Self, ScenarioError> {
        let scenario: Scenario =
            toml::from_str(text).map_err(|e| ScenarioError::Syntax(one_line(&e.to_string())))?;
        scenario.validate()?;
        Ok(scenario)
    }

    pub fn footprint_m(&self) -> f64 {
        self.uav.footprint_m.unwrap_or_else(|| {
            camera_footprint_m(self.uav.altitude_m, self.uav.fov_deg).unwrap_or(1.0)
        })
    }

    /// The height of the confirming hold.
    pub fn confirm_altitude_m(&self) -> f64 {
        self.detection
            .confirm_altitude_m
            .unwrap_or(self.uav.altitude_m)
    }

    /// Whether anything of the detection model differs from a find at first sight of the one
    /// survivor: the figures beyond the first find are then worth a table.
    pub fn models_detections(&self) -> bool {
        let d = &self.detection;
        self.survivor.survivors > 1
            || self.uav.false_alarms_per_km2 > 0.0
            || d.operator_delay_s > 0.0
            || !d.operator_answers
    }

    pub fn acceptance_radius_m(&self) -> f64 {
        self.uav
            .acceptance_radius_m
            .unwrap_or(self.footprint_m() / 2.0)
    }

    /// Whether the area is a polygon (with or without no-fly zones) rather than the rectangle.
    pub fn has_polygon(&self) -> bool {
        self.area.polygon_m.is_some() || !self.area.no_fly.is_empty()
    }

    /// The area in the scenario's frame (metres from the rectangle's south-west corner).
    pub fn area(&self) -> Result<Area, ScenarioError> {
        self.area_from(Vec2::ZERO)
    }

    /// The area in a frame whose origin is `origin` in the scenario's (the mission's frame,
    /// for `origin` = home).
    pub fn area_from(&self, origin: Vec2) -> Result<Area, ScenarioError> {
        let a = &self.area;
        let point = |p: &[f64; 2]| Vec2::new(p[0], p[1]) - origin;
        if !self.has_polygon() {
            return Area::rectangle(Vec2::ZERO - origin, a.width_m, a.height_m)
                .map_err(|e| invalid("area", e.to_string()));
        }
        let inclusion = match &a.polygon_m {
            Some(points) => points.iter().map(point).collect(),
            None => vec![
                point(&[0.0, 0.0]),
                point(&[a.width_m, 0.0]),
                point(&[a.width_m, a.height_m]),
                point(&[0.0, a.height_m]),
            ],
        };
        let zones = a
            .no_fly
            .iter()
            .map(
                |zone| match (&zone.polygon_m, zone.centre_m, zone.radius_m) {
                    (Some(points), None, None) => {
                        Ok(Zone::Polygon(points.iter().map(point).collect()))
                    }
                    (None, Some(centre), Some(radius_m)) => Ok(Zone::Circle {
                        centre: point(&centre),
                        radius_m,
                    }),
                    _ => Err(invalid(
                        "area.no_fly",
                        "each zone is either polygon_m, or centre_m with radius_m",
                    )),
                },
            )
            .collect::<Result<Vec<_>, _>>()?;
        Area::new(inclusion, zones, None).map_err(|e| invalid("area", e.to_string()))
    }

    /// The search grid: one cell per camera footprint; a polygon's grid along its longest side,
    /// masked to it.
    pub fn grid(&self) -> Result<Grid, ScenarioError> {
        if self.has_polygon() {
            return self
                .area()?
                .grid(self.footprint_m(), no_fly_margin_m())
                .map_err(|e| invalid("area", e.to_string()));
        }
        Grid::new(
            Vec2::ZERO,
            self.area.width_m,
            self.area.height_m,
            self.footprint_m(),
        )
        .map_err(|e| invalid("area", e.to_string()))
    }

    fn validate(&self) -> Result<(), ScenarioError> {
        let positive = |key: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(
                    key,
                    format!("must be a finite number above 0, got {v}"),
                ))
            }
        };
        let non_negative = |key: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(invalid(
                    key,
                    format!("must be a finite number >= 0, got {v}"),
                ))
            }
        };
        let inside = |key: &'static str, p: [f64; 2]| {
            let ok = p.iter().all(|v| v.is_finite())
                && (0.0..=self.area.width_m).contains(&p[0])
                && (0.0..=self.area.height_m).contains(&p[1]);
            if ok {
                Ok(())
            } else {
                Err(invalid(
                    key,
                    format!(
                        "[{}, {}] is outside the area (0..{} x 0..{})",
                        p[0], p[1], self.area.width_m, self.area.height_m
                    ),
                ))
            }
        };
        positive("area.width_m", self.area.width_m)?;
        positive("area.height_m", self.area.height_m)?;
        if let Some(points) = &self.area.polygon_m {
            for &p in points {
                inside("area.polygon_m", p)?;
            }
        }
        let area = self.area()?;
        let in_area = |key: &'static str, p: [f64; 2]| {
            // A rectangle's edge is its own: the checks above hold it.
            if !self.has_polygon() || area.contains(Vec2::new(p[0], p[1])) {
                Ok(())
            } else {
                Err(invalid(
                    key,
                    format!(
                        "[{}, {}] is outside the area's polygon or in a no-fly zone",
                        p[0], p[1]
                    ),
                ))
            }
        };
        let u = &self.uav;
        inside("uav.start_m", u.start_m)?;
        positive("uav.max_speed_mps", u.max_speed_mps)?;
        positive("uav.max_accel_mps2", u.max_accel_mps2)?;
        positive("uav.altitude_m", u.altitude_m)?;
        if !(u.fov_deg.is_finite() && u.fov_deg > 0.0 && u.fov_deg < 180.0) {
            return Err(invalid("uav.fov_deg", "must be between 0 and 180"));
        }
        if let Some(f) = u.footprint_m {
            positive("uav.footprint_m", f)?;
        }
        positive("uav.flight_time_s", u.flight_time_s)?;
        if !(0.0..=1.0).contains(&u.detection_probability) {
            return Err(invalid("uav.detection_probability", "must be in [0, 1]"));
        }
        if !(0.0..=1.0).contains(&u.take_off_stall_probability) {
            return Err(invalid(
                "uav.take_off_stall_probability",
                "must be in [0, 1]",
            ));
        }
        if let Some(c) = u.ceiling_m {
            positive("uav.ceiling_m", c)?;
        }
        non_negative("uav.false_alarms_per_km2", u.false_alarms_per_km2)?;
        // The false alarms of one run are drawn whole: bounded, as the observers are.
        let km2 = self.area.width_m * self.area.height_m / 1e6;
        if u.false_alarms_per_km2 * km2 > MAX_FALSE_ALARMS {
            return Err(invalid(
                "uav.false_alarms_per_km2",
                format!(
                    "{} per km² over {km2:.2} km² is more than {MAX_FALSE_ALARMS} false alarms a run",
                    u.false_alarms_per_km2
                ),
            ));
        }
        positive("uav.looks_per_s", u.looks_per_s)?;
        if let Some(r) = u.acceptance_radius_m {
            positive("uav.acceptance_radius_m", r)?;
        }
        let s = &self.survivor;
        if let Some(p) = s.start_m {
            inside("survivor.start_m", p)?;
            in_area("survivor.start_m", p)?;
            if s.start_at_observer {
                return Err(invalid(
                    "survivor.start_at_observer",
                    "conflicts with survivor.start_m",
                ));
            }
        }
        if let Some(h) = s.heading_deg
            && !(h.is_finite() && (0.0..360.0).contains(&h))
        {
            return Err(invalid("survivor.heading_deg", "must be in [0, 360)"));
        }
        non_negative("survivor.speed_mps", s.speed_mps)?;
        non_negative("survivor.heading_noise_deg", s.heading_noise_deg)?;
        if !(1..=MAX_SURVIVORS).contains(&s.survivors) {
            return Err(invalid(
                "survivor.survivors",
                format!("must be 1 to {MAX_SURVIVORS}, got {}", s.survivors),
            ));
        }
        match (s.motion, s.goal_m) {
            (Motion::Drifting, None) => {
                return Err(invalid(
                    "survivor.goal_m",
                    "is required with motion = \"drifting\"",
                ));
            }
            (_, Some(goal)) => {
                inside("survivor.goal_m", goal)?;
                in_area("survivor.goal_m", goal)?;
            }
            _ => {}
        }
        let o = &self.observers;
        for &p in &o.positions_m {
            inside("observers.positions_m", p)?;
            in_area("observers.positions_m", p)?;
        }
        if s.start_at_observer && o.positions_m.is_empty() {
            return Err(invalid(
                "survivor.start_at_observer",
                "needs at least one entry in observers.positions_m",
            ));
        }
        positive("observers.radius_m", o.radius_m)?;
        non_negative("observers.position_error_m", o.position_error_m)?;
        non_negative("observers.heading_error_deg", o.heading_error_deg)?;
        non_negative("observers.delay_s", o.delay_s)?;
        if o.count > 10_000 {
            return Err(invalid("observers.count", "must be at most 10000"));
        }
        let d = &self.detection;
        if let Some(h) = d.confirm_altitude_m {
            positive("detection.confirm_altitude_m", h)?;
        }
        positive("detection.confirm_timeout_s", d.confirm_timeout_s)?;
        non_negative("detection.found_hover_s", d.found_hover_s)?;
        non_negative("detection.false_alarm_ttl_s", d.false_alarm_ttl_s)?;
        non_negative("detection.operator_delay_s", d.operator_delay_s)?;
        let dt = self.sim.dt_s;
        if !(dt.is_finite() && dt > 0.0 && dt <= 1.0) {
            return Err(invalid("sim.dt_s", "must be in (0, 1] seconds"));
        }
        self.grid()?;
        Ok(())
    }
}

fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_built_in_scenario_parses() {
        for (name, text) in BUILT_IN {
            let scenario = Scenario::parse(text).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(scenario.name, *name);
        }
    }

    #[test]
    fn bad_files_name_the_key_and_the_reason() {
        let base = BUILT_IN[0].1;
        let cases = [
            ("speed_mps = 0.6", "speed_mps = -1", "survivor.speed_mps"),
            (
                "max_speed_mps = 12",
                "max_speed_mps = nan",
                "uav.max_speed_mps",
            ),
            ("radius_m = 30", "radius_m = 0", "observers.radius_m"),
            (
                "start_m = [0.0, 600.0]",
                "start_m = [0.0, 601.0]",
                "uav.start_m",
            ),
            (
                "flight_time_s = 1800",
                "flight_time_s = \"long\"",
                "flight_time_s",
            ),
            ("[sim]", "[sim]\ncolour = 3", "colour"),
            ("width_m = 600", "width_m = 600\nwidht_m = 1", "widht_m"),
        ];
        for (from, to, key) in cases {
            assert!(base.contains(from), "{from}");
            let text = base.replacen(from, to, 1);
            let error = Scenario::parse(&text).unwrap_err().to_string();
            assert!(error.contains(key), "{to}: {error}");
            assert!(!error.contains('\n'), "{error}");
        }
    }

    #[test]
    fn unknown_names_list_the_built_in_ones() {
        let error = Scenario::load("paper-table-9").unwrap_err().to_string();
        assert!(error.contains("paper-ros-20x20-v0.6"), "{error}");
    }
}
