//! `route.geojson`: a LineString (bare, in a Feature, or the one LineString of a
//! FeatureCollection) whose coordinates are [x_m, y_m] in the map frame. A small JSON reader
//! is enough for that and keeps the crate free of a JSON dependency.

use std::path::Path;

use nalgebra::Point2;

use super::DriveError;
use super::meta::line_of;
use super::tables::check_route;

/// Nesting deeper than this is refused (GeoJSON routes need four levels).
const MAX_DEPTH: usize = 64;

/// A parsed JSON value.
#[derive(Debug, Clone, PartialEq)]
enum Json {
    Null,
    Bool(bool),
    Number(f64),
    Text(String),
    Array(Vec<Json>),
    Object(Vec<(String, Json)>),
}

impl Json {
    fn get(&self, key: &str) -> Option<&Json> {
        match self {
            Self::Object(members) => members.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }

    fn kind(&self) -> Option<&str> {
        match self.get("type") {
            Some(Self::Text(t)) => Some(t),
            _ => None,
        }
    }
}

/// Recursive-descent JSON reader over bytes; errors carry the byte offset.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn fail<T>(&self, message: impl Into<String>) -> Result<T, (usize, String)> {
        Err((self.at, message.into()))
    }

    fn skip_space(&mut self) {
        while matches!(self.bytes.get(self.at), Some(b' ' | b'\t' | b'\n' | b'\r')) {
            self.at += 1;
        }
    }

    fn expect(&mut self, literal: &[u8]) -> Result<(), (usize, String)> {
        if self.bytes.get(self.at..).is_some_and(|rest| rest.starts_with(literal)) {
            self.at += literal.len();
            Ok(())
        } else {
            self.fail(format!("expected `{}`", String::from_utf8_lossy(literal)))
        }
    }

    fn value(&mut self, depth: usize) -> Result<Json, (usize, String)> {
        if depth > MAX_DEPTH {
            return self.fail(format!("nested deeper than {MAX_DEPTH} levels"));
        }
        self.skip_space();
        match self.bytes.get(self.at) {
            None => self.fail("unexpected end of file"),
            Some(b'n') => self.expect(b"null").map(|()| Json::Null),
            Some(b't') => self.expect(b"true").map(|()| Json::Bool(true)),
            Some(b'f') => self.expect(b"false").map(|()| Json::Bool(false)),
            Some(b'"') => self.string().map(Json::Text),
            Some(b'[') => {
                self.at += 1;
                let mut items = Vec::new();
                self.skip_space();
                if self.bytes.get(self.at) == Some(&b']') {
                    self.at += 1;
                    return Ok(Json::Array(items));
                }
                loop {
                    items.push(self.value(depth + 1)?);
                    if self.separator(b']')? {
                        return Ok(Json::Array(items));
                    }
                }
            }
            Some(b'{') => {
                self.at += 1;
                let mut members = Vec::new();
                self.skip_space();
                if self.bytes.get(self.at) == Some(&b'}') {
                    self.at += 1;
                    return Ok(Json::Object(members));
                }
                loop {
                    self.skip_space();
                    if self.bytes.get(self.at) != Some(&b'"') {
                        return self.fail("expected a member name in double quotes");
                    }
                    let key = self.string()?;
                    self.skip_space();
                    self.expect(b":")?;
                    members.push((key, self.value(depth + 1)?));
                    if self.separator(b'}')? {
                        return Ok(Json::Object(members));
                    }
                }
            }
            Some(b'-' | b'0'..=b'9') => self.number(),
            Some(&c) => self.fail(format!("unexpected character {:?}", char::from(c))),
        }
    }

    /// After an item: `true` at the closing bracket, `false` after a comma.
    fn separator(&mut self, close: u8) -> Result<bool, (usize, String)> {
        self.skip_space();
        match self.bytes.get(self.at) {
            Some(b',') => {
                self.at += 1;
                Ok(false)
            }
            Some(&c) if c == close => {
                self.at += 1;
                Ok(true)
            }
            _ => self.fail(format!("expected `,` or `{}`", char::from(close))),
        }
    }

    fn number(&mut self) -> Result<Json, (usize, String)> {
        let start = self.at;
        while matches!(self.bytes.get(self.at), Some(b'-' | b'+' | b'.' | b'e' | b'E' | b'0'..=b'9')) {
            self.at += 1;
        }
        let text = std::str::from_utf8(&self.bytes[start..self.at]).unwrap_or("");
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Json::Number(v)),
            _ => Err((start, format!("{text:?} is not a finite number"))),
        }
    }

    fn string(&mut self) -> Result<String, (usize, String)> {
        self.at += 1;
        let mut out = Vec::new();
        loop {
            match self.bytes.get(self.at) {
                None => return self.fail("unterminated string"),
                Some(b'"') => {
                    self.at += 1;
                    return String::from_utf8(out).or_else(|_| self.fail("string is not UTF-8"));
                }
                Some(b'\\') => {
                    let escaped = match self.bytes.get(self.at + 1) {
                        Some(b'"') => '"',
                        Some(b'\\') => '\\',
                        Some(b'/') => '/',
                        Some(b'n') => '\n',
                        Some(b't') => '\t',
                        Some(b'r') => '\r',
                        Some(b'b') => '\u{8}',
                        Some(b'f') => '\u{c}',
                        Some(b'u') => {
                            let hex = self
                                .bytes
                                .get(self.at + 2..self.at + 6)
                                .and_then(|h| std::str::from_utf8(h).ok())
                                .and_then(|h| u32::from_str_radix(h, 16).ok());
                            self.at += 4;
                            // Lone surrogates become U+FFFD; names are all a route file needs.
                            hex.map_or('\u{FFFD}', |c| char::from_u32(c).unwrap_or('\u{FFFD}'))
                        }
                        _ => return self.fail("bad escape in string"),
                    };
                    self.at += 2;
                    let mut buf = [0; 4];
                    out.extend_from_slice(escaped.encode_utf8(&mut buf).as_bytes());
                }
                Some(&c) => {
                    out.push(c);
                    self.at += 1;
                }
            }
        }
    }
}

/// Parses a whole JSON document.
fn parse_json(bytes: &[u8]) -> Result<Json, (usize, String)> {
    let mut reader = Reader { bytes, at: 0 };
    if bytes.starts_with(b"\xEF\xBB\xBF") {
        reader.at = 3;
    }
    let value = reader.value(0)?;
    reader.skip_space();
    if reader.at < bytes.len() {
        return reader.fail("unexpected text after the JSON value");
    }
    Ok(value)
}

/// Reads the route from `route.geojson`; `path` names the file in errors.
pub(super) fn parse_route(bytes: &[u8], path: &Path) -> Result<Vec<Point2<f64>>, DriveError> {
    let json = parse_json(bytes)
        .map_err(|(at, message)| DriveError::at_line(path.to_path_buf(), line_of(bytes, at), message))?;
    let bad = |message: String| DriveError::in_file(path.to_path_buf(), message);
    let mut lines = Vec::new();
    match json.kind() {
        Some("FeatureCollection") => {
            let Some(Json::Array(features)) = json.get("features") else {
                return Err(bad("FeatureCollection has no `features` array".into()));
            };
            lines.extend(features.iter().filter_map(|f| f.get("geometry")).filter(|g| g.kind() == Some("LineString")));
        }
        Some("Feature") => lines.extend(json.get("geometry").filter(|g| g.kind() == Some("LineString"))),
        Some("LineString") => lines.push(&json),
        other => {
            return Err(bad(format!("expected a LineString, Feature or FeatureCollection, found type {other:?}")));
        }
    }
    let [line] = lines.as_slice() else {
        return Err(bad(format!("expected exactly one LineString route, found {}", lines.len())));
    };
    let Some(Json::Array(coordinates)) = line.get("coordinates") else {
        return Err(bad("the LineString has no `coordinates` array".into()));
    };
    let mut route = Vec::with_capacity(coordinates.len());
    for (i, c) in coordinates.iter().enumerate() {
        match c {
            Json::Array(xy) => match xy.as_slice() {
                [Json::Number(x), Json::Number(y), ..] => route.push(Point2::new(*x, *y)),
                _ => return Err(bad(format!("coordinate {i} is not [x_m, y_m]"))),
            },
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
        assert!(msg.starts_with("route.geojson line 2: unexpected character 'o'"), "{msg}");
        let one = r#"{"type":"Feature","geometry":{"type":"LineString","coordinates":[[1,2]]}}"#;
        let msg = parse_route(one.as_bytes(), Path::new("route.geojson")).unwrap_err().to_string();
        assert!(msg.contains("at least 2 points, found 1"), "{msg}");
        let deep = "[".repeat(10_000);
        assert!(parse_route(deep.as_bytes(), Path::new("r")).is_err());
    }
}
