//! What the mission needs to know: the search area, the flight, the failsafe limits.

use crate::area::{Area, AreaError, AreaLimits};
use crate::geo::Vec2;
use crate::planner::{BeliefParams, Grid, MotionMix, ObserverPost, PlanError, StrategyKind};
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
    /// The moving-target strategies' priors over how the survivor moves, for a team that
    /// knows its terrain.
    pub belief: BeliefConfig,
}

/// The priors of the moving-target strategies' belief: how survivors move here, and how far
/// the observers' reports are off when they do not say.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BeliefConfig {
    /// Shares of the ways of moving (0 to 1 each, normalised): straight on to the area's
    /// edge, straight on to a goal short of it, wandering, stranded (not moving).
    pub to_edge: f64,
    pub to_goal: f64,
    pub wandering: f64,
    pub stranded: f64,
    /// The walkers' speed when the report does not give it, uniform in this range, m/s.
    #[serde(deserialize_with = "crate::geo::exactly_two")]
    pub speed_range_mps: [f64; 2],
    /// The wanderers' heading noise, uniform in this range, degrees per square root of a
    /// second.
    #[serde(deserialize_with = "crate::geo::exactly_two")]
    pub wander_noise_range_deg: [f64; 2],
    /// One standard deviation of a report's position and heading when it does not say.
    pub position_sigma_m: f64,
    pub heading_sigma_deg: f64,
}

impl Default for BeliefConfig {
    fn default() -> Self {
        let p = BeliefParams::default();
        Self {
            to_edge: p.mix.straight,
            to_goal: p.mix.to_unknown_goal,
            wandering: p.mix.wandering,
            stranded: p.mix.stopped,
            speed_range_mps: [p.speed_range_mps.0, p.speed_range_mps.1],
            wander_noise_range_deg: [p.wander_noise_range_deg.0, p.wander_noise_range_deg.1],
            position_sigma_m: p.position_sigma_m,
            heading_sigma_deg: p.heading_sigma_deg,
        }
    }
}

impl BeliefConfig {
    /// The first key out of its range, and why.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let within = |key: &'static str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err((key, format!("must be between {lo} and {hi}")))
            }
        };
        within("search.belief.to_edge", self.to_edge, 0.0, 1.0)?;
        within("search.belief.to_goal", self.to_goal, 0.0, 1.0)?;
        within("search.belief.wandering", self.wandering, 0.0, 1.0)?;
        within("search.belief.stranded", self.stranded, 0.0, 1.0)?;
        if self.to_edge + self.to_goal + self.wandering + self.stranded <= 0.0 {
            return Err((
                "search.belief",
                "to_edge, to_goal, wandering and stranded are all 0: at least one must be more"
                    .to_string(),
            ));
        }
        let range = |key: &'static str, [lo, hi]: [f64; 2], min: f64, max: f64| {
            if lo.is_finite() && hi.is_finite() && min <= lo && lo <= hi && hi <= max {
                Ok(())
            } else {
                Err((
                    key,
                    format!("must be [low, high] with {min} <= low <= high <= {max}"),
                ))
            }
        };
        range(
            "search.belief.speed_range_mps",
            self.speed_range_mps,
            0.0,
            10.0,
        )?;
        range(
            "search.belief.wander_noise_range_deg",
            self.wander_noise_range_deg,
            0.1,
            180.0,
        )?;
        within(
            "search.belief.position_sigma_m",
            self.position_sigma_m,
            0.5,
            1_000.0,
        )?;
        within(
            "search.belief.heading_sigma_deg",
            self.heading_sigma_deg,
            1.0,
            180.0,
        )?;
        Ok(())
    }

    /// The planner's parameters: these priors, the rest as built in.
    pub fn params(&self) -> BeliefParams {
        BeliefParams {
            position_sigma_m: self.position_sigma_m,
            heading_sigma_deg: self.heading_sigma_deg,
            speed_range_mps: (self.speed_range_mps[0], self.speed_range_mps[1]),
            wander_noise_range_deg: (
                self.wander_noise_range_deg[0],
                self.wander_noise_range_deg[1],
            ),
            mix: MotionMix {
                straight: self.to_edge,
                to_unknown_goal: self.to_goal,
                wandering: self.wandering,
                stopped: self.stranded,
            },
            ..BeliefParams::default()
        }
    }
}

#[cfg(test)]
mod belief_tests {
    use super::*;

    #[test]
    fn the_default_priors_are_the_planners_and_valid() {
        let c = BeliefConfig::default();
        assert_eq!(c.validate(), Ok(()));
        assert_eq!(c.params(), BeliefParams::default());
    }

    #[test]
    fn priors_out_of_range_name_their_key() {
        let bad = |c: BeliefConfig| c.validate().unwrap_err().0;
        let d = BeliefConfig::default;
        assert_eq!(
            bad(BeliefConfig {
                to_edge: -0.1,
                ..d()
            }),
            "search.belief.to_edge"
        );
        assert_eq!(
            bad(BeliefConfig {
                stranded: f64::NAN,
                ..d()
            }),
            "search.belief.stranded"
        );
        assert_eq!(
            bad(BeliefConfig {
                to_edge: 0.0,
                to_goal: 0.0,
                wandering: 0.0,
                stranded: 0.0,
                ..d()
            }),
            "search.belief"
        );
        for speeds in [[2.0, 1.0], [-1.0, 1.0], [0.2, 11.0], [0.2, f64::INFINITY]] {
            let c = BeliefConfig {
                speed_range_mps: speeds,
                ..d()
            };
            assert_eq!(bad(c), "search.belief.speed_range_mps", "{speeds:?}");
        }
        let c = BeliefConfig {
            wander_noise_range_deg: [0.0, 10.0],
            ..d()
        };
        assert_eq!(bad(c), "search.belief.wander_noise_range_deg");
        let c = BeliefConfig {
            position_sigma_m: 0.0,
            ..d()
        };
        assert_eq!(bad(c), "search.belief.position_sigma_m");
        let c = BeliefConfig {
            heading_sigma_deg: 500.0,
            ..d()
        };
        assert_eq!(bad(c), "search.belief.heading_sigma_deg");
        // A stranded team: everyone still, no speed.
        let mountain = BeliefConfig {
            to_edge: 0.0,
            to_goal: 0.0,
            wandering: 0.0,
            stranded: 1.0,
            speed_range_mps: [0.0, 0.0],
            ..d()
        };
        assert_eq!(mountain.validate(), Ok(()));
    }

    #[test]
    fn a_belief_table_parses_and_an_unknown_key_is_refused() {
        let c: SearchConfig = toml::from_str(
            "[belief]\nto_edge = 0.1\nstranded = 0.7\nspeed_range_mps = [0.0, 1.0]\n",
        )
        .unwrap();
        assert_eq!(c.belief.to_edge, 0.1);
        assert_eq!(c.belief.stranded, 0.7);
        assert_eq!(c.belief.to_goal, BeliefConfig::default().to_goal);
        assert_eq!(c.belief.params().speed_range_mps, (0.0, 1.0));
        assert!(toml::from_str::<SearchConfig>("[belief]\nto_river = 0.5\n").is_err());
    }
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
            strategy: StrategyKind::MovingTargetCoverage,
            cruise_speed_mps: 12.0,
            acceptance_radius_m: 3.0,
            feed_forward: true,
            turn_accel_mps2: 2.5,
            found_hover_s: 10.0,
            survivors: super::Survivors::Count(1),
            observers: Vec::new(),
            belief: BeliefConfig::default(),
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
    /// The input gate's limits (`[reports]`): a report kept during a return is flown on a
    /// resume only while it is as fresh as the gate asks of a new one.
    #[serde(default)]
    pub reports: crate::report::ValidationConfig,
}
