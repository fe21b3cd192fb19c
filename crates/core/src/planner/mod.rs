//! Pure search planners: no I/O, no clock, no globals. The daemon, the simulator and the tests
//! all drive them through [`Strategy`].

mod grid;
mod lawn_mower;
mod moving_target;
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
pub use moving_target::{Belief, BeliefParams};
pub use strategy::{Context, EMPTY_ZONE_MISS, ObserverPost, Sighting, Strategy, StrategyKind};
pub use weight_based::{WeightField, weight_based_plan};
pub use weights::{Quadrant, QuadrantPriority, Weights};

use crate::geo::{Vec2, path_length};
use serde::Serialize;

/// Why a plan could not be made. Each names the input at fault.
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
