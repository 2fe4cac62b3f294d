//! Shortest routes over the directed road graph (A*) and route discretization by arc length.
use super::{MapError, RoadMap};
use crate::geometry::polyline::length_m;
use nalgebra::Point2;
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Most points [`discretize`] returns, so a tiny spacing on a long polyline cannot exhaust memory.
const MAX_DISCRETIZED_POINTS: f64 = 10_000_000.0;

/// A drivable route: consecutive nodes are joined by directed edges of the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Route {
    /// Node indices into [`RoadMap::nodes`], start first.
    pub nodes: Vec<usize>,
    /// Positions of `nodes`, metres.
    pub points_m: Vec<Point2<f64>>,
    /// Sum of the edge lengths, metres.
    pub length_m: f64,
}

/// A node waiting in the A* frontier, ordered so that [`BinaryHeap`] pops the lowest estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Frontier {
    estimate_m: f64,
    node: usize,
}

impl Eq for Frontier {}

impl Ord for Frontier {
    fn cmp(&self, other: &Self) -> Ordering {
        other.estimate_m.total_cmp(&self.estimate_m).then_with(|| other.node.cmp(&self.node))
    }
}

impl PartialOrd for Frontier {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl RoadMap {
    /// Shortest route from node `from` to node `to` along directed edges (A* with the straight-line
    /// distance as heuristic, admissible because edges are straight segments).
    pub fn route_between_nodes(&self, from: usize, to: usize) -> Result<Route, MapError> {
        let n = self.nodes.len();
        if from >= n || to >= n {
            return Err(MapError::NoRoute(format!("node {from} or {to} is not one of the map's {n} nodes")));
        }
        let goal = self.nodes[to];
        let mut cost_m = vec![f64::INFINITY; n];
        let mut via_edge = vec![usize::MAX; n];
        let mut closed = vec![false; n];
        let mut frontier = BinaryHeap::new();
        cost_m[from] = 0.0;
        frontier.push(Frontier { estimate_m: (goal - self.nodes[from]).norm(), node: from });
        while let Some(Frontier { node, .. }) = frontier.pop() {
            if closed[node] {
                continue;
            }
            if node == to {
                break;
            }
            closed[node] = true;
            for &e in self.out_edges.get(node).into_iter().flatten() {
                let Some(edge) = self.edges.get(e) else {
                    continue;
                };
                let next = edge.to;
                let cost = cost_m[node] + edge.length_m;
                if next < n && cost < cost_m[next] {
                    cost_m[next] = cost;
                    via_edge[next] = e;
                    frontier.push(Frontier { estimate_m: cost + (goal - self.nodes[next]).norm(), node: next });
                }
            }
        }
        if !cost_m[to].is_finite() {
            return Err(MapError::NoRoute(format!(
                "node {to} cannot be reached from node {from} along the drivable directions"
            )));
        }
        let mut nodes = vec![to];
        let mut at = to;
        while let Some(edge) = self.edges.get(via_edge[at]) {
            at = edge.from;
            nodes.push(at);
        }
        nodes.reverse();
        Ok(Route { points_m: nodes.iter().map(|&i| self.nodes[i]).collect(), nodes, length_m: cost_m[to] })
    }

    /// Shortest distances from node `from` to every node along directed edges (Dijkstra),
    /// never leaving `from` towards `not_first` (the node just come from: no U-turn at the
    /// start), and the edge each node is reached by (`usize::MAX` for `from` and for nodes
    /// that cannot be reached, whose distance is infinite).
    pub fn shortest_tree(&self, from: usize, not_first: Option<usize>) -> (Vec<f64>, Vec<usize>) {
        let n = self.nodes.len();
        let mut cost_m = vec![f64::INFINITY; n];
        let mut via_edge = vec![usize::MAX; n];
        if from >= n {
            return (cost_m, via_edge);
        }
        let mut closed = vec![false; n];
        let mut frontier = BinaryHeap::from([Frontier { estimate_m: 0.0, node: from }]);
        cost_m[from] = 0.0;
        while let Some(Frontier { node, .. }) = frontier.pop() {
            if std::mem::replace(&mut closed[node], true) {
                continue;
            }
            for &e in self.out_edges.get(node).into_iter().flatten() {
                let Some(edge) = self.edges.get(e) else { continue };
                let cost = cost_m[node] + edge.length_m;
                let banned = node == from && Some(edge.to) == not_first;
                if edge.to < n && !banned && cost < cost_m[edge.to] {
                    cost_m[edge.to] = cost;
                    via_edge[edge.to] = e;
                    frontier.push(Frontier { estimate_m: cost, node: edge.to });
                }
            }
        }
        (cost_m, via_edge)
    }

    /// The nodes from `from`, the root of a [`RoadMap::shortest_tree`], to `to`, following
    /// its `via_edge`; `None` when `to` was not reached.
    pub fn tree_path(&self, via_edge: &[usize], from: usize, to: usize) -> Option<Vec<usize>> {
        let mut nodes = vec![to];
        let mut at = to;
        while let Some(edge) = self.edges.get(*via_edge.get(at)?) {
            at = edge.from;
            nodes.push(at);
            if nodes.len() > self.nodes.len() {
                return None;
            }
        }
        nodes.reverse();
        (nodes[0] == from).then_some(nodes)
    }

    /// Shortest route between the nodes nearest to two positions.
    pub fn route(&self, from: Point2<f64>, to: Point2<f64>) -> Result<Route, MapError> {
        self.route_via(&[from, to])
    }

    /// Shortest route through the nodes nearest to each waypoint in turn; legs are joined
    /// without repeating the node they share.
    pub fn route_via(&self, waypoints: &[Point2<f64>]) -> Result<Route, MapError> {
        if waypoints.len() < 2 {
            return Err(MapError::NoRoute(format!("a route needs at least 2 waypoints, got {}", waypoints.len())));
        }
        let stops = waypoints
            .iter()
            .enumerate()
            .map(|(i, &p)| {
                self.nearest_node(p).ok_or_else(|| {
                    MapError::NoRoute(format!(
                        "waypoint {i} ({}, {}) has no nearest node (empty map or not finite)",
                        p.x, p.y
                    ))
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut route = Route { nodes: vec![stops[0]], points_m: vec![self.nodes[stops[0]]], length_m: 0.0 };
        for pair in stops.windows(2) {
            let leg = self.route_between_nodes(pair[0], pair[1])?;
            route.nodes.extend_from_slice(&leg.nodes[1..]);
            route.points_m.extend_from_slice(&leg.points_m[1..]);
            route.length_m += leg.length_m;
        }
        Ok(route)
    }
}

/// Points along `polyline` every `spacing_m` of arc length from its first point, plus its last
/// point (so only the last interval may be shorter).
pub fn discretize(polyline: &[Point2<f64>], spacing_m: f64) -> Result<Vec<Point2<f64>>, MapError> {
    if !(spacing_m.is_finite() && spacing_m > 0.0) {
        return Err(MapError::InvalidPolyline(format!("spacing must be a positive number of metres, got {spacing_m}")));
    }
    if let Some(i) = polyline.iter().position(|p| !(p.x.is_finite() && p.y.is_finite())) {
        return Err(MapError::InvalidPolyline(format!("point {i} is not finite")));
    }
    let mut points = polyline.to_vec();
    points.dedup();
    if points.len() < 2 {
        return Err(MapError::InvalidPolyline(format!("needs at least 2 distinct points, got {}", points.len())));
    }
    let total_m = length_m(&points);
    if total_m / spacing_m > MAX_DISCRETIZED_POINTS {
        return Err(MapError::InvalidPolyline(format!(
            "{total_m} m at {spacing_m} m spacing would give more than {MAX_DISCRETIZED_POINTS} points"
        )));
    }
    // Stations closer than this to the end merge with the last point, so rounding in
    // k × spacing never leaves a sliver interval.
    let end_tolerance_m = 1e-6 * spacing_m;
    let mut out = vec![points[0]];
    let mut segment = 0;
    let mut segment_start_m = 0.0;
    for k in 1.. {
        let station_m = k as f64 * spacing_m;
        if station_m >= total_m - end_tolerance_m {
            break;
        }
        let mut segment_length_m = (points[segment + 1] - points[segment]).norm();
        while segment_start_m + segment_length_m < station_m && segment + 2 < points.len() {
            segment_start_m += segment_length_m;
            segment += 1;
            segment_length_m = (points[segment + 1] - points[segment]).norm();
        }
        let t = ((station_m - segment_start_m) / segment_length_m).clamp(0.0, 1.0);
        out.push(points[segment] + (points[segment + 1] - points[segment]) * t);
    }
    out.push(points[points.len() - 1]);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::layout::{GridSpec, grid_layout};
    use crate::map::{GeoOrigin, Oneway, RoadClass, Way};
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn way(nodes: &[usize], oneway: Oneway) -> Way {
        Way {
            osm_id: 1,
            class: RoadClass::Residential,
            oneway,
            lanes: 2,
            width_m: 7.0,
            nodes: nodes.to_vec(),
            roundabout: false,
        }
    }

    /// A 100 m square A(0) B(1) C(2) D(3), counter-clockwise, with A→B one-way.
    fn square_with_oneway_side() -> RoadMap {
        RoadMap::from_parts(
            GeoOrigin::default(),
            vec![Point2::new(0.0, 0.0), Point2::new(100.0, 0.0), Point2::new(100.0, 100.0), Point2::new(0.0, 100.0)],
            vec![way(&[0, 1], Oneway::Forward), way(&[1, 2, 3, 0], Oneway::No)],
            Vec::new(),
        )
    }

    /// Plain Dijkstra distance, the reference A* must match.
    fn dijkstra_length_m(map: &RoadMap, from: usize, to: usize) -> Option<f64> {
        let mut dist = vec![f64::INFINITY; map.nodes.len()];
        let mut done = vec![false; map.nodes.len()];
        dist[from] = 0.0;
        loop {
            let v = (0..dist.len())
                .filter(|&v| !done[v] && dist[v].is_finite())
                .min_by(|&a, &b| dist[a].total_cmp(&dist[b]))?;
            if v == to {
                return Some(dist[v]);
            }
            done[v] = true;
            for &e in &map.out_edges[v] {
                let edge = map.edges[e];
                dist[edge.to] = dist[edge.to].min(dist[v] + edge.length_m);
            }
        }
    }

    fn assert_follows_edges(map: &RoadMap, route: &Route) {
        for pair in route.nodes.windows(2) {
            assert!(
                map.out_edges[pair[0]].iter().any(|&e| map.edges[e].to == pair[1]),
                "no edge {} → {}",
                pair[0],
                pair[1]
            );
        }
    }

    #[test]
    fn route_takes_a_oneway_street_in_its_direction() {
        let map = square_with_oneway_side();
        let route = map.route_between_nodes(0, 1).unwrap();
        assert_eq!(route.nodes, vec![0, 1]);
        assert!((route.length_m - 100.0).abs() < 1e-9);
    }

    #[test]
    fn route_against_a_oneway_street_goes_around_the_block() {
        let map = square_with_oneway_side();
        let route = map.route_between_nodes(1, 0).unwrap();
        assert_eq!(route.nodes, vec![1, 2, 3, 0]);
        assert!((route.length_m - 300.0).abs() < 1e-9);
        assert_follows_edges(&map, &route);
    }

    #[test]
    fn route_against_the_only_oneway_link_fails() {
        let map = RoadMap::from_parts(
            GeoOrigin::default(),
            vec![Point2::new(0.0, 0.0), Point2::new(50.0, 0.0)],
            vec![way(&[0, 1], Oneway::Backward)],
            Vec::new(),
        );
        assert!(map.route_between_nodes(1, 0).is_ok());
        assert!(matches!(map.route_between_nodes(0, 1), Err(MapError::NoRoute(_))));
    }

    #[test]
    fn route_to_an_unknown_node_is_an_error() {
        let map = square_with_oneway_side();
        assert!(matches!(map.route_between_nodes(0, 4), Err(MapError::NoRoute(_))));
    }

    #[test]
    fn route_via_joins_legs_without_repeating_the_shared_node() {
        let map = square_with_oneway_side();
        let route = map.route_via(&[Point2::new(1.0, -1.0), Point2::new(99.0, 2.0), Point2::new(98.0, 97.0)]).unwrap();
        assert_eq!(route.nodes, vec![0, 1, 2]);
        assert_eq!(route.points_m.len(), 3);
        assert!((route.length_m - 200.0).abs() < 1e-9);
    }

    #[test]
    fn route_via_needs_two_finite_waypoints() {
        let map = square_with_oneway_side();
        assert!(map.route_via(&[Point2::new(0.0, 0.0)]).is_err());
        assert!(map.route(Point2::new(f64::NAN, 0.0), Point2::new(0.0, 0.0)).is_err());
    }

    #[test]
    fn a_star_matches_dijkstra_on_grid_layouts() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for seed in 0..4 {
            let map = grid_layout(&GridSpec { seed, ..GridSpec::default() });
            for _ in 0..40 {
                let from = rng.random_range(0..map.nodes.len());
                let to = rng.random_range(0..map.nodes.len());
                let route = map.route_between_nodes(from, to).unwrap();
                let reference = dijkstra_length_m(&map, from, to).unwrap();
                assert!(
                    (route.length_m - reference).abs() < 1e-6,
                    "seed {seed}, {from} → {to}: A* {} m, Dijkstra {reference} m",
                    route.length_m
                );
                assert_eq!(route.nodes.first(), Some(&from));
                assert_eq!(route.nodes.last(), Some(&to));
                assert_follows_edges(&map, &route);
                let summed: f64 = route.points_m.windows(2).map(|p| (p[1] - p[0]).norm()).sum();
                assert!((summed - route.length_m).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn the_shortest_tree_matches_dijkstra_and_its_paths_follow_edges() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let map = grid_layout(&GridSpec::default());
        for _ in 0..10 {
            let from = rng.random_range(0..map.nodes.len());
            let (dist, via) = map.shortest_tree(from, None);
            for (to, &d) in dist.iter().enumerate() {
                let reference = dijkstra_length_m(&map, from, to).unwrap();
                assert!((d - reference).abs() < 1e-6, "{from} → {to}: {d} against {reference} m");
                let nodes = map.tree_path(&via, from, to).unwrap();
                assert_eq!((nodes.first(), nodes.last()), (Some(&from), Some(&to)));
                let route = Route { points_m: nodes.iter().map(|&n| map.nodes[n]).collect(), nodes, length_m: 0.0 };
                assert_follows_edges(&map, &route);
            }
        }
    }

    #[test]
    fn the_shortest_tree_can_forbid_turning_back_first() {
        // Square A B C D with A→B one-way: from B, not towards C, nothing is reachable.
        let map = square_with_oneway_side();
        let (free, _) = map.shortest_tree(1, None);
        assert!((free[0] - 300.0).abs() < 1e-9);
        let (dist, via) = map.shortest_tree(1, Some(2));
        assert!(dist[0].is_infinite() && dist[3].is_infinite() && dist[2].is_infinite());
        assert_eq!(map.tree_path(&via, 1, 0), None);
        assert_eq!(map.tree_path(&via, 1, 1), Some(vec![1]));
        // From C, not back towards B: round by D and A.
        let (dist, _) = map.shortest_tree(2, Some(1));
        assert!((dist[1] - 300.0).abs() < 1e-9, "{}", dist[1]);
    }

    #[test]
    fn discretize_keeps_first_and_last_points() {
        let line = [Point2::new(0.0, 0.0), Point2::new(10.0, 0.0)];
        let points = discretize(&line, 4.0).unwrap();
        assert_eq!(
            points,
            vec![Point2::new(0.0, 0.0), Point2::new(4.0, 0.0), Point2::new(8.0, 0.0), Point2::new(10.0, 0.0),]
        );
        assert_eq!(discretize(&line, 5.0).unwrap().len(), 3);
        assert_eq!(discretize(&line, 50.0).unwrap(), line.to_vec());
    }

    #[test]
    fn discretize_rejects_bad_input() {
        let line = [Point2::new(0.0, 0.0), Point2::new(10.0, 0.0)];
        for spacing in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(discretize(&line, spacing), Err(MapError::InvalidPolyline(_))));
        }
        assert!(discretize(&[], 1.0).is_err());
        assert!(discretize(&[Point2::new(1.0, 1.0)], 1.0).is_err());
        assert!(discretize(&[Point2::new(1.0, 1.0), Point2::new(1.0, 1.0)], 1.0).is_err());
        assert!(discretize(&[Point2::new(0.0, 0.0), Point2::new(f64::NAN, 1.0)], 1.0).is_err());
        assert!(discretize(&line, 1e-9).is_err());
    }

    fn polyline() -> impl Strategy<Value = Vec<Point2<f64>>> {
        prop::collection::vec((-200.0f64..200.0, -200.0f64..200.0), 2..12)
            .prop_map(|xy| xy.into_iter().map(|(x, y)| Point2::new(x, y)).collect())
    }

    proptest! {
        #[test]
        fn discretized_points_are_spaced_by_arc_length(
            line in polyline(),
            spacing in 0.5f64..40.0,
        ) {
            let points = discretize(&line, spacing).unwrap();
            let total = length_m(&line);
            prop_assert_eq!(points[0], line[0]);
            prop_assert_eq!(*points.last().unwrap(), *line.last().unwrap());
            let intervals = (total / spacing - 1e-6).ceil().max(1.0) as usize;
            prop_assert_eq!(points.len(), intervals + 1);
            for pair in points.windows(2) {
                // A chord is never longer than the arc it spans.
                prop_assert!((pair[1] - pair[0]).norm() <= spacing + 1e-9);
            }
        }

        #[test]
        fn discretized_straight_lines_are_evenly_spaced(
            length in 1.0f64..500.0,
            heading in 0.0f64..std::f64::consts::TAU,
            spacing in 0.5f64..40.0,
            cut in 0.0f64..1.0,
        ) {
            let dir = nalgebra::Vector2::new(heading.cos(), heading.sin());
            let start = Point2::new(3.0, -2.0);
            let line = [start, start + dir * (cut * length), start + dir * length];
            let points = discretize(&line, spacing).unwrap();
            let last = points.len() - 2;
            for (i, pair) in points.windows(2).enumerate() {
                let d = (pair[1] - pair[0]).norm();
                if i < last {
                    prop_assert!((d - spacing).abs() < 1e-6, "interval {} is {} m", i, d);
                } else {
                    prop_assert!(d <= spacing + 1e-6 && d > 0.0);
                }
            }
        }
    }
}
