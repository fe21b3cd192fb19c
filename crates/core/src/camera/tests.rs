use super::*;

const H: f64 = 20.0;

fn camera() -> Camera {
    Camera {
        intrinsics: Intrinsics::from_horizontal_fov(640, 512, 60.0),
        uncertainty: Uncertainty {
            height_m: 0.0,
            attitude_rad: 0.0,
            pixel_px: 0.0,
        },
        min_depression_deg: 5.0,
    }
}

fn mount(roll: f64, pitch: f64, yaw: f64) -> Pointing {
    Pointing::Mount(Attitude::from_degrees(roll, pitch, yaw).rotation())
}

fn pose(attitude: Attitude) -> Pose {
    Pose {
        position: Vec2::new(10.0, 20.0),
        height_m: H,
        attitude,
    }
}

fn close(a: Vec2, b: Vec2) -> bool {
    a.distance(b) < 1e-9
}

#[test]
fn nadir_the_centre_is_below_and_the_image_top_is_the_nose() {
    let c = camera();
    let i = c.intrinsics;
    let nadir = mount(0.0, -90.0, 0.0);
    let level_north = pose(Attitude::default());
    let centre = c.geolocate([i.cx, i.cy], &level_north, &nadir).unwrap();
    assert!(close(centre.position, Vec2::new(10.0, 20.0)), "{centre:?}");
    assert!((centre.depression_deg - 90.0).abs() < 1e-9);
    assert!((centre.range_m - H).abs() < 1e-9);
    // 10 deg right of the centre is 20 tan 10 = 3.5265 m east; 10 deg down the image is as
    // far south (behind the nose).
    let t = 10f64.to_radians().tan();
    let right = c
        .geolocate([i.cx + i.fx * t, i.cy], &level_north, &nadir)
        .unwrap();
    assert!(
        (right.position.x - (10.0 + 3.526_539)).abs() < 1e-5,
        "{right:?}"
    );
    assert!((right.position.y - 20.0).abs() < 1e-9);
    let down = c
        .geolocate([i.cx, i.cy + i.fy * t], &level_north, &nadir)
        .unwrap();
    assert!(
        (down.position.y - (20.0 - 3.526_539)).abs() < 1e-5,
        "{down:?}"
    );
    assert!((down.position.x - 10.0).abs() < 1e-9);
    // Heading east, the image's top is east: the bottom is west.
    let east = pose(Attitude::from_degrees(0.0, 0.0, 90.0));
    let down = c.geolocate([i.cx, i.cy + i.fy * t], &east, &nadir).unwrap();
    assert!(
        (down.position.x - (10.0 - 3.526_539)).abs() < 1e-5,
        "{down:?}"
    );
    assert!((down.position.y - 20.0).abs() < 1e-9);
}

#[test]
fn a_mount_tilted_forward_looks_ahead_of_the_vehicle() {
    let mut c = camera();
    let i = c.intrinsics;
    // 30 deg forward of nadir, heading east: the centre is 20 / tan 60 = 11.547 m east.
    let tilted = mount(0.0, -60.0, 0.0);
    let heading_east = pose(Attitude::from_degrees(0.0, 0.0, 90.0));
    let g = c.geolocate([i.cx, i.cy], &heading_east, &tilted).unwrap();
    assert!((g.position.x - (10.0 + 11.547_005)).abs() < 1e-5, "{g:?}");
    assert!((g.position.y - 20.0).abs() < 1e-9);
    assert!((g.depression_deg - 60.0).abs() < 1e-9);
    assert!((g.range_m - 23.094_011).abs() < 1e-5);
    // One degree of attitude error: along = h dδ / sin²60 = 20 x 0.0174533 / 0.75; across =
    // range x dδ.
    c.uncertainty.attitude_rad = 1f64.to_radians();
    let g = c.geolocate([i.cx, i.cy], &heading_east, &tilted).unwrap();
    assert!((g.sigma_m - 0.465_421).abs() < 1e-5, "{g:?}");
    assert!((g.sigma_cross_m - 0.403_067).abs() < 1e-5, "{g:?}");
    // A metre of height error moves it along by ground distance / h = 0.57735 m.
    c.uncertainty = Uncertainty {
        height_m: 1.0,
        attitude_rad: 0.0,
        pixel_px: 0.0,
    };
    let g = c.geolocate([i.cx, i.cy], &heading_east, &tilted).unwrap();
    assert!((g.sigma_m - 0.577_350).abs() < 1e-5, "{g:?}");
    // A mount yawed 90 deg right looks south when the vehicle heads east.
    let right = mount(0.0, -60.0, 90.0);
    let g = c.geolocate([i.cx, i.cy], &heading_east, &right).unwrap();
    assert!((g.position.y - (20.0 - 11.547_005)).abs() < 1e-5, "{g:?}");
    assert!((g.position.x - 10.0).abs() < 1e-6);
}

#[test]
fn a_rolled_vehicle_swings_a_fixed_camera_away_from_the_low_wing() {
    let c = camera();
    let i = c.intrinsics;
    let nadir = mount(0.0, -90.0, 0.0);
    // Right wing down 10 deg, heading north: the camera's axis swings west, 20 tan 10.
    let rolled = pose(Attitude::from_degrees(10.0, 0.0, 0.0));
    let g = c.geolocate([i.cx, i.cy], &rolled, &nadir).unwrap();
    assert!((g.position.x - (10.0 - 3.526_539)).abs() < 1e-5, "{g:?}");
    assert!((g.position.y - 20.0).abs() < 1e-9);
    assert!((g.depression_deg - 80.0).abs() < 1e-9);
    // Nose down 10 deg: the axis swings back (south).
    let pitched = pose(Attitude::from_degrees(0.0, -10.0, 0.0));
    let g = c.geolocate([i.cx, i.cy], &pitched, &nadir).unwrap();
    assert!((g.position.y - (20.0 - 3.526_539)).abs() < 1e-5, "{g:?}");
}

#[test]
fn a_gimbal_keeps_the_horizon_whatever_the_vehicle_does() {
    let c = camera();
    let i = c.intrinsics;
    // Pitch -90 deg as a quaternion, yaw from the vehicle's heading.
    let half = (-45f64).to_radians();
    let q = [half.cos(), 0.0, half.sin(), 0.0];
    let rotation = Rotation::from_quaternion(q).unwrap();
    let euler = Attitude::from_degrees(0.0, -90.0, 0.0).rotation();
    for r in 0..3 {
        for k in 0..3 {
            assert!((rotation.0[r][k] - euler.0[r][k]).abs() < 1e-12);
        }
    }
    let gimbal = Pointing::Gimbal {
        rotation,
        yaw_from_north: false,
    };
    let rolled_east = pose(Attitude::from_degrees(20.0, -8.0, 90.0));
    let g = c.geolocate([i.cx, i.cy], &rolled_east, &gimbal).unwrap();
    assert!(close(g.position, Vec2::new(10.0, 20.0)), "{g:?}");
    // The image's top follows the heading (east): its bottom is west.
    let t = 10f64.to_radians().tan();
    let g = c
        .geolocate([i.cx, i.cy + i.fy * t], &rolled_east, &gimbal)
        .unwrap();
    assert!((g.position.x - (10.0 - 3.526_539)).abs() < 1e-5, "{g:?}");
    // From north, the heading does not matter: the bottom is south.
    let absolute = Pointing::Gimbal {
        rotation,
        yaw_from_north: true,
    };
    let g = c
        .geolocate([i.cx, i.cy + i.fy * t], &rolled_east, &absolute)
        .unwrap();
    assert!((g.position.y - (20.0 - 3.526_539)).abs() < 1e-5, "{g:?}");
    assert!(Rotation::from_quaternion([0.0; 4]).is_none());
    assert!(Rotation::from_quaternion([f64::NAN, 0.0, 0.0, 0.0]).is_none());
}

#[test]
fn rays_at_or_above_the_horizon_and_grazing_ones_are_refused() {
    let c = camera();
    let i = c.intrinsics;
    let level = pose(Attitude::default());
    let forward = mount(0.0, 0.0, 0.0);
    assert_eq!(
        c.geolocate([i.cx, i.cy], &level, &forward),
        Err(GeolocationError::AboveHorizon { elevation_deg: 0.0 })
    );
    // The image's upper half is sky.
    match c.geolocate([i.cx, 0.0], &level, &forward) {
        Err(GeolocationError::AboveHorizon { elevation_deg }) => {
            assert!(elevation_deg > 20.0, "{elevation_deg}")
        }
        other => panic!("{other:?}"),
    }
    let grazing = mount(0.0, -3.0, 0.0);
    assert!(matches!(
        c.geolocate([i.cx, i.cy], &level, &grazing),
        Err(GeolocationError::TooShallow { .. })
    ));
    // A nadir camera pitched up past the horizon by a 95 deg nose-up vehicle.
    let nadir = mount(0.0, -90.0, 0.0);
    let looping = pose(Attitude::from_degrees(0.0, 95.0, 0.0));
    assert!(matches!(
        c.geolocate([i.cx, i.cy], &looping, &nadir),
        Err(GeolocationError::AboveHorizon { .. })
    ));
    let on_ground = Pose {
        height_m: 0.2,
        ..level
    };
    assert!(matches!(
        c.geolocate([i.cx, i.cy], &on_ground, &nadir),
        Err(GeolocationError::TooLow { .. })
    ));
    assert_eq!(
        c.geolocate([f64::NAN, i.cy], &level, &nadir),
        Err(GeolocationError::NotFinite)
    );
}

#[test]
fn projecting_a_ground_point_and_placing_its_pixel_round_trip() {
    let c = camera();
    let tilted = mount(2.0, -70.0, 5.0);
    let p = pose(Attitude::from_degrees(4.0, -6.0, 33.0));
    for ground in [Vec2::new(14.0, 28.0), Vec2::new(18.0, 24.0)] {
        let pixel = c.project(ground, &p, &tilted).unwrap();
        assert!(c.intrinsics.contains(pixel), "{pixel:?}");
        let back = c.geolocate(pixel, &p, &tilted).unwrap();
        assert!(back.position.distance(ground) < 1e-9, "{back:?}");
    }
    // Behind the camera: no pixel.
    let forward = mount(0.0, 0.0, 0.0);
    let level = pose(Attitude::default());
    assert!(c.project(Vec2::new(10.0, 0.0), &level, &forward).is_none());
}

#[test]
fn the_pixel_size_counts_toward_the_uncertainty() {
    let mut c = camera();
    let i = c.intrinsics;
    c.uncertainty.pixel_px = 1.0;
    let nadir = mount(0.0, -90.0, 0.0);
    let g = c
        .geolocate([i.cx, i.cy], &pose(Attitude::default()), &nadir)
        .unwrap();
    // One pixel of a 640 px, 60 deg image at 20 m straight down: 20 / fx.
    let expected = H / i.fx;
    assert!((g.sigma_m - expected).abs() < 1e-9, "{g:?}");
    assert!((g.sigma_cross_m - expected).abs() < 1e-9, "{g:?}");
}
