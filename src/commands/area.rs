//! `sarpilot area`: the search area as the daemon will fly it: `show` (from the
//! configuration: size, cells, perimeter, transit from home, and a picture with the planned
//! patrol) and `check FILE` (a GeoJSON area, before it goes to the drone).

use super::{EX_CONFIG, Exit};
use anyhow::Result;
use sarpilot::area::{Area, GeoArea};
use sarpilot::geo::{LatLon, MissionFrame, Vec2};
use sarpilot::mission::{AreaSource, SearchConfig};
use sarpilot::planner::Grid;
#[cfg(feature = "plot")]
use sarpilot::planner::StrategyKind;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct AreaArgs {
    #[command(subcommand)]
    command: AreaCommand,
}

#[derive(clap::Subcommand)]
enum AreaCommand {
    /// The configured area: size, cells, perimeter, transit from home; --plot draws it with
    /// the planned patrol.
    Show {
        #[arg(long, default_value = "/etc/sarpilot/sarpilot.toml")]
        config: PathBuf,
        /// Home (where the drone takes off) as LAT,LON, for a file's area: the transit and the
        /// site checks. Without it the area's first vertex stands in.
        #[arg(long, value_parser = parse_lat_lon, allow_hyphen_values = true)]
        home: Option<LatLon>,
        /// Draw the area, its no-fly zones and the patrol to a .png or .svg file.
        #[arg(long)]
        plot: Option<PathBuf>,
    },
    /// Check a GeoJSON area file (exit 78 with the reason if the daemon would refuse it).
    Check {
        file: PathBuf,
        /// Home as LAT,LON: also checks the transit and that home is outside the no-fly zones.
        #[arg(long, value_parser = parse_lat_lon, allow_hyphen_values = true)]
        home: Option<LatLon>,
        /// The configuration whose limits ([search] max_area_km2, max_transit_m, cell_m) apply.
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

/// Parses `LAT,LON` in degrees for clap.
pub fn parse_lat_lon(text: &str) -> Result<LatLon, String> {
    let point = super::parse_point(text).map_err(|_| format!("expected LAT,LON, got {text:?}"))?;
    let lat_lon = LatLon {
        lat_deg: point.x,
        lon_deg: point.y,
    };
    if !lat_lon.is_valid() {
        return Err(format!("{text:?} is not a latitude and longitude"));
    }
    Ok(lat_lon)
}

fn refused(message: String) -> Exit {
    Exit {
        code: EX_CONFIG,
        message,
    }
}

pub fn run(args: &AreaArgs) -> Result<(), Exit> {
    match &args.command {
        AreaCommand::Show { config, home, plot } => {
            let search = super::load_config(config)?.search;
            let (area, home_given) = match search.area {
                AreaSource::Rectangle => (
                    search.rectangle().map_err(|e| refused(e.to_string()))?,
                    true,
                ),
                AreaSource::File => {
                    let geo = read_file(Path::new(&search.area_file))?;
                    (in_frame(&geo, *home)?, home.is_some())
                }
                AreaSource::Fence => {
                    return Err(refused(
                        "area = \"fence\": the area is the autopilot's geofence, read in flight; \
                         plan it in the ground station's geofence editor"
                            .into(),
                    ));
                }
            };
            let grid = check(&area, &search, home_given)?;
            print_summary(&area, &grid, &search, home_given);
            if let Some(path) = plot {
                draw(path, &area, &grid, &search)?;
            }
            Ok(())
        }
        AreaCommand::Check { file, home, config } => {
            let search = match config {
                Some(path) => super::load_config(path)?.search,
                None => SearchConfig::default(),
            };
            let geo = read_file(file)?;
            let area = in_frame(&geo, *home)?;
            let grid = check(&area, &search, home.is_some())?;
            print_summary(&area, &grid, &search, home.is_some());
            println!("ok: the daemon would fly this area");
            Ok(())
        }
    }
}

/// `area = "file"`: the file must hold an area the daemon would fly (the site checks wait for
/// home, in flight).
pub fn check_configured_file(search: &SearchConfig) -> Result<(), Exit> {
    if search.area != AreaSource::File {
        return Ok(());
    }
    let geo = read_file(Path::new(&search.area_file))?;
    let area = in_frame(&geo, None)?;
    check(&area, search, false).map(|_| ())
}

fn read_file(path: &Path) -> Result<GeoArea, Exit> {
    sarpilot::area_file::read(path).map_err(|e| refused(e.to_string()))
}

/// The area in the frame of `home` (or of its first vertex).
fn in_frame(geo: &GeoArea, home: Option<LatLon>) -> Result<Area, Exit> {
    let origin = home
        .or_else(|| geo.inclusion.first().copied())
        .ok_or_else(|| refused("the area has no vertices".into()))?;
    geo.to_mission(&MissionFrame::new(origin, Vec2::ZERO))
        .map_err(|e| refused(e.to_string()))
}

/// The daemon's checks: the site's (with a real home) and the grid's.
fn check(area: &Area, search: &SearchConfig, home_given: bool) -> Result<Grid, Exit> {
    let mut limits = search.area_limits();
    if !home_given {
        // The first vertex is no home: no transit to check.
        limits.max_transit_m = f64::INFINITY;
    }
    let site = if home_given {
        area.check_site(Vec2::ZERO, &limits)
    } else {
        area.check_site(area.inclusion()[0], &limits)
    };
    site.map_err(|e| refused(e.to_string()))?;
    let grid = area
        .grid(search.cell_m, search.no_fly_margin_m)
        .map_err(|e| refused(e.to_string()))?;
    if grid.searchable_count() == 0 {
        return Err(refused("no cell of the area can be searched".into()));
    }
    Ok(grid)
}

fn print_summary(area: &Area, grid: &Grid, search: &SearchConfig, home_given: bool) {
    println!(
        "area: {:.3} km2, perimeter {:.0} m, {} vertices, {} no-fly zones{}",
        area.area_m2() / 1e6,
        area.perimeter_m(),
        area.inclusion().len(),
        area.exclusions().len(),
        area.ceiling_m()
            .map(|c| format!(", ceiling {c:.0} m"))
            .unwrap_or_default(),
    );
    println!(
        "cells: {} of {:.0} m (grid {} x {}, columns along {:.0} deg)",
        grid.searchable_count(),
        grid.cell_m(),
        grid.cols(),
        grid.rows(),
        grid.axis_bearing_deg(),
    );
    if home_given {
        let transit = area.distance_outside(Vec2::ZERO);
        let router = area.router(search.no_fly_margin_m);
        let blocked = grid
            .searchable_cells()
            .filter(|&c| !router.clear(grid.center(c), Vec2::ZERO))
            .count();
        println!(
            "transit from home: {transit:.0} m{}; the autopilot's straight return crosses a no-fly zone from {blocked} cells",
            if transit == 0.0 {
                " (home is inside)"
            } else {
                ""
            },
        );
    }
}

/// The patrol the lawn-mower flies from home, around the no-fly zones.
#[cfg(feature = "plot")]
fn patrol(area: &Area, grid: &Grid, search: &SearchConfig) -> Vec<Vec2> {
    let mut strategy = StrategyKind::LawnMower.build(grid.clone(), &[]);
    let router = area.router(search.no_fly_margin_m);
    let mut at = Vec2::ZERO;
    let mut path = vec![at];
    for _ in 0..grid.searchable_count() {
        let ctx = sarpilot::planner::Context {
            now_s: 0.0,
            uav: at,
            cruise_speed_mps: search.cruise_speed_mps,
        };
        let Some(next) = strategy.next_target(&ctx) else {
            break;
        };
        path.extend(router.route(at, next).unwrap_or_else(|| vec![next]));
        at = next;
    }
    path
}

#[cfg(feature = "plot")]
fn draw(path: &Path, area: &Area, grid: &Grid, search: &SearchConfig) -> Result<(), Exit> {
    let route = patrol(area, grid, search);
    sarpilot::plot::plot_area(path, area, grid, &route).map_err(|e| Exit {
        code: 1,
        message: format!("{e:#}"),
    })?;
    println!("plot written to {}", path.display());
    Ok(())
}

#[cfg(not(feature = "plot"))]
fn draw(_: &Path, _: &Area, _: &Grid, _: &SearchConfig) -> Result<(), Exit> {
    Err(Exit {
        code: 1,
        message: "this build has no plots (feature `plot`)".into(),
    })
}
