//! The lawn-mower (boustrophedon) baseline: lanes one cell apart over a rectangle of cells.

use super::{Cell, Grid, Plan, PlanError, Quadrant, WeightField};
use crate::geo::Vec2;

/// An inclusive rectangle of cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellRect {
    pub min: Cell,
    pub max: Cell,
}

impl CellRect {
    pub fn whole(grid: &Grid) -> Self {
        Self {
            min: Cell { col: 0, row: 0 },
            max: Cell {
                col: grid.cols() - 1,
                row: grid.rows() - 1,
            },
        }
    }

    pub fn cols(&self) -> u32 {
        self.max.col - self.min.col + 1
    }

    pub fn rows(&self) -> u32 {
        self.max.row - self.min.row + 1
    }
}

/// The searchable cells of `rect` in boustrophedon order, from the corner nearest `from`.
/// Lanes run along the longer side (fewer turns); with a multirotor the turn-around is at the
/// lane's last cell (QGroundControl's multirotor survey default of 0 m turn-around distance).
/// On a masked grid the lanes are clipped to the mask as QGroundControl clips its transects to
/// the polygon: the cells outside are skipped, a lane the mask cuts in pieces is flown piece
/// by piece (the gap crossed at the end of a piece), a lane with nothing to search is left
/// out, and the lanes flown alternate direction. The start is the first cell of whichever of
/// the four corner orders begins nearest `from`.
pub fn boustrophedon(grid: &Grid, rect: CellRect, from: Vec2) -> impl Iterator<Item = Cell> + '_ {
    let lanes_along_x = rect.cols() >= rect.rows();
    let orders = [(true, true), (false, true), (true, false), (false, false)];
    let start = |(col_up, row_up)| Lanes::new(grid, rect, lanes_along_x, col_up, row_up);
    let best = orders
        .into_iter()
        .filter_map(|order| {
            let first = start(order).next()?;
            Some((order, grid.center(first).distance(from)))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(orders[0], |(order, _)| order);
    start(best)
}

/// The walk of [`boustrophedon`]: lane by lane, each the other way from the last one flown.
struct Lanes<'a> {
    grid: &'a Grid,
    rect: CellRect,
    lanes_along_x: bool,
    col_up: bool,
    row_up: bool,
    lane_len: u32,
    lane_count: u32,
    lane: u32,
    step: u32,
    /// Lanes flown before this one (with a searchable cell): odd runs back the other way.
    flown: u32,
    this_lane_flown: bool,
}

impl<'a> Lanes<'a> {
    fn new(
        grid: &'a Grid,
        rect: CellRect,
        lanes_along_x: bool,
        col_up: bool,
        row_up: bool,
    ) -> Self {
        let (lane_len, lane_count) = if lanes_along_x {
            (rect.cols(), rect.rows())
        } else {
            (rect.rows(), rect.cols())
        };
        Self {
            grid,
            rect,
            lanes_along_x,
            col_up,
            row_up,
            lane_len,
            lane_count,
            lane: 0,
            step: 0,
            flown: 0,
            this_lane_flown: false,
        }
    }

    fn cell(&self) -> Cell {
        let along = if self.flown.is_multiple_of(2) {
            self.step
        } else {
            self.lane_len - 1 - self.step
        };
        let (dc, dr) = if self.lanes_along_x {
            (along, self.lane)
        } else {
            (self.lane, along)
        };
        Cell {
            col: if self.col_up {
                self.rect.min.col + dc
            } else {
                self.rect.max.col - dc
            },
            row: if self.row_up {
                self.rect.min.row + dr
            } else {
                self.rect.max.row - dr
            },
        }
    }
}

impl Iterator for Lanes<'_> {
    type Item = Cell;

    fn next(&mut self) -> Option<Cell> {
        while self.lane < self.lane_count {
            if self.step == self.lane_len {
                self.flown += u32::from(self.this_lane_flown);
                self.this_lane_flown = false;
                self.lane += 1;
                self.step = 0;
                continue;
            }
            let cell = self.cell();
            self.step += 1;
            if self.grid.is_searchable(cell) {
                self.this_lane_flown = true;
                return Some(cell);
            }
        }
        None
    }
}

/// The lawn-mower plan over the whole grid (its searchable cells) from the corner nearest
/// `start`. Waypoints carry
/// the weight map of the sighting, so the two plans can be compared cell by cell.
pub fn lawn_mower_plan(
    grid: &Grid,
    start: Vec2,
    survivor: Vec2,
    heading_deg: f64,
) -> Result<Plan, PlanError> {
    if !start.is_finite() {
        return Err(PlanError::invalid("start", "must be finite"));
    }
    let field = WeightField::new(grid, survivor, heading_deg)?;
    let waypoints = boustrophedon(grid, CellRect::whole(grid), start)
        .map(|cell| field.waypoint(grid, cell))
        .collect();
    Ok(Plan {
        strategy: "lawn-mower",
        n: field.weights.n,
        weights: field.weights,
        waypoints,
    })
}

/// The paper's second baseline: the survivor's cell, then lawn-mower lanes inside each
/// quadrant's rectangle (clipped to the mask, as [`boustrophedon`]), quadrants in the weight-based priority, each from the corner nearest
/// where the previous one ended.
pub fn weighted_lawn_mower_plan(
    grid: &Grid,
    start: Vec2,
    survivor: Vec2,
    heading_deg: f64,
) -> Result<Plan, PlanError> {
    if !start.is_finite() {
        return Err(PlanError::invalid("start", "must be finite"));
    }
    let field = WeightField::new(grid, survivor, heading_deg)?;
    let mut waypoints = Vec::with_capacity(grid.searchable_count());
    // The survivor's cell first, unless it is outside the area: then the drone comes
    // straight from `start`.
    let mut position = start;
    if grid.is_searchable(field.survivor) {
        waypoints.push(field.waypoint(grid, field.survivor));
        position = grid.center(field.survivor);
    }
    for &quadrant in &field.priority.order {
        let Some(rect) = quadrant_rect(grid, field.survivor, quadrant) else {
            continue;
        };
        for cell in boustrophedon(grid, rect, position) {
            waypoints.push(field.waypoint(grid, cell));
        }
        position = waypoints.last().map_or(position, |w| w.position());
    }
    Ok(Plan {
        strategy: "weighted-lawn-mower",
        n: field.weights.n,
        weights: field.weights,
        waypoints,
    })
}

/// The rectangle of cells of one pinwheel quadrant around `s`, if it has any.
pub fn quadrant_rect(grid: &Grid, s: Cell, quadrant: Quadrant) -> Option<CellRect> {
    let (last_col, last_row) = (grid.cols() - 1, grid.rows() - 1);
    // (min col, max col, min row, max row) as signed bounds; empty when min > max.
    let (c0, c1, r0, r1): (i64, i64, i64, i64) = {
        let (sc, sr) = (i64::from(s.col), i64::from(s.row));
        let (lc, lr) = (i64::from(last_col), i64::from(last_row));
        match quadrant {
            Quadrant::NE => (sc + 1, lc, sr, lr),
            Quadrant::NW => (0, sc, sr + 1, lr),
            Quadrant::SW => (0, sc - 1, 0, sr),
            Quadrant::SE => (sc, lc, 0, sr - 1),
        }
    };
    (c0 <= c1 && r0 <= r1).then_some(CellRect {
        min: Cell {
            col: c0 as u32,
            row: r0 as u32,
        },
        max: Cell {
            col: c1 as u32,
            row: r1 as u32,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::QuadrantPriority;
    use std::collections::HashSet;

    #[test]
    fn starts_at_the_nearest_corner_and_serpentines() {
        let grid = Grid::new(Vec2::ZERO, 4.0, 3.0, 1.0).unwrap();
        let cells: Vec<(u32, u32)> =
            boustrophedon(&grid, CellRect::whole(&grid), Vec2::new(0.0, 3.0))
                .map(|c| (c.col, c.row))
                .collect();
        assert_eq!(
            cells,
            [
                (0, 2),
                (1, 2),
                (2, 2),
                (3, 2),
                (3, 1),
                (2, 1),
                (1, 1),
                (0, 1),
                (0, 0),
                (1, 0),
                (2, 0),
                (3, 0)
            ]
        );
    }

    #[test]
    fn tall_rectangles_get_lanes_along_y() {
        let grid = Grid::new(Vec2::ZERO, 2.0, 5.0, 1.0).unwrap();
        let cells: Vec<Cell> =
            boustrophedon(&grid, CellRect::whole(&grid), Vec2::new(9.0, 0.0)).collect();
        assert_eq!(cells[0], Cell { col: 1, row: 0 });
        assert_eq!(cells[4], Cell { col: 1, row: 4 });
        assert_eq!(cells[5], Cell { col: 0, row: 4 });
        assert_eq!(cells.iter().collect::<HashSet<_>>().len(), 10);
    }

    #[test]
    fn every_step_is_to_a_neighbour() {
        let grid = Grid::new(Vec2::ZERO, 20.0, 20.0, 1.0).unwrap();
        let plan = lawn_mower_plan(&grid, Vec2::new(20.0, 20.0), Vec2::new(5.0, 5.0), 0.0).unwrap();
        assert_eq!(plan.waypoints.len(), 400);
        assert_eq!(plan.path_length_m(), 399.0);
        assert_eq!((plan.waypoints[0].col, plan.waypoints[0].row), (19, 19));
    }

    use crate::planner::test_grids::{at, masked, target_cell, with_hole};

    /// Every target is a searchable cell's look point, each searchable cell exactly once.
    fn assert_covers_once(grid: &Grid, plan: &Plan, name: &str) {
        let mut seen = HashSet::new();
        for w in &plan.waypoints {
            let cell = target_cell(grid, w.position());
            assert_eq!(cell, w.cell(), "{name}");
            assert!(seen.insert(cell), "{name}: {cell:?} twice");
        }
        assert_eq!(seen.len(), grid.searchable_count(), "{name}");
    }

    #[test]
    fn lanes_are_clipped_to_the_mask_along_the_longer_axis() {
        for (name, grid) in masked() {
            let plan = lawn_mower_plan(&grid, at(&grid, -30.0, -30.0), at(&grid, 35.0, 25.0), 0.0)
                .unwrap();
            assert_covers_once(&grid, &plan, name);
            // 20 columns by 12 rows: lanes along the columns, one per row, from the corner
            // nearest the start, each row flown whole before the next.
            assert_eq!(plan.waypoints[0].cell(), Cell { col: 0, row: 0 }, "{name}");
            let rows: Vec<u32> = plan.waypoints.iter().map(|w| w.row).collect();
            assert!(
                rows.windows(2).all(|r| r[1] == r[0] || r[1] == r[0] + 1),
                "{name}"
            );
            for w in plan.waypoints.windows(2) {
                if w[0].row == w[1].row {
                    // Along a lane: along the grid's columns, compass 30 or 210.
                    let step =
                        grid.geometric_center(w[1].cell()) - grid.geometric_center(w[0].cell());
                    let bearing = step.bearing_deg();
                    let off = crate::geo::bearing_difference_deg(bearing, 30.0).abs();
                    assert!(
                        off < 1e-6 || (off - 180.0).abs() < 1e-6,
                        "{name}: {bearing}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_lane_cut_by_a_hole_is_flown_piece_by_piece() {
        let grid = with_hole();
        let plan = lawn_mower_plan(&grid, at(&grid, 0.0, 0.0), at(&grid, 5.0, 5.0), 0.0).unwrap();
        // Row 5 is the sixth lane, flown back west: columns 19..13, the hole, 7..0.
        let lane: Vec<u32> = plan
            .waypoints
            .iter()
            .filter(|w| w.row == 5)
            .map(|w| w.col)
            .collect();
        let expected: Vec<u32> = (13..20).rev().chain((0..8).rev()).collect();
        assert_eq!(lane, expected);
    }

    #[test]
    fn a_tall_turned_grid_gets_lanes_along_its_rows() {
        let grid = Grid::oriented(Vec2::ZERO, 300.0, 40.0, 90.0, 10.0)
            .unwrap()
            .with_mask(|cell, centre| (cell.row != 3 || cell.col == 0).then_some(centre))
            .unwrap();
        let plan =
            lawn_mower_plan(&grid, Vec2::ZERO, grid.center(Cell { col: 1, row: 1 }), 0.0).unwrap();
        assert_covers_once(&grid, &plan, "tall");
        let cols: Vec<u32> = plan.waypoints.iter().map(|w| w.col).collect();
        assert!(cols.windows(2).all(|c| c[1] == c[0] || c[1] == c[0] + 1));
    }

    #[test]
    fn the_weighted_lawn_mower_covers_the_masked_quadrants_once() {
        for (name, grid) in masked() {
            for (survivor, heading) in [
                ((95.0, 55.0), 75.0),
                ((5.0, 5.0), 200.0),
                ((150.0, 80.0), 10.0),
            ] {
                let survivor = at(&grid, survivor.0, survivor.1);
                let plan =
                    weighted_lawn_mower_plan(&grid, at(&grid, 190.0, 0.0), survivor, heading)
                        .unwrap();
                assert_covers_once(&grid, &plan, name);
                let s = grid.cell_of(survivor).unwrap();
                if grid.is_searchable(s) {
                    assert_eq!(plan.waypoints[0].cell(), s, "{name}");
                }
                // Quadrant by quadrant in the priority order.
                let ranks: Vec<usize> = plan
                    .waypoints
                    .iter()
                    .filter_map(|w| w.quadrant)
                    .map(|q| {
                        QuadrantPriority::for_heading(grid.heading_in_grid_deg(heading))
                            .unwrap()
                            .rank(q)
                    })
                    .collect();
                assert!(ranks.windows(2).all(|r| r[0] <= r[1]), "{name}: {ranks:?}");
            }
        }
    }

    #[test]
    fn weighted_lawn_mower_covers_quadrants_in_priority_order() {
        let grid = Grid::new(Vec2::ZERO, 15.0, 11.0, 1.0).unwrap();
        let plan = weighted_lawn_mower_plan(&grid, Vec2::ZERO, Vec2::new(4.5, 7.5), 100.0).unwrap();
        assert_eq!(plan.waypoints.len(), grid.cell_count());
        let cells: HashSet<Cell> = plan.waypoints.iter().map(|w| w.cell()).collect();
        assert_eq!(cells.len(), grid.cell_count());
        assert_eq!(plan.waypoints[0].quadrant, None);
        // Heading 100 is SE; then left NE, right SW, opposite NW. Weights fall by quadrant.
        let mut last_rank_weight = u64::MAX;
        for w in &plan.waypoints[1..] {
            let band = plan.weights.of_rank(match w.quadrant {
                Some(Quadrant::SE) => 0,
                Some(Quadrant::NE) => 1,
                Some(Quadrant::SW) => 2,
                _ => 3,
            });
            assert!(band <= last_rank_weight);
            last_rank_weight = band;
        }
    }
}
