//! The search area from a GeoJSON file (RFC 7946), as a GIS tool or a web map draws it.
//!
//! - A `Polygon` (a bare geometry, a `Feature` or a `FeatureCollection`'s feature) is the area
//!   to search; its holes (interior rings) are no-fly zones.
//! - A feature whose `properties.role` is `"no-fly"` is a no-fly zone: a `Polygon`, a
//!   `MultiPolygon` (one zone each), or a `Point` with `properties.radius_m` (a circle).
//! - `properties.ceiling_m` on the area's feature is the highest altitude above home.
//! - A `MultiPolygon` area must have exactly one part: sarpilot searches one polygon.
//!
//! Positions are `[longitude, latitude]` (RFC 7946 section 3.1.1), rings closed (the last
//! position repeats the first).

use crate::area::{GeoArea, GeoZone};
use crate::geo::LatLon;
use serde_json::Value;
use std::path::Path;

/// Larger files are refused unread: a search area is a few hundred vertices.
pub const MAX_FILE_BYTES: u64 = 4 * 1024 * 1024;

#[derive(Debug, thiserror::Error)]
pub enum AreaFileError {
    #[error("cannot read the area file {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("the area file {path} is {bytes} bytes, above the limit of {MAX_FILE_BYTES}")]
    TooLarge { path: String, bytes: u64 },
    #[error("the area file is not JSON: {0}")]
    Json(#[from] serde_json::Error),
    #[error("the area file is not a usable GeoJSON area: {0}")]
    Shape(String),
}

fn shape(reason: impl Into<String>) -> AreaFileError {
    AreaFileError::Shape(reason.into())
}

/// The area as a GeoJSON FeatureCollection that [`parse`] reads back: the area's polygon,
/// then each no-fly zone as its own feature.
pub fn to_geojson(area: &GeoArea) -> String {
    let ring = |points: &[LatLon]| {
        let mut ring: Vec<Value> = points
            .iter()
            .map(|p| serde_json::json!([p.lon_deg, p.lat_deg]))
            .collect();
        if let Some(first) = ring.first().cloned() {
            ring.push(first);
        }
        Value::Array(ring)
    };
    let mut properties = serde_json::json!({ "role": "area" });
    if let Some(ceiling) = area.ceiling_m {
        properties["ceiling_m"] = serde_json::json!(ceiling);
    }
    let mut features = vec![serde_json::json!({
        "type": "Feature",
        "properties": properties,
        "geometry": { "type": "Polygon", "coordinates": [ring(&area.inclusion)] },
    })];
    for zone in &area.exclusions {
        features.push(match zone {
            GeoZone::Polygon(points) => serde_json::json!({
                "type": "Feature",
                "properties": { "role": "no-fly" },
                "geometry": { "type": "Polygon", "coordinates": [ring(points)] },
            }),
            GeoZone::Circle { centre, radius_m } => serde_json::json!({
                "type": "Feature",
                "properties": { "role": "no-fly", "radius_m": radius_m },
                "geometry": { "type": "Point", "coordinates": [centre.lon_deg, centre.lat_deg] },
            }),
        });
    }
    serde_json::json!({ "type": "FeatureCollection", "features": features }).to_string()
}

/// Reads and parses an area file.
pub fn read(path: &Path) -> Result<GeoArea, AreaFileError> {
    let name = path.display().to_string();
    let read_error = |source| AreaFileError::Read {
        path: name.clone(),
        source,
    };
    let bytes = std::fs::metadata(path).map_err(read_error)?.len();
    if bytes > MAX_FILE_BYTES {
        return Err(AreaFileError::TooLarge { path: name, bytes });
    }
    let text = std::fs::read_to_string(path).map_err(read_error)?;
    parse(&text)
}

/// Parses GeoJSON text into the area as drawn.
pub fn parse(text: &str) -> Result<GeoArea, AreaFileError> {
    let root: Value = serde_json::from_str(text)?;
    let mut found = Found::default();
    match kind(&root)? {
        "FeatureCollection" => {
            let features = root
                .get("features")
                .and_then(Value::as_array)
                .ok_or_else(|| shape("a FeatureCollection needs a \"features\" array"))?;
            for (i, feature) in features.iter().enumerate() {
                feature_into(feature, &mut found)
                    .map_err(|e| shape(format!("feature {i}: {}", reason(e))))?;
            }
        }
        "Feature" => feature_into(&root, &mut found)?,
        _ => geometry_into(&root, Role::Area, None, &mut found)?,
    }
    let inclusion = match found.areas.len() {
        0 => return Err(shape("no area polygon (only no-fly zones)")),
        1 => found.areas.remove(0),
        n => {
            return Err(shape(format!(
                "{n} area polygons: sarpilot searches one (mark the others \"role\": \"no-fly\" or split the search)"
            )));
        }
    };
    Ok(GeoArea {
        inclusion,
        exclusions: found.exclusions,
        ceiling_m: found.ceiling_m,
    })
}

fn reason(error: AreaFileError) -> String {
    match error {
        AreaFileError::Shape(reason) => reason,
        other => other.to_string(),
    }
}

#[derive(Default)]
struct Found {
    areas: Vec<Vec<LatLon>>,
    exclusions: Vec<GeoZone>,
    ceiling_m: Option<f64>,
}

#[derive(Clone, Copy, PartialEq)]
enum Role {
    Area,
    NoFly,
}

fn kind(value: &Value) -> Result<&str, AreaFileError> {
    value
        .get("type")
        .and_then(Value::as_str)
        .ok_or_else(|| shape("a GeoJSON object needs a \"type\""))
}

fn feature_into(feature: &Value, found: &mut Found) -> Result<(), AreaFileError> {
    if kind(feature)? != "Feature" {
        return Err(shape("expected a Feature"));
    }
    let properties = feature.get("properties").filter(|p| !p.is_null());
    let role = match properties.and_then(|p| p.get("role")) {
        None => Role::Area,
        Some(Value::String(r)) if r == "area" => Role::Area,
        Some(Value::String(r)) if r == "no-fly" => Role::NoFly,
        Some(other) => {
            return Err(shape(format!(
                "\"role\" is {other}: expected \"area\" or \"no-fly\""
            )));
        }
    };
    let number = |key: &str| -> Result<Option<f64>, AreaFileError> {
        match properties.and_then(|p| p.get(key)) {
            None | Some(Value::Null) => Ok(None),
            Some(v) => v
                .as_f64()
                .filter(|v| v.is_finite() && *v > 0.0)
                .map(Some)
                .ok_or_else(|| shape(format!("\"{key}\" must be a number above 0"))),
        }
    };
    if role == Role::Area
        && let Some(ceiling) = number("ceiling_m")?
    {
        found.ceiling_m = Some(ceiling);
    }
    let geometry = feature
        .get("geometry")
        .filter(|g| !g.is_null())
        .ok_or_else(|| shape("a Feature needs a geometry"))?;
    geometry_into(geometry, role, number("radius_m")?, found)
}

fn geometry_into(
    geometry: &Value,
    role: Role,
    radius_m: Option<f64>,
    found: &mut Found,
) -> Result<(), AreaFileError> {
    let coordinates = || {
        geometry
            .get("coordinates")
            .ok_or_else(|| shape("a geometry needs \"coordinates\""))
    };
    match (kind(geometry)?, role) {
        ("Polygon", _) => polygon_into(coordinates()?, role, found),
        ("MultiPolygon", _) => {
            let parts = coordinates()?
                .as_array()
                .ok_or_else(|| shape("MultiPolygon coordinates must be an array of polygons"))?;
            if role == Role::Area && parts.len() != 1 {
                return Err(shape(format!(
                    "the area is a MultiPolygon of {} parts: sarpilot searches one polygon",
                    parts.len()
                )));
            }
            parts.iter().try_for_each(|p| polygon_into(p, role, found))
        }
        ("Point", Role::NoFly) => {
            let radius_m = radius_m
                .ok_or_else(|| shape("a no-fly Point needs \"radius_m\" in its properties"))?;
            let centre = position(coordinates()?)?;
            found.exclusions.push(GeoZone::Circle { centre, radius_m });
            Ok(())
        }
        (other, _) => Err(shape(format!(
            "a {other} cannot be an area or a no-fly zone (Polygon, MultiPolygon, or a no-fly Point with radius_m)"
        ))),
    }
}

fn polygon_into(rings: &Value, role: Role, found: &mut Found) -> Result<(), AreaFileError> {
    let rings = rings
        .as_array()
        .filter(|r| !r.is_empty())
        .ok_or_else(|| shape("a Polygon needs at least its exterior ring"))?;
    let mut rings = rings
        .iter()
        .map(ring)
        .collect::<Result<Vec<_>, _>>()?
        .into_iter();
    let exterior = rings.next().unwrap_or_default();
    match role {
        Role::Area => found.areas.push(exterior),
        Role::NoFly => found.exclusions.push(GeoZone::Polygon(exterior)),
    }
    // Holes are places not to fly over in either case.
    found.exclusions.extend(rings.map(GeoZone::Polygon));
    Ok(())
}

/// A closed linear ring, without its repeated last position.
fn ring(value: &Value) -> Result<Vec<LatLon>, AreaFileError> {
    let positions = value
        .as_array()
        .ok_or_else(|| shape("a ring must be an array of positions"))?;
    let mut points = positions
        .iter()
        .map(position)
        .collect::<Result<Vec<_>, _>>()?;
    match (points.first(), points.last()) {
        (Some(first), Some(last)) if points.len() >= 4 && first == last => {
            points.pop();
            Ok(points)
        }
        _ => Err(shape(
            "a ring needs at least 4 positions, the last the same as the first (RFC 7946 3.1.6)",
        )),
    }
}

fn position(value: &Value) -> Result<LatLon, AreaFileError> {
    let numbers = value
        .as_array()
        .filter(|a| (2..=3).contains(&a.len()))
        .ok_or_else(|| shape("a position must be [longitude, latitude] or with an altitude"))?;
    let (Some(lon_deg), Some(lat_deg)) = (numbers[0].as_f64(), numbers[1].as_f64()) else {
        return Err(shape("a position's coordinates must be numbers"));
    };
    let point = LatLon { lat_deg, lon_deg };
    if !point.is_valid() {
        return Err(shape(format!(
            "position [{lon_deg}, {lat_deg}] is not a longitude and latitude"
        )));
    }
    Ok(point)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SQUARE: &str = "[[8.0, 47.0], [8.01, 47.0], [8.01, 47.01], [8.0, 47.01], [8.0, 47.0]]";

    #[test]
    fn a_polygon_with_a_hole_is_an_area_with_a_no_fly_zone() {
        let hole = "[[8.004, 47.004], [8.006, 47.004], [8.006, 47.006], [8.004, 47.004]]";
        let text = format!(r#"{{"type": "Polygon", "coordinates": [{SQUARE}, {hole}]}}"#);
        let area = parse(&text).unwrap();
        assert_eq!(area.inclusion.len(), 4);
        assert_eq!(
            area.inclusion[1],
            LatLon {
                lat_deg: 47.0,
                lon_deg: 8.01
            }
        );
        assert!(matches!(&area.exclusions[..], [GeoZone::Polygon(p)] if p.len() == 3));
    }

    #[test]
    fn features_mark_no_fly_zones_circles_and_the_ceiling() {
        let text = format!(
            r#"{{"type": "FeatureCollection", "features": [
                {{"type": "Feature", "properties": {{"ceiling_m": 60}},
                  "geometry": {{"type": "Polygon", "coordinates": [{SQUARE}]}}}},
                {{"type": "Feature", "properties": {{"role": "no-fly", "radius_m": 40}},
                  "geometry": {{"type": "Point", "coordinates": [8.005, 47.005]}}}}
            ]}}"#
        );
        let area = parse(&text).unwrap();
        assert_eq!(area.ceiling_m, Some(60.0));
        assert!(matches!(
            area.exclusions[..],
            [GeoZone::Circle { radius_m, .. }] if radius_m == 40.0
        ));
    }

    #[test]
    fn what_is_written_reads_back_the_same() {
        let at = |lat_deg: f64, lon_deg: f64| LatLon { lat_deg, lon_deg };
        let area = GeoArea {
            inclusion: vec![
                at(47.0, 8.0),
                at(47.0, 8.01),
                at(47.01, 8.01),
                at(47.01, 8.0),
            ],
            exclusions: vec![
                GeoZone::Polygon(vec![
                    at(47.004, 8.004),
                    at(47.004, 8.006),
                    at(47.006, 8.006),
                ]),
                GeoZone::Circle {
                    centre: at(47.002, 8.002),
                    radius_m: 25.0,
                },
            ],
            ceiling_m: Some(80.0),
        };
        assert_eq!(parse(&to_geojson(&area)).unwrap(), area);
    }

    #[test]
    fn bad_files_say_what_is_wrong() {
        let cases = [
            ("{", "not JSON"),
            (
                r#"{"type": "Point", "coordinates": [8, 47]}"#,
                "cannot be an area",
            ),
            (
                r#"{"type": "Polygon", "coordinates": [[[8, 47], [8.1, 47], [8, 47]]]}"#,
                "at least 4 positions",
            ),
            (
                r#"{"type": "Polygon", "coordinates": [[[8, 47], [8.1, 47], [8.1, 95], [8, 47]]]}"#,
                "not a longitude and latitude",
            ),
            (
                r#"{"type": "Feature", "properties": {"role": "no-fly"}, "geometry": {"type": "Point", "coordinates": [8, 47]}}"#,
                "radius_m",
            ),
            (
                r#"{"type": "Feature", "properties": {"role": "no-fly"}, "geometry": {"type": "Polygon", "coordinates": [[[8, 47], [8.1, 47], [8.1, 47.1], [8, 47]]]}}"#,
                "no area polygon",
            ),
        ];
        for (text, expected) in cases {
            let error = parse(text).unwrap_err().to_string();
            assert!(error.contains(expected), "{text}: {error}");
        }
        let two = format!(r#"{{"type": "MultiPolygon", "coordinates": [[{SQUARE}], [{SQUARE}]]}}"#);
        assert!(parse(&two).unwrap_err().to_string().contains("2 parts"));
    }
}
