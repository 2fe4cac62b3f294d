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
//! 4. **Ways and buildings.** Each street becomes a [`Way`](super::Way) with a class, lane count and lane
//!    width; buildings line the streets, dense and tall in the centre, sparse and low in the
//!    suburbs, never on a carriageway or its sidewalk.
//!
//! The same spec always gives the same map; every map is strongly connected and valid.

mod buildings;
mod features;
mod graph;
mod streets;

use super::{MapError, RoadMap, layout::LAYOUT_ORIGIN};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Smallest angle between two streets leaving one junction, degrees.
pub const MIN_ANGLE_DEG: f64 = 32.0;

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

    /// A city of its own for `seed` (`random:SEED`): every field drawn from a range wider than
    /// any one town's, so a set of seeds spans small and large blocks, regular and organic
    /// districts, few and many roundabouts, one-way streets and dual carriageways, dense and
    /// sparse buildings. The ranges (blocks 50–160 m, log-uniform; irregularity 0.1–0.95; up to
    /// 6 districts, 3 arterials, 2 dual carriageways, 5 roundabouts, 12 dead ends; one-way share
    /// up to 0.35) are pinned by a test, so a change to them is a deliberate one. The values are
    /// rounded (blocks to 1 m, shares to 0.05), so the city's `procedural:` name stays short.
    pub fn drawn(seed: u64) -> CitySpec {
        use rand::Rng;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0d1c_e5ee_d0f0_c175);
        let rng = &mut rng;
        let uniform = |rng: &mut ChaCha8Rng, lo: f64, hi: f64, step: f64| stepped(rng.random_range(lo..=hi), step);
        let block_m = stepped(rng.random_range(50f64.ln()..=160f64.ln()).exp(), 1.0);
        let size_m = uniform(rng, 700.0, 1000.0, 50.0).max(3.0 * block_m);
        let irregularity = uniform(rng, 0.1, 0.95, 0.05);
        let districts = rng.random_range(1..=6);
        let street_removal = uniform(rng, 0.0, 0.35, 0.05);
        let curved_share = uniform(rng, 0.0, 0.5, 0.05);
        let arterials = rng.random_range(0..=3);
        let dual_carriageways = rng.random_range(0..=arterials.min(2));
        let roundabouts = rng.random_range(0..=5);
        let lane_lo = uniform(rng, 2.7, 3.2, 0.05);
        let lane_width_m = [lane_lo, stepped(lane_lo + uniform(rng, 0.1, 0.5, 0.05), 0.05)];
        // A ring's island keeps a radius of its own (above two of the widest lanes), and a
        // ring fits its block (at most 0.4 × block_m).
        let radius_lo = stepped((2.0 * lane_width_m[1] + 0.5).max(uniform(rng, 8.0, 14.0, 0.5)), 0.5);
        let radius_hi = ((radius_lo + uniform(rng, 2.0, 10.0, 0.5)).min(0.4 * block_m) * 2.0).floor() / 2.0;
        let radius_hi = radius_hi.max(radius_lo);
        let dead_ends = rng.random_range(0..=12);
        let oneway_share = uniform(rng, 0.0, 0.35, 0.05);
        let centre_share = uniform(rng, 0.2, 0.8, 0.05);
        let building_density = uniform(rng, 0.3, 1.0, 0.05);
        let building_height_m = [uniform(rng, 3.0, 8.0, 1.0), uniform(rng, 12.0, 50.0, 1.0)];
        CitySpec {
            seed,
            size_m,
            block_m,
            irregularity,
            districts,
            street_removal,
            curved_share,
            arterials,
            dual_carriageways,
            roundabouts,
            roundabout_radius_m: [radius_lo, radius_hi],
            dead_ends,
            oneway_share,
            lane_width_m,
            centre_share,
            building_density,
            building_height_m,
        }
    }
}

/// Of a value drawn by [`CitySpec::drawn`]: rounded to a multiple of `step`.
fn stepped(value: f64, step: f64) -> f64 {
    ((value / step).round() * step * 1e6).round() / 1e6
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

/// The procedural city of `spec` (see the module docs); refused when a field is impossible.
pub fn city(spec: &CitySpec) -> Result<RoadMap, MapError> {
    spec.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed ^ 0xc17e_5eed);
    let placed = streets::place_points(spec, &mut rng);
    if placed.points.len() < 4 {
        return Err(MapError::Spec(format!(
            "procedural city: size_m = {} holds fewer than four junctions",
            spec.size_m
        )));
    }
    let mut graph = streets::streets(spec, &placed);
    streets::remove_streets(spec, &mut graph, &mut rng);
    features::curve_streets(spec, &mut graph, &mut rng);
    features::add_dead_ends(spec, &mut graph, &mut rng);
    features::add_oneways(spec, &mut graph, &mut rng);
    let dual: Vec<usize> = (0..placed.chains.len().min(spec.dual_carriageways)).collect();
    features::add_roundabouts(spec, &mut graph, &mut rng, &dual);
    let [lo, hi] = spec.lane_width_m;
    features::split_carriageways(&mut graph, &dual, (lo + hi) / 2.0);
    let (nodes, ways) = buildings::ways(spec, &graph, &mut rng);
    let buildings = buildings::buildings(spec, &nodes, &ways, &mut rng);
    let map = RoadMap::from_parts(LAYOUT_ORIGIN, nodes, ways, buildings);
    // Nodes the removals left without a street drop out here.
    Ok(map.largest_component())
}

#[cfg(test)]
mod tests {
    use super::buildings::PAVEMENT_M;
    use super::graph::{angle_between, polylines_cross, segment_distance, segments_cross};
    use super::*;
    use crate::map::{Oneway, RoadClass};
    use nalgebra::Point2;
    use std::collections::{BTreeSet, HashMap};

    #[test]
    fn drawn_cities_are_valid_their_seed_s_own_and_span_their_ranges() {
        let specs: Vec<CitySpec> = (0..300).map(CitySpec::drawn).collect();
        for spec in &specs {
            spec.validate().unwrap_or_else(|e| panic!("seed {}: {e}", spec.seed));
            assert!((50.0..=160.0).contains(&spec.block_m), "{spec:?}");
            assert!((0.1..=0.95).contains(&spec.irregularity) && (1..=6).contains(&spec.districts), "{spec:?}");
            assert!(spec.arterials <= 3 && spec.dual_carriageways <= 2 && spec.roundabouts <= 5, "{spec:?}");
            assert!(spec.oneway_share <= 0.35 && spec.dead_ends <= 12, "{spec:?}");
        }
        assert_eq!(CitySpec::drawn(7), CitySpec::drawn(7));
        assert_ne!(CitySpec::drawn(7), CitySpec::drawn(8));
        // The draws reach both ends of the ranges that tell cities apart.
        let blocks: Vec<f64> = specs.iter().map(|s| s.block_m).collect();
        assert!(blocks.iter().any(|&b| b < 60.0) && blocks.iter().any(|&b| b > 140.0), "{blocks:?}");
        assert!(specs.iter().any(|s| s.roundabouts == 0) && specs.iter().any(|s| s.roundabouts == 5));
        assert!(specs.iter().any(|s| s.dual_carriageways == 2) && specs.iter().any(|s| s.arterials == 0));
        // Pinned: a change to the draw changes every split that names a drawn city.
        assert_eq!(
            crate::map::MapSpec::Procedural(Box::new(CitySpec::drawn(1))).to_string(),
            "procedural:1,arterials=0,block_m=58.0,building_density=0.4,building_height_m=5.0..30.0,\
             centre_share=0.4,curved_share=0.2,dead_ends=7,districts=6,dual_carriageways=0,irregularity=0.4,\
             lane_width_m=2.9..3.1,roundabout_radius_m=10.5..12.5,roundabouts=4,size_m=850.0,street_removal=0.3"
        );
    }

    #[test]
    fn a_drawn_city_builds() {
        for seed in [1, 2] {
            let map = city(&CitySpec::drawn(seed)).unwrap();
            assert!(map.nodes.len() > 20, "seed {seed}: {} nodes", map.nodes.len());
        }
    }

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
