//! Fake routes: at the junction ahead of the vehicle, the straight, left and right
//! alternatives to the planned route, built from the road graph where the road exists and as
//! straight lines off the road where it does not (researchers check that the intention then
//! stays on the road). Any user polyline in the map frame works as a route too; these are
//! only the presets.

use crate::geometry::Pose2;
use crate::map::RoadMap;
use nalgebra::{Point2, Vector2};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::fmt;

/// Turns within this angle of straight ahead count as straight, radians (30°).
const STRAIGHT_RAD: f64 = std::f64::consts::PI / 6.0;
/// Turns sharper than this are U-turns and not offered, radians (150°).
const U_TURN_RAD: f64 = 5.0 * std::f64::consts::PI / 6.0;
/// A branch ends before it comes back this close to where the route has already been, more
/// than [`RETURN_AFTER`] times this far back along it, metres. On a small ring the straightest
/// continuation would otherwise close the route into a loop, and a loop drawn on the route
/// image shows no direction: turning either way round it draws the same picture.
const RETURN_GAP_M: f64 = 8.0;
/// See [`RETURN_GAP_M`].
const RETURN_AFTER: f64 = 3.0;

/// Which way a route leaves a junction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Branch {
    /// Within 30° of straight ahead.
    Straight,
    /// Turning left.
    Left,
    /// Turning right.
    Right,
}

impl Branch {
    /// The three branches in display order.
    pub const ALL: [Branch; 3] = [Branch::Left, Branch::Straight, Branch::Right];

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Branch::Straight => "straight",
            Branch::Left => "left",
            Branch::Right => "right",
        }
    }

    /// The branch a heading change (radians, counter-clockwise positive) falls in.
    pub fn of_turn(turn_rad: f64) -> Branch {
        if turn_rad > STRAIGHT_RAD {
            Branch::Left
        } else if turn_rad < -STRAIGHT_RAD {
            Branch::Right
        } else {
            Branch::Straight
        }
    }
}

impl fmt::Display for Branch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Where fake routes are built and how long they are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FakeRouteConfig {
    /// Junctions nearer than this (along the road) are already being crossed, metres.
    pub min_ahead_m: f64,
    /// Junctions farther than this are not considered, metres.
    pub max_ahead_m: f64,
    /// Length of each alternative after the junction, metres.
    pub branch_length_m: f64,
    /// Spacing of the returned route points, metres.
    pub spacing_m: f64,
    /// The vehicle must be this close to a road to be placed on the graph, metres.
    pub snap_distance_m: f64,
}

impl Default for FakeRouteConfig {
    fn default() -> Self {
        Self { min_ahead_m: 3.0, max_ahead_m: 40.0, branch_length_m: 40.0, spacing_m: 1.0, snap_distance_m: 8.0 }
    }
}

/// One alternative route through the junction ahead.
#[derive(Debug, Clone, PartialEq)]
pub struct FakeRoute {
    /// Which way it leaves the junction.
    pub branch: Branch,
    /// Map-frame points from the vehicle through the junction, `spacing_m` apart.
    pub points_m: Vec<Point2<f64>>,
    /// Whether a road exists that way (false: a straight line where there is no road).
    pub on_road: bool,
    /// The map nodes it follows, from the start of the vehicle's edge through the junction;
    /// off the road, those up to the junction.
    pub nodes: Vec<usize>,
}

/// The junction ahead and the alternatives through it.
#[derive(Debug, Clone, PartialEq)]
pub struct JunctionChoice {
    /// Map node of the junction.
    pub node: usize,
    /// Distance from the vehicle to the junction along the road, metres.
    pub distance_m: f64,
    /// Straight, left and right (in [`Branch::ALL`] order), each on or off the road.
    pub routes: Vec<FakeRoute>,
}

impl JunctionChoice {
    /// The alternative for `branch`.
    pub fn route(&self, branch: Branch) -> Option<&FakeRoute> {
        self.routes.iter().find(|r| r.branch == branch)
    }
}

/// The junction nodes of a map (three or more distinct neighbours), for repeated queries.
#[derive(Debug, Clone)]
pub struct JunctionSet(HashSet<usize>);

impl JunctionSet {
    /// The junctions of `map`.
    pub fn new(map: &RoadMap) -> Self {
        Self(map.junctions().into_iter().collect())
    }

    /// Whether `node` is a junction.
    pub fn contains(&self, node: usize) -> bool {
        self.0.contains(&node)
    }
}

/// A branch as a route the network is shown: `behind` (the route's last metres up to the
/// vehicle), then the branch's points from its second on (its first is where `behind` ends);
/// the whole branch without a route behind.
pub fn route_through(behind: &[Point2<f64>], branch: &[Point2<f64>]) -> Vec<Point2<f64>> {
    let mut points = behind.to_vec();
    points.extend(branch.iter().skip(usize::from(!behind.is_empty())).copied());
    points
}

/// Builds the straight/left/right alternatives at the first junction ahead of a vehicle at
/// `pose` (map frame), or `None` when the vehicle is off the road graph or no junction lies
/// within `max_ahead_m`.
pub fn junction_choice(
    map: &RoadMap,
    junctions: &JunctionSet,
    pose: &Pose2,
    config: &FakeRouteConfig,
) -> Option<JunctionChoice> {
    let heading = Vector2::new(pose.yaw_rad.cos(), pose.yaw_rad.sin());
    let here = pose.position();
    // Snap to the directed edge nearest the vehicle that runs roughly its way.
    let (edge, along) = map
        .edges
        .iter()
        .enumerate()
        .filter_map(|(k, e)| {
            let (a, b) = (map.nodes[e.from], map.nodes[e.to]);
            let ab = b - a;
            let len = ab.norm();
            if len < 1e-6 || ab.dot(&heading) / len < 0.5 {
                return None;
            }
            let t = ((here - a).dot(&ab) / (len * len)).clamp(0.0, 1.0);
            let d = (here - (a + ab * t)).norm();
            (d <= config.snap_distance_m).then_some((k, t * len, d))
        })
        .min_by(|x, y| x.2.total_cmp(&y.2))
        .map(|(k, along, _)| (k, along))?;

    // Walk forward, always taking the straightest continuation, to the first junction.
    let first = &map.edges[edge];
    let mut path = vec![here, map.nodes[first.to]];
    let mut nodes = vec![first.from, first.to];
    let mut distance = first.length_m - along;
    let (mut prev, mut node) = (first.from, first.to);
    let mut visited = HashSet::from([first.from]);
    loop {
        if junctions.contains(node) && distance >= config.min_ahead_m {
            break;
        }
        if distance > config.max_ahead_m || !visited.insert(node) {
            return None;
        }
        let (next, _) = straightest(map, prev, node)?;
        distance += (map.nodes[next] - map.nodes[node]).norm();
        path.push(map.nodes[next]);
        nodes.push(next);
        (prev, node) = (node, next);
    }
    if distance > config.max_ahead_m {
        return None;
    }

    let incoming = direction(map.nodes[prev], map.nodes[node]);
    let centre = map.nodes[node];
    let mut routes = Vec::new();
    for branch in Branch::ALL {
        // The real exits that way; the straightest of them for Straight, the sharpest
        // otherwise is not what a driver means: take the one closest to ±90° / 0°.
        let target = match branch {
            Branch::Straight => 0.0,
            Branch::Left => std::f64::consts::FRAC_PI_2,
            Branch::Right => -std::f64::consts::FRAC_PI_2,
        };
        let exit = map.out_edges[node]
            .iter()
            .map(|&k| map.edges[k].to)
            .filter(|&n| n != prev)
            .map(|n| (n, turn(incoming, direction(centre, map.nodes[n]))))
            .filter(|&(_, a)| a.abs() < U_TURN_RAD && Branch::of_turn(a) == branch)
            .min_by(|x, y| (x.1 - target).abs().total_cmp(&(y.1 - target).abs()));
        let mut points = path.clone();
        let mut route_nodes = nodes.clone();
        let on_road = match exit {
            Some((n, _)) => {
                follow(map, node, n, config.branch_length_m, &mut points, &mut route_nodes);
                true
            }
            None => {
                // No road that way: a straight line at the branch's angle.
                let (s, c) = target.sin_cos();
                let dir = Vector2::new(c * incoming.x - s * incoming.y, s * incoming.x + c * incoming.y);
                points.push(centre + dir * config.branch_length_m);
                false
            }
        };
        routes.push(FakeRoute { branch, points_m: resample(&points, config.spacing_m), on_road, nodes: route_nodes });
    }
    Some(JunctionChoice { node, distance_m: distance, routes })
}

/// Appends to `points` (and their nodes to `nodes`) the road from `from` via `next` onwards for
/// `length_m`, always taking the straightest continuation, and stopping short of coming back
/// where the route has been ([`RETURN_GAP_M`]; the exit `next` itself is always taken).
fn follow(
    map: &RoadMap,
    from: usize,
    next: usize,
    length_m: f64,
    points: &mut Vec<Point2<f64>>,
    nodes: &mut Vec<usize>,
) {
    let (mut prev, mut node) = (from, next);
    let mut travelled = (map.nodes[next] - map.nodes[from]).norm();
    points.push(map.nodes[next]);
    nodes.push(next);
    let mut visited = HashSet::from([from]);
    while travelled < length_m && visited.insert(node) {
        let Some((n, _)) = straightest(map, prev, node) else { break };
        if comes_back(points, map.nodes[n]) {
            break;
        }
        travelled += (map.nodes[n] - map.nodes[node]).norm();
        points.push(map.nodes[n]);
        nodes.push(n);
        (prev, node) = (node, n);
    }
}

/// Whether a route along `points` would come back near where it has been by going on to
/// `next` ([`RETURN_GAP_M`]).
fn comes_back(points: &[Point2<f64>], next: Point2<f64>) -> bool {
    let Some(last) = points.last() else { return false };
    let mut behind = (next - last).norm();
    for w in points.windows(2).rev() {
        behind += (w[1] - w[0]).norm();
        if behind > RETURN_AFTER * RETURN_GAP_M && (next - w[0]).norm() < RETURN_GAP_M {
            return true;
        }
    }
    false
}

/// The exit of `node` (arriving from `prev`) with the smallest heading change, not a U-turn.
fn straightest(map: &RoadMap, prev: usize, node: usize) -> Option<(usize, f64)> {
    let incoming = direction(map.nodes[prev], map.nodes[node]);
    map.out_edges[node]
        .iter()
        .map(|&k| map.edges[k].to)
        .filter(|&n| n != prev && n != node)
        .map(|n| (n, turn(incoming, direction(map.nodes[node], map.nodes[n]))))
        .filter(|&(_, a)| a.abs() < U_TURN_RAD)
        .min_by(|x, y| x.1.abs().total_cmp(&y.1.abs()))
}

fn direction(a: Point2<f64>, b: Point2<f64>) -> Vector2<f64> {
    (b - a).try_normalize(1e-12).unwrap_or_else(Vector2::x)
}

/// Signed angle from `a` to `b`, radians, counter-clockwise positive.
fn turn(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    (a.x * b.y - a.y * b.x).atan2(a.dot(&b))
}

/// Points along a polyline every `spacing_m` (first and last kept).
fn resample(points: &[Point2<f64>], spacing_m: f64) -> Vec<Point2<f64>> {
    crate::map::routing::discretize(points, spacing_m).unwrap_or_else(|_| points.to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{GeoOrigin, Oneway, RoadClass, Way};

    fn way(id: i64, nodes: Vec<usize>) -> Way {
        Way {
            osm_id: id,
            class: RoadClass::Residential,
            oneway: Oneway::No,
            lanes: 2,
            width_m: 7.0,
            nodes,
            roundabout: false,
        }
    }

    /// A T junction at (50, 0): the road from the west ends there at a road running north
    /// and south, with a dead end 20 m south.
    fn t_junction() -> RoadMap {
        let nodes =
            vec![Point2::new(0.0, 0.0), Point2::new(50.0, 0.0), Point2::new(50.0, 60.0), Point2::new(50.0, -20.0)];
        RoadMap::from_parts(GeoOrigin::default(), nodes, vec![way(1, vec![0, 1]), way(2, vec![3, 1, 2])], Vec::new())
    }

    /// A cross junction at (50, 0) with all four arms.
    fn cross() -> RoadMap {
        let nodes = vec![
            Point2::new(0.0, 0.0),
            Point2::new(50.0, 0.0),
            Point2::new(100.0, 0.0),
            Point2::new(50.0, 60.0),
            Point2::new(50.0, -60.0),
        ];
        let ways = vec![way(1, vec![0, 1, 2]), way(2, vec![4, 1, 3])];
        RoadMap::from_parts(GeoOrigin::default(), nodes, ways, Vec::new())
    }

    #[test]
    fn a_cross_junction_offers_three_roads() {
        let map = cross();
        let choice = junction_choice(&map, &JunctionSet::new(&map), &Pose2::new(20.0, -1.5, 0.0), &Default::default())
            .expect("a junction ahead");
        assert_eq!(choice.node, 1);
        assert!((choice.distance_m - 30.0).abs() < 1e-6, "{}", choice.distance_m);
        for r in &choice.routes {
            assert!(r.on_road, "{} exists", r.branch);
            let end = *r.points_m.last().unwrap();
            match r.branch {
                Branch::Left => assert!(end.y > 30.0 && (end.x - 50.0).abs() < 1.0, "left ends north: {end}"),
                Branch::Right => assert!(end.y < -30.0 && (end.x - 50.0).abs() < 1.0, "right ends south: {end}"),
                Branch::Straight => assert!(end.x > 80.0 && end.y.abs() < 1.0, "straight ends east: {end}"),
            }
            // Points are evenly spaced and start at the vehicle.
            assert!((r.points_m[0] - Point2::new(20.0, -1.5)).norm() < 1e-9);
            assert!(r.points_m.windows(2).all(|w| (w[1] - w[0]).norm() <= 1.0 + 1e-9));
        }
    }

    #[test]
    fn branches_the_road_does_not_allow_leave_it_as_straight_lines() {
        let map = t_junction();
        let choice =
            junction_choice(&map, &JunctionSet::new(&map), &Pose2::new(10.0, -1.5, 0.0), &Default::default()).unwrap();
        assert!(choice.route(Branch::Left).unwrap().on_road);
        let straight = choice.route(Branch::Straight).unwrap();
        assert!(!straight.on_road, "there is no road straight on");
        let end = straight.points_m.last().unwrap();
        assert!(end.x > 85.0 && end.y.abs() < 1e-6, "straight on runs east off the road: {end}");
        // Right exists but ends after 20 m: the route stops at the dead end.
        let right = choice.route(Branch::Right).unwrap();
        assert!(right.on_road && (right.points_m.last().unwrap().y + 20.0).abs() < 1e-6);
    }

    #[test]
    fn no_junction_ahead_or_off_the_road_gives_none() {
        let map = cross();
        let junctions = JunctionSet::new(&map);
        let config = FakeRouteConfig::default();
        // Past the junction heading east: the next junction does not exist.
        assert!(junction_choice(&map, &junctions, &Pose2::new(70.0, -1.5, 0.0), &config).is_none());
        // Far from every road.
        assert!(junction_choice(&map, &junctions, &Pose2::new(20.0, 40.0, 0.0), &config).is_none());
        // Too far ahead for the window.
        let short = FakeRouteConfig { max_ahead_m: 10.0, ..config };
        assert!(junction_choice(&map, &junctions, &Pose2::new(5.0, -1.5, 0.0), &short).is_none());
    }

    /// A ring of radius 6 m (37.7 m round, shorter than a branch) with its west point at
    /// (50, 0), met by a road from the west; the ring is node 1 onwards.
    fn small_ring() -> RoadMap {
        let (centre, radius, n) = (Point2::new(56.0, 0.0), 6.0, 16);
        let mut nodes = vec![Point2::new(0.0, 0.0)];
        nodes.extend((0..n).map(|k| {
            let a = std::f64::consts::PI + std::f64::consts::TAU * k as f64 / n as f64;
            centre + Vector2::new(a.cos(), a.sin()) * radius
        }));
        let ring: Vec<usize> = (1..=n).chain([1]).collect();
        RoadMap::from_parts(GeoOrigin::default(), nodes, vec![way(1, vec![0, 1]), way(2, ring)], Vec::new())
    }

    #[test]
    fn a_branch_round_a_small_ring_stops_before_it_closes_into_a_loop() {
        let map = small_ring();
        let choice = junction_choice(&map, &JunctionSet::new(&map), &Pose2::new(35.0, 0.0, 0.0), &Default::default())
            .expect("the ring ahead");
        assert_eq!(choice.node, 1);
        let round: Vec<&FakeRoute> = choice.routes.iter().filter(|r| r.on_road).collect();
        assert_eq!(round.len(), 2, "left and right round the ring");
        for r in round {
            // No point comes back near a point well behind it along the route.
            let p = &r.points_m;
            for j in 0..p.len() {
                for i in 0..j {
                    if (j - i) as f64 > RETURN_AFTER * RETURN_GAP_M + 2.0 {
                        assert!(
                            (p[j] - p[i]).norm() > RETURN_GAP_M - 1.0,
                            "{}: {} comes back to {}",
                            r.branch,
                            p[j],
                            p[i]
                        );
                    }
                }
            }
            // It still goes some way round.
            let end = *p.last().unwrap();
            assert!((end - Point2::new(56.0, 0.0)).norm() < 6.5 && end.x > 53.0, "{}: ends at {end}", r.branch);
        }
    }

    #[test]
    fn turns_classify_by_angle() {
        assert_eq!(Branch::of_turn(0.2), Branch::Straight);
        assert_eq!(Branch::of_turn(1.2), Branch::Left);
        assert_eq!(Branch::of_turn(-1.2), Branch::Right);
    }
}
