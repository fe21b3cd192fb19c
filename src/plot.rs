//! Pictures: the weight map and visiting order of a plan, trajectories, CDFs. PNG or SVG by
//! the file's extension. Text uses an embedded DejaVu font, so no system fonts are needed.

use crate::area::Area;
use crate::geo::Vec2;
use crate::planner::{Grid, Plan};
use anyhow::{Context as _, Result, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

const FONT: &str = "sans-serif";

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is a valid TTF; failure would only mean text is missing.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

/// A picture that can be drawn on any plotters backend.
trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static;
}

/// Draws `figure` on a PNG or SVG file of `size` pixels, chosen by the extension of `path`.
fn save(path: &Path, size: (u32, u32), figure: &impl Figure) -> Result<()> {
    register_font();
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match extension.as_deref() {
        Some("png") => {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            root.fill(&WHITE)?;
            figure.draw(&root)?;
            root.present()
                .with_context(|| format!("writing {}", path.display()))?;
        }
        Some("svg") => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            root.fill(&WHITE)?;
            figure.draw(&root)?;
            root.present()
                .with_context(|| format!("writing {}", path.display()))?;
        }
        _ => bail!("plot file {} must end in .png or .svg", path.display()),
    }
    Ok(())
}

/// Two panels like the paper's figures: the weight density, and the priority of exploration
/// (the path through the cells, coloured from first to last).
pub fn plot_plan(path: &Path, grid: &Grid, plan: &Plan) -> Result<()> {
    save(path, (1400, 700), &PlanFigure { grid, plan })
}

struct PlanFigure<'a> {
    grid: &'a Grid,
    plan: &'a Plan,
}

impl Figure for PlanFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let (grid, plan) = (self.grid, self.plan);
        let panels = root.split_evenly((1, 2));
        let origin = grid.origin();
        let x_range = origin.x..origin.x + grid.width_m();
        let y_range = origin.y..origin.y + grid.height_m();
        let half = grid.cell_m() / 2.0;

        let max_log = plan
            .waypoints
            .iter()
            .map(|w| (w.weight.max(1) as f64).ln())
            .fold(0.0_f64, f64::max)
            .max(1.0);
        let mut weights = ChartBuilder::on(&panels[0])
            .caption(
                format!("Weight density ({}, N = {})", plan.strategy, plan.n),
                (FONT, 20),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(x_range.clone(), y_range.clone())?;
        weights
            .configure_mesh()
            .disable_mesh()
            .x_desc("x east (m)")
            .y_desc("y north (m)")
            .label_style((FONT, 13))
            .draw()?;
        weights.draw_series(plan.waypoints.iter().map(|w| {
            let level = (w.weight.max(1) as f64).ln() / max_log;
            let colour = ViridisRGB::get_color(level);
            Rectangle::new(
                [(w.x - half, w.y - half), (w.x + half, w.y + half)],
                colour.filled(),
            )
        }))?;

        let mut order = ChartBuilder::on(&panels[1])
            .caption("Priority of exploration (first = dark)", (FONT, 20))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(x_range, y_range)?;
        order
            .configure_mesh()
            .disable_mesh()
            .x_desc("x east (m)")
            .y_desc("y north (m)")
            .label_style((FONT, 13))
            .draw()?;
        let count = plan.waypoints.len().max(2) as f64;
        order.draw_series(plan.waypoints.windows(2).enumerate().map(|(i, pair)| {
            let colour = ViridisRGB::get_color(i as f64 / (count - 1.0));
            PathElement::new(
                vec![(pair[0].x, pair[0].y), (pair[1].x, pair[1].y)],
                colour.stroke_width(2),
            )
        }))?;
        if let Some(first) = plan.waypoints.first() {
            order.draw_series(std::iter::once(Circle::new(
                (first.x, first.y),
                6,
                RED.filled(),
            )))?;
        }
        Ok(())
    }
}

/// A named polyline for trajectory plots.
pub struct Track<'a> {
    pub label: &'a str,
    pub points: &'a [Vec2],
    pub colour: RGBColor,
}

/// Trajectories over the search area, with markers at each track's start and end.
pub fn plot_tracks(
    path: &Path,
    title: &str,
    grid: &Grid,
    tracks: &[Track<'_>],
    markers: &[(&str, Vec2)],
) -> Result<()> {
    save(
        path,
        (900, 900),
        &TracksFigure {
            title,
            grid,
            tracks,
            markers,
        },
    )
}

struct TracksFigure<'a> {
    title: &'a str,
    grid: &'a Grid,
    tracks: &'a [Track<'a>],
    markers: &'a [(&'a str, Vec2)],
}

impl Figure for TracksFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let TracksFigure {
            title,
            grid,
            tracks,
            markers,
        } = *self;
        // The grid's rectangle, turned or not: its corners' bounding box.
        let corners = [
            Vec2::ZERO,
            Vec2::new(grid.width_m(), 0.0),
            Vec2::new(0.0, grid.height_m()),
            Vec2::new(grid.width_m(), grid.height_m()),
        ]
        .map(|q| grid.from_grid_frame(q));
        let low = corners.iter().fold(Vec2::new(f64::MAX, f64::MAX), |a, p| {
            Vec2::new(a.x.min(p.x), a.y.min(p.y))
        });
        let high = corners.iter().fold(Vec2::new(f64::MIN, f64::MIN), |a, p| {
            Vec2::new(a.x.max(p.x), a.y.max(p.y))
        });
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 20))
            .margin(15)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(low.x..high.x, low.y..high.y)?;
        chart
            .configure_mesh()
            .x_desc("x east (m)")
            .y_desc("y north (m)")
            .label_style((FONT, 13))
            .draw()?;
        for track in tracks {
            let colour = track.colour;
            chart
                .draw_series(LineSeries::new(
                    track.points.iter().map(|p| (p.x, p.y)),
                    colour.stroke_width(2),
                ))?
                .label(track.label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        for (label, point) in markers {
            chart.draw_series(std::iter::once(Circle::new(
                (point.x, point.y),
                6,
                BLACK.filled(),
            )))?;
            chart.draw_series(std::iter::once(Text::new(
                label.to_string(),
                (point.x, point.y),
                (FONT, 15),
            )))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font((FONT, 14))
            .draw()?;
        Ok(())
    }
}

/// A search area: the polygon, its no-fly zones, the searchable cells' look points, and a
/// path through them (the patrol), with home.
pub fn plot_area(path: &Path, area: &Area, grid: &Grid, route: &[Vec2]) -> Result<()> {
    save(path, (900, 900), &AreaFigure { area, grid, route })
}

struct AreaFigure<'a> {
    area: &'a Area,
    grid: &'a Grid,
    route: &'a [Vec2],
}

impl Figure for AreaFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let AreaFigure { area, grid, route } = *self;
        // Square axes around the area and home, so the shapes are not stretched.
        let points = area.inclusion().iter().copied().chain([Vec2::ZERO]);
        let (mut low, mut high) = (Vec2::new(f64::MAX, f64::MAX), Vec2::new(f64::MIN, f64::MIN));
        for p in points {
            low = Vec2::new(low.x.min(p.x), low.y.min(p.y));
            high = Vec2::new(high.x.max(p.x), high.y.max(p.y));
        }
        let side = (high.x - low.x).max(high.y - low.y) * 1.05 + 1.0;
        let centre = (low + high) * 0.5;
        let mut chart = ChartBuilder::on(root)
            .caption(
                format!(
                    "search area: {:.2} km2, {} cells, {} no-fly zones",
                    area.area_m2() / 1e6,
                    grid.searchable_count(),
                    area.exclusions().len()
                ),
                (FONT, 20),
            )
            .margin(15)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(
                centre.x - side / 2.0..centre.x + side / 2.0,
                centre.y - side / 2.0..centre.y + side / 2.0,
            )?;
        chart
            .configure_mesh()
            .x_desc("x east of home (m)")
            .y_desc("y north of home (m)")
            .label_style((FONT, 13))
            .draw()?;
        let closed = |ring: &[Vec2]| -> Vec<(f64, f64)> {
            ring.iter()
                .chain(ring.first())
                .map(|p| (p.x, p.y))
                .collect()
        };
        chart.draw_series(std::iter::once(Polygon::new(
            closed(area.inclusion()),
            BLUE.mix(0.08).filled(),
        )))?;
        chart.draw_series(std::iter::once(PathElement::new(
            closed(area.inclusion()),
            BLUE.stroke_width(2),
        )))?;
        for zone in area.exclusions() {
            let ring = zone.outline();
            chart.draw_series(std::iter::once(Polygon::new(
                closed(&ring),
                RED.mix(0.3).filled(),
            )))?;
        }
        chart.draw_series(
            grid.searchable_cells()
                .map(|c| grid.center(c))
                .map(|p| Circle::new((p.x, p.y), 2, BLACK.mix(0.5).filled())),
        )?;
        chart.draw_series(LineSeries::new(
            route.iter().map(|p| (p.x, p.y)),
            GREEN.mix(0.8).stroke_width(1),
        ))?;
        chart.draw_series(std::iter::once(Circle::new((0.0, 0.0), 6, BLACK.filled())))?;
        chart.draw_series(std::iter::once(Text::new("home", (0.0, 0.0), (FONT, 15))))?;
        Ok(())
    }
}

/// Empirical CDFs of found times, one curve a series; unfound runs keep a curve below 1.
pub fn plot_cdf(
    path: &Path,
    title: &str,
    x_label: &str,
    series: &[(String, Vec<f64>, usize)],
) -> Result<()> {
    save(
        path,
        (1000, 650),
        &CdfFigure {
            title,
            x_label,
            series,
        },
    )
}

struct CdfFigure<'a> {
    title: &'a str,
    x_label: &'a str,
    series: &'a [(String, Vec<f64>, usize)],
}

impl Figure for CdfFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let CdfFigure {
            title,
            x_label,
            series,
        } = *self;
        let x_max = series
            .iter()
            .flat_map(|(_, v, _)| v.iter().copied())
            .fold(1.0_f64, f64::max);
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 20))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..x_max, 0.0..1.0)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc("fraction of runs found")
            .label_style((FONT, 13))
            .draw()?;
        let palette = [BLUE, RED, GREEN, MAGENTA, CYAN, BLACK];
        for (index, (name, values, total)) in series.iter().enumerate() {
            let colour = palette[index % palette.len()];
            let mut sorted = values.clone();
            sorted.sort_by(f64::total_cmp);
            let total = (*total).max(1) as f64;
            let mut points = vec![(0.0, 0.0)];
            for (i, v) in sorted.iter().enumerate() {
                points.push((*v, i as f64 / total));
                points.push((*v, (i + 1) as f64 / total));
            }
            points.push((x_max, sorted.len() as f64 / total));
            chart
                .draw_series(LineSeries::new(points, colour.stroke_width(2)))?
                .label(name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font((FONT, 14))
            .draw()?;
        Ok(())
    }
}
