//! Planning time of the weight-based and lawn-mower plans, 20x20 to 2000x2000 cells, and of
//! a polygon area's masked grid and router.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use sarpilot::geo::Vec2;
use sarpilot::planner::{
    Context, Grid, ObserverPost, Sighting, StrategyKind, lawn_mower_plan, weight_based_plan,
};
use sarpilot_core::area::{Area, Zone};
use std::hint::black_box;
use std::time::Duration;

fn planning(c: &mut Criterion) {
    let mut group = c.benchmark_group("plan");
    group.warm_up_time(Duration::from_millis(500));
    group.measurement_time(Duration::from_secs(3));
    for side in [20u32, 200, 600, 2000] {
        let grid = Grid::new(Vec2::ZERO, f64::from(side), f64::from(side), 1.0).unwrap();
        // Off-centre survivor, so the rings are clipped unevenly, as in the field.
        let survivor = Vec2::new(f64::from(side) * 0.3, f64::from(side) * 0.6);
        group.throughput(Throughput::Elements(grid.cell_count() as u64));
        if side >= 2000 {
            group.sample_size(10);
        }
        group.bench_with_input(BenchmarkId::new("weight-based", side), &grid, |b, grid| {
            b.iter(|| weight_based_plan(black_box(grid), black_box(survivor), 37.0).unwrap())
        });
        group.bench_with_input(BenchmarkId::new("lawn-mower", side), &grid, |b, grid| {
            b.iter(|| lawn_mower_plan(black_box(grid), Vec2::ZERO, survivor, 37.0).unwrap())
        });
    }
    group.finish();
}

/// One moving-target decision on the Table 1.1 area (600 m, 18 m cells), the survivor
/// reported 3 minutes ago: the cost of `next_target` and of one empty look. (The route-based
/// strategies decide by popping a precomputed plan; their cost is the plan benchmark above.)
fn decisions(c: &mut Criterion) {
    let mut group = c.benchmark_group("decision");
    group.warm_up_time(Duration::from_millis(500));
    group.measurement_time(Duration::from_secs(3));
    let grid = Grid::new(Vec2::ZERO, 600.0, 600.0, 18.0).unwrap();
    let sighting = Sighting {
        position: Vec2::new(420.0, 250.0),
        heading_deg: 130.0,
        time_s: 0.0,
        speed_mps: None,
        position_sigma_m: None,
        heading_sigma_deg: None,
    };
    let ctx = Context {
        now_s: 180.0,
        uav: Vec2::new(0.0, 600.0),
        cruise_speed_mps: 12.0,
    };
    for kind in [
        StrategyKind::WeightBased,
        StrategyKind::ProbabilityBased,
        StrategyKind::MovingTarget,
    ] {
        let mut strategy = kind.build(grid.clone(), &[]);
        strategy.on_sighting(&sighting, &ctx).unwrap();
        group.bench_function(BenchmarkId::new("next-target", kind.name()), |b| {
            b.iter(|| black_box(strategy.next_target(black_box(&ctx))))
        });
        group.bench_function(BenchmarkId::new("look", kind.name()), |b| {
            b.iter(|| strategy.on_looked(black_box(Vec2::new(400.0, 260.0)), &ctx))
        });
    }
    // Before any report: moving-target-patrol's belief patrol, 30 observers of Table 1.1.
    let observers: Vec<ObserverPost> = (0..30u32)
        .map(|i| ObserverPost {
            position: Vec2::new(
                f64::from((i * 211 + 37) % 600),
                f64::from((i * 127 + 91) % 600),
            ),
            radius_m: 30.0,
        })
        .collect();
    for kind in [
        StrategyKind::MovingTargetPatrol,
        StrategyKind::MovingTargetCoverage,
    ] {
        let mut patrol = kind.build(grid.clone(), &observers);
        let mut now = 60.0;
        group.bench_function(BenchmarkId::new("patrol", kind.name()), |b| {
            b.iter(|| {
                // A new decision each time, 2 s of mission time on (the silence is counted
                // every 2 s), after the look a patrol point brings.
                now += 2.0;
                let ctx = Context { now_s: now, ..ctx };
                let target = black_box(patrol.next_target(black_box(&ctx)));
                if let Some(point) = target {
                    patrol.on_looked(point, &Context { uav: point, ..ctx });
                }
                target
            })
        });
    }
    group.finish();
}

/// A concave 30-vertex polygon of 1 km2 (a star of alternating 650 m and 493 m spokes) with
/// 10 no-fly zones (6 circles, 4 squares), at 18 m cells and a 10 m margin.
fn bench_area() -> Area {
    let spokes = 30;
    let inclusion: Vec<Vec2> = (0..spokes)
        .map(|k| {
            let radius = if k % 2 == 0 { 650.0 } else { 493.0 };
            Vec2::from_bearing_deg(f64::from(k) * 360.0 / f64::from(spokes)) * radius
        })
        .collect();
    let mut zones: Vec<Zone> = (0..6)
        .map(|k| Zone::Circle {
            centre: Vec2::from_bearing_deg(f64::from(k) * 60.0) * 280.0,
            radius_m: 25.0 + 5.0 * f64::from(k),
        })
        .collect();
    for k in 0..4 {
        let c = Vec2::from_bearing_deg(30.0 + f64::from(k) * 90.0) * 150.0;
        zones.push(Zone::Polygon(vec![
            c + Vec2::new(-30.0, -30.0),
            c + Vec2::new(30.0, -30.0),
            c + Vec2::new(30.0, 30.0),
            c + Vec2::new(-30.0, 30.0),
        ]));
    }
    Area::new(inclusion, zones, None).unwrap()
}

fn area(c: &mut Criterion) {
    let mut group = c.benchmark_group("area");
    group.warm_up_time(Duration::from_millis(500));
    group.measurement_time(Duration::from_secs(3));
    let area = bench_area();
    group.bench_function("grid", |b| {
        b.iter(|| black_box(&area).grid(18.0, 10.0).unwrap())
    });
    group.bench_function("router", |b| b.iter(|| black_box(&area).router(10.0)));
    group.bench_function("grid-and-router", |b| {
        b.iter(|| {
            let area = black_box(&area);
            (area.grid(18.0, 10.0).unwrap(), area.router(10.0))
        })
    });
    // One leg across the north of the area, bent around the circle there.
    let router = area.router(10.0);
    let (from, to) = (Vec2::new(-200.0, 280.0), Vec2::new(200.0, 280.0));
    assert!(router.route(from, to).is_some_and(|path| path.len() > 1));
    group.bench_function("route", |b| {
        b.iter(|| router.route(black_box(from), black_box(to)))
    });
    group.finish();
}

criterion_group!(benches, planning, decisions, area);
criterion_main!(benches);
