//! The checks of an area against its site: where home is, how large the area is, and whether
//! the no-fly zones leave anything to search.

use super::polygon::{self, Bbox, cross, edges};
use super::{Area, AreaError, AreaLimits};
use crate::geo::Vec2;

pub(super) fn check_site(area: &Area, home: Vec2, limits: &AreaLimits) -> Result<(), AreaError> {
    if let Some(zone) = area.no_fly_zone_at(home) {
        return Err(AreaError::HomeInNoFly {
            zone,
            x: home.x,
            y: home.y,
        });
    }
    let distance_m = area.distance_outside(home);
    if distance_m > limits.max_transit_m {
        return Err(AreaError::HomeTooFar {
            distance_m,
            max_m: limits.max_transit_m,
        });
    }
    let area_m2 = area.area_m2();
    if area_m2 > limits.max_area_m2 {
        return Err(AreaError::TooLarge {
            area_km2: area_m2 / 1e6,
            max_km2: limits.max_area_m2 / 1e6,
        });
    }
    if fully_excluded(area) {
        return Err(AreaError::FullyExcluded);
    }
    Ok(())
}

/// Whether no point of the inclusion polygon lies outside every zone. The part left free, if
/// any, is bounded by pieces of the polygons' edges between their crossings: a point just
/// beside the middle of one such piece is free. So look beside every piece.
pub(super) fn fully_excluded(area: &Area) -> bool {
    if area.exclusions.is_empty() {
        return false;
    }
    let zones: Vec<Vec<Vec2>> = area.exclusions.iter().map(|z| z.outline()).collect();
    let is_free = |p: Vec2| {
        polygon::contains(&area.inclusion, p) && !zones.iter().any(|z| polygon::contains(z, p))
    };
    let mut segments: Vec<(Vec2, Vec2)> = edges(&area.inclusion).collect();
    for zone in &zones {
        segments.extend(edges(zone));
    }
    let boxes: Vec<Bbox> = segments.iter().map(|&(a, b)| Bbox::of(&[a, b])).collect();
    let mut cuts = Vec::new();
    for (i, &(a, b)) in segments.iter().enumerate() {
        cuts.clear();
        cuts.extend([0.0, 1.0]);
        for (j, &(c, d)) in segments.iter().enumerate() {
            if i == j || !boxes[i].overlaps(&boxes[j]) {
                continue;
            }
            let denom = cross(b - a, d - c);
            if denom == 0.0 {
                continue;
            }
            let t = cross(c - a, d - c) / denom;
            let u = cross(c - a, b - a) / denom;
            if (0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u) {
                cuts.push(t);
            }
        }
        cuts.sort_by(f64::total_cmp);
        let direction = b - a;
        let length = direction.length();
        if length == 0.0 {
            continue;
        }
        let normal = Vec2::new(-direction.y, direction.x) * (1.0 / length);
        for pair in cuts.windows(2) {
            let piece = (pair[1] - pair[0]) * length;
            if piece <= 1e-9 {
                continue;
            }
            let middle = a + direction * ((pair[0] + pair[1]) / 2.0);
            let aside = (piece * 1e-3).min(1e-2);
            if is_free(middle + normal * aside) || is_free(middle - normal * aside) {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::area::Zone;

    fn limits() -> AreaLimits {
        AreaLimits {
            max_area_m2: 2e6,
            max_transit_m: 1000.0,
        }
    }

    fn square_zone(x: f64, y: f64, side: f64) -> Zone {
        Zone::Polygon(vec![
            Vec2::new(x, y),
            Vec2::new(x + side, y),
            Vec2::new(x + side, y + side),
            Vec2::new(x, y + side),
        ])
    }

    #[test]
    fn home_and_size_are_checked_in_order() {
        let area = Area::new(
            vec![
                Vec2::ZERO,
                Vec2::new(1000.0, 0.0),
                Vec2::new(1000.0, 1000.0),
                Vec2::new(0.0, 1000.0),
            ],
            vec![Zone::Circle {
                centre: Vec2::new(500.0, 500.0),
                radius_m: 50.0,
            }],
            None,
        )
        .unwrap();
        assert_eq!(area.check_site(Vec2::new(-200.0, 10.0), &limits()), Ok(()));
        assert_eq!(
            area.check_site(Vec2::new(510.0, 490.0), &limits())
                .unwrap_err()
                .to_string(),
            "home (510.0 m east, 490.0 m north) is inside no-fly zone 1"
        );
        assert_eq!(
            area.check_site(Vec2::new(-1500.0, 500.0), &limits())
                .unwrap_err()
                .to_string(),
            "home is 1500 m from the area, farther than the maximum transit of 1000 m"
        );
        let small = AreaLimits {
            max_area_m2: 5e5,
            ..limits()
        };
        assert_eq!(
            area.check_site(Vec2::ZERO, &small).unwrap_err().to_string(),
            "the area is 0.992 km2, above the maximum of 0.5 km2"
        );
    }

    #[test]
    fn zones_covering_the_area_leave_nothing_to_search() {
        let inclusion = vec![
            Vec2::ZERO,
            Vec2::new(100.0, 0.0),
            Vec2::new(100.0, 100.0),
            Vec2::new(0.0, 100.0),
        ];
        // Two overlapping halves cover it; their areas sum above the area's.
        let covered = Area::new(
            inclusion.clone(),
            vec![
                square_zone(-10.0, -10.0, 70.0),
                square_zone(-10.0, 40.0, 80.0),
            ],
            None,
        )
        .unwrap();
        assert!(!fully_excluded(&covered), "the east strip x > 70 is free");
        let covered = Area::new(
            inclusion.clone(),
            vec![
                square_zone(-10.0, -10.0, 120.0),
                Zone::Circle {
                    centre: Vec2::new(50.0, 50.0),
                    radius_m: 10.0,
                },
            ],
            None,
        )
        .unwrap();
        assert_eq!(
            covered.check_site(Vec2::new(-50.0, -50.0), &limits()),
            Err(AreaError::FullyExcluded)
        );
        // Four overlapping quarters with a 1 m hole between them in the middle.
        let holed = Area::new(
            inclusion,
            vec![
                square_zone(-10.0, -10.0, 59.5),
                square_zone(50.5, -10.0, 60.0),
                square_zone(-10.0, 50.5, 60.0),
                square_zone(50.5, 50.5, 60.0),
                square_zone(-10.0, 49.0, 59.6),
            ],
            None,
        )
        .unwrap();
        assert!(!fully_excluded(&holed));
    }
}
