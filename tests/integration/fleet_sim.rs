//! The fleet in the simulator: K missions with the daemon's allocation over the simulated
//! bus, and the faults a radio mesh has: a drone that dies, a partition that heals, lost
//! messages. The expectations are relative to one drone on the same worlds.

use sarpilot::planner::StrategyKind;
use sarpilot::sim::{self, FleetSim, Scenario, StrategySummary};

const RUNS: u64 = 80;

fn summary(fleet: &FleetSim, kind: StrategyKind) -> StrategySummary {
    let s = Scenario::load("paper-table-1.1-v0.6").unwrap();
    let c = sim::compare_fleet(&s, &[kind], fleet, RUNS, 3, &|| {}).unwrap();
    c.strategies[kind.name()].clone()
}

#[test]
fn two_drones_find_more_and_sooner_and_rarely_look_twice() {
    for kind in [StrategyKind::WeightBased, StrategyKind::MovingTarget] {
        let one = summary(&FleetSim::alone(), kind);
        let two = summary(&FleetSim::of(2), kind);
        assert!(
            two.found >= one.found,
            "{kind:?}: {} < {}",
            two.found,
            one.found
        );
        assert!(
            two.median_time_to_find_s < one.median_time_to_find_s,
            "{kind:?}"
        );
        assert!(
            two.repeat_look_share < 0.01,
            "{kind:?}: {}",
            two.repeat_look_share
        );
        assert_eq!(one.repeat_look_share, 0.0);
    }
}

#[test]
fn a_drone_that_dies_leaves_its_share_to_the_other() {
    let one = summary(&FleetSim::alone(), StrategyKind::WeightBased);
    // Drone 2 stops dead a minute in, mid-patrol or mid-search.
    let mut fleet = FleetSim::of(2);
    fleet.failures = vec![(1, 60.0)];
    let lost = summary(&fleet, StrategyKind::WeightBased);
    // Once drone 2 is silent its blocks and wedges are drone 1's: the two do about as well
    // as drone 1 alone would (the cells drone 1 had skipped as drone 2's come back to it by
    // the take-over, which the fleet state's own tests check cell by cell).
    assert!(
        lost.found + 3 >= one.found,
        "{} found with a dead drone, {} alone",
        lost.found,
        one.found
    );
}

#[test]
fn a_partition_heals_and_lost_messages_cost_little() {
    let one = summary(&FleetSim::alone(), StrategyKind::WeightBased);
    // Cut in two for the first five minutes, when most reports come.
    let mut fleet = FleetSim::of(4);
    fleet.bus.partitions = vec![(0.0, 300.0)];
    let cut = summary(&fleet, StrategyKind::WeightBased);
    assert!(cut.found >= one.found, "{} < {}", cut.found, one.found);
    let mut fleet = FleetSim::of(4);
    fleet.bus.loss = 0.3;
    let lossy = summary(&fleet, StrategyKind::WeightBased);
    assert!(lossy.found >= one.found, "{} < {}", lossy.found, one.found);
    assert!(
        lossy.repeat_look_share < 0.05,
        "{}",
        lossy.repeat_look_share
    );
}

#[test]
fn four_drones_keep_apart_from_take_off_on() {
    // All four take off from the same point: only the layers and the staggered take-off
    // keep them apart, in the climb as in the search.
    for kind in [StrategyKind::WeightBased, StrategyKind::MovingTarget] {
        let four = summary(&FleetSim::of(4), kind);
        let h = four.min_horizontal_separation_m;
        let v = four.min_vertical_separation_m;
        eprintln!(
            "{kind:?}: closest horizontal {h:?} m (under 8 m vertically), least vertical {v:?} m (within 15 m)"
        );
        assert!(
            h.is_none_or(|h| h >= sim::HORIZONTAL_SEPARATION_M),
            "{kind:?}: {h:?}"
        );
        assert!(
            v.is_none_or(|v| v >= sim::VERTICAL_SEPARATION_M),
            "{kind:?}: {v:?}"
        );
        // They did come near each other (the shared launch point): the figure means something.
        assert!(v.is_some(), "{kind:?}");
    }
}
