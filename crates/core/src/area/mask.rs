//! The search grid of a polygon: turned along its longest side, masked to the cells the area
//! covers, each looked at from a point inside the area and clear of the no-fly zones.

use super::polygon::{Bbox, area_and_moment, clip_convex, clip_half_plane};
use super::route::Obstacles;
use super::validate::check_parameter;
use super::{Area, AreaError};
use crate::geo::Vec2;
use crate::planner::{Cell, Grid};

/// A cell whose part inside the area is below this fraction of a full cell is not searched.
const MIN_PART: f64 = 1e-6;
/// How far inside the polygon, or outside a grown zone, a look point moved onto it is put.
const LOOK_INSET_M: f64 = 0.01;
/// How much nearer the outside a cell on the polygon's edge is looked at from: the daemon's
/// default acceptance radius, the shift the mission gives a rectangle's edge cells.
const EDGE_LOOK_SHIFT_M: f64 = 3.0;
/// Samples per side of the lattice tried when no simpler look point qualifies.
const LATTICE: usize = 6;

pub(super) fn grid(area: &Area, cell_m: f64, margin_m: f64) -> Result<Grid, AreaError> {
    check_parameter("cell side", cell_m, false)?;
    check_parameter("no-fly margin", margin_m, true)?;
    if let Some(r) = area.rectangle
        && area.exclusions.is_empty()
    {
        return Ok(Grid::new(r.origin, r.width_m, r.height_m, cell_m)?);
    }
    let bearing = longest_side_bearing_deg(&area.inclusion);
    let frame = Grid::oriented(Vec2::ZERO, bearing, 1.0, 1.0, 1.0)?;
    let turned: Vec<Vec2> = area
        .inclusion
        .iter()
        .map(|&p| frame.to_grid_frame(p))
        .collect();
    let bounds = Bbox::of(&turned);
    let size = bounds.max - bounds.min;
    let grid = Grid::oriented(
        frame.from_grid_frame(bounds.min),
        bearing,
        size.x,
        size.y,
        cell_m,
    )?;
    let mut masker = Masker::new(area, &grid, margin_m);
    let masked = grid.with_mask(|cell, _| masker.look_point(cell))?;
    if masked.searchable_count() == 0 {
        return Err(AreaError::NoSearchableCell { cell_m });
    }
    Ok(masked)
}

/// Compass bearing, in [0, 180), of the polygon's longest side (the first of equals).
pub(super) fn longest_side_bearing_deg(polygon: &[Vec2]) -> f64 {
    let n = polygon.len();
    let mut longest = Vec2::new(1.0, 0.0);
    let mut length = 0.0;
    for i in 0..n {
        let side = polygon[(i + 1) % n] - polygon[i];
        if side.length() > length {
            length = side.length();
            longest = side;
        }
    }
    let bearing = longest.bearing_deg();
    if bearing >= 180.0 {
        bearing - 180.0
    } else {
        bearing
    }
}

/// The state of one pass over the cells, row by row.
struct Masker {
    grid: Grid,
    obstacles: Obstacles,
    /// The inclusion polygon and the zones' convex pieces, in the grid's frame.
    inclusion: Vec<Vec2>,
    zone_pieces: Vec<(Vec<Vec2>, Bbox)>,
    /// The inclusion polygon clipped to the current row.
    row: Option<u32>,
    strip: Vec<Vec2>,
    scratch: Vec<Vec2>,
    part: Vec<Vec2>,
}

impl Masker {
    fn new(area: &Area, grid: &Grid, margin_m: f64) -> Self {
        let to_grid = |points: &[Vec2]| -> Vec<Vec2> {
            points.iter().map(|&p| grid.to_grid_frame(p)).collect()
        };
        let zone_pieces = area
            .exclusions
            .iter()
            .flat_map(|zone| zone.convex_pieces())
            .map(|piece| {
                let turned = to_grid(&piece);
                let bbox = Bbox::of(&turned);
                (turned, bbox)
            })
            .collect();
        Masker {
            grid: grid.clone(),
            obstacles: Obstacles::new(area, margin_m),
            inclusion: to_grid(&area.inclusion),
            zone_pieces,
            row: None,
            strip: Vec::new(),
            scratch: Vec::new(),
            part: Vec::new(),
        }
    }

    /// The cell's bounds in the grid's frame (its part inside the rectangle).
    fn bounds(&self, cell: Cell) -> Bbox {
        let c = self.grid.cell_m();
        let low = Vec2::new(f64::from(cell.col) * c, f64::from(cell.row) * c);
        let high = Vec2::new(
            (low.x + c).min(self.grid.width_m()),
            (low.y + c).min(self.grid.height_m()),
        );
        Bbox {
            min: low,
            max: high,
        }
    }

    fn look_point(&mut self, cell: Cell) -> Option<Vec2> {
        let bounds = self.bounds(cell);
        if self.row != Some(cell.row) {
            clip_half_plane(
                &self.inclusion,
                Vec2::new(0.0, -1.0),
                -bounds.min.y,
                &mut self.scratch,
            );
            clip_half_plane(
                &self.scratch,
                Vec2::new(0.0, 1.0),
                bounds.max.y,
                &mut self.strip,
            );
            self.row = Some(cell.row);
        }
        clip_half_plane(
            &self.strip,
            Vec2::new(-1.0, 0.0),
            -bounds.min.x,
            &mut self.scratch,
        );
        clip_half_plane(
            &self.scratch,
            Vec2::new(1.0, 0.0),
            bounds.max.x,
            &mut self.part,
        );
        let (mut area, mut moment) = area_and_moment(&self.part);
        let min_part = MIN_PART * self.grid.cell_m().powi(2);
        if area <= min_part {
            return None;
        }
        for (piece, bbox) in &self.zone_pieces {
            if bbox.overlaps(&bounds) {
                let (a, m) = area_and_moment(&clip_convex(&self.part, piece));
                area -= a;
                moment = moment - m;
            }
        }
        if area <= min_part {
            return None;
        }
        let centroid = self.grid.from_grid_frame(moment * (1.0 / area));
        self.place(centroid, bounds)
            .map(|look| self.toward_the_boundary(look, bounds))
    }

    /// A cell next to the outside of the polygon is looked at from `EDGE_LOOK_SHIFT_M` nearer
    /// that side (both sides at a corner), as the mission does on a rectangle's edge: survivors
    /// who walk until the boundary stop on it, and a footprint one cell wide centred on the
    /// cell reaches it only when the vehicle is exactly there; flown past at speed within the
    /// acceptance radius, it missed them. Not toward a no-fly zone: the look point keeps the
    /// zone's margin.
    fn toward_the_boundary(&self, look: Vec2, bounds: Bbox) -> Vec2 {
        let cell = self.grid.cell_m();
        let at = self.grid.to_grid_frame(look);
        let mut shifted = at;
        for (axis, step) in [(Vec2::new(1.0, 0.0), cell), (Vec2::new(0.0, 1.0), cell)] {
            for sign in [-1.0, 1.0] {
                let beyond = self.grid.from_grid_frame(at + axis * (sign * step));
                if !self.obstacles.inside_inclusion(beyond) {
                    shifted = shifted + axis * (sign * EDGE_LOOK_SHIFT_M);
                }
            }
        }
        let moved = self.grid.from_grid_frame(shifted);
        if shifted != at && self.allowed(moved) && self.near(moved, bounds) {
            moved
        } else {
            look
        }
    }

    /// Allowed as a look point: inside the polygon, outside every grown zone.
    fn allowed(&self, p: Vec2) -> bool {
        p.is_finite() && self.obstacles.inside_inclusion(p) && !self.obstacles.blocks_point(p)
    }

    /// Within half a cell of the cell, so that a camera footprint centred there sees some of it.
    fn near(&self, p: Vec2, bounds: Bbox) -> bool {
        bounds
            .grown(self.grid.cell_m() / 2.0)
            .contains(self.grid.to_grid_frame(p))
    }

    /// The centroid when allowed, else the nearest allowed point found near the cell.
    fn place(&self, centroid: Vec2, bounds: Bbox) -> Option<Vec2> {
        if self.allowed(centroid) && self.near(centroid, bounds) {
            return Some(centroid);
        }
        let mut candidates = Vec::new();
        // Moved onto the polygon, then out of the zones, and again.
        let mut p = centroid;
        for _ in 0..3 {
            if !self.obstacles.inside_inclusion(p) {
                let (q, inward) = self.obstacles.inclusion_edge(p);
                candidates.push(q + inward * LOOK_INSET_M);
                candidates.push(q + (q - p) * (LOOK_INSET_M / q.distance(p).max(1e-12)));
                p = q + inward * LOOK_INSET_M;
            } else if let Some((q, outward)) = self.obstacles.zone_exits(p).next() {
                p = q + outward * LOOK_INSET_M;
                candidates.push(p);
            } else {
                break;
            }
        }
        // The part's corners drawn toward its centroid, and a lattice over the cell.
        let centre = self.grid.to_grid_frame(centroid);
        for &corner in &self.part {
            for k in [0.5, 0.9, 0.99] {
                candidates.push(
                    self.grid
                        .from_grid_frame(corner + (centre - corner) * (1.0 - k)),
                );
            }
        }
        let size = bounds.max - bounds.min;
        for i in 0..LATTICE {
            for j in 0..LATTICE {
                let f = |k: usize| (k as f64 + 0.5) / LATTICE as f64;
                candidates.push(
                    self.grid
                        .from_grid_frame(bounds.min + Vec2::new(size.x * f(i), size.y * f(j))),
                );
            }
        }
        // Nearest first: the first allowed one is the answer.
        let mut ranked: Vec<(f64, Vec2)> = candidates
            .into_iter()
            .map(|p| (p.distance(centroid), p))
            .collect();
        ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
        ranked
            .into_iter()
            .map(|(_, p)| p)
            .find(|&p| self.near(p, bounds) && self.allowed(p))
    }
}
