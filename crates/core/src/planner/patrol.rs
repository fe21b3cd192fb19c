//! The patrol's belief before any report: where the survivor is, under each way of moving the
//! mixture holds (straight to the area's edge, to a goal short of it, wandering, stranded), as
//! one map of the grid's cells per way. Exact on the grid, not sampled: a particle prior
//! spread over the whole area holds less than one stranded hypothesis a cell, so an empty
//! look and a cell nobody sampled look alike, and a greedy choice over its noise flew the
//! drone in loops that left holes (the stranded and drift-to-centre losses of the particle
//! patrol). Every empty look and every silent observer lowers the maps where they look, and
//! with them the weight of the ways of moving that put the survivor there; the patrol flies
//! lawn-mower lanes over the cells the belief has not emptied, and a pass along the edge
//! when the walkers who arrived there since it was last flown make it richer than the lanes.

use super::{CellRect, Grid, ObserverPost, boustrophedon};
use crate::geo::Vec2;

/// How often the silence of the observers is counted, seconds.
pub(super) const SILENCE_STEP_S: f64 = 2.0;
/// The chance an observer notices a survivor in their circle within one step.
pub(super) const SILENT_NOTICE: f64 = 0.5;

/// A lane cell holding less than this share of the richest of the area's inner cells has been
/// emptied (looked at, or watched by a silent observer): the lanes pass it by.
const SKIP_SHARE: f64 = 0.5;

/// The ways of moving, in the order of [`super::MotionMix`].
const EDGE: usize = 0;
const GOAL: usize = 1;
const WANDER: usize = 2;
const STRANDED: usize = 3;
/// Bins of the walkers' unknown speed.
const SPEED_BINS: usize = 4;

/// The belief over the survivor's cell under each way of moving, before any report.
#[derive(Debug, Clone)]
pub(super) struct PatrolBelief {
    /// Prior shares of the ways of moving (normalised).
    prior: [f64; 4],
    /// Per cell (row-major; 0 off the area): the walkers still on their way to the edge, those
    /// arrived at it, the goal walkers, the wanderers and the stranded. Each starts as a
    /// distribution (sum 1); what the looks leave of it is the chance that way of moving
    /// explains the looks.
    transit: [Vec<f64>; SPEED_BINS],
    arrived: Vec<f64>,
    wander_arrived: Vec<f64>,
    goal: Vec<f64>,
    wander: Vec<f64>,
    stranded: Vec<f64>,
    searchable: Vec<usize>,
    inner: Vec<usize>,
    /// Cells on the area's edge (next to outside or to a no-fly zone, where walkers stop),
    /// chained nearest to nearest: the order of an edge pass.
    ring: Vec<usize>,
    is_ring: Vec<bool>,
    /// The cells inside each observer's circle.
    watched: Vec<Vec<usize>>,
    /// Observers' circle diameters summed, over the area: the chance per metre walked of
    /// walking into a circle.
    crossing_per_m: Vec<f64>,
    mean_speed_mps: f64,
    /// The walkers' speeds, one per transit map: the unknown speed's range in equal bins, so
    /// that the slow walkers' late arrivals are not averaged away.
    speeds_mps: [f64; SPEED_BINS],
    mean_reach_m: f64,
    /// Arrivals at the edge (and at a goal) per second: mean speed over the mean distance to
    /// the edge.
    arrival_rate: f64,
    detection_probability: f64,
    started_s: f64,
    updated_s: f64,
    silence_at_s: f64,
}

impl PatrolBelief {
    pub(super) fn new(
        grid: &Grid,
        mix: [f64; 4],
        speed_range_mps: (f64, f64),
        detection_probability: f64,
        observers: &[ObserverPost],
        t0: f64,
    ) -> Self {
        let n = grid.cell_count();
        let searchable: Vec<usize> = grid.searchable_cells().map(|c| grid.index(c)).collect();
        let mut is_ring = vec![false; n];
        for &i in &searchable {
            let c = grid.cell_at_index(i);
            let (cols, rows) = (i64::from(grid.cols()), i64::from(grid.rows()));
            let (col, row) = (i64::from(c.col), i64::from(c.row));
            is_ring[i] = [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|(dc, dr)| {
                let (nc, nr) = (col + dc, row + dr);
                !(0..cols).contains(&nc)
                    || !(0..rows).contains(&nr)
                    || !grid.is_searchable(super::Cell {
                        col: nc as u32,
                        row: nr as u32,
                    })
            });
        }
        let inner: Vec<usize> = searchable
            .iter()
            .copied()
            .filter(|&i| !is_ring[i])
            .collect();
        let ring = chain(grid, searchable.iter().copied().filter(|&i| is_ring[i]));
        let count = searchable.len().max(1) as f64;
        let uniform = |v: &mut Vec<f64>| {
            v.resize(n, 0.0);
            for &i in &searchable {
                v[i] = 1.0 / count;
            }
        };
        let (mut goal, mut wander, mut stranded) = (Vec::new(), Vec::new(), Vec::new());
        let transit = std::array::from_fn(|_| {
            let mut v = Vec::new();
            uniform(&mut v);
            v.iter_mut().for_each(|p| *p /= SPEED_BINS as f64);
            v
        });
        uniform(&mut goal);
        uniform(&mut wander);
        uniform(&mut stranded);
        let cell = grid.cell_m();
        let area_m2 = count * cell * cell;
        let perimeter_m = (ring.len().max(1) as f64) * cell;
        // From a point anywhere, on a heading anyhow, to the edge: about 0.54 of the mean
        // chord (pi A / P), as for a disc (8 R / 3 pi against pi R / 2).
        let mean_reach_m = (0.54 * std::f64::consts::PI * area_m2 / perimeter_m).max(cell);
        let (lo, hi) = speed_range_mps;
        let mean_speed_mps = ((lo + hi) / 2.0).max(0.0);
        let speeds_mps = std::array::from_fn(|k| {
            (lo + (hi - lo) * (k as f64 + 0.5) / SPEED_BINS as f64).max(0.0)
        });
        let watched = observers
            .iter()
            .map(|o| {
                searchable
                    .iter()
                    .copied()
                    .filter(|&i| {
                        grid.center(grid.cell_at_index(i)).distance(o.position) <= o.radius_m
                    })
                    .collect()
            })
            .collect();
        let crossing_per_m = observers
            .iter()
            .map(|o| 2.0 * o.radius_m / area_m2)
            .collect();
        let total: f64 = mix.iter().map(|v| v.max(0.0)).sum();
        let prior = if total > 0.0 {
            mix.map(|v| v.max(0.0) / total)
        } else {
            [0.25; 4]
        };
        Self {
            prior,
            transit,
            arrived: vec![0.0; n],
            wander_arrived: vec![0.0; n],
            goal,
            wander,
            stranded,
            searchable,
            inner,
            ring,
            is_ring,
            watched,
            crossing_per_m,
            mean_speed_mps,
            speeds_mps,
            mean_reach_m,
            arrival_rate: mean_speed_mps / mean_reach_m,
            detection_probability: detection_probability.clamp(0.0, 1.0),
            started_s: t0,
            updated_s: t0,
            silence_at_s: f64::NEG_INFINITY,
        }
    }

    fn maps_mut(&mut self) -> impl Iterator<Item = &mut Vec<f64>> {
        self.transit.iter_mut().chain([
            &mut self.arrived,
            &mut self.wander_arrived,
            &mut self.goal,
            &mut self.wander,
            &mut self.stranded,
        ])
    }

    /// The part of [`mass`](Self::mass) in cell `i` that arrived there: the walkers and
    /// wanderers stopped at the edge.
    pub(super) fn arrived_mass(&self, i: usize) -> f64 {
        self.prior[EDGE] * self.arrived.get(i).copied().unwrap_or(0.0)
            + self.prior[WANDER] * self.wander_arrived.get(i).copied().unwrap_or(0.0)
    }

    /// The chance the survivor is in cell `i`, up to a common factor.
    pub(super) fn mass(&self, i: usize) -> f64 {
        self.prior[EDGE] * (self.transit.iter().map(|m| m[i]).sum::<f64>() + self.arrived[i])
            + self.prior[GOAL] * self.goal[i]
            + self.prior[WANDER] * (self.wander[i] + self.wander_arrived[i])
            + self.prior[STRANDED] * self.stranded[i]
    }

    /// What the looks and the silence have made of the mix: the share of each way of moving
    /// (to the edge, to a goal, wandering, stranded).
    #[cfg(test)]
    pub(super) fn motion_shares(&self) -> [f64; 4] {
        let sum = |v: &[f64]| self.searchable.iter().map(|&i| v[i]).sum::<f64>();
        let likely = [
            self.prior[EDGE]
                * (self.transit.iter().map(|m| sum(m)).sum::<f64>() + sum(&self.arrived)),
            self.prior[GOAL] * sum(&self.goal),
            self.prior[WANDER] * (sum(&self.wander) + sum(&self.wander_arrived)),
            self.prior[STRANDED] * sum(&self.stranded),
        ];
        let total: f64 = likely.iter().sum();
        if total > 0.0 {
            likely.map(|v| v / total)
        } else {
            self.prior
        }
    }

    /// The survivors' motion up to `t`, and what the silent observers (`silent[k]` for post
    /// `k`) said meanwhile: the walkers reach the edge (or their goal) at the arrival rate, the
    /// wanderers and goal walkers spread while they move, and a walker who crossed a silent
    /// observer's circle would have been noticed.
    pub(super) fn advance(&mut self, t: f64, silent: &[bool]) {
        let dt = t - self.updated_s;
        // Not NaN, and forward only.
        if dt.is_nan() || dt <= 0.0 {
            return;
        }
        let moving_then = (-self.arrival_rate * (self.updated_s - self.started_s)).exp();
        let moving_now = (-self.arrival_rate * (t - self.started_s)).exp();
        self.updated_s = t;
        // The circles a walker may walk into: the silent ones.
        let crossing: f64 = self
            .crossing_per_m
            .iter()
            .zip(silent)
            .filter(|(_, s)| **s)
            .map(|(c, _)| c)
            .sum();
        let unnoticed = (-crossing * self.mean_speed_mps * dt).exp();
        let arrive = -(-self.arrival_rate * dt).exp_m1();
        let mut arrivals = 0.0;
        for (map, speed) in self.transit.iter_mut().zip(self.speeds_mps) {
            let arrive = -(-speed / self.mean_reach_m * dt).exp_m1();
            let unnoticed = (-crossing * speed * dt).exp();
            for &i in &self.searchable {
                let moved = map[i] * arrive;
                map[i] = (map[i] - moved) * unnoticed;
                arrivals += moved;
            }
        }
        if !self.ring.is_empty() {
            let share = arrivals / self.ring.len() as f64;
            for &i in &self.ring {
                self.arrived[i] += share;
            }
        }
        // Goal walkers move (and spread over the area) until they reach their goal; wanderers
        // keep moving.
        let goal_moving = moving_then - moving_now;
        let goal_mix = -(-goal_moving).exp_m1();
        let goal_unnoticed =
            (-crossing * self.mean_speed_mps * goal_moving / self.arrival_rate.max(1e-9)).exp();
        let wander_mix = arrive;
        // A wanderer ends at the edge too, later than a straight walker: a correlated random
        // walk gets there at about half the rate.
        let wander_arrive = -(-0.5 * self.arrival_rate * dt).exp_m1();
        let mut wander_arrivals = 0.0;
        for &i in &self.searchable {
            let moved = self.wander[i] * wander_arrive;
            self.wander[i] -= moved;
            wander_arrivals += moved;
        }
        if !self.ring.is_empty() {
            let share = wander_arrivals / self.ring.len() as f64;
            for &i in &self.ring {
                self.wander_arrived[i] += share;
            }
        }
        for (map, mix, unnoticed) in [
            (&mut self.goal, goal_mix, goal_unnoticed),
            (&mut self.wander, wander_mix, unnoticed),
        ] {
            let mean = self.searchable.iter().map(|&i| map[i]).sum::<f64>()
                / self.searchable.len().max(1) as f64;
            for &i in &self.searchable {
                map[i] = (map[i] + (mean - map[i]) * mix) * unnoticed;
            }
        }
        // Whoever is in a silent observer's circle would have been seen, moving or not.
        if t - self.silence_at_s >= SILENCE_STEP_S {
            let steps = if self.silence_at_s.is_finite() {
                ((t - self.silence_at_s) / SILENCE_STEP_S).min(100.0)
            } else {
                1.0
            };
            self.silence_at_s = t;
            self.hear_silence(silent, (1.0 - SILENT_NOTICE).powf(steps));
        }
    }

    fn hear_silence(&mut self, silent: &[bool], keep: f64) {
        let watched = std::mem::take(&mut self.watched);
        for (cells, _) in watched.iter().zip(silent).filter(|(_, s)| **s) {
            for map in self.maps_mut() {
                for &i in cells {
                    map[i] *= keep;
                }
            }
        }
        self.watched = watched;
    }

    /// The observers have watched since before the patrol began: their circles start emptied
    /// by `steps` of silence.
    pub(super) fn watched_before(&mut self, silent: &[bool], steps: f64) {
        self.hear_silence(silent, (1.0 - SILENT_NOTICE).powf(steps));
    }

    /// A look at cell `i` found nobody.
    pub(super) fn looked(&mut self, i: usize) {
        self.scale(i, 1.0 - self.detection_probability);
    }

    /// Keeps `keep` of every way of moving's chance in cell `i`.
    pub(super) fn scale(&mut self, i: usize, keep: f64) {
        for map in self.maps_mut() {
            if let Some(v) = map.get_mut(i) {
                *v *= keep;
            }
        }
    }

    /// How long the slowest walkers the belief allows (its lowest speed bin) take to walk
    /// the mean reach: by then the edge holds walkers of every speed.
    pub(super) fn slowest_arrival_s(&self) -> f64 {
        let slowest = self.speeds_mps[0];
        if slowest > 0.0 && self.prior[EDGE] + self.prior[WANDER] > 0.0 {
            self.mean_reach_m / slowest
        } else {
            0.0
        }
    }

    fn mean_of(&self, cells: &[usize]) -> f64 {
        if cells.is_empty() {
            return 0.0;
        }
        cells.iter().map(|&i| self.mass(i)).sum::<f64>() / cells.len() as f64
    }
}

/// Cells chained nearest to nearest from the first: the order to fly them in one pass.
fn chain(grid: &Grid, cells: impl Iterator<Item = usize>) -> Vec<usize> {
    let mut left: Vec<(usize, Vec2)> = cells
        .map(|i| (i, grid.center(grid.cell_at_index(i))))
        .collect();
    let mut out = Vec::with_capacity(left.len());
    let Some(first) = left.first().copied() else {
        return out;
    };
    left.swap_remove(0);
    out.push(first.0);
    let mut at = first.1;
    while !left.is_empty() {
        let (k, _) = left
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.1.distance(at).total_cmp(&b.1.1.distance(at)))
            .map_or((0, 0.0), |(k, c)| (k, c.1.distance(at)));
        let (i, p) = left.swap_remove(k);
        out.push(i);
        at = p;
    }
    out
}

/// The lawn-mower's lanes over the cells off the edge (the edge is the edge passes' to fly),
/// each lane from the end nearest where the last one ended, the first from the end nearest
/// `from`. Dropping the edge cells from the lawn-mower's own lanes instead would leave its
/// first lane (all edge) out and start the lap at the far end of the second: the drone
/// crossed the whole area before its first look, and the cells near the take-off, where
/// walkers who start close are, were looked at last.
fn inner_lanes(grid: &Grid, belief: &PatrolBelief, from: Vec2) -> Vec<usize> {
    let along_x = grid.cols() >= grid.rows();
    let mut lanes: Vec<Vec<usize>> = Vec::new();
    let mut lane_of = None;
    for cell in boustrophedon(grid, CellRect::whole(grid), from) {
        let lane = if along_x { cell.row } else { cell.col };
        if lane_of != Some(lane) {
            lanes.push(Vec::new());
            lane_of = Some(lane);
        }
        let i = grid.index(cell);
        if (!belief.is_ring[i] || belief.inner.is_empty())
            && let Some(l) = lanes.last_mut()
        {
            l.push(i);
        }
    }
    let centre = |i: usize| grid.center(grid.cell_at_index(i));
    let mut at = from;
    let mut out = Vec::with_capacity(belief.searchable.len());
    for mut lane in lanes.into_iter().filter(|l| !l.is_empty()) {
        if let (Some(&first), Some(&last)) = (lane.first(), lane.last())
            && centre(last).distance(at) < centre(first).distance(at)
        {
            lane.reverse();
        }
        if let Some(&last) = lane.last() {
            at = centre(last);
        }
        out.extend(lane);
    }
    out
}

/// The patrol's route, decided a point at a time from the belief: lawn-mower lanes over the
/// cells the belief has not emptied, and a pass along the edge when it is richer than them.
#[derive(Debug, Clone, Default)]
pub(super) struct PatrolRoute {
    lanes: Vec<usize>,
    lane_next: usize,
    /// The edge pass under way: the edge cells left to fly, in order.
    edge_pass: Vec<usize>,
    edge_next: usize,
    /// Lane cells given since an edge pass became due, while waiting for the lane's end.
    due_cells: usize,
}

impl PatrolRoute {
    /// The next cell to look at, from `from`.
    pub(super) fn next(&mut self, grid: &Grid, belief: &PatrolBelief, from: Vec2) -> Option<usize> {
        let inner_mean = belief.mean_of(&belief.inner);
        // Against the cells not looked at yet (the richest inside), not the mean: as a lap
        // goes on the mean falls toward what the looks left, and the lanes would fly again
        // cells just looked at.
        let cells = if belief.inner.is_empty() {
            &belief.ring
        } else {
            &belief.inner
        };
        let skip_below = SKIP_SHARE * cells.iter().map(|&i| belief.mass(i)).fold(0.0, f64::max);
        let lane = self.lane_candidate(grid, belief, from, skip_below);
        if self.edge_next >= self.edge_pass.len()
            && !belief.ring.is_empty()
            && !belief.inner.is_empty()
        {
            let (nearest, distance) = belief
                .ring
                .iter()
                .enumerate()
                .map(|(k, &i)| (k, grid.center(grid.cell_at_index(i)).distance(from)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap_or((0, 0.0));
            // What a pass would find per cell flown (the flight to the edge counted) against
            // what the lanes would find over as many cells, from what the belief says of the
            // edge now: a pass flown lately left a tenth of what it looked at, so an empty
            // pass is flown again only once the arrivals since make up for it, and where the
            // looks and the silence have made walkers unlikely (stranded survivors) they never
            // do. The arrivals (walkers stopped at the edge) and the rest of the edge's mass
            // (those who happen to be in its cells, as in any other) are weighed apart: the
            // rest keeps as well as the lanes' mass does, and counted with the arrivals it
            // flew the edge as soon as the first few arrived, emptied it too early for the
            // many who came later, and cost a second pass. The fixed factor over the lanes'
            // next cell this replaces flew the edge once early and never again: the slow
            // walkers, who arrive all flight long, were missed.
            let pass_cells = belief.ring.len() as f64 + distance / grid.cell_m();
            let (arrived, held) = belief.ring.iter().fold((0.0, 0.0), |(a, h), &i| {
                let arrived = belief.arrived_mass(i);
                (a + arrived, h + belief.mass(i) - arrived)
            });
            let (arrived_rate, held_rate) = (arrived / pass_cells, held / pass_cells);
            let lane_rate = self
                .lanes_ahead(belief, skip_below, belief.ring.len())
                .or(lane.map(|i| belief.mass(i)))
                .unwrap_or(inner_mean);
            // Not before the slowest walkers the belief allows have had the time to get there:
            // walkers stop at the edge and wait, so a pass then finds the fast ones as well,
            // and one flown for the fast ones first (at about 70 s) left the slow ones to a
            // second (at about 370 s): two passes of 2.3 km in a flight of 19.8 km, and a
            // stranded survivor lost the end of the lap.
            let waited = belief.updated_s - belief.started_s >= belief.slowest_arrival_s();
            // And from the end of a lane, next to the edge, unless the lane is long: a pass
            // begun in the middle of one flew there and back across half the area.
            let at_edge = distance <= 1.5 * grid.cell_m()
                || self.due_cells > grid.cols().max(grid.rows()) as usize;
            let due = (arrived_rate > lane_rate || held_rate > lane_rate) && waited;
            self.due_cells = if due { self.due_cells + 1 } else { 0 };
            if due && at_edge {
                self.due_cells = 0;
                // Around the edge from its nearest cell, and back.
                self.edge_pass = belief.ring[nearest..]
                    .iter()
                    .chain(&belief.ring[..nearest])
                    .copied()
                    .collect();
                self.edge_next = 0;
            }
        }
        while let Some(&i) = self.edge_pass.get(self.edge_next) {
            self.edge_next += 1;
            // Only the edge cells not emptied: the pass flies past the rest.
            if belief.mass(i) >= skip_below {
                return Some(i);
            }
            if self.edge_next >= self.edge_pass.len() {
                // The pass is over, back next to the lane's end where it began: the lap goes
                // on from there. (A new lap laid from the pass's end turned its lanes by the
                // cells already flown, and the drone crossed the area, 570 m, to the far end
                // of the next lane.)
                return self
                    .lane_candidate(grid, belief, from, skip_below)
                    .inspect(|_| {
                        self.lane_next += 1;
                    });
            }
        }
        lane.inspect(|_| self.lane_next += 1).or_else(|| {
            // Everything emptied alike: the richest cell.
            belief
                .searchable
                .iter()
                .copied()
                .max_by(|&a, &b| belief.mass(a).total_cmp(&belief.mass(b)))
        })
    }

    /// The mean mass of the lanes' next `n` cells not emptied, in this lap.
    fn lanes_ahead(&self, belief: &PatrolBelief, skip_below: f64, n: usize) -> Option<f64> {
        let (sum, count) = self
            .lanes
            .iter()
            .skip(self.lane_next)
            .map(|&i| belief.mass(i))
            .filter(|&m| m >= skip_below)
            .take(n)
            .fold((0.0, 0usize), |(s, k), m| (s + m, k + 1));
        (count > 0).then(|| sum / count as f64)
    }

    /// The lanes' next cell not emptied (left as the next), from a new lap when this one is
    /// flown.
    fn lane_candidate(
        &mut self,
        grid: &Grid,
        belief: &PatrolBelief,
        from: Vec2,
        skip_below: f64,
    ) -> Option<usize> {
        for _ in 0..2 {
            while let Some(&i) = self.lanes.get(self.lane_next) {
                // The edge is the edge passes' to fly: a lane that flew it too would fly it
                // twice, once before the walkers arrive and once after.
                let edge = belief.is_ring[i] && !belief.inner.is_empty();
                if !edge && belief.mass(i) >= skip_below {
                    return Some(i);
                }
                self.lane_next += 1;
            }
            // A new lap from the corner nearest the drone: what is still unlooked, lane by
            // lane.
            self.lanes = inner_lanes(grid, belief, from);
            self.lane_next = 0;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Grid {
        Grid::new(Vec2::ZERO, 600.0, 600.0, 18.0).unwrap()
    }

    fn belief(mix: [f64; 4]) -> PatrolBelief {
        PatrolBelief::new(&grid(), mix, (0.2, 2.5), 0.9, &[], 0.0)
    }

    #[test]
    fn empty_looks_at_the_edge_lower_the_walkers_to_the_edge() {
        let mut b = belief([0.35, 0.2, 0.3, 0.15]);
        // Long enough for the walkers to have reached the edge.
        b.advance(2000.0, &[]);
        let before = b.motion_shares();
        let ring = b.ring.clone();
        for &i in &ring {
            b.looked(i);
        }
        let after = b.motion_shares();
        assert!(after[EDGE] < before[EDGE] * 0.3, "{before:?} -> {after:?}");
        assert!(
            after[STRANDED] > before[STRANDED],
            "{before:?} -> {after:?}"
        );
        assert!((after.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn empty_looks_inside_lower_the_stranded_and_raise_the_edge() {
        let mut b = belief([0.35, 0.2, 0.3, 0.15]);
        b.advance(2000.0, &[]);
        let before = b.motion_shares();
        let inner = b.inner.clone();
        for &i in &inner {
            b.looked(i);
        }
        let after = b.motion_shares();
        assert!(
            after[STRANDED] < before[STRANDED] * 0.5,
            "{before:?} -> {after:?}"
        );
        assert!(after[EDGE] > before[EDGE], "{before:?} -> {after:?}");
    }

    #[test]
    fn a_silent_observer_lowers_the_walkers_who_would_have_crossed_their_circle() {
        let g = grid();
        let post = ObserverPost {
            position: Vec2::new(300.0, 300.0),
            radius_m: 60.0,
        };
        let mut b = PatrolBelief::new(&g, [0.25; 4], (0.2, 2.5), 0.9, &[post], 0.0);
        let before = b.motion_shares();
        for t in (1..=300).map(|s| f64::from(s) * 2.0) {
            b.advance(t, &[true]);
        }
        let after = b.motion_shares();
        assert!(after[WANDER] < before[WANDER], "{before:?} -> {after:?}");
        assert!(
            after[STRANDED] > before[STRANDED],
            "{before:?} -> {after:?}"
        );
        let centre = g.index(g.nearest_cell(post.position));
        let far = g.index(g.nearest_cell(Vec2::new(500.0, 500.0)));
        assert!(
            b.mass(centre) < 1e-2 * b.mass(far),
            "{} {}",
            b.mass(centre),
            b.mass(far)
        );
    }

    #[test]
    fn a_flat_belief_is_flown_as_the_lawn_mower_then_the_edge_every_cell_once() {
        let g = grid();
        // Stranded only, nobody watching: the belief is flat until looked at.
        let mut b = belief([0.0, 0.0, 0.0, 1.0]);
        let mut route = PatrolRoute::default();
        let start = Vec2::new(0.0, 600.0);
        let inner = b.inner.len();
        let mut at = start;
        let mut flown = Vec::new();
        for _ in 0..g.searchable_count() {
            let i = route.next(&g, &b, at).unwrap();
            b.looked(i);
            at = g.center(g.cell_at_index(i));
            flown.push(i);
        }
        // The inside lane by lane from the inner cell nearest the take-off, every step to a
        // neighbour (each lane back the other way), then the edge.
        let first = g.cell_at_index(flown[0]);
        assert_eq!((first.col, first.row), (1, g.rows() - 2));
        for pair in flown[..inner].windows(2) {
            let (a, c) = (g.cell_at_index(pair[0]), g.cell_at_index(pair[1]));
            assert_eq!(
                a.col.abs_diff(c.col) + a.row.abs_diff(c.row),
                1,
                "{a:?} {c:?}"
            );
        }
        assert!(flown[..inner].iter().all(|&i| !b.is_ring[i]));
        assert!(flown[inner..].iter().all(|&i| b.is_ring[i]));
        let mut once = flown.clone();
        once.sort_unstable();
        once.dedup();
        assert_eq!(once.len(), g.searchable_count());
    }

    /// Flies the route from `at` until it leaves the edge, the looks all empty, and starts the
    /// route afresh (the cell off the edge it gave is not flown).
    fn fly_edge_pass(g: &Grid, b: &mut PatrolBelief, route: &mut PatrolRoute, at: &mut Vec2) {
        loop {
            let i = route.next(g, b, *at).unwrap();
            if !b.is_ring[i] {
                // Not flown: the test asks again.
                *route = PatrolRoute::default();
                return;
            }
            b.looked(i);
            *at = g.center(g.cell_at_index(i));
        }
    }

    #[test]
    fn an_empty_edge_pass_is_flown_again_only_once_the_arrivals_since_make_up_for_it() {
        let g = grid();
        let mut b = belief([0.35, 0.2, 0.3, 0.15]);
        let mut at = Vec2::new(9.0, 300.0);
        // After the slowest walkers' time to the edge.
        b.advance(600.0, &[]);
        let ring_arrived = |b: &PatrolBelief| -> f64 {
            b.ring.iter().map(|&i| b.arrived_mass(i)).sum::<f64>() / b.ring.len() as f64
        };
        let before = ring_arrived(&b);
        let edge_before = b.motion_shares()[EDGE];
        // The walkers have arrived: an edge pass, all of it empty.
        let mut route = PatrolRoute::default();
        assert!(b.is_ring[route.next(&g, &b, at).unwrap()]);
        route = PatrolRoute::default();
        fly_edge_pass(&g, &mut b, &mut route, &mut at);
        // The belief learnt it: fewer walkers to the edge, what arrived is a tenth.
        assert!(b.motion_shares()[EDGE] < 0.6 * edge_before);
        assert!(ring_arrived(&b) < 0.2 * before);
        // So the lanes, not the edge again, while the arrivals since are few.
        for _ in 0..100 {
            let i = route.next(&g, &b, at).unwrap();
            assert!(!b.is_ring[i], "the edge again at {i}");
            b.looked(i);
            at = g.center(g.cell_at_index(i));
        }
        // The walkers still on their way arrive: the edge again, as soon as what arrived
        // there is about what the lanes would find, not twice as much (asked from a lane's
        // end, where a pass may begin).
        let mut back = None;
        let lane_end = Vec2::new(27.0, 300.0);
        for t in (1..=120).map(|k| 600.0 + 10.0 * f64::from(k)) {
            b.advance(t, &[]);
            let richest_inside = b.inner.iter().map(|&i| b.mass(i)).fold(0.0, f64::max);
            if route
                .clone()
                .next(&g, &b, lane_end)
                .is_some_and(|i| b.is_ring[i])
            {
                back = Some(ring_arrived(&b) / richest_inside);
                break;
            }
            let i = route.next(&g, &b, at).unwrap();
            assert!(!b.is_ring[i], "the edge again at {i}, mid-lane");
            b.looked(i);
            at = g.center(g.cell_at_index(i));
        }
        let ratio = back.expect("never back to the edge");
        assert!((1.0..1.3).contains(&ratio), "{ratio}");
    }

    #[test]
    fn a_stranded_belief_flies_the_edge_once_and_the_lanes_in_between() {
        // Stranded only: nobody arrives at the edge, so it holds what any cell holds and is
        // flown once, as the lap's cells are.
        let g = grid();
        let mut b = belief([0.0, 0.0, 0.0, 1.0]);
        b.advance(600.0, &[]);
        let mut route = PatrolRoute::default();
        let mut at = Vec2::new(0.0, 600.0);
        let mut ring_looks = 0;
        for _ in 0..g.searchable_count() {
            let i = route.next(&g, &b, at).unwrap();
            ring_looks += usize::from(b.is_ring[i]);
            b.looked(i);
            at = g.center(g.cell_at_index(i));
        }
        assert_eq!(ring_looks, b.ring.len());
    }

    #[test]
    fn the_lanes_pass_by_what_the_observers_have_watched() {
        let g = grid();
        let post = ObserverPost {
            position: Vec2::new(100.0, 500.0),
            radius_m: 80.0,
        };
        let mut b = PatrolBelief::new(&g, [0.0, 0.0, 0.0, 1.0], (0.2, 2.5), 0.9, &[post], 0.0);
        b.watched_before(&[true], 2.0);
        let mut route = PatrolRoute::default();
        let mut at = Vec2::new(0.0, 600.0);
        for _ in 0..200 {
            let i = route.next(&g, &b, at).unwrap();
            let p = g.center(g.cell_at_index(i));
            assert!(p.distance(post.position) > post.radius_m, "{p:?}");
            b.looked(i);
            at = p;
        }
    }

    #[test]
    fn once_the_walkers_arrive_it_flies_the_edge() {
        let g = grid();
        let mut b = belief([0.6, 0.1, 0.1, 0.2]);
        b.advance(600.0, &[]);
        let mut route = PatrolRoute::default();
        let mut at = Vec2::new(9.0, 300.0);
        for _ in 0..60 {
            let i = route.next(&g, &b, at).unwrap();
            assert!(b.is_ring[i], "{i}");
            b.looked(i);
            at = g.center(g.cell_at_index(i));
        }
    }

    #[test]
    fn the_edge_waits_for_the_slowest_walkers_then_one_pass_finds_them_all() {
        let g = grid();
        let mut b = belief([0.35, 0.2, 0.3, 0.15]);
        let at = Vec2::new(9.0, 300.0);
        // By 300 s the fast walkers have arrived and the edge is richer than the lanes...
        b.advance(300.0, &[]);
        let arrived: f64 =
            b.ring.iter().map(|&i| b.arrived_mass(i)).sum::<f64>() / b.ring.len() as f64;
        let richest_inside = b.inner.iter().map(|&i| b.mass(i)).fold(0.0, f64::max);
        assert!(arrived > richest_inside, "{arrived} {richest_inside}");
        // ... but the slow ones (0.2-0.78 m/s) are mostly on their way: the lanes still,
        // right next to the edge.
        assert!(b.slowest_arrival_s() > 500.0, "{}", b.slowest_arrival_s());
        let mut route = PatrolRoute::default();
        assert!(!b.is_ring[route.next(&g, &b, at).unwrap()]);
        // Once they have had the time, the edge.
        b.advance(b.slowest_arrival_s() + 1.0, &[]);
        let mut route = PatrolRoute::default();
        assert!(b.is_ring[route.next(&g, &b, at).unwrap()]);
        // Stranded only, nobody walks to the edge: nothing to wait for.
        assert_eq!(belief([0.0, 0.0, 0.0, 1.0]).slowest_arrival_s(), 0.0);
    }

    #[test]
    fn a_pass_begins_at_a_lanes_end_and_the_lap_goes_on_from_there() {
        let g = grid();
        let mut b = belief([0.35, 0.2, 0.3, 0.15]);
        let mut route = PatrolRoute::default();
        let mut at = Vec2::new(0.0, 600.0);
        // Into the fourth lane (the first and the last run along the edge), before any pass
        // is due.
        for _ in 0..3 * (g.cols() as usize - 2) + 10 {
            let i = route.next(&g, &b, at).unwrap();
            assert!(!b.is_ring[i]);
            b.looked(i);
            at = g.center(g.cell_at_index(i));
        }
        // Due now (the walkers have arrived), with the drone in the middle of its lane: the
        // lane is flown to its end first, every cell of it.
        b.advance(700.0, &[]);
        let row = g.nearest_cell(at).row;
        let mut lane_cells = 0;
        let first_ring = loop {
            let i = route.next(&g, &b, at).unwrap();
            if b.is_ring[i] {
                break i;
            }
            assert_eq!(g.cell_at_index(i).row, row, "off the lane before the pass");
            lane_cells += 1;
            b.looked(i);
            at = g.center(g.cell_at_index(i));
        };
        assert!(lane_cells >= 10, "{lane_cells}");
        let start = g.center(g.cell_at_index(first_ring));
        assert!(start.distance(at) <= 1.5 * g.cell_m(), "{start:?} {at:?}");
        // The pass, then the lap again next to where the pass began, not across the area.
        b.looked(first_ring);
        at = start;
        let after = loop {
            let i = route.next(&g, &b, at).unwrap();
            if !b.is_ring[i] {
                break i;
            }
            b.looked(i);
            at = g.center(g.cell_at_index(i));
        };
        let resumed = g.center(g.cell_at_index(after));
        assert!(
            resumed.distance(start) <= 2.5 * g.cell_m(),
            "{resumed:?} {start:?}"
        );
    }
}
