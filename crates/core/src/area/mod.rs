//! The search area as the team draws it: an inclusion polygon on WGS84, no-fly zones inside
//! it (polygons and circles) and an optional ceiling, from the autopilot's geofence or a file.

use crate::geo::LatLon;
use serde::{Deserialize, Serialize};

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
