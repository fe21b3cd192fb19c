//! The simulator: seeded survivors and observers, and the mission that flies over the
//! simulated autopilot's vehicle (`pair::Pair`), in virtual time. Pure but for the wall clock
//! that measures decision time.

#![forbid(unsafe_code)]

pub mod bus;
pub mod detect;
pub mod landing;
pub mod models;
pub mod pair;
pub mod run;
pub mod scenario;
pub mod sitl;
pub mod stage;
pub mod stats;

pub use bus::BusParams;
pub use run::{
    FleetSim, HORIZONTAL_SEPARATION_M, Recording, RunOutcome, TraceEvent, VERTICAL_SEPARATION_M,
    run_fleet_once, run_once,
};
pub use scenario::{BUILT_IN, Scenario, ScenarioError};
pub use stage::{Stage, World, world};
pub use stats::StrategySummary;

use rayon::prelude::*;
use sarpilot_core::planner::{Grid, StrategyKind};
use serde::Serialize;
use std::collections::BTreeMap;

/// The Monte-Carlo comparison of several strategies on one scenario.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    pub scenario: String,
    pub runs: u64,
    pub seed: u64,
    pub drones: usize,
    /// The autopilot the runs flew (`px4`, `ardupilot`).
    pub flavour: &'static str,
    /// The scenario models detections beyond a find at first sight (several survivors,
    /// false alarms, an operator who takes time or does not answer).
    pub models_detections: bool,
    pub strategies: BTreeMap<&'static str, StrategySummary>,
    #[serde(skip)]
    pub order: Vec<&'static str>,
    #[serde(skip)]
    pub outcomes: Vec<RunOutcome>,
}

/// Runs every strategy on runs `0..runs` of the scenario, in parallel; `progress` is called
/// once per finished run.
pub fn compare(
    scenario: &Scenario,
    strategies: &[StrategyKind],
    runs: u64,
    seed: u64,
    progress: &(dyn Fn() + Sync),
) -> Result<Comparison, ScenarioError> {
    compare_fleet(
        scenario,
        strategies,
        &FleetSim::alone(),
        runs,
        seed,
        progress,
    )
}

/// As [`compare`], each run flown by `fleet.drones` drones together.
pub fn compare_fleet(
    scenario: &Scenario,
    strategies: &[StrategyKind],
    fleet: &FleetSim,
    runs: u64,
    seed: u64,
    progress: &(dyn Fn() + Sync),
) -> Result<Comparison, ScenarioError> {
    let grid: Grid = scenario.grid()?;
    let outcomes: Vec<RunOutcome> = (0..runs)
        .into_par_iter()
        .flat_map_iter(|run| {
            let row: Vec<RunOutcome> = strategies
                .iter()
                .map(|&kind| run_fleet_once(scenario, &grid, kind, fleet, seed, run, None))
                .collect();
            progress();
            row
        })
        .collect();
    let mut summaries = BTreeMap::new();
    for &kind in strategies {
        let mine: Vec<&RunOutcome> = outcomes
            .iter()
            .filter(|o| o.strategy == kind.name())
            .collect();
        summaries.insert(kind.name(), StrategySummary::of(&mine));
    }
    Ok(Comparison {
        scenario: scenario.name.clone(),
        runs,
        seed,
        drones: fleet.drones,
        flavour: scenario.uav.autopilot.name(),
        models_detections: scenario.models_detections(),
        strategies: summaries,
        order: strategies.iter().map(|k| k.name()).collect(),
        outcomes,
    })
}
