//! The simulator end to end, flown by the mission over the simulated autopilot: determinism,
//! the cut-off, take-off first, and the paper's headline result.

use sarpilot::planner::StrategyKind;
use sarpilot::sim::{self, Recording, Scenario, run_once};

fn scenario(name: &str) -> Scenario {
    Scenario::load(name).unwrap()
}

#[test]
fn same_seed_same_numbers() {
    let s = scenario("paper-table-1.1-v2.0");
    let strategies = StrategyKind::ALL;
    let a = sim::compare(&s, &strategies, 40, 7, &|| {}).unwrap();
    let b = sim::compare(&s, &strategies, 40, 7, &|| {}).unwrap();
    // Everything but the wall-clock decision time, which is a measurement of this machine.
    let results = |c: &sim::Comparison| serde_json::to_value(&c.outcomes).unwrap();
    assert_eq!(results(&a), results(&b));
    let c = sim::compare(&s, &strategies, 40, 8, &|| {}).unwrap();
    assert_ne!(results(&a), results(&c), "another seed gives other worlds");
}

#[test]
fn flight_time_cuts_the_run_off() {
    let mut s = scenario("paper-table-1.1-v0.6");
    s.uav.flight_time_s = 20.0;
    s.survivor.start_m = Some([590.0, 10.0]);
    s.observers.count = 0;
    let grid = s.grid().unwrap();
    let outcome = run_once(&s, &grid, StrategyKind::WeightBased, 1, 0, None);
    assert!(!outcome.found);
    assert!(outcome.time_to_find_s.is_none());
    // At most 20 s at 12 m/s.
    assert!(
        outcome.distance_flown_m <= 240.0 + 1e-9,
        "{}",
        outcome.distance_flown_m
    );
}

#[test]
fn a_survivor_under_the_take_off_point_is_found_once_the_search_flies() {
    let mut s = scenario("paper-table-1.1-v0.6");
    s.survivor.start_m = Some([5.0, 595.0]);
    s.survivor.speed_mps = 0.0;
    let grid = s.grid().unwrap();
    let outcome = run_once(&s, &grid, StrategyKind::LawnMower, 1, 0, None);
    assert!(outcome.found);
    // The autopilot's start-up (PX4: 2 s to a GPS fix, its pre-arm checks passing after
    // that), the climb at 3 m/s to 90 % of the search altitude (where the host hands over),
    // the 1.2 s OFFBOARD pre-stream: the patrol starts over the survivor.
    let prearm_s =
        sarpilot::sitl::VehicleParams::new(sarpilot::sitl::Autopilot::Px4).prearm_delay_s;
    let take_off_s = 2.0 + prearm_s + 0.9 * s.uav.altitude_m / 3.0 + 1.2;
    let found = outcome.time_to_find_s.unwrap();
    assert!(
        found >= take_off_s - 0.5 && found <= take_off_s + 2.0,
        "found at {found} s, take-off {take_off_s} s"
    );
}

#[test]
fn the_trace_tells_report_switch_and_find() {
    let s = scenario("paper-ros-20x20-v0.6");
    let grid = s.grid().unwrap();
    let mut recording = Recording::default();
    let outcome = run_once(
        &s,
        &grid,
        StrategyKind::WeightBased,
        1,
        3,
        Some(&mut recording),
    );
    assert!(outcome.found);
    let text: Vec<&str> = recording.events.iter().map(|e| e.what.as_str()).collect();
    assert!(
        text.iter().any(|t| t.starts_with("report from observer 0")),
        "{text:?}"
    );
    for line in [
        "report accepted, replanning",
        "phase taking-off -> ",
        "phase dash -> search",
        "phase search -> found",
    ] {
        assert!(text.iter().any(|t| t.starts_with(line)), "{line}: {text:?}");
    }
    assert!(
        text.last().unwrap().starts_with("found the survivor"),
        "{text:?}"
    );
    assert!(!recording.uav_track.is_empty());
}

#[test]
fn weight_based_beats_lawn_mower_on_the_ros_20x20_setup() {
    let s = scenario("paper-ros-20x20-v0.6");
    let c = sim::compare(
        &s,
        &[StrategyKind::LawnMower, StrategyKind::WeightBased],
        200,
        1,
        &|| {},
    )
    .unwrap();
    let lawn = &c.strategies["lawn-mower"];
    let weight = &c.strategies["weight-based"];
    let (l, w) = (
        lawn.median_time_to_find_s.unwrap(),
        weight.median_time_to_find_s.unwrap(),
    );
    assert!(w * 2.0 < l, "weight-based median {w} s vs lawn-mower {l} s");
    assert!(weight.success_rate >= lawn.success_rate);
}

#[test]
fn lower_detection_probability_finds_later() {
    let mut s = scenario("paper-ros-20x20-v0.3");
    let base = sim::compare(&s, &[StrategyKind::WeightBased], 100, 2, &|| {}).unwrap();
    s.uav.detection_probability = 0.3;
    let poor = sim::compare(&s, &[StrategyKind::WeightBased], 100, 2, &|| {}).unwrap();
    let median = |c: &sim::Comparison| c.strategies["weight-based"].mean_time_to_find_s.unwrap();
    assert!(
        median(&poor) > median(&base),
        "{} vs {}",
        median(&poor),
        median(&base)
    );
}
