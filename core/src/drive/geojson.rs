//! `route.geojson`: a LineString (bare, in a Feature, or the one LineString of a
//! FeatureCollection) whose coordinates are [x_m, y_m] in the map frame.

use std::path::Path;

use nalgebra::Point2;
use serde_json::Value;

use super::DriveError;
use super::tables::check_route;

/// Reads the route from `route.geojson`; `path` names the file in errors.
pub(super) fn parse_route(bytes: &[u8], path: &Path) -> Result<Vec<Point2<f64>>, DriveError> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let json: Value = serde_json::from_slice(bytes).map_err(|e| {
        // serde_json's message ends with " at line L column C"; the line goes in front.
        let message = e.to_string();
        let message = message.split(" at line ").next().unwrap_or(&message).to_string();
        DriveError::at_line(path.to_path_buf(), e.line(), format!("{message} (column {})", e.column()))
    })?;
    let bad = |message: String| DriveError::in_file(path.to_path_buf(), message);
    let kind = |v: &Value| v.get("type").and_then(Value::as_str).map(str::to_owned);
    let is_line = |g: &&Value| kind(g).as_deref() == Some("LineString");
    let mut lines: Vec<&Value> = Vec::new();
    match kind(&json).as_deref() {
        Some("FeatureCollection") => {
            let Some(features) = json.get("features").and_then(Value::as_array) else {
                return Err(bad("FeatureCollection has no `features` array".into()));
            };
            lines.extend(features.iter().filter_map(|f| f.get("geometry")).filter(is_line));
        }
        Some("Feature") => lines.extend(json.get("geometry").filter(is_line)),
        Some("LineString") => lines.push(&json),
        other => {
            return Err(bad(format!("expected a LineString, Feature or FeatureCollection, found type {other:?}")));
        }
    }
    let [line] = lines.as_slice() else {
        return Err(bad(format!("expected exactly one LineString route, found {}", lines.len())));
    };
    let Some(coordinates) = line.get("coordinates").and_then(Value::as_array) else {
        return Err(bad("the LineString has no `coordinates` array".into()));
    };
    let mut route = Vec::with_capacity(coordinates.len());
    for (i, c) in coordinates.iter().enumerate() {
        let xy = c.as_array().map(Vec::as_slice).unwrap_or_default();
        match xy {
            [x, y, ..] if x.is_number() && y.is_number() => {
                route.push(Point2::new(x.as_f64().unwrap_or(f64::NAN), y.as_f64().unwrap_or(f64::NAN)));
            }
            _ => return Err(bad(format!("coordinate {i} is not [x_m, y_m]"))),
        }
    }
    check_route(&route, path)?;
    Ok(route)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_feature_collection_line_string_is_read_in_the_map_frame() {
        let text = r#"{"type": "FeatureCollection", "features": [
            {"type": "Feature", "properties": {"name": "caf\u00e9 \"route\""}, "geometry": null},
            {"type": "Feature", "properties": {}, "geometry":
                {"type": "LineString", "coordinates": [[0, 0], [10.5, -2e1, 0], [20, 3]]}}
        ]}"#;
        let route = parse_route(text.as_bytes(), Path::new("route.geojson")).unwrap();
        assert_eq!(route, [Point2::new(0.0, 0.0), Point2::new(10.5, -20.0), Point2::new(20.0, 3.0)]);
        let bare = r#"{"type":"LineString","coordinates":[[1,2],[3,4]]}"#;
        assert_eq!(parse_route(bare.as_bytes(), Path::new("r")).unwrap().len(), 2);
    }

    #[test]
    fn syntax_errors_name_the_line_and_shape_errors_the_file() {
        let text = "{\"type\": \"LineString\",\n \"coordinates\": [[1, 2], [3, oops]]}";
        let msg = parse_route(text.as_bytes(), Path::new("route.geojson")).unwrap_err().to_string();
        assert!(msg.starts_with("route.geojson line 2: expected value"), "{msg}");
        let one = r#"{"type":"Feature","geometry":{"type":"LineString","coordinates":[[1,2]]}}"#;
        let msg = parse_route(one.as_bytes(), Path::new("route.geojson")).unwrap_err().to_string();
        assert!(msg.contains("at least 2 points, found 1"), "{msg}");
        let deep = "[".repeat(10_000);
        assert!(parse_route(deep.as_bytes(), Path::new("r")).is_err());
    }
}
