//! The street graph a city is built in: nodes, streets with their polylines, and the
//! geometry the stages share.

use crate::map::Oneway;
use nalgebra::{Point2, Vector2};
use std::f64::consts::PI;

/// Largest spacing of the points of a curve (arcs, rings, carriageways), metres.
pub(super) const CURVE_STEP_M: f64 = 8.0;

/// What a street of the street graph is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Kind {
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
pub(super) struct Street {
    pub(super) a: usize,
    pub(super) b: usize,
    pub(super) interior: Vec<Point2<f64>>,
    pub(super) kind: Kind,
    pub(super) oneway: Oneway,
}

/// The street graph under construction: nodes and the streets between them.
pub(super) struct Graph {
    pub(super) points: Vec<Point2<f64>>,
    pub(super) streets: Vec<Option<Street>>,
}

impl Graph {
    pub(super) fn polyline(&self, s: &Street) -> Vec<Point2<f64>> {
        let mut out = Vec::with_capacity(s.interior.len() + 2);
        out.push(self.points[s.a]);
        out.extend_from_slice(&s.interior);
        out.push(self.points[s.b]);
        out
    }

    pub(super) fn live(&self) -> impl Iterator<Item = (usize, &Street)> {
        self.streets.iter().enumerate().filter_map(|(i, s)| s.as_ref().map(|s| (i, s)))
    }

    /// For each node, the streets touching it.
    pub(super) fn incidence(&self) -> Vec<Vec<usize>> {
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
    pub(super) fn departure(&self, i: usize, node: usize) -> f64 {
        let Some(s) = &self.streets[i] else { return 0.0 };
        let poly = self.polyline(s);
        let (from, to) = if s.a == node { (poly[0], poly[1]) } else { (poly[poly.len() - 1], poly[poly.len() - 2]) };
        (to.y - from.y).atan2(to.x - from.x)
    }

    /// True when some live street other than `except` crosses the polyline.
    pub(super) fn crosses_any(&self, poly: &[Point2<f64>], except: &[usize]) -> bool {
        self.live().filter(|(i, _)| !except.contains(i)).any(|(_, s)| polylines_cross(poly, &self.polyline(s)))
    }

    /// Whether every node that has a street reaches every other along the allowed directions.
    pub(super) fn strongly_connected(&self) -> bool {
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
    pub(super) fn clearance(&self, incidence: &[Vec<usize>], i: usize, node: usize) -> f64 {
        let own = self.departure(i, node);
        incidence[node]
            .iter()
            .filter(|&&j| j != i)
            .map(|&j| angle_between(own, self.departure(j, node)))
            .fold(PI, f64::min)
    }
}

/// Absolute difference of two directions, in [0, π].
pub(super) fn angle_between(a: f64, b: f64) -> f64 {
    crate::geometry::wrap_angle(a - b).abs()
}

/// Whether segments p1–p2 and q1–q2 cross at a point interior to both (touching ends do not).
pub(super) fn segments_cross(p1: Point2<f64>, p2: Point2<f64>, q1: Point2<f64>, q2: Point2<f64>) -> bool {
    let cross = |o: Point2<f64>, a: Point2<f64>, b: Point2<f64>| (a - o).perp(&(b - o));
    let (d1, d2) = (cross(q1, q2, p1), cross(q1, q2, p2));
    let (d3, d4) = (cross(p1, p2, q1), cross(p1, p2, q2));
    let eps = 1e-9;
    ((d1 > eps && d2 < -eps) || (d1 < -eps && d2 > eps)) && ((d3 > eps && d4 < -eps) || (d3 < -eps && d4 > eps))
}

pub(super) fn polylines_cross(a: &[Point2<f64>], b: &[Point2<f64>]) -> bool {
    a.windows(2).any(|p| b.windows(2).any(|q| segments_cross(p[0], p[1], q[0], q[1])))
}

/// Distance from `p` to segment a–b.
pub(super) fn segment_distance(p: Point2<f64>, a: Point2<f64>, b: Point2<f64>) -> f64 {
    let ab = b - a;
    let t = if ab.norm_squared() > 0.0 { ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + ab * t)).norm()
}

/// The polyline with points added so no piece is longer than `step_m`.
pub(super) fn densify(points: &[Point2<f64>], step_m: f64) -> Vec<Point2<f64>> {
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
pub(super) fn arc_interior(a: Point2<f64>, b: Point2<f64>, sagitta_m: f64) -> Vec<Point2<f64>> {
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
