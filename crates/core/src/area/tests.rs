//! The area as a whole: grids, routes and the WGS84 conversion, with examples and properties.

use super::*;
use crate::geo::path_length;
use crate::planner::Cell;

fn v(points: &[(f64, f64)]) -> Vec<Vec2> {
    points.iter().map(|&(x, y)| Vec2::new(x, y)).collect()
}

/// An L: 200 m square with the north-east 100 m square cut out.
fn l_area(zones: Vec<Zone>) -> Area {
    Area::new(
        v(&[
            (0.0, 0.0),
            (200.0, 0.0),
            (200.0, 100.0),
            (100.0, 100.0),
            (100.0, 200.0),
            (0.0, 200.0),
        ]),
        zones,
        None,
    )
    .unwrap()
}

/// Every point of the leg, sampled each metre.
fn leg_points(a: Vec2, b: Vec2) -> impl Iterator<Item = Vec2> {
    let steps = (a.distance(b).ceil() as usize).max(1);
    (0..=steps).map(move |k| a + (b - a) * (k as f64 / steps as f64))
}

#[test]
fn a_rectangle_gives_todays_grid() {
    let area = Area::rectangle(Vec2::new(-50.0, 20.0), 600.0, 400.0).unwrap();
    assert!(area.is_rectangle());
    let grid = area.grid(18.0, 10.0).unwrap();
    assert_eq!(
        grid,
        Grid::new(Vec2::new(-50.0, 20.0), 600.0, 400.0, 18.0).unwrap()
    );
    assert!(!grid.is_masked() && !grid.is_turned());
    assert_eq!(area.area_m2(), 240_000.0);
    assert_eq!(area.perimeter_m(), 2000.0);
    assert_eq!(
        Area::rectangle(Vec2::ZERO, 0.0, 1.0)
            .unwrap_err()
            .to_string(),
        "the rectangle's width of 0 m must be a finite number above 0"
    );
}

#[test]
fn an_l_shaped_grid_covers_the_l_only() {
    let area = l_area(Vec::new());
    let grid = area.grid(20.0, 5.0).unwrap();
    assert!(grid.is_masked());
    // Longest side first: the south side, east.
    assert_eq!(grid.axis_bearing_deg(), 90.0);
    assert_eq!((grid.cols(), grid.rows()), (10, 10));
    assert_eq!(grid.searchable_count(), 75);
    assert!(!grid.is_searchable(Cell { col: 7, row: 7 }));
    assert!(grid.is_searchable(Cell { col: 4, row: 9 }));
    for cell in grid.searchable_cells() {
        assert!(area.contains(grid.center(cell)), "{cell:?}");
        assert_eq!(grid.center(cell), grid.geometric_center(cell));
    }
}

#[test]
fn a_zone_in_the_middle_keeps_the_look_points_away() {
    let zone = Zone::Circle {
        centre: Vec2::new(50.0, 50.0),
        radius_m: 30.0,
    };
    let area = l_area(vec![zone.clone()]);
    let margin = 10.0;
    let grid = area.grid(20.0, margin).unwrap();
    // The cells wholly inside the circle are not searched.
    assert!(!grid.is_searchable(Cell { col: 2, row: 2 }));
    for cell in grid.searchable_cells() {
        let look = grid.center(cell);
        assert!(area.contains(look), "{cell:?} {look:?}");
        assert!(zone.distance(look) >= margin - 1e-9, "{cell:?} {look:?}");
    }
    // Cells the circle only grazes are still searched, from a point moved out of the margin.
    let grazed = Cell { col: 1, row: 1 };
    assert!(grid.is_searchable(grazed));
    assert_ne!(grid.center(grazed), grid.geometric_center(grazed));
    // The area is the L minus the circle.
    let expected = 30_000.0 - std::f64::consts::PI * 900.0;
    assert!((area.area_m2() - expected).abs() < 0.01 * expected);
}

#[test]
fn a_turned_polygon_turns_its_grid() {
    // A 300 x 100 m rectangle whose long sides run toward 30 degrees.
    let along = Vec2::from_bearing_deg(30.0);
    let across = Vec2::from_bearing_deg(300.0);
    let start = Vec2::new(40.0, -20.0);
    let corners = vec![
        start,
        start + along * 300.0,
        start + along * 300.0 + across * 100.0,
        start + across * 100.0,
    ];
    let area = Area::new(corners, Vec::new(), Some(120.0)).unwrap();
    let grid = area.grid(10.0, 0.0).unwrap();
    assert!((grid.axis_bearing_deg() - 30.0).abs() < 1e-9);
    assert_eq!((grid.cols(), grid.rows()), (30, 10));
    // Aligned with the polygon, the grid has no cell outside it.
    assert_eq!(grid.searchable_count(), 300);
    assert_eq!(area.ceiling_m(), Some(120.0));
}

#[test]
fn routes_go_around_a_zone_and_stay_in_the_l() {
    let zone = Zone::Circle {
        centre: Vec2::new(50.0, 50.0),
        radius_m: 20.0,
    };
    let area = l_area(vec![zone.clone()]);
    let router = area.router(5.0);
    let (a, b) = (Vec2::new(10.0, 50.0), Vec2::new(90.0, 50.0));
    assert!(!router.clear(a, b));
    let path = router.route(a, b).unwrap();
    assert_eq!(path.last(), Some(&b));
    assert!(path.len() > 1);
    let mut from = a;
    for &p in &path {
        assert!(router.clear(from, p));
        for q in leg_points(from, p) {
            assert!(zone.distance(q) >= 5.0 - 1e-6, "{q:?}");
        }
        from = p;
    }
    // No shorter than the taut string around the grown circle (radius 25 m, ends 40 m from
    // its centre): two tangents and the arc between them.
    let length = path_length(std::iter::once(a).chain(path.iter().copied()));
    let (r, d) = (25.0f64, 40.0f64);
    let taut = 2.0 * (d * d - r * r).sqrt() + r * (std::f64::consts::PI - 2.0 * (r / d).acos());
    assert!(length >= taut, "{length} {taut}");
    assert!(length < taut * 1.03, "{length} {taut}");

    // From one arm of the L to the other: around its inner corner, never outside it.
    let (east, north) = (Vec2::new(190.0, 90.0), Vec2::new(90.0, 190.0));
    assert!(router.clear(east, north));
    let path = router.route(east, north).unwrap();
    assert!(path.len() >= 2, "{path:?}");
    let mut from = east;
    for &p in &path {
        for q in leg_points(from, p) {
            assert!(area.distance_outside(q) == 0.0, "{q:?} on {path:?}");
        }
        from = p;
    }
    // The straight leg is clear of the zone: a drone outside the L may take it.
    let outside = Vec2::new(190.0, 190.0);
    assert_eq!(router.route(outside, north), Some(vec![north]));
}

#[test]
fn a_drone_in_a_zone_is_led_out_and_a_target_in_one_is_refused() {
    let zone = Zone::Circle {
        centre: Vec2::new(50.0, 50.0),
        radius_m: 20.0,
    };
    let area = l_area(vec![zone.clone()]);
    let router = area.router(5.0);
    assert_eq!(
        router.route(Vec2::new(10.0, 10.0), Vec2::new(50.0, 60.0)),
        None
    );
    // Drifted to 2 m from the circle, inside the margin: out first, then on.
    let drifted = Vec2::new(50.0, 72.0);
    let to = Vec2::new(50.0, 10.0);
    let path = router.route(drifted, to).unwrap();
    let exit = path[0];
    assert!(!router.in_zone(exit));
    assert!(exit.distance(drifted) < 5.0, "{exit:?}");
    let mut from = exit;
    for &p in &path[1..] {
        assert!(router.clear(from, p));
        from = p;
    }
    assert_eq!(path.last(), Some(&to));
}

#[test]
fn home_outside_the_area_is_routed_in() {
    let area = l_area(vec![Zone::Circle {
        centre: Vec2::new(150.0, 50.0),
        radius_m: 20.0,
    }]);
    let router = area.router(5.0);
    // Home east of the L, the target behind the zone: around it, entering once.
    let home = Vec2::new(260.0, 50.0);
    let target = Vec2::new(110.0, 50.0);
    let path = router.route(home, target).unwrap();
    let mut from = home;
    let mut entered = false;
    for &p in &path {
        assert!(router.clear(from, p));
        for q in leg_points(from, p) {
            let inside = area.distance_outside(q) == 0.0;
            assert!(inside || !entered, "left the area again at {q:?}");
            entered |= inside;
        }
        from = p;
    }
}

#[test]
fn a_zone_across_the_l_leaves_no_path_inside() {
    let wall = Zone::Polygon(v(&[
        (-10.0, 120.0),
        (110.0, 120.0),
        (110.0, 130.0),
        (-10.0, 130.0),
    ]));
    let area = l_area(vec![wall]);
    let router = area.router(2.0);
    assert_eq!(
        router.route(Vec2::new(50.0, 50.0), Vec2::new(50.0, 190.0)),
        None
    );
}

#[test]
fn the_geographic_area_converts_through_the_mission_frame() {
    let home = LatLon {
        lat_deg: 47.397742,
        lon_deg: 8.545594,
    };
    let frame = MissionFrame::new(home, Vec2::new(3.0, -2.0));
    let corners = [
        (-100.0, -100.0),
        (400.0, -100.0),
        (400.0, 300.0),
        (-100.0, 300.0),
    ];
    let geo = GeoArea {
        inclusion: corners
            .iter()
            .map(|&(x, y)| frame.to_global(Vec2::new(x, y)))
            .collect(),
        exclusions: vec![GeoZone::Circle {
            centre: frame.to_global(Vec2::new(100.0, 100.0)),
            radius_m: 40.0,
        }],
        ceiling_m: Some(100.0),
    };
    let area = geo.to_mission(&frame).unwrap();
    for (p, &(x, y)) in area.inclusion().iter().zip(&corners) {
        assert!(p.distance(Vec2::new(x, y)) < 1e-6, "{p:?}");
    }
    assert!(area.in_no_fly(Vec2::new(100.0, 139.0), 0.0));
    assert!(area.in_no_fly(Vec2::new(100.0, 145.0), 10.0));
    assert!(!area.in_no_fly(Vec2::new(100.0, 145.0), 4.0));
    assert!(!area.contains(Vec2::new(100.0, 100.0)));
    assert!(area.contains(Vec2::new(0.0, 0.0)));
    assert!((area.distance_outside(Vec2::new(-130.0, -140.0)) - 50.0).abs() < 1e-6);
    assert!(
        area.clamp(Vec2::new(500.0, 0.0))
            .distance(Vec2::new(400.0, 0.0))
            < 1e-6
    );
    assert_eq!(area.clamp(Vec2::new(5.0, 5.0)), Vec2::new(5.0, 5.0));

    let mut bad = geo.clone();
    bad.inclusion[2].lat_deg = 95.0;
    assert!(matches!(
        bad.to_mission(&frame),
        Err(AreaError::BadLatLon { vertex: 3, .. })
    ));
    let mut bad = geo.clone();
    bad.exclusions[0] = GeoZone::Circle {
        centre: home,
        radius_m: f64::NAN,
    };
    assert!(matches!(
        bad.to_mission(&frame),
        Err(AreaError::BadRadius { zone: 1, .. })
    ));
}

#[test]
fn the_fingerprint_is_stable_and_tells_areas_apart() {
    let at = |lat_deg, lon_deg| LatLon { lat_deg, lon_deg };
    let geo = GeoArea {
        inclusion: vec![at(47.0, 8.0), at(47.0, 8.01), at(47.01, 8.01)],
        exclusions: vec![GeoZone::Circle {
            centre: at(47.005, 8.005),
            radius_m: 20.0,
        }],
        ceiling_m: None,
    };
    // The same number on every machine: a regression guard on the hashing itself.
    assert_eq!(geo.fingerprint(), 2_159_973_476_080_589_286);
    let mut moved = geo.clone();
    moved.inclusion[1].lon_deg += 1e-9;
    assert_ne!(moved.fingerprint(), geo.fingerprint());
    let mut ceiling = geo.clone();
    ceiling.ceiling_m = Some(120.0);
    assert_ne!(ceiling.fingerprint(), geo.fingerprint());
    let on_the_meridian = |lon_deg: f64| GeoArea {
        inclusion: vec![at(47.0, lon_deg), at(47.0, 0.01), at(47.01, 0.01)],
        exclusions: Vec::new(),
        ceiling_m: None,
    };
    assert_eq!(
        on_the_meridian(-0.0).fingerprint(),
        on_the_meridian(0.0).fingerprint()
    );
}
