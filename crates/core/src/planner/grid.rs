//! The search grid: a rectangle cut into square cells, turned and masked for a polygon.

use super::PlanError;
use crate::geo::{Vec2, normalize_bearing_deg};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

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

/// The most cells a masked grid (a polygon's) may have: its look points are kept per cell.
pub const MAX_MASKED_CELLS: usize = 1_000_000;

/// A rectangular search area cut into square cells of side `cell_m`. A last row or column
/// that does not fill a whole cell is a narrower cell.
///
/// The grid has its own frame: metres along its column axis (x, "width") and its row axis (y,
/// "height") from `origin`, the outer corner of cell (0, 0). Today's grids have the column axis
/// east and the row axis north; a polygon's grid is turned so that its columns run along the
/// polygon's longest side. A polygon's grid is also masked: only the cells the area covers are
/// searchable, each with the point it is looked at from.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    origin: Vec2,
    width_m: f64,
    height_m: f64,
    cell_m: f64,
    cols: u32,
    rows: u32,
    /// Compass bearing of the column axis: 90 (east) unless turned.
    axis_bearing_deg: f64,
    /// Unit vectors of the column and row axes in the mission frame.
    axis_x: Vec2,
    axis_y: Vec2,
    mask: Option<Arc<Mask>>,
}

/// The searchable cells of a masked grid and their look points (row-major; NaN: not searchable).
#[derive(Debug, PartialEq)]
struct Mask {
    look: Vec<Vec2>,
    searchable: usize,
}

impl Grid {
    /// An area of `width_m` x `height_m` whose south-west corner is `origin`.
    pub fn new(origin: Vec2, width_m: f64, height_m: f64, cell_m: f64) -> Result<Self, PlanError> {
        Self::oriented(origin, 90.0, width_m, height_m, cell_m)
    }

    /// A grid whose column axis points at compass bearing `axis_bearing_deg` (90: east, as
    /// [`Grid::new`]), its rows along the axis 90 degrees counter-clockwise of it; `origin` is
    /// the outer corner of cell (0, 0) in the mission frame.
    pub fn oriented(
        origin: Vec2,
        axis_bearing_deg: f64,
        width_m: f64,
        height_m: f64,
        cell_m: f64,
    ) -> Result<Self, PlanError> {
        if !origin.is_finite() {
            return Err(PlanError::invalid("origin", "must be finite"));
        }
        if !axis_bearing_deg.is_finite() {
            return Err(PlanError::invalid("axis bearing", "must be finite"));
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
        let axis_bearing_deg = normalize_bearing_deg(axis_bearing_deg);
        // Exact axes for the unturned grid, so that today's plans are bit for bit today's.
        let (axis_x, axis_y) = if axis_bearing_deg == 90.0 {
            (Vec2::new(1.0, 0.0), Vec2::new(0.0, 1.0))
        } else {
            let x = Vec2::from_bearing_deg(axis_bearing_deg);
            (x, Vec2::new(-x.y, x.x))
        };
        Ok(Self {
            origin,
            width_m,
            height_m,
            cell_m,
            cols: cols as u32,
            rows: rows as u32,
            axis_bearing_deg,
            axis_x,
            axis_y,
            mask: None,
        })
    }

    /// Keeps searchable the cells `look` gives a look point for (called with each cell and its
    /// geometric centre, row-major); the others are not searched. A grid above
    /// [`MAX_MASKED_CELLS`] cannot be masked.
    pub fn with_mask(
        mut self,
        mut look: impl FnMut(Cell, Vec2) -> Option<Vec2>,
    ) -> Result<Self, PlanError> {
        let count = self.cell_count();
        if count > MAX_MASKED_CELLS {
            return Err(PlanError::TooLarge {
                cells: count as f64,
                limit: MAX_MASKED_CELLS as u64,
            });
        }
        let mut points = Vec::with_capacity(count);
        let mut searchable = 0;
        for index in 0..count {
            let cell = self.cell_at_index(index);
            match look(cell, self.geometric_center(cell)).filter(|p| p.is_finite()) {
                Some(point) => {
                    searchable += 1;
                    points.push(point);
                }
                None => points.push(Vec2::new(f64::NAN, f64::NAN)),
            }
        }
        self.mask = Some(Arc::new(Mask {
            look: points,
            searchable,
        }));
        Ok(self)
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
    pub fn axis_bearing_deg(&self) -> f64 {
        self.axis_bearing_deg
    }
    /// Turned away from east/north: positions must go through the grid frame.
    pub fn is_turned(&self) -> bool {
        self.axis_bearing_deg != 90.0
    }
    pub fn is_masked(&self) -> bool {
        self.mask.is_some()
    }

    /// Whether the cell is searched: every cell of an unmasked grid.
    pub fn is_searchable(&self, cell: Cell) -> bool {
        match &self.mask {
            None => cell.col < self.cols && cell.row < self.rows,
            Some(mask) => mask
                .look
                .get(self.index(cell))
                .is_some_and(|p| p.is_finite()),
        }
    }

    /// The cells searched.
    pub fn searchable_count(&self) -> usize {
        self.mask
            .as_ref()
            .map_or(self.cell_count(), |mask| mask.searchable)
    }

    /// The searchable cells, row-major.
    pub fn searchable_cells(&self) -> impl Iterator<Item = Cell> + '_ {
        (0..self.cell_count())
            .map(|index| self.cell_at_index(index))
            .filter(|&cell| self.is_searchable(cell))
    }

    /// Mission frame to the grid's: metres along the column and row axes from `origin`.
    pub fn to_grid_frame(&self, p: Vec2) -> Vec2 {
        let d = p - self.origin;
        Vec2::new(
            d.x * self.axis_x.x + d.y * self.axis_x.y,
            d.x * self.axis_y.x + d.y * self.axis_y.y,
        )
    }

    /// The grid's frame to the mission frame.
    pub fn from_grid_frame(&self, q: Vec2) -> Vec2 {
        self.origin + self.axis_x * q.x + self.axis_y * q.y
    }

    /// A compass heading as a bearing in the grid's frame, where the row axis is "north":
    /// the paper's quadrants are then the grid's.
    pub fn heading_in_grid_deg(&self, heading_deg: f64) -> f64 {
        normalize_bearing_deg(heading_deg - (self.axis_bearing_deg - 90.0))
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

    /// Inside the grid's rectangle (a masked grid's area may be smaller: see its `Area`).
    pub fn contains(&self, point: Vec2) -> bool {
        let local = self.to_grid_frame(point);
        local.is_finite()
            && (0.0..=self.width_m).contains(&local.x)
            && (0.0..=self.height_m).contains(&local.y)
    }

    /// The nearest point of the grid's rectangle.
    pub fn clamp(&self, point: Vec2) -> Vec2 {
        if !self.is_turned() {
            // In the mission frame directly: a round trip through the grid frame would move
            // points by a rounding error, and today's plans are bit for bit today's.
            let o = self.origin;
            return Vec2::new(
                point.x.clamp(o.x, o.x + self.width_m),
                point.y.clamp(o.y, o.y + self.height_m),
            );
        }
        let local = self.to_grid_frame(point);
        self.from_grid_frame(Vec2::new(
            local.x.clamp(0.0, self.width_m),
            local.y.clamp(0.0, self.height_m),
        ))
    }

    /// How far `point` is outside the grid's rectangle; 0 inside, infinite for a point that
    /// is not finite.
    pub fn distance_outside(&self, point: Vec2) -> f64 {
        let local = self.to_grid_frame(point);
        if !local.is_finite() {
            return f64::INFINITY;
        }
        let dx = (-local.x).max(local.x - self.width_m).max(0.0);
        let dy = (-local.y).max(local.y - self.height_m).max(0.0);
        dx.hypot(dy)
    }

    /// Whether `other` has the same cells, look points and frame: cheap (the masks are
    /// compared by identity), for caches of per-grid work.
    pub fn same_layout(&self, other: &Grid) -> bool {
        let masks = match (&self.mask, &other.mask) {
            (None, None) => true,
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            _ => false,
        };
        masks
            && self.origin == other.origin
            && self.width_m == other.width_m
            && self.height_m == other.height_m
            && self.cell_m == other.cell_m
            && self.axis_bearing_deg == other.axis_bearing_deg
    }

    /// How far `point` is inside the rectangle from its nearest edge, along each axis: (from
    /// the low edge, from the high edge) for columns, then rows, in metres.
    pub fn edge_distances(&self, point: Vec2) -> [f64; 4] {
        let local = self.to_grid_frame(point);
        [
            local.x,
            self.width_m - local.x,
            local.y,
            self.height_m - local.y,
        ]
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
        let local = self.to_grid_frame(point);
        let col = ((local.x / self.cell_m) as u32).min(self.cols - 1);
        let row = ((local.y / self.cell_m) as u32).min(self.rows - 1);
        Ok(Cell { col, row })
    }

    /// The cell nearest `point`, clamping points outside the area onto its edge. A masked
    /// cell's look point (a planner's target) may lie just outside the cell's footprint: it
    /// still maps to its own cell.
    pub fn nearest_cell(&self, point: Vec2) -> Cell {
        let cell = self.geometric_cell(point);
        match &self.mask {
            Some(mask) if !is_look_point(mask.look[self.index(cell)], point) => self
                .neighbour_looked_from(mask, cell, point)
                .unwrap_or(cell),
            _ => cell,
        }
    }

    /// The cell a look at `point` saw: the cell holding it, or whose look point it is; `None`
    /// for a point outside the rectangle and not a look point.
    pub fn looked_cell(&self, point: Vec2) -> Option<Cell> {
        let cell = self.nearest_cell(point);
        let looked_from = self
            .mask
            .as_ref()
            .is_some_and(|mask| is_look_point(mask.look[self.index(cell)], point));
        (looked_from || self.contains(point)).then_some(cell)
    }

    /// The cell whose footprint holds `point` (clamped onto the rectangle).
    fn geometric_cell(&self, point: Vec2) -> Cell {
        let local = self.to_grid_frame(point);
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

    /// A cell near `cell` (two cells at most) whose look point is `point`.
    fn neighbour_looked_from(&self, mask: &Mask, cell: Cell, point: Vec2) -> Option<Cell> {
        const REACH: u32 = 2;
        let cols = cell.col.saturating_sub(REACH)..=(cell.col + REACH).min(self.cols - 1);
        let rows = cell.row.saturating_sub(REACH)..=(cell.row + REACH).min(self.rows - 1);
        rows.flat_map(|row| cols.clone().map(move |col| Cell { col, row }))
            .find(|&c| is_look_point(mask.look[self.index(c)], point))
    }

    /// The searchable cell nearest `point` (by look point), if any cell is searchable.
    pub fn nearest_searchable(&self, point: Vec2) -> Option<Cell> {
        let cell = self.nearest_cell(point);
        if self.is_searchable(cell) {
            return Some(cell);
        }
        self.searchable_cells().min_by(|a, b| {
            self.center(*a)
                .distance(point)
                .total_cmp(&self.center(*b).distance(point))
        })
    }

    /// Where a cell is looked at from: a masked cell's look point, else its geometric centre.
    pub fn center(&self, cell: Cell) -> Vec2 {
        match self
            .mask
            .as_ref()
            .and_then(|m| m.look.get(self.index(cell)))
        {
            Some(point) if point.is_finite() => *point,
            _ => self.geometric_center(cell),
        }
    }

    /// Centre of a cell (of its narrower part, for a partial last cell).
    pub fn geometric_center(&self, cell: Cell) -> Vec2 {
        let axis = |index: u32, extent: f64| {
            let low = f64::from(index) * self.cell_m;
            let high = (low + self.cell_m).min(extent);
            (low + high) / 2.0
        };
        self.from_grid_frame(Vec2::new(
            axis(cell.col, self.width_m),
            axis(cell.row, self.height_m),
        ))
    }

    /// The four corners of a cell's footprint (its part inside the rectangle), in the mission
    /// frame, counter-clockwise.
    pub fn footprint(&self, cell: Cell) -> [Vec2; 4] {
        let low_x = f64::from(cell.col) * self.cell_m;
        let low_y = f64::from(cell.row) * self.cell_m;
        let high_x = (low_x + self.cell_m).min(self.width_m);
        let high_y = (low_y + self.cell_m).min(self.height_m);
        [
            self.from_grid_frame(Vec2::new(low_x, low_y)),
            self.from_grid_frame(Vec2::new(high_x, low_y)),
            self.from_grid_frame(Vec2::new(high_x, high_y)),
            self.from_grid_frame(Vec2::new(low_x, high_y)),
        ]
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

/// `point` is (up to a rounding error in the mission's frame conversions) a look point.
fn is_look_point(look: Vec2, point: Vec2) -> bool {
    look.distance(point) <= 1e-6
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
    fn a_turned_grid_maps_through_its_frame() {
        // Columns along north-east: cell (0, 0) spans 10 m toward 45 deg from the origin.
        let grid = Grid::oriented(Vec2::new(5.0, 5.0), 45.0, 30.0, 20.0, 10.0).unwrap();
        assert!(grid.is_turned());
        let c = grid.geometric_center(Cell { col: 0, row: 0 });
        let expected = Vec2::new(5.0, 5.0)
            + Vec2::from_bearing_deg(45.0) * 5.0
            + Vec2::from_bearing_deg(315.0) * 5.0;
        assert!(c.distance(expected) < 1e-9, "{c:?}");
        assert_eq!(grid.cell_of(c).unwrap(), Cell { col: 0, row: 0 });
        let p = Vec2::new(17.0, -3.0);
        assert!(grid.from_grid_frame(grid.to_grid_frame(p)).distance(p) < 1e-9);
        // A heading along the columns is "east" in the grid's frame.
        assert!((grid.heading_in_grid_deg(45.0) - 90.0).abs() < 1e-9);
        assert_eq!(
            Grid::new(Vec2::ZERO, 10.0, 10.0, 1.0)
                .unwrap()
                .heading_in_grid_deg(33.0),
            33.0
        );
    }

    #[test]
    fn a_mask_keeps_the_cells_given_a_look_point() {
        let grid = Grid::new(Vec2::ZERO, 30.0, 10.0, 10.0)
            .unwrap()
            .with_mask(|cell, centre| (cell.col != 1).then_some(centre + Vec2::new(1.0, 0.0)))
            .unwrap();
        assert_eq!(grid.searchable_count(), 2);
        assert!(!grid.is_searchable(Cell { col: 1, row: 0 }));
        assert_eq!(grid.center(Cell { col: 2, row: 0 }), Vec2::new(26.0, 5.0));
        assert_eq!(
            grid.nearest_searchable(Vec2::new(15.0, 5.0)),
            Some(Cell { col: 0, row: 0 })
        );
        assert_eq!(grid.searchable_cells().count(), 2);
    }

    #[test]
    fn a_look_point_past_its_footprint_still_maps_to_its_cell() {
        let grid = crate::planner::test_grids::l_shape();
        let cell = Cell { col: 12, row: 5 };
        let look = grid.center(cell);
        // The look point lies in the footprint of the cell below.
        assert_eq!(grid.cell_of(look).unwrap(), Cell { col: 12, row: 4 });
        assert_eq!(grid.nearest_cell(look), cell);
        assert_eq!(grid.looked_cell(look), Some(cell));
        assert_eq!(
            grid.nearest_cell(grid.center(Cell { col: 12, row: 4 })).row,
            4
        );
        // Off the rectangle and no look point: no cell was looked at.
        assert_eq!(
            grid.looked_cell(grid.from_grid_frame(Vec2::new(-5.0, 5.0))),
            None
        );
        assert!(grid.same_layout(&grid.clone()));
        assert!(!grid.same_layout(&crate::planner::test_grids::l_shape()));
    }

    #[test]
    fn a_turned_rectangle_clamps_and_measures_in_its_own_frame() {
        let grid = Grid::oriented(Vec2::ZERO, 30.0, 100.0, 50.0, 10.0).unwrap();
        let beyond = grid.from_grid_frame(Vec2::new(130.0, -40.0));
        let clamped = grid.clamp(beyond);
        assert!(clamped.distance(grid.from_grid_frame(Vec2::new(100.0, 0.0))) < 1e-9);
        assert!((grid.distance_outside(beyond) - 50.0).abs() < 1e-9);
        assert_eq!(
            grid.distance_outside(Vec2::new(f64::NAN, 0.0)),
            f64::INFINITY
        );
        // Today's rectangle clamps exactly as before.
        let plain = Grid::new(Vec2::new(0.1, 0.2), 10.0, 10.0, 1.0).unwrap();
        assert_eq!(plain.clamp(Vec2::new(0.3, 99.0)), Vec2::new(0.3, 10.2));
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
