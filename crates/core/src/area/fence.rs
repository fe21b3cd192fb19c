//! The area an autopilot's fence describes (the items of mission type FENCE).
//!
//! - A polygon is a run of `vertex_count` vertex items of one kind (inclusion or exclusion),
//!   each carrying that count, as ArduPilot's fence loader and PX4's geofence read them; the
//!   next vertex item after a complete run starts another polygon, even of the same kind.
//! - Exactly one inclusion polygon: it is the search area.
//! - Exclusion polygons and exclusion circles are the no-fly zones, in the fence's order.
//! - An inclusion circle next to the inclusion polygon is left out of the area: the
//!   autopilot still enforces it, the search covers the polygon. An inclusion circle alone
//!   is refused: the search needs a polygon.
//! - Other items (the return point) are not part of the area. The fence has no ceiling item
//!   (the autopilot's altitude limit is a parameter), so the area has none.

use super::{AreaError, FenceItem, GeoArea, GeoZone};

pub(super) fn from_fence(items: &[FenceItem]) -> Result<GeoArea, AreaError> {
    let mut inclusions = Vec::new();
    let mut exclusions = Vec::new();
    let mut inclusion_circles = 0;
    let mut i = 0;
    while i < items.len() {
        match items[i] {
            FenceItem::Vertex {
                inclusion,
                vertex_count,
                ..
            } => {
                if vertex_count < 3 {
                    return Err(AreaError::FencePolygonTooSmall {
                        item: i + 1,
                        declared: vertex_count,
                    });
                }
                let run: Vec<_> = items[i..]
                    .iter()
                    .take(usize::from(vertex_count))
                    .map_while(|item| match *item {
                        FenceItem::Vertex {
                            inclusion: kind,
                            vertex_count: count,
                            point,
                        } if kind == inclusion && count == vertex_count => Some(point),
                        _ => None,
                    })
                    .collect();
                if run.len() < usize::from(vertex_count) {
                    return Err(AreaError::FencePolygonShort {
                        item: i + 1,
                        declared: vertex_count,
                        found: run.len(),
                    });
                }
                i += run.len();
                if inclusion {
                    inclusions.push(run);
                } else {
                    exclusions.push(GeoZone::Polygon(run));
                }
            }
            FenceItem::Circle {
                inclusion,
                centre,
                radius_m,
            } => {
                if inclusion {
                    inclusion_circles += 1;
                } else {
                    exclusions.push(GeoZone::Circle { centre, radius_m });
                }
                i += 1;
            }
            FenceItem::Other { .. } => i += 1,
        }
    }
    let count = inclusions.len();
    match inclusions.pop() {
        None if inclusion_circles > 0 => Err(AreaError::OnlyInclusionCircle),
        None => Err(AreaError::NoInclusionPolygon),
        Some(_) if count > 1 => Err(AreaError::SeveralInclusionPolygons { count }),
        Some(inclusion) => Ok(GeoArea {
            inclusion,
            exclusions,
            ceiling_m: None,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::LatLon;

    fn at(lat_deg: f64, lon_deg: f64) -> LatLon {
        LatLon { lat_deg, lon_deg }
    }

    fn polygon(inclusion: bool, points: &[LatLon]) -> Vec<FenceItem> {
        points
            .iter()
            .map(|&point| FenceItem::Vertex {
                inclusion,
                vertex_count: points.len() as u16,
                point,
            })
            .collect()
    }

    fn square(lat: f64, lon: f64, side: f64) -> Vec<LatLon> {
        vec![
            at(lat, lon),
            at(lat, lon + side),
            at(lat + side, lon + side),
            at(lat + side, lon),
        ]
    }

    #[test]
    fn polygons_and_circles_become_the_area_and_its_zones() {
        let mut items = vec![FenceItem::Other { command: 5000 }];
        items.extend(polygon(true, &square(47.0, 8.0, 0.01)));
        // Two exclusion squares back to back: same kind, same count, two polygons.
        items.extend(polygon(false, &square(47.001, 8.001, 0.001)));
        items.extend(polygon(false, &square(47.005, 8.005, 0.001)));
        items.push(FenceItem::Circle {
            inclusion: false,
            centre: at(47.008, 8.008),
            radius_m: 30.0,
        });
        items.push(FenceItem::Circle {
            inclusion: true,
            centre: at(47.005, 8.005),
            radius_m: 2000.0,
        });
        let area = GeoArea::from_fence(&items).unwrap();
        assert_eq!(area.inclusion, square(47.0, 8.0, 0.01));
        assert_eq!(area.exclusions.len(), 3);
        assert_eq!(
            area.exclusions[1],
            GeoZone::Polygon(square(47.005, 8.005, 0.001))
        );
        assert_eq!(
            area.exclusions[2],
            GeoZone::Circle {
                centre: at(47.008, 8.008),
                radius_m: 30.0
            }
        );
        assert_eq!(area.ceiling_m, None);
    }

    #[test]
    fn a_fence_without_one_inclusion_polygon_is_refused() {
        assert_eq!(
            GeoArea::from_fence(&[]).unwrap_err().to_string(),
            "the fence has no inclusion polygon; sarpilot searches the fence's inclusion polygon"
        );
        let circle = FenceItem::Circle {
            inclusion: true,
            centre: at(47.0, 8.0),
            radius_m: 100.0,
        };
        assert_eq!(
            GeoArea::from_fence(&[circle]),
            Err(AreaError::OnlyInclusionCircle)
        );
        let mut two = polygon(true, &square(47.0, 8.0, 0.01));
        two.extend(polygon(true, &square(47.1, 8.0, 0.01)));
        assert_eq!(
            GeoArea::from_fence(&two).unwrap_err().to_string(),
            "the fence has 2 inclusion polygons; sarpilot searches exactly one"
        );
    }

    #[test]
    fn a_broken_polygon_run_names_its_item() {
        let mut items = polygon(true, &square(47.0, 8.0, 0.01));
        items.truncate(3);
        items.push(FenceItem::Other { command: 5000 });
        assert_eq!(
            GeoArea::from_fence(&items).unwrap_err().to_string(),
            "fence item 1 starts a polygon of 4 vertices, but only 3 follow in a row"
        );
        let small = [FenceItem::Vertex {
            inclusion: true,
            vertex_count: 2,
            point: at(47.0, 8.0),
        }];
        assert_eq!(
            GeoArea::from_fence(&small),
            Err(AreaError::FencePolygonTooSmall {
                item: 1,
                declared: 2
            })
        );
    }
}
