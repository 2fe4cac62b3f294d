//! The road map: drivable ways, buildings and a routable road graph in a local metric frame.
//!
//! Sources: a real OpenStreetMap extract (`osm`, .osm XML or .osm.pbf), a procedural city
//! (`procedural`) or a generated grid (`layout`), named on the command line by a [`MapSpec`]
//! (`spec`); `export` writes any of them as OSM XML and `stats` reads off what a map holds. Routing and route
//! discretization live in `routing`; `region` cuts a map down to a district or its complement.

pub mod enu;
pub mod export;
pub mod layout;
pub mod osm;
pub mod procedural;
pub mod region;
pub mod routing;
pub mod spec;
pub mod stats;

use nalgebra::Point2;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use thiserror::Error;

pub use enu::GeoOrigin;
pub use export::write_osm_xml;
pub use layout::{GridSpec, grid_layout};
pub use osm::{MapOptions, read_osm, read_osm_pbf, read_osm_xml};
pub use procedural::{CitySpec, city};
pub use region::{Keep, Region, RegionError};
pub use routing::{Route, discretize};
pub use spec::{MapSpec, load_map};
pub use stats::{JunctionShape, MapStats, junction_shapes, map_stats};

/// Why a map could not be read or a route not found.
#[derive(Debug, Error)]
pub enum MapError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file's content is not a valid OSM extract.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The extract holds no way a car may drive on.
    #[error("{path}: no drivable way (highway=motorway … service) in the extract")]
    NoDrivableWay {
        /// The file.
        path: PathBuf,
    },
    /// A map name that names no map.
    #[error("map {0}")]
    Spec(String),
    /// Routing failed.
    #[error("no route: {0}")]
    NoRoute(String),
    /// A polyline cannot be discretized (too few distinct points, bad spacing, NaN).
    #[error("invalid polyline: {0}")]
    InvalidPolyline(String),
}

/// OSM road class of a drivable way, most important first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum RoadClass {
    /// highway=motorway / motorway_link
    Motorway,
    /// highway=trunk / trunk_link
    Trunk,
    /// highway=primary / primary_link
    Primary,
    /// highway=secondary / secondary_link
    Secondary,
    /// highway=tertiary / tertiary_link
    Tertiary,
    /// highway=residential / living_street
    Residential,
    /// highway=unclassified
    Unclassified,
    /// highway=service
    Service,
}

impl RoadClass {
    /// The OSM `highway=*` value of the class.
    pub fn osm_name(self) -> &'static str {
        match self {
            RoadClass::Motorway => "motorway",
            RoadClass::Trunk => "trunk",
            RoadClass::Primary => "primary",
            RoadClass::Secondary => "secondary",
            RoadClass::Tertiary => "tertiary",
            RoadClass::Residential => "residential",
            RoadClass::Unclassified => "unclassified",
            RoadClass::Service => "service",
        }
    }
}

/// Direction(s) a way may be driven in, relative to its node order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Oneway {
    /// Both directions.
    No,
    /// Only along the node order.
    Forward,
    /// Only against the node order (`oneway=-1`).
    Backward,
}

/// One drivable way: a polyline of graph nodes with its road attributes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Way {
    /// OSM way id (generated layouts number their ways from 1).
    pub osm_id: i64,
    /// Road class.
    pub class: RoadClass,
    /// Allowed direction(s).
    pub oneway: Oneway,
    /// Total lanes (all directions).
    pub lanes: u32,
    /// Carriageway width, metres (from `width`, else lanes × lane width).
    pub width_m: f64,
    /// Node indices into [`RoadMap::nodes`], in OSM order, at least two (a roundabout's ring
    /// is closed: its last node is its first).
    pub nodes: Vec<usize>,
    /// Part of a roundabout's ring (`junction=roundabout`).
    #[serde(default)]
    pub roundabout: bool,
}

/// A building footprint (closed polygon, counter-clockwise, last point not repeated).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Building {
    /// Footprint vertices in the map frame, metres.
    pub footprint_m: Vec<Point2<f64>>,
    /// Height in metres (`height`, else `building:levels` × 3 m, else a default).
    pub height_m: f64,
}

/// A directed, drivable edge between two consecutive nodes of a way.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Edge {
    /// Node index the edge leaves.
    pub from: usize,
    /// Node index the edge enters.
    pub to: usize,
    /// Index into [`RoadMap::ways`].
    pub way: usize,
    /// Straight-line length, metres.
    pub length_m: f64,
}

/// The road map in a local ENU frame (x east, y north, metres) around `origin`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoadMap {
    /// Geodetic origin of the local frame.
    pub origin: GeoOrigin,
    /// Node positions, metres.
    pub nodes: Vec<Point2<f64>>,
    /// Drivable ways.
    pub ways: Vec<Way>,
    /// Building footprints.
    pub buildings: Vec<Building>,
    /// Directed drivable edges (a two-way segment gives two).
    pub edges: Vec<Edge>,
    /// For each node, indices into `edges` of the edges leaving it.
    pub out_edges: Vec<Vec<usize>>,
}

/// Twice the signed area of a polygon (shoelace), positive when counter-clockwise.
pub(crate) fn doubled_signed_area_m2(polygon: &[Point2<f64>]) -> f64 {
    let n = polygon.len();
    (0..n)
        .map(|i| {
            let (a, b) = (polygon[i], polygon[(i + 1) % n]);
            a.x * b.y - b.x * a.y
        })
        .sum()
}

impl Building {
    /// A footprint made counter-clockwise, with repeated and closing points removed; `None` when
    /// fewer than three distinct vertices or zero area remain, or a value is not finite/positive.
    pub fn new(footprint_m: Vec<Point2<f64>>, height_m: f64) -> Option<Building> {
        if !(height_m.is_finite() && height_m > 0.0)
            || footprint_m.iter().any(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return None;
        }
        let mut footprint = footprint_m;
        footprint.dedup();
        while footprint.len() > 1 && footprint.first() == footprint.last() {
            footprint.pop();
        }
        let area = doubled_signed_area_m2(&footprint);
        if footprint.len() < 3 || area == 0.0 {
            return None;
        }
        if area < 0.0 {
            footprint.reverse();
        }
        Some(Building { footprint_m: footprint, height_m })
    }
}

impl RoadMap {
    /// Builds a map from nodes, ways and buildings, deriving `edges` and `out_edges` from the
    /// ways (a two-way segment gives the forward then the backward edge).
    pub fn from_parts(origin: GeoOrigin, nodes: Vec<Point2<f64>>, ways: Vec<Way>, buildings: Vec<Building>) -> RoadMap {
        let (edges, out_edges) = derive_edges(&nodes, &ways);
        RoadMap { origin, nodes, ways, buildings, edges, out_edges }
    }

    /// Distinct nodes joined to `node` by an edge in either direction, ascending (scans all edges).
    pub fn neighbours(&self, node: usize) -> Vec<usize> {
        let mut out: Vec<usize> = self
            .edges
            .iter()
            .filter_map(|e| match (e.from == node, e.to == node) {
                (true, false) => Some(e.to),
                (false, true) => Some(e.from),
                _ => None,
            })
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Nodes with at least three distinct undirected neighbours (T, cross and larger), ascending.
    pub fn junctions(&self) -> Vec<usize> {
        let mut adjacency = vec![Vec::new(); self.nodes.len()];
        for e in &self.edges {
            if e.from != e.to && e.from < adjacency.len() && e.to < adjacency.len() {
                adjacency[e.from].push(e.to);
                adjacency[e.to].push(e.from);
            }
        }
        adjacency
            .iter_mut()
            .enumerate()
            .filter_map(|(node, neighbours)| {
                neighbours.sort_unstable();
                neighbours.dedup();
                (neighbours.len() >= 3).then_some(node)
            })
            .collect()
    }

    /// Axis-aligned bounds (min, max) of the road nodes; the frame origin twice for a map
    /// without nodes.
    pub fn bounds(&self) -> (Point2<f64>, Point2<f64>) {
        let Some(first) = self.nodes.first() else {
            return (Point2::origin(), Point2::origin());
        };
        self.nodes.iter().fold((*first, *first), |(lo, hi), p| {
            (Point2::new(lo.x.min(p.x), lo.y.min(p.y)), Point2::new(hi.x.max(p.x), hi.y.max(p.y)))
        })
    }

    /// Length of all ways, metres, each segment counted once whatever its direction(s).
    pub fn total_road_length_m(&self) -> f64 {
        (0..self.ways.len()).map(|w| crate::geometry::polyline::length_m(&self.way_polyline(w))).sum()
    }

    /// Index of the node closest to `p`; `None` for a map without nodes or a non-finite `p`.
    pub fn nearest_node(&self, p: Point2<f64>) -> Option<usize> {
        if !(p.x.is_finite() && p.y.is_finite()) {
            return None;
        }
        self.nodes
            .iter()
            .map(|q| (q - p).norm_squared())
            .enumerate()
            .filter(|(_, d2)| d2.is_finite())
            .min_by(|(_, a), (_, b)| a.total_cmp(b))
            .map(|(i, _)| i)
    }

    /// Node positions of a way, in way order; empty for an unknown way index.
    pub fn way_polyline(&self, way: usize) -> Vec<Point2<f64>> {
        self.ways
            .get(way)
            .map_or_else(Vec::new, |w| w.nodes.iter().filter_map(|&n| self.nodes.get(n).copied()).collect())
    }

    /// Strongly connected component of each node of the directed graph, numbered from 0, and
    /// the number of components (iterative Kosaraju, so deep graphs cannot overflow the stack).
    pub fn strongly_connected_components(&self) -> (Vec<usize>, usize) {
        let n = self.nodes.len();
        let successors = |v: usize| -> Vec<usize> {
            self.out_edges.get(v).map_or_else(Vec::new, |es| {
                es.iter().filter_map(|&e| self.edges.get(e).map(|edge| edge.to)).filter(|&w| w < n).collect()
            })
        };
        let forward: Vec<Vec<usize>> = (0..n).map(successors).collect();
        let mut backward = vec![Vec::new(); n];
        for (v, ws) in forward.iter().enumerate() {
            for &w in ws {
                backward[w].push(v);
            }
        }
        let mut finish_order = Vec::with_capacity(n);
        let mut visited = vec![false; n];
        for start in 0..n {
            if visited[start] {
                continue;
            }
            visited[start] = true;
            let mut stack = vec![(start, 0usize)];
            while let Some((v, next)) = stack.last_mut() {
                if let Some(&w) = forward[*v].get(*next) {
                    *next += 1;
                    if !visited[w] {
                        visited[w] = true;
                        stack.push((w, 0));
                    }
                } else {
                    finish_order.push(*v);
                    stack.pop();
                }
            }
        }
        let mut component = vec![usize::MAX; n];
        let mut count = 0;
        for &start in finish_order.iter().rev() {
            if component[start] != usize::MAX {
                continue;
            }
            component[start] = count;
            let mut stack = vec![start];
            while let Some(v) = stack.pop() {
                for &w in &backward[v] {
                    if component[w] == usize::MAX {
                        component[w] = count;
                        stack.push(w);
                    }
                }
            }
            count += 1;
        }
        (component, count)
    }

    /// The map restricted to its largest strongly connected component (ties: the one found
    /// first): other nodes are dropped, ways are split where they leave it, everything is
    /// re-indexed; buildings are kept.
    pub fn largest_component(self) -> RoadMap {
        let (component, count) = self.strongly_connected_components();
        let mut sizes = vec![0usize; count];
        for &c in &component {
            sizes[c] += 1;
        }
        let Some(largest) = (0..count).max_by_key(|&c| (sizes[c], std::cmp::Reverse(c))) else {
            return self;
        };
        let keep: Vec<bool> = component.iter().map(|&c| c == largest).collect();
        self.retaining_nodes(&keep)
    }

    /// The map with only the nodes whose `keep` is true: ways are split where they leave them,
    /// everything is re-indexed; buildings are kept.
    fn retaining_nodes(self, keep: &[bool]) -> RoadMap {
        let mut new_index = vec![usize::MAX; self.nodes.len()];
        let mut nodes = Vec::new();
        for (old, p) in self.nodes.iter().enumerate() {
            if keep.get(old).copied().unwrap_or(false) {
                new_index[old] = nodes.len();
                nodes.push(*p);
            }
        }
        let ways = self
            .ways
            .iter()
            .flat_map(|way| {
                way.nodes
                    .split(|&n| new_index.get(n).is_none_or(|&i| i == usize::MAX))
                    .filter(|run| run.len() >= 2)
                    .map(|run| Way { nodes: run.iter().map(|&n| new_index[n]).collect(), ..way.clone() })
                    .collect::<Vec<_>>()
            })
            .collect();
        RoadMap::from_parts(self.origin, nodes, ways, self.buildings)
    }

    /// Checks the map is self-consistent (indices in range, finite positions, edges and
    /// `out_edges` exactly those derived from the ways, valid buildings); the first problem found.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.nodes.len();
        if let Some(i) = self.nodes.iter().position(|p| !(p.x.is_finite() && p.y.is_finite())) {
            return Err(format!("node {i} has a non-finite position"));
        }
        for (w, way) in self.ways.iter().enumerate() {
            if way.nodes.len() < 2 {
                return Err(format!("way {w} has {} node(s)", way.nodes.len()));
            }
            if let Some(&bad) = way.nodes.iter().find(|&&i| i >= n) {
                return Err(format!("way {w} references node {bad} of {n}"));
            }
            if way.nodes.windows(2).any(|pair| pair[0] == pair[1]) {
                return Err(format!("way {w} repeats a node consecutively"));
            }
            if !(way.width_m.is_finite() && way.width_m > 0.0) || way.lanes == 0 {
                return Err(format!("way {w} has width {} m and {} lane(s)", way.width_m, way.lanes));
            }
        }
        let (edges, out_edges) = derive_edges(&self.nodes, &self.ways);
        if edges != self.edges {
            return Err("edges are not the ones derived from the ways".to_owned());
        }
        if out_edges != self.out_edges {
            return Err("out_edges do not index the edges by their from node".to_owned());
        }
        for (b, building) in self.buildings.iter().enumerate() {
            if Building::new(building.footprint_m.clone(), building.height_m).as_ref() != Some(building) {
                return Err(format!(
                    "building {b} is not a counter-clockwise footprint of 3+ distinct points with a positive height"
                ));
            }
        }
        Ok(())
    }
}

/// Directed edges of the ways and, per node, the edges leaving it.
fn derive_edges(nodes: &[Point2<f64>], ways: &[Way]) -> (Vec<Edge>, Vec<Vec<usize>>) {
    let mut edges = Vec::new();
    let mut out_edges = vec![Vec::new(); nodes.len()];
    for (w, way) in ways.iter().enumerate() {
        for pair in way.nodes.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            let (Some(pa), Some(pb)) = (nodes.get(a), nodes.get(b)) else {
                continue;
            };
            let length_m = (pb - pa).norm();
            let directions: &[(usize, usize)] = match way.oneway {
                Oneway::No => &[(a, b), (b, a)],
                Oneway::Forward => &[(a, b)],
                Oneway::Backward => &[(b, a)],
            };
            for &(from, to) in directions {
                out_edges[from].push(edges.len());
                edges.push(Edge { from, to, way: w, length_m });
            }
        }
    }
    (edges, out_edges)
}
