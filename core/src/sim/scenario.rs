//! Which drives to simulate: routes, presets and seeds for a scenario. `Paper` makes the
//! paper's setting (a ~1.2 km training loop driven 21 times under varied conditions and a
//! ~4.8 km test route that runs part of it in the opposite direction). `Varied` keeps that
//! test drive and gives each of the 21 training drives its own ~1.2 km turn-rich route, so
//! the same junctions are passed in different directions: the route image is then the only
//! thing that tells which way (with one loop, a network can learn the loop instead).

use super::SimError;
use super::illumination::Preset;
use crate::map::RoadMap;
use crate::map::routing::Route;
use nalgebra::Point2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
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
}

impl FromStr for Scenario {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "random" => Ok(Scenario::Random),
            "demo" => Ok(Scenario::Demo),
            "paper" => Ok(Scenario::Paper),
            "varied" => Ok(Scenario::Varied),
            _ => Err(format!("unknown scenario {s:?}; expected random, demo, paper or varied")),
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
    let a = here - reach(-1);
    let b = reach(1) - here;
    super::driver::wrap_angle(b.y.atan2(b.x) - a.y.atan2(a.x))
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

/// Plans the drives of a scenario. `drives` is used by `Random`; every drive's seed derives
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
        Scenario::Paper | Scenario::Varied => {
            let (train, [_, b, c]) = loop_route(map, &mut rng, 1200.0)?;
            let mut out: Vec<DriveSpec> = if scenario == Scenario::Paper {
                (0..21).map(|i| spec(format!("train_{i:02}"), train.clone(), i, max_frames)).collect()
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
