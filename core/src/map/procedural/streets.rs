//! Stages 1 and 2: the junction points, the Gabriel streets between them, and the removals
//! that thin them.

use super::graph::*;
use super::*;
use crate::geometry::polyline::length_m;
use crate::map::Oneway;
use nalgebra::{Point2, Vector2};
use rand::Rng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeSet, HashMap};
use std::f64::consts::{PI, TAU};

/// Share of the junctions with five or more arms that keep them.
pub(super) const FIVE_WAY_KEPT: f64 = 0.1;

/// Step 1: the arterials' chains of points and the other junction points.
pub(super) struct Points {
    pub(super) points: Vec<Point2<f64>>,
    /// Per arterial, its points in order.
    pub(super) chains: Vec<Vec<usize>>,
}

pub(super) fn place_points(spec: &CitySpec, rng: &mut ChaCha8Rng) -> Points {
    let half = spec.size_m / 2.0;
    let inside = |p: Point2<f64>| p.x.abs() <= half && p.y.abs() <= half;
    let centre_radius = spec.centre_share * half;
    // Spacing: the block size in the centre, up to 1.6 × at the corners.
    let spacing = |p: Point2<f64>| {
        let d = p.coords.norm();
        spec.block_m * (1.0 + 0.6 * ((d - centre_radius) / (half * 1.4 - centre_radius).max(1.0)).clamp(0.0, 1.0))
    };
    let mut points: Vec<Point2<f64>> = Vec::new();
    let mut chains = Vec::new();
    // Arterials spread over the compass, so no two run side by side.
    let base = rng.random_range(0.0..PI);
    for k in 0..spec.arterials {
        let sector = PI / spec.arterials as f64;
        let theta = base + sector * (k as f64 + rng.random_range(-0.2..0.2));
        let (u, n) = (Vector2::new(theta.cos(), theta.sin()), Vector2::new(-theta.sin(), theta.cos()));
        let offset = rng.random_range(-0.3..0.3) * half;
        let amplitude = rng.random_range(0.04..0.1) * spec.size_m;
        let wavelength = rng.random_range(0.9..1.6) * spec.size_m;
        let phase = rng.random_range(0.0..TAU);
        let step = spec.block_m * 0.5;
        let mut chain = Vec::new();
        let mut t = -half * 1.5;
        while t <= half * 1.5 {
            let p = Point2::origin() + u * t + n * (offset + amplitude * (TAU * t / wavelength + phase).sin());
            if inside(p) {
                chain.push(p);
            } else if !chain.is_empty() {
                break;
            }
            t += step;
        }
        if chain.len() >= 3 {
            chains.push(chain);
        }
    }
    // Where two arterials cross, both go through one shared point.
    let mut shared: Vec<Vec<(usize, Point2<f64>)>> = vec![Vec::new(); chains.len()];
    for i in 0..chains.len() {
        for j in i + 1..chains.len() {
            for (ki, a) in chains[i].windows(2).enumerate() {
                for (kj, b) in chains[j].windows(2).enumerate() {
                    if segments_cross(a[0], a[1], b[0], b[1]) {
                        let (d, e) = (a[1] - a[0], b[1] - b[0]);
                        let t = (b[0] - a[0]).perp(&e) / d.perp(&e);
                        let x = a[0] + d * t;
                        shared[i].push((ki, x));
                        shared[j].push((kj, x));
                    }
                }
            }
        }
    }
    let mut index_of: HashMap<(i64, i64), usize> = HashMap::new();
    let mut key = |p: Point2<f64>, points: &mut Vec<Point2<f64>>| {
        *index_of.entry(((p.x * 1000.0).round() as i64, (p.y * 1000.0).round() as i64)).or_insert_with(|| {
            points.push(p);
            points.len() - 1
        })
    };
    let mut chain_indices = Vec::new();
    for (chain, crossings) in chains.iter().zip(&shared) {
        let mut merged: Vec<Point2<f64>> = Vec::new();
        for (k, &p) in chain.iter().enumerate() {
            let near_crossing = crossings.iter().any(|&(_, x)| (p - x).norm() < spec.block_m * 0.3);
            if !near_crossing {
                merged.push(p);
            }
            for &(_, x) in crossings.iter().filter(|(at, _)| *at == k) {
                merged.push(x);
            }
        }
        chain_indices.push(merged.into_iter().map(|p| key(p, &mut points)).collect::<Vec<_>>());
    }
    let arterial_count = points.len();
    let near_arterial = |p: Point2<f64>, points: &[Point2<f64>]| {
        chain_indices.iter().any(|chain: &Vec<usize>| {
            chain.windows(2).any(|w| segment_distance(p, points[w[0]], points[w[1]]) < spec.block_m * 0.45)
        })
    };
    // Districts: a lattice each, at its own angle, around a random centre.
    let centres: Vec<(Point2<f64>, f64)> = (0..spec.districts)
        .map(|_| {
            let c = Point2::new(rng.random_range(-half..half), rng.random_range(-half..half));
            (c, rng.random_range(0.0..PI / 2.0))
        })
        .collect();
    let district_of = |p: Point2<f64>| {
        centres
            .iter()
            .enumerate()
            .min_by(|(_, a), (_, b)| (a.0 - p).norm_squared().total_cmp(&(b.0 - p).norm_squared()))
            .map_or(0, |(i, _)| i)
    };
    let mut candidates = Vec::new();
    for (d, &(centre, angle)) in centres.iter().enumerate() {
        let (u, v) = (Vector2::new(angle.cos(), angle.sin()), Vector2::new(-angle.sin(), angle.cos()));
        let reach = (spec.size_m * 1.5 / spec.block_m).ceil() as i64;
        for i in -reach..=reach {
            for j in -reach..=reach {
                let lattice = centre + (u * i as f64 + v * j as f64) * spec.block_m;
                let s = spacing(lattice);
                let lattice = centre + (u * i as f64 + v * j as f64) * s;
                let jitter = spec.irregularity * 0.35 * s;
                let p = lattice + Vector2::new(rng.random_range(-1.0..=1.0), rng.random_range(-1.0..=1.0)) * jitter;
                if inside(p) && district_of(p) == d {
                    candidates.push(p);
                }
            }
        }
    }
    // With irregularity, a share of the lattice gives way to freely thrown points.
    candidates.retain(|_| rng.random_range(0.0..1.0) >= spec.irregularity * 0.5);
    let darts = (spec.size_m * spec.size_m / (spec.block_m * spec.block_m) * 6.0) as usize;
    candidates.extend((0..darts).map(|_| Point2::new(rng.random_range(-half..half), rng.random_range(-half..half))));
    let cell = spec.block_m * 0.5;
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    let cell_of = |p: Point2<f64>| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
    for (i, &p) in points.iter().enumerate() {
        grid.entry(cell_of(p)).or_default().push(i);
    }
    for p in candidates {
        let min_distance = spacing(p) * 0.78;
        let (cx, cy) = cell_of(p);
        let r = (min_distance / cell).ceil() as i64;
        let crowded = (cx - r..=cx + r).any(|x| {
            (cy - r..=cy + r).any(|y| {
                grid.get(&(x, y)).is_some_and(|ids| ids.iter().any(|&i| (points[i] - p).norm() < min_distance))
            })
        });
        if crowded || (arterial_count > 0 && near_arterial(p, &points)) {
            continue;
        }
        grid.entry(cell_of(p)).or_default().push(points.len());
        points.push(p);
    }
    Points { points, chains: chain_indices }
}

/// Step 2: Gabriel edges of the Delaunay triangulation, the arterials forced in, long edges
/// and acute angles removed.
pub(super) fn streets(spec: &CitySpec, placed: &Points) -> Graph {
    let points = &placed.points;
    let input: Vec<delaunator::Point> = points.iter().map(|p| delaunator::Point { x: p.x, y: p.y }).collect();
    let triangulation = delaunator::triangulate(&input);
    let mut arterial: HashMap<(usize, usize), usize> = HashMap::new();
    for (n, chain) in placed.chains.iter().enumerate() {
        for w in chain.windows(2) {
            arterial.insert((w[0].min(w[1]), w[0].max(w[1])), n);
        }
    }
    let mut edges: BTreeSet<(usize, usize)> = BTreeSet::new();
    for e in 0..triangulation.triangles.len() {
        let (a, b) = (triangulation.triangles[e], triangulation.triangles[delaunator::next_halfedge(e)]);
        let opposite = |h: usize| triangulation.triangles[delaunator::prev_halfedge(h)];
        let mid = Point2::from((points[a].coords + points[b].coords) / 2.0);
        let radius2 = (points[a] - points[b]).norm_squared() / 4.0;
        let clear = |v: usize| (points[v] - mid).norm_squared() > radius2;
        let twin = triangulation.halfedges[e];
        let gabriel = clear(opposite(e)) && (twin == delaunator::EMPTY || clear(opposite(twin)));
        let long = (points[a] - points[b]).norm() > 2.2 * spec.block_m;
        if gabriel && !long {
            edges.insert((a.min(b), a.max(b)));
        }
    }
    let mut streets: Vec<Option<Street>> = Vec::new();
    for (&(a, b), &n) in &arterial {
        streets.push(Some(Street { a, b, interior: Vec::new(), kind: Kind::Arterial(n), oneway: Oneway::No }));
    }
    streets.sort_by_key(|s| s.as_ref().map(|s| (s.a, s.b)));
    let mut graph = Graph { points: points.clone(), streets };
    let arterial_polylines: Vec<[Point2<f64>; 2]> = arterial.keys().map(|&(a, b)| [points[a], points[b]]).collect();
    for (a, b) in edges {
        if arterial.contains_key(&(a, b)) {
            continue;
        }
        let segment = [points[a], points[b]];
        if arterial_polylines.iter().any(|q| polylines_cross(&segment, q)) {
            continue;
        }
        graph.streets.push(Some(Street { a, b, interior: Vec::new(), kind: Kind::Minor, oneway: Oneway::No }));
    }
    // Acute angles: of two streets too close in direction, the longer minor one goes.
    let min_angle = MIN_ANGLE_DEG.to_radians();
    loop {
        let incidence = graph.incidence();
        let mut worst: Option<(f64, usize)> = None;
        for (node, streets) in incidence.iter().enumerate() {
            for (x, &i) in streets.iter().enumerate() {
                for &j in &streets[x + 1..] {
                    let angle = angle_between(graph.departure(i, node), graph.departure(j, node));
                    if angle >= min_angle {
                        continue;
                    }
                    let length = |k: usize| graph.streets[k].as_ref().map_or(0.0, |s| length_m(&graph.polyline(s)));
                    let minor = |k: usize| graph.streets[k].as_ref().is_some_and(|s| s.kind == Kind::Minor);
                    let victim = match (minor(i), minor(j)) {
                        (true, true) => {
                            if length(i) >= length(j) {
                                i
                            } else {
                                j
                            }
                        }
                        (true, false) => i,
                        (false, true) => j,
                        (false, false) => continue,
                    };
                    if worst.is_none_or(|(a, _)| angle < a) {
                        worst = Some((angle, victim));
                    }
                }
            }
        }
        match worst {
            Some((_, victim)) => graph.streets[victim] = None,
            None => break,
        }
    }
    graph
}

/// Removes a share of the minor streets where the city stays connected, no node is left with
/// fewer than two streets and no street is left meeting another at a hairpin.
pub(super) fn remove_streets(spec: &CitySpec, graph: &mut Graph, rng: &mut ChaCha8Rng) {
    // Five arms and more are rare in towns: most such junctions lose their most crowded
    // minor streets first.
    let mut crowded: Vec<usize> = (0..graph.points.len()).collect();
    crowded.shuffle(rng);
    for node in crowded {
        if rng.random_range(0.0..1.0) < FIVE_WAY_KEPT {
            continue;
        }
        loop {
            let incidence = graph.incidence();
            if incidence[node].len() <= 4 {
                break;
            }
            let mut candidates: Vec<(f64, usize)> = incidence[node]
                .iter()
                .filter(|&&i| graph.streets[i].as_ref().is_some_and(|s| s.kind == Kind::Minor))
                .map(|&i| (graph.clearance(&incidence, i, node), i))
                .collect();
            candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
            if !candidates.into_iter().any(|(_, i)| try_remove(graph, i)) {
                break;
            }
        }
    }
    let mut minor: Vec<usize> = graph.live().filter(|(_, s)| s.kind == Kind::Minor).map(|(i, _)| i).collect();
    minor.shuffle(rng);
    let target = (minor.len() as f64 * spec.street_removal).round() as usize;
    let mut removed = 0;
    for i in minor {
        if removed >= target {
            break;
        }
        if try_remove(graph, i) {
            removed += 1;
        }
    }
}

/// Removes street `i` unless that disconnects the city, leaves one of its ends with fewer than
/// two streets or makes a hairpin of the two left; whether it was removed.
pub(super) fn try_remove(graph: &mut Graph, i: usize) -> bool {
    let Some(street) = graph.streets[i].take() else { return false };
    let incidence = graph.incidence();
    let keeps_shape = [street.a, street.b].iter().all(|&n| {
        let left = &incidence[n];
        left.len() >= 3
            || (left.len() == 2 && angle_between(graph.departure(left[0], n), graph.departure(left[1], n)) > 0.4 * PI)
    });
    if keeps_shape && graph.strongly_connected() {
        true
    } else {
        graph.streets[i] = Some(street);
        false
    }
}
