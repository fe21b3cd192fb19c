//! Pure search planners: no I/O, no clock, no globals. The daemon, the simulator and the tests
//! all drive them through [`Strategy`].

mod grid;
mod lawn_mower;
mod moving_target;
mod patrol;
mod probability;
mod strategy;
#[cfg(test)]
pub(crate) mod test_grids;
mod weight_based;
mod weights;

pub use grid::{Cell, Grid, MAX_CELLS, MAX_MASKED_CELLS, camera_footprint_m};
pub use lawn_mower::{
    CellRect, boustrophedon, lawn_mower_plan, quadrant_rect, weighted_lawn_mower_plan,
};
pub use moving_target::{Belief, BeliefParams, MotionMix};
pub use strategy::{Strategy, StrategyKind};
pub use weight_based::{WeightField, weight_based_plan};
pub use weights::{Quadrant, QuadrantPriority, Weights};

use crate::geo::{Vec2, path_length};
use serde::{Deserialize, Serialize};

/// Why a plan could not be made. Each names the input at fault.
/// An observer's sighting, in the local frame of the search area.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sighting {
    pub position: Vec2,
    /// Compass heading of the survivor, degrees.
    pub heading_deg: f64,
    /// When the survivor was seen, seconds on the mission clock.
    pub time_s: f64,
    /// The survivor's speed if the observer estimated it.
    pub speed_mps: Option<f64>,
    /// One standard deviation of the reported position, metres, if known.
    #[serde(default)]
    pub position_sigma_m: Option<f64>,
    /// One standard deviation of the reported heading, degrees, if known.
    #[serde(default)]
    pub heading_sigma_deg: Option<f64>,
}

/// An on-ground observer the mission knows of: where they stand and how far they see. One
/// who has watched a place without reporting is evidence the survivor is not there.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObserverPost {
    pub position: Vec2,
    pub radius_m: f64,
}

/// What a strategy may know when it decides.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Context {
    pub now_s: f64,
    pub uav: Vec2,
    /// The speed the drone flies between waypoints, for time-of-arrival estimates.
    pub cruise_speed_mps: f64,
}

/// What is left of the belief inside a zone the operator said was empty (a rejected
/// detection): they looked at the image, so the miss is far rarer than the camera's own
/// (1 - 0.9), but not nil, since the detection's place is uncertain.
pub const EMPTY_ZONE_MISS: f64 = 0.01;

/// How a strategy searches after a sighting; patrol before and after is shared.
pub(crate) trait SearchPlanner: Send {
    /// Start (or restart) the search for a sighting.
    fn begin(&mut self, grid: &Grid, sighting: &Sighting, ctx: &Context) -> Result<(), PlanError>;
    /// The next search point, `None` when the search is done.
    fn next(&mut self, grid: &Grid, ctx: &Context) -> Option<Vec2>;
    /// The camera saw nobody around `centre`.
    fn looked(&mut self, _grid: &Grid, _centre: Vec2, _ctx: &Context) {}
    /// Nobody is within `radius_m` of `centre` ([`Strategy::on_empty_zone`]).
    fn empty_zone(&mut self, _grid: &Grid, _centre: Vec2, _radius_m: f64, _ctx: &Context) {}
    /// What `next` would give, if already known.
    fn peek(&self) -> Option<Vec2> {
        None
    }
    /// The patrol's next point before any report, for a planner that patrols by its own
    /// lights; `None`: the lawn-mower patrol.
    fn patrol(&mut self, _grid: &Grid, _ctx: &Context) -> Option<Vec2> {
        None
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("invalid {name}: {reason}")]
    Invalid {
        name: &'static str,
        reason: &'static str,
    },
    #[error(
        "survivor position ({x}, {y}) is outside the search area (0..{width} m x 0..{height} m)"
    )]
    OutsideArea {
        x: f64,
        y: f64,
        width: f64,
        height: f64,
    },
    #[error("area too large: {cells} cells, the limit is {limit}")]
    TooLarge { cells: f64, limit: u64 },
    #[error("area too large: N = {n} rings overflows the 64-bit weights")]
    WeightOverflow { n: u64 },
    #[error("invalid search area: {0}")]
    Area(String),
}

impl PlanError {
    pub fn invalid(name: &'static str, reason: &'static str) -> Self {
        PlanError::Invalid { name, reason }
    }
}

/// One waypoint of a plan: a cell centre, with the cell's place in the paper's weight map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Waypoint {
    pub x: f64,
    pub y: f64,
    pub col: u32,
    pub row: u32,
    /// Chebyshev distance from the survivor's cell, in cells.
    pub ring: u32,
    /// `None` for the survivor's own cell.
    #[serde(serialize_with = "serialize_quadrant")]
    pub quadrant: Option<Quadrant>,
    pub weight: u64,
}

impl Waypoint {
    pub fn position(&self) -> Vec2 {
        Vec2::new(self.x, self.y)
    }

    pub fn cell(&self) -> Cell {
        Cell {
            col: self.col,
            row: self.row,
        }
    }
}

fn serialize_quadrant<S: serde::Serializer>(q: &Option<Quadrant>, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(q.map_or("survivor", Quadrant::name))
}

/// The cells whose centre lies within `radius_m` of `centre` (a zone said to be empty), by
/// index; at least the cell holding `centre`, when it is in the grid.
pub(crate) fn cells_within(grid: &Grid, centre: Vec2, radius_m: f64) -> Vec<usize> {
    let mut cells: Vec<usize> = (0..grid.cell_count())
        .filter(|&i| grid.center(grid.cell_at_index(i)).distance(centre) <= radius_m)
        .collect();
    if let Some(cell) = grid.looked_cell(centre) {
        let index = grid.index(cell);
        if !cells.contains(&index) {
            cells.push(index);
        }
    }
    cells
}

/// A whole ordered plan over a grid.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Plan {
    pub strategy: &'static str,
    pub n: u64,
    pub weights: Weights,
    pub waypoints: Vec<Waypoint>,
}

impl Plan {
    /// Length of the path through the waypoints in order, metres.
    pub fn path_length_m(&self) -> f64 {
        path_length(self.waypoints.iter().map(Waypoint::position))
    }
}
