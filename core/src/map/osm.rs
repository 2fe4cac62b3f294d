//! Reading OpenStreetMap extracts (.osm XML, .osm.pbf) into a [`RoadMap`].
//!
//! Both formats are first read into the same raw element lists, then one builder keeps the
//! drivable ways, joins ways at shared OSM nodes, splits ways at nodes missing from a clipped
//! extract, converts to ENU and optionally keeps only the largest strongly connected component.
use super::{Building, GeoOrigin, MapError, Oneway, RoadClass, RoadMap, Way};
use nalgebra::Point2;
use quick_xml::XmlVersion;
use quick_xml::events::{BytesStart, Event};
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};
use std::path::Path;

/// Storey height used to turn `building:levels` into metres.
const LEVEL_HEIGHT_M: f64 = 3.0;
/// PBF header features this reader understands; a file requiring any other is refused.
const SUPPORTED_PBF_FEATURES: [&str; 3] = ["OsmSchema-V0.6", "DenseNodes", "HistoricalInformation"];

/// How an OSM extract is turned into a [`RoadMap`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MapOptions {
    /// Lane width used when a way has no `width` tag, metres.
    pub lane_width_m: f64,
    /// Height of a building with neither `height` nor `building:levels`, metres.
    pub default_building_height_m: f64,
    /// Keep only the largest strongly connected component of the directed road graph.
    pub keep_largest_component: bool,
    /// Origin of the local frame; `None`: the centre of the extract's bounds, else of its roads.
    pub origin: Option<GeoOrigin>,
}

impl Default for MapOptions {
    fn default() -> Self {
        MapOptions { lane_width_m: 3.2, default_building_height_m: 12.0, keep_largest_component: true, origin: None }
    }
}

/// Reads an extract from disk, choosing the format by file name (`.osm.pbf`/`.pbf` → PBF,
/// `.osm`/`.xml` → XML).
pub fn read_osm(path: &Path, options: &MapOptions) -> Result<RoadMap, MapError> {
    let name = path.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let is_pbf = name.ends_with(".pbf");
    if !is_pbf && !name.ends_with(".osm") && !name.ends_with(".xml") {
        return Err(parse_error(path, "unknown extract format: expected a .osm, .xml, .osm.pbf or .pbf file name"));
    }
    let bytes = std::fs::read(path).map_err(|source| MapError::Io { path: path.to_path_buf(), source })?;
    if is_pbf { read_osm_pbf(&bytes, path, options) } else { read_osm_xml(&bytes, path, options) }
}

/// Reads an OSM XML extract from memory; `source` names it in errors.
pub fn read_osm_xml(bytes: &[u8], source: &Path, options: &MapOptions) -> Result<RoadMap, MapError> {
    build(parse_xml(bytes, source)?, source, options)
}

/// Reads an OSM PBF extract from memory; `source` names it in errors.
pub fn read_osm_pbf(bytes: &[u8], source: &Path, options: &MapOptions) -> Result<RoadMap, MapError> {
    // osmpbf panics on some malformed values (unknown relation member types, overflowing
    // delta-coded ids), so a crafted file is turned into an error here instead.
    let raw = std::panic::catch_unwind(|| parse_pbf(bytes, source))
        .unwrap_or_else(|_| Err(parse_error(source, "corrupt PBF data (the decoder gave up on a malformed block)")))?;
    build(raw, source, options)
}

fn parse_error(source: &Path, message: impl Into<String>) -> MapError {
    MapError::Parse { path: source.to_path_buf(), message: message.into() }
}

/// The elements of an extract, before any interpretation.
#[derive(Debug, Default)]
struct RawOsm {
    /// (min lat, min lon, max lat, max lon), degrees.
    bounds_deg: Option<[f64; 4]>,
    /// Node id → (lat, lon), degrees.
    nodes: HashMap<i64, (f64, f64)>,
    ways: Vec<RawWay>,
    relations: Vec<RawRelation>,
}

#[derive(Debug, Default)]
struct RawWay {
    id: i64,
    refs: Vec<i64>,
    tags: HashMap<String, String>,
}

#[derive(Debug, Default)]
struct RawRelation {
    tags: HashMap<String, String>,
    /// (way id, role) of the relation's way members.
    way_members: Vec<(i64, String)>,
}

impl RawOsm {
    fn add_node(&mut self, id: i64, lat_deg: f64, lon_deg: f64, source: &Path) -> Result<(), MapError> {
        if !((-90.0..=90.0).contains(&lat_deg) && (-180.0..=180.0).contains(&lon_deg)) {
            return Err(parse_error(
                source,
                format!("node {id}: lat {lat_deg}, lon {lon_deg} is not a valid position"),
            ));
        }
        self.nodes.insert(id, (lat_deg, lon_deg));
        Ok(())
    }

    fn set_bounds(&mut self, a_lat: f64, a_lon: f64, b_lat: f64, b_lon: f64) {
        let bounds = [a_lat.min(b_lat), a_lon.min(b_lon), a_lat.max(b_lat), a_lon.max(b_lon)];
        if bounds.iter().all(|v| v.is_finite()) {
            self.bounds_deg = Some(bounds);
        }
    }
}

/// The element an XML reader is inside of.
enum XmlOpen {
    None,
    Node,
    Way(RawWay),
    Relation(RawRelation),
}

/// Attributes of one XML element as (name, unescaped value).
struct XmlAttributes(Vec<(String, String)>);

impl XmlAttributes {
    fn read(e: &BytesStart<'_>, source: &Path, position: u64) -> Result<Self, MapError> {
        let mut out = Vec::new();
        for attribute in e.attributes() {
            let attribute = attribute
                .map_err(|err| parse_error(source, format!("XML attribute error at byte {position}: {err}")))?;
            let value = attribute
                .normalized_value(XmlVersion::Implicit1_0)
                .map_err(|err| parse_error(source, format!("XML attribute error at byte {position}: {err}")))?;
            out.push((attribute.key.as_ref().to_owned(), value.into_owned()));
        }
        Ok(XmlAttributes(out))
    }

    fn get(&self, key: &str) -> Option<&str> {
        self.0.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    fn required(&self, element: &str, key: &str, source: &Path, position: u64) -> Result<&str, MapError> {
        self.get(key).ok_or_else(|| parse_error(source, format!("<{element}> at byte {position} has no `{key}`")))
    }

    fn number<T: std::str::FromStr>(
        &self,
        element: &str,
        key: &str,
        source: &Path,
        position: u64,
    ) -> Result<T, MapError> {
        let value = self.required(element, key, source, position)?;
        value.trim().parse().map_err(|_| {
            parse_error(source, format!("<{element}> at byte {position}: `{key}` = {value:?} is not a number"))
        })
    }

    /// Deleted elements of JOSM files and history dumps are not part of the map.
    fn is_deleted(&self) -> bool {
        self.get("action") == Some("delete") || self.get("visible") == Some("false")
    }
}

fn parse_xml(bytes: &[u8], source: &Path) -> Result<RawOsm, MapError> {
    let mut reader = quick_xml::Reader::from_reader(bytes);
    let mut raw = RawOsm::default();
    let mut open = XmlOpen::None;
    let (mut saw_osm, mut closed_osm) = (false, false);
    loop {
        let position = reader.buffer_position();
        let event = reader
            .read_event()
            .map_err(|err| parse_error(source, format!("XML error at byte {}: {err}", reader.error_position())))?;
        let (element, is_empty) = match &event {
            Event::Start(e) => (e, false),
            Event::Empty(e) => (e, true),
            Event::End(e) => {
                match e.name().as_ref() {
                    "osm" => closed_osm = true,
                    "node" => open = XmlOpen::None,
                    "way" | "relation" => match std::mem::replace(&mut open, XmlOpen::None) {
                        XmlOpen::Way(way) => raw.ways.push(way),
                        XmlOpen::Relation(relation) => raw.relations.push(relation),
                        XmlOpen::None | XmlOpen::Node => {}
                    },
                    _ => {}
                }
                continue;
            }
            Event::Eof => break,
            _ => continue,
        };
        let attributes = || XmlAttributes::read(element, source, position);
        match element.name().as_ref() {
            "osm" => saw_osm = true,
            "bounds" => {
                let a = attributes()?;
                raw.set_bounds(
                    a.number("bounds", "minlat", source, position)?,
                    a.number("bounds", "minlon", source, position)?,
                    a.number("bounds", "maxlat", source, position)?,
                    a.number("bounds", "maxlon", source, position)?,
                );
            }
            "node" => {
                let a = attributes()?;
                if !a.is_deleted() {
                    raw.add_node(
                        a.number("node", "id", source, position)?,
                        a.number("node", "lat", source, position)?,
                        a.number("node", "lon", source, position)?,
                        source,
                    )?;
                }
                if !is_empty {
                    open = XmlOpen::Node;
                }
            }
            "way" => {
                let a = attributes()?;
                let way = RawWay { id: a.number("way", "id", source, position)?, ..RawWay::default() };
                if !(is_empty || a.is_deleted()) {
                    open = XmlOpen::Way(way);
                }
            }
            "relation" => {
                let a = attributes()?;
                if !(is_empty || a.is_deleted()) {
                    open = XmlOpen::Relation(RawRelation::default());
                }
            }
            "nd" => {
                if let XmlOpen::Way(way) = &mut open {
                    way.refs.push(attributes()?.number("nd", "ref", source, position)?);
                }
            }
            "member" => {
                if let XmlOpen::Relation(relation) = &mut open {
                    let a = attributes()?;
                    if a.get("type") == Some("way") {
                        let role = a.get("role").unwrap_or_default().to_owned();
                        let id = a.number("member", "ref", source, position)?;
                        relation.way_members.push((id, role));
                    }
                }
            }
            "tag" => {
                let tags = match &mut open {
                    XmlOpen::Way(way) => &mut way.tags,
                    XmlOpen::Relation(relation) => &mut relation.tags,
                    XmlOpen::None | XmlOpen::Node => continue,
                };
                let a = attributes()?;
                let key = a.required("tag", "k", source, position)?.to_owned();
                let value = a.required("tag", "v", source, position)?.to_owned();
                tags.insert(key, value);
            }
            _ => {}
        }
    }
    if !saw_osm {
        return Err(parse_error(source, "not an OSM XML file: no <osm> element"));
    }
    if !closed_osm {
        return Err(parse_error(source, "truncated OSM XML: <osm> is never closed"));
    }
    Ok(raw)
}

fn parse_pbf(bytes: &[u8], source: &Path) -> Result<RawOsm, MapError> {
    let pbf_error = |err: osmpbf::Error| parse_error(source, format!("corrupt PBF: {err}"));
    let mut raw = RawOsm::default();
    let mut saw_header = false;
    for blob in osmpbf::BlobReader::new(bytes) {
        match blob.map_err(pbf_error)?.decode().map_err(pbf_error)? {
            osmpbf::BlobDecode::OsmHeader(header) => {
                saw_header = true;
                if let Some(feature) =
                    header.required_features().iter().find(|f| !SUPPORTED_PBF_FEATURES.contains(&f.as_str()))
                {
                    return Err(parse_error(source, format!("PBF requires unsupported feature {feature:?}")));
                }
                if let Some(b) = header.bbox() {
                    raw.set_bounds(b.bottom, b.left, b.top, b.right);
                }
            }
            osmpbf::BlobDecode::OsmData(block) => {
                for element in block.elements() {
                    read_pbf_element(element, &mut raw, source)?;
                }
            }
            osmpbf::BlobDecode::Unknown(_) => {}
        }
    }
    if !saw_header {
        return Err(parse_error(source, "not an OSM PBF file: no OSMHeader blob"));
    }
    Ok(raw)
}

fn read_pbf_element(element: osmpbf::Element<'_>, raw: &mut RawOsm, source: &Path) -> Result<(), MapError> {
    let tags = |it: osmpbf::TagIter<'_>| it.map(|(k, v)| (k.to_owned(), v.to_owned())).collect::<HashMap<_, _>>();
    match element {
        osmpbf::Element::Node(node) => raw.add_node(node.id(), node.lat(), node.lon(), source),
        osmpbf::Element::DenseNode(node) => raw.add_node(node.id(), node.lat(), node.lon(), source),
        osmpbf::Element::Way(way) => {
            raw.ways.push(RawWay { id: way.id(), refs: way.refs().collect(), tags: tags(way.tags()) });
            Ok(())
        }
        osmpbf::Element::Relation(relation) => {
            let way_members = relation
                .members()
                .filter(|m| m.member_type == osmpbf::RelMemberType::Way)
                .map(|m| (m.member_id, m.role().unwrap_or_default().to_owned()))
                .collect();
            raw.relations.push(RawRelation { tags: tags(relation.tags()), way_members });
            Ok(())
        }
    }
}

/// Road attributes of a way a car may drive on.
#[derive(Debug, Clone, Copy)]
struct RoadAttributes {
    class: RoadClass,
    oneway: Oneway,
    lanes: u32,
    width_m: f64,
    roundabout: bool,
}

fn road_class(highway: &str) -> Option<RoadClass> {
    Some(match highway {
        "motorway" | "motorway_link" => RoadClass::Motorway,
        "trunk" | "trunk_link" => RoadClass::Trunk,
        "primary" | "primary_link" => RoadClass::Primary,
        "secondary" | "secondary_link" => RoadClass::Secondary,
        "tertiary" | "tertiary_link" => RoadClass::Tertiary,
        "residential" | "living_street" => RoadClass::Residential,
        "unclassified" => RoadClass::Unclassified,
        "service" => RoadClass::Service,
        _ => return None,
    })
}

/// A positive length in metres from "7.5" or "7.5 m"; other units are not understood.
fn parse_metres(value: &str) -> Option<f64> {
    let value = value.trim();
    let number = value.strip_suffix('m').unwrap_or(value).trim_end();
    number.parse::<f64>().ok().filter(|v| v.is_finite() && *v > 0.0)
}

/// The road attributes of a drivable way, `None` for anything a car may not use.
fn road_attributes(tags: &HashMap<String, String>, options: &MapOptions) -> Option<RoadAttributes> {
    let tag = |key: &str| tags.get(key).map(String::as_str);
    let class = road_class(tag("highway")?)?;
    if tag("area") == Some("yes") {
        return None;
    }
    if class != RoadClass::Service && matches!(tag("access"), Some("no" | "private")) {
        return None;
    }
    let roundabout = matches!(tag("junction"), Some("roundabout" | "circular"));
    let implied_oneway = class == RoadClass::Motorway || roundabout;
    let oneway = match tag("oneway") {
        Some("yes" | "true" | "1") => Oneway::Forward,
        Some("-1" | "reverse") => Oneway::Backward,
        Some("no") => Oneway::No,
        _ if implied_oneway => Oneway::Forward,
        _ => Oneway::No,
    };
    let default_lanes = match (oneway, class) {
        (Oneway::No, _) => 2,
        (_, RoadClass::Motorway | RoadClass::Trunk) => 2,
        _ => 1,
    };
    let lanes = tag("lanes")
        .and_then(|v| v.split(';').next())
        .and_then(|v| v.trim().parse::<u32>().ok())
        .filter(|&n| n > 0)
        .unwrap_or(default_lanes);
    let width_m = tag("width").and_then(parse_metres).unwrap_or(f64::from(lanes) * options.lane_width_m);
    Some(RoadAttributes { class, oneway, lanes, width_m, roundabout })
}

/// Height of a building from its tags: `height`, else `building:levels` × 3 m, else the default.
fn building_height_m(tags: &HashMap<String, String>, options: &MapOptions) -> f64 {
    let levels = || {
        tags.get("building:levels")
            .and_then(|v| v.trim().parse::<f64>().ok())
            .filter(|v| v.is_finite() && *v > 0.0)
            .map(|v| v * LEVEL_HEIGHT_M)
    };
    tags.get("height").and_then(|v| parse_metres(v)).or_else(levels).unwrap_or(options.default_building_height_m)
}

fn is_building(tags: &HashMap<String, String>) -> bool {
    tags.get("building").is_some_and(|v| v != "no")
}

/// A drivable way, or the part of one inside the extract: (node id, (lat, lon)) in way order.
struct Piece {
    attributes: RoadAttributes,
    osm_id: i64,
    nodes: Vec<(i64, (f64, f64))>,
}

/// The frame origin: the option, else the centre of the declared bounds, else of the roads.
fn choose_origin(raw: &RawOsm, pieces: &[Piece], options: &MapOptions) -> GeoOrigin {
    if let Some(origin) = options.origin {
        return origin;
    }
    let [min_lat, min_lon, max_lat, max_lon] =
        raw.bounds_deg.unwrap_or_else(|| {
            pieces.iter().flat_map(|piece| piece.nodes.iter().map(|(_, position)| position)).fold(
                [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY],
                |[a, b, c, d], &(lat, lon)| [a.min(lat), b.min(lon), c.max(lat), d.max(lon)],
            )
        });
    GeoOrigin { lat_deg: (min_lat + max_lat) / 2.0, lon_deg: (min_lon + max_lon) / 2.0 }
}

/// Building footprints: closed `building=*` ways, then closed outer ways of multipolygon
/// buildings; footprints with a node missing from the extract are skipped.
fn buildings(raw: &RawOsm, origin: &GeoOrigin, options: &MapOptions) -> Vec<Building> {
    let footprint = |refs: &[i64]| -> Option<Vec<Point2<f64>>> {
        if refs.len() < 4 || refs.first() != refs.last() {
            return None;
        }
        refs.iter().map(|r| raw.nodes.get(r).map(|&(lat, lon)| origin.to_enu(lat, lon))).collect()
    };
    let mut out = Vec::new();
    let mut used = HashSet::new();
    for way in raw.ways.iter().filter(|w| is_building(&w.tags)) {
        used.insert(way.id);
        if let Some(b) = footprint(&way.refs).and_then(|f| Building::new(f, building_height_m(&way.tags, options))) {
            out.push(b);
        }
    }
    let multipolygons: Vec<_> = raw
        .relations
        .iter()
        .filter(|r| r.tags.get("type").is_some_and(|t| t == "multipolygon") && is_building(&r.tags))
        .collect();
    if multipolygons.is_empty() {
        return out;
    }
    let ways_by_id: HashMap<i64, &RawWay> = raw.ways.iter().map(|w| (w.id, w)).collect();
    for relation in multipolygons {
        let height_m = building_height_m(&relation.tags, options);
        for (id, _) in relation.way_members.iter().filter(|(_, role)| role == "outer") {
            let Some(way) = ways_by_id.get(id) else {
                continue;
            };
            if used.insert(*id)
                && let Some(b) = footprint(&way.refs).and_then(|f| Building::new(f, height_m))
            {
                out.push(b);
            }
        }
    }
    out
}

/// Turns raw elements into a road map (see the module docs).
fn build(raw: RawOsm, source: &Path, options: &MapOptions) -> Result<RoadMap, MapError> {
    let mut pieces = Vec::new();
    for way in &raw.ways {
        let Some(attributes) = road_attributes(&way.tags, options) else {
            continue;
        };
        // A clipped extract keeps ways whose nodes lie partly outside it: keep the parts inside.
        let located: Vec<Option<(i64, (f64, f64))>> =
            way.refs.iter().map(|r| raw.nodes.get(r).map(|&position| (*r, position))).collect();
        for run in located.split(Option::is_none) {
            let mut nodes: Vec<_> = run.iter().flatten().copied().collect();
            nodes.dedup_by_key(|(id, _)| *id);
            if nodes.len() >= 2 {
                pieces.push(Piece { attributes, osm_id: way.id, nodes });
            }
        }
    }
    if pieces.is_empty() {
        return Err(MapError::NoDrivableWay { path: source.to_path_buf() });
    }
    let origin = choose_origin(&raw, &pieces, options);
    let mut index_of = HashMap::new();
    let mut nodes = Vec::new();
    let mut ways = Vec::with_capacity(pieces.len());
    for Piece { attributes, osm_id, nodes: located } in pieces {
        let way_nodes = located
            .iter()
            .map(|&(id, (lat, lon))| {
                *index_of.entry(id).or_insert_with(|| {
                    nodes.push(origin.to_enu(lat, lon));
                    nodes.len() - 1
                })
            })
            .collect();
        ways.push(Way {
            osm_id,
            class: attributes.class,
            oneway: attributes.oneway,
            lanes: attributes.lanes,
            width_m: attributes.width_m,
            nodes: way_nodes,
            roundabout: attributes.roundabout,
        });
    }
    let map = RoadMap::from_parts(origin, nodes, ways, buildings(&raw, &origin, options));
    Ok(if options.keep_largest_component { map.largest_component() } else { map })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A hand-made extract; node 99 is outside it (a clipped way), ways 105 (footway),
    /// 111 (private), 112 (area) are not drivable and 107 is cut off from the rest.
    ///
    /// ```text
    ///        G(7)
    ///        |
    ///  A(1)--B(2)--C(3)--S(40)   A–B–C two-way, C→E one-way, E→D one-way (oneway=-1 on D–E)
    ///  |            |
    ///  F(6)--D(4)--E(5)          F–D and A–F two-way
    /// ```
    const EXTRACT: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<osm version="0.6" generator="hand">
  <bounds minlat="60.1600" minlon="24.9300" maxlat="60.1700" maxlon="24.9500"/>
  <node id="1" lat="60.1650" lon="24.9350"/>
  <node id="2" lat="60.1650" lon="24.9400"><tag k="highway" v="traffic_signals"/></node>
  <node id="3" lat="60.1650" lon="24.9450"/>
  <node id="4" lat="60.1620" lon="24.9400"/>
  <node id="5" lat="60.1620" lon="24.9450"/>
  <node id="6" lat="60.1620" lon="24.9350"/>
  <node id="7" lat="60.1680" lon="24.9400"/>
  <node id="8" lat="60.1695" lon="24.9400"/>
  <node id="20" lat="60.1690" lon="24.9310"/>
  <node id="21" lat="60.1690" lon="24.9320"/>
  <node id="40" lat="60.1650" lon="24.9480"/>
  <node id="30" lat="60.1630" lon="24.9360"/>
  <node id="31" lat="60.1640" lon="24.9360"/>
  <node id="32" lat="60.1640" lon="24.9380"/>
  <node id="33" lat="60.1630" lon="24.9380"/>
  <node id="34" lat="60.1660" lon="24.9410"/>
  <node id="35" lat="60.1660" lon="24.9430"/>
  <node id="36" lat="60.1670" lon="24.9430"/>
  <node id="37" lat="60.1670" lon="24.9410"/>
  <node id="50" lat="60.1630" lon="24.9420"/>
  <node id="51" lat="60.1630" lon="24.9440"/>
  <node id="52" lat="60.1640" lon="24.9440"/>
  <way id="100"><nd ref="1"/><nd ref="2"/><nd ref="3"/>
    <tag k="highway" v="residential"/><tag k="name" v="Testikatu &amp; Co"/></way>
  <way id="101"><nd ref="3"/><nd ref="5"/>
    <tag k="highway" v="tertiary"/><tag k="oneway" v="yes"/><tag k="lanes" v="2"/><tag k="width" v="7.5 m"/></way>
  <way id="102"><nd ref="4"/><nd ref="5"/>
    <tag k="highway" v="residential"/><tag k="oneway" v="-1"/><tag k="lanes" v="1;2"/></way>
  <way id="103"><nd ref="6"/><nd ref="4"/><tag k="highway" v="living_street"/><tag k="width" v="6.5"/></way>
  <way id="104"><nd ref="1"/><nd ref="6"/><tag k="highway" v="unclassified"/></way>
  <way id="105"><nd ref="2"/><nd ref="4"/><tag k="highway" v="footway"/></way>
  <way id="106"><nd ref="2"/><nd ref="7"/><nd ref="99"/><nd ref="8"/><tag k="highway" v="residential"/></way>
  <way id="107"><nd ref="20"/><nd ref="21"/><tag k="highway" v="residential"/></way>
  <way id="110"><nd ref="3"/><nd ref="40"/><tag k="highway" v="service"/><tag k="access" v="private"/></way>
  <way id="111"><nd ref="4"/><nd ref="1"/><tag k="highway" v="residential"/><tag k="access" v="private"/></way>
  <way id="112"><nd ref="2"/><nd ref="6"/><nd ref="4"/><nd ref="2"/><tag k="highway" v="residential"/><tag k="area" v="yes"/></way>
  <way id="120"><nd ref="30"/><nd ref="31"/><nd ref="32"/><nd ref="33"/><nd ref="30"/>
    <tag k="building" v="yes"/><tag k="building:levels" v="5"/></way>
  <way id="121"><nd ref="34"/><nd ref="35"/><nd ref="36"/><nd ref="37"/><nd ref="34"/>
    <tag k="building" v="apartments"/><tag k="height" v="20 m"/></way>
  <way id="122"><nd ref="50"/><nd ref="51"/><nd ref="52"/><nd ref="50"/></way>
  <way id="123"><nd ref="30"/><nd ref="98"/><nd ref="32"/><nd ref="30"/><tag k="building" v="yes"/></way>
  <relation id="200"><member type="way" ref="122" role="outer"/>
    <tag k="type" v="multipolygon"/><tag k="building" v="yes"/><tag k="height" v="9"/></relation>
</osm>
"#;

    fn read(xml: &str, options: &MapOptions) -> Result<RoadMap, MapError> {
        read_osm_xml(xml.as_bytes(), Path::new("test.osm"), options)
    }

    fn node_at(map: &RoadMap, lat: f64, lon: f64) -> usize {
        let p = map.origin.to_enu(lat, lon);
        map.nearest_node(p)
            .filter(|&n| (map.nodes[n] - p).norm() < 0.01)
            .unwrap_or_else(|| panic!("no node at {lat}, {lon}"))
    }

    fn way_by_id(map: &RoadMap, osm_id: i64) -> &Way {
        map.ways.iter().find(|w| w.osm_id == osm_id).unwrap_or_else(|| panic!("no way {osm_id}"))
    }

    #[test]
    fn extract_keeps_drivable_ways_of_the_largest_component() {
        let map = read(EXTRACT, &MapOptions::default()).unwrap();
        map.validate().unwrap();
        let mut ids: Vec<i64> = map.ways.iter().map(|w| w.osm_id).collect();
        ids.sort_unstable();
        assert_eq!(ids, vec![100, 101, 102, 103, 104, 106, 110]);
        // A–G, plus the service stub S; 8, 20, 21 and the building nodes are gone.
        assert_eq!(map.nodes.len(), 8);
        assert_eq!(map.edges.len(), 14);
        assert_eq!(map.strongly_connected_components().1, 1);
    }

    #[test]
    fn extract_reads_oneway_lanes_and_width_tags() {
        let map = read(EXTRACT, &MapOptions::default()).unwrap();
        let residential = way_by_id(&map, 100);
        assert_eq!(residential.oneway, Oneway::No);
        assert_eq!(residential.lanes, 2);
        assert!((residential.width_m - 6.4).abs() < 1e-12);
        let forward = way_by_id(&map, 101);
        assert_eq!((forward.class, forward.oneway, forward.lanes), (RoadClass::Tertiary, Oneway::Forward, 2));
        assert!((forward.width_m - 7.5).abs() < 1e-12);
        let backward = way_by_id(&map, 102);
        assert_eq!((backward.oneway, backward.lanes), (Oneway::Backward, 1));
        assert!((backward.width_m - 3.2).abs() < 1e-12);
        let living = way_by_id(&map, 103);
        assert_eq!(living.class, RoadClass::Residential);
        assert!((living.width_m - 6.5).abs() < 1e-12);
        assert_eq!(way_by_id(&map, 110).class, RoadClass::Service);
    }

    #[test]
    fn extract_edges_follow_the_allowed_directions() {
        let map = read(EXTRACT, &MapOptions::default()).unwrap();
        let c = node_at(&map, 60.1650, 24.9450);
        let d = node_at(&map, 60.1620, 24.9400);
        let e = node_at(&map, 60.1620, 24.9450);
        let has_edge = |from, to| map.edges.iter().any(|x| x.from == from && x.to == to);
        assert!(has_edge(c, e) && !has_edge(e, c));
        assert!(has_edge(e, d) && !has_edge(d, e));
        let along = map.route_between_nodes(c, e).unwrap();
        assert_eq!(along.nodes, vec![c, e]);
        // E → C must go E→D→F→A→B→C.
        let around = map.route_between_nodes(e, c).unwrap();
        assert_eq!(around.nodes.len(), 6);
        assert!(around.length_m > 3.0 * along.length_m);
    }

    #[test]
    fn extract_splits_a_clipped_way_at_the_missing_node() {
        let map = read(EXTRACT, &MapOptions::default()).unwrap();
        let clipped: Vec<_> = map.ways.iter().filter(|w| w.osm_id == 106).collect();
        assert_eq!(clipped.len(), 1);
        let b = node_at(&map, 60.1650, 24.9400);
        let g = node_at(&map, 60.1680, 24.9400);
        assert_eq!(clipped[0].nodes, vec![b, g]);
    }

    #[test]
    fn extract_joins_ways_at_shared_nodes_into_junctions() {
        let map = read(EXTRACT, &MapOptions::default()).unwrap();
        let b = node_at(&map, 60.1650, 24.9400);
        let c = node_at(&map, 60.1650, 24.9450);
        assert_eq!(map.junctions(), {
            let mut j = vec![b, c];
            j.sort_unstable();
            j
        });
        assert_eq!(map.neighbours(b).len(), 3);
    }

    #[test]
    fn extract_origin_is_the_centre_of_its_bounds() {
        let map = read(EXTRACT, &MapOptions::default()).unwrap();
        assert!((map.origin.lat_deg - 60.165).abs() < 1e-12);
        assert!((map.origin.lon_deg - 24.94).abs() < 1e-12);
        let b = node_at(&map, 60.1650, 24.9400);
        assert!(map.nodes[b].coords.norm() < 1e-6);
        let given = GeoOrigin { lat_deg: 60.0, lon_deg: 25.0 };
        let moved = read(EXTRACT, &MapOptions { origin: Some(given), ..MapOptions::default() }).unwrap();
        assert_eq!(moved.origin, given);
    }

    #[test]
    fn extract_without_bounds_is_centred_on_its_roads() {
        let xml =
            EXTRACT.replace(r#"<bounds minlat="60.1600" minlon="24.9300" maxlat="60.1700" maxlon="24.9500"/>"#, "");
        let map = read(&xml, &MapOptions::default()).unwrap();
        // Road nodes span 60.1620–60.1690: the disconnected way counts (the origin is chosen
        // before the component filter), node 8 does not (a one-node piece of a clipped way).
        assert!((map.origin.lat_deg - (60.1620 + 60.1690) / 2.0).abs() < 1e-12);
        assert!((map.origin.lon_deg - (24.9310 + 24.9480) / 2.0).abs() < 1e-12);
    }

    #[test]
    fn extract_without_component_filter_keeps_the_disconnected_piece() {
        let map = read(EXTRACT, &MapOptions { keep_largest_component: false, ..MapOptions::default() }).unwrap();
        map.validate().unwrap();
        assert_eq!(map.ways.len(), 8);
        assert_eq!(map.nodes.len(), 10);
        assert_eq!(map.strongly_connected_components().1, 2);
    }

    #[test]
    fn extract_buildings_are_counter_clockwise_with_tagged_heights() {
        let map = read(EXTRACT, &MapOptions::default()).unwrap();
        let heights: Vec<f64> = map.buildings.iter().map(|b| b.height_m).collect();
        assert_eq!(heights, vec![15.0, 20.0, 9.0]);
        for b in &map.buildings {
            assert_eq!(b.footprint_m.len(), if b.height_m == 9.0 { 3 } else { 4 });
            assert!(super::super::doubled_signed_area_m2(&b.footprint_m) > 0.0);
        }
        // Way 120 spans 0.001° of latitude × 0.002° of longitude ≈ 111.4 m × 111.0 m.
        let area_m2 = super::super::doubled_signed_area_m2(&map.buildings[0].footprint_m) / 2.0;
        assert!((area_m2 - 111.4 * 111.0).abs() < 100.0, "{area_m2}");
    }

    #[test]
    fn default_building_height_applies_without_tags() {
        let xml = EXTRACT.replace(r#"<tag k="building:levels" v="5"/>"#, "");
        let options = MapOptions { default_building_height_m: 7.0, ..MapOptions::default() };
        assert_eq!(read(&xml, &options).unwrap().buildings[0].height_m, 7.0);
    }

    #[test]
    fn tag_values_parse_leniently() {
        assert_eq!(parse_metres("7.5"), Some(7.5));
        assert_eq!(parse_metres(" 12 m "), Some(12.0));
        assert_eq!(parse_metres("12m"), Some(12.0));
        assert_eq!(parse_metres("10'"), None);
        assert_eq!(parse_metres("-3"), None);
        assert_eq!(parse_metres("NaN"), None);
        let tags = |pairs: &[(&str, &str)]| {
            pairs.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect::<HashMap<_, _>>()
        };
        let options = MapOptions::default();
        let motorway = road_attributes(&tags(&[("highway", "motorway")]), &options).unwrap();
        assert_eq!((motorway.oneway, motorway.lanes), (Oneway::Forward, 2));
        let roundabout =
            road_attributes(&tags(&[("highway", "primary"), ("junction", "roundabout")]), &options).unwrap();
        assert_eq!((roundabout.oneway, roundabout.lanes), (Oneway::Forward, 1));
        let not_oneway = road_attributes(&tags(&[("highway", "motorway_link"), ("oneway", "no")]), &options).unwrap();
        assert_eq!((not_oneway.oneway, not_oneway.lanes), (Oneway::No, 2));
        let reverse = road_attributes(&tags(&[("highway", "service"), ("oneway", "reverse")]), &options);
        assert_eq!(reverse.map(|a| a.oneway), Some(Oneway::Backward));
        let bad_lanes = road_attributes(&tags(&[("highway", "trunk"), ("lanes", "many")]), &options);
        assert_eq!(bad_lanes.map(|a| a.lanes), Some(2));
        assert!(road_attributes(&tags(&[("highway", "cycleway")]), &options).is_none());
        assert!(road_attributes(&tags(&[("highway", "primary"), ("access", "no")]), &options).is_none());
    }

    #[test]
    fn extract_without_roads_is_no_drivable_way() {
        let xml = r#"<osm><node id="1" lat="60" lon="24"/><node id="2" lat="60.001" lon="24"/>
            <way id="1"><nd ref="1"/><nd ref="2"/><tag k="highway" v="footway"/></way></osm>"#;
        let err = read(xml, &MapOptions::default()).unwrap_err();
        assert!(matches!(err, MapError::NoDrivableWay { .. }), "{err}");
        assert!(err.to_string().contains("test.osm"));
    }

    #[test]
    fn malformed_xml_is_a_parse_error_naming_the_file() {
        for xml in [
            "",
            "hello",
            "<osm><node id=\"1\" lat=\"x\" lon=\"24\"/></osm>",
            "<osm><node id=\"1\" lat=\"91\" lon=\"24\"/></osm>",
            "<osm><way id=\"1\"><nd/></way></osm>",
            "<osm><way></node></osm>",
            &EXTRACT[..EXTRACT.len() / 2],
        ] {
            let err = read(xml, &MapOptions::default()).unwrap_err();
            assert!(matches!(err, MapError::Parse { .. }), "{xml:?}: {err}");
            assert!(err.to_string().starts_with("test.osm: "), "{err}");
        }
    }

    #[test]
    fn read_osm_picks_the_format_by_extension_and_names_missing_files() {
        let dir = tempfile::tempdir().unwrap();
        let xml_path = dir.path().join("extract.osm");
        std::fs::write(&xml_path, EXTRACT).unwrap();
        assert_eq!(read_osm(&xml_path, &MapOptions::default()).unwrap().ways.len(), 7);
        let pbf_path = dir.path().join("extract.osm.pbf");
        std::fs::write(&pbf_path, EXTRACT).unwrap();
        assert!(matches!(read_osm(&pbf_path, &MapOptions::default()), Err(MapError::Parse { .. })));
        let missing = dir.path().join("missing.osm");
        let err = read_osm(&missing, &MapOptions::default()).unwrap_err();
        assert!(matches!(err, MapError::Io { .. }));
        assert!(err.to_string().contains("missing.osm"));
        let unknown = dir.path().join("extract.json");
        assert!(matches!(read_osm(&unknown, &MapOptions::default()), Err(MapError::Parse { .. })));
    }

    proptest! {
        #[test]
        fn random_bytes_are_an_error_for_both_readers(bytes in prop::collection::vec(any::<u8>(), 0..2048)) {
            let source = Path::new("random.bin");
            prop_assert!(read_osm_xml(&bytes, source, &MapOptions::default()).is_err());
            prop_assert!(read_osm_pbf(&bytes, source, &MapOptions::default()).is_err());
        }

        #[test]
        fn truncated_xml_never_panics(cut in 0usize..EXTRACT.len()) {
            let result = read_osm_xml(&EXTRACT.as_bytes()[..cut], Path::new("cut.osm"), &MapOptions::default());
            prop_assert!(result.is_err() || EXTRACT[cut..].trim().is_empty());
        }
    }
}

#[cfg(test)]
mod helsinki_tests {
    //! The shipped extract (assets/maps/helsinki.osm.pbf, see its README): measured facts,
    //! asserted with a few percent of slack so a reader change that loses roads shows up.
    use super::*;

    const HELSINKI_PBF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/maps/helsinki.osm.pbf");

    fn read(keep_largest_component: bool) -> RoadMap {
        let options = MapOptions { keep_largest_component, ..MapOptions::default() };
        read_osm(Path::new(HELSINKI_PBF), &options).unwrap()
    }

    fn assert_near(what: &str, value: f64, expected: f64, tolerance: f64) {
        assert!((value - expected).abs() <= tolerance, "{what}: measured {value}, expected {expected} ± {tolerance}");
    }

    #[test]
    fn helsinki_extract_covers_about_one_by_one_point_seven_km() {
        let map = read(true);
        let (min, max) = map.bounds();
        assert_near("east-west extent, m", max.x - min.x, 1008.0, 30.0);
        assert_near("north-south extent, m", max.y - min.y, 1663.0, 30.0);
        // The header bbox is centred on the origin: 1012 m × 1667 m.
        assert!(min.x > -510.0 && max.x < 510.0 && min.y > -840.0 && max.y < 840.0);
        assert_near("origin latitude", map.origin.lat_deg, 60.171634, 1e-6);
        assert_near("origin longitude", map.origin.lon_deg, 24.944295, 1e-6);
    }

    #[test]
    fn helsinki_drivable_network_has_about_a_thousand_ways_and_32_km() {
        let map = read(false);
        map.validate().unwrap();
        assert_near("drivable ways", map.ways.len() as f64, 960.0, 30.0);
        assert_near("junctions", map.junctions().len() as f64, 267.0, 10.0);
        assert_near("road length, km", map.total_road_length_m() / 1000.0, 32.27, 1.0);
    }

    #[test]
    fn helsinki_largest_component_keeps_most_of_the_network() {
        let map = read(true);
        map.validate().unwrap();
        assert_eq!(map.strongly_connected_components().1, 1);
        assert_near("drivable ways", map.ways.len() as f64, 859.0, 30.0);
        assert_near("junctions", map.junctions().len() as f64, 238.0, 10.0);
        assert_near("road length, km", map.total_road_length_m() / 1000.0, 27.90, 1.0);
        let oneways = map.ways.iter().filter(|w| w.oneway != Oneway::No).count();
        assert_near("one-way ways", oneways as f64, 393.0, 20.0);
        assert_near("buildings", map.buildings.len() as f64, 446.0, 15.0);
        assert!(map.buildings.iter().all(|b| b.height_m > 0.0 && b.footprint_m.len() >= 3));
    }

    #[test]
    fn helsinki_routes_between_its_two_most_distant_junctions() {
        let map = read(true);
        let junctions = map.junctions();
        let (a, b) = junctions
            .iter()
            .flat_map(|&a| junctions.iter().map(move |&b| (a, b)))
            .max_by(|&(a, b), &(c, d)| {
                let dist = |x: usize, y: usize| (map.nodes[x] - map.nodes[y]).norm();
                dist(a, b).total_cmp(&dist(c, d))
            })
            .unwrap();
        let straight_m = (map.nodes[a] - map.nodes[b]).norm();
        assert!(straight_m > 1500.0, "{straight_m}");
        for (from, to) in [(a, b), (b, a)] {
            let route = map.route_between_nodes(from, to).unwrap();
            assert_eq!((route.nodes[0], *route.nodes.last().unwrap()), (from, to));
            assert!(route.length_m >= straight_m && route.length_m < 2.0 * straight_m);
            for pair in route.nodes.windows(2) {
                assert!(
                    map.out_edges[pair[0]].iter().any(|&e| map.edges[e].to == pair[1]),
                    "{} → {} is not a directed edge",
                    pair[0],
                    pair[1]
                );
            }
        }
    }

    #[test]
    fn truncated_or_corrupted_helsinki_bytes_never_panic() {
        let bytes = std::fs::read(HELSINKI_PBF).unwrap();
        let source = Path::new("damaged.osm.pbf");
        for k in 1..12 {
            let cut = bytes.len() * k / 12;
            if let Ok(map) = read_osm_pbf(&bytes[..cut], source, &MapOptions::default()) {
                map.validate().unwrap();
            }
            let mut flipped = bytes.clone();
            for i in (cut..bytes.len()).step_by(997) {
                flipped[i] ^= 0x5a;
            }
            if let Ok(map) = read_osm_pbf(&flipped, source, &MapOptions::default()) {
                map.validate().unwrap();
            }
        }
    }
}
