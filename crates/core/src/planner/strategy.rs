//! The one interface every search strategy offers to the mission, the simulator and the tests.

use super::moving_target::{BeliefParams, MovingTargetPlanner};
use super::probability::ProbabilityPlanner;
use super::{
    CellRect, Context, Grid, ObserverPost, PlanError, SearchPlanner, Sighting, boustrophedon,
    weight_based_plan, weighted_lawn_mower_plan,
};
use crate::geo::Vec2;
use serde::{Deserialize, Serialize};

/// A search strategy: it patrols until a sighting arrives, then searches. The host asks for
/// the next target whenever the current one is reached and right after a sighting.
pub trait Strategy: Send {
    fn name(&self) -> &'static str;

    /// A new sighting. A strategy that ignores reports returns `Ok(())` and carries on.
    fn on_sighting(&mut self, sighting: &Sighting, ctx: &Context) -> Result<(), PlanError>;

    /// The next point to fly to; `None` when there is nothing left to search.
    fn next_target(&mut self, ctx: &Context) -> Option<Vec2>;

    /// The point `next_target` would give after the one it gave last, if the strategy knows
    /// it already (a route does; a greedy planner decides only on arrival). The mission uses
    /// it to pass waypoints at speed where the path goes on straight.
    fn peek_target(&self) -> Option<Vec2> {
        None
    }

    /// The camera looked at the footprint around `centre` and found nobody.
    fn on_looked(&mut self, _centre: Vec2, _ctx: &Context) {}

    /// The operator rejected a detection: nobody is within `radius_m` of `centre` now. A
    /// strong empty look, far surer than the camera's own
    /// ([`EMPTY_ZONE_MISS`](super::EMPTY_ZONE_MISS)): a planner with a belief empties the
    /// zone, one with a map marks its cells searched. A route is flown as planned (the
    /// paper's strategies have no belief to correct).
    fn on_empty_zone(&mut self, _centre: Vec2, _radius_m: f64, _ctx: &Context) {}

    /// Whether a sighting changes where it flies (the lawn-mower's does not).
    fn acts_on_reports(&self) -> bool {
        true
    }
}

/// The strategies this crate ships, by their command-line and scenario-file names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StrategyKind {
    /// Boustrophedon over the whole area; ignores reports.
    LawnMower,
    /// The paper's weight-based search around the reported point.
    WeightBased,
    /// Lawn-mower lanes inside each quadrant, quadrants in the weight-based priority.
    WeightedLawnMower,
    /// Greedy on a static probability map from the report, per distance flown.
    ProbabilityBased,
    /// A particle belief of where the survivor is now, with negative information, searched
    /// by detection probability per second at the predicted arrival time.
    MovingTarget,
    /// Moving-target, and before the first report its belief patrols too: toward where
    /// walkers stop, away from the observers who have seen nothing.
    MovingTargetPatrol,
    /// Moving-target, and before the first report a patrol by a belief on the grid over how
    /// the survivor moves (to the edge, to a goal, wandering, stranded), emptied by every look
    /// and every silent observer: lawn-mower lanes over what it has not emptied, edge passes
    /// where the walkers' arrivals make the edge richer. The default.
    MovingTargetCoverage,
}

impl StrategyKind {
    pub const ALL: [StrategyKind; 7] = [
        StrategyKind::LawnMower,
        StrategyKind::WeightBased,
        StrategyKind::WeightedLawnMower,
        StrategyKind::ProbabilityBased,
        StrategyKind::MovingTarget,
        StrategyKind::MovingTargetPatrol,
        StrategyKind::MovingTargetCoverage,
    ];

    pub fn name(self) -> &'static str {
        match self {
            StrategyKind::LawnMower => "lawn-mower",
            StrategyKind::WeightBased => "weight-based",
            StrategyKind::WeightedLawnMower => "weighted-lawn-mower",
            StrategyKind::ProbabilityBased => "probability-based",
            StrategyKind::MovingTarget => "moving-target",
            StrategyKind::MovingTargetPatrol => "moving-target-patrol",
            StrategyKind::MovingTargetCoverage => "moving-target-coverage",
        }
    }

    /// A strategy that flies a route planned whole at the report (and the lawn-mower): a
    /// fleet splits its cells between the drones. A greedy one decides at each step and
    /// hears the others' looks instead.
    pub fn follows_route(self) -> bool {
        matches!(
            self,
            StrategyKind::LawnMower | StrategyKind::WeightBased | StrategyKind::WeightedLawnMower
        )
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The strategy over `grid`, told where the observers stand (the moving-target planner
    /// uses them; the paper's strategies do not).
    pub fn build(self, grid: Grid, observers: &[ObserverPost]) -> Box<dyn Strategy> {
        self.build_with(grid, observers, BeliefParams::default())
    }

    /// As [`build`](Self::build), the belief's priors (the mix of ways of moving, the speed
    /// range, the report's sigmas) as the team set them.
    pub fn build_with(
        self,
        grid: Grid,
        observers: &[ObserverPost],
        params: BeliefParams,
    ) -> Box<dyn Strategy> {
        let belief = || MovingTargetPlanner::with_params(params).with_observers(observers);
        let search: Box<dyn SearchPlanner> = match self {
            StrategyKind::LawnMower => return Box::new(Patrolling::new(self, grid, None)),
            StrategyKind::WeightBased => Box::new(RoutePlanner::new(weight_based_route)),
            StrategyKind::WeightedLawnMower => {
                Box::new(RoutePlanner::new(weighted_lawn_mower_route))
            }
            StrategyKind::ProbabilityBased => Box::new(ProbabilityPlanner::default()),
            StrategyKind::MovingTarget => Box::new(belief()),
            StrategyKind::MovingTargetPatrol => Box::new(belief().patrolling()),
            StrategyKind::MovingTargetCoverage => Box::new(belief().covering()),
        };
        Box::new(Patrolling::new(self, grid, Some(search)))
    }
}

/// Lawn-mower patrol until a sighting, the search planner after it, patrol again when the
/// search is exhausted.
struct Patrolling {
    kind: StrategyKind,
    grid: Grid,
    patrol: Vec<Vec2>,
    patrol_next: usize,
    search: Option<Box<dyn SearchPlanner>>,
    searching: bool,
    /// The search planner patrols too (it gave a patrol point).
    planner_patrols: bool,
}

impl Patrolling {
    fn new(kind: StrategyKind, grid: Grid, search: Option<Box<dyn SearchPlanner>>) -> Self {
        Self {
            kind,
            grid,
            patrol: Vec::new(),
            patrol_next: 0,
            search,
            searching: false,
            planner_patrols: false,
        }
    }

    fn next_patrol_point(&mut self, ctx: &Context) -> Option<Vec2> {
        if let Some(point) = self.search.as_mut().and_then(|s| s.patrol(&self.grid, ctx)) {
            self.planner_patrols = true;
            return Some(point);
        }
        if self.patrol_next >= self.patrol.len() {
            // A patrol repeats for as long as the flight lasts, from the nearest corner.
            self.patrol = boustrophedon(&self.grid, CellRect::whole(&self.grid), ctx.uav)
                .map(|cell| self.grid.center(cell))
                .collect();
            self.patrol_next = 0;
        }
        let point = self.patrol.get(self.patrol_next).copied();
        self.patrol_next += 1;
        point
    }
}

impl Strategy for Patrolling {
    fn name(&self) -> &'static str {
        self.kind.name()
    }

    fn on_sighting(&mut self, sighting: &Sighting, ctx: &Context) -> Result<(), PlanError> {
        if let Some(search) = &mut self.search {
            search.begin(&self.grid, sighting, ctx)?;
            self.searching = true;
        }
        Ok(())
    }

    fn acts_on_reports(&self) -> bool {
        self.search.is_some()
    }

    fn next_target(&mut self, ctx: &Context) -> Option<Vec2> {
        if self.searching {
            if let Some(point) = self.search.as_mut().and_then(|s| s.next(&self.grid, ctx)) {
                return Some(point);
            }
            self.searching = false;
            self.patrol.clear();
        }
        self.next_patrol_point(ctx)
    }

    fn on_looked(&mut self, centre: Vec2, ctx: &Context) {
        if let (true, Some(search)) = (self.searching || self.planner_patrols, &mut self.search) {
            search.looked(&self.grid, centre, ctx);
        }
    }

    fn on_empty_zone(&mut self, centre: Vec2, radius_m: f64, ctx: &Context) {
        if !(centre.is_finite() && radius_m.is_finite() && radius_m > 0.0) {
            return;
        }
        if let (true, Some(search)) = (self.searching || self.planner_patrols, &mut self.search) {
            search.empty_zone(&self.grid, centre, radius_m, ctx);
        }
    }

    fn peek_target(&self) -> Option<Vec2> {
        if self.searching || self.planner_patrols {
            self.search.as_ref().and_then(|s| s.peek())
        } else {
            self.patrol.get(self.patrol_next).copied()
        }
    }
}

/// A fixed list of points, consumed in order.
#[derive(Default)]
struct Route {
    points: Vec<Vec2>,
    next: usize,
}

impl Route {
    fn replace(&mut self, points: Vec<Vec2>) {
        self.points = points;
        self.next = 0;
    }

    fn peek(&self) -> Option<Vec2> {
        self.points.get(self.next).copied()
    }

    fn pop(&mut self) -> Option<Vec2> {
        let point = self.points.get(self.next).copied();
        self.next += 1;
        point
    }
}

/// A search that is a fixed route, planned whole at each sighting.
struct RoutePlanner {
    make: fn(&Grid, &Sighting, Vec2) -> Result<Vec<Vec2>, PlanError>,
    route: Route,
}

impl RoutePlanner {
    fn new(make: fn(&Grid, &Sighting, Vec2) -> Result<Vec<Vec2>, PlanError>) -> Self {
        Self {
            make,
            route: Route::default(),
        }
    }
}

impl SearchPlanner for RoutePlanner {
    fn begin(&mut self, grid: &Grid, sighting: &Sighting, ctx: &Context) -> Result<(), PlanError> {
        let points = (self.make)(grid, sighting, ctx.uav)?;
        self.route.replace(points);
        Ok(())
    }

    fn next(&mut self, _: &Grid, _: &Context) -> Option<Vec2> {
        self.route.pop()
    }

    fn peek(&self) -> Option<Vec2> {
        self.route.peek()
    }
}

fn weight_based_route(grid: &Grid, s: &Sighting, _uav: Vec2) -> Result<Vec<Vec2>, PlanError> {
    let plan = weight_based_plan(grid, s.position, s.heading_deg)?;
    Ok(plan.waypoints.iter().map(|w| w.position()).collect())
}

fn weighted_lawn_mower_route(grid: &Grid, s: &Sighting, uav: Vec2) -> Result<Vec<Vec2>, PlanError> {
    let plan = weighted_lawn_mower_plan(grid, uav, s.position, s.heading_deg)?;
    Ok(plan.waypoints.iter().map(|w| w.position()).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::test_grids::{at, masked, target_cell};
    use std::collections::HashSet;

    #[test]
    fn every_strategy_patrols_and_searches_only_the_cells_to_search() {
        for (name, grid) in masked() {
            for kind in StrategyKind::ALL {
                let mut strategy = kind.build(grid.clone(), &[]);
                let mut ctx = Context {
                    now_s: 0.0,
                    uav: at(&grid, -20.0, -20.0),
                    cruise_speed_mps: 10.0,
                };
                // The particle belief's decisions cost milliseconds: fewer of them.
                let belief = matches!(
                    kind,
                    StrategyKind::MovingTarget
                        | StrategyKind::MovingTargetPatrol
                        | StrategyKind::MovingTargetCoverage
                );
                let steps = if belief { 40 } else { grid.searchable_count() };
                // One lap of the patrol: every cell once (the lawn-mower patrols).
                let mut lap = HashSet::new();
                for _ in 0..steps {
                    let target = strategy.next_target(&ctx).unwrap();
                    let cell = target_cell(&grid, target);
                    if !matches!(
                        kind,
                        StrategyKind::MovingTargetPatrol | StrategyKind::MovingTargetCoverage
                    ) {
                        assert!(lap.insert(cell), "{name} {}: {cell:?} twice", kind.name());
                    }
                    ctx.now_s += 1.0;
                    ctx.uav = target;
                    strategy.on_looked(target, &ctx);
                }
                if !belief {
                    assert_eq!(lap.len(), grid.searchable_count(), "{name} {}", kind.name());
                }
                let sighting = Sighting {
                    position: at(&grid, 95.0, 55.0),
                    heading_deg: 75.0,
                    time_s: ctx.now_s,
                    speed_mps: None,
                    position_sigma_m: None,
                    heading_sigma_deg: None,
                };
                strategy.on_sighting(&sighting, &ctx).unwrap();
                let mut searched = HashSet::new();
                for _ in 0..steps {
                    let target = strategy.next_target(&ctx).unwrap();
                    let cell = target_cell(&grid, target);
                    if kind.follows_route() && kind != StrategyKind::LawnMower {
                        assert!(
                            searched.insert(cell),
                            "{name} {}: {cell:?} twice",
                            kind.name()
                        );
                    }
                    ctx.now_s += 1.0;
                    ctx.uav = target;
                    strategy.on_looked(target, &ctx);
                }
                if kind.follows_route() && kind != StrategyKind::LawnMower {
                    assert_eq!(searched.len(), grid.searchable_count(), "{name}");
                }
            }
        }
    }

    #[test]
    fn an_empty_zone_keeps_the_belief_planners_away_from_it() {
        let grid = Grid::new(Vec2::ZERO, 600.0, 600.0, 18.0).unwrap();
        let report = Vec2::new(300.0, 300.0);
        let sighting = Sighting {
            position: report,
            heading_deg: 90.0,
            time_s: 0.0,
            speed_mps: Some(0.0),
            position_sigma_m: None,
            heading_sigma_deg: None,
        };
        let ctx = Context {
            now_s: 0.0,
            uav: Vec2::new(250.0, 300.0),
            cruise_speed_mps: 12.0,
        };
        let radius = 30.0;
        for kind in [
            StrategyKind::ProbabilityBased,
            StrategyKind::MovingTarget,
            StrategyKind::MovingTargetPatrol,
            StrategyKind::MovingTargetCoverage,
        ] {
            let mut strategy = kind.build(grid.clone(), &[]);
            strategy.on_sighting(&sighting, &ctx).unwrap();
            // Without the zone, the first target is at the report.
            let mut fresh = kind.build(grid.clone(), &[]);
            fresh.on_sighting(&sighting, &ctx).unwrap();
            let first = fresh.next_target(&ctx).unwrap();
            assert!(
                first.distance(report) <= radius,
                "{}: {first:?}",
                kind.name()
            );
            strategy.on_empty_zone(report, radius, &ctx);
            let next = strategy.next_target(&ctx).unwrap();
            assert!(
                next.distance(report) > radius,
                "{}: {next:?} is in the emptied zone",
                kind.name()
            );
        }
        // A non-finite zone is ignored, and a route is flown as planned.
        let mut route = StrategyKind::WeightBased.build(grid.clone(), &[]);
        route.on_sighting(&sighting, &ctx).unwrap();
        route.on_empty_zone(Vec2::new(f64::NAN, 0.0), radius, &ctx);
        route.on_empty_zone(report, radius, &ctx);
        let first = route.next_target(&ctx).unwrap();
        assert!(first.distance(report) <= 9.0 * 2f64.sqrt(), "{first:?}");
    }
}
