//! What the mission needs to know: the search area, the flight, the failsafe limits.

use crate::area::{Area, AreaError, AreaLimits};
use crate::geo::Vec2;
use crate::planner::{Grid, ObserverPost, PlanError, StrategyKind};
use serde::{Deserialize, Serialize};

/// Where the search area comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AreaSource {
    /// `origin_m`, `width_m` and `height_m`: a rectangle in metres from home.
    Rectangle,
    /// The autopilot's geofence, as a ground station's geofence editor uploads it.
    Fence,
    /// A GeoJSON file (`area_file`).
    File,
}

impl AreaSource {
    pub fn name(self) -> &'static str {
        match self {
            AreaSource::Rectangle => "rectangle",
            AreaSource::Fence => "fence",
            AreaSource::File => "file",
        }
    }
}

/// The search: an area relative to home, flown at one altitude with one strategy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SearchConfig {
    /// Where the area comes from: the rectangle below, the autopilot's fence, or a file.
    pub area: AreaSource,
    /// The GeoJSON file of `area = "file"`.
    pub area_file: String,
    /// The largest area accepted, km^2 (a polygon drawn at the wrong scale is refused).
    pub max_area_km2: f64,
    /// The farthest home may be from the area, metres (a fence from another site is refused).
    pub max_transit_m: f64,
    /// How far every leg keeps from a no-fly zone, metres.
    pub no_fly_margin_m: f64,
    /// South-west corner of the search area, metres east and north of home.
    #[serde(deserialize_with = "crate::geo::exactly_two")]
    pub origin_m: [f64; 2],
    pub width_m: f64,
    pub height_m: f64,
    /// Cell side: the camera footprint at the search altitude.
    pub cell_m: f64,
    pub altitude_m: f64,
    pub strategy: StrategyKind,
    /// Horizontal speed the vehicle flies at, for time and energy estimates.
    pub cruise_speed_mps: f64,
    /// A waypoint counts as reached within this distance.
    pub acceptance_radius_m: f64,
    /// Pass waypoints at speed: position targets carry a velocity feed-forward along the
    /// path, cruise where it goes straight on, slower where it turns, zero where it ends.
    /// Off: position targets only, and the autopilot stops on each one.
    pub feed_forward: bool,
    /// The horizontal acceleration the autopilot turns with (ArduPilot WPNAV_ACCEL, PX4
    /// MPC_ACC_HOR), for the speed at a turn.
    pub turn_accel_mps2: f64,
    /// Over a survivor found, hover this long (for the ground team) before going on.
    pub found_hover_s: f64,
    /// How many survivors to find: the search ends (home) when this many are confirmed; with
    /// "unknown" it goes on until a flight limit or the operator ends it.
    pub survivors: super::Survivors,
    /// The on-ground observers the team has posted, where known: the moving-target planner
    /// reads their silence as evidence.
    pub observers: Vec<ObserverConfig>,
}

/// One observer's post, metres east and north of home, and how far they see.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObserverConfig {
    #[serde(deserialize_with = "crate::geo::exactly_two")]
    pub position_m: [f64; 2],
    pub radius_m: f64,
}

/// Observer posts a configuration may list at most.
pub const MAX_OBSERVERS: usize = 256;

impl Default for SearchConfig {
    fn default() -> Self {
        Self {
            area: AreaSource::Rectangle,
            area_file: String::new(),
            max_area_km2: 10.0,
            max_transit_m: 2000.0,
            no_fly_margin_m: 10.0,
            origin_m: [-300.0, -300.0],
            width_m: 600.0,
            height_m: 600.0,
            cell_m: 18.0,
            altitude_m: 20.0,
            strategy: StrategyKind::WeightBased,
            cruise_speed_mps: 12.0,
            acceptance_radius_m: 3.0,
            feed_forward: true,
            turn_accel_mps2: 2.5,
            found_hover_s: 10.0,
            survivors: super::Survivors::Count(1),
            observers: Vec::new(),
        }
    }
}

impl SearchConfig {
    /// The observers in the mission's frame.
    pub fn observer_posts(&self) -> Vec<ObserverPost> {
        self.observers
            .iter()
            .map(|o| ObserverPost {
                position: Vec2::new(o.position_m[0], o.position_m[1]),
                radius_m: o.radius_m,
            })
            .collect()
    }

    /// The configured rectangle (`area = "rectangle"`).
    pub fn rectangle(&self) -> Result<Area, AreaError> {
        Area::rectangle(
            Vec2::new(self.origin_m[0], self.origin_m[1]),
            self.width_m,
            self.height_m,
        )
    }

    pub fn area_limits(&self) -> AreaLimits {
        AreaLimits {
            max_area_m2: self.max_area_km2 * 1e6,
            max_transit_m: self.max_transit_m,
        }
    }

    pub fn grid(&self) -> Result<Grid, PlanError> {
        Grid::new(
            Vec2::new(self.origin_m[0], self.origin_m[1]),
            self.width_m,
            self.height_m,
            self.cell_m,
        )
    }
}

/// Return-to-home triggers; each can be set per flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FailsafeConfig {
    /// Flight time after take-off before returning (the paper's 30 min).
    pub flight_time_limit_s: f64,
    /// How far outside the search area the vehicle may be before returning.
    pub geofence_margin_m: f64,
    /// Battery percent to land with, on top of the estimated need for the flight home.
    pub battery_reserve_percent: f64,
    /// Drain assumed until enough flight has been measured, percent per minute.
    pub battery_drain_percent_per_min: f64,
    /// A position estimate older than this is stale.
    pub position_timeout_s: f64,
    /// Return when the ground link has been silent this long; 0 disables it.
    pub ground_link_timeout_s: f64,
    /// After the autopilot link comes back, the operator has this long to resume before the
    /// vehicle is sent home.
    pub link_regained_grace_s: f64,
}

impl Default for FailsafeConfig {
    fn default() -> Self {
        Self {
            flight_time_limit_s: 1800.0,
            geofence_margin_m: 20.0,
            battery_reserve_percent: 15.0,
            battery_drain_percent_per_min: 4.0,
            position_timeout_s: 1.0,
            ground_link_timeout_s: 0.0,
            link_regained_grace_s: 10.0,
        }
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionConfig {
    #[serde(default)]
    pub search: SearchConfig,
    #[serde(default)]
    pub failsafe: FailsafeConfig,
}
