//! `sarpilot plan`: the plan for one observer report, as JSON, CSV or a summary.

use super::{parse_finite, parse_point};
use anyhow::{Result, bail};
use sarpilot::geo::Vec2;
use sarpilot::planner::{
    Grid, Plan, PlanError, StrategyKind, camera_footprint_m, lawn_mower_plan, weight_based_plan,
    weighted_lawn_mower_plan,
};
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct PlanArgs {
    /// Width of the search area (x, east), metres.
    #[arg(long, default_value = "20", value_parser = parse_finite)]
    width: f64,
    /// Height of the search area (y, north), metres.
    #[arg(long, default_value = "20", value_parser = parse_finite)]
    height: f64,
    /// Cell side, metres. Without it the camera footprint from --altitude and --fov.
    #[arg(long, value_parser = parse_finite)]
    cell: Option<f64>,
    /// Flight altitude for the camera footprint, metres.
    #[arg(long, default_value = "9", value_parser = parse_finite)]
    altitude: f64,
    /// Camera field of view for the footprint, degrees.
    #[arg(long, default_value = "45", value_parser = parse_finite)]
    fov: f64,
    /// Reported survivor position X,Y in metres from the area's south-west corner.
    #[arg(long, value_parser = parse_point, allow_hyphen_values = true)]
    survivor: Vec2,
    /// Reported survivor heading, degrees (0 = north, clockwise).
    #[arg(long, value_parser = parse_finite, allow_hyphen_values = true)]
    heading: f64,
    #[arg(long, value_parser = super::strategy_parser(), default_value = "weight-based")]
    strategy: StrategyKind,
    /// Where the drone is, X,Y metres (the lawn-mower starts at the nearest corner).
    #[arg(long, default_value = "0,0", value_parser = parse_point, allow_hyphen_values = true)]
    start: Vec2,
    #[arg(long, value_enum, default_value = "summary")]
    format: Format,
    /// Draw the weight map and visiting order to a .png or .svg file.
    #[arg(long)]
    plot: Option<PathBuf>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Format {
    Json,
    Csv,
    Summary,
}

#[derive(Serialize)]
struct WeightsJson {
    w1: u64,
    w2: u64,
    w3: u64,
    w4: u64,
    w5: u64,
}

#[derive(Serialize)]
struct PlanJson<'a> {
    strategy: &'a str,
    n: u64,
    weights: WeightsJson,
    path_length_m: f64,
    waypoints: &'a [sarpilot::planner::Waypoint],
}

pub fn run(args: &PlanArgs) -> Result<()> {
    let cell = match args.cell {
        Some(cell) => cell,
        None => camera_footprint_m(args.altitude, args.fov).map_err(name_flag)?,
    };
    let grid = Grid::new(Vec2::ZERO, args.width, args.height, cell).map_err(name_flag)?;
    let started = Instant::now();
    let plan = match args.strategy {
        StrategyKind::WeightBased => weight_based_plan(&grid, args.survivor, args.heading),
        StrategyKind::LawnMower => lawn_mower_plan(&grid, args.start, args.survivor, args.heading),
        StrategyKind::WeightedLawnMower => {
            weighted_lawn_mower_plan(&grid, args.start, args.survivor, args.heading)
        }
        StrategyKind::ProbabilityBased
        | StrategyKind::MovingTarget
        | StrategyKind::MovingTargetPatrol
        | StrategyKind::MovingTargetCoverage => bail!(
            "--strategy {} decides in flight from what it has seen; try it with `sarpilot sim`",
            args.strategy.name()
        ),
    }
    .map_err(name_flag)?;
    let planning_time = started.elapsed();

    match write_plan(
        &mut std::io::stdout().lock(),
        &grid,
        &plan,
        args,
        planning_time,
    ) {
        // A closed pipe (`| head`) is the reader's choice, not a failure.
        Err(e) if is_broken_pipe(&e) => {}
        other => other?,
    }
    if let Some(path) = &args.plot {
        plot(path, &grid, &plan)?;
    }
    Ok(())
}

/// Names the command-line flag a planner error is about.
fn name_flag(error: PlanError) -> anyhow::Error {
    let flag = match &error {
        PlanError::Invalid { name, .. } => name,
        PlanError::OutsideArea { .. } => "survivor",
        PlanError::TooLarge { .. } | PlanError::WeightOverflow { .. } => "cell",
        PlanError::Area(_) => "width",
    };
    anyhow::anyhow!("--{flag}: {error}")
}

fn is_broken_pipe(error: &anyhow::Error) -> bool {
    error.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
            || cause
                .downcast_ref::<serde_json::Error>()
                .is_some_and(|e| e.io_error_kind() == Some(std::io::ErrorKind::BrokenPipe))
            || cause.downcast_ref::<csv::Error>().is_some_and(|e| {
                matches!(e.kind(), csv::ErrorKind::Io(io) if io.kind() == std::io::ErrorKind::BrokenPipe)
            })
    })
}

fn write_plan(
    out: &mut impl Write,
    grid: &Grid,
    plan: &Plan,
    args: &PlanArgs,
    planning_time: std::time::Duration,
) -> Result<()> {
    match args.format {
        Format::Json => {
            let w = plan.weights;
            let json = PlanJson {
                strategy: plan.strategy,
                n: plan.n,
                weights: WeightsJson {
                    w1: w.w1,
                    w2: w.w2,
                    w3: w.w3,
                    w4: w.w4,
                    w5: w.w5,
                },
                path_length_m: plan.path_length_m(),
                waypoints: &plan.waypoints,
            };
            serde_json::to_writer(&mut *out, &json)?;
            writeln!(out)?;
        }
        Format::Csv => {
            let mut writer = csv::Writer::from_writer(&mut *out);
            for waypoint in &plan.waypoints {
                writer.serialize(waypoint)?;
            }
            writer.flush()?;
        }
        Format::Summary => write_summary(out, grid, plan, args, planning_time)?,
    }
    Ok(())
}

fn write_summary(
    out: &mut impl Write,
    grid: &Grid,
    plan: &Plan,
    args: &PlanArgs,
    planning_time: std::time::Duration,
) -> Result<()> {
    let w = plan.weights;
    writeln!(out, "strategy      {}", plan.strategy)?;
    writeln!(
        out,
        "area          {} m x {} m, {} x {} cells of {:.2} m",
        grid.width_m(),
        grid.height_m(),
        grid.cols(),
        grid.rows(),
        grid.cell_m()
    )?;
    writeln!(out, "waypoints     {}", plan.waypoints.len())?;
    if let Some(first) = plan.waypoints.first() {
        writeln!(
            out,
            "first         cell ({}, {}) at ({:.2}, {:.2}) m, {:.1} m from the start",
            first.col,
            first.row,
            first.x,
            first.y,
            first.position().distance(args.start)
        )?;
    }
    writeln!(out, "N             {}", plan.n)?;
    writeln!(
        out,
        "weights       W1 {}  W2 {}  W3 {}  W4 {}  W5 {}",
        w.w1, w.w2, w.w3, w.w4, w.w5
    )?;
    writeln!(out, "path length   {:.1} m", plan.path_length_m())?;
    writeln!(
        out,
        "planning time {:.3} ms",
        planning_time.as_secs_f64() * 1e3
    )?;
    Ok(())
}

#[cfg(feature = "plot")]
fn plot(path: &std::path::Path, grid: &Grid, plan: &Plan) -> Result<()> {
    use anyhow::Context;
    sarpilot::plot::plot_plan(path, grid, plan)
        .with_context(|| format!("--plot {}", path.display()))
}

#[cfg(not(feature = "plot"))]
fn plot(path: &std::path::Path, _: &Grid, _: &Plan) -> Result<()> {
    bail!(
        "--plot {}: this build has no plotting (feature `plot`)",
        path.display()
    )
}
