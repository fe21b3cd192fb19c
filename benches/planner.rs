//! Planning time of the weight-based and lawn-mower plans, 20x20 to 2000x2000 cells.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use sarpilot::geo::Vec2;
use sarpilot::planner::{Grid, lawn_mower_plan, weight_based_plan};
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

criterion_group!(benches, planning);
criterion_main!(benches);
