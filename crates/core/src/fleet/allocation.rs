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
/// then mows the part of each lane in its block, and is never far from a report in it. On a
/// masked grid the cuts share out the searchable cells (see [`PatrolSplit`]); this builds the
/// split for one cell, so callers asking for many keep a [`PatrolSplit`].
pub fn patrol_band(grid: &Grid, cell: Cell, drones: usize) -> usize {
    PatrolSplit::new(grid, drones).band(grid, cell)
}

/// The patrol's blocks for one grid and fleet size. On a rectangle the cuts are by lanes and
/// cells (equal blocks); on a masked grid by the searchable cells before them, so that every
/// block holds about as many cells to search.
#[derive(Debug, Clone, PartialEq)]
pub struct PatrolSplit {
    drones: usize,
    lanes_along_x: bool,
    across: usize,
    along: usize,
    /// A masked grid's cuts: the band across of each lane, and for each band across the band
    /// along of each position along the lanes.
    masked: Option<(Vec<usize>, Vec<Vec<usize>>)>,
}

impl PatrolSplit {
    pub fn new(grid: &Grid, drones: usize) -> Self {
        let drones = drones.max(1);
        let lanes_along_x = grid.cols() >= grid.rows();
        // The largest divisor of `drones` up to its square root cuts along the lanes.
        let along = (1..=drones)
            .take_while(|d| d * d <= drones)
            .filter(|d| drones.is_multiple_of(*d))
            .last()
            .unwrap_or(1);
        let across = drones / along;
        let masked = (drones > 1 && grid.is_masked()).then(|| {
            let (lanes, lane_len) = lane_shape(grid, lanes_along_x);
            let searchable = |lane: usize, at: usize| {
                let (a, b) = (lane as u32, at as u32);
                let cell = if lanes_along_x {
                    Cell { col: b, row: a }
                } else {
                    Cell { col: a, row: b }
                };
                grid.is_searchable(cell)
            };
            let per_lane: Vec<usize> = (0..lanes)
                .map(|lane| (0..lane_len).filter(|&at| searchable(lane, at)).count())
                .collect();
            let total: usize = per_lane.iter().sum();
            let mut before = 0;
            let lane_band: Vec<usize> = per_lane
                .iter()
                .map(|&count| {
                    let band = band_of(before, total, across);
                    before += count;
                    band
                })
                .collect();
            let at_band = (0..across)
                .map(|band| {
                    let per_at: Vec<usize> = (0..lane_len)
                        .map(|at| {
                            (0..lanes)
                                .filter(|&lane| lane_band[lane] == band && searchable(lane, at))
                                .count()
                        })
                        .collect();
                    let total: usize = per_at.iter().sum();
                    let mut before = 0;
                    per_at
                        .iter()
                        .map(|&count| {
                            let cut = band_of(before, total, along);
                            before += count;
                            cut
                        })
                        .collect()
                })
                .collect();
            (lane_band, at_band)
        });
        Self {
            drones,
            lanes_along_x,
            across,
            along,
            masked,
        }
    }

    /// The drones the split is for.
    pub fn drones(&self) -> usize {
        self.drones
    }

    /// The block of `cell` (of the grid the split was made for).
    pub fn band(&self, grid: &Grid, cell: Cell) -> usize {
        if self.drones <= 1 {
            return 0;
        }
        let (lane, at) = if self.lanes_along_x {
            (cell.row as usize, cell.col as usize)
        } else {
            (cell.col as usize, cell.row as usize)
        };
        match &self.masked {
            Some((lane_band, at_band)) => {
                let across = lane_band.get(lane).copied().unwrap_or(0);
                let along = at_band
                    .get(across)
                    .and_then(|bands| bands.get(at))
                    .copied()
                    .unwrap_or(0);
                across * self.along + along
            }
            None => {
                let (lanes, lane_len) = lane_shape(grid, self.lanes_along_x);
                band_of(lane, lanes, self.across) * self.along + band_of(at, lane_len, self.along)
            }
        }
    }
}

/// The number of lanes and the cells along each.
fn lane_shape(grid: &Grid, lanes_along_x: bool) -> (usize, usize) {
    let (cols, rows) = (grid.cols() as usize, grid.rows() as usize);
    if lanes_along_x {
        (rows, cols)
    } else {
        (cols, rows)
    }
}

/// The wedge of `cell` around the survivor's cell `survivor` in a search split between
/// `drones`: 0 for the survivor's cell; otherwise the cell's place along its ring's L-shaped
/// chain in its quadrant, cut into `drones` equal arcs.
pub fn search_wedge(survivor: Cell, cell: Cell, drones: usize) -> usize {
    match chain_place(survivor, cell) {
        Some((_, ring, along)) if drones > 1 => band_of(along as usize, 2 * ring as usize, drones),
        _ => 0,
    }
}

/// [`search_wedge`] on `grid`: on a masked grid the arcs share out the chain's searchable
/// cells, so no drone is left a wedge of cells outside the area.
pub fn search_wedge_on(grid: &Grid, survivor: Cell, cell: Cell, drones: usize) -> usize {
    if !grid.is_masked() {
        return search_wedge(survivor, cell, drones);
    }
    let Some((quadrant, ring, along)) = chain_place(survivor, cell).filter(|_| drones > 1) else {
        return 0;
    };
    let (sx, sy) = (i64::from(survivor.col), i64::from(survivor.row));
    let searchable = |k: i64| {
        // Back from the north-east quadrant's chain (see `chain_place`) to the cell.
        let (x, y) = if k < ring {
            (ring, k)
        } else {
            (2 * ring - k, ring)
        };
        let (dx, dy) = match quadrant {
            Quadrant::NE => (x, y),
            Quadrant::NW => (-y, x),
            Quadrant::SW => (-x, -y),
            Quadrant::SE => (y, -x),
        };
        let (col, row) = (sx + dx, sy + dy);
        (0..i64::from(grid.cols())).contains(&col)
            && (0..i64::from(grid.rows())).contains(&row)
            && grid.is_searchable(Cell {
                col: col as u32,
                row: row as u32,
            })
    };
    let rank = (0..along).filter(|&k| searchable(k)).count();
    let total = rank + (along..2 * ring).filter(|&k| searchable(k)).count();
    band_of(rank, total, drones)
}

/// The quadrant of `cell` around `survivor`, its ring, and its place along the ring's chain
/// in that quadrant; `None` for the survivor's cell.
fn chain_place(survivor: Cell, cell: Cell) -> Option<(Quadrant, i64, i64)> {
    let dx = i64::from(cell.col) - i64::from(survivor.col);
    let dy = i64::from(cell.row) - i64::from(survivor.row);
    let quadrant = Quadrant::of_offset(dx, dy)?;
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
    Some((quadrant, ring, along))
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

/// [`patrol_owner`] with the split made once for the drones alive (`split.drones()` of them).
pub fn patrol_owner_in(
    grid: &Grid,
    split: &PatrolSplit,
    cell: Cell,
    alive_by_id: &[DroneId],
) -> Option<DroneId> {
    alive_by_id.get(split.band(grid, cell)).copied()
}

/// Who flies `cell` of the search around `survivor`, among the drones alive in
/// [`search_order`].
pub fn search_owner(survivor: Cell, cell: Cell, order: &[DroneId]) -> Option<DroneId> {
    order
        .get(search_wedge(survivor, cell, order.len()))
        .copied()
}

/// [`search_owner`] on `grid`: a masked grid's arcs share out its searchable cells.
pub fn search_owner_on(
    grid: &Grid,
    survivor: Cell,
    cell: Cell,
    order: &[DroneId],
) -> Option<DroneId> {
    order
        .get(search_wedge_on(grid, survivor, cell, order.len()))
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
    fn a_masked_patrol_is_shared_out_by_the_cells_to_search() {
        use crate::planner::test_grids::masked;
        for (name, g) in masked() {
            for drones in 1..=6 {
                let split = PatrolSplit::new(&g, drones);
                let mut per_block = vec![0usize; drones];
                for cell in g.searchable_cells() {
                    let block = split.band(&g, cell);
                    assert_eq!(block, patrol_band(&g, cell, drones), "{name}");
                    per_block[block] += 1;
                }
                // Every drone a share, within two lanes' cells of the others' (the cuts
                // across are between whole lanes).
                let (min, max) = (per_block.iter().min(), per_block.iter().max());
                assert!(
                    max.zip(min).is_some_and(|(a, b)| *b > 0 && a - b <= 40),
                    "{name}, {drones}: {per_block:?}"
                );
            }
        }
        // Unmasked, the split is today's.
        let g = grid(12, 8);
        for drones in 1..=8 {
            let split = PatrolSplit::new(&g, drones);
            for cell in cells(&g) {
                assert_eq!(split.band(&g, cell), patrol_band(&g, cell, drones));
            }
        }
    }

    #[test]
    fn a_masked_ring_is_cut_into_arcs_of_its_cells_to_search() {
        use crate::planner::test_grids::l_shape;
        let g = l_shape();
        // In the corner of the L: the rings to the north-east run out of the area.
        let s = Cell { col: 8, row: 4 };
        for drones in [2usize, 3, 4] {
            let mut arcs: BTreeMap<(usize, i64, usize), usize> = BTreeMap::new();
            for cell in g.searchable_cells().filter(|&c| c != s) {
                let Some((q, ring, _)) = chain_place(s, cell) else {
                    continue;
                };
                let wedge = search_wedge_on(&g, s, cell, drones);
                *arcs.entry((q.index(), ring, wedge)).or_default() += 1;
            }
            for q in 0..4 {
                for ring in 1..=11i64 {
                    let sizes: Vec<usize> = (0..drones)
                        .map(|w| arcs.get(&(q, ring, w)).copied().unwrap_or(0))
                        .collect();
                    let spread =
                        sizes.iter().max().unwrap_or(&0) - sizes.iter().min().unwrap_or(&0);
                    assert!(spread <= 1, "quadrant {q} ring {ring}, {drones}: {sizes:?}");
                }
            }
        }
        // Unmasked, the wedges are today's.
        let plain = grid(20, 12);
        for cell in cells(&plain) {
            assert_eq!(
                search_wedge_on(&plain, s, cell, 3),
                search_wedge(s, cell, 3)
            );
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
