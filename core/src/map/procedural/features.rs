//! Stage 3: arcs, dead ends, one-way streets, roundabouts and dual carriageways.

use super::graph::*;
use super::*;
use crate::geometry::polyline::length_m;
use crate::map::Oneway;
use nalgebra::{Point2, Vector2};
use rand::Rng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

/// Length of a dual carriageway's taper into a junction, metres.
pub(super) const TAPER_M: f64 = 22.0;

/// Width of a dual carriageway's median, metres.
pub(super) const MEDIAN_M: f64 = 3.0;

/// Bends a share of the minor streets into arcs where the bend crosses nothing and keeps the
/// junction angles.
pub(super) fn curve_streets(spec: &CitySpec, graph: &mut Graph, rng: &mut ChaCha8Rng) {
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
pub(super) fn add_dead_ends(spec: &CitySpec, graph: &mut Graph, rng: &mut ChaCha8Rng) {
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
pub(super) fn add_oneways(spec: &CitySpec, graph: &mut Graph, rng: &mut ChaCha8Rng) {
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
pub(super) fn leave_circle(poly: &[Point2<f64>], radius_m: f64) -> Option<(usize, Point2<f64>)> {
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
pub(super) fn add_roundabouts(spec: &CitySpec, graph: &mut Graph, rng: &mut ChaCha8Rng, dual: &[usize]) {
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
                    && length_m(&graph.polyline(s)) > radius + spec.block_m / 3.0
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
pub(super) fn split_carriageways(graph: &mut Graph, dual: &[usize], lane_width_m: f64) {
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
            let length = length_m(&poly);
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
