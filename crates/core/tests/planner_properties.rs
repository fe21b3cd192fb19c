//! Property tests of the planners over random areas, survivor positions and headings.

use proptest::prelude::*;
use sarpilot_core::geo::Vec2;
use sarpilot_core::planner::{
    Grid, Quadrant, QuadrantPriority, lawn_mower_plan, weight_based_plan, weighted_lawn_mower_plan,
};
use std::collections::HashSet;

fn area() -> impl Strategy<Value = (f64, f64, f64, f64, f64, f64)> {
    (2u32..40, 1u32..40, 0.5f64..20.0).prop_flat_map(|(cols, rows, cell)| {
        let (w, h) = (f64::from(cols) * cell, f64::from(rows) * cell);
        (
            Just(w),
            Just(h),
            Just(cell),
            0.0..=w,
            0.0..=h,
            -720.0f64..720.0,
        )
    })
}

proptest! {
    #[test]
    fn weight_based_visits_every_cell_once_in_weight_order(
        (w, h, cell, sx, sy, heading) in area()
    ) {
        let grid = Grid::new(Vec2::ZERO, w, h, cell).unwrap();
        let plan = weight_based_plan(&grid, Vec2::new(sx, sy), heading).unwrap();
        prop_assert_eq!(plan.waypoints.len(), grid.cell_count());
        let cells: HashSet<_> = plan.waypoints.iter().map(|p| p.cell()).collect();
        prop_assert_eq!(cells.len(), grid.cell_count());
        prop_assert_eq!(plan.waypoints[0].weight, plan.weights.w5);
        prop_assert_eq!(plan.waypoints[0].cell(), grid.cell_of(Vec2::new(sx, sy)).unwrap());
        let priority = QuadrantPriority::for_heading(heading).unwrap();
        for pair in plan.waypoints.windows(2) {
            prop_assert!(pair[0].weight >= pair[1].weight);
            let rank = |q: Option<Quadrant>| q.map_or(0, |q| priority.rank(q) + 1);
            let key = |p: &sarpilot_core::planner::Waypoint| (rank(p.quadrant), p.ring);
            prop_assert!(key(&pair[0]) <= key(&pair[1]));
        }
        // Every ring is 1..=N, and N is reached.
        let max_ring = plan.waypoints.iter().map(|p| u64::from(p.ring)).max().unwrap();
        prop_assert_eq!(max_ring, plan.n);
        prop_assert!(plan.waypoints.iter().all(|p| grid.contains(p.position())));
    }

    #[test]
    fn no_two_quadrants_share_a_weight((w, h, cell, sx, sy, heading) in area()) {
        let grid = Grid::new(Vec2::ZERO, w, h, cell).unwrap();
        let plan = weight_based_plan(&grid, Vec2::new(sx, sy), heading).unwrap();
        let mut owner = std::collections::HashMap::new();
        for p in &plan.waypoints {
            let q = p.quadrant;
            prop_assert_eq!(*owner.entry(p.weight).or_insert(q), q);
        }
    }

    #[test]
    fn lawn_mowers_cover_every_cell_with_neighbour_steps(
        (w, h, cell, sx, sy, heading) in area(),
        start in (-50.0f64..900.0, -50.0f64..900.0),
    ) {
        let grid = Grid::new(Vec2::ZERO, w, h, cell).unwrap();
        let start = Vec2::new(start.0, start.1);
        let plan = lawn_mower_plan(&grid, start, Vec2::new(sx, sy), heading).unwrap();
        let cells: HashSet<_> = plan.waypoints.iter().map(|p| p.cell()).collect();
        prop_assert_eq!(cells.len(), grid.cell_count());
        prop_assert_eq!(plan.waypoints.len(), grid.cell_count());
        for pair in plan.waypoints.windows(2) {
            let (a, b) = (pair[0].cell(), pair[1].cell());
            prop_assert_eq!(a.col.abs_diff(b.col) + a.row.abs_diff(b.row), 1);
        }
        let weighted = weighted_lawn_mower_plan(&grid, start, Vec2::new(sx, sy), heading).unwrap();
        let cells: HashSet<_> = weighted.waypoints.iter().map(|p| p.cell()).collect();
        prop_assert_eq!(cells.len(), grid.cell_count());
        prop_assert_eq!(weighted.waypoints.len(), grid.cell_count());
    }
}
