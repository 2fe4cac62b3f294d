//! Which drives to simulate: routes, presets and seeds for a scenario. `Paper` makes the
//! paper's setting (a ~1.2 km training loop driven 21 times under varied conditions and a
//! ~4.8 km test route that runs part of it in the opposite direction). `Varied` keeps that
//! test drive and gives each of the 21 training drives its own ~1.2 km turn-rich route, so
//! the same junctions are passed in different directions: the route image is then the only
//! thing that tells which way (with one loop, a network can learn the loop instead).
//! `Balanced` goes further: its training drives keep to the middle of the map and leave each
//! junction approach by every exit in turn, so that no approach is only ever left one way
//! (with `Varied`, most still are, and a network can fit the labels by remembering places).

use super::SimError;
use super::illumination::Preset;
use crate::geometry::heading_change;
use crate::map::RoadMap;
use crate::map::routing::Route;
use nalgebra::Point2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};
use std::str::FromStr;

/// Turns sharper than this at a junction count as left or right turns, radians.
const TURN_RAD: f64 = 0.6;

/// A family of drives to simulate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scenario {
    /// `drives` independent turn-rich routes of about 800 m.
    Random,
    /// One ~300-frame drive with left and right turns at several junctions.
    Demo,
    /// The paper's setting: 21 training drives of one ~1.2 km loop and one ~4.8 km test drive.
    Paper,
    /// `Paper`'s test drive (the same drive for the same seed) and 21 training drives on
    /// routes of their own, ~1.2 km each, turning at junctions both ways.
    Varied,
    /// `Paper`'s test drive and `drives` (21 when 0) training drives of ~1.2 km that keep to
    /// the middle of the map and, at each junction, take the exit least taken so far from the
    /// road they came in on, over all drives: the same approach is seen leaving in every
    /// direction, so only the route image tells which.
    Balanced,
}

impl FromStr for Scenario {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "random" => Ok(Scenario::Random),
            "demo" => Ok(Scenario::Demo),
            "paper" => Ok(Scenario::Paper),
            "varied" => Ok(Scenario::Varied),
            "balanced" => Ok(Scenario::Balanced),
            _ => Err(format!("unknown scenario {s:?}; expected random, demo, paper, varied or balanced")),
        }
    }
}

/// One drive to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveSpec {
    /// Folder and drive name.
    pub name: String,
    /// Planned route.
    pub route: Route,
    /// Lighting and weather.
    pub preset: Preset,
    /// Seed of the driver, noise and sensor noise.
    pub seed: u64,
    /// Stop after this many frames.
    pub max_frames: Option<usize>,
    /// Offset of this drive's clock in the shared world (moving agents differ per drive).
    pub world_time_offset_s: f64,
}

/// Left and right turns a route makes at `junctions` (from [`RoadMap::junctions`]).
pub fn count_turns(map: &RoadMap, junctions: &HashSet<usize>, route: &Route) -> (usize, usize) {
    let mut left = 0;
    let mut right = 0;
    for (i, &n) in route.nodes.iter().enumerate() {
        if i == 0 || i + 1 >= route.nodes.len() || !junctions.contains(&n) {
            continue;
        }
        let turn = turn_angle(map, &route.nodes, i);
        if turn > TURN_RAD {
            left += 1;
        } else if turn < -TURN_RAD {
            right += 1;
        }
    }
    (left, right)
}

/// Heading change at node `i` of a node path, measured over ~10 m either side.
fn turn_angle(map: &RoadMap, nodes: &[usize], i: usize) -> f64 {
    let here = map.nodes[nodes[i]];
    let reach = |dir: isize| -> Point2<f64> {
        let mut k = i as isize;
        loop {
            let next = k + dir;
            if next < 0 || next as usize >= nodes.len() {
                return map.nodes[nodes[k as usize]];
            }
            k = next;
            let p = map.nodes[nodes[k as usize]];
            if (p - here).norm() >= 10.0 {
                return p;
            }
        }
    };
    heading_change(here - reach(-1), reach(1) - here)
}

fn route_from_nodes(map: &RoadMap, nodes: Vec<usize>) -> Route {
    let points_m: Vec<Point2<f64>> = nodes.iter().map(|&n| map.nodes[n]).collect();
    let length_m = points_m.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
    Route { nodes, points_m, length_m }
}

/// A random walk of about `length_m` over the directed road graph that avoids revisiting nodes
/// and likes to turn at junctions.
fn turning_walk(map: &RoadMap, junctions: &[usize], rng: &mut ChaCha8Rng, length_m: f64) -> Option<Route> {
    let start = *junctions.get(rng.random_range(0..junctions.len().max(1)))?;
    let mut nodes = vec![start];
    let mut seen: HashSet<usize> = HashSet::from([start]);
    let mut walked = 0.0;
    while walked < length_m {
        let here = *nodes.last()?;
        let prev = nodes.len().checked_sub(2).map(|i| nodes[i]);
        let options: Vec<usize> = map.out_edges[here]
            .iter()
            .map(|&e| map.edges[e].to)
            .filter(|n| Some(*n) != prev && !seen.contains(n))
            .collect();
        if options.is_empty() {
            break;
        }
        let next = options[rng.random_range(0..options.len())];
        walked += (map.nodes[next] - map.nodes[here]).norm();
        seen.insert(next);
        nodes.push(next);
    }
    (walked >= 0.8 * length_m).then(|| route_from_nodes(map, nodes))
}

/// The best of many turn-rich walks: most balanced left/right turns, then most turns.
fn turn_rich_route(map: &RoadMap, rng: &mut ChaCha8Rng, length_m: f64, tries: usize) -> Result<Route, SimError> {
    let junction_list = map.junctions();
    let junctions: HashSet<usize> = junction_list.iter().copied().collect();
    let mut best: Option<(usize, Route)> = None;
    for _ in 0..tries {
        if let Some(route) = turning_walk(map, &junction_list, rng, length_m) {
            let (l, r) = count_turns(map, &junctions, &route);
            let score = 10 * l.min(r) + l + r;
            if best.as_ref().is_none_or(|(s, _)| score > *s) {
                best = Some((score, route));
            }
        }
    }
    best.map(|(_, r)| r).ok_or_else(|| SimError::Scenario(format!("no drivable route of {length_m:.0} m on this map")))
}

fn random_node_point(map: &RoadMap, rng: &mut ChaCha8Rng) -> Point2<f64> {
    map.nodes[rng.random_range(0..map.nodes.len())]
}

/// A closed loop A→B→C→A close to `length_m`.
fn loop_route(map: &RoadMap, rng: &mut ChaCha8Rng, length_m: f64) -> Result<(Route, [Point2<f64>; 3]), SimError> {
    let mut best: Option<(f64, Route, [Point2<f64>; 3])> = None;
    for _ in 0..400 {
        let a = random_node_point(map, rng);
        let b = random_node_point(map, rng);
        let c = random_node_point(map, rng);
        let side = length_m / 3.0;
        let ok = |p: Point2<f64>, q: Point2<f64>| ((p - q).norm() - side * 0.75).abs() < side * 0.4;
        if !(ok(a, b) && ok(b, c) && ok(c, a)) {
            continue;
        }
        let Ok(route) = map.route_via(&[a, b, c, a]) else { continue };
        let unique: HashSet<usize> = route.nodes.iter().copied().collect();
        let overlap = 1.0 - unique.len() as f64 / route.nodes.len() as f64;
        let cost = (route.length_m - length_m).abs() / length_m + overlap;
        if best.as_ref().is_none_or(|(c0, _, _)| cost < *c0) {
            best = Some((cost, route, [a, b, c]));
        }
    }
    best.map(|(_, r, w)| (r, w))
        .ok_or_else(|| SimError::Scenario(format!("no loop of about {length_m:.0} m on this map")))
}

/// Exits taken so far from each junction approach: (junction, node before it) → exit node →
/// count. The balanced walk's memory across drives.
pub type ExitCounts = HashMap<(usize, usize), HashMap<usize, usize>>;

/// A walk may not come back to a node it passed within this many metres: the route image
/// shows 10 m of route behind the vehicle and 80 m ahead, and a shorter loop would show the
/// same junction left two ways at once.
const REVISIT_M: f64 = 150.0;

/// Exits turning back sharper than this are not taken (hairpins, U-turns on dual carriageways).
const HAIRPIN_RAD: f64 = 2.4;

/// Exits already taken from an approach weigh like this many metres of detour: a walk goes
/// farther for an exit taken less often.
const TAKEN_WEIGHT_M: f64 = 500.0;

/// Heading change from segment a→b to segment b→c, radians (left positive).
fn bend(map: &RoadMap, a: usize, b: usize, c: usize) -> f64 {
    heading_change(map.nodes[b] - map.nodes[a], map.nodes[c] - map.nodes[b])
}

/// Every (node before, junction, exit) a drive can make: junctions from
/// [`RoadMap::junctions`] with at least two exits that are neither a U-turn nor a hairpin.
fn manoeuvres(map: &RoadMap, junctions: &HashSet<usize>) -> Vec<(usize, usize, usize)> {
    let mut into: Vec<Vec<usize>> = vec![Vec::new(); map.nodes.len()];
    for e in &map.edges {
        if e.from != e.to && e.to < into.len() {
            into[e.to].push(e.from);
        }
    }
    let mut list = Vec::new();
    let mut sorted: Vec<usize> = junctions.iter().copied().collect();
    sorted.sort_unstable();
    for j in sorted {
        into[j].sort_unstable();
        into[j].dedup();
        for &a in &into[j] {
            let mut exits: Vec<usize> = map.out_edges[j]
                .iter()
                .map(|&e| map.edges[e].to)
                .filter(|&x| x != a && x != j && bend(map, a, j, x).abs() < HAIRPIN_RAD)
                .collect();
            exits.sort_unstable();
            exits.dedup();
            if exits.len() > 1 {
                list.extend(exits.into_iter().map(|x| (a, j, x)));
            }
        }
    }
    // Drop manoeuvres that lead where no other can be reached without a U-turn (roads cut
    // off by the map's edge), until every one left leads on to another.
    let reach: Vec<Vec<f64>> = list.iter().map(|&(_, j, x)| map.shortest_tree(x, Some(j)).0).collect();
    let mut keep = vec![true; list.len()];
    loop {
        let next: Vec<bool> = (0..list.len())
            .map(|i| {
                let (_, j, x) = list[i];
                let onward = |&(a, jk, _): &(usize, usize, usize)| reach[i][a].is_finite() && (a != x || jk != j);
                keep[i] && list.iter().zip(&keep).any(|(m, &k)| k && onward(m))
            })
            .collect();
        if next == keep {
            break;
        }
        keep = next;
    }
    list.into_iter().zip(keep).filter_map(|(m, k)| k.then_some(m)).collect()
}

/// Whether appending `path` (its first node is the walk's last) keeps the walk free of
/// U-turns, hairpins and revisits within [`REVISIT_M`].
fn extends_cleanly(map: &RoadMap, nodes: &[usize], passed: &HashMap<usize, f64>, walked: f64, path: &[usize]) -> bool {
    let before = nodes.len().saturating_sub(1);
    let joined: Vec<usize> = nodes[before.saturating_sub(1)..].iter().chain(&path[1..]).copied().collect();
    let mut at = walked;
    let smooth = joined.windows(3).all(|w| w[0] != w[2] && bend(map, w[0], w[1], w[2]).abs() < HAIRPIN_RAD);
    smooth
        && path.windows(2).all(|w| {
            at += (map.nodes[w[1]] - map.nodes[w[0]]).norm();
            passed.get(&w[1]).is_none_or(|&seen| at - seen > REVISIT_M)
        })
}

/// A drive of about `length_m` that goes, again and again, to the manoeuvre (approach and
/// exit at a junction) taken least so far, counting detour metres against `counts`
/// ([`TAKEN_WEIGHT_M`] per time taken), and counts every junction it passes on the way.
/// `counts` changes only when the drive is long enough to keep. A drive that gets stuck
/// (every way on would turn back or pass a place it passed within [`REVISIT_M`]) is dropped
/// with the index of the manoeuvre that led there, if any.
fn balanced_walk(
    map: &RoadMap,
    junctions: &HashSet<usize>,
    manoeuvres: &[(usize, usize, usize)],
    counts: &mut ExitCounts,
    rng: &mut ChaCha8Rng,
    length_m: f64,
) -> Result<Route, Option<usize>> {
    let &(a0, j0, _) = manoeuvres.get(rng.random_range(0..manoeuvres.len().max(1))).ok_or(None)?;
    let mut last = None;
    let mut nodes = vec![a0, j0];
    let mut walked = (map.nodes[j0] - map.nodes[a0]).norm();
    let mut passed: HashMap<usize, f64> = HashMap::from([(a0, 0.0), (j0, walked)]);
    let mut local = counts.clone();
    while walked < length_m {
        let (here, prev) = (nodes[nodes.len() - 1], nodes[nodes.len() - 2]);
        let (dist, via) = map.shortest_tree(here, Some(prev));
        let taken = |&(a, j, x): &(usize, usize, usize)| {
            local.get(&(j, a)).and_then(|m| m.get(&x)).copied().unwrap_or(0) as f64
        };
        let mut ranked: Vec<(f64, usize)> = manoeuvres
            .iter()
            .enumerate()
            .filter(|(_, m)| dist[m.0].is_finite())
            .map(|(i, m)| (dist[m.0] + TAKEN_WEIGHT_M * taken(m) + rng.random_range(0.0..50.0), i))
            .collect();
        ranked.sort_by(|p, q| p.0.total_cmp(&q.0));
        let (i, path) = ranked
            .iter()
            .find_map(|&(_, i)| {
                let (a, j, x) = manoeuvres[i];
                let mut path = map.tree_path(&via, here, a)?;
                path.extend([j, x]);
                extends_cleanly(map, &nodes, &passed, walked, &path).then_some((i, path))
            })
            .ok_or(last)?;
        let ahead: f64 = path.windows(2).map(|w| (map.nodes[w[1]] - map.nodes[w[0]]).norm()).sum();
        if walked >= 0.8 * length_m && walked + ahead > 1.2 * length_m {
            break;
        }
        last = Some(i);
        for &next in &path[1..] {
            let (prev, here) = (nodes[nodes.len() - 2], nodes[nodes.len() - 1]);
            if junctions.contains(&here) {
                *local.entry((here, prev)).or_default().entry(next).or_default() += 1;
            }
            walked += (map.nodes[next] - map.nodes[here]).norm();
            passed.insert(next, walked);
            nodes.push(next);
        }
    }
    *counts = local;
    Ok(route_from_nodes(map, nodes))
}

/// How often the routes leave each junction approach, and by which exits (junctions from
/// [`RoadMap::junctions`]; only approaches with more than one exit in the map count).
pub fn exit_counts(map: &RoadMap, junctions: &HashSet<usize>, routes: &[&Route]) -> ExitCounts {
    let mut counts = ExitCounts::new();
    for route in routes {
        for w in route.nodes.windows(3) {
            let (prev, here, next) = (w[0], w[1], w[2]);
            let exits = map.out_edges[here].iter().filter(|&&e| map.edges[e].to != prev).count();
            if junctions.contains(&here) && exits > 1 {
                *counts.entry((here, prev)).or_default().entry(next).or_default() += 1;
            }
        }
    }
    counts
}

/// Training drives of the `Balanced` scenario: `drives` drives of about `length_m` sharing
/// one [`ExitCounts`].
fn balanced_routes(map: &RoadMap, rng: &mut ChaCha8Rng, drives: usize, length_m: f64) -> Result<Vec<Route>, SimError> {
    let junctions: HashSet<usize> = map.junctions().into_iter().collect();
    // Keep to the disc around the map's middle that holds half its junctions, so that the
    // drives pass each approach there several times (on the Helsinki extract, 21 drives leave
    // 76 of its 132 approaches by two or more exits; over the whole map, 62 of 223).
    let (lo, hi) = map.bounds();
    let centre = Point2::from((lo.coords + hi.coords) / 2.0);
    let mut distances: Vec<f64> = junctions.iter().map(|&j| (map.nodes[j] - centre).norm()).collect();
    distances.sort_by(f64::total_cmp);
    let radius_m = distances.get(distances.len() / 2).copied().unwrap_or(f64::INFINITY);
    let mut manoeuvres: Vec<_> = manoeuvres(map, &junctions)
        .into_iter()
        .filter(|&(_, j, _)| (map.nodes[j] - centre).norm() <= radius_m)
        .collect();
    let mut counts = ExitCounts::new();
    let mut routes = Vec::with_capacity(drives);
    let mut failures = 0;
    while routes.len() < drives {
        match balanced_walk(map, &junctions, &manoeuvres, &mut counts, rng, length_m) {
            Ok(route) => routes.push(route),
            Err(trap) if failures < 20 * drives.max(10) => {
                failures += 1;
                if let Some(i) = trap {
                    manoeuvres.remove(i);
                }
            }
            Err(_) => {
                return Err(SimError::Scenario(format!("no balanced drive of {length_m:.0} m on this map")));
            }
        }
    }
    Ok(routes)
}

/// Plans the drives of a scenario. `drives` is used by `Random` and `Balanced`; every drive's seed derives
/// from `seed`.
pub fn plan_drives(
    map: &RoadMap,
    scenario: Scenario,
    drives: usize,
    seed: u64,
    max_frames: Option<usize>,
    preset: Option<Preset>,
) -> Result<Vec<DriveSpec>, SimError> {
    if map.nodes.is_empty() || map.edges.is_empty() {
        return Err(SimError::Scenario("the map has no drivable edge".into()));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let spec = |name: String, route: Route, i: usize, frames: Option<usize>| DriveSpec {
        name,
        route,
        preset: preset.unwrap_or(Preset::ALL[i % Preset::ALL.len()]),
        seed: seed.wrapping_mul(1000).wrapping_add(i as u64),
        max_frames: frames,
        world_time_offset_s: 37.0 * i as f64,
    };
    match scenario {
        Scenario::Random => (0..drives.max(1))
            .map(|i| Ok(spec(format!("drive_{i:02}"), turn_rich_route(map, &mut rng, 800.0, 200)?, i, max_frames)))
            .collect(),
        Scenario::Demo => {
            let route = turn_rich_route(map, &mut rng, 750.0, 400)?;
            let mut s = spec("demo".into(), route, 0, Some(max_frames.unwrap_or(300)));
            s.preset = preset.unwrap_or(Preset::Noon);
            Ok(vec![s])
        }
        Scenario::Paper | Scenario::Varied | Scenario::Balanced => {
            let (train, [_, b, c]) = loop_route(map, &mut rng, 1200.0)?;
            let mut out: Vec<DriveSpec> = if scenario == Scenario::Paper {
                (0..21).map(|i| spec(format!("train_{i:02}"), train.clone(), i, max_frames)).collect()
            } else if scenario == Scenario::Balanced {
                let mut own = ChaCha8Rng::seed_from_u64(seed ^ 0x6261_6c61_6e63);
                let count = if drives == 0 { 21 } else { drives };
                balanced_routes(map, &mut own, count, 1200.0)?
                    .into_iter()
                    .enumerate()
                    // Seed and preset index 21 is the test drive's.
                    .map(|(i, route)| spec(format!("train_{i:02}"), route, if i < 21 { i } else { i + 1 }, max_frames))
                    .collect()
            } else {
                // Their own generator: the test route below is drawn exactly as for `Paper`.
                let mut own = ChaCha8Rng::seed_from_u64(seed ^ 0x7661_7269_6564);
                (0..21)
                    .map(|i| {
                        Ok(spec(format!("train_{i:02}"), turn_rich_route(map, &mut own, 1200.0, 200)?, i, max_frames))
                    })
                    .collect::<Result<_, SimError>>()?
            };
            // The test route runs the training loop's C→B leg against its training direction.
            let mut best: Option<(f64, Route)> = None;
            for _ in 0..300 {
                let p = random_node_point(map, &mut rng);
                let q = random_node_point(map, &mut rng);
                let r = random_node_point(map, &mut rng);
                let Ok(route) = map.route_via(&[p, c, b, q, r]) else { continue };
                let cost = (route.length_m - 4800.0).abs();
                if best.as_ref().is_none_or(|(c0, _)| cost < *c0) {
                    best = Some((cost, route));
                }
            }
            let (_, test) = best.ok_or_else(|| SimError::Scenario("no test route of about 4.8 km".into()))?;
            out.push(spec("test_00".into(), test, 21, max_frames));
            Ok(out)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::layout::{GridSpec, grid_layout};

    #[test]
    fn the_demo_route_turns_left_and_right() {
        let map = grid_layout(&GridSpec::default());
        let drives = plan_drives(&map, Scenario::Demo, 1, 7, None, None).unwrap();
        assert_eq!(drives.len(), 1);
        let junctions: HashSet<usize> = map.junctions().into_iter().collect();
        let (l, r) = count_turns(&map, &junctions, &drives[0].route);
        assert!(l >= 1 && r >= 1, "{l} left, {r} right");
        assert_eq!(drives[0].max_frames, Some(300));
    }

    #[test]
    fn the_varied_scenario_keeps_the_papers_test_drive_and_varies_the_training_routes() {
        let map = grid_layout(&GridSpec::default());
        let (paper, varied) = match (
            plan_drives(&map, Scenario::Paper, 0, 11, Some(5), None),
            plan_drives(&map, Scenario::Varied, 0, 11, Some(5), None),
        ) {
            (Ok(p), Ok(v)) => (p, v),
            (p, v) => panic!("{:?} / {:?}", p.err(), v.err()),
        };
        assert_eq!((paper.len(), varied.len()), (22, 22));
        assert_eq!(paper[21], varied[21], "the same test drive");
        let routes: HashSet<Vec<usize>> = varied[..21].iter().map(|d| d.route.nodes.clone()).collect();
        assert!(routes.len() >= 15, "only {} distinct training routes of 21", routes.len());
        let junctions: HashSet<usize> = map.junctions().into_iter().collect();
        let (l, r) = varied[..21].iter().fold((0, 0), |(l, r), d| {
            let (dl, dr) = count_turns(&map, &junctions, &d.route);
            (l + dl, r + dr)
        });
        assert!(l >= 21 && r >= 21, "{l} left and {r} right turns over the training drives");
        for (a, b) in paper[..21].iter().zip(&varied[..21]) {
            assert_eq!((a.seed, a.preset), (b.seed, b.preset), "conditions as in the paper scenario");
        }
    }

    /// Approaches left by two or more exits, over the training drives.
    fn approaches_left_several_ways(map: &RoadMap, drives: &[DriveSpec]) -> usize {
        let junctions: HashSet<usize> = map.junctions().into_iter().collect();
        let routes: Vec<&Route> = drives.iter().map(|d| &d.route).collect();
        exit_counts(map, &junctions, &routes).values().filter(|exits| exits.len() >= 2).count()
    }

    #[test]
    fn the_balanced_scenario_leaves_approaches_by_more_exits_without_turning_back() {
        let map = grid_layout(&GridSpec { blocks_x: 6, blocks_y: 5, ..GridSpec::default() });
        let (paper, varied, balanced) = match (
            plan_drives(&map, Scenario::Paper, 0, 11, Some(5), None),
            plan_drives(&map, Scenario::Varied, 0, 11, Some(5), None),
            plan_drives(&map, Scenario::Balanced, 0, 11, Some(5), None),
        ) {
            (Ok(p), Ok(v), Ok(b)) => (p, v, b),
            (p, v, b) => panic!("{:?} / {:?} / {:?}", p.err(), v.err(), b.err()),
        };
        assert_eq!(balanced.len(), 22, "21 training drives when --drives is 0, and the test drive");
        assert_eq!(balanced[21], paper[21], "the paper's test drive");
        let several = approaches_left_several_ways(&map, &balanced[..21]);
        let before = approaches_left_several_ways(&map, &varied[..21]);
        assert!(several > before, "{several} approaches left several ways, {before} with the varied scenario");
        for drive in &balanced[..21] {
            let route = &drive.route;
            assert!((960.0..=1500.0).contains(&route.length_m), "{}: {:.0} m", drive.name, route.length_m);
            for w in route.nodes.windows(3) {
                assert_ne!(w[0], w[2], "{}: a U-turn at node {}", drive.name, w[1]);
            }
            for w in route.nodes.windows(2) {
                assert!(map.out_edges[w[0]].iter().any(|&e| map.edges[e].to == w[1]), "{}: no edge", drive.name);
            }
            // No place passed twice within REVISIT_M of driving.
            let mut at = 0.0;
            let mut passed: HashMap<usize, f64> = HashMap::new();
            for (i, &n) in route.nodes.iter().enumerate() {
                if i > 0 {
                    at += (route.points_m[i] - route.points_m[i - 1]).norm();
                }
                if let Some(seen) = passed.insert(n, at) {
                    assert!(at - seen > REVISIT_M, "{}: node {n} again after {:.0} m", drive.name, at - seen);
                }
            }
        }
        let more = plan_drives(&map, Scenario::Balanced, 25, 11, Some(5), None).unwrap();
        assert_eq!(more.len(), 26);
        let seeds: HashSet<u64> = more.iter().map(|d| d.seed).collect();
        assert_eq!(seeds.len(), 26, "the test drive's seed is not reused by a training drive");
        assert_eq!(more[..21], balanced[..21], "the first drives do not depend on how many follow");
    }

    #[test]
    fn planning_is_deterministic_and_seeds_differ_per_drive() {
        let map = grid_layout(&GridSpec::default());
        let a = plan_drives(&map, Scenario::Random, 3, 5, Some(10), None).unwrap();
        let b = plan_drives(&map, Scenario::Random, 3, 5, Some(10), None).unwrap();
        assert_eq!(a, b);
        assert_ne!(a[0].seed, a[1].seed);
        assert_ne!(a[0].preset, a[1].preset);
    }

    #[test]
    fn unknown_scenarios_are_refused_by_name() {
        assert!("paper".parse::<Scenario>().is_ok());
        assert!("papr".parse::<Scenario>().unwrap_err().contains("papr"));
    }
}
