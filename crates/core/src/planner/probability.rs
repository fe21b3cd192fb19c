//! The probability-based baseline: a static probability map from the sighting, visited
//! greedily by probability per distance flown.

use super::{Context, SearchPlanner, Sighting};
use super::{Grid, PlanError};
use crate::geo::{Vec2, bearing_difference_deg};

/// Speed assumed when the observer gave none: a person wading or walking slowly.
const DEFAULT_SURVIVOR_SPEED_MPS: f64 = 1.0;
/// Concentration of the heading belief (von Mises kappa): about +-40 degrees at one sigma.
const HEADING_CONCENTRATION: f64 = 2.0;

#[derive(Default)]
pub(super) struct ProbabilityPlanner {
    /// Unnormalised probability per cell (row-major); 0 once looked at.
    probability: Vec<f64>,
}

impl SearchPlanner for ProbabilityPlanner {
    fn begin(&mut self, grid: &Grid, sighting: &Sighting, ctx: &Context) -> Result<(), PlanError> {
        if !(sighting.position.is_finite() && sighting.heading_deg.is_finite()) {
            return Err(PlanError::invalid("sighting", "must be finite"));
        }
        grid.cell_of(sighting.position)?;
        let speed = sighting
            .speed_mps
            .filter(|v| v.is_finite() && *v >= 0.0)
            .unwrap_or(DEFAULT_SURVIVOR_SPEED_MPS);
        // How far the survivor may have gone by the time the drone gets to the report point.
        let arrival_s = if ctx.cruise_speed_mps > 0.0 {
            ctx.uav.distance(sighting.position) / ctx.cruise_speed_mps
        } else {
            0.0
        };
        let elapsed = (ctx.now_s - sighting.time_s).max(0.0) + arrival_s;
        let reach = (speed * elapsed).max(2.0 * grid.cell_m());
        self.probability = (0..grid.cell_count())
            .map(|index| {
                let cell = grid.cell_at_index(index);
                // The belief may reach past the area's edge; the drone searches only inside.
                if !grid.is_searchable(cell) {
                    return 0.0;
                }
                let centre = grid.center(cell);
                let offset = centre - sighting.position;
                let distance = offset.length();
                let alignment = if distance < grid.cell_m() / 2.0 {
                    1.0
                } else {
                    bearing_difference_deg(offset.bearing_deg(), sighting.heading_deg)
                        .to_radians()
                        .cos()
                };
                // Heading belief times an exponential fall-off with the reachable distance.
                (HEADING_CONCENTRATION * (alignment - 1.0) - distance / reach).exp()
            })
            .collect();
        Ok(())
    }

    fn next(&mut self, grid: &Grid, ctx: &Context) -> Option<Vec2> {
        let cell_m = grid.cell_m();
        let best = self
            .probability
            .iter()
            .enumerate()
            .filter(|(_, p)| **p > 0.0)
            .map(|(index, p)| {
                let centre = grid.center(grid.cell_at_index(index));
                (index, centre, p / (centre.distance(ctx.uav) + cell_m))
            })
            .max_by(|a, b| a.2.total_cmp(&b.2).then(b.0.cmp(&a.0)))?;
        self.probability[best.0] = 0.0;
        Some(best.1)
    }

    fn looked(&mut self, grid: &Grid, centre: Vec2, _ctx: &Context) {
        if let Some(p) = grid
            .looked_cell(centre)
            .and_then(|cell| self.probability.get_mut(grid.index(cell)))
        {
            *p = 0.0;
        }
    }

    fn empty_zone(&mut self, grid: &Grid, centre: Vec2, radius_m: f64, _ctx: &Context) {
        for index in super::cells_within(grid, centre, radius_m) {
            if let Some(p) = self.probability.get_mut(index) {
                *p = 0.0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn greedy_starts_at_the_report_and_leans_along_the_heading() {
        let grid = Grid::new(Vec2::ZERO, 21.0, 21.0, 1.0).unwrap();
        let sighting = Sighting {
            position: Vec2::new(10.5, 10.5),
            heading_deg: 90.0,
            time_s: 0.0,
            speed_mps: Some(0.5),
            position_sigma_m: None,
            heading_sigma_deg: None,
        };
        let ctx = Context {
            now_s: 0.0,
            uav: Vec2::new(10.5, 10.5),
            cruise_speed_mps: 1.0,
        };
        let mut planner = ProbabilityPlanner::default();
        planner.begin(&grid, &sighting, &ctx).unwrap();
        let first = planner.next(&grid, &ctx).unwrap();
        assert_eq!(first, Vec2::new(10.5, 10.5));
        let east = planner.probability[grid.index(grid.cell_of(Vec2::new(14.5, 10.5)).unwrap())];
        let west = planner.probability[grid.index(grid.cell_of(Vec2::new(6.5, 10.5)).unwrap())];
        assert!(east > 10.0 * west, "east {east} west {west}");
        // Every cell once, then nothing.
        let mut count = 1;
        while planner.next(&grid, &ctx).is_some() {
            count += 1;
        }
        assert_eq!(count, grid.cell_count());
    }

    #[test]
    fn on_a_masked_turned_grid_it_targets_only_cells_to_search() {
        use crate::planner::test_grids::{at, masked, target_cell};
        for (name, grid) in masked() {
            // Reported heading out of the area: the belief leans outside, the drone does not.
            let sighting = Sighting {
                position: at(&grid, 95.0, 55.0),
                heading_deg: 75.0,
                time_s: 0.0,
                speed_mps: Some(1.0),
                position_sigma_m: None,
                heading_sigma_deg: None,
            };
            let mut ctx = Context {
                now_s: 30.0,
                uav: at(&grid, 0.0, 0.0),
                cruise_speed_mps: 10.0,
            };
            let mut planner = ProbabilityPlanner::default();
            planner.begin(&grid, &sighting, &ctx).unwrap();
            let mut seen = std::collections::HashSet::new();
            while let Some(target) = planner.next(&grid, &ctx) {
                assert!(seen.insert(target_cell(&grid, target)), "{name}");
                ctx.uav = target;
                planner.looked(&grid, target, &ctx);
            }
            assert_eq!(seen.len(), grid.searchable_count(), "{name}");
        }
    }
}
