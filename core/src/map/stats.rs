//! What a map holds: road length by class, junctions by number of arms and shape, roundabouts,
//! dead ends, buildings (`deepgoal map-stats`), so users and tests can see that worlds differ.

use super::{Oneway, RoadMap};
use crate::geometry::wrap_angle;
use nalgebra::Point2;
use serde::Serialize;
use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::fmt;

/// Two arms at least this far from opposite (radians) do not continue each other.
const STRAIGHT_TOLERANCE_RAD: f64 = 30.0 * PI / 180.0;

/// Junctions by shape (roundabout entries are counted with their roundabout instead).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct JunctionShapes {
    /// Three arms, two of which continue each other.
    pub t: usize,
    /// Three arms, none continuing another.
    pub y: usize,
    /// Four arms in two straight pairs.
    pub x: usize,
    /// Four arms otherwise.
    pub skewed_four: usize,
    /// Five arms or more.
    pub five_plus: usize,
}

/// The shape of one junction (see [`junction_shapes`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub enum JunctionShape {
    /// Three arms, two of which continue each other.
    T,
    /// Three arms, none continuing another.
    Y,
    /// Four arms in two straight pairs.
    X,
    /// Four arms otherwise.
    SkewedFour,
    /// Five arms or more.
    FivePlus,
    /// A junction on a roundabout's ring (where a road enters or leaves it).
    Roundabout,
}

impl JunctionShape {
    /// Every shape, in table order.
    pub const ALL: [JunctionShape; 6] = [Self::T, Self::Y, Self::X, Self::SkewedFour, Self::FivePlus, Self::Roundabout];

    /// A short name for tables: `T`, `Y`, `X`, `skewed 4`, `5+`, `roundabout`.
    pub fn name(self) -> &'static str {
        match self {
            Self::T => "T",
            Self::Y => "Y",
            Self::X => "X",
            Self::SkewedFour => "skewed 4",
            Self::FivePlus => "5+",
            Self::Roundabout => "roundabout",
        }
    }
}

/// The figures [`map_stats`] reads off a map.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapStats {
    /// Road length, kilometres (each segment once, whatever its directions).
    pub road_km: f64,
    /// Road length per OSM class, kilometres.
    pub km_by_class: BTreeMap<String, f64>,
    /// Length of one-way roads other than roundabout rings, kilometres.
    pub oneway_km: f64,
    /// Graph nodes.
    pub nodes: usize,
    /// Ways.
    pub ways: usize,
    /// Junctions (three or more arms), roundabout entries included.
    pub junctions: usize,
    /// Junctions by number of arms.
    pub junctions_by_arms: BTreeMap<usize, usize>,
    /// Junctions off roundabouts by shape.
    pub shapes: JunctionShapes,
    /// Roundabouts (connected rings of `junction=roundabout` ways).
    pub roundabouts: usize,
    /// Radius of each roundabout (mean distance of its ring from the ring's centre), metres.
    pub roundabout_radii_m: Vec<f64>,
    /// Nodes with a single neighbour.
    pub dead_ends: usize,
    /// Lane counts of the ways: lanes → kilometres.
    pub km_by_lanes: BTreeMap<u32, f64>,
    /// Building footprints.
    pub buildings: usize,
    /// Mean building height, metres (0 without buildings).
    pub mean_building_height_m: f64,
    /// Extent of the roads, metres (east–west, south–north).
    pub extent_m: [f64; 2],
}

/// The shape of a junction off roundabouts from the directions of its arms (`None` under three).
fn shape(directions: &[f64]) -> Option<JunctionShape> {
    let straight = |i: usize, j: usize| wrap_angle(directions[i] - directions[j]).abs() > PI - STRAIGHT_TOLERANCE_RAD;
    match directions.len() {
        3 if (0..3).any(|i| (i + 1..3).any(|j| straight(i, j))) => Some(JunctionShape::T),
        3 => Some(JunctionShape::Y),
        4 => {
            let pairings = [[(0, 1), (2, 3)], [(0, 2), (1, 3)], [(0, 3), (1, 2)]];
            if pairings.iter().any(|p| p.iter().all(|&(i, j)| straight(i, j))) {
                Some(JunctionShape::X)
            } else {
                Some(JunctionShape::SkewedFour)
            }
        }
        n if n >= 5 => Some(JunctionShape::FivePlus),
        _ => None,
    }
}

/// Which nodes lie on a roundabout's ring (a `junction=roundabout` way).
fn on_rings(map: &RoadMap) -> Vec<bool> {
    let mut on_ring = vec![false; map.nodes.len()];
    for way in map.ways.iter().filter(|w| w.roundabout) {
        for &n in &way.nodes {
            on_ring[n] = true;
        }
    }
    on_ring
}

/// The shape of every junction of `map` (three or more arms), by node; `None` elsewhere.
/// A junction on a roundabout's ring is [`JunctionShape::Roundabout`], the others are
/// told by the directions of their arms (to their neighbouring nodes).
pub fn junction_shapes(map: &RoadMap) -> Vec<Option<JunctionShape>> {
    shapes_with_rings(map, &on_rings(map))
}

/// [`junction_shapes`] with the ring nodes known ([`on_rings`]).
fn shapes_with_rings(map: &RoadMap, on_ring: &[bool]) -> Vec<Option<JunctionShape>> {
    let mut shapes = vec![None; map.nodes.len()];
    for n in map.junctions() {
        shapes[n] = if on_ring[n] {
            Some(JunctionShape::Roundabout)
        } else {
            let directions: Vec<f64> = map
                .neighbours(n)
                .iter()
                .map(|&m| {
                    let d = map.nodes[m] - map.nodes[n];
                    d.y.atan2(d.x)
                })
                .collect();
            shape(&directions)
        };
    }
    shapes
}

/// Reads the figures of [`MapStats`] off `map`.
pub fn map_stats(map: &RoadMap) -> MapStats {
    let mut km_by_class = BTreeMap::new();
    let mut km_by_lanes = BTreeMap::new();
    let mut oneway_km = 0.0;
    for (w, way) in map.ways.iter().enumerate() {
        let km = crate::geometry::polyline::length_m(&map.way_polyline(w)) / 1000.0;
        *km_by_class.entry(way.class.osm_name().to_owned()).or_insert(0.0) += km;
        *km_by_lanes.entry(way.lanes).or_insert(0.0) += km;
        if way.oneway != Oneway::No && !way.roundabout {
            oneway_km += km;
        }
    }
    // Roundabouts: nodes of ring ways joined into rings (union–find).
    let mut parent: Vec<usize> = (0..map.nodes.len()).collect();
    fn root(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    let on_ring = on_rings(map);
    for way in map.ways.iter().filter(|w| w.roundabout) {
        for pair in way.nodes.windows(2) {
            let (a, b) = (root(&mut parent, pair[0]), root(&mut parent, pair[1]));
            parent[a] = b;
        }
    }
    let mut rings: BTreeMap<usize, Vec<Point2<f64>>> = BTreeMap::new();
    for n in (0..map.nodes.len()).filter(|&n| on_ring[n]) {
        let r = root(&mut parent, n);
        rings.entry(r).or_default().push(map.nodes[n]);
    }
    let roundabout_radii_m: Vec<f64> = rings
        .values()
        .map(|points| {
            let centre = points.iter().fold(Point2::origin(), |c, p| c + p.coords) / points.len() as f64;
            points.iter().map(|p| (p - centre).norm()).sum::<f64>() / points.len() as f64
        })
        .collect();
    let mut junctions_by_arms = BTreeMap::new();
    let mut shapes = JunctionShapes::default();
    let junctions = map.junctions();
    let shape_of = shapes_with_rings(map, &on_ring);
    for &n in &junctions {
        *junctions_by_arms.entry(map.neighbours(n).len()).or_insert(0) += 1;
        match shape_of[n] {
            Some(JunctionShape::T) => shapes.t += 1,
            Some(JunctionShape::Y) => shapes.y += 1,
            Some(JunctionShape::X) => shapes.x += 1,
            Some(JunctionShape::SkewedFour) => shapes.skewed_four += 1,
            Some(JunctionShape::FivePlus) => shapes.five_plus += 1,
            Some(JunctionShape::Roundabout) | None => {}
        }
    }
    let dead_ends = (0..map.nodes.len()).filter(|&n| map.neighbours(n).len() == 1).count();
    let (lo, hi) = map.bounds();
    MapStats {
        road_km: map.total_road_length_m() / 1000.0,
        km_by_class,
        oneway_km,
        nodes: map.nodes.len(),
        ways: map.ways.len(),
        junctions: junctions.len(),
        junctions_by_arms,
        shapes,
        roundabouts: rings.len(),
        roundabout_radii_m,
        dead_ends,
        km_by_lanes,
        buildings: map.buildings.len(),
        mean_building_height_m: if map.buildings.is_empty() {
            0.0
        } else {
            map.buildings.iter().map(|b| b.height_m).sum::<f64>() / map.buildings.len() as f64
        },
        extent_m: [hi.x - lo.x, hi.y - lo.y],
    }
}

impl fmt::Display for MapStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "extent       {:.0} m × {:.0} m", self.extent_m[0], self.extent_m[1])?;
        writeln!(
            f,
            "roads        {:.2} km in {} ways, {} nodes ({:.2} km one-way)",
            self.road_km, self.ways, self.nodes, self.oneway_km
        )?;
        let classes: Vec<String> = self.km_by_class.iter().map(|(c, km)| format!("{c} {km:.2}")).collect();
        writeln!(f, "by class     {} km", classes.join(", "))?;
        let lanes: Vec<String> = self.km_by_lanes.iter().map(|(l, km)| format!("{l}: {km:.2}")).collect();
        writeln!(f, "by lanes     {} km", lanes.join(", "))?;
        let arms: Vec<String> = self.junctions_by_arms.iter().map(|(a, n)| format!("{a} arms: {n}")).collect();
        writeln!(f, "junctions    {} ({})", self.junctions, arms.join(", "))?;
        let s = &self.shapes;
        writeln!(
            f,
            "shapes       T {}, Y {}, X {}, skewed four-way {}, five or more {}",
            s.t, s.y, s.x, s.skewed_four, s.five_plus
        )?;
        let radii: Vec<String> = self.roundabout_radii_m.iter().map(|r| format!("{r:.0}")).collect();
        if radii.is_empty() {
            writeln!(f, "roundabouts  0")?;
        } else {
            writeln!(f, "roundabouts  {} (radius {} m)", self.roundabouts, radii.join(", "))?;
        }
        writeln!(f, "dead ends    {}", self.dead_ends)?;
        write!(f, "buildings    {} (mean height {:.1} m)", self.buildings, self.mean_building_height_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{CitySpec, GridSpec, city, grid_layout};

    #[test]
    fn the_grid_has_ts_and_crosses_and_no_roundabout() {
        let stats = map_stats(&grid_layout(&GridSpec::default()));
        assert_eq!(stats.junctions, 16);
        assert_eq!(stats.junctions_by_arms.get(&3), Some(&14));
        // The curved street meets its two crossings askew: Y, not T.
        assert_eq!((stats.shapes.t + stats.shapes.y, stats.shapes.x), (14, 2));
        assert_eq!(stats.roundabouts, 0);
        assert_eq!(stats.dead_ends, 0);
        assert!(stats.oneway_km > 0.3 && stats.road_km > 2.5, "{stats}");
    }

    #[test]
    fn each_junction_has_the_shape_the_stats_count_and_roundabout_entries_their_own() {
        let map = city(&CitySpec { seed: 7, ..CitySpec::default() }).unwrap();
        let (stats, shapes) = (map_stats(&map), junction_shapes(&map));
        let count = |shape| shapes.iter().filter(|&&s| s == Some(shape)).count();
        // As `deepgoal map-stats procedural:7` printed them before the shapes were per node.
        assert_eq!(JunctionShape::ALL.map(count), [22, 16, 7, 12, 6, 9]);
        let s = &stats.shapes;
        assert_eq!([s.t, s.y, s.x, s.skewed_four, s.five_plus], [22, 16, 7, 12, 6]);
        let junctions = map.junctions();
        assert_eq!(shapes.iter().flatten().count(), junctions.len(), "every junction and nothing else has a shape");
        assert!(junctions.iter().all(|&n| shapes[n].is_some()));
        let entries = count(JunctionShape::Roundabout);
        assert!(stats.roundabouts >= 1 && entries >= 3 * stats.roundabouts, "{entries} entries, {stats}");
        for n in (0..map.nodes.len()).filter(|&n| shapes[n] == Some(JunctionShape::Roundabout)) {
            assert!(map.ways.iter().any(|w| w.roundabout && w.nodes.contains(&n)), "node {n}");
        }
    }

    #[test]
    fn two_seeds_give_measurably_different_cities() {
        let a = map_stats(&city(&CitySpec { seed: 7, ..CitySpec::default() }).unwrap());
        let b = map_stats(&city(&CitySpec { seed: 8, ..CitySpec::default() }).unwrap());
        assert_ne!(a, b);
        assert!((a.road_km - b.road_km).abs() > 0.05 || a.junctions != b.junctions, "{a}\n{b}");
        for s in [&a, &b] {
            assert!(s.roundabouts >= 1 && s.shapes.y + s.shapes.skewed_four + s.shapes.five_plus > 0, "{s}");
            assert!(s.roundabout_radii_m.iter().all(|&r| (9.0..=21.0).contains(&r)), "{s}");
        }
        let text = a.to_string();
        assert!(text.contains("roundabouts") && text.contains("junctions"), "{text}");
    }
}
