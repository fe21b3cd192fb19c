//! The fleet in the simulator: K missions with the daemon's allocation over the simulated
//! bus, and the faults a radio mesh has: a drone that dies, a partition that heals, lost
//! messages. The expectations are relative to one drone on the same worlds.

use sarpilot::fleet::FleetSettings;
use sarpilot::planner::StrategyKind;
use sarpilot::sim::pair::Pair;
use sarpilot::sim::{self, Comparison, FleetSim, Scenario, StrategySummary};

const RUNS: u64 = 80;

fn comparison(fleet: &FleetSim, kind: StrategyKind) -> Comparison {
    let s = Scenario::load("paper-table-1.1-v0.6").unwrap();
    sim::compare_fleet(&s, &[kind], fleet, RUNS, 3, &|| {}).unwrap()
}

fn summary(fleet: &FleetSim, kind: StrategyKind) -> StrategySummary {
    comparison(fleet, kind).strategies[kind.name()].clone()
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
fn four_drones_keep_apart_from_take_off_to_landing() {
    // All four take off from the same point: only the layers and the staggered take-off
    // keep them apart, in the climb as in the search; after the run's end they fly home at
    // their layers and land there one at a time.
    for kind in [StrategyKind::WeightBased, StrategyKind::MovingTarget] {
        let c = comparison(&FleetSim::of(4), kind);
        let four = &c.strategies[kind.name()];
        let h = four.min_horizontal_separation_m;
        let v = four.min_vertical_separation_m;
        let landing_s: Vec<f64> = c.outcomes.iter().filter_map(|o| o.landing_s).collect();
        eprintln!(
            "{kind:?}: closest horizontal {h:?} m (under 8 m vertically), least vertical {v:?} m (within 15 m); landings took up to {:.0} s",
            landing_s.iter().copied().fold(0.0, f64::max)
        );
        // Every drone of every run came down.
        let stuck: Vec<u64> = c
            .outcomes
            .iter()
            .filter(|o| !o.landed)
            .map(|o| o.run)
            .collect();
        assert!(stuck.is_empty(), "{kind:?}: runs {stuck:?} did not land");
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

#[test]
fn a_drone_whose_daemon_dies_is_flown_home_by_its_autopilot_at_its_own_layer() {
    // The lowest of four layers and the highest: the daemon sets the autopilot's return
    // altitude to the drone's layer at link-up, so the autopilot's own return (here its
    // offboard-loss failsafe, the daemon gone) flies home there, not at one return altitude
    // for all (15 m in the simulated autopilot, above the lowest layer's 9 m).
    let s = Scenario::load("paper-table-1.1-v0.6").unwrap();
    let grid = s.grid().unwrap();
    let dt = s.sim.dt_s;
    for layer in [0u16, 3] {
        let layer_m = s.uav.altitude_m + 10.0 * f64::from(layer);
        let mut pair = Pair::new(&s, &grid, StrategyKind::LawnMower);
        let mut settings = FleetSettings::new(layer + 1);
        settings.layer = layer;
        settings.layers = 4;
        settings.take_off_stagger_s = 0.0;
        pair.mission.join_fleet(settings);
        pair.start(0.0);
        assert_eq!(
            pair.vehicle
                .params
                .parameters
                .get("RTL_RETURN_ALT")
                .map(f64::from),
            Some(layer_m),
            "layer {layer}"
        );
        let view_every = ((sim::pair::VIEW_EVERY_S / dt).round() as u64).max(1);
        let mut step = 0u64;
        let advance = |pair: &mut Pair, step: &mut u64| {
            *step += 1;
            pair.step(dt, *step as f64 * dt, (*step).is_multiple_of(view_every));
        };
        // Patrolling for a minute, then the daemon is gone.
        while (step as f64 * dt) < 60.0 {
            advance(&mut pair, &mut step);
        }
        assert!(
            pair.mission.phase().is_searching(),
            "{}",
            pair.mission.phase()
        );
        pair.set_link(false, step as f64 * dt);
        let mut highest: f64 = 0.0;
        while pair.in_air() && (step as f64 * dt) < 900.0 {
            advance(&mut pair, &mut step);
            highest = highest.max(pair.altitude_m());
        }
        assert!(!pair.in_air(), "layer {layer}: not down by 900 s");
        assert!(
            pair.position()
                .distance(sarpilot::geo::Vec2::new(s.uav.start_m[0], s.uav.start_m[1]))
                < 2.0,
            "layer {layer}: landed at {:?}",
            pair.position()
        );
        assert!(
            (highest - layer_m).abs() < 1.0,
            "layer {layer}: flew home at up to {highest:.1} m, its layer is {layer_m} m"
        );
    }
}
