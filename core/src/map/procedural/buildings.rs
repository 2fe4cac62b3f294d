//! Stage 4: ways with classes, lanes and widths, and the buildings along them.

use super::graph::*;
use super::*;
use crate::map::{Building, Oneway, RoadClass, Way};
use nalgebra::{Point2, Vector2};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;

/// Kerb plus sidewalk beside every carriageway in the simulated world, metres; buildings keep
/// clear of it.
pub(super) const PAVEMENT_M: f64 = 2.75;

/// Step 4: ways with classes, lanes and widths.
pub(super) fn ways(spec: &CitySpec, graph: &Graph, rng: &mut ChaCha8Rng) -> (Vec<Point2<f64>>, Vec<Way>) {
    let mut nodes = graph.points.clone();
    let incidence = graph.incidence();
    let mut ways = Vec::new();
    let [lo, hi] = spec.lane_width_m;
    let lane = |rng: &mut ChaCha8Rng| if hi > lo { rng.random_range(lo..=hi) } else { lo };
    for (_, s) in graph.live() {
        let mut way_nodes = vec![s.a];
        for &p in &s.interior {
            nodes.push(p);
            way_nodes.push(nodes.len() - 1);
        }
        way_nodes.push(s.b);
        let lane_m = lane(rng);
        let busy = incidence[s.a].len() >= 4 && incidence[s.b].len() >= 4;
        let (class, lanes, width_m) = match s.kind {
            Kind::Arterial(_) => (RoadClass::Primary, 4, 4.0 * lane_m),
            Kind::Carriageway => (RoadClass::Primary, 2, 2.0 * lane_m),
            Kind::Ring => {
                let lanes = if s.interior.len() > 6 && rng.random_bool(0.4) { 2 } else { 1 };
                (RoadClass::Tertiary, lanes, f64::from(lanes) * lane_m + 1.0)
            }
            Kind::DeadEnd => (RoadClass::Residential, 2, 2.0 * lane_m.min(3.0)),
            Kind::Minor if busy => (RoadClass::Tertiary, 2, 2.0 * lane_m + 0.5),
            Kind::Minor if s.oneway != Oneway::No => (RoadClass::Residential, 1, lane_m + rng.random_range(0.5..1.5)),
            Kind::Minor => (RoadClass::Residential, 2, 2.0 * lane_m),
        };
        ways.push(Way {
            osm_id: ways.len() as i64 + 1,
            class,
            oneway: s.oneway,
            lanes,
            width_m,
            nodes: way_nodes,
            roundabout: s.kind == Kind::Ring,
        });
    }
    (nodes, ways)
}

/// A cell of a spatial hash.
pub(super) type Cell = (i64, i64);
/// A carriageway segment: its ends and half width.
pub(super) type RoadPiece = (Point2<f64>, Point2<f64>, f64);

/// Buildings along the ways: dense and tall in the centre, sparse and low in the suburbs.
pub(super) fn buildings(spec: &CitySpec, nodes: &[Point2<f64>], ways: &[Way], rng: &mut ChaCha8Rng) -> Vec<Building> {
    let half = spec.size_m / 2.0;
    let centre_radius = spec.centre_share * half;
    let cell = 40.0;
    let cell_of = |p: Point2<f64>| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
    let mut roads: HashMap<Cell, Vec<RoadPiece>> = HashMap::new();
    for way in ways {
        for w in way.nodes.windows(2) {
            let (a, b) = (nodes[w[0]], nodes[w[1]]);
            let reach = way.width_m / 2.0 + PAVEMENT_M + 30.0;
            let (lo, hi) = (
                cell_of(Point2::new(a.x.min(b.x) - reach, a.y.min(b.y) - reach)),
                cell_of(Point2::new(a.x.max(b.x) + reach, a.y.max(b.y) + reach)),
            );
            for x in lo.0..=hi.0 {
                for y in lo.1..=hi.1 {
                    roads.entry((x, y)).or_default().push((a, b, way.width_m / 2.0));
                }
            }
        }
    }
    let mut placed: HashMap<Cell, Vec<(Point2<f64>, f64)>> = HashMap::new();
    let mut out = Vec::new();
    let [h_lo, h_hi] = spec.building_height_m;
    for way in ways {
        let poly: Vec<Point2<f64>> = way.nodes.iter().map(|&n| nodes[n]).collect();
        let cumulative = crate::geometry::polyline::cumulative_lengths(&poly);
        let total = cumulative[cumulative.len() - 1];
        for side in [-1.0, 1.0] {
            let mut s = rng.random_range(4.0..12.0);
            while s < total - 6.0 {
                let k = cumulative.partition_point(|&c| c <= s).clamp(1, poly.len() - 1);
                let (a, b) = (poly[k - 1], poly[k]);
                let along = (b - a).normalize();
                let f = (s - cumulative[k - 1]) / (cumulative[k] - cumulative[k - 1]).max(1e-9);
                let at = a + (b - a) * f;
                let central = at.coords.norm() < centre_radius;
                let density = if central { spec.building_density } else { spec.building_density / 3.0 };
                let (frontage, depth, setback, gap) = if central {
                    (
                        rng.random_range(14.0..30.0),
                        rng.random_range(12.0..22.0),
                        rng.random_range(0.3..1.5),
                        rng.random_range(0.5..3.0),
                    )
                } else {
                    (
                        rng.random_range(8.0..13.0),
                        rng.random_range(8.0..12.0),
                        rng.random_range(3.0..8.0),
                        rng.random_range(6.0..15.0),
                    )
                };
                if rng.random_range(0.0..1.0) < density {
                    let normal = Vector2::new(-along.y, along.x) * side;
                    let centre = at
                        + along * (frontage / 2.0)
                        + normal * (way.width_m / 2.0 + PAVEMENT_M + setback + depth / 2.0);
                    let height = if central {
                        rng.random_range((h_lo + h_hi) / 2.0..=h_hi)
                    } else {
                        rng.random_range(h_lo..=(h_lo + 5.0).min(h_hi))
                    };
                    let corners: Vec<Point2<f64>> = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                        .iter()
                        .map(|&(u, v)| centre + along * (u * frontage / 2.0) + normal * (v * depth / 2.0))
                        .collect();
                    let radius = (frontage * frontage + depth * depth).sqrt() / 2.0;
                    let clear_of_roads = corners.iter().chain(std::iter::once(&centre)).all(|&c| {
                        roads.get(&cell_of(c)).is_none_or(|segments| {
                            segments.iter().all(|&(a, b, hw)| segment_distance(c, a, b) > hw + PAVEMENT_M + 0.2)
                        })
                    }) && roads.get(&cell_of(centre)).is_none_or(|segments| {
                        segments.iter().all(|&(a, b, hw)| {
                            segment_distance(centre, a, b) > hw + PAVEMENT_M + depth.min(frontage) / 2.0
                        })
                    });
                    let (cx, cy) = cell_of(centre);
                    let clear_of_buildings = (cx - 1..=cx + 1).all(|x| {
                        (cy - 1..=cy + 1).all(|y| {
                            placed
                                .get(&(x, y))
                                .is_none_or(|others| others.iter().all(|&(c, r)| (c - centre).norm() > r + radius))
                        })
                    });
                    let inside = corners.iter().all(|c| c.x.abs() < half + 40.0 && c.y.abs() < half + 40.0);
                    if clear_of_roads
                        && clear_of_buildings
                        && inside
                        && let Some(b) = Building::new(corners, height)
                    {
                        placed.entry((cx, cy)).or_default().push((centre, radius));
                        out.push(b);
                    }
                }
                s += frontage + gap;
            }
        }
    }
    out
}
