//! The front camera, rendered on the CPU from the world.
//!
//! The ground is exact: every pixel below the horizon is back-projected through the same
//! pinhole model as [`Camera`] (flat ground), and its colour is sampled from cached ground
//! tiles at a level of detail that matches the pixel's footprint (tiles are rasterised with
//! analytic edge coverage, and two levels are blended: an anti-aliased ground texture).
//! Solid objects are triangles with a depth buffer and perspective-correct facades; tree
//! crowns are spheres. Fog, sky, exposure and sensor noise finish the frame.

use super::illumination::Illumination;
use super::noise::{fast_exp_neg, fast_log2, floor_i32, floor_i64, fractal_noise, hash32, lattice, value_noise};
use super::world::{Crown, ObjectKind, Prism, Scene, World};
use crate::geometry::{Camera, Pose3};
use image::RgbImage;
use nalgebra::{Isometry3, Point2, Point3, Vector3};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, PoisonError};

/// Texels per tile side.
const TILE_TEXELS: usize = 256;
/// Texel size at level 0, metres.
const BASE_TEXEL_M: f32 = 0.04;
/// Coarsest level of detail.
const MAX_LEVEL: usize = 8;
/// Tiles kept in the cache.
const CACHE_TILES: usize = 96;
/// Objects farther than this are not drawn, metres.
pub const DRAW_DISTANCE_M: f64 = 160.0;
/// Near clipping distance, metres.
const NEAR_M: f64 = 0.05;

type TileKey = (i32, i32, u8);

/// The ground's colours (linear RGB) and texture scales.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundPalette {
    /// Mean asphalt albedo, before patches and grain.
    pub asphalt_tone: f32,
    /// Amplitude of the asphalt's fine grain.
    pub asphalt_grain: f32,
    /// Asphalt grain cells per metre.
    pub grain_per_m: f32,
    /// Patches (asphalt repairs, grass tufts) per metre.
    pub patch_per_m: f32,
    /// Paving slabs, before their joints.
    pub pavement_rgb: [f32; 3],
    /// Kerb stone.
    pub kerb_rgb: [f32; 3],
    /// Grass, before its noise.
    pub grass_rgb: [f32; 3],
    /// Lane marking paint, before its wear.
    pub marking_rgb: [f32; 3],
}

impl Default for GroundPalette {
    fn default() -> Self {
        Self {
            asphalt_tone: 0.17,
            asphalt_grain: 0.125,
            grain_per_m: 25.0,
            patch_per_m: 0.08,
            pavement_rgb: [0.42, 0.41, 0.39],
            kerb_rgb: [0.55, 0.55, 0.53],
            grass_rgb: [0.16, 0.27, 0.09],
            marking_rgb: [0.78, 0.78, 0.74],
        }
    }
}

/// How the camera turns light into pixel values, after the illumination's own exposure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageResponse {
    /// Gain on the illumination's exposure.
    pub exposure_gain: f32,
    /// Per-channel gain (white balance).
    pub white_balance_rgb: [f32; 3],
    /// Half-width of the uniform per-pixel sensor noise, linear intensity.
    pub noise_amplitude: f32,
}

impl Default for ImageResponse {
    fn default() -> Self {
        Self { exposure_gain: 1.0, white_balance_rgb: [1.0; 3], noise_amplitude: 0.006 }
    }
}

/// What a renderer paints beyond the world's geometry and the light: the ground's palette and
/// the camera's response.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Look {
    /// Ground colours and texture.
    pub ground: GroundPalette,
    /// Exposure, white balance and sensor noise.
    pub image: ImageResponse,
}

/// One ground tile: albedo RGB and a wettability channel (asphalt/paving), all 0…255.
struct Tile {
    texels: Vec<[u8; 4]>,
}

/// The world a renderer draws: borrowed for the span of a batch (`simulate`), or shared where
/// the renderer lives on its own (the GUI's live drive keeps one per map it drives in).
#[derive(Clone)]
pub enum WorldRef<'w> {
    /// Borrowed from the caller.
    Borrowed(&'w World),
    /// Shared ownership.
    Shared(Arc<World>),
}

impl std::ops::Deref for WorldRef<'_> {
    type Target = World;

    fn deref(&self) -> &World {
        match self {
            WorldRef::Borrowed(world) => world,
            WorldRef::Shared(world) => world,
        }
    }
}

impl<'w> From<&'w World> for WorldRef<'w> {
    fn from(world: &'w World) -> Self {
        WorldRef::Borrowed(world)
    }
}

impl From<Arc<World>> for WorldRef<'_> {
    fn from(world: Arc<World>) -> Self {
        WorldRef::Shared(world)
    }
}

/// Renders camera frames of one world. Keeps a ground-tile cache between frames, so render
/// consecutive frames with the same renderer.
pub struct Renderer<'w> {
    world: WorldRef<'w>,
    camera: Camera,
    look: Look,
    /// Shared by the bands of a frame: a tile one band makes, the others read.
    tiles: Mutex<HashMap<TileKey, (Arc<Tile>, u64)>>,
    frame_counter: u64,
    vignette: Vec<f32>,
    srgb_lut: Vec<u8>,
    colour: Vec<[f32; 3]>,
    depth: Vec<f32>,
    noise: Vec<f32>,
    band_rows: usize,
}

impl<'w> Renderer<'w> {
    /// A renderer for `camera` images of `world`.
    pub fn new(world: impl Into<WorldRef<'w>>, camera: Camera) -> Self {
        let world = world.into();
        let (w, h) = (camera.width() as usize, camera.height() as usize);
        let (cx, cy) = (w as f32 / 2.0, h as f32 / 2.0);
        let r2 = cx * cx + cy * cy;
        let vignette = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32 + 0.5 - cx, (i / w) as f32 + 0.5 - cy);
                1.0 - 0.22 * (x * x + y * y) / r2
            })
            .collect();
        let srgb_lut = (0..4096)
            .map(|i| {
                let c = i as f32 / 4095.0;
                let s = if c <= 0.003_130_8 { 12.92 * c } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 };
                (s * 255.0 + 0.5).clamp(0.0, 255.0) as u8
            })
            .collect();
        Self {
            world,
            camera,
            look: Look::default(),
            tiles: Mutex::new(HashMap::new()),
            frame_counter: 0,
            vignette,
            srgb_lut,
            colour: vec![[0.0; 3]; w * h],
            depth: vec![f32::INFINITY; w * h],
            noise: vec![0.0; w * h],
            band_rows: BAND_ROWS,
        }
    }

    /// Paints with `look` instead of the default one.
    pub fn with_look(mut self, look: Look) -> Self {
        self.look = look;
        self.tiles.get_mut().unwrap_or_else(PoisonError::into_inner).clear();
        self
    }

    /// The camera this renderer draws for.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The world it draws.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The handle to the world it draws.
    pub fn world_ref(&self) -> &WorldRef<'w> {
        &self.world
    }

    /// Renders the view from the vehicle at `vehicle_pose` (map←vehicle) at time `t_s`.
    /// `frame_seed` varies the sensor noise between frames.
    pub fn render(&mut self, vehicle_pose: &Pose3, t_s: f64, illumination: &Illumination, frame_seed: u32) -> RgbImage {
        let centre = Point2::new(vehicle_pose.x_m, vehicle_pose.y_m);
        // A handle of its own (a reference or an Arc), so the scene does not borrow `self`.
        let world = self.world.clone();
        let scene = world.scene_at(centre, DRAW_DISTANCE_M, t_s);
        self.render_scene(&scene, vehicle_pose, illumination, frame_seed)
    }

    /// Renders `scene` (objects within [`DRAW_DISTANCE_M`] of the vehicle) from `vehicle_pose`.
    pub fn render_scene(
        &mut self,
        scene: &Scene<'_>,
        vehicle_pose: &Pose3,
        illumination: &Illumination,
        frame_seed: u32,
    ) -> RgbImage {
        self.frame_counter += 1;
        let map_from_vehicle = vehicle_pose.to_isometry();
        let map_from_camera = map_from_vehicle * self.camera.vehicle_from_camera();
        let objects = self.objects(scene, &map_from_camera, illumination);
        let background = Background::new(&self.camera, &map_from_camera, illumination);
        self.fill_noise(frame_seed);
        // Bands of rows on every core: each draws every object's rows in it, then its sky and
        // ground, then encodes its pixels. A pixel's value depends on nothing of another row,
        // so the frame is the same in bands or whole.
        let w = self.camera.width() as usize;
        let (mut colour, mut depth) = (std::mem::take(&mut self.colour), std::mem::take(&mut self.depth));
        // Whole again even if an earlier frame's band panicked while they were taken.
        let pixels = w * self.camera.height() as usize;
        colour.resize(pixels, [0.0; 3]);
        depth.resize(pixels, f32::INFINITY);
        let mut bytes = vec![0u8; pixels * 3];
        let span = (self.band_rows.min(self.camera.height() as usize) * w).max(1);
        let mut bands: Vec<Band<'_>> = colour
            .chunks_mut(span)
            .zip(depth.chunks_mut(span))
            .zip(bytes.chunks_mut(span * 3))
            .zip(self.noise.chunks(span))
            .enumerate()
            .map(|(k, (((colour, depth), bytes), noise))| Band { y0: k * self.band_rows, colour, depth, bytes, noise })
            .collect();
        let this = &*self;
        crate::parallel::map_mut(&mut bands, |band| {
            band.depth.fill(f32::INFINITY);
            for triangle in &objects.triangles {
                this.fill_triangle(band, triangle);
            }
            for crown in &objects.crowns {
                this.fill_crown(band, crown);
            }
            this.shade_background(band, &background, illumination);
            this.finish(band, illumination);
        });
        drop(bands);
        (self.colour, self.depth) = (colour, depth);
        self.evict_tiles();
        let (w, h) = (self.camera.width(), self.camera.height());
        #[allow(clippy::expect_used, reason = "the buffer has the image's size")]
        RgbImage::from_raw(w, h, bytes).expect("the buffer has the image's size")
    }

    /// Renders in bands of `rows` rows (at least 1) instead of the default.
    pub fn with_band_rows(mut self, rows: usize) -> Self {
        self.band_rows = rows.max(1);
        self
    }

    /// The objects of `scene` in view, as screen triangles and crowns.
    fn objects(&self, scene: &Scene<'_>, map_from_camera: &Isometry3<f64>, ill: &Illumination) -> Objects {
        let camera_from_map = map_from_camera.inverse();
        let cam_pos = Point3::from(map_from_camera.translation.vector);
        let half_fov_tan = (self.camera.width() as f64 / 2.0) / self.camera.intrinsics().fx;
        let mut objects = Objects { triangles: Vec::new(), crowns: Vec::new() };
        for prism in scene.prisms() {
            let c = camera_from_map * Point3::new(prism.centre.x, prism.centre.y, (prism.z0_m + prism.z1_m) / 2.0);
            let r = prism.radius_m + (prism.z1_m - prism.z0_m) / 2.0;
            if c.z < -r || c.x.abs() > c.z * half_fov_tan + r * 1.5 {
                continue;
            }
            self.prism_triangles(prism, &camera_from_map, cam_pos, ill, &mut objects.triangles);
        }
        let nearest = |t: &Triangle| t.vertices.iter().map(|v| v.inv_z).fold(f32::NEG_INFINITY, f32::max);
        objects.triangles.sort_by(|p, q| nearest(q).total_cmp(&nearest(p)));
        for crown in &scene.crowns {
            objects.crowns.extend(self.crown_sprite(crown, &camera_from_map, map_from_camera, ill));
        }
        objects
    }

    fn prism_triangles(
        &self,
        prism: &Prism,
        camera_from_map: &Isometry3<f64>,
        cam_pos: Point3<f64>,
        ill: &Illumination,
        out: &mut Vec<Triangle>,
    ) {
        let n = prism.footprint.len();
        for i in 0..n {
            let a = prism.footprint[i];
            let b = prism.footprint[(i + 1) % n];
            let edge = b - a;
            let len = edge.norm();
            if len < 1e-6 {
                continue;
            }
            // Counter-clockwise footprint: the outward normal is to the right of a→b.
            let normal = Vector3::new(edge.y / len, -edge.x / len, 0.0);
            if (cam_pos.x - a.x) * normal.x + (cam_pos.y - a.y) * normal.y <= 0.0 {
                continue;
            }
            let quad = [
                (Point3::new(a.x, a.y, prism.z0_m), [0.0, prism.z0_m]),
                (Point3::new(b.x, b.y, prism.z0_m), [len, prism.z0_m]),
                (Point3::new(b.x, b.y, prism.z1_m), [len, prism.z1_m]),
                (Point3::new(a.x, a.y, prism.z1_m), [0.0, prism.z1_m]),
            ];
            let light = ill.irradiance([normal.x as f32, normal.y as f32, 0.0]);
            self.polygon_triangles(&quad, camera_from_map, prism, light, true, out);
        }
        if prism.kind != ObjectKind::Building && cam_pos.z > prism.z1_m {
            let top: Vec<_> = prism.footprint.iter().map(|p| (Point3::new(p.x, p.y, prism.z1_m), [0.0, 0.0])).collect();
            let light = ill.irradiance([0.0, 0.0, 1.0]);
            self.polygon_triangles(&top, camera_from_map, prism, light, false, out);
        }
    }

    /// Clips a convex polygon (map-frame vertices with facade coordinates) against the near
    /// plane, projects it and splits it into a fan of triangles.
    fn polygon_triangles(
        &self,
        poly: &[(Point3<f64>, [f64; 2])],
        camera_from_map: &Isometry3<f64>,
        prism: &Prism,
        light: [f32; 3],
        facade: bool,
        out: &mut Vec<Triangle>,
    ) {
        let cam: Vec<(Point3<f64>, [f64; 2])> = poly.iter().map(|(p, st)| (camera_from_map * p, *st)).collect();
        let clipped = clip_near(&cam);
        if clipped.len() < 3 {
            return;
        }
        let i = self.camera.intrinsics();
        let verts: Vec<ScreenVertex> = clipped
            .iter()
            .map(|(p, st)| ScreenVertex {
                x: (i.fx * p.x / p.z + i.cx) as f32,
                y: (i.fy * p.y / p.z + i.cy) as f32,
                inv_z: (1.0 / p.z) as f32,
                s_over_z: (st[0] / p.z) as f32,
                h_over_z: (st[1] / p.z) as f32,
            })
            .collect();
        let albedo = prism.rgb;
        let shader = Shader {
            windows: facade && prism.kind == ObjectKind::Building,
            base: [albedo[0] * light[0], albedo[1] * light[1], albedo[2] * light[2]],
            glass: [0.05 + 0.35 * light[0] * 0.3, 0.07 + 0.35 * light[1] * 0.3, 0.1 + 0.4 * light[2] * 0.3],
        };
        for k in 1..verts.len() - 1 {
            out.push(Triangle { vertices: [verts[0], verts[k], verts[k + 1]], shader });
        }
    }

    /// Fills the rows of `band` that a screen triangle covers, with perspective-correct
    /// attributes, one exact span per row (edge functions solved for the row's first and last
    /// covered pixel centre).
    fn fill_triangle(&self, band: &mut Band<'_>, triangle: &Triangle) {
        let [a, b, c] = &triangle.vertices;
        let (w, h) = (self.camera.width() as i32, self.camera.height() as i32);
        let area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
        if area.abs() < 1e-6 {
            return;
        }
        let inv = 1.0 / area;
        // Barycentric weights are affine in the pixel centre: w_k = A_k x + B_k y + C_k.
        let (a0, b0, c0) = ((b.y - c.y) * inv, (c.x - b.x) * inv, (b.x * c.y - b.y * c.x) * inv);
        let (a1, b1, c1) = ((c.y - a.y) * inv, (a.x - c.x) * inv, (c.x * a.y - c.y * a.x) * inv);
        let (a2, b2, c2) = (-a0 - a1, -b0 - b1, 1.0 - c0 - c1);
        let (band_y0, band_y1) = band.rows(w as usize);
        let y0 = (a.y.min(b.y).min(c.y).floor() as i32).max(0).max(band_y0 as i32);
        let y1 = (a.y.max(b.y).max(c.y).ceil() as i32).min(h - 1).min(band_y1 as i32 - 1);
        let (xmin, xmax) = (a.x.min(b.x).min(c.x).floor().max(0.0), a.x.max(b.x).max(c.x).ceil().min((w - 1) as f32));
        for y in y0..=y1 {
            let py = y as f32 + 0.5;
            // Range of x where every weight is ≥ 0.
            let (mut lo, mut hi) = (xmin + 0.5, xmax + 0.5);
            for (ak, rk) in [(a0, b0 * py + c0), (a1, b1 * py + c1), (a2, b2 * py + c2)] {
                if ak > 0.0 {
                    lo = lo.max(-rk / ak);
                } else if ak < 0.0 {
                    hi = hi.min(-rk / ak);
                } else if rk < 0.0 {
                    hi = f32::NEG_INFINITY;
                }
            }
            if lo > hi {
                continue;
            }
            let (x_lo, x_hi) = ((lo - 0.5).ceil() as i32, (hi - 0.5).floor() as i32);
            let row = (y as usize - band.y0) * w as usize;
            for x in x_lo.max(0)..=x_hi.min(w - 1) {
                let px = x as f32 + 0.5;
                let w0 = a0 * px + b0 * py + c0;
                let w1 = a1 * px + b1 * py + c1;
                let w2 = 1.0 - w0 - w1;
                let inv_z = w0 * a.inv_z + w1 * b.inv_z + w2 * c.inv_z;
                let z = 1.0 / inv_z;
                let idx = row + x as usize;
                if z.is_nan() || z >= band.depth[idx] {
                    continue;
                }
                let s = (w0 * a.s_over_z + w1 * b.s_over_z + w2 * c.s_over_z) * z;
                let hgt = (w0 * a.h_over_z + w1 * b.h_over_z + w2 * c.h_over_z) * z;
                band.depth[idx] = z;
                band.colour[idx] = triangle.shader.shade(s, hgt);
            }
        }
    }

    /// A crown's place on the screen and its light, if it is in view.
    fn crown_sprite(
        &self,
        crown: &Crown,
        camera_from_map: &Isometry3<f64>,
        map_from_camera: &Isometry3<f64>,
        ill: &Illumination,
    ) -> Option<CrownSprite> {
        let c = camera_from_map * crown.centre;
        let r = crown.radius_m;
        if c.z - r < NEAR_M * 10.0 {
            return None;
        }
        let i = *self.camera.intrinsics();
        let (cu, cv) = (i.fx * c.x / c.z + i.cx, i.fy * c.y / c.z + i.cy);
        let (rx, ry) = (i.fx * r / c.z, i.fy * r / c.z);
        let (w, h) = (self.camera.width() as i32, self.camera.height() as i32);
        let x0 = ((cu - rx).floor() as i32).max(0);
        let x1 = ((cu + rx).ceil() as i32).min(w - 1);
        let y0 = ((cv - ry).floor() as i32).max(0);
        let y1 = ((cv + ry).ceil() as i32).min(h - 1);
        if x0 > x1 || y0 > y1 {
            return None;
        }
        // Sun direction in the camera frame, for shading the sphere.
        let s = ill.sun_direction();
        let sun_cam =
            map_from_camera.inverse_transform_vector(&Vector3::new(f64::from(s[0]), f64::from(s[1]), f64::from(s[2])));
        let seed =
            hash32((crown.centre.x * 10.0) as i32 as u32 ^ ((crown.centre.y * 10.0) as i32 as u32).rotate_left(16));
        Some(CrownSprite {
            centre: (cu, cv, c.z),
            radius: (rx, ry, r),
            pixels: (x0, x1, y0, y1),
            sun_cam,
            seed,
            rgb: crown.rgb,
            light: (ill.ambient_rgb, ill.sun_rgb),
        })
    }

    /// Draws the rows of `band` that `crown` covers.
    fn fill_crown(&self, band: &mut Band<'_>, crown: &CrownSprite) {
        let w = self.camera.width() as i32;
        let (cu, cv, cz) = crown.centre;
        let (rx, ry, r) = crown.radius;
        let (x0, x1, y0, y1) = crown.pixels;
        let (band_y0, band_y1) = band.rows(w as usize);
        let (y0, y1) = (y0.max(band_y0 as i32), y1.min(band_y1 as i32 - 1));
        let (sun_cam, seed, (ambient, sun)) = (&crown.sun_cam, crown.seed, crown.light);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let dx = ((x as f64 + 0.5) - cu) / rx;
                let dy = ((y as f64 + 0.5) - cv) / ry;
                let rho2 = dx * dx + dy * dy;
                let idx = (y as usize - band.y0) * w as usize + x as usize;
                // Outside the outline's widest reach, or behind what is there at the crown's
                // nearest point: no need for the outline's noise.
                if rho2 >= 1.0 || (cz - r) as f32 >= band.depth[idx] {
                    continue;
                }
                // A ragged outline: leaves, not a ball.
                let edge = 0.82 + 0.18 * f64::from(value_noise((dx * 5.0) as f32, (dy * 5.0) as f32, seed));
                if rho2 >= edge * edge {
                    continue;
                }
                let nz = (1.0 - rho2.min(1.0)).sqrt();
                let z = (cz - r * nz) as f32;
                if z >= band.depth[idx] {
                    continue;
                }
                let lambert = (dx * sun_cam.x + dy * sun_cam.y - nz * sun_cam.z).max(0.0) as f32;
                let leaf = 0.55 + 0.7 * fractal_noise((dx * 9.0) as f32, (dy * 9.0) as f32, seed);
                let sky = 0.6 + 0.4 * (-dy as f32).max(0.0);
                band.depth[idx] = z;
                band.colour[idx] = [0, 1, 2].map(|k| crown.rgb[k] * leaf * (ambient[k] * sky + sun[k] * lambert));
            }
        }
    }

    /// Sky and ground for every pixel of `band` that no object covered, then fog on everything.
    ///
    /// A row at a time: first its rays, their lengths, fog factors and ground footprints for
    /// every pixel in straight loops the compiler vectorises ([`RowRays`]), then each pixel's
    /// case (object, sky or ground) and the ground's texture reads one by one. Each pixel gets
    /// the same operations in the same order as when it was worked out alone, so the same bits.
    fn shade_background(&self, band: &mut Band<'_>, bg: &Background, ill: &Illumination) {
        let w = self.camera.width() as usize;
        let (a, b, d) = (&bg.a, &bg.b, &bg.d);
        let (ax, ay, az) = (a.x as f32, a.y as f32, a.z as f32);
        let (ground_light, haze, sky) = (bg.ground_light, bg.haze, &bg.sky);
        let mut slots: [Option<(TileKey, Arc<Tile>)>; 2] = [None, None];
        let mut rays = RowRays::new(w);
        let (y_first, y_end) = band.rows(w);
        for y in y_first..y_end {
            let row = b * (y as f64 + 0.5) + d;
            // Ray components at u = 0.5, then stepped by A per pixel (f32 is ample here).
            let start = ((row.x + a.x * 0.5) as f32, (row.y + a.y * 0.5) as f32, (row.z + a.z * 0.5) as f32);
            let first = (y - y_first) * w;
            let (depth, colour) = (&band.depth[first..first + w], &mut band.colour[first..first + w]);
            rays.trace(start, (ax, ay, az), depth, bg);
            for (x, (c, &object_depth)) in colour.iter_mut().zip(depth).enumerate() {
                if object_depth.is_finite() {
                    let f = rays.object_fog[x];
                    let fog = ill.fog_rgb;
                    *c = [c[0] * f + fog[0] * (1.0 - f), c[1] * f + fog[1] * (1.0 - f), c[2] * f + fog[2] * (1.0 - f)];
                    continue;
                }
                if rays.rz[x] >= -1e-4 {
                    *c = sky.at(x, y);
                    continue;
                }
                let (gx, gy, level, grazing) = (rays.gx[x], rays.gy[x], rays.level[x], rays.grazing[x]);
                // "Brilinear": blend two levels only in the middle half between them, where
                // a seam would show; elsewhere the nearer level alone (half the texel reads).
                let l0 = level as usize;
                let frac = level - l0 as f32;
                let (l0, frac) = if frac < 0.25 {
                    (l0, 0.0)
                } else if frac > 0.75 {
                    ((l0 + 1).min(MAX_LEVEL), 0.0)
                } else {
                    (l0, (frac - 0.25) * 2.0)
                };
                let s0 = self.sample_ground(&mut slots[0], gx, gy, l0);
                let texel = if frac > 0.0 && l0 < MAX_LEVEL {
                    let s1 = self.sample_ground(&mut slots[1], gx, gy, l0 + 1);
                    let lerp = |k: usize| s0[k] + (s1[k] - s0[k]) * frac;
                    [lerp(0), lerp(1), lerp(2), lerp(3)]
                } else {
                    s0
                };
                let wet = ill.wetness * texel[3];
                let dim = 1.0 - 0.5 * wet;
                let reflect = 0.35 * wet * (1.0 - grazing) * (1.0 - grazing);
                let f = rays.ground_fog[x];
                let shade = |k: usize| {
                    let lit = texel[k] * ground_light[k] * dim + reflect * ill.sky_horizon_rgb[k];
                    lit * f + haze[k] * (1.0 - f)
                };
                *c = [shade(0), shade(1), shade(2)];
            }
        }
    }

    /// Bilinear sample (albedo rgb, wettability) of the ground at level `level`.
    #[inline]
    fn sample_ground(&self, slot: &mut Option<(TileKey, Arc<Tile>)>, gx: f64, gy: f64, level: usize) -> [f32; 4] {
        const MASK: i64 = TILE_TEXELS as i64 - 1;
        const SHIFT: u32 = TILE_TEXELS.trailing_zeros();
        let inv_texel = 1.0 / (f64::from(BASE_TEXEL_M) * f64::from(1u32 << level));
        // Texel centres sit at +0.5; sample in texel units.
        let fx = gx * inv_texel - 0.5;
        let fy = gy * inv_texel - 0.5;
        let (ix, iy) = (floor_i64(fx), floor_i64(fy));
        let (tx, ty) = ((fx - ix as f64) as f32, (fy - iy as f64) as f32);
        let (lx, ly) = ((ix & MASK) as usize, (iy & MASK) as usize);
        let [t00, t10, t01, t11] = if lx < TILE_TEXELS - 1 && ly < TILE_TEXELS - 1 {
            // All four texels in one tile: the common case.
            let tile = self.slot_tile(slot, ((ix >> SHIFT) as i32, (iy >> SHIFT) as i32, level as u8));
            let i = ly * TILE_TEXELS + lx;
            [tile.texels[i], tile.texels[i + 1], tile.texels[i + TILE_TEXELS], tile.texels[i + TILE_TEXELS + 1]]
        } else {
            [(ix, iy), (ix + 1, iy), (ix, iy + 1), (ix + 1, iy + 1)].map(|(x, y)| {
                let tile = self.slot_tile(slot, ((x >> SHIFT) as i32, (y >> SHIFT) as i32, level as u8));
                tile.texels[(y & MASK) as usize * TILE_TEXELS + (x & MASK) as usize]
            })
        };
        let (w00, w10, w01, w11) = ((1.0 - tx) * (1.0 - ty), tx * (1.0 - ty), (1.0 - tx) * ty, tx * ty);
        let blend = |k: usize| {
            (f32::from(t00[k]) * w00 + f32::from(t10[k]) * w10 + f32::from(t01[k]) * w01 + f32::from(t11[k]) * w11)
                * (1.0 / 255.0)
        };
        [blend(0), blend(1), blend(2), blend(3)]
    }

    /// The tile `key`, from the one-tile `slot` when it holds it, else from the cache.
    #[inline(always)]
    #[allow(clippy::expect_used, reason = "slot filled above")]
    fn slot_tile<'s>(&self, slot: &'s mut Option<(TileKey, Arc<Tile>)>, key: TileKey) -> &'s Tile {
        if slot.as_ref().is_none_or(|(k, _)| *k != key) {
            self.refill_slot(slot, key);
        }
        &slot.as_ref().expect("slot filled above").1
    }

    #[cold]
    #[inline(never)]
    fn refill_slot(&self, slot: &mut Option<(TileKey, Arc<Tile>)>, key: TileKey) {
        let level = usize::from(key.2);
        let texel_m = f64::from(BASE_TEXEL_M) * f64::from(1u32 << level);
        *slot = Some((key, self.tile(key, texel_m * TILE_TEXELS as f64, texel_m)));
    }

    fn tile(&self, key: TileKey, tile_m: f64, texel_m: f64) -> Arc<Tile> {
        let lock = || self.tiles.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some((tile, stamp)) = lock().get_mut(&key) {
            *stamp = self.frame_counter;
            return tile.clone();
        }
        // Made outside the lock, so other bands go on meanwhile; where two bands made the
        // same tile at once, both are the same and the first one kept serves.
        let made = Arc::new(rasterise_tile(&self.world, &self.look.ground, key, tile_m, texel_m));
        lock().entry(key).or_insert((made, self.frame_counter)).0.clone()
    }

    fn evict_tiles(&mut self) {
        let tiles = self.tiles.get_mut().unwrap_or_else(PoisonError::into_inner);
        if tiles.len() <= CACHE_TILES {
            return;
        }
        let mut stamps: Vec<u64> = tiles.values().map(|(_, s)| *s).collect();
        stamps.sort_unstable();
        let cutoff = stamps[tiles.len() - CACHE_TILES];
        tiles.retain(|_, (_, s)| *s >= cutoff);
    }

    /// Per-pixel sensor noise of the frame seeded by `frame_seed`: a xorshift stream in pixel
    /// order (a pure function of the seed), made before the bands share out the frame.
    fn fill_noise(&mut self, frame_seed: u32) {
        let mut state = hash32(frame_seed.wrapping_add(0x51ed)) | 1;
        let response = &self.look.image;
        let noise_step = 2.0 * response.noise_amplitude / 255.0;
        for v in &mut self.noise {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            *v = (state >> 24) as f32 * noise_step - response.noise_amplitude;
        }
    }

    /// Exposure, vignette, white balance, noise and sRGB: `band`'s pixels as bytes.
    #[allow(clippy::expect_used, reason = "the sRGB table has 4096 entries")]
    fn finish(&self, band: &mut Band<'_>, ill: &Illumination) {
        let lut: &[u8; 4096] = self.srgb_lut.as_slice().try_into().expect("the sRGB table has 4096 entries");
        let response = &self.look.image;
        let exposure = ill.exposure * response.exposure_gain;
        let balance = response.white_balance_rgb;
        let start = band.y0 * self.camera.width() as usize;
        let vignette = &self.vignette[start..start + band.colour.len()];
        for (((px, c), vignette), noise) in
            band.bytes.chunks_exact_mut(3).zip(&*band.colour).zip(vignette).zip(band.noise)
        {
            let g = exposure * vignette;
            let encode = |k: usize| lut[((c[k] * balance[k] * g + noise).clamp(0.0, 1.0) * 4095.0) as usize & 4095];
            px[0] = encode(0);
            px[1] = encode(1);
            px[2] = encode(2);
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct ScreenVertex {
    x: f32,
    y: f32,
    inv_z: f32,
    s_over_z: f32,
    h_over_z: f32,
}

/// Rows per band of a frame that the cores share out.
const BAND_ROWS: usize = 16;

/// Rows `y0..` of the frame's buffers, as one core draws them.
struct Band<'a> {
    y0: usize,
    colour: &'a mut [[f32; 3]],
    depth: &'a mut [f32],
    bytes: &'a mut [u8],
    noise: &'a [f32],
}

impl Band<'_> {
    /// Its first row and the row after its last, for rows `width` pixels wide.
    fn rows(&self, width: usize) -> (usize, usize) {
        (self.y0, self.y0 + self.depth.len() / width)
    }
}

/// A frame's objects in view: screen triangles (buildings, cars, poles) and tree crowns.
struct Objects {
    triangles: Vec<Triangle>,
    crowns: Vec<CrownSprite>,
}

/// A screen triangle and how its pixels are shaded.
struct Triangle {
    vertices: [ScreenVertex; 3],
    shader: Shader,
}

/// The colour of a lit surface: plain, or a facade with windows.
#[derive(Debug, Clone, Copy)]
struct Shader {
    windows: bool,
    base: [f32; 3],
    glass: [f32; 3],
}

impl Shader {
    /// The colour at facade coordinates (`s` metres along, `h` metres up).
    #[inline]
    fn shade(&self, s: f32, h: f32) -> [f32; 3] {
        let (base, glass) = (self.base, self.glass);
        if self.windows {
            // Bays 3.2 m wide, storeys 3 m high; each panel and window varies a little.
            let (bay, storey) = (floor_i32(s * (1.0 / 3.2)), floor_i32(h * (1.0 / 3.0)));
            let (column, floor) = (s - bay as f32 * 3.2, h - storey as f32 * 3.0);
            let cell = lattice(bay, storey, 11);
            if h > 1.0 && (0.7..2.5).contains(&column) && (0.8..2.3).contains(&floor) {
                let g = 0.75 + 0.5 * cell;
                return [glass[0] * g, glass[1] * g, glass[2] * g];
            }
            let grime = 0.9 + 0.1 * cell;
            return [base[0] * grime, base[1] * grime, base[2] * grime];
        }
        base
    }
}

/// A tree crown on the screen: its centre (u, v, camera depth), radii (pixels across and down,
/// metres), the pixels it may cover (x0, x1, y0, y1), the sun in the camera frame, its noise
/// seed, colour and light (ambient, sun).
struct CrownSprite {
    centre: (f64, f64, f64),
    radius: (f64, f64, f64),
    pixels: (i32, i32, i32, i32),
    sun_cam: Vector3<f64>,
    seed: u32,
    rgb: [f32; 3],
    light: ([f32; 3], [f32; 3]),
}

/// One row of rays of the background pass, each pixel's value in a column of its own so the
/// loops over them vectorise: the ray, its length, the fog factor at the object depth, and where
/// the ray meets the ground (the point, the grazing cosine, the texture level, the fog factor).
/// Sky pixels get ground values too; they are not read.
struct RowRays {
    rx: Vec<f32>,
    ry: Vec<f32>,
    rz: Vec<f32>,
    object_fog: Vec<f32>,
    gx: Vec<f64>,
    gy: Vec<f64>,
    grazing: Vec<f32>,
    level: Vec<f32>,
    ground_fog: Vec<f32>,
}

impl RowRays {
    fn new(w: usize) -> Self {
        let column = || vec![0.0f32; w];
        Self {
            rx: column(),
            ry: column(),
            rz: column(),
            object_fog: column(),
            gx: vec![0.0; w],
            gy: vec![0.0; w],
            grazing: column(),
            level: column(),
            ground_fog: column(),
        }
    }

    /// The row's rays from `start`, stepped by `step` per pixel, with `depth` the objects'
    /// depths along it.
    fn trace(&mut self, start: (f32, f32, f32), step: (f32, f32, f32), depth: &[f32], bg: &Background) {
        let (mut dx, mut dy, mut dz) = start;
        for ((rx, ry), rz) in self.rx.iter_mut().zip(&mut self.ry).zip(&mut self.rz) {
            (*rx, *ry, *rz) = (dx, dy, dz);
            dx += step.0;
            dy += step.1;
            dz += step.2;
        }
        let (inv_fx, cam_h, inv_vis, origin) = (bg.inv_fx, bg.origin.z as f32, bg.inv_vis, bg.origin);
        let rays = self.rx.iter().zip(&self.ry).zip(&self.rz).map(|((&x, &y), &z)| (x, y, z));
        let ground = self.gx.iter_mut().zip(&mut self.gy).zip(&mut self.grazing).zip(&mut self.level);
        for (((((rx, ry, rz), &object_depth), object_fog), ground_fog), (((gx, gy), grazing), level)) in
            rays.zip(depth).zip(&mut self.object_fog).zip(&mut self.ground_fog).zip(ground)
        {
            let len = (rx * rx + ry * ry + rz * rz).sqrt();
            *object_fog = fast_exp_neg(-object_depth * len * inv_vis);
            let t = -cam_h / rz;
            *gx = origin.x + f64::from(t * rx);
            *gy = origin.y + f64::from(t * ry);
            let dist = t * len;
            *grazing = (-rz / len).max(1e-3);
            let footprint = dist * inv_fx / grazing.sqrt();
            *level = fast_log2((footprint * (1.0 / BASE_TEXEL_M)).max(1.0)).min(MAX_LEVEL as f32);
            *ground_fog = fast_exp_neg(-dist * inv_vis);
        }
    }
}

/// What the sky and ground of a frame share: the ray of each pixel, affine in (u, v) as
/// d = A u + B v + D (map frame), the camera's position, the light and haze, the sky grid.
struct Background {
    a: Vector3<f64>,
    b: Vector3<f64>,
    d: Vector3<f64>,
    origin: Vector3<f64>,
    inv_fx: f32,
    inv_vis: f32,
    ground_light: [f32; 3],
    haze: [f32; 3],
    sky: SkyGrid,
}

impl Background {
    fn new(camera: &Camera, map_from_camera: &Isometry3<f64>, ill: &Illumination) -> Self {
        let intr = *camera.intrinsics();
        let rot = map_from_camera.rotation.to_rotation_matrix();
        let m = rot.matrix();
        let col = |j: usize| Vector3::new(m[(0, j)], m[(1, j)], m[(2, j)]);
        let a = col(0) / intr.fx;
        let b = col(1) / intr.fy;
        let d = col(2) - a * intr.cx - b * intr.cy;
        let (w, h) = (camera.width() as usize, camera.height() as usize);
        Self {
            sky: SkyGrid::new(ill, &a, &b, &d, w, h),
            a,
            b,
            d,
            origin: map_from_camera.translation.vector,
            inv_fx: 1.0 / intr.fx as f32,
            inv_vis: 1.0 / ill.visibility_m.max(1.0),
            ground_light: ill.irradiance([0.0, 0.0, 1.0]),
            // Beyond the visibility the ground melts into the horizon sky, not into a line.
            haze: [0, 1, 2].map(|k| 0.5 * (ill.fog_rgb[k] + ill.sky_horizon_rgb[k])),
        }
    }
}

/// Sutherland–Hodgman clip of a camera-frame polygon against z ≥ NEAR_M.
fn clip_near(poly: &[(Point3<f64>, [f64; 2])]) -> Vec<(Point3<f64>, [f64; 2])> {
    let mut out = Vec::with_capacity(poly.len() + 2);
    let n = poly.len();
    for i in 0..n {
        let (p, ps) = poly[i];
        let (q, qs) = poly[(i + 1) % n];
        let p_in = p.z >= NEAR_M;
        let q_in = q.z >= NEAR_M;
        if p_in {
            out.push((p, ps));
        }
        if p_in != q_in {
            let t = (NEAR_M - p.z) / (q.z - p.z);
            out.push((p + (q - p) * t, [ps[0] + (qs[0] - ps[0]) * t, ps[1] + (qs[1] - ps[1]) * t]));
        }
    }
    out
}

/// The sky colour on a coarse grid of pixels (every `SKY_STEP`), bilinearly interpolated:
/// the sky is smooth, and its clouds are the costliest thing per pixel.
struct SkyGrid {
    step: usize,
    cols: usize,
    values: Vec<[f32; 3]>,
}

/// Pixels between sky samples.
const SKY_STEP: usize = 8;

impl SkyGrid {
    fn new(ill: &Illumination, a: &Vector3<f64>, b: &Vector3<f64>, d: &Vector3<f64>, w: usize, h: usize) -> Self {
        let sun = ill.sun_direction();
        let cols = w / SKY_STEP + 2;
        let rows = h / SKY_STEP + 2;
        let mut values = Vec::with_capacity(cols * rows);
        for j in 0..rows {
            for i in 0..cols {
                let dir = a * ((i * SKY_STEP) as f64 + 0.5) + b * ((j * SKY_STEP) as f64 + 0.5) + d;
                let dir = dir.normalize();
                values.push(sky_colour(ill, sun, dir.x as f32, dir.y as f32, dir.z as f32));
            }
        }
        Self { step: SKY_STEP, cols, values }
    }

    #[inline]
    fn at(&self, x: usize, y: usize) -> [f32; 3] {
        let (i, j) = (x / self.step, y / self.step);
        let inv = 1.0 / self.step as f32;
        let (tx, ty) = ((x % self.step) as f32 * inv, (y % self.step) as f32 * inv);
        let k = j * self.cols + i;
        let (c00, c10, c01, c11) =
            (self.values[k], self.values[k + 1], self.values[k + self.cols], self.values[k + self.cols + 1]);
        [0, 1, 2].map(|c| {
            let top = c00[c] + (c10[c] - c00[c]) * tx;
            let bottom = c01[c] + (c11[c] - c01[c]) * tx;
            top + (bottom - top) * ty
        })
    }
}

fn sky_colour(ill: &Illumination, sun: [f32; 3], dx: f32, dy: f32, dz: f32) -> [f32; 3] {
    let up = dz.max(0.0).sqrt();
    let mut c = [0, 1, 2].map(|k| ill.sky_horizon_rgb[k] + (ill.sky_zenith_rgb[k] - ill.sky_horizon_rgb[k]) * up);
    let cos_sun = (dx * sun[0] + dy * sun[1] + dz * sun[2]).max(0.0);
    let glow = cos_sun.powi(16) * 0.35 + cos_sun.powi(400) * 2.0;
    for (ck, sun_k) in c.iter_mut().zip(ill.sun_rgb) {
        *ck += sun_k * glow;
    }
    if ill.clouds > 0.0 && dz > 0.01 {
        // Clouds on a plane high above, so they shrink towards the horizon.
        let (px, py) = (dx / dz * 0.6, dy / dz * 0.6);
        let n = fractal_noise(px, py, 77);
        let cover = ((n - (1.0 - ill.clouds)) * 3.0).clamp(0.0, 1.0) * (dz * 8.0).min(1.0);
        let white = 0.85 + 0.15 * ill.sun_rgb[0].min(1.0);
        for v in &mut c {
            *v += (white - *v) * cover;
        }
    }
    c
}

/// Rasterises one ground tile: grass, sidewalk, kerb, asphalt and markings in the colours of
/// `palette` with analytic coverage over the texel, plus material grain. Layers a texel does
/// not show are skipped.
fn rasterise_tile(world: &World, palette: &GroundPalette, key: TileKey, tile_m: f64, texel_m: f64) -> Tile {
    let (kx, ky, _) = key;
    let x0 = f64::from(kx) * tile_m;
    let y0 = f64::from(ky) * tile_m;
    let mut texels = vec![[0u8; 4]; TILE_TEXELS * TILE_TEXELS];
    let grain_scale = (1.0 / texel_m.max(0.04)) as f32;
    // Fine grain fades out at coarse levels (it averages to its mean).
    let fine = (1.0 / (1.0 + texel_m as f32 * 6.0)).min(1.0);
    let joint_edge = (0.04 * grain_scale.min(25.0)).min(1.0);
    let mix = |base: [f32; 3], top: [f32; 3], t: f32| {
        [base[0] + (top[0] - base[0]) * t, base[1] + (top[1] - base[1]) * t, base[2] + (top[2] - base[2]) * t]
    };
    let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
    // Rows of texels on every core: a band that needs a new tile does not make it alone.
    let mut rows: Vec<(usize, &mut [[u8; 4]])> = texels.chunks_mut(TILE_TEXELS).enumerate().collect();
    crate::parallel::map_mut(&mut rows, |(j, row)| {
        let j = *j;
        for (i, texel) in row.iter_mut().enumerate() {
            let p = Point2::new(x0 + (i as f64 + 0.5) * texel_m, y0 + (j as f64 + 0.5) * texel_m);
            let s = world.ground_sample(p, texel_m);
            let (px, py) = (p.x as f32, p.y as f32);
            let patches = fractal_noise(px * palette.patch_per_m, py * palette.patch_per_m, 2);
            let mut c = if s.sidewalk < 1.0 {
                let grass_n = fractal_noise(px * 0.5, py * 0.5, 3);
                let g = palette.grass_rgb;
                [g[0] + 0.1 * grass_n, g[1] + 0.12 * grass_n + 0.1 * patches, g[2] + 0.04 * grass_n]
            } else {
                [0.0; 3]
            };
            if s.sidewalk > 0.0 {
                // Paving slabs 0.6 m with dark joints.
                let (u, v) = (px / 0.6, py / 0.6);
                let (u, v) = ((u - u as i32 as f32).abs(), (v - v as i32 as f32).abs());
                let joint =
                    if (u < 0.05 || v < 0.05) && joint_edge > 0.3 { 0.8 } else { 1.0 - 0.02 * (1.0 - joint_edge) };
                c = mix(c, palette.pavement_rgb.map(|k| k * joint), s.sidewalk);
            }
            c = mix(c, palette.kerb_rgb, s.kerb - s.asphalt.min(s.kerb));
            if s.asphalt > 0.0 {
                let cell = |v: f32| (v * palette.grain_per_m) as i32;
                let grain = fine * (lattice(cell(px), cell(py), 1) - 0.5);
                let tar = palette.asphalt_tone + 0.05 * patches + palette.asphalt_grain * grain;
                c = mix(c, [tar, tar, tar * 1.04], s.asphalt);
            }
            if s.marking > 0.0 {
                let wear = 0.8 + 0.2 * value_noise(px * 1.5, py * 1.5, 4);
                c = mix(c, palette.marking_rgb.map(|k| k * wear), s.marking);
            }
            let wet = (s.asphalt + 0.5 * (s.sidewalk - s.asphalt).max(0.0)).min(1.0);
            *texel = [q(c[0]), q(c[1]), q(c[2]), q(wet)];
        }
    });
    Tile { texels }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::layout::{GridSpec, grid_layout};
    use crate::sim::world::WorldConfig;

    #[test]
    fn near_clipping_keeps_the_visible_part() {
        let poly = [
            (Point3::new(0.0, 0.0, -1.0), [0.0, 0.0]),
            (Point3::new(1.0, 0.0, 1.0), [1.0, 0.0]),
            (Point3::new(0.0, 1.0, 1.0), [0.0, 1.0]),
        ];
        let out = clip_near(&poly);
        assert_eq!(out.len(), 4);
        assert!(out.iter().all(|(p, _)| p.z >= NEAR_M - 1e-12));
    }

    #[test]
    fn rendering_is_deterministic_and_fills_sky_and_ground() {
        let map = grid_layout(&GridSpec::default());
        let world = World::build(&map, &WorldConfig { moving_cars_per_km: 0.0, ..WorldConfig::default() }, 5);
        let seg = &world.segments[0];
        let heading = (seg.b - seg.a).y.atan2((seg.b - seg.a).x);
        let pose = Pose3::planar(crate::geometry::Pose2::new(seg.a.x, seg.a.y, heading));
        let ill = super::super::illumination::Preset::Noon.illumination();
        let mut r1 = Renderer::new(&world, Camera::default_front());
        let a = r1.render(&pose, 0.0, &ill, 1);
        let b = Renderer::new(&world, Camera::default_front()).render(&pose, 0.0, &ill, 1);
        assert_eq!(a, b);
        let top = a.get_pixel(324, 5).0;
        let bottom = a.get_pixel(324, 310).0;
        assert!(top[2] > top[0], "sky is bluish: {top:?}");
        assert_ne!(top, bottom);
    }

    #[test]
    fn a_frame_in_bands_is_the_frame_whole() {
        let map = grid_layout(&GridSpec::default());
        let world = World::build(&map, &WorldConfig::default(), 5);
        let seg = &world.segments[3];
        let heading = (seg.b - seg.a).y.atan2((seg.b - seg.a).x);
        let ill = super::super::illumination::Preset::Evening.illumination();
        let frames = |rows: usize| {
            let mut r = Renderer::new(&world, Camera::default_front()).with_band_rows(rows);
            // Along the segment, so later frames read tiles the earlier ones made.
            (0..3)
                .map(|k| {
                    let p = seg.a + (seg.b - seg.a) * (0.2 * k as f64);
                    let pose = Pose3::planar(crate::geometry::Pose2::new(p.x, p.y, heading));
                    r.render(&pose, k as f64, &ill, k)
                })
                .collect::<Vec<_>>()
        };
        let whole = frames(usize::MAX);
        assert!(whole[0].pixels().any(|p| p.0 != whole[0].get_pixel(0, 0).0), "a frame with something in it");
        for rows in [1, 7, BAND_ROWS] {
            assert!(frames(rows) == whole, "bands of {rows} rows paint another frame");
        }
    }

    #[test]
    fn the_look_paints_the_ground_and_sets_the_images_response() {
        let map = grid_layout(&GridSpec::default());
        let world = World::build(&map, &WorldConfig::bare(), 5);
        let seg = &world.segments[0];
        let heading = (seg.b - seg.a).y.atan2((seg.b - seg.a).x);
        let pose = Pose3::planar(crate::geometry::Pose2::new(seg.a.x, seg.a.y, heading));
        let ill = super::super::illumination::Preset::Overcast.illumination();
        let render =
            |look: Look| Renderer::new(&world, Camera::default_front()).with_look(look).render(&pose, 0.0, &ill, 1);
        let plain = render(Look::default());
        assert_eq!(plain, Renderer::new(&world, Camera::default_front()).render(&pose, 0.0, &ill, 1));
        let dark_road =
            Look { ground: GroundPalette { asphalt_tone: 0.1, ..GroundPalette::default() }, ..Look::default() };
        let (dark, before) = (render(dark_road).get_pixel(324, 300).0, plain.get_pixel(324, 300).0);
        assert!(dark[1] + 10 < before[1], "darker asphalt: {dark:?} against {before:?}");
        let warm =
            ImageResponse { white_balance_rgb: [1.2, 1.0, 0.8], noise_amplitude: 0.0, ..ImageResponse::default() };
        let [r, g, b] = render(Look { image: warm, ..Look::default() }).get_pixel(324, 5).0.map(i32::from);
        let [r0, g0, b0] = plain.get_pixel(324, 5).0.map(i32::from);
        assert!(r > r0 && b < b0 && (g - g0).abs() <= 2, "warmer sky: {:?} against {:?}", (r, g, b), (r0, g0, b0));
    }
}
