//! Regions of a map, so that a district can be held out of training: a box in degrees
//! (`bbox:MINLON,MINLAT,MAXLON,MAXLAT`, osmium's order), a box in the map's local frame
//! (`bbox-m:MINX,MINY,MAXX,MAXY`, metres) or a GeoJSON polygon file (lon/lat), and
//! [`RoadMap::restricted`], the map cut down to the roads inside or outside regions.
//!
//! A region in degrees is tested in degrees: a node is inside when its longitude and latitude
//! are, the polygon's edges being straight in (lon, lat) as GeoJSON's and osmium's are.

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use nalgebra::Point2;
use serde_json::Value;
use thiserror::Error;

use super::{GeoOrigin, RoadMap};
use crate::geometry::polyline::point_in_polygon;

/// Why a region could not be read or used on a map.
#[derive(Debug, Error)]
pub enum RegionError {
    /// A spec that is not a box of four ordered, finite numbers, nor a polygon file's name.
    #[error("region {spec}: {message}")]
    Malformed {
        /// The spec as given.
        spec: String,
        /// What is wrong.
        message: String,
    },
    /// The polygon file could not be read.
    #[error("region file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The polygon file holds no usable polygon.
    #[error("region file {path}: {message}")]
    Polygon {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The region does not overlap the map's roads.
    #[error("region {region} lies outside the map's bounds ({bounds})")]
    OutsideMap {
        /// The region's spec.
        region: String,
        /// The map's bounds in the region's units.
        bounds: String,
    },
    /// The region overlaps the map's bounds but holds none of its road nodes.
    #[error("region {region} holds no road of the map")]
    NoRoad {
        /// The region's spec.
        region: String,
    },
    /// The roads kept form no drivable (strongly connected) network.
    #[error("the roads {kept} leave no drivable network")]
    NoDrivableNetwork {
        /// Which roads were kept, e.g. `inside bbox-m:0,0,10,10`.
        kept: String,
    },
}

/// Which side of a region [`RoadMap::restricted`] keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Keep {
    /// The roads inside the region.
    Inside,
    /// The roads outside the region.
    Outside,
}

/// The units of a region's coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Frame {
    /// (longitude, latitude), degrees.
    LonLatDeg,
    /// The map's local ENU frame (x east, y north), metres.
    LocalM,
}

/// An outer ring and its holes; a point is inside when it is inside the ring and no hole.
#[derive(Debug, Clone, PartialEq)]
struct Polygon {
    outer: Vec<Point2<f64>>,
    holes: Vec<Vec<Point2<f64>>>,
}

#[derive(Debug, Clone, PartialEq)]
enum Shape {
    /// A box, edges included.
    Rect { min: Point2<f64>, max: Point2<f64> },
    /// The union of polygons.
    Polygons(Vec<Polygon>),
}

/// An area of a map, as named by a spec (see the module docs); prints as its spec.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    spec: String,
    frame: Frame,
    shape: Shape,
}

const BBOX_DEG: &str = "bbox:";
const BBOX_M: &str = "bbox-m:";

impl FromStr for Region {
    type Err = RegionError;

    /// Parses a box spec, or reads the polygon file a spec names.
    fn from_str(spec: &str) -> Result<Self, RegionError> {
        let malformed = |message: String| RegionError::Malformed { spec: spec.to_owned(), message };
        let (frame, shape) = if let Some(numbers) = spec.strip_prefix(BBOX_DEG) {
            let names = ["MINLON", "MINLAT", "MAXLON", "MAXLAT"];
            (Frame::LonLatDeg, parse_box(numbers, names, Frame::LonLatDeg).map_err(malformed)?)
        } else if let Some(numbers) = spec.strip_prefix(BBOX_M) {
            (Frame::LocalM, parse_box(numbers, ["MINX", "MINY", "MAXX", "MAXY"], Frame::LocalM).map_err(malformed)?)
        } else {
            let path = Path::new(spec);
            let geojson = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("geojson") || e == "json");
            if !geojson {
                return Err(malformed(format!(
                    "neither {BBOX_DEG}MINLON,MINLAT,MAXLON,MAXLAT, {BBOX_M}MINX,MINY,MAXX,MAXY nor a .geojson polygon file"
                )));
            }
            let bytes = std::fs::read(path).map_err(|source| RegionError::Io { path: path.to_path_buf(), source })?;
            (Frame::LonLatDeg, Shape::Polygons(parse_geojson(&bytes, path)?))
        };
        Ok(Region { spec: spec.to_owned(), frame, shape })
    }
}

impl fmt::Display for Region {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.spec)
    }
}

/// Four comma-separated numbers, min before max, as a box; the message says which is wrong.
fn parse_box(numbers: &str, names: [&str; 4], frame: Frame) -> Result<Shape, String> {
    let texts: Vec<&str> = numbers.split(',').map(str::trim).collect();
    if texts.len() != 4 {
        return Err(format!("expected four numbers {}, found {}", names.join(","), texts.len()));
    };
    let mut values = [0.0f64; 4];
    for ((value, text), name) in values.iter_mut().zip(&texts).zip(names) {
        *value = text.parse().map_err(|_| format!("{name} {text:?} is not a number"))?;
        if !value.is_finite() {
            return Err(format!("{name} is {value}, not a finite number"));
        }
    }
    let [min_x, min_y, max_x, max_y] = values;
    if frame == Frame::LonLatDeg {
        check_lon_lat(min_x, min_y).and(check_lon_lat(max_x, max_y))?;
    }
    for (lo, hi, lo_name, hi_name) in [(min_x, max_x, names[0], names[2]), (min_y, max_y, names[1], names[3])] {
        if lo >= hi {
            return Err(format!("{lo_name} {lo} is not less than {hi_name} {hi}"));
        }
    }
    Ok(Shape::Rect { min: Point2::new(min_x, min_y), max: Point2::new(max_x, max_y) })
}

/// Refuses a longitude outside ±180° or a latitude outside ±90° (swapped coordinates, most often).
fn check_lon_lat(lon_deg: f64, lat_deg: f64) -> Result<(), String> {
    if !(-180.0..=180.0).contains(&lon_deg) {
        return Err(format!("longitude {lon_deg} is outside −180…180°"));
    }
    if !(-90.0..=90.0).contains(&lat_deg) {
        return Err(format!("latitude {lat_deg} is outside −90…90°"));
    }
    Ok(())
}

/// The polygons of a GeoJSON file: a Polygon, a MultiPolygon, or a Feature or FeatureCollection
/// holding them (their union; other geometries are not areas and are passed over).
fn parse_geojson(bytes: &[u8], path: &Path) -> Result<Vec<Polygon>, RegionError> {
    let bad = |message: String| RegionError::Polygon { path: path.to_path_buf(), message };
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let json: Value = serde_json::from_slice(bytes).map_err(|e| bad(format!("not GeoJSON: {e}")))?;
    let kind = |v: &Value| v.get("type").and_then(Value::as_str).map(str::to_owned);
    let geometries: Vec<&Value> = match kind(&json).as_deref() {
        Some("FeatureCollection") => {
            let Some(features) = json.get("features").and_then(Value::as_array) else {
                return Err(bad("FeatureCollection has no `features` array".into()));
            };
            features.iter().filter_map(|f| f.get("geometry")).collect()
        }
        Some("Feature") => json.get("geometry").into_iter().collect(),
        Some("Polygon" | "MultiPolygon") => vec![&json],
        other => {
            return Err(bad(format!(
                "expected a Polygon, MultiPolygon, Feature or FeatureCollection, found type {other:?}"
            )));
        }
    };
    let mut polygons = Vec::new();
    for geometry in geometries {
        let coordinates = geometry.get("coordinates");
        match kind(geometry).as_deref() {
            Some("Polygon") => polygons.push(parse_polygon(coordinates, polygons.len()).map_err(bad)?),
            Some("MultiPolygon") => {
                for rings in coordinates.and_then(Value::as_array).into_iter().flatten() {
                    polygons.push(parse_polygon(Some(rings), polygons.len()).map_err(bad)?);
                }
            }
            _ => {}
        }
    }
    if polygons.is_empty() {
        return Err(bad("holds no Polygon or MultiPolygon".into()));
    }
    Ok(polygons)
}

/// A GeoJSON polygon's rings, outer first; `index` numbers it in messages.
fn parse_polygon(coordinates: Option<&Value>, index: usize) -> Result<Polygon, String> {
    let Some(rings) = coordinates.and_then(Value::as_array) else {
        return Err(format!("polygon {index} has no `coordinates` array of rings"));
    };
    let mut parsed = Vec::with_capacity(rings.len());
    for (r, ring) in rings.iter().enumerate() {
        let positions = ring.as_array().map(Vec::as_slice).unwrap_or_default();
        let mut points = Vec::with_capacity(positions.len());
        for (i, position) in positions.iter().enumerate() {
            let lon_lat = position.as_array().map(Vec::as_slice).unwrap_or_default();
            let [lon, lat, ..] = lon_lat else {
                return Err(format!("polygon {index}, ring {r}: position {i} is not [lon, lat]"));
            };
            let (Some(lon_deg), Some(lat_deg)) = (lon.as_f64(), lat.as_f64()) else {
                return Err(format!("polygon {index}, ring {r}: position {i} is not [lon, lat]"));
            };
            check_lon_lat(lon_deg, lat_deg).map_err(|e| format!("polygon {index}, ring {r}, position {i}: {e}"))?;
            points.push(Point2::new(lon_deg, lat_deg));
        }
        // GeoJSON closes a ring by repeating its first position.
        points.dedup();
        while points.len() > 1 && points.first() == points.last() {
            points.pop();
        }
        if points.len() < 3 {
            return Err(format!(
                "polygon {index}, ring {r} has {} distinct point(s); a polygon needs at least 3",
                points.len()
            ));
        }
        parsed.push(points);
    }
    let mut rings = parsed.into_iter();
    let Some(outer) = rings.next() else {
        return Err(format!("polygon {index} has no ring"));
    };
    Ok(Polygon { outer, holes: rings.collect() })
}

impl Region {
    /// Whether the map point `p_m` (metres, the frame of a map with `origin`) lies in the region.
    pub fn contains(&self, origin: &GeoOrigin, p_m: Point2<f64>) -> bool {
        self.holds(self.in_own_units(origin, p_m))
    }

    /// Whether a point in the region's own units lies in it.
    fn holds(&self, p: Point2<f64>) -> bool {
        match &self.shape {
            Shape::Rect { min, max } => (min.x..=max.x).contains(&p.x) && (min.y..=max.y).contains(&p.y),
            Shape::Polygons(polygons) => polygons
                .iter()
                .any(|poly| point_in_polygon(&poly.outer, p) && !poly.holes.iter().any(|h| point_in_polygon(h, p))),
        }
    }

    /// A map point in the region's units: (lon, lat) degrees or metres.
    fn in_own_units(&self, origin: &GeoOrigin, p_m: Point2<f64>) -> Point2<f64> {
        match self.frame {
            Frame::LocalM => p_m,
            Frame::LonLatDeg => {
                let (lat_deg, lon_deg) = origin.to_geodetic(p_m);
                Point2::new(lon_deg, lat_deg)
            }
        }
    }

    /// The region's bounding box in its own units.
    fn extent(&self) -> (Point2<f64>, Point2<f64>) {
        match &self.shape {
            Shape::Rect { min, max } => (*min, *max),
            Shape::Polygons(polygons) => bounding_box(polygons.iter().flat_map(|p| &p.outer).copied()),
        }
    }

    /// For each node of `map`, whether it lies in the region; refuses a region beside the map's
    /// bounds or without a road node, which is a wrong coordinate far more often than a wish.
    fn nodes_inside(&self, map: &RoadMap) -> Result<Vec<bool>, RegionError> {
        let points: Vec<Point2<f64>> = map.nodes.iter().map(|&p| self.in_own_units(&map.origin, p)).collect();
        let (map_min, map_max) = bounding_box(points.iter().copied());
        let (min, max) = self.extent();
        if points.is_empty() || min.x > map_max.x || max.x < map_min.x || min.y > map_max.y || max.y < map_min.y {
            let bounds = match self.frame {
                Frame::LonLatDeg => {
                    format!("lon {:.5}…{:.5}°, lat {:.5}…{:.5}°", map_min.x, map_max.x, map_min.y, map_max.y)
                }
                Frame::LocalM => {
                    format!("x {:.0}…{:.0} m, y {:.0}…{:.0} m", map_min.x, map_max.x, map_min.y, map_max.y)
                }
            };
            return Err(RegionError::OutsideMap { region: self.spec.clone(), bounds });
        }
        let inside: Vec<bool> = points.into_iter().map(|p| self.holds(p)).collect();
        if !inside.contains(&true) {
            return Err(RegionError::NoRoad { region: self.spec.clone() });
        }
        Ok(inside)
    }
}

/// Bounding box of points; (+∞, −∞) for none.
fn bounding_box(points: impl Iterator<Item = Point2<f64>>) -> (Point2<f64>, Point2<f64>) {
    let infinity = Point2::new(f64::INFINITY, f64::INFINITY);
    points.fold((infinity, -infinity), |(lo, hi), p| {
        (Point2::new(lo.x.min(p.x), lo.y.min(p.y)), Point2::new(hi.x.max(p.x), hi.y.max(p.y)))
    })
}

impl RoadMap {
    /// The map cut down to the roads on the kept side of every region (inside for
    /// [`Keep::Inside`], outside for [`Keep::Outside`]): other nodes are dropped, ways are split
    /// where they leave, and the largest strongly connected component of what is left is kept
    /// (see [`RoadMap::largest_component`]); positions, origin, way attributes and buildings stay
    /// as they are. Refuses a region beside the map or without a road, and a cut that leaves
    /// nothing drivable.
    pub fn restricted(&self, regions: &[(Region, Keep)]) -> Result<RoadMap, RegionError> {
        let mut keep = vec![true; self.nodes.len()];
        for (region, side) in regions {
            for (kept, inside) in keep.iter_mut().zip(region.nodes_inside(self)?) {
                *kept &= inside == (*side == Keep::Inside);
            }
        }
        let map = self.clone().retaining_nodes(&keep).largest_component();
        if map.edges.is_empty() {
            let kept: Vec<String> = regions
                .iter()
                .map(|(region, side)| match side {
                    Keep::Inside => format!("inside {region}"),
                    Keep::Outside => format!("outside {region}"),
                })
                .collect();
            return Err(RegionError::NoDrivableNetwork { kept: kept.join(" and ") });
        }
        Ok(map)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{GridSpec, grid_layout};
    use std::io::Write;

    fn region(spec: &str) -> Region {
        spec.parse().unwrap()
    }

    fn refusal(spec: &str) -> String {
        spec.parse::<Region>().unwrap_err().to_string()
    }

    /// The default grid: x −180…180 m, y −135…158 m (the curved street) around its origin.
    fn grid() -> RoadMap {
        grid_layout(&GridSpec::default())
    }

    fn geojson_file(text: &str) -> tempfile::NamedTempFile {
        let mut file = tempfile::Builder::new().suffix(".geojson").tempfile().unwrap();
        file.write_all(text.as_bytes()).unwrap();
        file
    }

    #[test]
    fn boxes_parse_in_degrees_and_metres_and_print_as_given() {
        let origin = GeoOrigin { lat_deg: 60.17, lon_deg: 24.94 };
        let degrees = region("bbox:24.93,60.16,24.95,60.18");
        assert_eq!(degrees.to_string(), "bbox:24.93,60.16,24.95,60.18");
        assert!(degrees.contains(&origin, Point2::origin()));
        // 0.01° east is about 555 m at 60°N.
        assert!(!degrees.contains(&origin, Point2::new(600.0, 0.0)));
        let metres = region("bbox-m:-10, -20, 30, 40");
        assert!(metres.contains(&origin, Point2::new(30.0, -20.0)), "edges are inside");
        assert!(!metres.contains(&origin, Point2::new(30.1, 0.0)));
    }

    #[test]
    fn malformed_boxes_are_refused_saying_what_is_wrong() {
        for (spec, expected) in [
            ("bbox:1,2,3", "expected four numbers MINLON,MINLAT,MAXLON,MAXLAT, found 3"),
            ("bbox-m:0,0,1,1,2", "found 5"),
            ("bbox-m:0,zero,1,1", "MINY \"zero\" is not a number"),
            ("bbox-m:0,0,inf,1", "MAXX is inf, not a finite number"),
            ("bbox:24.9,NaN,25,60.2", "MINLAT is NaN"),
            ("bbox-m:5,0,1,1", "MINX 5 is not less than MAXX 1"),
            ("bbox:24.9,60.2,25.0,60.1", "MINLAT 60.2 is not less than MAXLAT 60.1"),
            ("bbox:60.1,24.9,60.2,95", "latitude 95 is outside"),
            ("box:1,2,3,4", "neither bbox:"),
            ("", "neither bbox:"),
        ] {
            let err = refusal(spec);
            assert!(err.contains(expected) && err.contains(&format!("region {spec}")), "{spec}: {err}");
        }
    }

    #[test]
    fn geojson_polygons_are_read_bare_in_features_and_as_multipolygons_with_holes() {
        let ring = "[[0,0],[0.001,0],[0.001,0.001],[0,0.001],[0,0]]";
        let hole = "[[0.0004,0.0004],[0.0006,0.0004],[0.0006,0.0006],[0.0004,0.0006],[0.0004,0.0004]]";
        let far = "[[1,1],[1.001,1],[1.001,1.001],[1,1]]";
        let origin = GeoOrigin::default();
        let near_corner = Point2::new(10.0, 10.0);
        let centre = Point2::new(55.0, 55.0);
        for text in [
            format!(r#"{{"type":"Polygon","coordinates":[{ring},{hole}]}}"#),
            format!(
                r#"{{"type":"Feature","properties":{{}},"geometry":{{"type":"Polygon","coordinates":[{ring},{hole}]}}}}"#
            ),
            format!(
                r#"{{"type":"FeatureCollection","features":[{{"type":"Feature","geometry":{{"type":"Point","coordinates":[5,5]}}}},
                {{"type":"Feature","geometry":{{"type":"MultiPolygon","coordinates":[[{far}],[{ring},{hole}]]}}}}]}}"#
            ),
        ] {
            let file = geojson_file(&text);
            let region = region(file.path().to_str().unwrap());
            assert!(region.contains(&origin, near_corner), "{text}");
            assert!(!region.contains(&origin, centre), "the hole is outside: {text}");
            assert!(!region.contains(&origin, Point2::new(200.0, 10.0)), "{text}");
        }
    }

    #[test]
    fn a_polygon_file_that_is_missing_or_holds_no_usable_polygon_is_refused_naming_the_file() {
        let err = refusal("no/such/district.geojson");
        assert!(err.contains("no/such/district.geojson"), "{err}");
        for (text, expected) in [
            (r#"{"type":"Polygon","coordinates":[[[0,0],[1,0],[0,0]]]}"#, "ring 0 has 2 distinct point(s)"),
            (r#"{"type":"Polygon","coordinates":[[[0,0],[1],[1,1],[0,0]]]}"#, "position 1 is not [lon, lat]"),
            (r#"{"type":"Polygon","coordinates":[[[0,0],[0,200],[1,1],[0,0]]]}"#, "latitude 200"),
            (r#"{"type":"LineString","coordinates":[[0,0],[1,1]]}"#, "found type Some(\"LineString\")"),
            (r#"{"type":"FeatureCollection","features":[]}"#, "holds no Polygon or MultiPolygon"),
            ("{", "not GeoJSON"),
        ] {
            let file = geojson_file(text);
            let path = file.path().to_str().unwrap();
            let err = refusal(path);
            assert!(err.contains(path) && err.contains(expected), "{text}: {err}");
        }
    }

    #[test]
    fn keeping_the_inside_keeps_only_nodes_inside_as_one_drivable_network() {
        let map = grid();
        let west = map.restricted(&[(region("bbox-m:-200,-200,10,200"), Keep::Inside)]).unwrap();
        west.validate().unwrap();
        assert_eq!(west.strongly_connected_components().1, 1);
        assert!(west.nodes.iter().all(|p| p.x <= 10.0));
        assert!(west.total_road_length_m() > 0.4 * map.total_road_length_m());
        assert_eq!(west.buildings, map.buildings);
        assert_eq!(west.origin, map.origin);
    }

    #[test]
    fn keeping_the_outside_drops_the_nodes_inside() {
        let map = grid();
        let held_out = region("bbox-m:-20,-60,20,60");
        let rest = map.restricted(&[(held_out.clone(), Keep::Outside)]).unwrap();
        rest.validate().unwrap();
        assert_eq!(rest.strongly_connected_components().1, 1);
        assert!(rest.nodes.iter().all(|&p| !held_out.contains(&rest.origin, p)));
        assert!(rest.nodes.len() < map.nodes.len());
    }

    #[test]
    fn a_restricted_maps_edges_are_the_whole_maps_with_the_same_ways() {
        // What makes a route planned on the restricted map drive the same lane path on it as on
        // the whole map, while the world is built from the whole map.
        let map = grid();
        let cut = map
            .restricted(&[
                (region("bbox-m:-200,-100,200,200"), Keep::Inside),
                (region("bbox-m:60,0,200,200"), Keep::Outside),
            ])
            .unwrap();
        let whole_edges: Vec<_> =
            map.edges.iter().map(|e| (map.nodes[e.from], map.nodes[e.to], &map.ways[e.way])).collect();
        for e in &cut.edges {
            let way = &cut.ways[e.way];
            let matches = |(from, to, w): &(Point2<f64>, Point2<f64>, &crate::map::Way)| {
                *from == cut.nodes[e.from]
                    && *to == cut.nodes[e.to]
                    && (w.osm_id, w.class, w.oneway, w.lanes, w.width_m)
                        == (way.osm_id, way.class, way.oneway, way.lanes, way.width_m)
            };
            assert!(whole_edges.iter().any(matches), "{e:?} is not an edge of the whole map");
        }
    }

    #[test]
    fn a_region_beside_the_map_is_refused_with_the_maps_bounds() {
        let err = grid().restricted(&[(region("bbox-m:1000,1000,2000,2000"), Keep::Inside)]).unwrap_err().to_string();
        assert!(
            err.contains("bbox-m:1000,1000,2000,2000 lies outside the map's bounds (x -180…180 m, y -135…158 m)"),
            "{err}"
        );
        let err = grid().restricted(&[(region("bbox:10,10,11,11"), Keep::Outside)]).unwrap_err().to_string();
        assert!(err.contains("outside the map's bounds (lon 24.93676…24.94324°, lat 60.16879…60.17141°)"), "{err}");
    }

    #[test]
    fn a_region_between_the_roads_or_one_that_takes_them_all_is_refused() {
        let map = grid();
        // Inside a block: no road.
        let err = map.restricted(&[(region("bbox-m:-160,-115,-110,-65"), Keep::Inside)]).unwrap_err().to_string();
        assert!(err.contains("bbox-m:-160,-115,-110,-65 holds no road"), "{err}");
        let err = map.restricted(&[(region("bbox-m:-200,-200,200,200"), Keep::Outside)]).unwrap_err().to_string();
        assert!(err.contains("the roads outside bbox-m:-200,-200,200,200 leave no drivable network"), "{err}");
        // Together the two keep one corner node: nothing to drive.
        let err = map
            .restricted(&[
                (region("bbox-m:-200,-200,-170,200"), Keep::Inside),
                (region("bbox-m:-200,-100,200,200"), Keep::Outside),
            ])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("the roads inside bbox-m:-200,-200,-170,200 and outside bbox-m:-200,-100,200,200"),
            "{err}"
        );
    }

    #[test]
    fn helsinkis_held_out_south_west_district_has_a_quarter_of_the_road_and_leaves_the_rest_connected() {
        // The district docs/cli.md proposes for the shipped extract, measured: 27.90 km of road
        // and 238 junctions in all.
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/maps/helsinki.osm.pbf");
        let map = crate::map::read_osm(Path::new(path), &crate::map::MapOptions::default()).unwrap();
        let district = region("bbox:24.9350,60.16400,24.9480,60.16850");
        let inside = map.restricted(&[(district.clone(), Keep::Inside)]).unwrap();
        let rest = map.restricted(&[(district.clone(), Keep::Outside)]).unwrap();
        for (what, part, km, junctions) in [("district", &inside, 6.72, 43), ("rest", &rest, 20.19, 187)] {
            part.validate().unwrap();
            assert_eq!(part.strongly_connected_components().1, 1, "{what}");
            let measured_km = part.total_road_length_m() / 1000.0;
            assert!((measured_km - km).abs() < 0.2, "{what}: {measured_km} km, expected {km}");
            assert!(part.junctions().len().abs_diff(junctions) <= 5, "{what}: {} junctions", part.junctions().len());
        }
        assert!(inside.nodes.iter().all(|&p| district.contains(&map.origin, p)));
        assert!(!rest.nodes.iter().any(|&p| district.contains(&map.origin, p)));
        assert_eq!(rest.buildings.len(), map.buildings.len());
    }
}
