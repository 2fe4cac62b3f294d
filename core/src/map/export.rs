//! Writing a [`RoadMap`] as an OpenStreetMap XML extract, so a generated city opens in other
//! tools (JOSM, osmium, QGIS) and reads back through [`super::read_osm_xml`] as the same map.

use super::{Oneway, RoadMap};
use std::fmt::Write;

/// The map as OSM XML (version 0.6): a node per map node and building corner, a way per
/// road (`highway`, `oneway`, `lanes`, `width`, `junction=roundabout`) and per building
/// (`building=yes`, `height`). The declared bounds are centred on the map's origin, so reading
/// the file back puts every node where it was.
pub fn write_osm_xml(map: &RoadMap) -> String {
    let mut out = String::new();
    let geodetic: Vec<(f64, f64)> = map.nodes.iter().map(|&p| map.origin.to_geodetic(p)).collect();
    let corners: Vec<(f64, f64)> =
        map.buildings.iter().flat_map(|b| b.footprint_m.iter().map(|&p| map.origin.to_geodetic(p))).collect();
    let (o_lat, o_lon) = (map.origin.lat_deg, map.origin.lon_deg);
    let (d_lat, d_lon) = geodetic
        .iter()
        .chain(&corners)
        .fold((1e-6f64, 1e-6f64), |(a, b), &(lat, lon)| (a.max((lat - o_lat).abs()), b.max((lon - o_lon).abs())));
    let _ = writeln!(out, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(out, r#"<osm version="0.6" generator="deepgoal">"#);
    let _ = writeln!(
        out,
        r#"  <bounds minlat="{:.9}" minlon="{:.9}" maxlat="{:.9}" maxlon="{:.9}"/>"#,
        o_lat - d_lat,
        o_lon - d_lon,
        o_lat + d_lat,
        o_lon + d_lon
    );
    for (i, (lat, lon)) in geodetic.iter().chain(&corners).enumerate() {
        let _ = writeln!(out, r#"  <node id="{}" lat="{lat:.9}" lon="{lon:.9}"/>"#, i + 1);
    }
    let mut way_id = 0;
    for way in &map.ways {
        way_id += 1;
        let _ = writeln!(out, r#"  <way id="{way_id}">"#);
        for &n in &way.nodes {
            let _ = writeln!(out, r#"    <nd ref="{}"/>"#, n + 1);
        }
        let _ = writeln!(out, r#"    <tag k="highway" v="{}"/>"#, way.class.osm_name());
        match way.oneway {
            Oneway::No => {
                let _ = writeln!(out, r#"    <tag k="oneway" v="no"/>"#);
            }
            Oneway::Forward => {
                let _ = writeln!(out, r#"    <tag k="oneway" v="yes"/>"#);
            }
            Oneway::Backward => {
                let _ = writeln!(out, r#"    <tag k="oneway" v="-1"/>"#);
            }
        }
        if way.roundabout {
            let _ = writeln!(out, r#"    <tag k="junction" v="roundabout"/>"#);
        }
        let _ = writeln!(out, r#"    <tag k="lanes" v="{}"/>"#, way.lanes);
        let _ = writeln!(out, r#"    <tag k="width" v="{:.3}"/>"#, way.width_m);
        let _ = writeln!(out, "  </way>");
    }
    let mut corner_id = geodetic.len();
    for building in &map.buildings {
        way_id += 1;
        let _ = writeln!(out, r#"  <way id="{way_id}">"#);
        let first = corner_id + 1;
        for _ in &building.footprint_m {
            corner_id += 1;
            let _ = writeln!(out, r#"    <nd ref="{corner_id}"/>"#);
        }
        let _ = writeln!(out, r#"    <nd ref="{first}"/>"#);
        let _ = writeln!(out, r#"    <tag k="building" v="yes"/>"#);
        let _ = writeln!(out, r#"    <tag k="height" v="{:.2}"/>"#, building.height_m);
        let _ = writeln!(out, "  </way>");
    }
    out.push_str("</osm>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{CitySpec, MapOptions, city, read_osm_xml};
    use std::path::Path;

    #[test]
    fn a_written_city_reads_back_as_the_same_roads_and_buildings() {
        let map = city(&CitySpec { seed: 5, ..CitySpec::default() }).unwrap();
        let xml = write_osm_xml(&map);
        let back = read_osm_xml(xml.as_bytes(), Path::new("city.osm"), &MapOptions::default()).unwrap();
        assert!((back.origin.lat_deg - map.origin.lat_deg).abs() < 1e-9);
        assert_eq!(back.ways.len(), map.ways.len());
        for (w, (a, b)) in map.ways.iter().zip(&back.ways).enumerate() {
            assert_eq!(
                (a.class, a.oneway, a.lanes, a.roundabout),
                (b.class, b.oneway, b.lanes, b.roundabout),
                "way {w}"
            );
            assert!((a.width_m - b.width_m).abs() < 1e-3);
            for (p, q) in map.way_polyline(w).iter().zip(back.way_polyline(w)) {
                assert!((p - q).norm() < 1e-3, "way {w}: {p} vs {q}");
            }
        }
        assert_eq!(back.buildings.len(), map.buildings.len());
        assert_eq!(back.junctions().len(), map.junctions().len());
        assert!((back.total_road_length_m() - map.total_road_length_m()).abs() < 0.1);
    }
}
