//! Why an area is refused, and the checks of its polygons and zones.

use super::polygon::{Bbox, self_intersection, signed_area};
use super::{MAX_VERTICES, Zone};
use crate::geo::Vec2;
use crate::planner::PlanError;
use std::fmt;

/// Which polygon of an area a message is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PolygonName {
    Inclusion,
    /// A no-fly zone, numbered from 1 in the order given.
    Zone(usize),
}

impl fmt::Display for PolygonName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PolygonName::Inclusion => write!(f, "the inclusion polygon"),
            PolygonName::Zone(n) => write!(f, "no-fly zone {n}"),
        }
    }
}

/// Why an area cannot be used. Vertices, edges, zones and fence items are numbered from 1;
/// edge k runs from vertex k to the next one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AreaError {
    #[error("{polygon} has {count} vertices, at least 3 are needed")]
    TooFewVertices { polygon: PolygonName, count: usize },
    #[error("{polygon} has {count} vertices, more than the maximum of {max}")]
    TooManyVertices {
        polygon: PolygonName,
        count: usize,
        max: usize,
    },
    #[error("vertex {vertex} of {polygon} is not a finite position")]
    NotFinite { polygon: PolygonName, vertex: usize },
    #[error(
        "vertex {vertex} of {polygon} is not a valid latitude and longitude ({lat_deg}, {lon_deg})"
    )]
    BadLatLon {
        polygon: PolygonName,
        vertex: usize,
        lat_deg: f64,
        lon_deg: f64,
    },
    #[error("{polygon} crosses itself: edge {first} and edge {second} intersect")]
    SelfIntersecting {
        polygon: PolygonName,
        first: usize,
        second: usize,
    },
    #[error("{polygon} encloses no area: its vertices lie on a line")]
    ZeroArea { polygon: PolygonName },
    #[error("no-fly zone {zone} is a circle whose centre is not a valid position")]
    BadCentre { zone: usize },
    #[error(
        "no-fly zone {zone} is a circle of radius {radius_m} m; the radius must be a finite number above 0"
    )]
    BadRadius { zone: usize, radius_m: f64 },
    #[error("the ceiling of {0} m must be a finite number above 0")]
    BadCeiling(f64),
    #[error("the rectangle's {name} of {value} m must be a finite number above 0")]
    BadRectangle { name: &'static str, value: f64 },
    #[error("the rectangle's origin is not a finite position")]
    BadOrigin,
    #[error("the fence has no inclusion polygon; sarpilot searches the fence's inclusion polygon")]
    NoInclusionPolygon,
    #[error(
        "the fence has only an inclusion circle; sarpilot needs an inclusion polygon to search"
    )]
    OnlyInclusionCircle,
    #[error("the fence has {count} inclusion polygons; sarpilot searches exactly one")]
    SeveralInclusionPolygons { count: usize },
    #[error("fence item {item} starts a polygon of {declared} vertices; at least 3 are needed")]
    FencePolygonTooSmall { item: usize, declared: u16 },
    #[error(
        "fence item {item} starts a polygon of {declared} vertices, but only {found} follow in a row"
    )]
    FencePolygonShort {
        item: usize,
        declared: u16,
        found: usize,
    },
    #[error("the area is {area_km2:.3} km2, above the maximum of {max_km2} km2")]
    TooLarge { area_km2: f64, max_km2: f64 },
    #[error(
        "home is {distance_m:.0} m from the area, farther than the maximum transit of {max_m:.0} m"
    )]
    HomeTooFar { distance_m: f64, max_m: f64 },
    #[error("home ({x:.1} m east, {y:.1} m north) is inside no-fly zone {zone}")]
    HomeInNoFly { zone: usize, x: f64, y: f64 },
    #[error("the no-fly zones cover the whole area: nothing is left to search")]
    FullyExcluded,
    #[error("invalid {name} {value}: must be {rule}")]
    BadParameter {
        name: &'static str,
        value: f64,
        rule: &'static str,
    },
    #[error("no cell of the area can be searched at {cell_m} m cells")]
    NoSearchableCell { cell_m: f64 },
    #[error("the area's grid: {0}")]
    Grid(#[from] PlanError),
}

/// A polygon as given, checked, with exact repeats of a vertex (a closing vertex equal to the
/// first, as GeoJSON writes them) dropped, turned counter-clockwise.
pub(crate) fn checked_polygon(
    polygon: PolygonName,
    vertices: &[Vec2],
) -> Result<Vec<Vec2>, AreaError> {
    if let Some(i) = vertices.iter().position(|p| !p.is_finite()) {
        return Err(AreaError::NotFinite {
            polygon,
            vertex: i + 1,
        });
    }
    // The vertices kept, with their numbers as given, for the messages.
    let mut kept: Vec<(usize, Vec2)> = Vec::with_capacity(vertices.len());
    for (i, &p) in vertices.iter().enumerate() {
        if kept.last().is_none_or(|&(_, last)| last != p) {
            kept.push((i + 1, p));
        }
    }
    while kept.len() > 1 && kept.first().map(|k| k.1) == kept.last().map(|k| k.1) {
        kept.pop();
    }
    let count = kept.len();
    if count < 3 {
        return Err(AreaError::TooFewVertices { polygon, count });
    }
    if count > MAX_VERTICES {
        return Err(AreaError::TooManyVertices {
            polygon,
            count,
            max: MAX_VERTICES,
        });
    }
    let mut points: Vec<Vec2> = kept.iter().map(|k| k.1).collect();
    if on_a_line(&points) {
        return Err(AreaError::ZeroArea { polygon });
    }
    if let Some((i, j)) = self_intersection(&points) {
        return Err(AreaError::SelfIntersecting {
            polygon,
            first: kept[i].0,
            second: kept[j].0,
        });
    }
    let area = signed_area(&points);
    let b = Bbox::of(&points);
    let diagonal2 = (b.max - b.min).length().powi(2);
    if area.abs() <= 1e-9 * diagonal2 {
        return Err(AreaError::ZeroArea { polygon });
    }
    if area < 0.0 {
        points.reverse();
    }
    Ok(points)
}

/// Whether every vertex lies on the line through the first and the one farthest from it.
fn on_a_line(points: &[Vec2]) -> bool {
    let first = points[0];
    let far = points
        .iter()
        .copied()
        .max_by(|a, b| a.distance(first).total_cmp(&b.distance(first)))
        .unwrap_or(first);
    let length = far.distance(first);
    points
        .iter()
        .all(|&p| super::polygon::orient(first, far, p).abs() <= 1e-9 * length * length)
}

/// A zone as given, checked; its polygon counter-clockwise.
pub(crate) fn checked_zone(number: usize, zone: &Zone) -> Result<Zone, AreaError> {
    match zone {
        Zone::Polygon(vertices) => Ok(Zone::Polygon(checked_polygon(
            PolygonName::Zone(number),
            vertices,
        )?)),
        &Zone::Circle { centre, radius_m } => {
            if !centre.is_finite() {
                return Err(AreaError::BadCentre { zone: number });
            }
            if !(radius_m.is_finite() && radius_m > 0.0) {
                return Err(AreaError::BadRadius {
                    zone: number,
                    radius_m,
                });
            }
            Ok(Zone::Circle { centre, radius_m })
        }
    }
}

pub(crate) fn check_parameter(
    name: &'static str,
    value: f64,
    zero_allowed: bool,
) -> Result<(), AreaError> {
    let ok = value.is_finite() && (value > 0.0 || (zero_allowed && value == 0.0));
    if ok {
        Ok(())
    } else {
        Err(AreaError::BadParameter {
            name,
            value,
            rule: if zero_allowed {
                "a finite number, 0 or above"
            } else {
                "a finite number above 0"
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(points: &[(f64, f64)]) -> Vec<Vec2> {
        points.iter().map(|&(x, y)| Vec2::new(x, y)).collect()
    }

    #[test]
    fn messages_say_what_and_where() {
        let err = checked_polygon(PolygonName::Inclusion, &v(&[(0.0, 0.0), (1.0, 0.0)]));
        assert_eq!(
            err.unwrap_err().to_string(),
            "the inclusion polygon has 2 vertices, at least 3 are needed"
        );
        // A bow tie: edge 1 (vertex 1 to 2) crosses edge 3 (vertex 3 to 4).
        let bow = v(&[(0.0, 0.0), (1.0, 1.0), (1.0, 0.0), (0.0, 1.0)]);
        assert_eq!(
            checked_polygon(PolygonName::Zone(2), &bow)
                .unwrap_err()
                .to_string(),
            "no-fly zone 2 crosses itself: edge 1 and edge 3 intersect"
        );
        let line = v(&[(0.0, 0.0), (1.0, 1.0), (3.0, 3.0)]);
        assert!(matches!(
            checked_polygon(PolygonName::Inclusion, &line),
            Err(AreaError::ZeroArea { .. })
        ));
        let nan = v(&[(0.0, 0.0), (1.0, f64::NAN), (3.0, 3.0)]);
        assert_eq!(
            checked_polygon(PolygonName::Inclusion, &nan),
            Err(AreaError::NotFinite {
                polygon: PolygonName::Inclusion,
                vertex: 2
            })
        );
        let many: Vec<Vec2> = (0..=MAX_VERTICES)
            .map(|k| Vec2::from_bearing_deg(k as f64 * 360.0 / (MAX_VERTICES + 1) as f64) * 100.0)
            .collect();
        assert!(matches!(
            checked_polygon(PolygonName::Inclusion, &many),
            Err(AreaError::TooManyVertices { count: 501, .. })
        ));
        assert_eq!(
            checked_zone(
                3,
                &Zone::Circle {
                    centre: Vec2::ZERO,
                    radius_m: -5.0
                }
            )
            .unwrap_err()
            .to_string(),
            "no-fly zone 3 is a circle of radius -5 m; the radius must be a finite number above 0"
        );
    }

    #[test]
    fn a_closed_ring_is_counted_once_and_turned_counter_clockwise() {
        // Clockwise, with the closing vertex repeated as GeoJSON does.
        let ring = v(&[(0.0, 0.0), (0.0, 1.0), (1.0, 1.0), (1.0, 0.0), (0.0, 0.0)]);
        let poly = checked_polygon(PolygonName::Inclusion, &ring).unwrap();
        assert_eq!(poly.len(), 4);
        assert!(signed_area(&poly) > 0.0);
        // Numbers in messages are the vertices as given, repeats included.
        let crossing = v(&[
            (0.0, 0.0),
            (0.0, 0.0),
            (2.0, 0.0),
            (2.0, 2.0),
            (3.0, -1.0),
            (0.0, 1.0),
        ]);
        assert_eq!(
            checked_polygon(PolygonName::Inclusion, &crossing),
            Err(AreaError::SelfIntersecting {
                polygon: PolygonName::Inclusion,
                first: 1,
                second: 5
            })
        );
    }
}
