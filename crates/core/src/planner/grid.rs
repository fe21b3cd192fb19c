//! The search area: a rectangle in the local frame cut into square cells.

use super::PlanError;
use crate::geo::Vec2;
use serde::{Deserialize, Serialize};

/// The most cells a grid may have; keeps a plan within memory on a Raspberry Pi
/// (25 M cells, i.e. 5000 x 5000) and the paper's weights far inside 64 bits.
pub const MAX_CELLS: u64 = 25_000_000;

/// Index of one cell: `col` along x (east), `row` along y (north), from the area's
/// south-west corner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    pub col: u32,
    pub row: u32,
}

/// The ground footprint side of a downward camera: `2 * altitude * tan(fov / 2)`.
pub fn camera_footprint_m(altitude_m: f64, fov_deg: f64) -> Result<f64, PlanError> {
    if !(altitude_m.is_finite() && altitude_m > 0.0) {
        return Err(PlanError::invalid(
            "altitude",
            "must be a finite number above 0",
        ));
    }
    if !(fov_deg.is_finite() && fov_deg > 0.0 && fov_deg < 180.0) {
        return Err(PlanError::invalid(
            "fov",
            "must be between 0 and 180 degrees",
        ));
    }
    Ok(2.0 * altitude_m * (fov_deg.to_radians() / 2.0).tan())
}

/// A rectangular search area in the local frame, cut into square cells of side `cell_m`.
/// A last row or column that does not fill a whole cell is a narrower cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    origin: Vec2,
    width_m: f64,
    height_m: f64,
    cell_m: f64,
    cols: u32,
    rows: u32,
}

impl Grid {
    /// An area of `width_m` x `height_m` whose south-west corner is `origin`.
    pub fn new(origin: Vec2, width_m: f64, height_m: f64, cell_m: f64) -> Result<Self, PlanError> {
        if !origin.is_finite() {
            return Err(PlanError::invalid("origin", "must be finite"));
        }
        for (name, value) in [("width", width_m), ("height", height_m), ("cell", cell_m)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(PlanError::invalid(name, "must be a finite number above 0"));
            }
        }
        let cols = cells_along(width_m, cell_m);
        let rows = cells_along(height_m, cell_m);
        if cols * rows > MAX_CELLS as f64 {
            return Err(PlanError::TooLarge {
                cells: cols * rows,
                limit: MAX_CELLS,
            });
        }
        Ok(Self {
            origin,
            width_m,
            height_m,
            cell_m,
            cols: cols as u32,
            rows: rows as u32,
        })
    }

    pub fn origin(&self) -> Vec2 {
        self.origin
    }
    pub fn width_m(&self) -> f64 {
        self.width_m
    }
    pub fn height_m(&self) -> f64 {
        self.height_m
    }
    pub fn cell_m(&self) -> f64 {
        self.cell_m
    }
    pub fn cols(&self) -> u32 {
        self.cols
    }
    pub fn rows(&self) -> u32 {
        self.rows
    }
    pub fn cell_count(&self) -> usize {
        self.cols as usize * self.rows as usize
    }

    /// Row-major index of a cell, for dense per-cell arrays.
    pub fn index(&self, cell: Cell) -> usize {
        cell.row as usize * self.cols as usize + cell.col as usize
    }

    pub fn cell_at_index(&self, index: usize) -> Cell {
        let cols = self.cols as usize;
        Cell {
            col: (index % cols) as u32,
            row: (index / cols) as u32,
        }
    }

    pub fn contains(&self, point: Vec2) -> bool {
        let local = point - self.origin;
        local.is_finite()
            && (0.0..=self.width_m).contains(&local.x)
            && (0.0..=self.height_m).contains(&local.y)
    }

    /// The cell holding `point`; a point on the far edge belongs to the last cell.
    pub fn cell_of(&self, point: Vec2) -> Result<Cell, PlanError> {
        if !point.is_finite() {
            return Err(PlanError::invalid("position", "must be finite"));
        }
        if !self.contains(point) {
            return Err(PlanError::OutsideArea {
                x: point.x,
                y: point.y,
                width: self.width_m,
                height: self.height_m,
            });
        }
        let local = point - self.origin;
        let col = ((local.x / self.cell_m) as u32).min(self.cols - 1);
        let row = ((local.y / self.cell_m) as u32).min(self.rows - 1);
        Ok(Cell { col, row })
    }

    /// The cell nearest `point`, clamping points outside the area onto its edge.
    pub fn nearest_cell(&self, point: Vec2) -> Cell {
        let local = point - self.origin;
        let clamp = |v: f64, n: u32| {
            if v.is_finite() {
                ((v / self.cell_m).max(0.0) as u32).min(n - 1)
            } else {
                0
            }
        };
        Cell {
            col: clamp(local.x, self.cols),
            row: clamp(local.y, self.rows),
        }
    }

    /// Centre of a cell (of its narrower part, for a partial last cell).
    pub fn center(&self, cell: Cell) -> Vec2 {
        let axis = |index: u32, extent: f64| {
            let low = f64::from(index) * self.cell_m;
            let high = (low + self.cell_m).min(extent);
            (low + high) / 2.0
        };
        self.origin + Vec2::new(axis(cell.col, self.width_m), axis(cell.row, self.height_m))
    }

    /// The four corner cells, south-west, south-east, north-west, north-east.
    pub fn corner_cells(&self) -> [Cell; 4] {
        let (last_col, last_row) = (self.cols - 1, self.rows - 1);
        [
            Cell { col: 0, row: 0 },
            Cell {
                col: last_col,
                row: 0,
            },
            Cell {
                col: 0,
                row: last_row,
            },
            Cell {
                col: last_col,
                row: last_row,
            },
        ]
    }
}

fn cells_along(extent: f64, cell: f64) -> f64 {
    // Tolerate floating-point noise so that 600 / 18.75 does not gain a sliver cell.
    (extent / cell - 1e-9).ceil().max(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn footprint_matches_the_paper() {
        // Table 1.1: 9 m altitude, 45 deg FOV -> 7.46 m; the paper's 18 m needs about 21.7 m.
        let side = camera_footprint_m(9.0, 45.0).unwrap();
        assert!((side - 7.4558).abs() < 1e-3, "{side}");
        assert!(camera_footprint_m(f64::NAN, 45.0).is_err());
        assert!(camera_footprint_m(10.0, 180.0).is_err());
    }

    #[test]
    fn cells_cover_the_area() {
        let grid = Grid::new(Vec2::ZERO, 20.0, 10.0, 3.0).unwrap();
        assert_eq!((grid.cols(), grid.rows()), (7, 4));
        // Last column is 2 m wide: its centre is in the middle of [18, 20].
        assert_eq!(grid.center(Cell { col: 6, row: 0 }), Vec2::new(19.0, 1.5));
        assert_eq!(
            grid.cell_of(Vec2::new(20.0, 10.0)).unwrap(),
            Cell { col: 6, row: 3 }
        );
        assert!(grid.cell_of(Vec2::new(20.1, 1.0)).is_err());
        assert!(grid.cell_of(Vec2::new(f64::NAN, 1.0)).is_err());
        assert_eq!(
            grid.nearest_cell(Vec2::new(-5.0, 99.0)),
            Cell { col: 0, row: 3 }
        );
    }

    #[test]
    fn exact_multiples_do_not_gain_a_sliver() {
        let grid = Grid::new(Vec2::ZERO, 600.0, 600.0, 18.75).unwrap();
        assert_eq!(grid.cols(), 32);
    }

    #[test]
    fn rejects_bad_dimensions() {
        assert!(Grid::new(Vec2::ZERO, 0.0, 10.0, 1.0).is_err());
        assert!(Grid::new(Vec2::ZERO, 10.0, f64::INFINITY, 1.0).is_err());
        assert!(Grid::new(Vec2::ZERO, 10.0, 10.0, -1.0).is_err());
        assert!(matches!(
            Grid::new(Vec2::ZERO, 1e6, 1e6, 1.0),
            Err(PlanError::TooLarge { .. })
        ));
    }
}
