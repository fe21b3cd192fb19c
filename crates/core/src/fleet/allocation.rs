//! Who flies which cell: a split every drone computes alike from the same shared state, so
//! the fleet needs no leader. Pure functions of the grid, the report and the drones alive.
//!
//! - **Patrol**: the area is cut into one block per drone (2 x 2 for four), in drone-id
//!   order, and each drone mows the lanes of its own block.
//! - **Search** (a route strategy): every quadrant around the survivor's cell is cut into one
//!   wedge per drone along its L-shaped rings, so each drone searches the same quadrant in
//!   the same priority order, ring by ring, on its own arc: the fleet widens the search
//!   around the report K times faster. Wedge `i` goes to the `i`-th drone by distance from the
//!   report when it came (the authors' nearest-UAV rule), and the survivor's own cell to the
//!   nearest.

use crate::geo::Vec2;
use crate::planner::{Cell, Grid, Quadrant};

/// A drone of the fleet: its id, unique in the fleet.
pub type DroneId = u16;

/// The block of `cell` in a patrol split between `drones` (0..drones): the area is cut
/// into `across x along` blocks (as square as `drones` allows: 2 x 2 for four), across the
/// lanes and along them, as the lawn-mower flies its lanes along the longer side. A drone
/// then mows the part of each lane in its block, and is never far from a report in it.
pub fn patrol_band(grid: &Grid, cell: Cell, drones: usize) -> usize {
    if drones <= 1 {
        return 0;
    }
    let lanes_along_x = grid.cols() >= grid.rows();
    let (lane, lanes, at, lane_len) = if lanes_along_x {
        (cell.row, grid.rows(), cell.col, grid.cols())
    } else {
        (cell.col, grid.cols(), cell.row, grid.rows())
    };
    // The largest divisor of `drones` up to its square root cuts along the lanes.
    let along = (1..=drones)
        .take_while(|d| d * d <= drones)
        .filter(|d| drones.is_multiple_of(*d))
        .last()
        .unwrap_or(1);
    let across = drones / along;
    band_of(lane as usize, lanes as usize, across) * along
        + band_of(at as usize, lane_len as usize, along)
}

/// The wedge of `cell` around the survivor's cell `survivor` in a search split between
/// `drones`: 0 for the survivor's cell; otherwise the cell's place along its ring's L-shaped
/// chain in its quadrant, cut into `drones` equal arcs.
pub fn search_wedge(survivor: Cell, cell: Cell, drones: usize) -> usize {
    if drones <= 1 {
        return 0;
    }
    let dx = i64::from(cell.col) - i64::from(survivor.col);
    let dy = i64::from(cell.row) - i64::from(survivor.row);
    let Some(quadrant) = Quadrant::of_offset(dx, dy) else {
        return 0;
    };
    // Turned into the north-east quadrant ({x > 0, y >= 0}), where the chain of ring d runs up
    // the east side from (d, 0) to (d, d-1), then west along the top from (d, d) to (1, d).
    let (x, y) = match quadrant {
        Quadrant::NE => (dx, dy),
        Quadrant::NW => (dy, -dx),
        Quadrant::SW => (-dx, -dy),
        Quadrant::SE => (-dy, dx),
    };
    let ring = x.max(y);
    let along = if x == ring { y } else { 2 * ring - x };
    band_of(along as usize, 2 * ring as usize, drones)
}

/// Which of `bands` equal bands position `at` of `len` falls in.
fn band_of(at: usize, len: usize, bands: usize) -> usize {
    if len == 0 {
        return 0;
    }
    (at * bands / len).min(bands - 1)
}

/// The order the drones take the search wedges in: nearest the report first (ties by id).
/// `positions` holds every drone alive with where it was when the report came.
pub fn search_order(positions: &[(DroneId, Vec2)], report: Vec2) -> Vec<DroneId> {
    let mut order: Vec<(f64, DroneId)> = positions
        .iter()
        .map(|&(id, at)| {
            let distance = at.distance(report);
            (
                if distance.is_finite() {
                    distance
                } else {
                    f64::MAX
                },
                id,
            )
        })
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    order.into_iter().map(|(_, id)| id).collect()
}

/// Who flies `cell` of the patrol, among the drones alive sorted by id.
pub fn patrol_owner(grid: &Grid, cell: Cell, alive_by_id: &[DroneId]) -> Option<DroneId> {
    alive_by_id
        .get(patrol_band(grid, cell, alive_by_id.len()))
        .copied()
}

/// Who flies `cell` of the search around `survivor`, among the drones alive in
/// [`search_order`].
pub fn search_owner(survivor: Cell, cell: Cell, order: &[DroneId]) -> Option<DroneId> {
    order
        .get(search_wedge(survivor, cell, order.len()))
        .copied()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn grid(cols: u32, rows: u32) -> Grid {
        match Grid::new(Vec2::ZERO, cols as f64 * 10.0, rows as f64 * 10.0, 10.0) {
            Ok(grid) => grid,
            Err(e) => panic!("{e}"),
        }
    }

    fn cells(grid: &Grid) -> impl Iterator<Item = Cell> + '_ {
        (0..grid.cell_count()).map(|i| grid.cell_at_index(i))
    }

    #[test]
    fn one_drone_owns_everything() {
        let g = grid(7, 5);
        let s = Cell { col: 3, row: 2 };
        for cell in cells(&g) {
            assert_eq!(patrol_owner(&g, cell, &[9]), Some(9));
            assert_eq!(search_owner(s, cell, &[9]), Some(9));
        }
    }

    #[test]
    fn patrol_blocks_are_near_equal_rectangles() {
        // 12 columns x 8 rows: lanes run along x, one per row.
        let g = grid(12, 8);
        for drones in 1..=8 {
            let mut per_block = vec![0usize; drones];
            let mut extent: BTreeMap<usize, (u32, u32, u32, u32)> = BTreeMap::new();
            for cell in cells(&g) {
                let block = patrol_band(&g, cell, drones);
                per_block[block] += 1;
                let e = extent.entry(block).or_insert((u32::MAX, 0, u32::MAX, 0));
                *e = (
                    e.0.min(cell.col),
                    e.1.max(cell.col),
                    e.2.min(cell.row),
                    e.3.max(cell.row),
                );
            }
            // Each block is a rectangle: its bounding box holds only its own cells.
            for (block, &(c0, c1, r0, r1)) in &extent {
                assert_eq!(((c1 - c0 + 1) * (r1 - r0 + 1)) as usize, per_block[*block]);
            }
            let (min, max) = (per_block.iter().min(), per_block.iter().max());
            assert!(
                max.zip(min).is_some_and(|(a, b)| a - b <= 12),
                "{drones}: {per_block:?}"
            );
        }
        // Four drones: two blocks across the lanes, two along them.
        assert_eq!(patrol_band(&g, Cell { col: 0, row: 0 }, 4), 0);
        assert_eq!(patrol_band(&g, Cell { col: 11, row: 0 }, 4), 1);
        assert_eq!(patrol_band(&g, Cell { col: 0, row: 7 }, 4), 2);
    }

    #[test]
    fn every_ring_of_every_quadrant_is_cut_into_near_equal_arcs() {
        let s = Cell { col: 20, row: 20 };
        for drones in [2usize, 3, 4] {
            for ring in 1..=10i64 {
                let mut arcs: BTreeMap<(usize, usize), usize> = BTreeMap::new();
                for dx in -ring..=ring {
                    for dy in -ring..=ring {
                        if dx.abs().max(dy.abs()) != ring {
                            continue;
                        }
                        let cell = Cell {
                            col: (20 + dx) as u32,
                            row: (20 + dy) as u32,
                        };
                        let q = Quadrant::of_offset(dx, dy).map_or(9, Quadrant::index);
                        *arcs.entry((q, search_wedge(s, cell, drones))).or_default() += 1;
                    }
                }
                // Each quadrant's chain of ring d holds 2d cells, cut in `drones` arcs that
                // differ by at most one cell.
                for q in 0..4 {
                    let sizes: Vec<usize> = (0..drones)
                        .map(|w| arcs.get(&(q, w)).copied().unwrap_or(0))
                        .collect();
                    assert_eq!(sizes.iter().sum::<usize>(), 2 * ring as usize);
                    let spread =
                        sizes.iter().max().unwrap_or(&0) - sizes.iter().min().unwrap_or(&0);
                    assert!(spread <= 1, "ring {ring}, {drones} drones: {sizes:?}");
                }
            }
        }
    }

    #[test]
    fn a_wedge_is_contiguous_from_ring_to_ring() {
        // The same arc of the next ring starts next to this one: a drone steps outward.
        let s = Cell { col: 30, row: 30 };
        for drones in [2usize, 4] {
            for wedge in 0..drones {
                for ring in 2..12i64 {
                    let arc = |d: i64| -> Vec<(i64, i64)> {
                        (-d..=d)
                            .flat_map(|dx| (-d..=d).map(move |dy| (dx, dy)))
                            .filter(|&(dx, dy)| dx.abs().max(dy.abs()) == d && dx > 0 && dy >= 0)
                            .filter(|&(dx, dy)| {
                                let c = Cell {
                                    col: (30 + dx) as u32,
                                    row: (30 + dy) as u32,
                                };
                                search_wedge(s, c, drones) == wedge
                            })
                            .collect()
                    };
                    let (inner, outer) = (arc(ring), arc(ring + 1));
                    let near = outer.iter().any(|o| {
                        inner
                            .iter()
                            .any(|i| (o.0 - i.0).abs().max((o.1 - i.1).abs()) <= 1)
                    });
                    assert!(near, "wedge {wedge} of {drones}, ring {ring}");
                }
            }
        }
    }

    #[test]
    fn the_nearest_drone_takes_the_survivor_cell_and_ties_go_by_id() {
        let report = Vec2::new(100.0, 100.0);
        let order = search_order(
            &[
                (3, Vec2::new(0.0, 0.0)),
                (1, Vec2::new(90.0, 100.0)),
                (2, Vec2::new(200.0, 200.0)),
                (7, Vec2::new(110.0, 100.0)),
            ],
            report,
        );
        assert_eq!(order, vec![1, 7, 2, 3]);
        let s = Cell { col: 5, row: 5 };
        assert_eq!(search_owner(s, s, &order), Some(1));
        // A position that is not a number sorts last rather than breaking the order.
        let order = search_order(&[(1, Vec2::new(f64::NAN, 0.0)), (2, Vec2::ZERO)], report);
        assert_eq!(order, vec![2, 1]);
    }

    #[test]
    fn every_drone_computes_the_same_owner_and_every_cell_has_one() {
        let g = grid(20, 20);
        let s = Cell { col: 4, row: 15 };
        let order = [5, 2, 8, 1];
        let mut owned = BTreeMap::new();
        for cell in cells(&g) {
            let owner = search_owner(s, cell, &order);
            assert!(owner.is_some());
            assert_eq!(owner, search_owner(s, cell, &order));
            *owned.entry(owner).or_insert(0) += 1;
        }
        // Near-equal shares, with edges clipping some arcs.
        assert_eq!(owned.len(), 4);
        assert!(owned.values().all(|&n| n > 60), "{owned:?}");
    }
}
