//! `sarpilot sim`: Monte-Carlo comparison of strategies on a scenario.

use anyhow::{Context as _, Result};
use indicatif::{ProgressBar, ProgressStyle};
use sarpilot::planner::StrategyKind;
use sarpilot::sim::{self, Comparison, Recording, Scenario, StrategySummary};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct SimArgs {
    /// A built-in scenario name or a scenario .toml file.
    #[arg(long, default_value = "paper-table-1.1-v0.6")]
    scenario: String,
    /// Strategies to compare, comma separated.
    #[arg(
        long,
        value_parser = super::strategy_parser(),
        value_delimiter = ',',
        default_value = "lawn-mower,weight-based,weighted-lawn-mower,probability-based,moving-target,moving-target-patrol,moving-target-coverage"
    )]
    strategies: Vec<StrategyKind>,
    #[arg(long, default_value_t = 1000)]
    runs: u64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long, value_enum, default_value = "table")]
    format: Format,
    /// Write runs.csv and plots (CDFs, trajectories of one run) into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the timeline of one run (see --run) instead of the comparison.
    #[arg(long)]
    trace: bool,
    /// The run whose timeline --trace prints and whose trajectories --out draws.
    #[arg(long, default_value_t = 0)]
    run: u64,
    /// Drones searching together, each a mission with the fleet's allocation, over a
    /// simulated fleet bus; several (`1,2,4`) compare fleet sizes.
    #[arg(
        long,
        default_value = "1",
        value_delimiter = ',',
        value_parser = clap::value_parser!(u16).range(1..=64)
    )]
    drones: Vec<u16>,
    /// The fleet bus's delay from send to delivery, seconds.
    #[arg(long, default_value_t = 0.2)]
    bus_delay: f64,
    /// The chance the fleet bus loses a message to one drone.
    #[arg(long, default_value_t = 0.0)]
    bus_loss: f64,
    /// The autopilot the simulated vehicle plays, with its own take-off and hand-over
    /// (ArduPilot: GUIDED, arm, take-off; PX4: arm, take-off, OFFBOARD after a pre-stream);
    /// the scenario's `uav.autopilot` (px4) when not given.
    #[arg(long, value_parser = super::autopilot_parser())]
    flavour: Option<sarpilot::sitl::Autopilot>,
    /// List the built-in scenarios and exit.
    #[arg(long)]
    list: bool,
}

impl SimArgs {
    fn fleet(&self, drones: u16) -> Result<sim::FleetSim> {
        if !(self.bus_delay.is_finite() && self.bus_delay >= 0.0) {
            anyhow::bail!("--bus-delay must be a number of seconds, 0 or more");
        }
        if !(0.0..=1.0).contains(&self.bus_loss) {
            anyhow::bail!("--bus-loss must be between 0 and 1");
        }
        let mut fleet = sim::FleetSim::of(usize::from(drones));
        fleet.bus.delay_s = self.bus_delay;
        fleet.bus.loss = self.bus_loss;
        Ok(fleet)
    }
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Format {
    Table,
    Json,
    Csv,
}

pub fn run(args: &SimArgs) -> Result<()> {
    if args.list {
        for (name, text) in sim::BUILT_IN {
            let scenario = Scenario::parse(text)?;
            println!("{name:24} {}", scenario.description);
        }
        return Ok(());
    }
    let mut scenario =
        Scenario::load(&args.scenario).with_context(|| format!("--scenario {}", args.scenario))?;
    if let Some(flavour) = args.flavour {
        scenario.uav.autopilot = flavour;
    }
    let grid = scenario.grid()?;
    let fleet = args.fleet(args.drones.first().copied().unwrap_or(1))?;
    if args.drones.len() > 1 {
        return compare_fleet_sizes(args, &scenario);
    }
    if args.trace {
        for &kind in &args.strategies {
            let mut recording = Recording::default();
            let outcome = sim::run_fleet_once(
                &scenario,
                &grid,
                kind,
                &fleet,
                args.seed,
                args.run,
                Some(&mut recording),
            );
            println!(
                "== {} run {} of {} (seed {}, {})",
                kind.name(),
                args.run,
                scenario.name,
                args.seed,
                scenario.uav.autopilot.name()
            );
            for event in &recording.events {
                println!("{:8.1} s  {}", event.time_s, event.what);
            }
            println!(
                "result: {}, {:.0} m flown, {} waypoints after the report\n",
                outcome
                    .time_to_find_s
                    .map_or("not found".to_string(), |t| format!("found after {t:.1} s")),
                outcome.distance_flown_m,
                outcome.iterations
            );
        }
        return Ok(());
    }

    let comparison = compare_with_progress(args, &scenario, &fleet, scenario.name.clone())?;

    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    match args.format {
        Format::Table => write_table(&mut out, &comparison)?,
        Format::Json => {
            serde_json::to_writer_pretty(&mut out, &comparison)?;
            writeln!(out)?;
        }
        Format::Csv => write_runs_csv(&mut out, &comparison)?,
    }
    if let Some(dir) = &args.out {
        write_out_dir(dir, &scenario, &comparison, args)?;
    }
    check_inside(&comparison)
}

/// A polygon's runs: no strategy may set a target outside the area or in a no-fly zone.
fn check_inside(c: &Comparison) -> Result<()> {
    for (name, s) in &c.strategies {
        if s.targets_outside > 0 {
            anyhow::bail!(
                "{name} set {} targets outside the area or in a no-fly zone",
                s.targets_outside
            );
        }
    }
    Ok(())
}

/// The Monte-Carlo comparison of `args.strategies` flown by `fleet`, with a progress bar.
fn compare_with_progress(
    args: &SimArgs,
    scenario: &Scenario,
    fleet: &sim::FleetSim,
    message: String,
) -> Result<Comparison> {
    let bar = ProgressBar::new(args.runs);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} runs, {eta} left")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message(message);
    let comparison = sim::compare_fleet(
        scenario,
        &args.strategies,
        fleet,
        args.runs,
        args.seed,
        &|| bar.inc(1),
    )?;
    bar.finish_and_clear();
    Ok(comparison)
}

/// `--drones 1,2,4`: the same worlds flown by each fleet size, a table for each, and with
/// `--out` the time to find after the report per strategy and fleet size.
fn compare_fleet_sizes(args: &SimArgs, scenario: &Scenario) -> Result<()> {
    let mut comparisons = Vec::new();
    for &drones in &args.drones {
        let fleet = args.fleet(drones)?;
        let message = format!("{} x{drones}", scenario.name);
        comparisons.push(compare_with_progress(args, scenario, &fleet, message)?);
    }
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    match args.format {
        Format::Table => {
            for c in &comparisons {
                write_table(&mut out, c)?;
                writeln!(out)?;
            }
        }
        Format::Json => {
            serde_json::to_writer_pretty(&mut out, &comparisons)?;
            writeln!(out)?;
        }
        Format::Csv => {
            let mut writer = csv::Writer::from_writer(&mut out);
            for outcome in comparisons.iter().flat_map(|c| &c.outcomes) {
                writer.serialize(outcome)?;
            }
            writer.flush()?;
        }
    }
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("--out {}", dir.display()))?;
        let path = dir.join("summary.json");
        std::fs::write(&path, serde_json::to_string_pretty(&comparisons)?)
            .with_context(|| format!("writing {}", path.display()))?;
        fleet_plot(dir, scenario, &comparisons)?;
    }
    comparisons.iter().try_for_each(check_inside)
}

#[cfg(feature = "plot")]
fn fleet_plot(dir: &Path, scenario: &Scenario, comparisons: &[Comparison]) -> Result<()> {
    let series: Vec<(String, Vec<f64>, usize)> = comparisons
        .iter()
        .flat_map(|c| {
            c.order.iter().map(move |name| {
                let mine = c
                    .outcomes
                    .iter()
                    .filter(|o| o.strategy == *name && o.first_report_s.is_some());
                let times = mine.clone().filter_map(|o| o.time_after_report_s).collect();
                (
                    format!("{name}, {} drone(s)", c.drones),
                    times,
                    mine.count(),
                )
            })
        })
        .collect();
    for ext in ["png", "svg"] {
        sarpilot::plot::plot_cdf(
            &dir.join(format!("fleet-cdf-time-after-report.{ext}")),
            &format!(
                "{}: time to find after the first report, by fleet size",
                scenario.name
            ),
            "time from the first report (s)",
            &series,
        )?;
    }
    Ok(())
}

#[cfg(not(feature = "plot"))]
fn fleet_plot(_: &Path, _: &Scenario, _: &[Comparison]) -> Result<()> {
    Ok(())
}

fn seconds(v: Option<f64>) -> String {
    v.map_or("-".to_string(), |v| format!("{v:.0}"))
}

fn write_table(out: &mut impl Write, c: &Comparison) -> Result<()> {
    writeln!(
        out,
        "scenario {}: {} runs, seed {}, {} drone(s), autopilot {}",
        c.scenario, c.runs, c.seed, c.drones, c.flavour
    )?;
    writeln!(
        out,
        "{:20} {:>16} {:>8} {:>6} {:>6} {:>10} {:>10} {:>10} {:>8} {:>7} {:>9} {:>9}",
        "strategy",
        "found (95% CI)",
        "reported",
        "med s",
        "p90 s",
        "med aft s",
        "p90 aft s",
        "med dist m",
        "med iter",
        "again %",
        "handle us",
        "max ms"
    )?;
    for name in &c.order {
        let Some(s) = c.strategies.get(name) else {
            continue;
        };
        writeln!(out, "{}", table_row(name, s))?;
    }
    if c.models_detections {
        write_detections(out, c)?;
    }
    if c.drones > 1 {
        for name in &c.order {
            let Some(s) = c.strategies.get(name) else {
                continue;
            };
            let metres = |m: Option<f64>| m.map_or("never".to_string(), |m| format!("{m:.1} m"));
            let runs: Vec<_> = c.outcomes.iter().filter(|o| o.strategy == *name).collect();
            let landed = runs.iter().filter(|o| o.landed).count();
            writeln!(
                out,
                "{name}: separation, two drones in the air from take-off to landing: closest {} horizontally while under {} m apart vertically; least {} vertically while under {} m apart horizontally; every drone landed after the run in {landed} of {} runs",
                metres(s.min_horizontal_separation_m),
                sarpilot::sim::VERTICAL_SEPARATION_M,
                metres(s.min_vertical_separation_m),
                sarpilot::sim::HORIZONTAL_SEPARATION_M,
                runs.len(),
            )?;
        }
    }
    writeln!(
        out,
        "times: Kaplan-Meier over all runs (after: over the runs with a report), a run not found counting as not found within the flight; - = not reached. dist (all drones), iter: found runs. again: looks at a cell looked at since the latest report within the staleness window. handle: one Mission::handle call, mean and max"
    )?;
    Ok(())
}

/// The detection loop's figures: every survivor found, and what the false alarms cost.
fn write_detections(out: &mut impl Write, c: &Comparison) -> Result<()> {
    writeln!(
        out,
        "{:20} {:>10} {:>16} {:>9} {:>9} {:>8} {:>11} {:>12} {:>8}",
        "strategy",
        "survivors",
        "all found (CI)",
        "med all s",
        "p90 all s",
        "found/run",
        "false/flight",
        "lost s/flight",
        "unanswered",
    )?;
    for name in &c.order {
        let Some(s) = c.strategies.get(name) else {
            continue;
        };
        writeln!(
            out,
            "{:20} {:>10} {:>5.1}% {:>4.1}-{:<4.1} {:>9} {:>9} {:>8.2} {:>11.2} {:>12.1} {:>8.2}",
            name,
            s.survivors,
            s.all_found_rate * 100.0,
            s.all_found_rate_ci95[0] * 100.0,
            s.all_found_rate_ci95[1] * 100.0,
            seconds(s.median_all_found_s),
            seconds(s.p90_all_found_s),
            s.mean_survivors_found,
            s.mean_false_alarms,
            s.mean_false_alarm_time_s,
            s.mean_unconfirmed,
        )?;
        if s.false_finds > 0 {
            writeln!(
                out,
                "{name}: {} false alarm(s) taken for survivors (on_unconfirmed = found)",
                s.false_finds
            )?;
        }
    }
    writeln!(
        out,
        "found (above): the first survivor, once the operator confirms. all found: every survivor within the flight (Kaplan-Meier). false: detours for false alarms; lost: from each detection to searching again"
    )?;
    Ok(())
}

fn table_row(name: &str, s: &StrategySummary) -> String {
    format!(
        "{:20} {:>5.1}% {:>4.1}-{:<4.1} {:>7.1}% {:>6} {:>6} {:>10} {:>10} {:>10} {:>8} {:>7.2} {:>9.1} {:>9.2}",
        name,
        s.success_rate * 100.0,
        s.success_rate_ci95[0] * 100.0,
        s.success_rate_ci95[1] * 100.0,
        s.reported_share * 100.0,
        seconds(s.median_time_to_find_s),
        seconds(s.p90_time_to_find_s),
        seconds(s.median_time_after_report_s),
        seconds(s.p90_time_after_report_s),
        seconds(s.median_distance_flown_m),
        seconds(s.median_iterations),
        s.repeat_look_share * 100.0,
        s.mean_decision_time_us,
        s.max_decision_time_us / 1e3,
    )
}

fn write_runs_csv(out: &mut impl Write, c: &Comparison) -> Result<()> {
    let mut writer = csv::Writer::from_writer(out);
    for outcome in &c.outcomes {
        writer.serialize(outcome)?;
    }
    writer.flush()?;
    Ok(())
}

fn write_out_dir(dir: &Path, scenario: &Scenario, c: &Comparison, args: &SimArgs) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("--out {}", dir.display()))?;
    let path = dir.join("runs.csv");
    let file =
        std::fs::File::create(&path).with_context(|| format!("writing {}", path.display()))?;
    write_runs_csv(&mut std::io::BufWriter::new(file), c)?;
    let path = dir.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(c)?)
        .with_context(|| format!("writing {}", path.display()))?;
    plots(dir, scenario, c, args)
}

#[cfg(feature = "plot")]
fn plots(dir: &Path, scenario: &Scenario, c: &Comparison, args: &SimArgs) -> Result<()> {
    use plotters::style::{BLUE, RED};
    use sarpilot::plot::{Track, plot_cdf, plot_tracks};
    let series = |after: bool| -> Vec<(String, Vec<f64>, usize)> {
        c.order
            .iter()
            .map(|name| {
                let mine = c.outcomes.iter().filter(|o| o.strategy == *name);
                let times = mine
                    .clone()
                    .filter_map(|o| {
                        if after {
                            o.time_after_report_s
                        } else {
                            o.time_to_find_s
                        }
                    })
                    .collect();
                (name.to_string(), times, mine.count())
            })
            .collect()
    };
    plot_cdf(
        &dir.join("cdf-time-to-find.png"),
        &format!("{}: time to find, {} runs", c.scenario, c.runs),
        "time from take-off (s)",
        &series(false),
    )?;
    plot_cdf(
        &dir.join("cdf-time-after-report.png"),
        &format!("{}: time to find after the first report", c.scenario),
        "time from the first report (s)",
        &series(true),
    )?;
    let grid = scenario.grid()?;
    for &kind in &args.strategies {
        let mut rec = Recording::default();
        let outcome = sim::run_once(scenario, &grid, kind, args.seed, args.run, Some(&mut rec));
        let mut markers: Vec<(&str, sarpilot::geo::Vec2)> =
            rec.observers.iter().map(|p| ("obs", *p)).collect();
        if let Some(end) = rec.survivor_track.last() {
            markers.push((if outcome.found { "found" } else { "survivor" }, *end));
        }
        plot_tracks(
            &dir.join(format!("trajectory-{}.png", kind.name())),
            &format!(
                "{} run {}: {}",
                kind.name(),
                args.run,
                outcome
                    .time_to_find_s
                    .map_or("not found".into(), |t| format!("found after {t:.0} s"))
            ),
            &grid,
            &[
                Track {
                    label: "UAV",
                    points: &rec.uav_track,
                    colour: BLUE,
                },
                Track {
                    label: "survivor",
                    points: &rec.survivor_track,
                    colour: RED,
                },
            ],
            &markers,
        )?;
    }
    Ok(())
}

#[cfg(not(feature = "plot"))]
fn plots(_: &Path, _: &Scenario, _: &Comparison, _: &SimArgs) -> Result<()> {
    Ok(())
}
