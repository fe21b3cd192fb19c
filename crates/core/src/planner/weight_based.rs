//! The paper's weight-based ordering, generated in weight order without a general sort.
//!
//! Cell weights are W_q (N - d + 1) with W_i > N W_(i+1), so descending weight is the
//! lexicographic order (quadrant rank, ring). Inside one ring of one quadrant the cells form
//! an L-shaped chain (clipped by the grid); it is walked from whichever end is nearer the
//! previous waypoint, which makes consecutive rings a serpentine with unit steps.

use super::{Cell, Grid, Plan, PlanError, Quadrant, QuadrantPriority, Waypoint, Weights};
use crate::geo::Vec2;

/// The paper's weight map for one sighting: survivor cell, quadrant priority and weights.
#[derive(Debug, Clone, PartialEq)]
pub struct WeightField {
    pub survivor: Cell,
    pub priority: QuadrantPriority,
    pub weights: Weights,
}

impl WeightField {
    /// The field of a sighting at `survivor` heading `heading_deg` (compass). The quadrants
    /// are the grid's (its columns "east", its rows "north"), so the heading is taken into
    /// the grid's frame first.
    pub fn new(grid: &Grid, survivor: Vec2, heading_deg: f64) -> Result<Self, PlanError> {
        let priority = QuadrantPriority::for_heading(grid.heading_in_grid_deg(heading_deg))?;
        let survivor = grid.cell_of(survivor)?;
        // The largest ring in the grid: the paper's max(Xe - Xs, Ye - Ys), taken over all four
        // edges so that a survivor past the middle still gives every cell 1 <= d <= N.
        let n = [
            survivor.col,
            grid.cols() - 1 - survivor.col,
            survivor.row,
            grid.rows() - 1 - survivor.row,
        ]
        .into_iter()
        .max()
        .unwrap_or(0);
        // A masked grid's N is the largest ring holding a searchable cell (at least 1, so
        // that the weights exist with a single cell to search).
        let n = if grid.is_masked() && n > 0 {
            let ring = |cell: Cell| {
                cell.col
                    .abs_diff(survivor.col)
                    .max(cell.row.abs_diff(survivor.row))
            };
            grid.searchable_cells().map(ring).max().unwrap_or(0).max(1)
        } else {
            n
        };
        let weights = Weights::for_rings(u64::from(n))?;
        Ok(Self {
            survivor,
            priority,
            weights,
        })
    }

    pub fn ring(&self, cell: Cell) -> u32 {
        cell.col
            .abs_diff(self.survivor.col)
            .max(cell.row.abs_diff(self.survivor.row))
    }

    pub fn quadrant(&self, cell: Cell) -> Option<Quadrant> {
        Quadrant::of_offset(
            i64::from(cell.col) - i64::from(self.survivor.col),
            i64::from(cell.row) - i64::from(self.survivor.row),
        )
    }

    pub fn weight(&self, cell: Cell) -> u64 {
        let ring = u64::from(self.ring(cell));
        let rank = self.quadrant(cell).map_or(0, |q| self.priority.rank(q));
        self.weights.of_cell(rank, ring)
    }

    /// The waypoint of a cell, annotated with its place in this field.
    pub fn waypoint(&self, grid: &Grid, cell: Cell) -> Waypoint {
        let centre = grid.center(cell);
        Waypoint {
            x: centre.x,
            y: centre.y,
            col: cell.col,
            row: cell.row,
            ring: self.ring(cell),
            quadrant: self.quadrant(cell),
            weight: self.weight(cell),
        }
    }
}

/// The weight-based plan: every searchable cell once, in descending weight (the paper's ring
/// and quadrant order, minus the cells outside the area).
pub fn weight_based_plan(grid: &Grid, survivor: Vec2, heading_deg: f64) -> Result<Plan, PlanError> {
    let field = WeightField::new(grid, survivor, heading_deg)?;
    let mut waypoints = Vec::with_capacity(grid.searchable_count());
    if grid.is_searchable(field.survivor) {
        waypoints.push(field.waypoint(grid, field.survivor));
    }
    let mut previous = field.survivor;
    for &quadrant in &field.priority.order {
        for ring in 1..=field.weights.n as i64 {
            let chain = RingChain::new(grid, field.survivor, quadrant, ring);
            let (Some(first), Some(last)) = (chain.first(grid), chain.last(grid)) else {
                continue;
            };
            let reverse = cell_distance2(previous, last) < cell_distance2(previous, first);
            let mut emit = |cell: Cell| {
                if grid.is_searchable(cell) {
                    waypoints.push(field.waypoint(grid, cell));
                }
            };
            if reverse {
                chain.for_each_reversed(&mut emit);
                previous = first;
            } else {
                chain.for_each(&mut emit);
                previous = last;
            }
        }
    }
    debug_assert_eq!(waypoints.len(), grid.searchable_count());
    Ok(Plan {
        strategy: "weight-based",
        n: field.weights.n,
        weights: field.weights,
        waypoints,
    })
}

fn cell_distance2(a: Cell, b: Cell) -> u64 {
    let dx = u64::from(a.col.abs_diff(b.col));
    let dy = u64::from(a.row.abs_diff(b.row));
    dx * dx + dy * dy
}

/// A straight run of cells `origin + k * step` for k in `first..=last`, already clipped.
#[derive(Debug, Clone, Copy)]
struct Leg {
    origin: (i64, i64),
    step: (i64, i64),
    first: i64,
    last: i64,
}

impl Leg {
    /// The leg of `len` cells from `origin` along `step`, clipped to the grid.
    fn clipped(grid: &Grid, origin: (i64, i64), step: (i64, i64), len: i64) -> Option<Leg> {
        let (mut first, mut last) = (0, len - 1);
        for (start, dir, size) in [
            (origin.0, step.0, i64::from(grid.cols())),
            (origin.1, step.1, i64::from(grid.rows())),
        ] {
            // Keep 0 <= start + k * dir <= size - 1.
            match dir {
                0 if !(0..size).contains(&start) => return None,
                0 => {}
                1 => {
                    first = first.max(-start);
                    last = last.min(size - 1 - start);
                }
                _ => {
                    first = first.max(start - (size - 1));
                    last = last.min(start);
                }
            }
        }
        (first <= last).then_some(Leg {
            origin,
            step,
            first,
            last,
        })
    }

    fn cell(&self, k: i64) -> Cell {
        // Clipping keeps both coordinates inside the grid, so they fit u32.
        Cell {
            col: (self.origin.0 + k * self.step.0) as u32,
            row: (self.origin.1 + k * self.step.1) as u32,
        }
    }
}

/// The cells of one ring of one quadrant, as two legs of an L. In NE (dx>0, dy>=0) at ring d:
/// up the east side from (d, 0) to (d, d-1), then west along the top from (d, d) to (1, d).
/// The other quadrants are this rotated counter-clockwise.
struct RingChain {
    legs: [Option<Leg>; 2],
}

impl RingChain {
    fn new(grid: &Grid, survivor: Cell, quadrant: Quadrant, ring: i64) -> Self {
        let rotate = |(x, y): (i64, i64)| -> (i64, i64) {
            let mut p = (x, y);
            for _ in 0..quadrant.index() {
                p = (-p.1, p.0);
            }
            p
        };
        let (sx, sy) = (i64::from(survivor.col), i64::from(survivor.row));
        let leg = |start: (i64, i64), step: (i64, i64)| {
            let start = rotate(start);
            Leg::clipped(grid, (sx + start.0, sy + start.1), rotate(step), ring)
        };
        Self {
            legs: [leg((ring, 0), (0, 1)), leg((ring, ring), (-1, 0))],
        }
    }

    /// The chain's first searchable cell.
    fn first(&self, grid: &Grid) -> Option<Cell> {
        self.legs
            .iter()
            .flatten()
            .flat_map(|l| (l.first..=l.last).map(|k| l.cell(k)))
            .find(|&cell| grid.is_searchable(cell))
    }

    /// The chain's last searchable cell.
    fn last(&self, grid: &Grid) -> Option<Cell> {
        self.legs
            .iter()
            .flatten()
            .rev()
            .flat_map(|l| (l.first..=l.last).rev().map(|k| l.cell(k)))
            .find(|&cell| grid.is_searchable(cell))
    }

    fn for_each(&self, emit: &mut impl FnMut(Cell)) {
        for leg in self.legs.iter().flatten() {
            (leg.first..=leg.last).for_each(|k| emit(leg.cell(k)));
        }
    }

    fn for_each_reversed(&self, emit: &mut impl FnMut(Cell)) {
        for leg in self.legs.iter().flatten().rev() {
            (leg.first..=leg.last).rev().for_each(|k| emit(leg.cell(k)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    fn grid(w: f64, h: f64) -> Grid {
        Grid::new(Vec2::ZERO, w, h, 1.0).unwrap()
    }

    #[test]
    fn survivor_first_then_heading_left_right_opposite() {
        let g = grid(20.0, 20.0);
        let plan = weight_based_plan(&g, Vec2::new(10.5, 10.5), 45.0).unwrap();
        assert_eq!(plan.waypoints.len(), 400);
        let first = plan.waypoints[0];
        assert_eq!((first.col, first.row, first.ring), (10, 10, 0));
        assert_eq!(first.quadrant, None);
        assert_eq!(first.weight, plan.weights.w5);
        // N = largest distance to an edge: col 10 -> col 0 is 10 rings.
        assert_eq!(plan.n, 10);
        let order: Vec<Quadrant> = plan.waypoints[1..].iter().filter_map(|w| w.quadrant).fold(
            Vec::new(),
            |mut seen, q| {
                if seen.last() != Some(&q) {
                    seen.push(q);
                }
                seen
            },
        );
        assert_eq!(
            order,
            [Quadrant::NE, Quadrant::NW, Quadrant::SE, Quadrant::SW]
        );
    }

    #[test]
    fn rings_go_outward_and_weights_never_increase() {
        let g = grid(20.0, 20.0);
        let plan = weight_based_plan(&g, Vec2::new(3.2, 15.9), 200.0).unwrap();
        for pair in plan.waypoints.windows(2) {
            assert!(pair[0].weight >= pair[1].weight, "{pair:?}");
            if pair[0].quadrant == pair[1].quadrant {
                assert!(pair[0].ring <= pair[1].ring);
            }
        }
    }

    #[test]
    fn every_cell_exactly_once_even_at_corners() {
        for (x, y) in [
            (0.0, 0.0),
            (19.99, 0.0),
            (0.0, 12.0),
            (19.99, 12.0),
            (7.3, 4.4),
        ] {
            let g = grid(20.0, 12.0);
            let plan = weight_based_plan(&g, Vec2::new(x, y), 135.0).unwrap();
            let cells: HashSet<Cell> = plan.waypoints.iter().map(Waypoint::cell).collect();
            assert_eq!(cells.len(), g.cell_count());
            assert_eq!(plan.waypoints.len(), g.cell_count());
        }
    }

    #[test]
    fn weights_match_the_field() {
        let g = grid(9.0, 5.0);
        let field = WeightField::new(&g, Vec2::new(2.5, 2.5), 300.0).unwrap();
        let plan = weight_based_plan(&g, Vec2::new(2.5, 2.5), 300.0).unwrap();
        for w in &plan.waypoints {
            let rank = w.quadrant.map_or(0, |q| field.priority.rank(q));
            assert_eq!(w.weight, field.weights.of_cell(rank, u64::from(w.ring)));
        }
    }

    #[test]
    fn ties_make_a_short_serpentine() {
        // In the middle of a big grid, every step inside a quadrant is to an adjacent cell
        // (diagonal at most), so the path is close to one cell per waypoint.
        let g = grid(41.0, 41.0);
        let plan = weight_based_plan(&g, Vec2::new(20.5, 20.5), 10.0).unwrap();
        let length = plan.path_length_m();
        let cells = plan.waypoints.len() as f64;
        assert!(length < cells * 1.2, "path {length} m for {cells} cells");
    }

    #[test]
    fn single_row_grid() {
        let g = grid(10.0, 1.0);
        let plan = weight_based_plan(&g, Vec2::new(4.5, 0.5), 90.0).unwrap();
        let cols: Vec<u32> = plan.waypoints.iter().map(|w| w.col).collect();
        assert_eq!(cols, [4, 5, 6, 7, 8, 9, 3, 2, 1, 0]);
    }

    #[test]
    fn on_a_masked_turned_grid_the_order_is_the_papers_minus_the_cells_outside() {
        use crate::planner::test_grids::{at, masked, target_cell};
        for (name, g) in masked() {
            for (x, y, heading) in [
                (95.0, 55.0, 75.0),
                (150.0, 100.0, 300.0),
                (3.0, 118.0, 150.0),
            ] {
                let survivor = at(&g, x, y);
                let plan = weight_based_plan(&g, survivor, heading).unwrap();
                let mut seen = HashSet::new();
                for w in &plan.waypoints {
                    assert_eq!(target_cell(&g, w.position()), w.cell(), "{name}");
                    assert!(seen.insert(w.cell()), "{name}: {:?} twice", w.cell());
                }
                assert_eq!(seen.len(), g.searchable_count(), "{name}");
                for pair in plan.waypoints.windows(2) {
                    assert!(pair[0].weight >= pair[1].weight, "{name}: {pair:?}");
                }
                // The unmasked plan of the same grid, with the cells outside left out.
                let whole = Grid::oriented(g.origin(), 30.0, 200.0, 120.0, 10.0).unwrap();
                let expected: Vec<Cell> = weight_based_plan(&whole, survivor, heading)
                    .unwrap()
                    .waypoints
                    .iter()
                    .map(Waypoint::cell)
                    .filter(|&c| g.is_searchable(c))
                    .collect();
                let cells: Vec<Cell> = plan.waypoints.iter().map(Waypoint::cell).collect();
                let order = |cells: &[Cell]| -> Vec<(u64, u32)> {
                    let field = WeightField::new(&g, survivor, heading).unwrap();
                    cells
                        .iter()
                        .map(|&c| (u64::MAX - field.weight(c), field.ring(c)))
                        .collect()
                };
                assert_eq!(order(&cells), order(&expected), "{name}");
            }
        }
    }

    #[test]
    fn the_quadrants_are_the_grids() {
        // Columns along compass 30, rows along compass 300: a survivor heading compass 345,
        // between the two, heads 45 degrees in the grid's frame, into its NE quadrant (up the
        // columns and the rows).
        let g = crate::planner::test_grids::with_hole();
        let survivor = crate::planner::test_grids::at(&g, 45.0, 25.0);
        let plan = weight_based_plan(&g, survivor, 345.0).unwrap();
        assert_eq!(plan.waypoints[1].quadrant, Some(Quadrant::NE));
        let field = WeightField::new(&g, survivor, 345.0).unwrap();
        assert_eq!(
            field.priority.order,
            [Quadrant::NE, Quadrant::NW, Quadrant::SE, Quadrant::SW]
        );
        // N is the largest ring holding a cell to search.
        assert_eq!(plan.n, 15);
    }

    #[test]
    fn a_survivor_in_a_masked_out_cell_is_not_a_target() {
        let g = crate::planner::test_grids::l_shape();
        let survivor = crate::planner::test_grids::at(&g, 150.0, 100.0);
        let plan = weight_based_plan(&g, survivor, 0.0).unwrap();
        assert!(plan.waypoints.iter().all(|w| g.is_searchable(w.cell())));
        assert_eq!(plan.waypoints.len(), g.searchable_count());
    }

    #[test]
    fn one_cell_grid_is_an_error_not_a_panic() {
        let g = grid(1.0, 1.0);
        assert!(weight_based_plan(&g, Vec2::new(0.5, 0.5), 0.0).is_err());
    }
}
