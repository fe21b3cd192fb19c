//! The search area as the team draws it: an inclusion polygon on WGS84, no-fly zones inside
//! it (polygons and circles) and an optional ceiling, from the autopilot's geofence or a file;
//! the same area in the mission frame ([`Area`]), checked, with its masked search grid and the
//! paths around its no-fly zones ([`Router`]).

mod fence;
mod mask;
mod polygon;
mod route;
mod site;
mod validate;

pub use route::Router;
pub use validate::{AreaError, PolygonName};

use crate::geo::{LatLon, MissionFrame, Vec2};
use crate::planner::Grid;
use polygon::{Bbox, area_and_moment, circle_polygon, clip_convex, is_convex, triangulate};
use serde::{Deserialize, Serialize};
use validate::{checked_polygon, checked_zone};

/// The most vertices a polygon (the inclusion or a zone) may have.
pub const MAX_VERTICES: usize = 500;

/// The site's limits, from the configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AreaLimits {
    /// The largest area searched, m2 (inclusion minus no-fly zones).
    pub max_area_m2: f64,
    /// How far home may be from the inclusion polygon, metres.
    pub max_transit_m: f64,
}

/// The area as drawn, on WGS84.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeoArea {
    /// The polygon to search, its vertices in order (either winding).
    pub inclusion: Vec<LatLon>,
    /// Where the drone must not fly.
    pub exclusions: Vec<GeoZone>,
    /// The highest altitude allowed above home, metres, if the team set one.
    pub ceiling_m: Option<f64>,
}

/// A no-fly zone on WGS84.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum GeoZone {
    Polygon(Vec<LatLon>),
    Circle { centre: LatLon, radius_m: f64 },
}

/// One item of an autopilot's fence as the MAVLink mission protocol carries it (mission type
/// FENCE), which is what a ground station's geofence editor uploads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FenceItem {
    /// MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION (5001) or _EXCLUSION (5002): one vertex of
    /// a polygon of `vertex_count` vertices (param1); a polygon's vertices come in a row.
    Vertex {
        inclusion: bool,
        vertex_count: u16,
        point: LatLon,
    },
    /// MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION (5003) or _EXCLUSION (5004), radius in param1.
    Circle {
        inclusion: bool,
        centre: LatLon,
        radius_m: f64,
    },
    /// Any other item of a fence list (the return point, 5000): not part of the area.
    Other { command: u16 },
}

impl GeoArea {
    /// The area the autopilot's fence describes; see the `fence` module for the rules.
    pub fn from_fence(items: &[FenceItem]) -> Result<GeoArea, AreaError> {
        fence::from_fence(items)
    }

    /// The area in the mission frame, checked.
    pub fn to_mission(&self, frame: &MissionFrame) -> Result<Area, AreaError> {
        let convert = |polygon: PolygonName, points: &[LatLon]| {
            points
                .iter()
                .enumerate()
                .map(|(i, &p)| {
                    if p.is_valid() {
                        Ok(frame.to_mission(p))
                    } else {
                        Err(AreaError::BadLatLon {
                            polygon,
                            vertex: i + 1,
                            lat_deg: p.lat_deg,
                            lon_deg: p.lon_deg,
                        })
                    }
                })
                .collect::<Result<Vec<Vec2>, AreaError>>()
        };
        let inclusion = convert(PolygonName::Inclusion, &self.inclusion)?;
        let exclusions = self
            .exclusions
            .iter()
            .enumerate()
            .map(|(i, zone)| match zone {
                GeoZone::Polygon(points) => {
                    convert(PolygonName::Zone(i + 1), points).map(Zone::Polygon)
                }
                &GeoZone::Circle { centre, radius_m } => {
                    if centre.is_valid() {
                        Ok(Zone::Circle {
                            centre: frame.to_mission(centre),
                            radius_m,
                        })
                    } else {
                        Err(AreaError::BadCentre { zone: i + 1 })
                    }
                }
            })
            .collect::<Result<Vec<Zone>, AreaError>>()?;
        Area::new(inclusion, exclusions, self.ceiling_m)
    }

    /// A stable 64-bit fingerprint of the geometry: FNV-1a over the f64 bits (little-endian,
    /// -0 as 0) of every coordinate, radius and the ceiling, in the order given, with the
    /// counts and kinds between them. The same area gives the same number on every machine;
    /// the same polygon started at another vertex is another area.
    pub fn fingerprint(&self) -> u64 {
        let mut hash = Fnv1a::new();
        hash.bytes(b"sarpilot-area-1");
        hash.count(self.inclusion.len());
        for p in &self.inclusion {
            hash.latlon(*p);
        }
        hash.count(self.exclusions.len());
        for zone in &self.exclusions {
            match zone {
                GeoZone::Polygon(points) => {
                    hash.bytes(&[0]);
                    hash.count(points.len());
                    for p in points {
                        hash.latlon(*p);
                    }
                }
                GeoZone::Circle { centre, radius_m } => {
                    hash.bytes(&[1]);
                    hash.latlon(*centre);
                    hash.float(*radius_m);
                }
            }
        }
        hash.option(self.ceiling_m);
        hash.0
    }
}

struct Fnv1a(u64);

impl Fnv1a {
    fn new() -> Self {
        Fnv1a(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn count(&mut self, n: usize) {
        self.bytes(&(n as u64).to_le_bytes());
    }
    fn float(&mut self, value: f64) {
        // One bit pattern for zero and for NaN, so that equal areas hash equal.
        let canonical = if value == 0.0 {
            0.0
        } else if value.is_nan() {
            f64::NAN
        } else {
            value
        };
        self.bytes(&canonical.to_bits().to_le_bytes());
    }
    fn latlon(&mut self, p: LatLon) {
        self.float(p.lat_deg);
        self.float(p.lon_deg);
    }
    fn vec2(&mut self, p: Vec2) {
        self.float(p.x);
        self.float(p.y);
    }
    fn option(&mut self, value: Option<f64>) {
        match value {
            None => self.bytes(&[0]),
            Some(value) => {
                self.bytes(&[1]);
                self.float(value);
            }
        }
    }
}

/// A no-fly zone in the mission frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Zone {
    Polygon(Vec<Vec2>),
    Circle { centre: Vec2, radius_m: f64 },
}

/// Sides of the polygon standing for a circle in area sums and coverage checks.
const CIRCLE_SIDES_FOR_AREA: usize = 64;

impl Zone {
    pub fn contains(&self, p: Vec2) -> bool {
        match self {
            Zone::Polygon(points) => polygon::contains(points, p),
            Zone::Circle { centre, radius_m } => centre.distance(p) < *radius_m,
        }
    }

    /// How far `p` is from the zone; 0 inside it.
    pub fn distance(&self, p: Vec2) -> f64 {
        if self.contains(p) {
            return 0.0;
        }
        match self {
            Zone::Polygon(points) => polygon::nearest_on_boundary(points, p).1,
            Zone::Circle { centre, radius_m } => (centre.distance(p) - radius_m).max(0.0),
        }
    }

    /// Convex pieces covering the zone (a circle by the polygon around it).
    fn convex_pieces(&self) -> Vec<Vec<Vec2>> {
        match self {
            Zone::Polygon(points) if is_convex(points) => vec![points.clone()],
            Zone::Polygon(points) => triangulate(points).into_iter().map(Vec::from).collect(),
            Zone::Circle { centre, radius_m } => {
                vec![circle_polygon(*centre, *radius_m, CIRCLE_SIDES_FOR_AREA)]
            }
        }
    }

    /// The zone as one polygon (a circle by the polygon around it), to draw or to test
    /// against.
    pub fn outline(&self) -> Vec<Vec2> {
        match self {
            Zone::Polygon(points) => points.clone(),
            Zone::Circle { centre, radius_m } => {
                circle_polygon(*centre, *radius_m, CIRCLE_SIDES_FOR_AREA)
            }
        }
    }
}

/// Today's rectangle, kept so that its grid is exactly [`Grid::new`]'s.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Rectangle {
    origin: Vec2,
    width_m: f64,
    height_m: f64,
}

/// The area in the mission frame (metres east and north of home), checked on construction:
/// the inclusion polygon counter-clockwise, the zones checked, the ceiling above 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Area {
    inclusion: Vec<Vec2>,
    exclusions: Vec<Zone>,
    ceiling_m: Option<f64>,
    rectangle: Option<Rectangle>,
}

impl Area {
    /// Today's rectangle: `width_m` east and `height_m` north of its south-west corner
    /// `origin`. Its grid is exactly [`Grid::new`]'s.
    pub fn rectangle(origin: Vec2, width_m: f64, height_m: f64) -> Result<Area, AreaError> {
        if !origin.is_finite() {
            return Err(AreaError::BadOrigin);
        }
        for (name, value) in [("width", width_m), ("height", height_m)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(AreaError::BadRectangle { name, value });
            }
        }
        Ok(Area {
            inclusion: vec![
                origin,
                origin + Vec2::new(width_m, 0.0),
                origin + Vec2::new(width_m, height_m),
                origin + Vec2::new(0.0, height_m),
            ],
            exclusions: Vec::new(),
            ceiling_m: None,
            rectangle: Some(Rectangle {
                origin,
                width_m,
                height_m,
            }),
        })
    }

    /// An area from its inclusion polygon (3 to [`MAX_VERTICES`] vertices, either winding, not
    /// crossing itself, finite, enclosing some area), its no-fly zones (polygons by the same
    /// rules, circles of a finite radius above 0) and its ceiling (above 0).
    pub fn new(
        inclusion: Vec<Vec2>,
        exclusions: Vec<Zone>,
        ceiling_m: Option<f64>,
    ) -> Result<Area, AreaError> {
        let inclusion = checked_polygon(PolygonName::Inclusion, &inclusion)?;
        let exclusions = exclusions
            .iter()
            .enumerate()
            .map(|(i, zone)| checked_zone(i + 1, zone))
            .collect::<Result<Vec<Zone>, AreaError>>()?;
        if let Some(ceiling) = ceiling_m
            && !(ceiling.is_finite() && ceiling > 0.0)
        {
            return Err(AreaError::BadCeiling(ceiling));
        }
        Ok(Area {
            inclusion,
            exclusions,
            ceiling_m,
            rectangle: None,
        })
    }

    /// Built by [`Area::rectangle`].
    /// The area on WGS84 through `frame`: what a ground station or a file would give.
    pub fn to_geo(&self, frame: &MissionFrame) -> GeoArea {
        let points = |ps: &[Vec2]| ps.iter().map(|&p| frame.to_global(p)).collect();
        GeoArea {
            inclusion: points(&self.inclusion),
            exclusions: self
                .exclusions
                .iter()
                .map(|zone| match zone {
                    Zone::Polygon(ps) => GeoZone::Polygon(points(ps)),
                    Zone::Circle { centre, radius_m } => GeoZone::Circle {
                        centre: frame.to_global(*centre),
                        radius_m: *radius_m,
                    },
                })
                .collect(),
            ceiling_m: self.ceiling_m,
        }
    }

    /// A stable 64-bit fingerprint of the geometry in the mission frame, as
    /// [`GeoArea::fingerprint`] gives one of the geographic area: for an area that has no
    /// geographic source (today's rectangle, a simulated one).
    pub fn fingerprint(&self) -> u64 {
        let mut hash = Fnv1a::new();
        hash.bytes(b"sarpilot-area-frame-1");
        hash.count(self.inclusion.len());
        for p in &self.inclusion {
            hash.vec2(*p);
        }
        hash.count(self.exclusions.len());
        for zone in &self.exclusions {
            match zone {
                Zone::Polygon(points) => {
                    hash.bytes(&[0]);
                    hash.count(points.len());
                    for p in points {
                        hash.vec2(*p);
                    }
                }
                Zone::Circle { centre, radius_m } => {
                    hash.bytes(&[1]);
                    hash.vec2(*centre);
                    hash.float(*radius_m);
                }
            }
        }
        hash.option(self.ceiling_m);
        hash.0
    }

    pub fn is_rectangle(&self) -> bool {
        self.rectangle.is_some()
    }

    /// The inclusion polygon, counter-clockwise.
    pub fn inclusion(&self) -> &[Vec2] {
        &self.inclusion
    }

    pub fn exclusions(&self) -> &[Zone] {
        &self.exclusions
    }

    pub fn ceiling_m(&self) -> Option<f64> {
        self.ceiling_m
    }

    /// The inclusion polygon's area minus the part of each zone inside it, m2 (zones that
    /// overlap each other are subtracted twice where they overlap; never below 0).
    pub fn area_m2(&self) -> f64 {
        let mut area = area_and_moment(&self.inclusion).0;
        for zone in &self.exclusions {
            for piece in zone.convex_pieces() {
                area -= area_and_moment(&clip_convex(&self.inclusion, &piece)).0;
            }
        }
        area.max(0.0)
    }

    /// The inclusion polygon's perimeter, metres.
    pub fn perimeter_m(&self) -> f64 {
        polygon::perimeter(&self.inclusion)
    }

    /// Inside the inclusion polygon and outside every no-fly zone.
    pub fn contains(&self, p: Vec2) -> bool {
        polygon::contains(&self.inclusion, p) && !self.exclusions.iter().any(|z| z.contains(p))
    }

    /// Inside a no-fly zone or closer than `margin_m` to one.
    pub fn in_no_fly(&self, p: Vec2, margin_m: f64) -> bool {
        self.exclusions
            .iter()
            .any(|z| z.contains(p) || z.distance(p) < margin_m)
    }

    /// The first no-fly zone (numbered from 1) holding `p`.
    pub fn no_fly_zone_at(&self, p: Vec2) -> Option<usize> {
        self.exclusions
            .iter()
            .position(|z| z.contains(p))
            .map(|i| i + 1)
    }

    /// 0 inside the inclusion polygon, else the distance to it.
    pub fn distance_outside(&self, p: Vec2) -> f64 {
        if polygon::contains(&self.inclusion, p) {
            0.0
        } else {
            polygon::nearest_on_boundary(&self.inclusion, p).1
        }
    }

    /// The nearest point of the inclusion polygon (`p` itself when inside it).
    pub fn clamp(&self, p: Vec2) -> Vec2 {
        if polygon::contains(&self.inclusion, p) {
            p
        } else {
            polygon::nearest_on_boundary(&self.inclusion, p).0
        }
    }

    /// The inclusion polygon's bounding box: south-west and north-east corners.
    pub fn bounds(&self) -> (Vec2, Vec2) {
        let b = Bbox::of(&self.inclusion);
        (b.min, b.max)
    }

    /// The site checks, in this order: home inside a no-fly zone, home farther than
    /// `max_transit_m` from the inclusion polygon, the area above `max_area_m2`, the no-fly
    /// zones covering the whole area.
    pub fn check_site(&self, home: Vec2, limits: &AreaLimits) -> Result<(), AreaError> {
        site::check_site(self, home, limits)
    }

    /// The search grid: cells of side `cell_m`, its column axis along the inclusion polygon's
    /// longest side, over the polygon's bounding box in that frame, masked: a cell is
    /// searchable when its footprint overlaps the area, and looked at from a point inside the
    /// area and at least `margin_m` from every no-fly zone (the centroid of its part inside
    /// when that qualifies, else the nearest point that does). A cell with no such point
    /// within half a cell of it is not searchable. A rectangle's grid is [`Grid::new`]'s.
    pub fn grid(&self, cell_m: f64, margin_m: f64) -> Result<Grid, AreaError> {
        mask::grid(self, cell_m, margin_m)
    }

    /// Paths around the no-fly zones grown by `margin_m`, inside the inclusion polygon when
    /// both ends are inside it; see [`Router`].
    pub fn router(&self, margin_m: f64) -> Router {
        Router::new(self, margin_m)
    }
}

#[cfg(test)]
mod tests;
