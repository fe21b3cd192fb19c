//! The moving-target planner: a particle belief over where the survivor is *now*, seeded from
//! the report with its uncertainty and propagated with a mixture of ways of moving (straight
//! on to the area's edge, straight on to an unknown goal short of it, wandering, not moving);
//! every look that finds nobody lowers the belief under the footprint, and with it the weight
//! of the hypotheses that put the survivor there, so the plan hedges while the evidence is
//! thin and commits as it grows. The next waypoint is the cell with the most probability of
//! detection per second of flight, judged at the time the drone would get there (an
//! intercept, not a chase).

use super::patrol::{PatrolBelief, PatrolRoute, SILENCE_STEP_S, SILENT_NOTICE};
use super::{CellRect, Grid, PlanError, boustrophedon, weight_based_plan};
use super::{Context, EMPTY_ZONE_MISS, ObserverPost, SearchPlanner, Sighting};
use crate::geo::{Vec2, normalize_bearing_deg};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// The survivor's ways of moving the belief hedges between, as shares of its particles. No
/// one model is bet on: a report says where and which way, not how the survivor goes on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionMix {
    /// Straight on the heading until the area's edge stops them (the paper's survivor).
    pub straight: f64,
    /// Straight on the heading to a goal short of the edge (dry land), unknown how far, and
    /// stopping there.
    pub to_unknown_goal: f64,
    /// The heading wanders: a correlated random walk, its persistence unknown.
    pub wandering: f64,
    /// Not moving (stranded), whatever heading was reported.
    pub stopped: f64,
}

impl Default for MotionMix {
    fn default() -> Self {
        Self {
            straight: 0.35,
            to_unknown_goal: 0.2,
            wandering: 0.3,
            stopped: 0.15,
        }
    }
}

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
    /// Wandering: the heading's random walk, degrees per square root of a second, uniform
    /// in this range.
    pub wander_noise_range_deg: (f64, f64),
    pub mix: MotionMix,
    /// Prior chance that the survivor is none of the mix's hypotheses: anywhere in the area,
    /// moving anyhow. Searched like a patrol (a cell's share comes back, over
    /// `background_recovery_s`, after a look), it keeps the plan from betting the whole flight
    /// on a model, and takes over as looks rule the hypotheses out.
    pub background_share: f64,
    pub background_recovery_s: f64,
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
            wander_noise_range_deg: (5.0, 45.0),
            mix: MotionMix::default(),
            background_share: 0.15,
            background_recovery_s: 300.0,
            detection_probability: 0.9,
            horizons_s: [0.0, 10.0, 20.0, 40.0, 70.0, 110.0, 160.0, 240.0],
        }
    }
}

/// The search area's bounding rectangle: survivors stay inside (the paper's stop at the edge).
/// A polygon's area is smaller: the belief may walk out of it into the rest of the rectangle,
/// where the drone does not search. A turned grid's rectangle is turned: positions and
/// directions go through its frame.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Area {
    /// The rectangle's corners in `frame`'s coordinates.
    lo: Vec2,
    hi: Vec2,
    /// The grid frame's origin and axes, for a turned grid; `None`: the mission frame.
    frame: Option<(Vec2, Vec2, Vec2)>,
}

impl Area {
    fn of(grid: &Grid) -> Self {
        if grid.is_turned() {
            let origin = grid.origin();
            let axis_x = grid.from_grid_frame(Vec2::new(1.0, 0.0)) - origin;
            let axis_y = grid.from_grid_frame(Vec2::new(0.0, 1.0)) - origin;
            return Self {
                lo: Vec2::ZERO,
                hi: Vec2::new(grid.width_m(), grid.height_m()),
                frame: Some((origin, axis_x, axis_y)),
            };
        }
        let lo = grid.origin();
        Self {
            lo,
            hi: lo + Vec2::new(grid.width_m(), grid.height_m()),
            frame: None,
        }
    }

    /// A point in the rectangle's frame.
    fn local(&self, p: Vec2) -> Vec2 {
        match self.frame {
            None => p,
            Some((origin, _, _)) => self.local_direction(p - origin),
        }
    }

    /// A direction in the rectangle's frame.
    fn local_direction(&self, d: Vec2) -> Vec2 {
        match self.frame {
            None => d,
            Some((_, x, y)) => Vec2::new(d.x * x.x + d.y * x.y, d.x * y.x + d.y * y.y),
        }
    }

    fn global(&self, q: Vec2) -> Vec2 {
        match self.frame {
            None => q,
            Some((origin, x, y)) => origin + x * q.x + y * q.y,
        }
    }

    fn clamp(&self, p: Vec2) -> Vec2 {
        let q = self.local(p);
        self.global(Vec2::new(
            q.x.clamp(self.lo.x, self.hi.x),
            q.y.clamp(self.lo.y, self.hi.y),
        ))
    }

    /// A uniform draw over the rectangle from two numbers in [0, 1).
    fn at_fraction(&self, u: f64, v: f64) -> Vec2 {
        let size = self.hi - self.lo;
        self.global(self.lo + Vec2::new(size.x * u, size.y * v))
    }

    /// Distance from `origin` along the unit `direction` to the edge.
    fn reach(&self, origin: Vec2, direction: Vec2) -> f64 {
        let along = |p: f64, d: f64, lo: f64, hi: f64| {
            if d > 1e-12 {
                (hi - p) / d
            } else if d < -1e-12 {
                (lo - p) / d
            } else {
                f64::INFINITY
            }
        };
        let (origin, direction) = (self.local(origin), self.local_direction(direction));
        along(origin.x, direction.x, self.lo.x, self.hi.x)
            .min(along(origin.y, direction.y, self.lo.y, self.hi.y))
            .max(0.0)
    }
}

/// One hypothesis: where the survivor was at `t0`, which way and how fast they go, and how.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Particle {
    origin: Vec2,
    direction: Vec2,
    speed: f64,
    /// How long the heading keeps its direction (a correlated random walk's time constant);
    /// infinite for a survivor who goes straight.
    persistence_s: f64,
    /// A standard-normal draw placing this hypothesis within a wanderer's spread, fixed so
    /// that its track is one smooth path.
    spread: Vec2,
    t0: f64,
    /// Going straight: how far before they stop (the edge, or a goal short of it).
    reach: f64,
    weight: f64,
}

impl Particle {
    /// Where this hypothesis puts the survivor at `t`. A wanderer is placed by the mean and
    /// spread of a correlated random walk (persistence tau, speed v, after dt = x tau: mean
    /// v tau (1 - e^-x) along the heading, mean square displacement 2 (v tau)^2 (x - 1 + e^-x)),
    /// which is ballistic for dt << tau and diffusive for dt >> tau.
    fn position(&self, t: f64, area: &Area) -> Vec2 {
        let dt = (t - self.t0).max(0.0);
        if self.persistence_s.is_infinite() {
            let walked = (self.speed * dt).min(self.reach);
            return self.origin + self.direction * walked;
        }
        let tau = self.persistence_s;
        let x = dt / tau;
        let decay = -(-x).exp_m1();
        let mean = self.speed * tau * decay;
        let square = 2.0 * (self.speed * tau).powi(2) * (x - decay);
        let sd = ((square - mean * mean).max(0.0) / 2.0).sqrt();
        area.clamp(self.origin + self.direction * mean + self.spread * sd)
    }
}

/// The survivor's belief as weighted particles. Total weight is kept at 1.
#[derive(Debug, Clone)]
pub struct Belief {
    params: BeliefParams,
    area: Area,
    particles: Vec<Particle>,
}

/// A reproducible seed from a sighting, so the same report gives the same belief.
fn seed_of(s: &Sighting) -> u64 {
    [s.position.x, s.position.y, s.heading_deg, s.time_s]
        .iter()
        .fold(0xcbf2_9ce4_8422_2325_u64, |h, v| {
            (h ^ v.to_bits()).wrapping_mul(0x0100_0000_01b3)
        })
}

/// The way of moving of particle `i` of `n`: stratified over the mix, so every way gets its
/// share exactly.
fn motion_of(i: usize, n: usize, mix: &MotionMix) -> usize {
    let shares = [
        mix.straight,
        mix.to_unknown_goal,
        mix.wandering,
        mix.stopped,
    ]
    .map(|v| if v.is_finite() { v.max(0.0) } else { 0.0 });
    let total: f64 = shares.iter().sum();
    if total <= 0.0 {
        return 0;
    }
    let u = (i as f64 + 0.5) / n.max(1) as f64 * total;
    let mut cumulative = 0.0;
    for (k, share) in shares.iter().enumerate() {
        cumulative += share;
        if u < cumulative {
            return k;
        }
    }
    0
}

impl Belief {
    /// Particles spread around the report: position, heading and speed uncertainty, and the
    /// ways of moving of the mix.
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
        let area = Area::of(grid);
        let position = Normal::new(0.0, params.position_sigma_m.max(1e-6)).ok();
        let heading = Normal::new(0.0, params.heading_sigma_deg.max(1e-6)).ok();
        let n = params.particles.max(1);
        let particles = (0..n)
            .map(|i| {
                let mut draw = |n: &Option<Normal<f64>>| n.map_or(0.0, |n| n.sample(&mut rng));
                let offset = Vec2::new(draw(&position), draw(&position));
                let origin = area.clamp(s.position + offset);
                let bearing = normalize_bearing_deg(s.heading_deg + draw(&heading));
                let direction = Vec2::from_bearing_deg(bearing);
                let speed = match s.speed_mps.filter(|v| v.is_finite() && *v >= 0.0) {
                    Some(v) => (v
                        * (1.0 + 0.15 * rng.sample::<f64, _>(rand_distr::StandardNormal)))
                    .max(0.0),
                    None => rng.random_range(params.speed_range_mps.0..=params.speed_range_mps.1),
                };
                Self::particle(
                    i, n, &params, &area, origin, direction, speed, s.time_s, &mut rng,
                )
            })
            .collect();
        Self {
            params,
            area,
            particles,
        }
    }

    /// Before any report: anywhere in the area, any heading, any way of moving, from `t0`.
    pub fn prior(grid: &Grid, params: BeliefParams, t0: f64) -> Self {
        let area = Area::of(grid);
        let mut rng = ChaCha8Rng::seed_from_u64(0x0005_eed0_fa11_a4ea);
        let n = params.particles.max(1);
        let particles = (0..n)
            .map(|i| {
                let origin = area.at_fraction(rng.random::<f64>(), rng.random::<f64>());
                let direction = Vec2::from_bearing_deg(rng.random_range(0.0..360.0));
                let speed = rng.random_range(params.speed_range_mps.0..=params.speed_range_mps.1);
                Self::particle(i, n, &params, &area, origin, direction, speed, t0, &mut rng)
            })
            .collect();
        Self {
            params,
            area,
            particles,
        }
    }

    /// Hypothesis `i` of `n`, its way of moving from the mix.
    #[allow(clippy::too_many_arguments)]
    fn particle(
        i: usize,
        n: usize,
        params: &BeliefParams,
        area: &Area,
        origin: Vec2,
        direction: Vec2,
        speed: f64,
        t0: f64,
        rng: &mut ChaCha8Rng,
    ) -> Particle {
        let spread = Vec2::new(
            rng.sample(rand_distr::StandardNormal),
            rng.sample(rand_distr::StandardNormal),
        );
        let edge = area.reach(origin, direction);
        let (noise_lo, noise_hi) = params.wander_noise_range_deg;
        let (speed, persistence_s, reach) = match motion_of(i, n, &params.mix) {
            1 => (speed, f64::INFINITY, edge * rng.random::<f64>()),
            2 => {
                let noise = rng
                    .random_range(noise_lo.min(noise_hi)..=noise_hi.max(noise_lo))
                    .max(0.1)
                    .to_radians();
                // A heading random walk of sigma per sqrt(s) forgets its direction in
                // 2 / sigma^2 seconds.
                (speed, 2.0 / (noise * noise), edge)
            }
            3 => (0.0, f64::INFINITY, 0.0),
            _ => (speed, f64::INFINITY, edge),
        };
        Particle {
            origin,
            direction,
            speed,
            persistence_s,
            spread,
            t0,
            reach,
            weight: 1.0 / n as f64,
        }
    }

    /// The observers flagged silent watched their posts until `t` and reported nothing: each
    /// hypothesis in such a circle is kept with the chance `1 - noticed` that they missed the
    /// survivor.
    pub fn silent(&mut self, posts: &[(ObserverPost, bool)], t: f64, noticed: f64) {
        if !posts.iter().any(|(_, silent)| *silent) {
            return;
        }
        for p in &mut self.particles {
            let at = p.position(t, &self.area);
            if posts
                .iter()
                .any(|(o, silent)| *silent && at.distance(o.position) <= o.radius_m)
            {
                p.weight *= 1.0 - noticed;
            }
        }
        self.normalise();
    }

    /// The share of the belief each way of moving holds (straight, to an unknown goal,
    /// wandering, stopped): what the looks and reports have made of the mix.
    pub fn motion_shares(&self) -> [f64; 4] {
        let mut shares = [0.0; 4];
        for p in &self.particles {
            let k = if p.speed == 0.0 {
                3
            } else if p.persistence_s.is_finite() {
                2
            } else if p.reach < self.area.reach(p.origin, p.direction) - 1e-9 {
                1
            } else {
                0
            };
            shares[k] += p.weight;
        }
        shares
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
                let d = self
                    .area
                    .local_direction(p.position(t, &self.area) - centre);
                d.x.abs() <= half && d.y.abs() <= half
            })
            .map(|p| p.weight)
            .sum()
    }

    /// A look at the square of side `side` around `centre` at time `t` saw nobody (Bayes with
    /// the detection probability), then renormalised. Returns the chance the look had, under
    /// the belief before it, of finding them.
    pub fn looked(&mut self, centre: Vec2, side: f64, t: f64) -> f64 {
        let half = side / 2.0;
        let detect = self.params.detection_probability;
        let mut chance = 0.0;
        for p in &mut self.particles {
            let d = self
                .area
                .local_direction(p.position(t, &self.area) - centre);
            if d.x.abs() <= half && d.y.abs() <= half {
                chance += p.weight * detect;
                p.weight *= 1.0 - detect;
            }
        }
        self.normalise();
        chance
    }

    /// Nobody is within `radius_m` of `centre` at time `t` (the operator rejected a detection
    /// there): each particle inside keeps `miss` of its weight, then the belief is
    /// renormalised. Returns the share the zone held before.
    pub fn emptied(&mut self, centre: Vec2, radius_m: f64, t: f64, miss: f64) -> f64 {
        let miss = miss.clamp(0.0, 1.0);
        let mut held = 0.0;
        for p in &mut self.particles {
            if p.position(t, &self.area).distance(centre) <= radius_m {
                held += p.weight;
                p.weight *= miss;
            }
        }
        self.normalise();
        held
    }

    /// A second report: weight each hypothesis by how well it explains it (position within
    /// the report's uncertainty, heading within its spread), then resample the lucky ones,
    /// restarting them from where they were at the report.
    pub fn update(&mut self, grid: &Grid, s: &Sighting) {
        let sigma = self.params.position_sigma_m.max(1.0) * 2.0;
        let kappa = 1.0 / self.params.heading_sigma_deg.max(1.0).to_radians().powi(2);
        for p in &mut self.particles {
            let d = p.position(s.time_s, &self.area).distance(s.position);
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
                let at = p.position(s.time_s, &self.area);
                // On from where they are now; going straight, as far as they had left to go.
                let reach = if p.persistence_s.is_infinite() {
                    (p.reach - at.distance(p.origin)).max(0.0)
                } else {
                    self.area.reach(at, p.direction)
                };
                resampled.push(Particle {
                    origin: at,
                    t0: s.time_s,
                    reach,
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
            if let Ok(cell) = grid.cell_of(p.position(t, &self.area)) {
                out[grid.index(cell)] += p.weight;
            }
        }
    }
}

/// Below this evidence for the hypotheses, the weight-based order takes over.
const FALLBACK_EVIDENCE: f64 = 0.1;

/// The particle patrol keeps to its lawn-mower lap unless the belief scores a cell more than
/// 1 / LANE_SHARE times higher.
const LANE_SHARE: f64 = 0.25;

/// Before its first patrol point the observers have watched for this many silence steps
/// (they were posted before the drone took off).
const WATCHED_BEFORE_STEPS: f64 = 2.0;

/// The shortest time between two looks at one cell.
const MIN_REVISIT_S: f64 = 15.0;

/// The index of the horizon nearest `t` seconds ahead.
fn nearest_horizon(horizons: &[f64], t: f64) -> usize {
    horizons
        .iter()
        .enumerate()
        .min_by(|a, b| (a.1 - t).abs().total_cmp(&(b.1 - t).abs()))
        .map_or(0, |(k, _)| k)
}

/// How the planner patrols before any report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(super) enum PatrolMode {
    /// It does not: the host's lawn-mower patrols.
    #[default]
    LawnMower,
    /// Its particle belief's prior, greedy unless a lane cell scores within 1 / LANE_SHARE
    /// of the best (`moving-target-patrol`).
    Particles,
    /// The belief on the grid per way of moving, flown as lanes over what it has not emptied
    /// and edge passes (`moving-target-coverage`).
    Coverage,
}

/// The planner: picks the cell with the most detection probability per second, at the
/// predicted arrival time.
#[derive(Default)]
pub(super) struct MovingTargetPlanner {
    belief: Option<Belief>,
    params: BeliefParams,
    /// Chance that the survivor is one of the belief's hypotheses, against the background,
    /// relative to the prior: every empty look lowers it by the chance it had.
    evidence: f64,
    /// When each cell was last looked at (row-major), for the background.
    last_look_s: Vec<f64>,
    /// The paper's weight-based order around the latest report: flown, past the cells looked
    /// at lately, once the looks have all but ruled the hypotheses out, so that the plan
    /// ends as a systematic search instead of a greedy one over a flat belief.
    fallback: Vec<Vec2>,
    fallback_next: usize,
    /// Where the observers stand, and whether each is still silent (has reported nothing).
    observers: Vec<(ObserverPost, bool)>,
    /// When the observers' silence was last counted.
    silence_at_s: f64,
    /// How it patrols before any report.
    patrols: PatrolMode,
    /// The particle patrol: the belief holds only its prior (no report yet).
    prior_only: bool,
    /// The particle patrol's lawn-mower lap (cell indices) and the next in it.
    lanes: Vec<usize>,
    lane_next: usize,
    /// The patrol's belief (on the grid, per way of moving) and its route, before any report.
    patrol_belief: Option<PatrolBelief>,
    route: PatrolRoute,
    /// Scratch: which observers are silent, for the patrol's belief.
    silent: Vec<bool>,
    /// The patrol's next point is promised one ahead (`peek`), so that the mission passes
    /// patrol points at speed instead of stopping on each.
    promised: Option<Vec2>,
    /// Scratch: one binned belief per horizon.
    bins: Vec<Vec<f64>>,
}

impl MovingTargetPlanner {
    #[cfg(test)]
    pub(super) fn new() -> Self {
        Self::with_params(BeliefParams::default())
    }

    pub(super) fn with_params(params: BeliefParams) -> Self {
        Self {
            belief: None,
            params,
            evidence: 1.0,
            last_look_s: Vec::new(),
            fallback: Vec::new(),
            fallback_next: 0,
            observers: Vec::new(),
            silence_at_s: f64::NEG_INFINITY,
            patrols: PatrolMode::LawnMower,
            prior_only: false,
            lanes: Vec::new(),
            lane_next: 0,
            patrol_belief: None,
            route: PatrolRoute::default(),
            silent: Vec::new(),
            promised: None,
            bins: Vec::new(),
        }
    }

    /// Patrols by its particle belief before any report: toward where walkers stop, away
    /// from the silent observers, on a lawn-mower lap where the belief is flat.
    pub(super) fn patrolling(mut self) -> Self {
        self.patrols = PatrolMode::Particles;
        self
    }

    /// Patrols by its belief on the grid before any report: lawn-mower lanes over what the
    /// looks and the silent observers have not emptied, and the edge where the walkers'
    /// arrivals make it richer.
    pub(super) fn covering(mut self) -> Self {
        self.patrols = PatrolMode::Coverage;
        self
    }

    pub(super) fn with_observers(mut self, observers: &[ObserverPost]) -> Self {
        self.observers = observers
            .iter()
            .filter(|o| o.position.is_finite() && o.radius_m.is_finite() && o.radius_m > 0.0)
            .map(|o| (*o, true))
            .collect();
        self
    }

    /// Bins the belief at every horizon from `ctx.now_s`, for `score`.
    fn bin_horizons(&mut self, grid: &Grid, ctx: &Context) -> bool {
        let Some(belief) = self.belief.as_ref() else {
            return false;
        };
        let horizons = self.params.horizons_s;
        self.bins.resize_with(horizons.len(), Vec::new);
        for (bin, h) in self.bins.iter_mut().zip(horizons) {
            bin.resize(grid.cell_count(), 0.0);
            belief.bin(grid, ctx.now_s + h, bin);
        }
        true
    }

    /// Probability of detection per second of flight for cell `index` (after `bin_horizons`);
    /// `None` for a cell looked at too lately or holding nothing.
    fn score(&self, grid: &Grid, ctx: &Context, index: usize) -> Option<f64> {
        // Not back to a cell just looked at: hypotheses that keep flowing into it (the
        // spreading wanderers) would hold the drone there, looking again and again.
        let seen = self
            .last_look_s
            .get(index)
            .copied()
            .unwrap_or(f64::NEG_INFINITY);
        if ctx.now_s - seen < MIN_REVISIT_S {
            return None;
        }
        let speed = ctx.cruise_speed_mps.max(0.1);
        // A look takes about the time to cross one cell.
        let look_s = grid.cell_m() / speed;
        let arrival = grid.center(grid.cell_at_index(index)).distance(ctx.uav) / speed;
        // The horizon nearest the arrival: the belief where they will be by then. (The one
        // just past it would keep the drone waiting on a cell it has just looked at, for
        // hypotheses due there a horizon later.)
        let k = nearest_horizon(&self.params.horizons_s, arrival);
        let share = self.params.background_share.clamp(0.0, 1.0);
        let mass = (1.0 - share) * self.evidence * self.bins.get(k)?.get(index)?
            + share / grid.searchable_count() as f64 * self.background(index, ctx.now_s + arrival);
        (mass > 0.0).then(|| mass / (arrival + look_s))
    }

    /// The cell with the most detection per second, and its score.
    fn greedy(&mut self, grid: &Grid, ctx: &Context) -> Option<(usize, f64)> {
        if !self.bin_horizons(grid, ctx) {
            return None;
        }
        let mut best: Option<(usize, f64)> = None;
        for index in 0..grid.cell_count() {
            // The belief may walk out of the area; the drone searches only inside it.
            if !grid.is_searchable(grid.cell_at_index(index)) {
                continue;
            }
            if let Some(score) = self.score(grid, ctx, index)
                && best.is_none_or(|(_, s)| score > s)
            {
                best = Some((index, score));
            }
        }
        best
    }

    /// The lawn-mower's next cell not looked at lately, from where the drone is when a lap
    /// begins.
    fn next_lane(&mut self, grid: &Grid, ctx: &Context) -> Option<usize> {
        for _ in 0..2 {
            while let Some(&index) = self.lanes.get(self.lane_next) {
                if self.background(index, ctx.now_s) > 0.5 {
                    return Some(index);
                }
                self.lane_next += 1;
            }
            self.lanes = boustrophedon(grid, CellRect::whole(grid), ctx.uav)
                .map(|cell| grid.index(cell))
                .collect();
            self.lane_next = 0;
        }
        None
    }

    /// `moving-target-patrol`'s patrol: the particle prior, greedy unless the lane is close.
    fn patrol_particles(&mut self, grid: &Grid, ctx: &Context) -> Option<Vec2> {
        if self.belief.is_none() {
            self.belief = Some(Belief::prior(grid, self.params, ctx.now_s));
            self.prior_only = true;
            self.last_look_s
                .resize(grid.cell_count(), f64::NEG_INFINITY);
        }
        self.hear_silence(ctx.now_s);
        let (best, best_score) = self.greedy(grid, ctx)?;
        let lane_wins = |planner: &mut Self, lane: usize| {
            planner
                .score(grid, ctx, lane)
                .is_some_and(|score| score >= best_score * LANE_SHARE)
        };
        // The lawn-mower's next cell unless the belief is markedly surer elsewhere: where it
        // is flat (stranded survivors, say, who pile up nowhere) a sweep covers the area and a
        // greedy choice leaves holes.
        let on_lane = match self.promised.take() {
            Some(point) => Some(point),
            None => match self.next_lane(grid, ctx) {
                Some(lane) if lane_wins(self, lane) => {
                    self.lane_next += 1;
                    Some(grid.center(grid.cell_at_index(lane)))
                }
                _ => None,
            },
        };
        let Some(point) = on_lane else {
            return Some(grid.center(grid.cell_at_index(best)));
        };
        // Still on the lane after this point? Then say so now, for the mission to pass this
        // one at speed.
        if let Some(&next) = self.lanes.get(self.lane_next)
            && lane_wins(self, next)
        {
            self.lane_next += 1;
            self.promised = Some(grid.center(grid.cell_at_index(next)));
        }
        Some(point)
    }

    /// `moving-target-coverage`'s patrol: the belief on the grid, decided on arrival only.
    fn patrol_coverage(&mut self, grid: &Grid, ctx: &Context) -> Option<Vec2> {
        self.silent.clear();
        self.silent
            .extend(self.observers.iter().map(|(_, silent)| *silent));
        let belief = self.patrol_belief.get_or_insert_with(|| {
            let posts: Vec<ObserverPost> = self.observers.iter().map(|(o, _)| *o).collect();
            let mix = &self.params.mix;
            let mut b = PatrolBelief::new(
                grid,
                [
                    mix.straight,
                    mix.to_unknown_goal,
                    mix.wandering,
                    mix.stopped,
                ],
                self.params.speed_range_mps,
                self.params.detection_probability,
                &posts,
                ctx.now_s,
            );
            b.watched_before(&self.silent, WATCHED_BEFORE_STEPS);
            b
        });
        // Decided on arrival only: the point promised last time, and the one after it.
        belief.advance(ctx.now_s, &self.silent);
        let point = match self.promised.take() {
            Some(point) => point,
            None => grid.center(grid.cell_at_index(self.route.next(grid, belief, ctx.uav)?)),
        };
        self.promised = self
            .route
            .next(grid, belief, point)
            .map(|i| grid.center(grid.cell_at_index(i)))
            .filter(|next| *next != point);
        Some(point)
    }

    /// Counts the silent observers' evidence up to `now`, every `SILENCE_STEP_S`.
    fn hear_silence(&mut self, now: f64) {
        if now - self.silence_at_s < SILENCE_STEP_S {
            return;
        }
        self.silence_at_s = now;
        if let Some(belief) = &mut self.belief {
            belief.silent(&self.observers, now, SILENT_NOTICE);
        }
    }

    /// The background's probability in cell `index` at time `t`, per cell of a uniform
    /// prior: all of it where no look has been, less right after one.
    fn background(&self, index: usize, t: f64) -> f64 {
        match self.last_look_s.get(index) {
            Some(&seen) if seen.is_finite() => {
                let since = (t - seen).max(0.0);
                1.0 - self.params.detection_probability
                    * (-since / self.params.background_recovery_s.max(1.0)).exp()
            }
            _ => 1.0,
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
            Some(belief) if !self.prior_only => belief.update(grid, sighting),
            // The report says far more than the patrol's prior: it starts the belief afresh.
            _ => self.belief = Some(Belief::from_sighting(grid, sighting, self.params)),
        }
        self.prior_only = false;
        self.patrol_belief = None;
        self.promised = None;
        // Whoever reported has spoken: their silence from now on says nothing.
        let sigma = sighting
            .position_sigma_m
            .filter(|v| v.is_finite() && *v > 0.0)
            .unwrap_or(self.params.position_sigma_m);
        for (o, silent) in &mut self.observers {
            if sighting.position.distance(o.position) <= o.radius_m + 2.0 * sigma {
                *silent = false;
            }
        }
        // A report is fresh evidence for the hypotheses it seeds.
        self.evidence = 1.0;
        self.fallback = weight_based_plan(grid, sighting.position, sighting.heading_deg)?
            .waypoints
            .iter()
            .map(|w| w.position())
            .collect();
        self.fallback_next = 0;
        self.last_look_s
            .resize(grid.cell_count(), f64::NEG_INFINITY);
        Ok(())
    }

    fn patrol(&mut self, grid: &Grid, ctx: &Context) -> Option<Vec2> {
        match self.patrols {
            PatrolMode::LawnMower => None,
            PatrolMode::Particles => self.patrol_particles(grid, ctx),
            PatrolMode::Coverage if self.belief.is_none() => self.patrol_coverage(grid, ctx),
            PatrolMode::Coverage => None,
        }
    }

    fn peek(&self) -> Option<Vec2> {
        self.promised
    }

    fn next(&mut self, grid: &Grid, ctx: &Context) -> Option<Vec2> {
        self.hear_silence(ctx.now_s);
        if self.evidence < FALLBACK_EVIDENCE {
            while let Some(&point) = self.fallback.get(self.fallback_next) {
                self.fallback_next += 1;
                let index = grid.index(grid.nearest_cell(point));
                if self.background(index, ctx.now_s) > 0.5 {
                    return Some(point);
                }
            }
        }
        self.greedy(grid, ctx)
            .map(|(index, _)| grid.center(grid.cell_at_index(index)))
    }

    fn empty_zone(&mut self, grid: &Grid, centre: Vec2, radius_m: f64, ctx: &Context) {
        if let Some(patrol) = &mut self.patrol_belief {
            for index in super::cells_within(grid, centre, radius_m) {
                patrol.scale(index, EMPTY_ZONE_MISS);
            }
        }
        if let Some(belief) = &mut self.belief {
            let held = belief.emptied(centre, radius_m, ctx.now_s, EMPTY_ZONE_MISS);
            self.evidence *= 1.0 - held * (1.0 - EMPTY_ZONE_MISS);
        }
        // Its cells count as looked at now, for the revisit rule and the background.
        for index in super::cells_within(grid, centre, radius_m) {
            if let Some(seen) = self.last_look_s.get_mut(index) {
                *seen = ctx.now_s;
            }
        }
    }

    fn looked(&mut self, grid: &Grid, centre: Vec2, ctx: &Context) {
        if let Some(belief) = &mut self.belief {
            self.evidence *= 1.0 - belief.looked(centre, grid.cell_m(), ctx.now_s);
        }
        if let (Some(patrol), Some(cell)) = (&mut self.patrol_belief, grid.looked_cell(centre)) {
            patrol.advance(ctx.now_s, &self.silent);
            patrol.looked(grid.index(cell));
        }
        if let Some(seen) = grid
            .looked_cell(centre)
            .and_then(|cell| self.last_look_s.get_mut(grid.index(cell)))
        {
            *seen = ctx.now_s;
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

    /// The paper's survivor alone: straight on to the edge.
    fn straight_only() -> BeliefParams {
        BeliefParams {
            mix: MotionMix {
                straight: 1.0,
                to_unknown_goal: 0.0,
                wandering: 0.0,
                stopped: 0.0,
            },
            ..BeliefParams::default()
        }
    }

    #[test]
    fn the_belief_starts_at_the_report_and_moves_along_the_heading() {
        let b = Belief::from_sighting(&grid(), &sighting(), straight_only());
        assert!((b.total() - 1.0).abs() < 1e-9);
        assert!(b.mass_in(Vec2::new(300.0, 300.0), 54.0, 100.0) > 0.9);
        // 100 s later, most of it is east of the report, none far west.
        let east = b.mass_in(Vec2::new(420.0, 300.0), 240.0, 200.0);
        let west = b.mass_in(Vec2::new(180.0, 300.0), 200.0, 200.0);
        assert!(east > 0.8 && west < 0.01, "east {east} west {west}");
    }

    #[test]
    fn the_mixture_keeps_the_stranded_and_the_wanderers_in_view() {
        let b = Belief::from_sighting(&grid(), &sighting(), BeliefParams::default());
        let shares = b.motion_shares();
        let mix = MotionMix::default();
        for (share, expected) in shares.iter().zip([
            mix.straight,
            mix.to_unknown_goal,
            mix.wandering,
            mix.stopped,
        ]) {
            assert!((share - expected).abs() < 1e-3, "{shares:?}");
        }
        // 200 s on, the stranded are still at the report; a straight walker at 0.2-2.5 m/s
        // would be 40-500 m east.
        let at_report = b.mass_in(Vec2::new(300.0, 300.0), 36.0, 300.0);
        assert!(at_report >= mix.stopped, "{at_report}");
        // The wanderers spread both ways along the heading and across it.
        let west = b.mass_in(Vec2::new(200.0, 300.0), 120.0, 300.0);
        let north = b.mass_in(Vec2::new(300.0, 420.0), 120.0, 300.0);
        assert!(west > 0.01 && north > 0.01, "west {west} north {north}");
    }

    #[test]
    fn empty_looks_where_a_straight_walker_would_be_shift_the_mix_away_from_straight() {
        let mut b = Belief::from_sighting(&grid(), &sighting(), BeliefParams::default());
        let before = b.motion_shares();
        for t in [130.0, 160.0, 190.0, 220.0] {
            // East of the report, clear of the stranded around it.
            for x in (336..=600).step_by(18) {
                for y in (210..=390).step_by(18) {
                    b.looked(Vec2::new(f64::from(x), f64::from(y)), 18.0, t);
                }
            }
        }
        let after = b.motion_shares();
        assert!(after[0] < before[0] * 0.7, "{before:?} -> {after:?}");
        assert!(after[3] > before[3], "{before:?} -> {after:?}");
        assert!((b.total() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn it_does_not_hover_over_the_cell_it_just_looked_at() {
        // A wanderer's spread flows into every cell around the report, so a greedy pick by
        // probability per second would look at the drone's own cell again and again.
        let g = grid();
        let mut ctx = Context {
            now_s: 100.0,
            uav: Vec2::new(297.0, 297.0),
            cruise_speed_mps: 12.0,
        };
        let mut p = MovingTargetPlanner::new();
        p.begin(&g, &sighting(), &ctx).unwrap();
        for _ in 0..20 {
            let target = p.next(&g, &ctx).unwrap();
            ctx.now_s += 2.0;
            ctx.uav = target;
            p.looked(&g, target, &ctx);
            let again = p.next(&g, &ctx).unwrap();
            assert_ne!(again, target, "at {:.0} s", ctx.now_s);
        }
    }

    #[test]
    fn an_observers_silence_empties_their_circle() {
        let g = grid();
        let mut b = Belief::prior(&g, BeliefParams::default(), 0.0);
        let post = ObserverPost {
            position: Vec2::new(300.0, 300.0),
            radius_m: 60.0,
        };
        let inside = |b: &Belief| b.mass_in(post.position, 80.0, 10.0);
        let before = inside(&b);
        assert!(before > 0.01, "{before}");
        for t in [2.0, 4.0, 6.0, 8.0, 10.0] {
            b.silent(&[(post, true)], t, SILENT_NOTICE);
        }
        let after = inside(&b);
        assert!(after < before * 0.1, "{before} -> {after}");
        assert!((b.total() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn before_a_report_it_patrols_outside_the_silent_observers_circles() {
        let g = grid();
        let post = ObserverPost {
            position: Vec2::new(150.0, 300.0),
            radius_m: 200.0,
        };
        let mut p = MovingTargetPlanner::new()
            .with_observers(&[post])
            .patrolling();
        let mut ctx = Context {
            now_s: 60.0,
            uav: post.position,
            cruise_speed_mps: 12.0,
        };
        // The drone starts in the middle of the observer's circle; the gap is east.
        let mut outside = 0;
        for _ in 0..10 {
            let target = p.patrol(&g, &ctx).unwrap();
            outside += usize::from(target.distance(post.position) > post.radius_m);
            ctx.now_s += 3.0;
            ctx.uav = target;
            p.looked(&g, target, &ctx);
        }
        assert!(
            outside >= 8,
            "{outside} of 10 patrol points outside the circle"
        );
        // And a report (from that observer) replaces the prior.
        p.begin(&g, &sighting(), &ctx).unwrap();
        assert!(!p.prior_only);
        assert!(
            !p.observers[0].1,
            "the reporting observer is no longer silent"
        );
    }

    #[test]
    fn once_the_looks_rule_the_hypotheses_out_it_flies_the_weight_based_order() {
        let g = grid();
        let ctx = Context {
            now_s: 100.0,
            uav: Vec2::new(0.0, 0.0),
            cruise_speed_mps: 12.0,
        };
        let mut p = MovingTargetPlanner::new();
        p.begin(&g, &sighting(), &ctx).unwrap();
        let order: Vec<Vec2> = weight_based_plan(&g, Vec2::new(300.0, 300.0), 90.0)
            .unwrap()
            .waypoints
            .iter()
            .map(|w| w.position())
            .collect();
        // Its first choice is its own, not the weight-based start.
        p.evidence = FALLBACK_EVIDENCE / 2.0;
        // The first two weight-based cells were looked at a moment ago: skipped.
        for point in &order[..2] {
            p.looked(&g, *point, &ctx);
        }
        assert_eq!(p.next(&g, &ctx), Some(order[2]));
        assert_eq!(p.next(&g, &ctx), Some(order[3]));
    }

    #[test]
    fn particles_stop_at_the_edge() {
        let b = Belief::from_sighting(&grid(), &sighting(), BeliefParams::default());
        let g = grid();
        for p in &b.particles {
            let at = p.position(1e6, &b.area);
            assert!(g.contains(at), "{at:?}");
        }
    }

    #[test]
    fn on_a_turned_grid_particles_stop_at_its_turned_edge_and_may_leave_the_mask() {
        use crate::planner::test_grids::{at, l_shape};
        let g = l_shape();
        // From the arm of the L, 20 degrees off the grid's rows (compass 300) toward its
        // columns (compass 30): straight walkers end on the far edge of the rectangle,
        // outside the area's mask.
        let s = Sighting {
            position: at(&g, 150.0, 40.0),
            heading_deg: 320.0,
            ..sighting()
        };
        let b = Belief::from_sighting(&g, &s, straight_only());
        let mut outside_mask = 0;
        for p in &b.particles {
            let end = p.position(1e6, &b.area);
            assert!(g.distance_outside(end) < 1e-6, "{end:?}");
            outside_mask += usize::from(!g.is_searchable(g.nearest_cell(end)));
        }
        assert!(outside_mask > b.particles.len() / 2, "{outside_mask}");
        let prior = Belief::prior(&g, BeliefParams::default(), 0.0);
        assert!(
            prior
                .particles
                .iter()
                .all(|p| g.distance_outside(p.position(0.0, &prior.area)) < 1e-6)
        );
        // The turned cell's square holds the belief near its centre.
        let centre = g.center(g.nearest_cell(s.position));
        assert!(b.mass_in(centre, 30.0, s.time_s) > 0.5);
    }

    #[test]
    fn on_a_masked_turned_grid_it_targets_only_cells_to_search() {
        use crate::planner::test_grids::{at, masked, target_cell};
        for (name, g) in masked() {
            for patrols in [
                PatrolMode::LawnMower,
                PatrolMode::Particles,
                PatrolMode::Coverage,
            ] {
                let mut p = MovingTargetPlanner::with_params(BeliefParams {
                    particles: 500,
                    ..BeliefParams::default()
                });
                p.patrols = patrols;
                let patrols = patrols != PatrolMode::LawnMower;
                let mut ctx = Context {
                    now_s: 100.0,
                    uav: at(&g, 0.0, 0.0),
                    cruise_speed_mps: 10.0,
                };
                let step = |p: &mut MovingTargetPlanner, ctx: &mut Context, target: Vec2| {
                    target_cell(&g, target);
                    ctx.now_s += 2.0;
                    ctx.uav = target;
                    p.looked(&g, target, ctx);
                };
                if patrols {
                    for _ in 0..40 {
                        let target = p.patrol(&g, &ctx).unwrap();
                        step(&mut p, &mut ctx, target);
                    }
                }
                let s = Sighting {
                    position: at(&g, 150.0, 40.0),
                    heading_deg: 30.0,
                    ..sighting()
                };
                p.begin(&g, &s, &ctx).unwrap();
                for i in 0..120 {
                    // Halfway, the hypotheses are ruled out: the weight-based order flies.
                    if i == 60 {
                        p.evidence = FALLBACK_EVIDENCE / 2.0;
                    }
                    let target = p.next(&g, &ctx).unwrap_or_else(|| panic!("{name}"));
                    step(&mut p, &mut ctx, target);
                }
            }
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
    fn an_empty_zone_divides_its_odds_by_a_hundred_and_conserves_the_mass() {
        let g = grid();
        let s = sighting();
        let mut b = Belief::from_sighting(&g, &s, BeliefParams::default());
        let (centre, t) = (s.position, 5.0);
        // Near the report, most of the belief: a zone of 30 m holds most of it.
        let held = b.emptied(centre, 30.0, t, EMPTY_ZONE_MISS);
        assert!(held > 0.5 && held < 1.0, "{held}");
        assert!((b.total() - 1.0).abs() < 1e-9);
        // A miss of 1 changes nothing and tells what the zone holds now: its odds against
        // the rest fell by the miss, 100 times (the rest renormalised up).
        let now = b.emptied(centre, 30.0, t, 1.0);
        let odds = |p: f64| p / (1.0 - p);
        let ratio = odds(now) / odds(held);
        assert!((ratio / EMPTY_ZONE_MISS - 1.0).abs() < 1e-6, "{ratio}");
        // Far less than one of the camera's looks leaves (1 - 0.9 = 0.1).
        assert!(ratio < 1.0 - BeliefParams::default().detection_probability);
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
    fn it_intercepts_ahead_of_the_report() {
        // A drone 300 m west: by the time it arrives the survivor has walked east, so the
        // first target is east of the report point, not on it.
        let g = grid();
        let ctx = Context {
            now_s: 100.0,
            uav: Vec2::new(0.0, 300.0),
            cruise_speed_mps: 12.0,
        };
        let mut p = MovingTargetPlanner::with_params(straight_only());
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
