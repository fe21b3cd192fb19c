//! The search area in flight: the one flown, its grid and the paths around its no-fly zones,
//! and a new area (the autopilot's fence changed, a file reloaded) taken in flight.

use super::{Action, Level, Mission};
use crate::area::{Area, Router};
use crate::geo::Vec2;
use crate::kinematics::PointMass;
use crate::planner::{Cell, Grid, PlanError};
use std::collections::BTreeSet;

/// How far outside the area a turn may carry the vehicle before it brakes first, metres.
const TURN_OUTSIDE_M: f64 = 0.5;

/// A search area the host has read and put in the mission's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct AreaUpdate {
    pub area: Area,
    /// The area's fingerprint as drawn (`GeoArea::fingerprint`): the same area on every drone
    /// of a fleet and across restarts, whatever the home.
    pub fingerprint: u64,
    /// Where it came from, for the log: "fence", "file".
    pub source: &'static str,
}

/// The area flown, with what is built from it once.
pub(super) struct FlownArea {
    pub area: Area,
    pub router: Router,
    pub fingerprint: u64,
    /// Searchable cells from which the straight line home crosses a no-fly zone: the
    /// autopilot's own return flies that line.
    pub straight_home_blocked: usize,
}

impl FlownArea {
    pub fn new(area: Area, grid: &Grid, margin_m: f64, fingerprint: u64) -> Self {
        let router = area.router(margin_m);
        let straight_home_blocked = if area.exclusions().is_empty() {
            0
        } else {
            grid.searchable_cells()
                .filter(|&cell| !router.clear(grid.center(cell), Vec2::ZERO))
                .count()
        };
        Self {
            area,
            router,
            fingerprint,
            straight_home_blocked,
        }
    }
}

/// Where a leg goes: the points flown through on the way, then its end.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Leg {
    /// Corners around the no-fly zones still to fly, nearest first; the current target is
    /// one of them while it is not empty.
    pub via: Vec<Vec2>,
    /// The leg's end and the velocity to pass it at, flown once `via` is done.
    pub end: Option<(Vec2, Vec2)>,
}

impl Mission {
    /// Whether the area to search is known (at once for a rectangle; for a fence or a file
    /// once the host has read it).
    pub fn area_ready(&self) -> bool {
        self.area_ready
    }

    /// The area flown.
    pub fn area(&self) -> &Area {
        &self.flown.area
    }

    /// The fingerprint of the area flown.
    pub fn area_fingerprint(&self) -> u64 {
        self.flown.fingerprint
    }

    /// A new area: checked, then flown. A refused one leaves the last good area in place
    /// (before take-off: the drone stays on the ground until a good one comes).
    pub(super) fn on_area(&mut self, update: AreaUpdate, now: f64, out: &mut Vec<Action>) {
        if self.area_ready && update.area == self.flown.area {
            return;
        }
        let search = self.config.search.clone();
        let margin = search.no_fly_margin_m;
        let checked = update
            .area
            .check_site(Vec2::ZERO, &search.area_limits())
            .map_err(|e| e.to_string())
            .and_then(|()| {
                update
                    .area
                    .grid(search.cell_m, margin)
                    .map_err(|e| e.to_string())
            })
            .and_then(|grid| {
                if grid.searchable_count() == 0 {
                    Err("no cell of the area can be searched".to_string())
                } else {
                    Ok(grid)
                }
            });
        let grid = match checked {
            Ok(grid) => grid,
            Err(reason) => return self.on_area_refused(update.source, reason, out),
        };
        let first = !self.area_ready;
        let old_grid = std::mem::replace(&mut self.grid, grid);
        self.flown = FlownArea::new(update.area, &self.grid, margin, update.fingerprint);
        self.area_ready = true;
        // Cells searched in the old area that the new one still has are not flown again.
        let carried = if first {
            self.searched_for_area(out)
        } else {
            self.carry_searched(&old_grid)
        };
        self.strategy = search
            .strategy
            .build(self.grid.clone(), &search.observer_posts());
        self.replan_sightings(now, out);
        self.searched = carried.clone();
        self.searched_before_restart = carried;
        let text = format!(
            "search area from the {}: {:.2} km2, {} no-fly zones, {} cells{}",
            update.source,
            self.flown.area.area_m2() / 1e6,
            self.flown.area.exclusions().len(),
            self.grid.searchable_count(),
            if first { "" } else { "; replanning" },
        );
        self.log(
            out,
            Level::Info,
            text.clone(),
            vec![
                ("AREA_SOURCE", update.source.into()),
                ("AREA_FINGERPRINT", format!("{:016x}", update.fingerprint)),
                ("AREA_CELLS", self.grid.searchable_count().to_string()),
            ],
        );
        out.push(Action::Status(text));
        if self.flown.straight_home_blocked > 0 {
            let text = format!(
                "the autopilot's own return flies straight home: from {} cells that line crosses a no-fly zone",
                self.flown.straight_home_blocked
            );
            self.log(out, Level::Warn, text.clone(), vec![]);
            out.push(Action::Status(text));
        }
        if self.phase.is_searching() && !first {
            // A target outside the new area is dropped with the old plan.
            self.leg = Leg::default();
            self.target = None;
            self.advance(now, out);
        }
        self.persist(now, out);
    }

    /// An area the host could not read or convert, or one the mission refused.
    pub(super) fn on_area_refused(
        &mut self,
        source: &'static str,
        reason: String,
        out: &mut Vec<Action>,
    ) {
        let kept = if self.area_ready {
            "the last good area is kept"
        } else {
            "staying on the ground until a good one comes"
        };
        let text = format!("search area from the {source} refused: {reason}; {kept}");
        self.log(
            out,
            Level::Error,
            text.clone(),
            vec![("AREA_REFUSED", reason), ("AREA_SOURCE", source.into())],
        );
        out.push(Action::Status(text));
    }

    /// The old area's searched cells that fall on a searchable cell of the new grid.
    fn carry_searched(&self, old_grid: &Grid) -> BTreeSet<Cell> {
        self.searched
            .iter()
            .filter_map(|&cell| self.grid.cell_of(old_grid.center(cell)).ok())
            .filter(|&cell| self.grid.is_searchable(cell))
            .collect()
    }

    /// The first area of a restarted mission: the record's searched cells count only if the
    /// record was written over the same area.
    fn searched_for_area(&mut self, out: &mut Vec<Action>) -> BTreeSet<Cell> {
        match self.record_area.take() {
            Some(Some(fingerprint)) if fingerprint == self.flown.fingerprint => {
                self.searched.clone()
            }
            Some(_) if !self.searched.is_empty() => {
                self.log_area_mismatch(out);
                BTreeSet::new()
            }
            _ => BTreeSet::new(),
        }
    }

    pub(super) fn log_area_mismatch(&mut self, out: &mut Vec<Action>) {
        self.log(
            out,
            Level::Warn,
            "the record was written over another search area: its searched cells are not trusted"
                .into(),
            vec![],
        );
    }

    /// Plans again from the sightings kept, on the new grid; one now outside is dropped.
    fn replan_sightings(&mut self, now: f64, out: &mut Vec<Action>) {
        let ctx = self.context(now);
        let mut kept = Vec::new();
        for record in std::mem::take(&mut self.sightings) {
            let at = super::Context {
                uav: record.uav_at,
                ..ctx
            };
            match self.strategy.on_sighting(&record.sighting, &at) {
                Ok(()) => kept.push(record),
                Err(error) => self.log(
                    out,
                    Level::Warn,
                    format!(
                        "report at ({:.0}, {:.0}) dropped with the old area: {error}",
                        record.sighting.position.x, record.sighting.position.y
                    ),
                    vec![],
                ),
            }
        }
        self.sightings = kept;
    }

    /// Inside the search area plus the geofence margin.
    pub(super) fn inside_fence(&self, position: Vec2) -> bool {
        self.flown.area.distance_outside(position) <= self.config.failsafe.geofence_margin_m
    }

    /// Fly toward `end` around the no-fly zones, passing it at `velocity` (worked out from the
    /// leg's last straight piece: from its last corner, or from here).
    pub(super) fn fly_leg(
        &mut self,
        end: Vec2,
        velocity: impl FnOnce(&Self, Vec2) -> Vec2,
        out: &mut Vec<Action>,
    ) {
        // A leg that breaks off another at speed starts, where its turn would swing the
        // vehicle out of the area, with a stop straight ahead.
        let brake = self.position().and_then(|from| self.brake_point(from, end));
        let via = match brake.or(self.position()) {
            Some(from) => match self.flown.router.route(from, end) {
                Some(mut points) => {
                    points.pop();
                    if let Some(stop) = brake {
                        points.insert(0, stop);
                    }
                    points
                }
                None => {
                    self.log(
                        out,
                        Level::Warn,
                        format!(
                            "no path around the no-fly zones from ({:.0}, {:.0}) to ({:.0}, {:.0}): flying straight",
                            from.x, from.y, end.x, end.y
                        ),
                        vec![],
                    );
                    Vec::new()
                }
            },
            None => Vec::new(),
        };
        let velocity = match via.last().copied().or(self.position()) {
            Some(from) => velocity(self, from),
            None => Vec2::ZERO,
        };
        self.leg = Leg {
            via,
            end: Some((end, velocity)),
        };
        self.next_leg_point(out);
    }

    /// Where the vehicle at `from` stops first, when the leg to `end` breaks off the one it
    /// is on at speed and its turn would swing it out of the area or into a no-fly zone's
    /// margin: a position controller sent a new target keeps its momentum, so a drone
    /// turned back by a report at 12 m/s bulges out by its stopping distance (v^2 / 2a, 29
    /// m). The stop is where it comes to straight on, along the leg it was flying, pulled
    /// back to where it may fly. `None` when the turn keeps inside, or nothing is to gain.
    fn brake_point(&self, from: Vec2, end: Vec2) -> Option<Vec2> {
        let velocity = self.vehicle?.velocity;
        let speed = velocity.length();
        let breaks_off = self.target.is_some_and(|t| !self.reached(from, t));
        let accel = self.config.search.turn_accel_mps2;
        if !(breaks_off && speed > 1.0 && speed.is_finite() && accel > 0.0) {
            return None;
        }
        if !self.may_fly(from) {
            return None;
        }
        let first = self
            .flown
            .router
            .route(from, end)
            .and_then(|points| points.first().copied())
            .unwrap_or(end);
        if self.turn_keeps_inside(from, velocity, first) {
            return None;
        }
        let heading = velocity * (1.0 / speed);
        let mut stop_m = speed * speed / (2.0 * accel);
        while stop_m > 0.0 && !self.may_target(from + heading * stop_m) {
            stop_m -= 1.0;
        }
        // Nowhere ahead to stop: the vehicle itself may be a turn's tolerance outside, and a
        // stop there would be a target outside.
        if stop_m <= 0.0 {
            return None;
        }
        let stop = from + heading * stop_m;
        // Routed from there, or no stop at all.
        self.flown.router.route(stop, end).map(|_| stop)
    }

    /// Whether a vehicle at `from` moving at `velocity`, sent to `to`, turns there without
    /// leaving where it may fly: its path predicted as the autopilot's position control
    /// flies it (a point mass at the turn acceleration), until it heads straight at `to`.
    fn turn_keeps_inside(&self, from: Vec2, velocity: Vec2, to: Vec2) -> bool {
        const STEP_S: f64 = 0.1;
        const HORIZON_S: f64 = 30.0;
        let s = &self.config.search;
        let mut vehicle = PointMass::new(
            from,
            s.cruise_speed_mps.max(velocity.length()),
            s.turn_accel_mps2,
        );
        vehicle.velocity = velocity;
        for _ in 0..(HORIZON_S / STEP_S) as usize {
            vehicle.step(Some(to), STEP_S);
            if !self.may_fly(vehicle.position) {
                return false;
            }
            let (ahead, v) = (to - vehicle.position, vehicle.velocity);
            let straight_at = ahead.dot(v) >= 0.999 * ahead.length() * v.length();
            if ahead.length() <= s.acceptance_radius_m || straight_at {
                return true;
            }
        }
        true
    }

    /// Inside the area and the no-fly zones' margin off: where a target may be, as every leg's
    /// (the router keeps the margin).
    fn may_target(&self, p: Vec2) -> bool {
        let area = &self.flown.area;
        area.distance_outside(p) <= 0.0 && !area.in_no_fly(p, self.config.search.no_fly_margin_m)
    }

    /// Inside the area (to within a turn's tolerance) and out of the no-fly zones' inner half
    /// margin: where a turn may carry the vehicle.
    fn may_fly(&self, p: Vec2) -> bool {
        let area = &self.flown.area;
        area.distance_outside(p) <= TURN_OUTSIDE_M
            && !area.in_no_fly(p, self.config.search.no_fly_margin_m / 2.0)
    }

    /// Whether the straight way from `from` to `to` keeps clear of the no-fly zones.
    pub(super) fn straight_clear(&self, from: Vec2, to: Vec2) -> bool {
        self.flown.area.exclusions().is_empty() || self.flown.router.clear(from, to)
    }

    /// Targets the leg's next corner, or its end; true while a corner is the target.
    fn next_leg_point(&mut self, out: &mut Vec<Action>) -> bool {
        if !self.leg.via.is_empty() {
            let corner = self.leg.via.remove(0);
            self.fly_to(corner, Vec2::ZERO, out);
            return true;
        }
        if let Some((end, velocity)) = self.leg.end.take() {
            self.fly_to(end, velocity, out);
        }
        false
    }

    /// At a corner of a leg: on to the next point. True if the target was a corner.
    pub(super) fn corner_reached(&mut self, out: &mut Vec<Action>) -> bool {
        if self.leg.end.is_none() {
            return false;
        }
        self.next_leg_point(out);
        true
    }

    /// Home by our own setpoints, around the no-fly zones (or to the spot beside it this
    /// drone lands at instead).
    pub(super) fn fly_home(&mut self, now: f64, out: &mut Vec<Action>) {
        if self.landing_spot.is_none()
            && let (Some(fleet), Some(view)) = (self.fleet.as_ref(), self.vehicle)
            && let Some((of, pad)) = fleet.hovering_near(Vec2::ZERO, view.altitude_m, now)
        {
            self.land_beside(of, pad, out);
        }
        self.fly_leg(self.landing_point(), |_, _| Vec2::ZERO, out);
    }

    /// Where this drone comes down: home, or the spot beside it chosen in flight.
    pub(super) fn landing_point(&self) -> Vec2 {
        self.landing_spot.unwrap_or(Vec2::ZERO)
    }

    /// Whether the autopilot's straight return from here would cross a no-fly zone.
    /// Without a usable position only the autopilot can bring the drone home.
    pub(super) fn straight_home_blocked(&self) -> bool {
        !self.flown.area.exclusions().is_empty()
            && self
                .position()
                .is_some_and(|from| from.is_finite() && !self.flown.router.clear(from, Vec2::ZERO))
    }

    /// What preflight waits for before take-off: a good area.
    pub(super) fn area_preflight(&mut self, out: &mut Vec<Action>) -> bool {
        if self.area_ready {
            return true;
        }
        if !self.area_wait_logged {
            self.area_wait_logged = true;
            let text = format!(
                "not taking off: waiting for the search area from the {}",
                self.config.search.area.name()
            );
            self.log(out, Level::Warn, text.clone(), vec![]);
            out.push(Action::Status(text));
        }
        false
    }
}

/// The error of a rectangle that the grid accepted but the area model did not.
pub(super) fn area_error(error: crate::area::AreaError) -> PlanError {
    PlanError::Area(error.to_string())
}
