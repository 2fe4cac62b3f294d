//! The simulated world built from a road map: road surfaces, junctions, buildings, trees,
//! poles, parked cars, and moving cars, pedestrians and cyclists. Both the camera renderer
//! and the laser read the same world, so what the camera sees the laser hits.

use crate::geometry::Pose2;
use crate::geometry::polyline::{cumulative_lengths, offset_polyline, point_at_arc, point_in_polygon};
use crate::map::{Oneway, RoadMap};
use nalgebra::{Point2, Point3, Vector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Places one object at a pose beside a road (lateral point given); false when refused.
type Placer<'a> = Box<dyn FnMut(Pose2, Point2<f64>, &mut ChaCha8Rng) -> bool + 'a>;
/// Lateral offset of an agent's path as a function of the road's half width.
type LateralOffset = Box<dyn Fn(f64) -> f64>;

/// Side length of the spatial-hash cells used for segment and object lookup, metres.
const CELL_M: f64 = 16.0;

/// Tunable contents of the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct WorldConfig {
    /// Sidewalk width beyond the kerb, metres.
    pub sidewalk_width_m: f64,
    /// Kerb width, metres.
    pub kerb_width_m: f64,
    /// Lane marking width, metres.
    pub marking_width_m: f64,
    /// Dash length of dashed markings, metres.
    pub dash_m: f64,
    /// Gap between dashes, metres.
    pub dash_gap_m: f64,
    /// Mean spacing of street trees, metres (0 disables them).
    pub tree_spacing_m: f64,
    /// Mean spacing of street lamps, metres (0 disables them).
    pub pole_spacing_m: f64,
    /// Parked cars per kilometre of road side.
    pub parked_cars_per_km: f64,
    /// Moving cars per kilometre of road.
    pub moving_cars_per_km: f64,
    /// Pedestrians per kilometre of road.
    pub pedestrians_per_km: f64,
    /// Cyclists per kilometre of road.
    pub cyclists_per_km: f64,
    /// Place procedural buildings along roads when the map has no footprints.
    pub procedural_buildings: bool,
    /// Gain on each channel of the facade palette.
    pub facade_tint_rgb: [f32; 3],
    /// Factor on building heights (map footprints' and procedural ones').
    pub building_height_scale: f64,
}

impl WorldConfig {
    /// Roads, sidewalks and map buildings only: no trees, poles, parked or moving road users,
    /// no procedural buildings (layouts for tests that place their own objects).
    pub fn bare() -> Self {
        Self {
            tree_spacing_m: 0.0,
            pole_spacing_m: 0.0,
            parked_cars_per_km: 0.0,
            moving_cars_per_km: 0.0,
            pedestrians_per_km: 0.0,
            cyclists_per_km: 0.0,
            procedural_buildings: false,
            ..Self::default()
        }
    }
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            sidewalk_width_m: 2.5,
            kerb_width_m: 0.25,
            marking_width_m: 0.15,
            dash_m: 3.0,
            dash_gap_m: 6.0,
            tree_spacing_m: 14.0,
            pole_spacing_m: 32.0,
            parked_cars_per_km: 10.0,
            moving_cars_per_km: 6.0,
            pedestrians_per_km: 12.0,
            cyclists_per_km: 2.0,
            procedural_buildings: true,
            facade_tint_rgb: [1.0; 3],
            building_height_scale: 1.0,
        }
    }
}

/// One straight piece of carriageway between two consecutive way nodes.
#[derive(Debug, Clone, PartialEq)]
pub struct RoadSegment {
    /// Start point, map frame.
    pub a: Point2<f64>,
    /// End point, map frame.
    pub b: Point2<f64>,
    /// Half the carriageway width, metres.
    pub half_width_m: f64,
    /// Whether traffic runs both ways (dashed centre line).
    pub two_way: bool,
    /// Lanes on the carriageway.
    pub lanes: u32,
    /// Arc length of `a` along its way, metres (keeps dashes continuous).
    pub s0_m: f64,
    /// Index of the way in the map.
    pub way: usize,
}

impl RoadSegment {
    /// Length, metres.
    pub fn length_m(&self) -> f64 {
        (self.b - self.a).norm()
    }

    /// (distance to the centre line, signed lateral offset (left positive), along-segment
    /// parameter clamped to [0, length]) of a point.
    pub fn locate(&self, p: Point2<f64>) -> (f64, f64, f64) {
        let ab = self.b - self.a;
        let len = ab.norm().max(1e-9);
        let dir = ab / len;
        let ap = p - self.a;
        let along = ap.dot(&dir);
        let lateral = dir.x * ap.y - dir.y * ap.x;
        let t = along.clamp(0.0, len);
        let dist = (ap - dir * t).norm();
        (dist, lateral, t)
    }
}

/// A junction area, where lane markings are not painted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JunctionArea {
    /// Centre, map frame.
    pub centre: Point2<f64>,
    /// Radius, metres.
    pub radius_m: f64,
}

/// What a solid object is, for its look and for the driver.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjectKind {
    /// A building: facade with windows.
    Building,
    /// Car body.
    Car,
    /// Car cabin (glass).
    CarCabin,
    /// Tree trunk.
    Trunk,
    /// Lamp post.
    Pole,
    /// Pedestrian.
    Pedestrian,
    /// Cyclist.
    Cyclist,
}

/// A vertical prism: a footprint polygon (counter-clockwise) extruded from `z0_m` to `z1_m`.
#[derive(Debug, Clone, PartialEq)]
pub struct Prism {
    /// Footprint in the map frame, counter-clockwise, not closed.
    pub footprint: Vec<Point2<f64>>,
    /// Bottom height, metres.
    pub z0_m: f64,
    /// Top height, metres.
    pub z1_m: f64,
    /// Base colour, linear RGB.
    pub rgb: [f32; 3],
    /// What it is.
    pub kind: ObjectKind,
    /// Centre of the footprint's bounding circle.
    pub centre: Point2<f64>,
    /// Radius of the footprint's bounding circle, metres.
    pub radius_m: f64,
}

impl Prism {
    /// A prism with its bounding circle computed.
    pub fn new(footprint: Vec<Point2<f64>>, z0_m: f64, z1_m: f64, rgb: [f32; 3], kind: ObjectKind) -> Self {
        let n = footprint.len().max(1) as f64;
        let centre = Point2::from(footprint.iter().fold(Vector2::zeros(), |acc, p| acc + p.coords) / n);
        let radius_m = footprint.iter().map(|p| (p - centre).norm()).fold(0.0, f64::max);
        let footprint = if crate::map::doubled_signed_area_m2(&footprint) < 0.0 {
            footprint.into_iter().rev().collect()
        } else {
            footprint
        };
        Self { footprint, z0_m, z1_m, rgb, kind, centre, radius_m }
    }

    /// An oriented box of the given length (along the pose's heading) and width.
    pub fn oriented_box(
        pose: Pose2,
        length_m: f64,
        width_m: f64,
        z0_m: f64,
        z1_m: f64,
        rgb: [f32; 3],
        kind: ObjectKind,
    ) -> Self {
        let (hl, hw) = (length_m / 2.0, width_m / 2.0);
        let corners =
            [(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)].map(|(x, y)| pose.transform_point(Point2::new(x, y)));
        Self::new(corners.to_vec(), z0_m, z1_m, rgb, kind)
    }

    /// Whether a map point lies inside the footprint.
    pub fn contains(&self, p: Point2<f64>) -> bool {
        point_in_polygon(&self.footprint, p)
    }
}

/// A tree crown: a sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crown {
    /// Centre, map frame.
    pub centre: Point3<f64>,
    /// Radius, metres.
    pub radius_m: f64,
    /// Foliage colour, linear RGB.
    pub rgb: [f32; 3],
}

/// Kinds of moving road users.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AgentKind {
    /// A car in its lane.
    Car,
    /// A pedestrian on the sidewalk.
    Pedestrian,
    /// A cyclist at the right edge of the road.
    Cyclist,
}

/// A moving road user that follows a fixed path at constant speed, restarting at its end.
#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    /// Kind.
    pub kind: AgentKind,
    /// Path in the map frame (already offset to its lane or sidewalk).
    pub path: Vec<Point2<f64>>,
    cumulative_m: Vec<f64>,
    /// Speed, m/s.
    pub speed_mps: f64,
    /// Arc length at t = 0, metres.
    pub start_m: f64,
    /// Colour, linear RGB.
    pub rgb: [f32; 3],
}

impl Agent {
    /// An agent on `path` (at least two points).
    pub fn new(kind: AgentKind, path: Vec<Point2<f64>>, speed_mps: f64, start_m: f64, rgb: [f32; 3]) -> Self {
        let cumulative_m = cumulative_lengths(&path);
        Self { kind, path, cumulative_m, speed_mps, start_m, rgb }
    }

    /// The agent's pose at time `t_s`.
    pub fn pose_at(&self, t_s: f64) -> Pose2 {
        let total = *self.cumulative_m.last().unwrap_or(&0.0);
        if total <= 0.0 || self.path.len() < 2 {
            return Pose2::new(self.path[0].x, self.path[0].y, 0.0);
        }
        let s = (self.start_m + self.speed_mps * t_s).rem_euclid(total);
        point_at_arc(&self.path, &self.cumulative_m, s)
    }

    /// The agent's solid parts at time `t_s`.
    pub fn prisms_at(&self, t_s: f64) -> Vec<Prism> {
        let pose = self.pose_at(t_s);
        match self.kind {
            AgentKind::Car => car_prisms(pose, self.rgb),
            AgentKind::Pedestrian => {
                vec![Prism::oriented_box(pose, 0.35, 0.5, 0.0, 1.75, self.rgb, ObjectKind::Pedestrian)]
            }
            AgentKind::Cyclist => vec![Prism::oriented_box(pose, 1.7, 0.5, 0.0, 1.75, self.rgb, ObjectKind::Cyclist)],
        }
    }
}

/// Body and cabin of a car at `pose` (centre of the car).
pub fn car_prisms(pose: Pose2, rgb: [f32; 3]) -> Vec<Prism> {
    let cabin_pose =
        Pose2 { x_m: pose.x_m - 0.25 * pose.yaw_rad.cos(), y_m: pose.y_m - 0.25 * pose.yaw_rad.sin(), ..pose };
    vec![
        Prism::oriented_box(pose, 4.4, 1.8, 0.25, 0.95, rgb, ObjectKind::Car),
        Prism::oriented_box(cabin_pose, 2.3, 1.6, 0.95, 1.45, [0.08, 0.09, 0.11], ObjectKind::CarCabin),
    ]
}

/// A uniform grid of cells listing the items whose extent touches them.
#[derive(Debug, Clone, PartialEq)]
pub struct CellIndex {
    min: Point2<f64>,
    cols: usize,
    rows: usize,
    cells: Vec<Vec<u32>>,
}

impl CellIndex {
    fn new(min: Point2<f64>, max: Point2<f64>) -> Self {
        let cols = (((max.x - min.x) / CELL_M).ceil() as usize).max(1);
        let rows = (((max.y - min.y) / CELL_M).ceil() as usize).max(1);
        Self { min, cols, rows, cells: vec![Vec::new(); cols * rows] }
    }

    fn cell_range(&self, lo: Point2<f64>, hi: Point2<f64>) -> Option<(usize, usize, usize, usize)> {
        let c0 = ((lo.x - self.min.x) / CELL_M).floor();
        let r0 = ((lo.y - self.min.y) / CELL_M).floor();
        let c1 = ((hi.x - self.min.x) / CELL_M).floor();
        let r1 = ((hi.y - self.min.y) / CELL_M).floor();
        if c1 < 0.0 || r1 < 0.0 || c0 >= self.cols as f64 || r0 >= self.rows as f64 {
            return None;
        }
        let clamp = |v: f64, n: usize| (v.max(0.0) as usize).min(n - 1);
        Some((clamp(c0, self.cols), clamp(r0, self.rows), clamp(c1, self.cols), clamp(r1, self.rows)))
    }

    fn insert(&mut self, item: u32, lo: Point2<f64>, hi: Point2<f64>) {
        if let Some((c0, r0, c1, r1)) = self.cell_range(lo, hi) {
            for r in r0..=r1 {
                for c in c0..=c1 {
                    self.cells[r * self.cols + c].push(item);
                }
            }
        }
    }

    /// Items listed in the cell containing `p` (empty outside the grid).
    #[inline]
    pub fn at(&self, p: Point2<f64>) -> &[u32] {
        let c = (p.x - self.min.x) * (1.0 / CELL_M);
        let r = (p.y - self.min.y) * (1.0 / CELL_M);
        // Truncation is the floor here: negatives are rejected first.
        if c.is_nan() || r.is_nan() || c < 0.0 || r < 0.0 || c >= self.cols as f64 || r >= self.rows as f64 {
            return &[];
        }
        &self.cells[r as usize * self.cols + c as usize]
    }

    /// Items listed in any cell within `radius_m` of `p`, deduplicated, ascending.
    pub fn near(&self, p: Point2<f64>, radius_m: f64) -> Vec<u32> {
        let r = Vector2::new(radius_m, radius_m);
        let mut out = Vec::new();
        if let Some((c0, r0, c1, r1)) = self.cell_range(p - r, p + r) {
            for row in r0..=r1 {
                for c in c0..=c1 {
                    out.extend_from_slice(&self.cells[row * self.cols + c]);
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }
}

/// The whole simulated world.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// Contents configuration.
    pub config: WorldConfig,
    /// Carriageway pieces.
    pub segments: Vec<RoadSegment>,
    /// Junction areas.
    pub junctions: Vec<JunctionArea>,
    /// Static solid objects (buildings, trunks, poles, parked cars).
    pub prisms: Vec<Prism>,
    /// Tree crowns.
    pub crowns: Vec<Crown>,
    /// Moving road users.
    pub agents: Vec<Agent>,
    /// Segments whose surface (with sidewalk) reaches each cell.
    pub segment_index: CellIndex,
    /// Junction areas reaching each cell.
    pub junction_index: CellIndex,
    /// Static prisms and crowns (crown i is item prisms.len() + i) per cell.
    pub object_index: CellIndex,
    /// Number of prisms that came from map building footprints.
    pub map_buildings: usize,
    /// Map footprints left out because a drivable way runs through them (passages).
    pub passage_buildings: usize,
}

/// The surface type at a ground point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    /// Carriageway asphalt.
    Asphalt,
    /// Painted lane marking on asphalt.
    Marking,
    /// Kerb stone.
    Kerb,
    /// Paved sidewalk.
    Sidewalk,
    /// Grass verge.
    Grass,
}

impl World {
    /// Builds the world around `map`; every random choice comes from `seed`.
    pub fn build(map: &RoadMap, config: &WorldConfig, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x05ee_d0f3_012d);
        let segments = road_segments(map);
        let (min, max) = map_extent(map, &segments, 80.0);
        let margin = config.kerb_width_m + config.sidewalk_width_m + 1.0;
        let mut segment_index = CellIndex::new(min, max);
        for (i, s) in segments.iter().enumerate() {
            let r = s.half_width_m + margin;
            let lo = Point2::new(s.a.x.min(s.b.x) - r, s.a.y.min(s.b.y) - r);
            let hi = Point2::new(s.a.x.max(s.b.x) + r, s.a.y.max(s.b.y) + r);
            segment_index.insert(i as u32, lo, hi);
        }
        let junctions = junction_areas(map);
        let mut junction_index = CellIndex::new(min, max);
        for (i, j) in junctions.iter().enumerate() {
            let r = Vector2::new(j.radius_m, j.radius_m);
            junction_index.insert(i as u32, j.centre - r, j.centre + r);
        }
        let mut world = World {
            config: config.clone(),
            segments,
            junctions,
            prisms: Vec::new(),
            crowns: Vec::new(),
            agents: Vec::new(),
            segment_index,
            junction_index,
            object_index: CellIndex::new(min, max),
            map_buildings: 0,
            passage_buildings: 0,
        };
        for b in &map.buildings {
            if b.footprint_m.len() >= 3 {
                let rgb = facade_colour(&mut rng, config.facade_tint_rgb);
                // A drivable way through a footprint is a passage or a courtyard gate the
                // flat-ground world cannot arch over; leave the gap instead of a wall.
                if world.road_crosses(&b.footprint_m) {
                    world.passage_buildings += 1;
                    continue;
                }
                let height_m = b.height_m * config.building_height_scale;
                world.prisms.push(Prism::new(b.footprint_m.clone(), 0.0, height_m, rgb, ObjectKind::Building));
            }
        }
        world.map_buildings = world.prisms.len();
        if world.map_buildings == 0 && config.procedural_buildings {
            world.place_procedural_buildings(map, &mut rng);
        }
        world.place_street_furniture(map, &mut rng);
        world.place_agents(map, &mut rng);
        world.rebuild_object_index();
        world
    }

    /// Re-indexes the static objects; call after adding prisms or crowns by hand.
    pub fn rebuild_object_index(&mut self) {
        let mut index = CellIndex::new(
            self.segment_index.min,
            self.segment_index.min
                + Vector2::new(self.segment_index.cols as f64 * CELL_M, self.segment_index.rows as f64 * CELL_M),
        );
        for (i, p) in self.prisms.iter().enumerate() {
            let r = Vector2::new(p.radius_m, p.radius_m);
            index.insert(i as u32, p.centre - r, p.centre + r);
        }
        let n = self.prisms.len();
        for (i, c) in self.crowns.iter().enumerate() {
            let centre = Point2::new(c.centre.x, c.centre.y);
            let r = Vector2::new(c.radius_m, c.radius_m);
            index.insert((n + i) as u32, centre - r, centre + r);
        }
        self.object_index = index;
    }

    /// Distance from `p` to the nearest carriageway edge measured inward: positive inside a
    /// road (metres from its edge), negative outside. `None` far from any road.
    pub fn road_depth_m(&self, p: Point2<f64>) -> Option<f64> {
        self.segment_index
            .at(p)
            .iter()
            .map(|&i| {
                let s = &self.segments[i as usize];
                s.half_width_m - s.locate(p).0
            })
            .reduce(f64::max)
    }

    /// The surface type at ground point `p` (point-sampled; the renderer filters it).
    pub fn surface_at(&self, p: Point2<f64>) -> Surface {
        let sample = self.ground_sample(p, 1e-4);
        sample.dominant()
    }

    /// Coverage of each surface layer at `p` for a texel of `filter_m` metres (analytic
    /// anti-aliasing: edges blend over one texel).
    pub fn ground_sample(&self, p: Point2<f64>, filter_m: f64) -> GroundSample {
        let cfg = &self.config;
        let mut asphalt = 0.0f64;
        let mut kerb = 0.0f64;
        let mut sidewalk = 0.0f64;
        let mut marking = 0.0f64;
        let inv = 1.0 / filter_m.max(1e-6);
        let cover = |edge_distance: f64| (edge_distance * inv + 0.5).clamp(0.0, 1.0);
        // Looked up only for points on a carriageway (where markings could be).
        let mut in_junction: Option<bool> = None;
        let mw = cfg.marking_width_m.max(filter_m);
        let marking_strength = cfg.marking_width_m / mw;
        for &i in self.segment_index.at(p) {
            let s = &self.segments[i as usize];
            let (dist, lateral, t) = s.locate(p);
            asphalt = asphalt.max(cover(s.half_width_m - dist));
            kerb = kerb.max(cover(s.half_width_m + cfg.kerb_width_m - dist));
            sidewalk = sidewalk.max(cover(s.half_width_m + cfg.kerb_width_m + cfg.sidewalk_width_m - dist));
            if dist > s.half_width_m {
                continue;
            }
            let in_junction = *in_junction.get_or_insert_with(|| {
                self.junction_index.at(p).iter().any(|&j| {
                    let j = &self.junctions[j as usize];
                    (p - j.centre).norm_squared() < j.radius_m * j.radius_m
                })
            });
            if in_junction {
                continue;
            }
            let line = |offset: f64| cover(mw / 2.0 - (lateral - offset).abs()) * marking_strength;
            let edge = s.half_width_m - 0.35;
            let mut m = line(edge).max(line(-edge));
            let period = cfg.dash_m + cfg.dash_gap_m;
            let phase = (s.s0_m + t).rem_euclid(period);
            let dash = cover((cfg.dash_m - phase).min(phase));
            if s.two_way {
                m = m.max(line(0.0) * dash);
            }
            let lane_w = 2.0 * s.half_width_m / f64::from(s.lanes.max(1));
            let per_side = if s.two_way { s.lanes / 2 } else { s.lanes };
            if per_side > 1 {
                for k in 1..s.lanes {
                    let off = -s.half_width_m + lane_w * f64::from(k);
                    if s.two_way && (off.abs() < 0.5 * lane_w) {
                        continue;
                    }
                    m = m.max(line(off) * dash);
                }
            }
            marking = marking.max(m);
        }
        GroundSample {
            asphalt: asphalt as f32,
            kerb: kerb as f32,
            sidewalk: sidewalk as f32,
            marking: (marking.min(asphalt)) as f32,
        }
    }

    /// Static prisms and crowns near `p` within `radius_m`: (prism indices, crown indices).
    pub fn objects_near(&self, p: Point2<f64>, radius_m: f64) -> (Vec<usize>, Vec<usize>) {
        let n = self.prisms.len();
        let mut prisms = Vec::new();
        let mut crowns = Vec::new();
        for item in self.object_index.near(p, radius_m) {
            let item = item as usize;
            if item < n {
                if (self.prisms[item].centre - p).norm() <= radius_m + self.prisms[item].radius_m {
                    prisms.push(item);
                }
            } else {
                let c = &self.crowns[item - n];
                if (Point2::new(c.centre.x, c.centre.y) - p).norm() <= radius_m + c.radius_m {
                    crowns.push(item - n);
                }
            }
        }
        (prisms, crowns)
    }

    /// Everything solid near `p` at time `t_s`: static prisms, agents, crowns.
    pub fn scene_at(&self, p: Point2<f64>, radius_m: f64, t_s: f64) -> Scene<'_> {
        self.scene_at_keeping(p, radius_m, t_s, |_| true)
    }

    /// [`World::scene_at`] with only the moving agents whose prisms (all of one agent at
    /// once) pass `keep_agent`.
    pub fn scene_at_keeping(
        &self,
        p: Point2<f64>,
        radius_m: f64,
        t_s: f64,
        keep_agent: impl Fn(&[Prism]) -> bool,
    ) -> Scene<'_> {
        let (static_ids, crown_ids) = self.objects_near(p, radius_m);
        let mut prisms: Vec<&Prism> = static_ids.iter().map(|&i| &self.prisms[i]).collect();
        let dynamic: Vec<Prism> = self
            .agents
            .iter()
            .filter(|a| (a.pose_at(t_s).position() - p).norm() < radius_m)
            .map(|a| a.prisms_at(t_s))
            .filter(|agent| keep_agent(agent))
            .flatten()
            .collect();
        prisms.retain(|pr| pr.radius_m < 4.0 * radius_m);
        Scene { statics: prisms, dynamic, crowns: crown_ids.iter().map(|&i| self.crowns[i]).collect() }
    }

    /// Whether a road centre line runs through the polygon's interior (sampled every metre,
    /// ignoring the outermost metre so a way ending at a wall does not count).
    fn road_crosses(&self, footprint: &[Point2<f64>]) -> bool {
        let (mut lo, mut hi) = (footprint[0], footprint[0]);
        for p in footprint {
            lo = Point2::new(lo.x.min(p.x), lo.y.min(p.y));
            hi = Point2::new(hi.x.max(p.x), hi.y.max(p.y));
        }
        let centre = Point2::new((lo.x + hi.x) / 2.0, (lo.y + hi.y) / 2.0);
        let radius = (hi - lo).norm() / 2.0;
        let inside_deep = |p: Point2<f64>| {
            point_in_polygon(footprint, p)
                && [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)]
                    .iter()
                    .all(|&(dx, dy)| point_in_polygon(footprint, p + Vector2::new(dx, dy)))
        };
        self.segment_index.near(centre, radius).iter().any(|&i| {
            let s = &self.segments[i as usize];
            let steps = s.length_m().ceil().max(1.0) as usize;
            (0..=steps).any(|k| inside_deep(s.a + (s.b - s.a) * (k as f64 / steps as f64)))
        })
    }

    /// Whether a point is free for placing something: off the road surface (with margin) and
    /// outside every building.
    fn is_free(&self, p: Point2<f64>, road_margin_m: f64) -> bool {
        if let Some(depth) = self.road_depth_m(p)
            && depth > -road_margin_m
        {
            return false;
        }
        !self
            .prisms
            .iter()
            .any(|b| b.kind == ObjectKind::Building && (b.centre - p).norm() < b.radius_m + 0.5 && b.contains(p))
    }

    fn place_procedural_buildings(&mut self, map: &RoadMap, rng: &mut ChaCha8Rng) {
        let setback = self.config.kerb_width_m + self.config.sidewalk_width_m + 1.0;
        for (w, way) in map.ways.iter().enumerate() {
            let poly = way_points(map, w);
            let cumulative = cumulative_lengths(&poly);
            let total = *cumulative.last().unwrap_or(&0.0);
            let hw = way.width_m / 2.0;
            for side in [-1.0, 1.0] {
                let mut s = rng.random_range(2.0..10.0);
                while s < total - 8.0 {
                    let frontage = rng.random_range(10.0..24.0);
                    let depth = rng.random_range(9.0..18.0);
                    let mid = (s + frontage / 2.0).min(total);
                    let pose = point_at_arc(&poly, &cumulative, mid);
                    let normal = Vector2::new(-pose.yaw_rad.sin(), pose.yaw_rad.cos()) * side;
                    let gap = hw + setback + rng.random_range(0.0..3.0) + depth / 2.0;
                    let centre = pose.position() + normal * gap;
                    let candidate = Prism::oriented_box(
                        Pose2::new(centre.x, centre.y, pose.yaw_rad),
                        frontage,
                        depth,
                        0.0,
                        rng.random_range(6.0..24.0) * self.config.building_height_scale,
                        facade_colour(rng, self.config.facade_tint_rgb),
                        ObjectKind::Building,
                    );
                    let clear_of_roads = candidate
                        .footprint
                        .iter()
                        .chain(std::iter::once(&candidate.centre))
                        .all(|&c| self.road_depth_m(c).is_none_or(|d| d < -setback + 0.5))
                        && self.segment_index.near(candidate.centre, candidate.radius_m).iter().all(|&i| {
                            let seg = &self.segments[i as usize];
                            seg.locate(candidate.centre).0 > seg.half_width_m + setback + depth / 2.0 - 0.5
                        });
                    let clear_of_buildings = self
                        .prisms
                        .iter()
                        .all(|b| (b.centre - candidate.centre).norm() > b.radius_m + candidate.radius_m);
                    if clear_of_roads && clear_of_buildings {
                        self.prisms.push(candidate);
                    }
                    s += frontage + rng.random_range(2.0..9.0);
                }
            }
        }
    }

    fn place_street_furniture(&mut self, map: &RoadMap, rng: &mut ChaCha8Rng) {
        let cfg = self.config.clone();
        let building_end = self.prisms.len();
        let mut items: Vec<Prism> = Vec::new();
        let mut crowns: Vec<Crown> = Vec::new();
        for (w, way) in map.ways.iter().enumerate() {
            let poly = way_points(map, w);
            let cumulative = cumulative_lengths(&poly);
            let total = *cumulative.last().unwrap_or(&0.0);
            let hw = way.width_m / 2.0;
            for side in [-1.0, 1.0] {
                let place = |spacing: f64, offset: f64, rng: &mut ChaCha8Rng, mut make: Placer<'_>| {
                    if spacing <= 0.0 {
                        return;
                    }
                    let mut s = rng.random_range(0.0..spacing);
                    while s < total {
                        let pose = point_at_arc(&poly, &cumulative, s);
                        let normal = Vector2::new(-pose.yaw_rad.sin(), pose.yaw_rad.cos()) * side;
                        let p = pose.position() + normal * offset;
                        make(pose, p, rng);
                        s += spacing * rng.random_range(0.6..1.4);
                    }
                };
                let tree_offset = hw + cfg.kerb_width_m + cfg.sidewalk_width_m + 1.2;
                let world = &*self;
                place(
                    cfg.tree_spacing_m,
                    tree_offset,
                    rng,
                    Box::new(|_, p, rng| {
                        if !world.is_free(p, cfg.kerb_width_m + cfg.sidewalk_width_m + 0.8) || rng.random_bool(0.35) {
                            return false;
                        }
                        let trunk_h = rng.random_range(2.2..3.5);
                        let radius = rng.random_range(1.8..3.2);
                        items.push(Prism::new(
                            circle(p, 0.18, 6),
                            0.0,
                            trunk_h + 0.5,
                            [0.23, 0.16, 0.1],
                            ObjectKind::Trunk,
                        ));
                        let g = rng.random_range(0.0..1.0f32);
                        crowns.push(Crown {
                            centre: Point3::new(p.x, p.y, trunk_h + radius * 0.8),
                            radius_m: radius,
                            rgb: [0.12 + 0.08 * g, 0.3 + 0.12 * g, 0.08 + 0.04 * g],
                        });
                        true
                    }),
                );
                let pole_offset = hw + cfg.kerb_width_m + 0.5;
                place(
                    cfg.pole_spacing_m,
                    pole_offset,
                    rng,
                    Box::new(|_, p, _| {
                        if world.road_depth_m(p).is_some_and(|d| d > -cfg.kerb_width_m - 0.3) {
                            return false;
                        }
                        items.push(Prism::new(circle(p, 0.1, 6), 0.0, 7.0, [0.45, 0.46, 0.47], ObjectKind::Pole));
                        true
                    }),
                );
                if cfg.parked_cars_per_km > 0.0 {
                    let spacing = 1000.0 / cfg.parked_cars_per_km;
                    // Wide roads: cars park on the carriageway at the kerb; narrow ones: in a
                    // lay-by just beyond it.
                    let offset = if hw >= 4.5 { hw - 1.1 } else { hw + cfg.kerb_width_m + 1.1 };
                    place(
                        spacing,
                        offset,
                        rng,
                        Box::new(|pose, p, rng| {
                            let inside_other_road = world.segment_index.at(p).iter().any(|&i| {
                                let s = &world.segments[i as usize];
                                s.way != w && s.locate(p).0 < s.half_width_m + 2.5
                            });
                            let near_junction =
                                world.junctions.iter().any(|j| (p - j.centre).norm() < j.radius_m + 8.0);
                            if inside_other_road || near_junction {
                                return false;
                            }
                            let heading = if side < 0.0 { pose.yaw_rad } else { pose.yaw_rad + std::f64::consts::PI };
                            items.extend(car_prisms(Pose2::new(p.x, p.y, heading), car_colour(rng)));
                            true
                        }),
                    );
                }
            }
        }
        debug_assert_eq!(building_end, self.prisms.len());
        self.prisms.extend(items);
        self.crowns.extend(crowns);
    }

    fn place_agents(&mut self, map: &RoadMap, rng: &mut ChaCha8Rng) {
        if map.edges.is_empty() {
            return;
        }
        let km = map_road_km(map);
        let kerb = self.config.kerb_width_m;
        let walk = self.config.sidewalk_width_m / 2.0;
        let counts = [
            (AgentKind::Car, self.config.moving_cars_per_km),
            (AgentKind::Pedestrian, self.config.pedestrians_per_km),
            (AgentKind::Cyclist, self.config.cyclists_per_km),
        ];
        let directed = successors(map, true);
        let undirected = successors(map, false);
        for (kind, per_km) in counts {
            let n = (per_km * km).round() as usize;
            let graph = if kind == AgentKind::Pedestrian { &undirected } else { &directed };
            for _ in 0..n {
                let centre = random_walk(map, graph, rng, 2500.0);
                if centre.len() < 2 {
                    continue;
                }
                let widths = centre_widths(map, &centre);
                let points: Vec<Point2<f64>> = centre.iter().map(|&n| map.nodes[n]).collect();
                let (offset_of, speed, rgb): (LateralOffset, f64, [f32; 3]) = match kind {
                    AgentKind::Car => (Box::new(|hw: f64| -hw / 2.0), rng.random_range(5.0..9.0), car_colour(rng)),
                    AgentKind::Pedestrian => {
                        (Box::new(move |hw: f64| -(hw + kerb + walk)), rng.random_range(1.0..1.6), clothing_colour(rng))
                    }
                    AgentKind::Cyclist => {
                        (Box::new(|hw: f64| -(hw - 0.6)), rng.random_range(3.5..5.5), clothing_colour(rng))
                    }
                };
                let offsets: Vec<f64> = widths.iter().map(|&hw| offset_of(hw)).collect();
                let path = offset_polyline(&points, &offsets, 0.5);
                if path.len() < 2 {
                    continue;
                }
                let total = *cumulative_lengths(&path).last().unwrap_or(&0.0);
                let start = rng.random_range(0.0..total.max(1.0));
                self.agents.push(Agent::new(kind, path, speed, start, rgb));
            }
        }
    }
}

/// The solid things near a viewpoint at one instant.
#[derive(Debug, Clone)]
pub struct Scene<'a> {
    /// Static prisms (buildings, trunks, poles, parked cars).
    pub statics: Vec<&'a Prism>,
    /// Moving agents' prisms at this instant.
    pub dynamic: Vec<Prism>,
    /// Tree crowns.
    pub crowns: Vec<Crown>,
}

impl Scene<'_> {
    /// All prisms, static then dynamic.
    pub fn prisms(&self) -> impl Iterator<Item = &Prism> {
        self.statics.iter().copied().chain(self.dynamic.iter())
    }
}

/// Coverage of the ground layers at one point (each 0 … 1, painted in order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundSample {
    /// Sidewalk paving coverage.
    pub sidewalk: f32,
    /// Kerb coverage.
    pub kerb: f32,
    /// Asphalt coverage.
    pub asphalt: f32,
    /// Marking paint coverage (on asphalt).
    pub marking: f32,
}

impl GroundSample {
    /// The surface that covers the point most, in painting order.
    pub fn dominant(&self) -> Surface {
        if self.marking >= 0.5 {
            Surface::Marking
        } else if self.asphalt >= 0.5 {
            Surface::Asphalt
        } else if self.kerb >= 0.5 {
            Surface::Kerb
        } else if self.sidewalk >= 0.5 {
            Surface::Sidewalk
        } else {
            Surface::Grass
        }
    }
}

/// Node positions of a way, in order.
pub fn way_points(map: &RoadMap, way: usize) -> Vec<Point2<f64>> {
    map.ways[way].nodes.iter().map(|&n| map.nodes[n]).collect()
}

fn road_segments(map: &RoadMap) -> Vec<RoadSegment> {
    let mut out = Vec::new();
    for (w, way) in map.ways.iter().enumerate() {
        let mut s0 = 0.0;
        for pair in way.nodes.windows(2) {
            let (a, b) = (map.nodes[pair[0]], map.nodes[pair[1]]);
            let len = (b - a).norm();
            if len > 1e-6 {
                out.push(RoadSegment {
                    a,
                    b,
                    half_width_m: way.width_m / 2.0,
                    two_way: way.oneway == Oneway::No,
                    lanes: way.lanes.max(1),
                    s0_m: s0,
                    way: w,
                });
            }
            s0 += len;
        }
    }
    out
}

fn map_extent(map: &RoadMap, segments: &[RoadSegment], margin_m: f64) -> (Point2<f64>, Point2<f64>) {
    let mut min = Point2::new(f64::MAX, f64::MAX);
    let mut max = Point2::new(f64::MIN, f64::MIN);
    let points = segments
        .iter()
        .flat_map(|s| [s.a, s.b])
        .chain(map.buildings.iter().flat_map(|b| b.footprint_m.iter().copied()));
    for p in points {
        min = Point2::new(min.x.min(p.x), min.y.min(p.y));
        max = Point2::new(max.x.max(p.x), max.y.max(p.y));
    }
    if min.x > max.x {
        return (Point2::new(-margin_m, -margin_m), Point2::new(margin_m, margin_m));
    }
    (min - Vector2::new(margin_m, margin_m), max + Vector2::new(margin_m, margin_m))
}

fn junction_areas(map: &RoadMap) -> Vec<JunctionArea> {
    let mut widest = vec![0.0f64; map.nodes.len()];
    for way in &map.ways {
        for &n in &way.nodes {
            widest[n] = widest[n].max(way.width_m / 2.0);
        }
    }
    map.junctions().into_iter().map(|n| JunctionArea { centre: map.nodes[n], radius_m: widest[n] + 1.5 }).collect()
}

fn map_road_km(map: &RoadMap) -> f64 {
    map.total_road_length_m() / 1000.0
}

/// Half widths of the carriageway at each node of a node path.
fn centre_widths(map: &RoadMap, nodes: &[usize]) -> Vec<f64> {
    let mut hw = vec![3.5; nodes.len()];
    for (i, pair) in nodes.windows(2).enumerate() {
        let forward = map.out_edges[pair[0]].iter().find(|&&e| map.edges[e].to == pair[1]);
        let backward = || map.out_edges[pair[1]].iter().find(|&&e| map.edges[e].to == pair[0]);
        if let Some(&e) = forward.or_else(backward) {
            let w = map.ways[map.edges[e].way].width_m / 2.0;
            hw[i] = w;
            hw[i + 1] = w;
        }
    }
    hw
}

/// Successor lists of the road graph: along directed edges, or in both directions.
fn successors(map: &RoadMap, directed: bool) -> Vec<Vec<usize>> {
    let mut next = vec![Vec::new(); map.nodes.len()];
    for e in &map.edges {
        next[e.from].push(e.to);
        if !directed {
            next[e.to].push(e.from);
        }
    }
    for n in &mut next {
        n.sort_unstable();
        n.dedup();
    }
    next
}

/// A random walk of about `length_m` over `successors`, avoiding immediate U-turns.
fn random_walk(map: &RoadMap, successors: &[Vec<usize>], rng: &mut ChaCha8Rng, length_m: f64) -> Vec<usize> {
    let start = rng.random_range(0..map.nodes.len());
    let mut path = vec![start];
    let mut walked = 0.0;
    while walked < length_m && path.len() < 10_000 {
        let here = path[path.len() - 1];
        let prev = path.len().checked_sub(2).map(|i| path[i]);
        let options = &successors[here];
        let forward: Vec<usize> = options.iter().copied().filter(|&n| Some(n) != prev).collect();
        let pick = if forward.is_empty() { options } else { &forward };
        if pick.is_empty() {
            break;
        }
        let next = pick[rng.random_range(0..pick.len())];
        walked += (map.nodes[next] - map.nodes[here]).norm();
        path.push(next);
    }
    path
}

fn circle(c: Point2<f64>, r: f64, n: usize) -> Vec<Point2<f64>> {
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            c + Vector2::new(a.cos(), a.sin()) * r
        })
        .collect()
}

/// A colour of the facade palette, each channel scaled by `tint`.
fn facade_colour(rng: &mut ChaCha8Rng, tint: [f32; 3]) -> [f32; 3] {
    const PALETTE: [[f32; 3]; 7] = [
        [0.72, 0.66, 0.55],
        [0.62, 0.38, 0.3],
        [0.8, 0.78, 0.72],
        [0.55, 0.57, 0.6],
        [0.78, 0.7, 0.5],
        [0.45, 0.35, 0.3],
        [0.85, 0.83, 0.8],
    ];
    let base = PALETTE[rng.random_range(0..PALETTE.len())];
    let k = rng.random_range(0.85..1.1f32);
    std::array::from_fn(|i| (base[i] * tint[i] * k).min(1.0))
}

fn car_colour(rng: &mut ChaCha8Rng) -> [f32; 3] {
    const PALETTE: [[f32; 3]; 8] = [
        [0.85, 0.85, 0.87],
        [0.08, 0.08, 0.09],
        [0.5, 0.52, 0.55],
        [0.6, 0.08, 0.07],
        [0.1, 0.2, 0.5],
        [0.75, 0.75, 0.78],
        [0.2, 0.35, 0.25],
        [0.3, 0.3, 0.32],
    ];
    PALETTE[rng.random_range(0..PALETTE.len())]
}

fn clothing_colour(rng: &mut ChaCha8Rng) -> [f32; 3] {
    [rng.random_range(0.05..0.8), rng.random_range(0.05..0.7), rng.random_range(0.05..0.7)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::layout::{GridSpec, grid_layout};

    #[test]
    fn the_road_centre_is_asphalt_and_far_away_is_grass() {
        let map = grid_layout(&GridSpec::default());
        let world = World::build(&map, &WorldConfig::default(), 1);
        let seg = &world.segments[0];
        let mid = seg.a + (seg.b - seg.a) * 0.5;
        let surface = world.surface_at(mid);
        assert!(matches!(surface, Surface::Asphalt | Surface::Marking), "{surface:?}");
        let dir = (seg.b - seg.a).normalize();
        let normal = Vector2::new(-dir.y, dir.x);
        let kerb = mid + normal * (seg.half_width_m + 0.12);
        assert!(world.road_depth_m(kerb).is_some());
        assert_eq!(world.surface_at(Point2::new(1e6, 1e6)), Surface::Grass);
    }

    #[test]
    fn procedural_buildings_and_trees_stay_off_the_road() {
        let map = grid_layout(&GridSpec::default());
        let world = World::build(&map, &WorldConfig::default(), 7);
        let buildings: Vec<_> = world.prisms.iter().filter(|p| p.kind == ObjectKind::Building).collect();
        assert!(buildings.len() > 20, "only {} buildings", buildings.len());
        for b in buildings {
            for &c in &b.footprint {
                assert!(world.road_depth_m(c).is_none_or(|d| d < 0.0), "building corner on a road");
            }
        }
        assert!(!world.crowns.is_empty());
        for c in &world.crowns {
            let p = Point2::new(c.centre.x, c.centre.y);
            assert!(world.road_depth_m(p).is_none_or(|d| d < -1.0));
        }
    }

    #[test]
    fn agents_move_along_their_paths() {
        let map = grid_layout(&GridSpec::default());
        let world = World::build(&map, &WorldConfig::default(), 3);
        let car = world.agents.iter().find(|a| a.kind == AgentKind::Car).expect("a moving car");
        let (p0, p1) = (car.pose_at(0.0), car.pose_at(1.0));
        let moved = (p1.position() - p0.position()).norm();
        assert!((moved - car.speed_mps).abs() < 0.5 * car.speed_mps, "moved {moved} at {}", car.speed_mps);
    }

    #[test]
    fn building_heights_and_facade_colours_follow_the_configured_scale_and_tint() {
        let map = grid_layout(&GridSpec::default());
        let plain = World::build(&map, &WorldConfig::default(), 7);
        let config =
            WorldConfig { building_height_scale: 1.5, facade_tint_rgb: [0.5, 1.0, 1.0], ..WorldConfig::default() };
        let scaled = World::build(&map, &config, 7);
        let buildings =
            |w: &World| w.prisms.iter().filter(|p| p.kind == ObjectKind::Building).cloned().collect::<Vec<_>>();
        let (a, b) = (buildings(&plain), buildings(&scaled));
        assert!(!a.is_empty() && a.len() == b.len(), "the same buildings: {} and {}", a.len(), b.len());
        for (a, b) in a.iter().zip(&b) {
            assert_eq!(a.footprint, b.footprint);
            assert!((b.z1_m - 1.5 * a.z1_m).abs() < 1e-9, "{} m against {} m", b.z1_m, a.z1_m);
            assert!(
                (b.rgb[0] - 0.5 * a.rgb[0]).abs() < 1e-6 && b.rgb[1..] == a.rgb[1..],
                "{:?} against {:?}",
                b.rgb,
                a.rgb
            );
        }
    }

    #[test]
    fn the_same_seed_builds_the_same_world() {
        let map = grid_layout(&GridSpec::default());
        let a = World::build(&map, &WorldConfig::default(), 11);
        let b = World::build(&map, &WorldConfig::default(), 11);
        let c = World::build(&map, &WorldConfig::default(), 12);
        assert_eq!(a, b);
        assert_ne!(a.prisms, c.prisms);
    }
}
