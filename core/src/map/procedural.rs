//! A procedural city: road graphs unlike a grid, so that what a network learns from them is
//! driving intention rather than one town's streets.
//!
//! [`city`] builds a [`RoadMap`] from a [`CitySpec`] in stages, each seeded from the spec:
//!
//! 1. **Points.** Curved arterials cross the city (a sine-bent line each, sampled every half
//!    block); the rest of the junctions come from a few districts, each a jittered lattice at
//!    an angle of its own, whose gaps are filled by dart throwing. Spacing grows outside the
//!    dense centre, so suburbs have longer blocks.
//! 2. **Streets.** The Delaunay triangulation of the points, kept to its Gabriel edges (planar,
//!    organic blocks), without over-long edges, with no two streets leaving a junction less
//!    than [`MIN_ANGLE_DEG`] apart, then a share removed where the city stays connected: T,
//!    Y, X and five-way junctions at varied angles.
//! 3. **Features.** Some minor streets bent into arcs, dead-end spurs, one-way streets (kept
//!    only where every node still reaches every other), roundabouts replacing junctions
//!    (a one-way ring, counter-clockwise for right-hand traffic), dual carriageways (an
//!    arterial between junctions split into two one-way carriageways around a median).
//! 4. **Ways and buildings.** Each street becomes a [`Way`] with a class, lane count and lane
//!    width; buildings line the streets, dense and tall in the centre, sparse and low in the
//!    suburbs, never on a carriageway or its sidewalk.
//!
//! The same spec always gives the same map; every map is strongly connected and valid.

use super::{Building, MapError, Oneway, RoadClass, RoadMap, Way, layout::LAYOUT_ORIGIN};
use nalgebra::{Point2, Vector2};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeSet, HashMap};
use std::f64::consts::{PI, TAU};

/// Smallest angle between two streets leaving one junction, degrees.
pub const MIN_ANGLE_DEG: f64 = 32.0;
/// Kerb plus sidewalk beside every carriageway in the simulated world, metres; buildings keep
/// clear of it.
const PAVEMENT_M: f64 = 2.75;
/// Length of a dual carriageway's taper into a junction, metres.
const TAPER_M: f64 = 22.0;
/// Width of a dual carriageway's median, metres.
const MEDIAN_M: f64 = 3.0;
/// Share of the junctions with five or more arms that keep them.
const FIVE_WAY_KEPT: f64 = 0.1;
/// Largest spacing of the points of a curve (arcs, rings, carriageways), metres.
const CURVE_STEP_M: f64 = 8.0;

/// Parameters of a procedural city (`--map procedural:SEED[,FIELD=VALUE…]` or a TOML file
/// of these fields). Every field has a default; [`CitySpec::validate`] names a bad one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CitySpec {
    /// Seed of every random choice.
    pub seed: u64,
    /// Side of the square city, metres.
    pub size_m: f64,
    /// Mean distance between neighbouring junctions in the centre, metres.
    pub block_m: f64,
    /// 0: districts are regular lattices; 1: junctions are placed freely.
    pub irregularity: f64,
    /// Districts, each with a lattice angle of its own.
    pub districts: usize,
    /// Share of the removable streets that are removed (T junctions, larger blocks).
    pub street_removal: f64,
    /// Share of the minor streets drawn as arcs.
    pub curved_share: f64,
    /// Curved arterials crossing the city.
    pub arterials: usize,
    /// How many of the arterials are dual carriageways.
    pub dual_carriageways: usize,
    /// Roundabouts (fewer where no junction has room for one).
    pub roundabouts: usize,
    /// Smallest and largest roundabout radius (to the ring's centre line), metres.
    pub roundabout_radius_m: [f64; 2],
    /// Dead-end streets (fewer where there is no room).
    pub dead_ends: usize,
    /// Share of the minor streets that are one-way (fewer where one would cut a node off).
    pub oneway_share: f64,
    /// Narrowest and widest lane, metres.
    pub lane_width_m: [f64; 2],
    /// Radius of the dense centre as a share of the city's half size; beyond it, suburbs.
    pub centre_share: f64,
    /// Share of the street frontage with buildings in the centre (suburbs: a third of it).
    pub building_density: f64,
    /// Lowest and highest building, metres (the centre's are the tall ones).
    pub building_height_m: [f64; 2],
}

impl Default for CitySpec {
    fn default() -> Self {
        CitySpec {
            seed: 0,
            size_m: 900.0,
            block_m: 85.0,
            irregularity: 0.6,
            districts: 3,
            street_removal: 0.2,
            curved_share: 0.25,
            arterials: 2,
            dual_carriageways: 1,
            roundabouts: 3,
            roundabout_radius_m: [10.0, 20.0],
            dead_ends: 6,
            oneway_share: 0.15,
            lane_width_m: [2.8, 3.6],
            centre_share: 0.45,
            building_density: 0.7,
            building_height_m: [4.0, 32.0],
        }
    }
}

impl CitySpec {
    /// Checks every field, naming the first impossible one and why.
    pub fn validate(&self) -> Result<(), MapError> {
        let bad = |field: &str, why: String| Err(MapError::Spec(format!("procedural city: {field} {why}")));
        let share = |field: &str, v: f64| {
            if (0.0..=1.0).contains(&v) { Ok(()) } else { bad(field, format!("= {v} is not in [0, 1]")) }
        };
        let range = |field: &str, [lo, hi]: [f64; 2], min: f64| {
            if !(lo.is_finite() && hi.is_finite()) || lo < min || lo > hi {
                bad(field, format!("= [{lo}, {hi}] must be [low, high] with {min} ≤ low ≤ high"))
            } else {
                Ok(())
            }
        };
        if !(self.block_m.is_finite() && (30.0..=400.0).contains(&self.block_m)) {
            return bad("block_m", format!("= {} must be in [30, 400] m", self.block_m));
        }
        if !(self.size_m.is_finite() && self.size_m >= 3.0 * self.block_m && self.size_m <= 5000.0) {
            return bad(
                "size_m",
                format!("= {} must be at least 3 × block_m ({}) and at most 5000 m", self.size_m, 3.0 * self.block_m),
            );
        }
        for (field, v) in [
            ("irregularity", self.irregularity),
            ("street_removal", self.street_removal),
            ("curved_share", self.curved_share),
            ("oneway_share", self.oneway_share),
            ("centre_share", self.centre_share),
            ("building_density", self.building_density),
        ] {
            share(field, v)?;
        }
        if self.districts == 0 || self.districts > 16 {
            return bad("districts", format!("= {} must be in 1..=16", self.districts));
        }
        if self.arterials > 8 {
            return bad("arterials", format!("= {} must be at most 8", self.arterials));
        }
        if self.dual_carriageways > self.arterials {
            return bad(
                "dual_carriageways",
                format!("= {} is more than the {} arterial(s)", self.dual_carriageways, self.arterials),
            );
        }
        range("lane_width_m", self.lane_width_m, 2.0)?;
        if self.lane_width_m[1] > 6.0 {
            return bad("lane_width_m", format!("= {:?}: a lane wider than 6 m", self.lane_width_m));
        }
        range("roundabout_radius_m", self.roundabout_radius_m, 0.0)?;
        // The ring is one or two lanes wide; its island must keep a radius of its own.
        let [lo, hi] = self.roundabout_radius_m;
        if lo <= 2.0 * self.lane_width_m[1] {
            return bad(
                "roundabout_radius_m",
                format!(
                    "= [{lo}, {hi}]: a radius must exceed two of the widest lanes ({} m)",
                    2.0 * self.lane_width_m[1]
                ),
            );
        }
        if hi > 0.4 * self.block_m {
            return bad(
                "roundabout_radius_m",
                format!("= [{lo}, {hi}]: a radius above 0.4 × block_m ({} m)", 0.4 * self.block_m),
            );
        }
        range("building_height_m", self.building_height_m, 2.5)?;
        if self.building_height_m[1] > 300.0 {
            return bad("building_height_m", format!("= {:?}: a building above 300 m", self.building_height_m));
        }
        if self.roundabouts > 64 || self.dead_ends > 256 {
            return bad("roundabouts/dead_ends", "too many for one city (at most 64 / 256)".into());
        }
        Ok(())
    }
}

/// What a street of the street graph is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// A minor street.
    Minor,
    /// A piece of arterial number `n`.
    Arterial(usize),
    /// A dead-end spur.
    DeadEnd,
    /// A roundabout's ring.
    Ring,
    /// One carriageway of a dual carriageway, drawn in node order.
    Carriageway,
}

/// A street between two graph nodes, with the interior points of its polyline.
#[derive(Debug, Clone)]
struct Street {
    a: usize,
    b: usize,
    interior: Vec<Point2<f64>>,
    kind: Kind,
    oneway: Oneway,
}

/// The street graph under construction: nodes and the streets between them.
struct Graph {
    points: Vec<Point2<f64>>,
    streets: Vec<Option<Street>>,
}

impl Graph {
    fn polyline(&self, s: &Street) -> Vec<Point2<f64>> {
        let mut out = Vec::with_capacity(s.interior.len() + 2);
        out.push(self.points[s.a]);
        out.extend_from_slice(&s.interior);
        out.push(self.points[s.b]);
        out
    }

    fn live(&self) -> impl Iterator<Item = (usize, &Street)> {
        self.streets.iter().enumerate().filter_map(|(i, s)| s.as_ref().map(|s| (i, s)))
    }

    /// For each node, the streets touching it.
    fn incidence(&self) -> Vec<Vec<usize>> {
        let mut out = vec![Vec::new(); self.points.len()];
        for (i, s) in self.live() {
            out[s.a].push(i);
            if s.b != s.a {
                out[s.b].push(i);
            }
        }
        out
    }

    /// Direction in which street `i` leaves node `node` (radians).
    fn departure(&self, i: usize, node: usize) -> f64 {
        let Some(s) = &self.streets[i] else { return 0.0 };
        let poly = self.polyline(s);
        let (from, to) = if s.a == node { (poly[0], poly[1]) } else { (poly[poly.len() - 1], poly[poly.len() - 2]) };
        (to.y - from.y).atan2(to.x - from.x)
    }

    /// True when some live street other than `except` crosses the polyline.
    fn crosses_any(&self, poly: &[Point2<f64>], except: &[usize]) -> bool {
        self.live().filter(|(i, _)| !except.contains(i)).any(|(_, s)| polylines_cross(poly, &self.polyline(s)))
    }

    /// Whether every node that has a street reaches every other along the allowed directions.
    fn strongly_connected(&self) -> bool {
        let mut forward = vec![Vec::new(); self.points.len()];
        let mut backward = vec![Vec::new(); self.points.len()];
        for (_, s) in self.live() {
            let pairs: &[(usize, usize)] = match s.oneway {
                Oneway::No => &[(s.a, s.b), (s.b, s.a)],
                Oneway::Forward => &[(s.a, s.b)],
                Oneway::Backward => &[(s.b, s.a)],
            };
            for &(x, y) in pairs {
                forward[x].push(y);
                backward[y].push(x);
            }
        }
        let used: Vec<usize> =
            (0..self.points.len()).filter(|&n| !forward[n].is_empty() || !backward[n].is_empty()).collect();
        let Some(&start) = used.first() else { return true };
        let reach = |adjacency: &[Vec<usize>]| {
            let mut seen = vec![false; adjacency.len()];
            let mut stack = vec![start];
            seen[start] = true;
            while let Some(v) = stack.pop() {
                for &w in &adjacency[v] {
                    if !seen[w] {
                        seen[w] = true;
                        stack.push(w);
                    }
                }
            }
            seen
        };
        let (f, b) = (reach(&forward), reach(&backward));
        used.iter().all(|&n| f[n] && b[n])
    }

    /// Smallest angle between street `i`'s departure and any other street at `node`, radians.
    fn clearance(&self, incidence: &[Vec<usize>], i: usize, node: usize) -> f64 {
        let own = self.departure(i, node);
        incidence[node]
            .iter()
            .filter(|&&j| j != i)
            .map(|&j| angle_between(own, self.departure(j, node)))
            .fold(PI, f64::min)
    }
}

/// Absolute difference of two directions, in [0, π].
fn angle_between(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    d.min(TAU - d)
}

/// Whether segments p1–p2 and q1–q2 cross at a point interior to both (touching ends do not).
fn segments_cross(p1: Point2<f64>, p2: Point2<f64>, q1: Point2<f64>, q2: Point2<f64>) -> bool {
    let cross = |o: Point2<f64>, a: Point2<f64>, b: Point2<f64>| (a - o).perp(&(b - o));
    let (d1, d2) = (cross(q1, q2, p1), cross(q1, q2, p2));
    let (d3, d4) = (cross(p1, p2, q1), cross(p1, p2, q2));
    let eps = 1e-9;
    ((d1 > eps && d2 < -eps) || (d1 < -eps && d2 > eps)) && ((d3 > eps && d4 < -eps) || (d3 < -eps && d4 > eps))
}

fn polylines_cross(a: &[Point2<f64>], b: &[Point2<f64>]) -> bool {
    a.windows(2).any(|p| b.windows(2).any(|q| segments_cross(p[0], p[1], q[0], q[1])))
}

/// Distance from `p` to segment a–b.
fn segment_distance(p: Point2<f64>, a: Point2<f64>, b: Point2<f64>) -> f64 {
    let ab = b - a;
    let t = if ab.norm_squared() > 0.0 { ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + ab * t)).norm()
}

fn polyline_length(points: &[Point2<f64>]) -> f64 {
    points.windows(2).map(|p| (p[1] - p[0]).norm()).sum()
}

/// The polyline with points added so no piece is longer than `step_m`.
fn densify(points: &[Point2<f64>], step_m: f64) -> Vec<Point2<f64>> {
    let mut out = Vec::with_capacity(points.len());
    for pair in points.windows(2) {
        let pieces = ((pair[1] - pair[0]).norm() / step_m).ceil().max(1.0) as usize;
        for k in 0..pieces {
            out.push(pair[0] + (pair[1] - pair[0]) * (k as f64 / pieces as f64));
        }
    }
    out.extend(points.last());
    out
}

/// Interior points of an arc from `a` to `b` bulging `sagitta_m` to the left of a→b (right
/// when negative).
fn arc_interior(a: Point2<f64>, b: Point2<f64>, sagitta_m: f64) -> Vec<Point2<f64>> {
    let chord = b - a;
    let length = chord.norm();
    let pieces = ((length + 4.0 * sagitta_m.abs()) / CURVE_STEP_M).ceil().max(2.0) as usize;
    let left = Vector2::new(-chord.y, chord.x) / length;
    // A parabola through both ends with the arc's sagitta: close to a circle for these bends.
    (1..pieces)
        .map(|k| {
            let t = k as f64 / pieces as f64;
            a + chord * t + left * (4.0 * sagitta_m * t * (1.0 - t))
        })
        .collect()
}

/// Step 1: the arterials' chains of points and the other junction points.
struct Points {
    points: Vec<Point2<f64>>,
    /// Per arterial, its points in order.
    chains: Vec<Vec<usize>>,
}

fn place_points(spec: &CitySpec, rng: &mut ChaCha8Rng) -> Points {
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
fn streets(spec: &CitySpec, placed: &Points) -> Graph {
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
                    let length =
                        |k: usize| graph.streets[k].as_ref().map_or(0.0, |s| polyline_length(&graph.polyline(s)));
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
fn remove_streets(spec: &CitySpec, graph: &mut Graph, rng: &mut ChaCha8Rng) {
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
fn try_remove(graph: &mut Graph, i: usize) -> bool {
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

/// Bends a share of the minor streets into arcs where the bend crosses nothing and keeps the
/// junction angles.
fn curve_streets(spec: &CitySpec, graph: &mut Graph, rng: &mut ChaCha8Rng) {
    let minor: Vec<usize> = graph.live().filter(|(_, s)| s.kind == Kind::Minor).map(|(i, _)| i).collect();
    for i in minor {
        if rng.random_range(0.0..1.0) >= spec.curved_share {
            continue;
        }
        let Some(street) = graph.streets[i].clone() else { continue };
        let (a, b) = (graph.points[street.a], graph.points[street.b]);
        let length = (b - a).norm();
        if length < 40.0 {
            continue;
        }
        let sagitta = rng.random_range(0.06..0.14) * length * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let interior = arc_interior(a, b, sagitta);
        let mut poly = vec![a];
        poly.extend_from_slice(&interior);
        poly.push(b);
        if graph.crosses_any(&poly, &[i]) {
            continue;
        }
        let before = graph.streets[i].replace(Street { interior, ..street.clone() });
        let incidence = graph.incidence();
        let min_angle = (MIN_ANGLE_DEG - 6.0).to_radians();
        if graph.clearance(&incidence, i, street.a) < min_angle || graph.clearance(&incidence, i, street.b) < min_angle
        {
            graph.streets[i] = before;
        }
    }
}

/// Adds dead-end spurs into the widest gap between the streets of a node.
fn add_dead_ends(spec: &CitySpec, graph: &mut Graph, rng: &mut ChaCha8Rng) {
    let half = spec.size_m / 2.0;
    let mut added = 0;
    for _ in 0..spec.dead_ends * 20 {
        if added >= spec.dead_ends {
            break;
        }
        let incidence = graph.incidence();
        let node = rng.random_range(0..graph.points.len());
        let streets = &incidence[node];
        if streets.len() < 2
            || streets.len() > 3
            || streets.iter().any(|&s| graph.streets[s].as_ref().is_some_and(|s| s.kind != Kind::Minor))
        {
            continue;
        }
        let mut directions: Vec<f64> = streets.iter().map(|&s| graph.departure(s, node)).collect();
        directions.sort_by(f64::total_cmp);
        let (gap, start) = (0..directions.len())
            .map(|k| {
                let next = directions[(k + 1) % directions.len()] + if k + 1 == directions.len() { TAU } else { 0.0 };
                (next - directions[k], directions[k])
            })
            .fold((0.0, 0.0), |best, g| if g.0 > best.0 { g } else { best });
        if gap < 0.6 * PI {
            continue;
        }
        let heading = start + gap / 2.0 + rng.random_range(-0.1..0.1) * gap;
        let length = rng.random_range(35.0..80.0f64).min(spec.block_m * 0.8);
        let end = graph.points[node] + Vector2::new(heading.cos(), heading.sin()) * length;
        let segment = [graph.points[node], end];
        let clear = end.x.abs() < half
            && end.y.abs() < half
            && !graph.crosses_any(&segment, &[])
            && graph.live().all(|(_, s)| {
                graph.polyline(s).windows(2).all(|w| segment_distance(end, w[0], w[1]) > spec.block_m * 0.35)
            });
        if clear {
            graph.points.push(end);
            let b = graph.points.len() - 1;
            graph.streets.push(Some(Street {
                a: node,
                b,
                interior: Vec::new(),
                kind: Kind::DeadEnd,
                oneway: Oneway::No,
            }));
            added += 1;
        }
    }
}

/// Makes a share of the minor streets one-way where every node still reaches every other.
fn add_oneways(spec: &CitySpec, graph: &mut Graph, rng: &mut ChaCha8Rng) {
    let minor: Vec<usize> = graph.live().filter(|(_, s)| s.kind == Kind::Minor).map(|(i, _)| i).collect();
    for i in minor {
        if rng.random_range(0.0..1.0) >= spec.oneway_share {
            continue;
        }
        let direction = if rng.random_bool(0.5) { Oneway::Forward } else { Oneway::Backward };
        if let Some(s) = graph.streets[i].as_mut() {
            s.oneway = direction;
        }
        if !graph.strongly_connected()
            && let Some(s) = graph.streets[i].as_mut()
        {
            s.oneway = Oneway::No;
        }
    }
}

/// Where a street's polyline, walked from `node`, first reaches `radius_m` from it: the index
/// of the first point beyond and the crossing point.
fn leave_circle(poly: &[Point2<f64>], radius_m: f64) -> Option<(usize, Point2<f64>)> {
    let c = poly[0];
    for k in 1..poly.len() {
        let (p, q) = (poly[k - 1], poly[k]);
        if (q - c).norm() >= radius_m {
            // Solve |p + t (q − p) − c| = r for t in [0, 1].
            let d = q - p;
            let f = p - c;
            let (a, b, cc) = (d.norm_squared(), 2.0 * f.dot(&d), f.norm_squared() - radius_m * radius_m);
            let t = (-b + (b * b - 4.0 * a * cc).max(0.0).sqrt()) / (2.0 * a);
            return Some((k, p + d * t.clamp(0.0, 1.0)));
        }
    }
    None
}

/// Replaces junctions with roundabouts where there is room: every street at least the radius
/// plus a block's third long, two-way or one-way, minor or a single-carriageway arterial.
fn add_roundabouts(spec: &CitySpec, graph: &mut Graph, rng: &mut ChaCha8Rng, dual: &[usize]) {
    let incidence = graph.incidence();
    let mut nodes: Vec<usize> = (0..graph.points.len()).filter(|&n| (3..=5).contains(&incidence[n].len())).collect();
    nodes.shuffle(rng);
    let mut centres: Vec<Point2<f64>> = Vec::new();
    for node in nodes {
        if centres.len() >= spec.roundabouts {
            break;
        }
        let [lo, hi] = spec.roundabout_radius_m;
        let radius = if hi > lo { rng.random_range(lo..=hi) } else { lo };
        let incidence = graph.incidence();
        let streets = incidence[node].clone();
        let roomy = streets.iter().all(|&i| {
            graph.streets[i].as_ref().is_some_and(|s| {
                let other = if s.a == node { s.b } else { s.a };
                let dual_street = matches!(s.kind, Kind::Arterial(n) if dual.contains(&n));
                matches!(s.kind, Kind::Minor | Kind::Arterial(_))
                    && !dual_street
                    && polyline_length(&graph.polyline(s)) > radius + spec.block_m / 3.0
                    && incidence[other].len() >= 2
            })
        });
        let far = centres.iter().all(|c| (c - graph.points[node]).norm() > 2.0 * hi + spec.block_m);
        if !roomy || !far || streets.len() < 3 {
            continue;
        }
        let mut attachments: Vec<(f64, usize)> = Vec::new();
        let centre = graph.points[node];
        for &i in &streets {
            let Some(mut s) = graph.streets[i].take() else { continue };
            // Walk the street from the junction.
            let mut poly = graph.polyline(&s);
            let from_a = s.a == node;
            if !from_a {
                poly.reverse();
            }
            let Some((k, x)) = leave_circle(&poly, radius) else {
                graph.streets[i] = Some(s);
                continue;
            };
            graph.points.push(x);
            let attach = graph.points.len() - 1;
            let rest: Vec<Point2<f64>> = poly[k..poly.len() - 1].to_vec();
            if from_a {
                s.a = attach;
                s.interior = rest;
            } else {
                s.b = attach;
                s.interior = rest.into_iter().rev().collect();
            }
            graph.streets[i] = Some(s);
            attachments.push((((x.y - centre.y).atan2(x.x - centre.x)).rem_euclid(TAU), attach));
        }
        attachments.sort_by(|a, b| a.0.total_cmp(&b.0));
        // The ring, counter-clockwise, from attachment to attachment.
        for k in 0..attachments.len() {
            let (start, a) = attachments[k];
            let (mut end, b) = attachments[(k + 1) % attachments.len()];
            if end <= start {
                end += TAU;
            }
            let pieces = ((end - start) * radius / CURVE_STEP_M).ceil().max(2.0) as usize;
            let interior = (1..pieces)
                .map(|p| {
                    let theta = start + (end - start) * p as f64 / pieces as f64;
                    centre + Vector2::new(theta.cos(), theta.sin()) * radius
                })
                .collect();
            graph.streets.push(Some(Street { a, b, interior, kind: Kind::Ring, oneway: Oneway::Forward }));
        }
        centres.push(centre);
    }
}

/// Splits each dual arterial, between the junctions on it, into two one-way carriageways
/// around a median, tapering into the junctions at both ends.
fn split_carriageways(graph: &mut Graph, dual: &[usize], lane_width_m: f64) {
    let offset = lane_width_m * 2.0 / 2.0 + MEDIAN_M / 2.0;
    for &n in dual {
        let incidence = graph.incidence();
        let pieces: Vec<usize> = graph.live().filter(|(_, s)| s.kind == Kind::Arterial(n)).map(|(i, _)| i).collect();
        // Walk the arterial as runs between nodes where something else meets it.
        let is_stop = |node: usize| {
            incidence[node].iter().filter(|&&i| pieces.contains(&i)).count() != 2 || incidence[node].len() != 2
        };
        let mut used = vec![false; graph.streets.len()];
        for &first in &pieces {
            if used[first] {
                continue;
            }
            let Some(s) = graph.streets[first].clone() else { continue };
            // Extend the run both ways from this piece.
            let mut run = vec![(first, s.a, s.b)];
            used[first] = true;
            for forward in [true, false] {
                loop {
                    let end = if forward { run[run.len() - 1].2 } else { run[0].1 };
                    if is_stop(end) {
                        break;
                    }
                    let Some(&next) = incidence[end].iter().find(|&&i| pieces.contains(&i) && !used[i]) else { break };
                    let Some(t) = graph.streets[next].as_ref() else { break };
                    let (x, y) = if t.a == end { (t.a, t.b) } else { (t.b, t.a) };
                    used[next] = true;
                    if forward {
                        run.push((next, x, y));
                    } else {
                        run.insert(0, (next, y, x));
                    }
                }
            }
            let mut poly = vec![graph.points[run[0].1]];
            for &(i, from, _) in &run {
                let Some(t) = graph.streets[i].as_ref() else { continue };
                let mut piece = graph.polyline(t);
                if t.a != from {
                    piece.reverse();
                }
                poly.extend_from_slice(&piece[1..]);
            }
            let length = polyline_length(&poly);
            if length < 2.0 * TAPER_M + 20.0 {
                continue;
            }
            let dense = densify(&poly, CURVE_STEP_M);
            let mut s_acc = 0.0;
            let mut right = Vec::new();
            let mut left = Vec::new();
            for k in 1..dense.len() - 1 {
                s_acc += (dense[k] - dense[k - 1]).norm();
                let d = (dense[k + 1] - dense[k - 1]).normalize();
                let normal_right = Vector2::new(d.y, -d.x);
                let t = (s_acc.min(length - s_acc) / TAPER_M).clamp(0.0, 1.0);
                let o = offset * t * t * (3.0 - 2.0 * t);
                right.push(dense[k] + normal_right * o);
                left.push(dense[k] - normal_right * o);
            }
            let (start, end) = (run[0].1, run[run.len() - 1].2);
            for &(i, _, _) in &run {
                graph.streets[i] = None;
            }
            graph.streets.push(Some(Street {
                a: start,
                b: end,
                interior: right,
                kind: Kind::Carriageway,
                oneway: Oneway::Forward,
            }));
            left.reverse();
            graph.streets.push(Some(Street {
                a: end,
                b: start,
                interior: left,
                kind: Kind::Carriageway,
                oneway: Oneway::Forward,
            }));
        }
    }
}

/// Step 4: ways with classes, lanes and widths.
fn ways(spec: &CitySpec, graph: &Graph, rng: &mut ChaCha8Rng) -> (Vec<Point2<f64>>, Vec<Way>) {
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
type Cell = (i64, i64);
/// A carriageway segment: its ends and half width.
type RoadPiece = (Point2<f64>, Point2<f64>, f64);

/// Buildings along the ways: dense and tall in the centre, sparse and low in the suburbs.
fn buildings(spec: &CitySpec, nodes: &[Point2<f64>], ways: &[Way], rng: &mut ChaCha8Rng) -> Vec<Building> {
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
        let cumulative: Vec<f64> = std::iter::once(0.0)
            .chain(poly.windows(2).scan(0.0, |acc, w| {
                *acc += (w[1] - w[0]).norm();
                Some(*acc)
            }))
            .collect();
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

/// The procedural city of `spec` (see the module docs); refused when a field is impossible.
pub fn city(spec: &CitySpec) -> Result<RoadMap, MapError> {
    spec.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed ^ 0xc17e_5eed);
    let placed = place_points(spec, &mut rng);
    if placed.points.len() < 4 {
        return Err(MapError::Spec(format!(
            "procedural city: size_m = {} holds fewer than four junctions",
            spec.size_m
        )));
    }
    let mut graph = streets(spec, &placed);
    remove_streets(spec, &mut graph, &mut rng);
    curve_streets(spec, &mut graph, &mut rng);
    add_dead_ends(spec, &mut graph, &mut rng);
    add_oneways(spec, &mut graph, &mut rng);
    let dual: Vec<usize> = (0..placed.chains.len().min(spec.dual_carriageways)).collect();
    add_roundabouts(spec, &mut graph, &mut rng, &dual);
    let [lo, hi] = spec.lane_width_m;
    split_carriageways(&mut graph, &dual, (lo + hi) / 2.0);
    let (nodes, ways) = ways(spec, &graph, &mut rng);
    let buildings = buildings(spec, &nodes, &ways, &mut rng);
    let map = RoadMap::from_parts(LAYOUT_ORIGIN, nodes, ways, buildings);
    // Nodes the removals left without a street drop out here.
    Ok(map.largest_component())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arms(map: &RoadMap) -> HashMap<usize, usize> {
        map.junctions().into_iter().map(|n| (n, map.neighbours(n).len())).collect()
    }

    #[test]
    fn a_city_is_valid_strongly_connected_and_the_same_for_the_same_spec() {
        for seed in 0..6 {
            let spec = CitySpec { seed, ..CitySpec::default() };
            let map = city(&spec).unwrap();
            map.validate().unwrap();
            assert_eq!(map.strongly_connected_components().1, 1, "seed {seed}");
            assert_eq!(map, city(&spec).unwrap());
        }
        assert_ne!(city(&CitySpec::default()).unwrap(), city(&CitySpec { seed: 1, ..CitySpec::default() }).unwrap());
    }

    #[test]
    fn a_city_has_the_features_it_was_asked_for() {
        let map = city(&CitySpec { seed: 7, ..CitySpec::default() }).unwrap();
        let degrees = arms(&map);
        assert!(degrees.values().any(|&d| d == 3), "T/Y junctions");
        assert!(degrees.values().any(|&d| d == 4), "four-way junctions");
        assert!(map.ways.iter().any(|w| w.roundabout), "a roundabout");
        assert!(
            map.ways.iter().any(|w| w.oneway != Oneway::No && !w.roundabout && w.class == RoadClass::Residential),
            "one-way streets"
        );
        assert!(
            map.ways.iter().any(|w| w.class == RoadClass::Primary && w.oneway == Oneway::Forward),
            "a dual carriageway"
        );
        assert!(
            map.ways.iter().any(|w| w.class == RoadClass::Primary && w.lanes == 4),
            "a single-carriageway arterial"
        );
        let dead_ends = (0..map.nodes.len()).filter(|&n| map.neighbours(n).len() == 1).count();
        assert!(dead_ends >= 1, "dead ends");
        assert!(map.buildings.len() > 50, "{} buildings", map.buildings.len());
        let widths: BTreeSet<i64> = map.ways.iter().map(|w| (w.width_m * 10.0) as i64).collect();
        assert!(widths.len() > 10, "varied widths");
    }

    #[test]
    fn streets_leave_junctions_apart_and_never_cross_without_a_node() {
        let map = city(&CitySpec { seed: 3, ..CitySpec::default() }).unwrap();
        let polylines: Vec<Vec<Point2<f64>>> = (0..map.ways.len()).map(|w| map.way_polyline(w)).collect();
        for (i, a) in polylines.iter().enumerate() {
            for b in &polylines[i + 1..] {
                assert!(!polylines_cross(a, b), "two ways cross between nodes");
            }
        }
        // Ring nodes meet at a wide angle by construction; dual carriageways taper together.
        for n in map.junctions() {
            let directions: Vec<f64> = map
                .neighbours(n)
                .iter()
                .map(|&m| (map.nodes[m] - map.nodes[n]).y.atan2((map.nodes[m] - map.nodes[n]).x))
                .collect();
            for (i, &a) in directions.iter().enumerate() {
                for &b in &directions[i + 1..] {
                    assert!(angle_between(a, b) > 8f64.to_radians(), "junction {n}: arms {a} and {b}");
                }
            }
        }
    }

    #[test]
    fn buildings_stand_clear_of_every_carriageway_and_sidewalk() {
        let map = city(&CitySpec { seed: 11, ..CitySpec::default() }).unwrap();
        for b in &map.buildings {
            for (w, way) in map.ways.iter().enumerate() {
                let poly = map.way_polyline(w);
                for &c in &b.footprint_m {
                    let d = poly.windows(2).map(|p| segment_distance(c, p[0], p[1])).fold(f64::INFINITY, f64::min);
                    assert!(d > way.width_m / 2.0 + PAVEMENT_M, "a building corner {d} m from way {w}");
                }
            }
        }
    }

    #[test]
    fn impossible_fields_are_refused_by_name() {
        let cases = [
            (CitySpec { lane_width_m: [-3.0, 3.0], ..CitySpec::default() }, "lane_width_m"),
            (CitySpec { roundabout_radius_m: [3.0, 12.0], ..CitySpec::default() }, "roundabout_radius_m"),
            (CitySpec { size_m: 50.0, ..CitySpec::default() }, "size_m"),
            (CitySpec { oneway_share: 1.5, ..CitySpec::default() }, "oneway_share"),
            (CitySpec { block_m: f64::NAN, ..CitySpec::default() }, "block_m"),
            (CitySpec { dual_carriageways: 3, arterials: 2, ..CitySpec::default() }, "dual_carriageways"),
        ];
        for (spec, field) in cases {
            let err = city(&spec).unwrap_err().to_string();
            assert!(err.contains(field), "{err}");
        }
    }

    #[test]
    fn segments_cross_only_between_their_ends() {
        let p = |x, y| Point2::new(x, y);
        assert!(segments_cross(p(0.0, 0.0), p(2.0, 2.0), p(0.0, 2.0), p(2.0, 0.0)));
        assert!(!segments_cross(p(0.0, 0.0), p(1.0, 1.0), p(1.0, 1.0), p(2.0, 0.0)));
        assert!(!segments_cross(p(0.0, 0.0), p(1.0, 0.0), p(0.0, 1.0), p(1.0, 1.0)));
    }
}
