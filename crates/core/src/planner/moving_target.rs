//! The moving-target planner: a particle belief over where the survivor is *now*, seeded from
//! the report with its uncertainty and propagated with the survivor model (straight on, stop
//! at the area's edge); every look that finds nobody lowers the belief under the footprint;
//! the next waypoint is the cell with the most probability of detection per second of flight,
//! judged at the time the drone would get there (an intercept, not a chase).

use super::strategy::{Context, SearchPlanner, Sighting};
use super::{Grid, PlanError};
use crate::geo::{Vec2, normalize_bearing_deg};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// How the report's uncertainty is modelled when the observer does not say.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeliefParams {
    pub particles: usize,
    /// Standard deviation of the reported position, metres.
    pub position_sigma_m: f64,
    /// Standard deviation of the reported heading, degrees.
    pub heading_sigma_deg: f64,
    /// Unknown speed: uniform in this range, m/s.
    pub speed_range_mps: (f64, f64),
    /// Chance that a look at the survivor sees them.
    pub detection_probability: f64,
    /// Prediction horizons, seconds ahead, at which the belief is binned into cells.
    pub horizons_s: [f64; 8],
}

impl Default for BeliefParams {
    fn default() -> Self {
        Self {
            particles: 4000,
            position_sigma_m: 8.0,
            heading_sigma_deg: 25.0,
            speed_range_mps: (0.2, 2.5),
            detection_probability: 0.9,
            horizons_s: [0.0, 10.0, 20.0, 40.0, 70.0, 110.0, 160.0, 240.0],
        }
    }
}

/// One hypothesis: where the survivor was at `t0`, where they walk, how fast, and how far
/// they can walk before the area's edge stops them.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Particle {
    origin: Vec2,
    direction: Vec2,
    speed: f64,
    t0: f64,
    reach: f64,
    weight: f64,
}

impl Particle {
    fn position(&self, t: f64) -> Vec2 {
        let walked = (self.speed * (t - self.t0).max(0.0)).min(self.reach);
        self.origin + self.direction * walked
    }
}

/// The survivor's belief as weighted particles. Total weight is kept at 1.
#[derive(Debug, Clone)]
pub struct Belief {
    params: BeliefParams,
    particles: Vec<Particle>,
}

/// Distance from `origin` along the unit `direction` to the edge of `grid`'s area.
fn reach_to_edge(grid: &Grid, origin: Vec2, direction: Vec2) -> f64 {
    let lo = grid.origin();
    let hi = lo + Vec2::new(grid.width_m(), grid.height_m());
    let along = |p: f64, d: f64, lo: f64, hi: f64| {
        if d > 1e-12 {
            (hi - p) / d
        } else if d < -1e-12 {
            (lo - p) / d
        } else {
            f64::INFINITY
        }
    };
    along(origin.x, direction.x, lo.x, hi.x)
        .min(along(origin.y, direction.y, lo.y, hi.y))
        .max(0.0)
}

/// A reproducible seed from a sighting, so the same report gives the same belief.
fn seed_of(s: &Sighting) -> u64 {
    [s.position.x, s.position.y, s.heading_deg, s.time_s]
        .iter()
        .fold(0xcbf2_9ce4_8422_2325_u64, |h, v| {
            (h ^ v.to_bits()).wrapping_mul(0x0100_0000_01b3)
        })
}

impl Belief {
    /// Particles spread around the report: position, heading and speed uncertainty.
    pub fn from_sighting(grid: &Grid, s: &Sighting, params: BeliefParams) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed_of(s));
        // The report's own uncertainty, when it states one, widens (never narrows) the prior.
        let known = |v: Option<f64>| v.filter(|v| v.is_finite() && *v > 0.0);
        let params = BeliefParams {
            position_sigma_m: known(s.position_sigma_m)
                .map_or(params.position_sigma_m, |v| v.max(params.position_sigma_m)),
            heading_sigma_deg: known(s.heading_sigma_deg).map_or(params.heading_sigma_deg, |v| {
                v.max(params.heading_sigma_deg)
            }),
            ..params
        };
        let position = Normal::new(0.0, params.position_sigma_m.max(1e-6)).ok();
        let heading = Normal::new(0.0, params.heading_sigma_deg.max(1e-6)).ok();
        let weight = 1.0 / params.particles.max(1) as f64;
        let origin_lo = grid.origin();
        let origin_hi = origin_lo + Vec2::new(grid.width_m(), grid.height_m());
        let particles = (0..params.particles)
            .map(|_| {
                let mut draw = |n: &Option<Normal<f64>>| n.map_or(0.0, |n| n.sample(&mut rng));
                let offset = Vec2::new(draw(&position), draw(&position));
                let origin = s.position + offset;
                let origin = Vec2::new(
                    origin.x.clamp(origin_lo.x, origin_hi.x),
                    origin.y.clamp(origin_lo.y, origin_hi.y),
                );
                let bearing = normalize_bearing_deg(s.heading_deg + draw(&heading));
                let direction = Vec2::from_bearing_deg(bearing);
                let speed = match s.speed_mps.filter(|v| v.is_finite() && *v >= 0.0) {
                    Some(v) => (v
                        * (1.0 + 0.15 * rng.sample::<f64, _>(rand_distr::StandardNormal)))
                    .max(0.0),
                    None => rng.random_range(params.speed_range_mps.0..=params.speed_range_mps.1),
                };
                Particle {
                    origin,
                    direction,
                    speed,
                    t0: s.time_s,
                    reach: reach_to_edge(grid, origin, direction),
                    weight,
                }
            })
            .collect();
        Self { params, particles }
    }

    pub fn total(&self) -> f64 {
        self.particles.iter().map(|p| p.weight).sum()
    }

    /// Probability that the survivor is inside the square of side `side` around `centre` at
    /// time `t`.
    pub fn mass_in(&self, centre: Vec2, side: f64, t: f64) -> f64 {
        let half = side / 2.0;
        self.particles
            .iter()
            .filter(|p| {
                let d = p.position(t) - centre;
                d.x.abs() <= half && d.y.abs() <= half
            })
            .map(|p| p.weight)
            .sum()
    }

    /// A look at the square of side `side` around `centre` at time `t` saw nobody (Bayes with
    /// the detection probability), then renormalised.
    pub fn looked(&mut self, centre: Vec2, side: f64, t: f64) {
        let half = side / 2.0;
        let miss = 1.0 - self.params.detection_probability;
        for p in &mut self.particles {
            let d = p.position(t) - centre;
            if d.x.abs() <= half && d.y.abs() <= half {
                p.weight *= miss;
            }
        }
        self.normalise();
    }

    /// A second report: weight each hypothesis by how well it explains it (position within
    /// the report's uncertainty, heading within its spread), then resample the lucky ones,
    /// restarting them from where they were at the report.
    pub fn update(&mut self, grid: &Grid, s: &Sighting) {
        let sigma = self.params.position_sigma_m.max(1.0) * 2.0;
        let kappa = 1.0 / self.params.heading_sigma_deg.max(1.0).to_radians().powi(2);
        for p in &mut self.particles {
            let d = p.position(s.time_s).distance(s.position);
            let heading_fit = (kappa
                * (p.direction.bearing_deg() - s.heading_deg)
                    .to_radians()
                    .cos()
                - kappa)
                .exp();
            p.weight *= (-0.5 * (d / sigma).powi(2)).exp() * heading_fit;
        }
        let total = self.total();
        let fresh = Belief::from_sighting(grid, s, self.params);
        if total < 1e-12 {
            // Nothing explains the new report: believe the new report alone.
            *self = fresh;
            return;
        }
        self.normalise();
        let mut rng = ChaCha8Rng::seed_from_u64(seed_of(s) ^ 0x9e37_79b9_7f4a_7c15);
        let n = self.particles.len();
        // Systematic resampling of the survivors of the update, mixed with a quarter of fresh
        // hypotheses from the new report.
        let keep = n - n / 4;
        let step = 1.0 / keep as f64;
        let mut u = rng.random_range(0.0..step);
        let mut cumulative = 0.0;
        let mut resampled = Vec::with_capacity(n);
        let mut iter = self.particles.iter();
        let mut current = iter.next().copied();
        while resampled.len() < keep {
            let Some(p) = current else { break };
            if cumulative + p.weight >= u {
                let at = p.position(s.time_s);
                resampled.push(Particle {
                    origin: at,
                    t0: s.time_s,
                    reach: reach_to_edge(grid, at, p.direction),
                    ..p
                });
                u += step;
            } else {
                cumulative += p.weight;
                current = iter.next().copied();
            }
        }
        resampled.extend(fresh.particles.into_iter().take(n - resampled.len()));
        let weight = 1.0 / resampled.len().max(1) as f64;
        for p in &mut resampled {
            p.weight = weight;
        }
        self.particles = resampled;
    }

    fn normalise(&mut self) {
        let total = self.total();
        if total > 0.0 {
            for p in &mut self.particles {
                p.weight /= total;
            }
        }
    }

    /// The belief binned into the grid's cells at time `t` (row-major), into `out`.
    fn bin(&self, grid: &Grid, t: f64, out: &mut [f64]) {
        out.iter_mut().for_each(|v| *v = 0.0);
        for p in &self.particles {
            let at = p.position(t);
            if grid.contains(at) {
                out[grid.index(grid.nearest_cell(at))] += p.weight;
            }
        }
    }
}

/// The planner: picks the cell with the most detection probability per second, at the
/// predicted arrival time.
#[derive(Default)]
pub(super) struct MovingTargetPlanner {
    belief: Option<Belief>,
    params: BeliefParams,
    /// Scratch: one binned belief per horizon.
    bins: Vec<Vec<f64>>,
}

impl MovingTargetPlanner {
    pub(super) fn new() -> Self {
        Self {
            belief: None,
            params: BeliefParams::default(),
            bins: Vec::new(),
        }
    }
}

impl SearchPlanner for MovingTargetPlanner {
    fn begin(&mut self, grid: &Grid, sighting: &Sighting, _ctx: &Context) -> Result<(), PlanError> {
        if !(sighting.position.is_finite()
            && sighting.heading_deg.is_finite()
            && sighting.time_s.is_finite())
        {
            return Err(PlanError::invalid("sighting", "must be finite"));
        }
        grid.cell_of(sighting.position)?;
        match &mut self.belief {
            Some(belief) => belief.update(grid, sighting),
            None => self.belief = Some(Belief::from_sighting(grid, sighting, self.params)),
        }
        Ok(())
    }

    fn next(&mut self, grid: &Grid, ctx: &Context) -> Option<Vec2> {
        let belief = self.belief.as_ref()?;
        let horizons = self.params.horizons_s;
        self.bins.resize_with(horizons.len(), Vec::new);
        for (bin, h) in self.bins.iter_mut().zip(horizons) {
            bin.resize(grid.cell_count(), 0.0);
            belief.bin(grid, ctx.now_s + h, bin);
        }
        let speed = ctx.cruise_speed_mps.max(0.1);
        // A look takes about the time to cross one cell.
        let look_s = grid.cell_m() / speed;
        let mut best: Option<(usize, f64)> = None;
        for index in 0..grid.cell_count() {
            let centre = grid.center(grid.cell_at_index(index));
            let arrival = centre.distance(ctx.uav) / speed;
            // The horizon just past the arrival: the belief where they will be by then.
            let k = horizons
                .iter()
                .position(|h| *h >= arrival)
                .unwrap_or(horizons.len() - 1);
            let mass = self.bins[k][index];
            if mass <= 0.0 {
                continue;
            }
            let score = mass / (arrival + look_s);
            if best.is_none_or(|(_, s)| score > s) {
                best = Some((index, score));
            }
        }
        best.map(|(index, _)| grid.center(grid.cell_at_index(index)))
    }

    fn looked(&mut self, grid: &Grid, centre: Vec2, ctx: &Context) {
        if let Some(belief) = &mut self.belief {
            belief.looked(centre, grid.cell_m(), ctx.now_s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Grid {
        Grid::new(Vec2::ZERO, 600.0, 600.0, 18.0).unwrap()
    }

    fn sighting() -> Sighting {
        Sighting {
            position: Vec2::new(300.0, 300.0),
            heading_deg: 90.0,
            time_s: 100.0,
            speed_mps: None,
            position_sigma_m: None,
            heading_sigma_deg: None,
        }
    }

    #[test]
    fn the_belief_starts_at_the_report_and_moves_along_the_heading() {
        let b = Belief::from_sighting(&grid(), &sighting(), BeliefParams::default());
        assert!((b.total() - 1.0).abs() < 1e-9);
        assert!(b.mass_in(Vec2::new(300.0, 300.0), 54.0, 100.0) > 0.9);
        // 100 s later, most of it is east of the report, none far west.
        let east = b.mass_in(Vec2::new(420.0, 300.0), 240.0, 200.0);
        let west = b.mass_in(Vec2::new(180.0, 300.0), 200.0, 200.0);
        assert!(east > 0.8 && west < 0.01, "east {east} west {west}");
    }

    #[test]
    fn particles_stop_at_the_edge() {
        let b = Belief::from_sighting(&grid(), &sighting(), BeliefParams::default());
        let g = grid();
        for p in &b.particles {
            assert!(g.contains(p.position(1e6)), "{:?}", p.position(1e6));
        }
    }

    #[test]
    fn a_look_that_finds_nothing_lowers_the_belief_there_and_conserves_mass() {
        let mut b = Belief::from_sighting(&grid(), &sighting(), BeliefParams::default());
        let at = Vec2::new(300.0, 300.0);
        let before_here = b.mass_in(at, 18.0, 110.0);
        let before_elsewhere = 1.0 - before_here;
        b.looked(at, 18.0, 110.0);
        let after_here = b.mass_in(at, 18.0, 110.0);
        assert!(
            after_here < before_here * 0.2,
            "{before_here} -> {after_here}"
        );
        assert!(
            (b.total() - 1.0).abs() < 1e-9,
            "mass conserved: {}",
            b.total()
        );
        assert!(1.0 - after_here > before_elsewhere);
    }

    #[test]
    fn a_second_report_narrows_the_belief_instead_of_restarting() {
        let g = grid();
        let mut b = Belief::from_sighting(&g, &sighting(), BeliefParams::default());
        let later = Sighting {
            position: Vec2::new(400.0, 300.0),
            heading_deg: 90.0,
            time_s: 200.0,
            speed_mps: None,
            position_sigma_m: None,
            heading_sigma_deg: None,
        };
        let before = b.mass_in(later.position, 36.0, 200.0);
        b.update(&g, &later);
        let after = b.mass_in(later.position, 36.0, 200.0);
        assert!(after > before * 2.0, "{before} -> {after}");
        assert!((b.total() - 1.0).abs() < 1e-9);
        assert_eq!(b.particles.len(), BeliefParams::default().particles);
    }

    #[test]
    fn same_report_same_plan() {
        let g = grid();
        let ctx = Context {
            now_s: 150.0,
            uav: Vec2::new(0.0, 600.0),
            cruise_speed_mps: 12.0,
        };
        let plan = || {
            let mut p = MovingTargetPlanner::new();
            p.begin(&g, &sighting(), &ctx).unwrap();
            (0..5)
                .map(|_| p.next(&g, &ctx).unwrap())
                .collect::<Vec<_>>()
        };
        assert_eq!(plan(), plan());
    }

    #[test]
    fn a_decision_on_the_table_1_1_area_stays_far_inside_50_ms() {
        // The bound that lets it run at the setpoint rate on a Raspberry Pi; the figure itself
        // is measured by `cargo bench --bench planner -- decision`. The work per decision is
        // fixed by the particle count, the horizons and the cells, so the median of a few
        // decisions in a test build is a fair check even on a loaded machine.
        let g = grid();
        let ctx = Context {
            now_s: 180.0,
            uav: Vec2::new(0.0, 600.0),
            cruise_speed_mps: 12.0,
        };
        let mut p = MovingTargetPlanner::new();
        p.begin(&g, &sighting(), &ctx).unwrap();
        let mut times: Vec<f64> = (0..7)
            .map(|_| {
                let began = std::time::Instant::now();
                p.next(&g, &ctx);
                p.looked(&g, Vec2::new(300.0, 300.0), &ctx);
                began.elapsed().as_secs_f64()
            })
            .collect();
        times.sort_by(f64::total_cmp);
        assert!(times[3] < 0.050, "median decision {:.1} ms", times[3] * 1e3);
    }

    #[test]
    fn it_intercepts_ahead_of_the_report() {
        // A drone 300 m west: by the time it arrives the survivor has walked east, so the
        // first target is east of the report point, not on it.
        let g = grid();
        let ctx = Context {
            now_s: 100.0,
            uav: Vec2::new(0.0, 300.0),
            cruise_speed_mps: 12.0,
        };
        let mut p = MovingTargetPlanner::new();
        let fast = Sighting {
            speed_mps: Some(2.0),
            ..sighting()
        };
        p.begin(&g, &fast, &ctx).unwrap();
        let first = p.next(&g, &ctx).unwrap();
        assert!(first.x > 310.0, "{first:?}");
        assert!((first.y - 300.0).abs() < 40.0, "{first:?}");
    }
}
