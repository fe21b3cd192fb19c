//! The area as a whole: grids, routes and the WGS84 conversion, with examples and properties.

use super::*;
use crate::geo::path_length;
use crate::planner::Cell;
use proptest::prelude::*;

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
        // Looked at from 3 m nearer each side that is the L's boundary, as a rectangle's edge
        // cells are: survivors stop on the boundary.
        let outside = |dc: i64, dr: i64| {
            let (c, r) = (i64::from(cell.col) + dc, i64::from(cell.row) + dr);
            !(0..10).contains(&c)
                || !(0..10).contains(&r)
                || !grid.is_searchable(Cell {
                    col: c as u32,
                    row: r as u32,
                })
        };
        let shift = |low: bool, high: bool| match (low, high) {
            (true, false) => -3.0,
            (false, true) => 3.0,
            _ => 0.0,
        };
        let expected = grid.geometric_center(cell)
            + Vec2::new(
                shift(outside(-1, 0), outside(1, 0)),
                shift(outside(0, -1), outside(0, 1)),
            );
        assert!(
            grid.center(cell).distance(expected) < 1e-9,
            "{cell:?} {:?} {expected:?}",
            grid.center(cell)
        );
    }
}

#[test]
fn an_edge_cell_is_looked_at_from_nearer_the_boundary_not_nearer_a_zone() {
    // A zone hugging the L's west side at mid-height, 40 m from it.
    let zone = Zone::Circle {
        centre: Vec2::new(80.0, 150.0),
        radius_m: 15.0,
    };
    let area = l_area(vec![zone.clone()]);
    let grid = area.grid(20.0, 10.0).unwrap();
    // On the south edge: 3 m south of the cell's centre, still inside.
    let south = Cell { col: 4, row: 0 };
    assert_eq!(grid.center(south), Vec2::new(90.0, 7.0));
    // The south-west corner: toward both sides.
    assert_eq!(grid.center(Cell { col: 0, row: 0 }), Vec2::new(7.0, 7.0));
    // Next to the zone, away from any boundary: where the margin puts it, not nearer.
    for cell in grid.searchable_cells() {
        assert!(zone.distance(grid.center(cell)) >= 10.0 - 1e-9, "{cell:?}");
        assert!(area.contains(grid.center(cell)), "{cell:?}");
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

/// A polygon star-shaped about the origin: vertices at increasing angles (each gap under half
/// a turn), so that it never crosses itself.
fn star_polygon() -> impl Strategy<Value = Vec<Vec2>> {
    prop::collection::vec((0.2f64..1.0, 40.0f64..300.0), 3..40).prop_map(|spokes| {
        let total: f64 = spokes.iter().map(|s| s.0).sum();
        let mut angle = 0.0;
        spokes
            .iter()
            .map(|&(gap, radius)| {
                angle += gap / total * std::f64::consts::TAU * 0.999;
                Vec2::new(angle.cos(), angle.sin()) * radius
            })
            .collect()
    })
}

fn zones() -> impl Strategy<Value = Vec<Zone>> {
    let circle =
        (-200.0f64..200.0, -200.0f64..200.0, 5.0f64..50.0).prop_map(|(x, y, r)| Zone::Circle {
            centre: Vec2::new(x, y),
            radius_m: r,
        });
    let triangle = (-200.0f64..200.0, -200.0f64..200.0, 10.0f64..60.0).prop_map(|(x, y, s)| {
        Zone::Polygon(vec![
            Vec2::new(x, y),
            Vec2::new(x + s, y),
            Vec2::new(x + s / 3.0, y + s / 2.0),
            Vec2::new(x, y + s),
        ])
    });
    prop::collection::vec(prop_oneof![circle, triangle], 0..4)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn look_points_are_inside_and_clear_of_the_zones(
        inclusion in star_polygon(),
        zones in zones(),
        cell in 12.0f64..30.0,
        margin in 0.0f64..15.0,
    ) {
        let area = Area::new(inclusion, zones, None).unwrap();
        let Ok(grid) = area.grid(cell, margin) else {
            // Only a grid the zones leave nothing of is refused.
            prop_assert_eq!(
                area.grid(cell, margin),
                Err(AreaError::NoSearchableCell { cell_m: cell })
            );
            return Ok(());
        };
        let router = area.router(margin);
        for c in grid.searchable_cells() {
            let look = grid.center(c);
            prop_assert!(area.distance_outside(look) < 1e-6, "{c:?} {look:?}");
            prop_assert!(!area.in_no_fly(look, margin - 1e-6), "{c:?} {look:?}");
            prop_assert!(!router.in_zone(look));
        }
        // No cell well inside the area and well clear of the zones is lost.
        let diagonal = cell * std::f64::consts::SQRT_2;
        for index in 0..grid.cell_count() {
            let c = grid.cell_at_index(index);
            let centre = grid.geometric_center(c);
            let (q, d, _) = polygon::nearest_on_boundary(area.inclusion(), centre);
            let deep = area.distance_outside(centre) == 0.0 && d > diagonal && q.is_finite();
            if deep && !area.in_no_fly(centre, margin * 1.1 + diagonal) {
                prop_assert!(grid.is_searchable(c), "{c:?} lost");
            }
        }
    }

    #[test]
    fn routes_between_look_points_are_clear_and_stay_inside(
        inclusion in star_polygon(),
        zones in zones(),
        margin in 0.0f64..10.0,
        picks in prop::collection::vec((0usize..10_000, 0usize..10_000), 6),
    ) {
        let area = Area::new(inclusion, zones, None).unwrap();
        let Ok(grid) = area.grid(20.0, margin) else { return Ok(()) };
        let router = area.router(margin);
        let cells: Vec<Cell> = grid.searchable_cells().collect();
        for (i, j) in picks {
            let (a, b) = (grid.center(cells[i % cells.len()]), grid.center(cells[j % cells.len()]));
            let Some(path) = router.route(a, b) else { continue };
            prop_assert_eq!(path.last(), Some(&b));
            let mut from = a;
            for &p in &path {
                prop_assert!(router.clear(from, p), "{from:?} -> {p:?} in {path:?}");
                for q in leg_points(from, p) {
                    prop_assert!(area.distance_outside(q) < 1e-6, "{q:?} outside, on {path:?}");
                }
                from = p;
            }
        }
    }

    #[test]
    fn any_vertex_list_is_either_refused_or_a_simple_counter_clockwise_polygon(
        points in prop::collection::vec(
            (prop_oneof![Just(f64::NAN), -100.0f64..100.0], -100.0f64..100.0), 0..12),
    ) {
        let vertices: Vec<Vec2> = points.iter().map(|&(x, y)| Vec2::new(x, y)).collect();
        if let Ok(area) = Area::new(vertices, Vec::new(), None) {
            prop_assert!(polygon::signed_area(area.inclusion()) > 0.0);
            prop_assert!(polygon::self_intersection(area.inclusion()).is_none());
            prop_assert!(area.area_m2() > 0.0);
        }
    }

    #[test]
    fn any_fence_is_read_or_refused(
        items in prop::collection::vec(
            prop_oneof![
                (any::<bool>(), 0u16..6, -1.0f64..1.0).prop_map(|(inclusion, vertex_count, d)| {
                    FenceItem::Vertex {
                        inclusion,
                        vertex_count,
                        point: LatLon { lat_deg: 47.0 + d * 1e-3, lon_deg: 8.0 + d * 1e-3 },
                    }
                }),
                (any::<bool>(), -10.0f64..100.0).prop_map(|(inclusion, radius_m)| {
                    FenceItem::Circle {
                        inclusion,
                        centre: LatLon { lat_deg: 47.0, lon_deg: 8.0 },
                        radius_m,
                    }
                }),
                Just(FenceItem::Other { command: 5000 }),
            ],
            0..20,
        ),
    ) {
        if let Ok(area) = GeoArea::from_fence(&items) {
            prop_assert!(area.inclusion.len() >= 3);
        }
    }
}

#[test]
fn zz_timing() {
    let spokes = 30;
    let inclusion: Vec<Vec2> = (0..spokes)
        .map(|k| {
            let radius = if k % 2 == 0 { 650.0 } else { 493.0 };
            Vec2::from_bearing_deg(f64::from(k) * 360.0 / f64::from(spokes)) * radius
        })
        .collect();
    let mut zones: Vec<Zone> = (0..6)
        .map(|k| Zone::Circle {
            centre: Vec2::from_bearing_deg(f64::from(k) * 60.0) * 280.0,
            radius_m: 25.0 + 5.0 * f64::from(k),
        })
        .collect();
    for k in 0..4 {
        let c = Vec2::from_bearing_deg(30.0 + f64::from(k) * 90.0) * 150.0;
        zones.push(Zone::Polygon(vec![
            c + Vec2::new(-30.0, -30.0),
            c + Vec2::new(30.0, -30.0),
            c + Vec2::new(30.0, 30.0),
            c + Vec2::new(-30.0, 30.0),
        ]));
    }
    let area = Area::new(inclusion, zones, None).unwrap();
    eprintln!("area {}", area.area_m2());
    for _ in 0..3 {
        let t = std::time::Instant::now();
        let grid = area.grid(18.0, 10.0).unwrap();
        let t1 = t.elapsed();
        let router = area.router(10.0);
        let t2 = t.elapsed();
        let r = router
            .route(Vec2::new(-450.0, 10.0), Vec2::new(450.0, -10.0))
            .unwrap();
        let t3 = t.elapsed();
        eprintln!(
            "grid {:?} ({} of {}) router {:?} route {:?} {} nodes {}",
            t1,
            grid.searchable_count(),
            grid.cell_count(),
            t2 - t1,
            t3 - t2,
            r.len(),
            router.node_count()
        );
    }
}

#[test]
fn zz_stats() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let (mut none, mut direct, mut bent, mut bugs) = (0, 0, 0, 0);
    for _ in 0..400 {
        let inc = star_polygon().new_tree(&mut runner).unwrap().current();
        let z = zones().new_tree(&mut runner).unwrap().current();
        let area = Area::new(inc, z, None).unwrap();
        let Ok(grid) = area.grid(20.0, 5.0) else {
            continue;
        };
        let router = area.router(5.0);
        let cells: Vec<Cell> = grid.searchable_cells().collect();
        for k in 0..10 {
            let a = grid.center(cells[(k * 7919) % cells.len()]);
            let b = grid.center(cells[(k * 104729 + 3) % cells.len()]);
            let home = Vec2::from_bearing_deg(k as f64 * 36.0) * 400.0;
            if !router.in_zone(home) {
                match router.route(home, b) {
                    None => eprintln!(
                        "HOME none {home:?} -> {b:?} in {:?} zones {:?}",
                        area.inclusion(),
                        area.exclusions()
                    ),
                    Some(path) => {
                        let mut from = home;
                        let mut entered = false;
                        for &p in &path {
                            assert!(router.clear(from, p));
                            for q in leg_points(from, p) {
                                let inside = area.distance_outside(q) < 1e-6;
                                if !inside && entered {
                                    eprintln!("HOME left again {home:?} -> {b:?} {path:?}");
                                    break;
                                }
                                entered |= inside;
                            }
                            from = p;
                        }
                    }
                }
            }
            match router.route(a, b) {
                None => {
                    none += 1;
                    let (lo, hi) = area.bounds();
                    let w = (hi.x - lo.x).ceil() as usize + 1;
                    let h = (hi.y - lo.y).ceil() as usize + 1;
                    let free = |i: usize, j: usize| {
                        let p = lo + Vec2::new(i as f64, j as f64);
                        area.distance_outside(p) == 0.0 && !router.in_zone(p)
                    };
                    let pix = |p: Vec2| {
                        (
                            ((p.x - lo.x).round()) as usize,
                            ((p.y - lo.y).round()) as usize,
                        )
                    };
                    let (s0, t0) = (pix(a), pix(b));
                    let mut seen = vec![false; w * h];
                    let mut stack = vec![s0];
                    seen[s0.1 * w + s0.0] = true;
                    let mut found = false;
                    while let Some((i, j)) = stack.pop() {
                        if (i, j) == t0 {
                            found = true;
                            break;
                        }
                        for (di, dj) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                            let (ni, nj) = (i as i64 + di, j as i64 + dj);
                            if ni < 0 || nj < 0 || ni as usize >= w || nj as usize >= h {
                                continue;
                            }
                            let (ni, nj) = (ni as usize, nj as usize);
                            if !seen[nj * w + ni] && free(ni, nj) {
                                seen[nj * w + ni] = true;
                                stack.push((ni, nj));
                            }
                        }
                    }
                    if found {
                        bugs += 1;
                        eprintln!(
                            "BUG? {a:?} -> {b:?} in {:?} zones {:?}",
                            area.inclusion(),
                            area.exclusions()
                        );
                    }
                }
                Some(p) if p.len() == 1 => direct += 1,
                Some(_) => bent += 1,
            }
        }
    }
    eprintln!("none {none} direct {direct} bent {bent} bugs {bugs}");
}
