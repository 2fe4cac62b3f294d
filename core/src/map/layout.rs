//! A generated street grid: the test fixture and the simulator's map when no extract is given.
//!
//! Two-way streets on a jittered grid, a few interior segments removed (T junctions), the
//! remaining interior crossings (cross junctions), one one-way street (the second row, driven
//! east) and one curved street (an arc replacing a segment of the top row). No buildings: the
//! simulator places procedural ones.
use super::{GeoOrigin, Oneway, RoadClass, RoadMap, Way};
use nalgebra::{Point2, Vector2};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Geodetic origin of every generated layout (central Helsinki).
pub const LAYOUT_ORIGIN: GeoOrigin = GeoOrigin { lat_deg: 60.17, lon_deg: 24.94 };

/// Straight segments approximating the curved street.
const ARC_SEGMENTS: usize = 16;
/// Height of the curved street's arc over its chord, as a fraction of the block size.
const ARC_SAGITTA_PER_BLOCK: f64 = 0.25;
/// Largest jitter, as a fraction of the block size, that keeps streets from crossing.
const MAX_JITTER_PER_BLOCK: f64 = 0.2;

/// Parameters of [`grid_layout`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GridSpec {
    /// Blocks west to east (at least 1).
    pub blocks_x: usize,
    /// Blocks south to north (at least 1).
    pub blocks_y: usize,
    /// Block size (street spacing), metres.
    pub block_m: f64,
    /// Seed of the jitter and of which segments are removed.
    pub seed: u64,
    /// Interior segments to remove (fewer when the grid has no more removable ones).
    pub removed_segments: usize,
    /// Largest random shift of an interior crossing, metres (capped at 0.2 × block).
    pub jitter_m: f64,
    /// Carriageway width of every street, metres.
    pub street_width_m: f64,
}

impl Default for GridSpec {
    fn default() -> Self {
        GridSpec {
            blocks_x: 4,
            blocks_y: 3,
            block_m: 90.0,
            seed: 0,
            removed_segments: 2,
            jitter_m: 6.0,
            street_width_m: 7.0,
        }
    }
}

/// A segment of the grid between two neighbouring crossings, named by its west/south end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Segment {
    /// From crossing (i, j) east to (i + 1, j).
    East(usize, usize),
    /// From crossing (i, j) north to (i, j + 1).
    North(usize, usize),
}

impl Segment {
    fn ends(self) -> [(usize, usize); 2] {
        match self {
            Segment::East(i, j) => [(i, j), (i + 1, j)],
            Segment::North(i, j) => [(i, j), (i, j + 1)],
        }
    }
}

/// The grid's dimensions and fixed features after clamping a [`GridSpec`].
struct Grid {
    blocks_x: usize,
    blocks_y: usize,
    block_m: f64,
    width_m: f64,
    /// Row driven one-way east, when there is an interior row.
    oneway_row: Option<usize>,
    /// Top-row segment replaced by an arc.
    curved: Segment,
}

impl Grid {
    fn new(spec: &GridSpec) -> Grid {
        let defaults = GridSpec::default();
        let positive = |v: f64, default: f64| if v.is_finite() && v > 0.0 { v } else { default };
        let blocks_x = spec.blocks_x.max(1);
        let blocks_y = spec.blocks_y.max(1);
        Grid {
            blocks_x,
            blocks_y,
            block_m: positive(spec.block_m, defaults.block_m),
            width_m: positive(spec.street_width_m, defaults.street_width_m),
            oneway_row: (blocks_y >= 2).then_some(1),
            curved: Segment::East(1.min(blocks_x - 1), blocks_y),
        }
    }

    fn index(&self, (i, j): (usize, usize)) -> usize {
        i + j * (self.blocks_x + 1)
    }

    fn is_interior(&self, (i, j): (usize, usize)) -> bool {
        i > 0 && i < self.blocks_x && j > 0 && j < self.blocks_y
    }

    /// Segments that may be removed: both ends interior crossings, not on the one-way row.
    fn removable(&self) -> Vec<Segment> {
        let east = (1..self.blocks_x.saturating_sub(1))
            .flat_map(|i| (1..self.blocks_y).map(move |j| Segment::East(i, j)))
            .filter(|s| !matches!(s, Segment::East(_, j) if Some(*j) == self.oneway_row));
        let north =
            (1..self.blocks_x).flat_map(|i| (1..self.blocks_y.saturating_sub(1)).map(move |j| Segment::North(i, j)));
        east.chain(north).collect()
    }

    /// The map with the given segments removed.
    fn build(&self, crossings: &[Point2<f64>], removed: &[Segment]) -> RoadMap {
        let mut nodes = crossings.to_vec();
        let mut ways = Vec::new();
        let mut push_run = |run: &mut Vec<usize>, class: RoadClass, oneway: Oneway| {
            if run.len() >= 2 {
                ways.push(Way {
                    osm_id: ways.len() as i64 + 1,
                    class,
                    oneway,
                    lanes: if oneway == Oneway::No { 2 } else { 1 },
                    width_m: self.width_m,
                    nodes: std::mem::take(run),
                    roundabout: false,
                });
            }
            run.clear();
        };
        let lines = (0..=self.blocks_y)
            .map(|j| {
                let segments: Vec<_> = (0..self.blocks_x).map(|i| Segment::East(i, j)).collect();
                (segments, j == 0 || j == self.blocks_y, Some(j) == self.oneway_row)
            })
            .chain((0..=self.blocks_x).map(|i| {
                let segments: Vec<_> = (0..self.blocks_y).map(|j| Segment::North(i, j)).collect();
                (segments, i == 0 || i == self.blocks_x, false)
            }));
        for (segments, boundary, oneway) in lines {
            let class = if boundary { RoadClass::Tertiary } else { RoadClass::Residential };
            let oneway = if oneway { Oneway::Forward } else { Oneway::No };
            let mut run = Vec::new();
            for segment in segments {
                let [a, b] = segment.ends().map(|c| self.index(c));
                if removed.contains(&segment) {
                    push_run(&mut run, class, oneway);
                    continue;
                }
                if run.is_empty() {
                    run.push(a);
                }
                if segment == self.curved {
                    for p in arc(nodes[a], nodes[b], ARC_SAGITTA_PER_BLOCK * self.block_m) {
                        run.push(nodes.len());
                        nodes.push(p);
                    }
                }
                run.push(b);
            }
            push_run(&mut run, class, oneway);
        }
        RoadMap::from_parts(LAYOUT_ORIGIN, nodes, ways, Vec::new())
    }
}

/// Interior points of a circular arc from `a` to `b` bulging `sagitta_m` to the left of a→b.
fn arc(a: Point2<f64>, b: Point2<f64>, sagitta_m: f64) -> Vec<Point2<f64>> {
    let chord = b - a;
    let half_chord_m = chord.norm() / 2.0;
    let radius_m = (half_chord_m * half_chord_m + sagitta_m * sagitta_m) / (2.0 * sagitta_m);
    let left = Vector2::new(-chord.y, chord.x).normalize();
    let centre = a + chord / 2.0 - left * (radius_m - sagitta_m);
    let angle = |p: Point2<f64>| (p.y - centre.y).atan2(p.x - centre.x);
    let (start_rad, end_rad) = (angle(a), angle(b));
    let mut sweep_rad = end_rad - start_rad;
    // The arc bulges left of a→b, so it turns clockwise around the centre.
    if sweep_rad > 0.0 {
        sweep_rad -= std::f64::consts::TAU;
    }
    (1..ARC_SEGMENTS)
        .map(|k| {
            let theta = start_rad + sweep_rad * k as f64 / ARC_SEGMENTS as f64;
            centre + Vector2::new(theta.cos(), theta.sin()) * radius_m
        })
        .collect()
}

/// A seeded street grid centred on the frame origin (see the module docs); the same spec always
/// gives the same map, and the map is strongly connected.
pub fn grid_layout(spec: &GridSpec) -> RoadMap {
    let grid = Grid::new(spec);
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let jitter_m =
        if spec.jitter_m.is_finite() { spec.jitter_m.clamp(0.0, MAX_JITTER_PER_BLOCK * grid.block_m) } else { 0.0 };
    let offset = Vector2::new(grid.blocks_x as f64, grid.blocks_y as f64) * grid.block_m / 2.0;
    let mut crossings = Vec::with_capacity((grid.blocks_x + 1) * (grid.blocks_y + 1));
    for j in 0..=grid.blocks_y {
        for i in 0..=grid.blocks_x {
            let mut p = Point2::new(i as f64, j as f64) * grid.block_m - offset;
            if grid.is_interior((i, j)) && jitter_m > 0.0 {
                p += Vector2::new(rng.random_range(-jitter_m..=jitter_m), rng.random_range(-jitter_m..=jitter_m));
            }
            crossings.push(p);
        }
    }
    let mut candidates = grid.removable();
    candidates.shuffle(&mut rng);
    let mut removed: Vec<Segment> = Vec::new();
    for candidate in candidates {
        if removed.len() >= spec.removed_segments {
            break;
        }
        // Removing segments that share no crossing turns each of their ends into a T.
        let touches_removed = removed.iter().any(|r| r.ends().iter().any(|c| candidate.ends().contains(c)));
        if touches_removed {
            continue;
        }
        removed.push(candidate);
        if grid.build(&crossings, &removed).strongly_connected_components().1 != 1 {
            removed.pop();
        }
    }
    grid.build(&crossings, &removed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn degree_counts(map: &RoadMap) -> (usize, usize) {
        let junctions = map.junctions();
        let crosses = junctions.iter().filter(|&&n| map.neighbours(n).len() == 4).count();
        (junctions.len() - crosses, crosses)
    }

    #[test]
    fn default_grid_has_sixteen_junctions_two_of_them_crosses() {
        let map = grid_layout(&GridSpec::default());
        map.validate().unwrap();
        // 5 × 4 crossings minus 4 corners; the two removed segments turn 4 of the 6 interior
        // crosses into T junctions.
        assert_eq!(map.junctions().len(), 16);
        assert_eq!(degree_counts(&map), (14, 2));
    }

    #[test]
    fn grid_is_strongly_connected_for_many_seeds() {
        for seed in 0..20 {
            let map = grid_layout(&GridSpec { seed, ..GridSpec::default() });
            assert_eq!(map.strongly_connected_components().1, 1, "seed {seed}");
        }
    }

    #[test]
    fn grid_has_one_oneway_street_one_curve_and_no_buildings() {
        let map = grid_layout(&GridSpec::default());
        let oneways: Vec<_> = map.ways.iter().filter(|w| w.oneway != Oneway::No).collect();
        assert_eq!(oneways.len(), 1);
        assert_eq!(oneways[0].nodes.len(), 5);
        let curved: Vec<_> = map.ways.iter().filter(|w| w.nodes.len() > 5).collect();
        assert_eq!(curved.len(), 1);
        assert_eq!(curved[0].nodes.len(), 5 + ARC_SEGMENTS - 1);
        assert!(map.buildings.is_empty());
        assert_eq!(map.origin, LAYOUT_ORIGIN);
        assert!(map.ways.iter().all(|w| (w.width_m - 7.0).abs() < 1e-12));
    }

    #[test]
    fn curved_street_is_a_circular_arc_bulging_out_of_the_grid() {
        let map = grid_layout(&GridSpec::default());
        let top_m = map.bounds().1.y;
        assert!((top_m - (135.0 + 0.25 * 90.0)).abs() < 1e-9, "{top_m}");
        let a = Point2::new(-90.0, 0.0);
        let b = Point2::new(0.0, 0.0);
        let points = arc(a, b, 10.0);
        let lengths: Vec<f64> = std::iter::once(a)
            .chain(points.iter().copied())
            .chain(std::iter::once(b))
            .collect::<Vec<_>>()
            .windows(2)
            .map(|p| (p[1] - p[0]).norm())
            .collect();
        assert!(lengths.iter().all(|l| (l - lengths[0]).abs() < 1e-9));
        assert!((points[ARC_SEGMENTS / 2 - 1].y - 10.0).abs() < 1e-9);
    }

    #[test]
    fn same_seed_gives_the_same_grid() {
        let spec = GridSpec { seed: 42, ..GridSpec::default() };
        assert_eq!(grid_layout(&spec), grid_layout(&spec));
        assert_ne!(grid_layout(&spec), grid_layout(&GridSpec::default()));
    }

    #[test]
    fn total_length_counts_each_street_once() {
        let map = grid_layout(&GridSpec { jitter_m: 0.0, removed_segments: 0, ..GridSpec::default() });
        let half_chord: f64 = 45.0;
        let sagitta: f64 = 22.5;
        let radius = (half_chord * half_chord + sagitta * sagitta) / (2.0 * sagitta);
        let arc_m = 2.0 * ARC_SEGMENTS as f64 * radius * ((half_chord / radius).asin() / ARC_SEGMENTS as f64).sin();
        let expected = (4.0 * 4.0 + 5.0 * 3.0 - 1.0) * 90.0 + arc_m;
        assert!((map.total_road_length_m() - expected).abs() < 1e-6);
    }

    proptest! {
        #[test]
        fn any_grid_is_valid_and_strongly_connected(
            blocks_x in 0usize..7,
            blocks_y in 0usize..7,
            removed_segments in 0usize..6,
            seed in 0u64..1000,
        ) {
            let map = grid_layout(&GridSpec {
                blocks_x,
                blocks_y,
                removed_segments,
                seed,
                ..GridSpec::default()
            });
            prop_assert_eq!(map.validate(), Ok(()));
            prop_assert_eq!(map.strongly_connected_components().1, 1);
        }
    }
}
