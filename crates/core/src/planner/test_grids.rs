//! Turned, masked grids for the planners' tests: what a polygon's area gives them.

use super::{Cell, Grid};
use crate::geo::Vec2;

/// 20 x 12 cells of 10 m, the columns along compass bearing 30, the corner of cell (0, 0)
/// away from home.
fn turned() -> Grid {
    match Grid::oriented(Vec2::new(-60.0, 25.0), 30.0, 200.0, 120.0, 10.0) {
        Ok(grid) => grid,
        Err(e) => panic!("{e}"),
    }
}

/// Where a masked cell is looked at from: off its centre as the edge rule moves it, and for
/// the cells on the inner edge of an L, past its own footprint into the cell below (the
/// nearest point inside an area that only just reaches the cell).
fn look_point(grid: &Grid, cell: Cell, centre: Vec2, inner_edge: bool) -> Vec2 {
    let along_rows = grid.from_grid_frame(Vec2::new(0.0, 1.0)) - grid.origin();
    let along_cols = grid.from_grid_frame(Vec2::new(1.0, 0.0)) - grid.origin();
    if inner_edge {
        centre - along_rows * 7.0
    } else if cell.col == 0 {
        centre + along_cols * 2.0
    } else {
        centre
    }
}

/// An L: the north-east block of 10 x 6 cells is outside the area.
pub(crate) fn l_shape() -> Grid {
    let grid = turned();
    let shaped = grid.clone().with_mask(|cell, centre| {
        let outside = cell.col >= 10 && cell.row >= 6;
        let inner_edge = cell.col >= 10 && cell.row == 5;
        (!outside).then(|| look_point(&grid, cell, centre, inner_edge))
    });
    match shaped {
        Ok(grid) => grid,
        Err(e) => panic!("{e}"),
    }
}

/// A hole of 5 x 4 cells in the middle (a no-fly zone), cutting the lanes through it in two.
pub(crate) fn with_hole() -> Grid {
    let grid = turned();
    let shaped = grid.clone().with_mask(|cell, centre| {
        let hole = (8..13).contains(&cell.col) && (4..8).contains(&cell.row);
        (!hole).then(|| look_point(&grid, cell, centre, false))
    });
    match shaped {
        Ok(grid) => grid,
        Err(e) => panic!("{e}"),
    }
}

/// Both, with a name for the assertion messages.
pub(crate) fn masked() -> [(&'static str, Grid); 2] {
    [("L shape", l_shape()), ("hole", with_hole())]
}

/// A point of the mission frame given in the grid's frame.
pub(crate) fn at(grid: &Grid, x: f64, y: f64) -> Vec2 {
    grid.from_grid_frame(Vec2::new(x, y))
}

/// The searchable cell `target` is the look point of; panics (a test failure) otherwise.
pub(crate) fn target_cell(grid: &Grid, target: Vec2) -> Cell {
    let cell = grid.nearest_cell(target);
    assert!(
        grid.is_searchable(cell),
        "{target:?} is in {cell:?}, outside the area"
    );
    assert!(
        grid.center(cell).distance(target) < 1e-9,
        "{target:?} is not the look point of {cell:?} ({:?})",
        grid.center(cell)
    );
    cell
}
