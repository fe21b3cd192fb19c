//! Local-frame geometry: metres east (x) and north (y), compass bearings (0 = north, clockwise).

use serde::{Deserialize, Serialize};
use std::ops::{Add, Mul, Sub};

/// A point or a displacement in the local frame: x east, y north, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vec2 {
    pub x: f64,
    pub y: f64,
}

impl Vec2 {
    pub const ZERO: Vec2 = Vec2 { x: 0.0, y: 0.0 };

    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    pub fn length(self) -> f64 {
        self.x.hypot(self.y)
    }

    pub fn dot(self, other: Vec2) -> f64 {
        self.x * other.x + self.y * other.y
    }

    pub fn distance(self, other: Vec2) -> f64 {
        (self - other).length()
    }

    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }

    /// Unit vector of a compass bearing in degrees (0 = north, 90 = east).
    pub fn from_bearing_deg(bearing_deg: f64) -> Self {
        let (sin, cos) = bearing_deg.to_radians().sin_cos();
        Self { x: sin, y: cos }
    }

    /// Compass bearing of this displacement in degrees, in [0, 360).
    pub fn bearing_deg(self) -> f64 {
        normalize_bearing_deg(self.x.atan2(self.y).to_degrees())
    }

    /// Moves from `self` toward `target` by at most `step` metres.
    pub fn step_toward(self, target: Vec2, step: f64) -> Vec2 {
        let delta = target - self;
        let distance = delta.length();
        if distance <= step || distance == 0.0 {
            target
        } else {
            self + delta * (step / distance)
        }
    }
}

impl Add for Vec2 {
    type Output = Vec2;
    fn add(self, rhs: Vec2) -> Vec2 {
        Vec2::new(self.x + rhs.x, self.y + rhs.y)
    }
}

impl Sub for Vec2 {
    type Output = Vec2;
    fn sub(self, rhs: Vec2) -> Vec2 {
        Vec2::new(self.x - rhs.x, self.y - rhs.y)
    }
}

impl Mul<f64> for Vec2 {
    type Output = Vec2;
    fn mul(self, k: f64) -> Vec2 {
        Vec2::new(self.x * k, self.y * k)
    }
}

/// A WGS84 point: degrees, metres above mean sea level.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LatLon {
    pub lat_deg: f64,
    pub lon_deg: f64,
}

impl LatLon {
    pub fn is_valid(self) -> bool {
        self.lat_deg.is_finite()
            && self.lon_deg.is_finite()
            && (-90.0..=90.0).contains(&self.lat_deg)
            && (-180.0..=180.0).contains(&self.lon_deg)
    }
}

/// A local tangent plane at `origin` (home, the autopilot's EKF origin): WGS84 to metres east
/// and north and back, with the ellipsoid's radii of curvature at the origin. Good to
/// centimetres over the few kilometres a search covers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    pub origin: LatLon,
    metres_per_deg_lat: f64,
    metres_per_deg_lon: f64,
}

impl LocalFrame {
    pub fn new(origin: LatLon) -> Self {
        const A: f64 = 6_378_137.0;
        const E2: f64 = 6.694_379_990_14e-3;
        let phi = origin.lat_deg.to_radians();
        let w = (1.0 - E2 * phi.sin().powi(2)).sqrt();
        let meridian = A * (1.0 - E2) / (w * w * w);
        let prime_vertical = A / w;
        Self {
            origin,
            metres_per_deg_lat: meridian.to_radians(),
            metres_per_deg_lon: (prime_vertical * phi.cos()).to_radians(),
        }
    }

    pub fn to_local(&self, point: LatLon) -> Vec2 {
        Vec2::new(
            (point.lon_deg - self.origin.lon_deg) * self.metres_per_deg_lon,
            (point.lat_deg - self.origin.lat_deg) * self.metres_per_deg_lat,
        )
    }

    pub fn to_global(&self, local: Vec2) -> LatLon {
        LatLon {
            lat_deg: self.origin.lat_deg + local.y / self.metres_per_deg_lat,
            lon_deg: self.origin.lon_deg + local.x / self.metres_per_deg_lon,
        }
    }
}

/// The three frames a position crosses, and the one place that converts between them:
/// - the autopilot's local NED frame (x north, y east, z down, metres from the EKF origin,
///   which PX4 and ArduPilot set at the first GPS fix);
/// - the mission's frame (x east, y north, metres from home; altitude above home), in which
///   the search area, the geofence, distance home and fly-home are defined;
/// - WGS84, in which observers report.
///
/// Home is where the vehicle was armed (HOME_POSITION gives it on WGS84 and in the local
/// frame), so the mission's frame is the local one shifted by home's local position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionFrame {
    at_home: LocalFrame,
    /// Home in the autopilot's local frame: north, east, down.
    home_ned: [f64; 3],
}

impl MissionFrame {
    /// `home_enu` is home's place in the local frame, east and north of the EKF origin.
    pub fn new(home: LatLon, home_enu: Vec2) -> Self {
        Self::from_home_position(home, [home_enu.y, home_enu.x, 0.0])
    }

    /// From HOME_POSITION: home on WGS84 and in the local frame (north, east, down).
    pub fn from_home_position(home: LatLon, home_ned: [f64; 3]) -> Self {
        Self {
            at_home: LocalFrame::new(home),
            home_ned,
        }
    }

    /// A WGS84 point in the mission's frame.
    pub fn to_mission(&self, point: LatLon) -> Vec2 {
        self.at_home.to_local(point)
    }

    pub fn to_global(&self, position: Vec2) -> LatLon {
        self.at_home.to_global(position)
    }

    /// A local NED position as mission position and altitude above home.
    pub fn local_to_mission(&self, north: f64, east: f64, down: f64) -> (Vec2, f64) {
        let [hn, he, hd] = self.home_ned;
        (Vec2::new(east - he, north - hn), hd - down)
    }

    /// A mission position and altitude above home as local NED.
    pub fn mission_to_local(&self, position: Vec2, altitude_m: f64) -> [f64; 3] {
        let [hn, he, hd] = self.home_ned;
        [position.y + hn, position.x + he, hd - altitude_m]
    }
}

/// A bearing folded into [0, 360).
pub fn normalize_bearing_deg(bearing_deg: f64) -> f64 {
    let folded = bearing_deg.rem_euclid(360.0);
    // rem_euclid can round up to exactly 360.0 for tiny negative inputs.
    if folded >= 360.0 { 0.0 } else { folded }
}

/// Signed smallest difference `a - b` between two bearings, in (-180, 180].
pub fn bearing_difference_deg(a: f64, b: f64) -> f64 {
    let d = normalize_bearing_deg(a - b);
    if d > 180.0 { d - 360.0 } else { d }
}

/// Total length of a polyline.
pub fn path_length(points: impl IntoIterator<Item = Vec2>) -> f64 {
    let mut points = points.into_iter();
    let Some(mut previous) = points.next() else {
        return 0.0;
    };
    let mut total = 0.0;
    for point in points {
        total += previous.distance(point);
        previous = point;
    }
    total
}

/// East and north, from a list that must have exactly two numbers: serde's arrays would take
/// the first two of three, and a misplaced third coordinate would go unnoticed.
pub fn exactly_two<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<[f64; 2], D::Error> {
    let numbers = <Vec<f64> as serde::Deserialize>::deserialize(deserializer)?;
    <[f64; 2]>::try_from(numbers.as_slice()).map_err(|_| {
        serde::de::Error::invalid_length(numbers.len(), &"two numbers, east and north")
    })
}

/// [`exactly_two`] for an optional pair.
pub fn maybe_exactly_two<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<Option<[f64; 2]>, D::Error> {
    exactly_two(deserializer).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bearings_follow_the_compass() {
        assert!((Vec2::new(0.0, 1.0).bearing_deg() - 0.0).abs() < 1e-9);
        assert!((Vec2::new(1.0, 0.0).bearing_deg() - 90.0).abs() < 1e-9);
        assert!((Vec2::new(0.0, -1.0).bearing_deg() - 180.0).abs() < 1e-9);
        assert!((Vec2::new(-1.0, 0.0).bearing_deg() - 270.0).abs() < 1e-9);
        let east = Vec2::from_bearing_deg(90.0);
        assert!((east.x - 1.0).abs() < 1e-12 && east.y.abs() < 1e-12);
    }

    #[test]
    fn bearing_normalisation_and_difference() {
        assert_eq!(normalize_bearing_deg(-90.0), 270.0);
        assert_eq!(normalize_bearing_deg(720.0), 0.0);
        assert!(normalize_bearing_deg(-1e-300) < 360.0);
        assert!((bearing_difference_deg(10.0, 350.0) - 20.0).abs() < 1e-9);
        assert!((bearing_difference_deg(350.0, 10.0) + 20.0).abs() < 1e-9);
    }

    #[test]
    fn local_frame_round_trips_and_has_the_right_scale() {
        let frame = LocalFrame::new(LatLon {
            lat_deg: 47.397742,
            lon_deg: 8.545594,
        });
        let p = frame.to_global(Vec2::new(300.0, -450.0));
        let back = frame.to_local(p);
        assert!((back.x - 300.0).abs() < 1e-6 && (back.y + 450.0).abs() < 1e-6);
        // One degree of latitude is about 111.2 km at 47 deg north.
        let north = frame.to_local(LatLon {
            lat_deg: 48.397742,
            lon_deg: 8.545594,
        });
        assert!((north.y - 111_200.0).abs() < 300.0, "{north:?}");
        assert!(
            !LatLon {
                lat_deg: 91.0,
                lon_deg: 0.0
            }
            .is_valid()
        );
        assert!(
            !LatLon {
                lat_deg: f64::NAN,
                lon_deg: 0.0
            }
            .is_valid()
        );
    }

    #[test]
    fn step_toward_never_overshoots() {
        let a = Vec2::new(0.0, 0.0);
        let b = Vec2::new(3.0, 4.0);
        assert_eq!(a.step_toward(b, 10.0), b);
        let half = a.step_toward(b, 2.5);
        assert!((half.x - 1.5).abs() < 1e-12 && (half.y - 2.0).abs() < 1e-12);
        assert_eq!(path_length([a, b, a]), 10.0);
    }
}
