//! The front camera, rendered on the CPU from the world.
//!
//! The ground is exact: every pixel below the horizon is back-projected through the same
//! pinhole model as [`Camera`] (flat ground), and its colour is sampled from cached ground
//! tiles at a level of detail that matches the pixel's footprint (tiles are rasterised with
//! analytic edge coverage, and two levels are blended: an anti-aliased ground texture).
//! Solid objects are triangles with a depth buffer and perspective-correct facades; tree
//! crowns are spheres. Fog, sky, exposure and sensor noise finish the frame.

use super::illumination::Illumination;
use super::noise::{fractal_noise, hash32, lattice, value_noise};
use super::world::{Crown, ObjectKind, Prism, Scene, World};
use crate::geometry::{Camera, Pose3};
use image::RgbImage;
use nalgebra::{Isometry3, Point2, Point3, Vector3};
use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::Arc;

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

/// One ground tile: albedo RGB and a wettability channel (asphalt/paving), all 0…255.
struct Tile {
    texels: Vec<[u8; 4]>,
}

/// Renders camera frames of one world. Keeps a ground-tile cache between frames, so render
/// consecutive frames with the same renderer.
pub struct Renderer<'w> {
    world: &'w World,
    camera: Camera,
    tiles: RefCell<HashMap<TileKey, (Arc<Tile>, u64)>>,
    frame_counter: u64,
    vignette: Vec<f32>,
    srgb_lut: Vec<u8>,
    colour: Vec<[f32; 3]>,
    depth: Vec<f32>,
}

impl<'w> Renderer<'w> {
    /// A renderer for `camera` images of `world`.
    pub fn new(world: &'w World, camera: Camera) -> Self {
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
            tiles: RefCell::new(HashMap::new()),
            frame_counter: 0,
            vignette,
            srgb_lut,
            colour: vec![[0.0; 3]; w * h],
            depth: vec![f32::INFINITY; w * h],
        }
    }

    /// The camera this renderer draws for.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// Renders the view from the vehicle at `vehicle_pose` (map←vehicle) at time `t_s`.
    /// `frame_seed` varies the sensor noise between frames.
    pub fn render(&mut self, vehicle_pose: &Pose3, t_s: f64, illumination: &Illumination, frame_seed: u32) -> RgbImage {
        self.frame_counter += 1;
        let map_from_vehicle = vehicle_pose.to_isometry();
        let map_from_camera = map_from_vehicle * self.camera.vehicle_from_camera();
        let centre = Point2::new(vehicle_pose.x_m, vehicle_pose.y_m);
        let scene = self.world.scene_at(centre, DRAW_DISTANCE_M, t_s);
        self.depth.fill(f32::INFINITY);
        self.draw_objects(&scene, &map_from_camera, illumination);
        self.shade_background(&map_from_camera, illumination);
        self.evict_tiles();
        self.finish(illumination, frame_seed)
    }

    fn draw_objects(&mut self, scene: &Scene<'_>, map_from_camera: &Isometry3<f64>, ill: &Illumination) {
        let camera_from_map = map_from_camera.inverse();
        let cam_pos = Point3::from(map_from_camera.translation.vector);
        let half_fov_tan = (self.camera.width() as f64 / 2.0) / self.camera.intrinsics().fx;
        for prism in scene.prisms() {
            let c = camera_from_map * Point3::new(prism.centre.x, prism.centre.y, (prism.z0_m + prism.z1_m) / 2.0);
            let r = prism.radius_m + (prism.z1_m - prism.z0_m) / 2.0;
            if c.z < -r || c.x.abs() > c.z * half_fov_tan + r * 1.5 {
                continue;
            }
            self.draw_prism(prism, &camera_from_map, cam_pos, ill);
        }
        for crown in &scene.crowns {
            self.draw_crown(crown, &camera_from_map, map_from_camera, ill);
        }
    }

    fn draw_prism(
        &mut self,
        prism: &Prism,
        camera_from_map: &Isometry3<f64>,
        cam_pos: Point3<f64>,
        ill: &Illumination,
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
            self.draw_polygon(&quad, camera_from_map, prism, light, true);
        }
        if prism.kind != ObjectKind::Building && cam_pos.z > prism.z1_m {
            let top: Vec<_> = prism.footprint.iter().map(|p| (Point3::new(p.x, p.y, prism.z1_m), [0.0, 0.0])).collect();
            let light = ill.irradiance([0.0, 0.0, 1.0]);
            self.draw_polygon(&top, camera_from_map, prism, light, false);
        }
    }

    /// Clips a convex polygon (map-frame vertices with facade coordinates) against the near
    /// plane, projects it and fills it.
    fn draw_polygon(
        &mut self,
        poly: &[(Point3<f64>, [f64; 2])],
        camera_from_map: &Isometry3<f64>,
        prism: &Prism,
        light: [f32; 3],
        facade: bool,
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
        let windows = facade && prism.kind == ObjectKind::Building;
        let base = [albedo[0] * light[0], albedo[1] * light[1], albedo[2] * light[2]];
        let glass = [0.05 + 0.35 * light[0] * 0.3, 0.07 + 0.35 * light[1] * 0.3, 0.1 + 0.4 * light[2] * 0.3];
        let shade = |s: f32, h: f32| -> [f32; 3] {
            if windows {
                let column = s.rem_euclid(3.2);
                let floor = h.rem_euclid(3.0);
                if h > 1.0 && (0.7..2.5).contains(&column) && (0.8..2.3).contains(&floor) {
                    return glass;
                }
                let grime = 0.9 + 0.1 * value_noise(s * 0.7, h * 0.7, 11);
                return [base[0] * grime, base[1] * grime, base[2] * grime];
            }
            base
        };
        for k in 1..verts.len() - 1 {
            self.fill_triangle(&verts[0], &verts[k], &verts[k + 1], &shade);
        }
    }

    fn fill_triangle(
        &mut self,
        a: &ScreenVertex,
        b: &ScreenVertex,
        c: &ScreenVertex,
        shade: &dyn Fn(f32, f32) -> [f32; 3],
    ) {
        let (w, h) = (self.camera.width() as i32, self.camera.height() as i32);
        let area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
        if area.abs() < 1e-6 {
            return;
        }
        let inv_area = 1.0 / area;
        let x0 = (a.x.min(b.x).min(c.x).floor() as i32).max(0);
        let x1 = (a.x.max(b.x).max(c.x).ceil() as i32).min(w - 1);
        let y0 = (a.y.min(b.y).min(c.y).floor() as i32).max(0);
        let y1 = (a.y.max(b.y).max(c.y).ceil() as i32).min(h - 1);
        for y in y0..=y1 {
            let py = y as f32 + 0.5;
            for x in x0..=x1 {
                let px = x as f32 + 0.5;
                let w0 = ((b.x - px) * (c.y - py) - (b.y - py) * (c.x - px)) * inv_area;
                let w1 = ((c.x - px) * (a.y - py) - (c.y - py) * (a.x - px)) * inv_area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let inv_z = w0 * a.inv_z + w1 * b.inv_z + w2 * c.inv_z;
                let z = 1.0 / inv_z;
                let idx = (y * w + x) as usize;
                if z >= self.depth[idx] {
                    continue;
                }
                let s = (w0 * a.s_over_z + w1 * b.s_over_z + w2 * c.s_over_z) * z;
                let hgt = (w0 * a.h_over_z + w1 * b.h_over_z + w2 * c.h_over_z) * z;
                self.depth[idx] = z;
                self.colour[idx] = shade(s, hgt);
            }
        }
    }

    fn draw_crown(
        &mut self,
        crown: &Crown,
        camera_from_map: &Isometry3<f64>,
        map_from_camera: &Isometry3<f64>,
        ill: &Illumination,
    ) {
        let c = camera_from_map * crown.centre;
        let r = crown.radius_m;
        if c.z - r < NEAR_M * 10.0 {
            return;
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
            return;
        }
        // Sun direction in the camera frame, for shading the sphere.
        let s = ill.sun_direction();
        let sun_cam =
            map_from_camera.inverse_transform_vector(&Vector3::new(f64::from(s[0]), f64::from(s[1]), f64::from(s[2])));
        let seed =
            hash32((crown.centre.x * 10.0) as i32 as u32 ^ ((crown.centre.y * 10.0) as i32 as u32).rotate_left(16));
        for y in y0..=y1 {
            for x in x0..=x1 {
                let dx = ((x as f64 + 0.5) - cu) / rx;
                let dy = ((y as f64 + 0.5) - cv) / ry;
                let rho2 = dx * dx + dy * dy;
                // A ragged outline: leaves, not a ball.
                let edge = 0.82 + 0.18 * f64::from(value_noise((dx * 5.0) as f32, (dy * 5.0) as f32, seed));
                if rho2 >= edge * edge {
                    continue;
                }
                let nz = (1.0 - rho2.min(1.0)).sqrt();
                let z = (c.z - r * nz) as f32;
                let idx = (y * w + x) as usize;
                if z >= self.depth[idx] {
                    continue;
                }
                let lambert = (dx * sun_cam.x + dy * sun_cam.y - nz * sun_cam.z).max(0.0) as f32;
                let leaf = 0.55 + 0.7 * fractal_noise((dx * 9.0) as f32, (dy * 9.0) as f32, seed);
                let sky = 0.6 + 0.4 * (-dy as f32).max(0.0);
                self.depth[idx] = z;
                self.colour[idx] =
                    [0, 1, 2].map(|k| crown.rgb[k] * leaf * (ill.ambient_rgb[k] * sky + ill.sun_rgb[k] * lambert));
            }
        }
    }

    /// Sky and ground for every pixel no object covered, then fog on everything.
    fn shade_background(&mut self, map_from_camera: &Isometry3<f64>, ill: &Illumination) {
        let intr = *self.camera.intrinsics();
        let rot = map_from_camera.rotation.to_rotation_matrix();
        let m = rot.matrix();
        // Ray direction in the map frame is affine in (u, v): d = A u + B v + D.
        let col = |j: usize| Vector3::new(m[(0, j)], m[(1, j)], m[(2, j)]);
        let a = col(0) / intr.fx;
        let b = col(1) / intr.fy;
        let d = col(2) - a * intr.cx - b * intr.cy;
        let origin = map_from_camera.translation.vector;
        let (w, h) = (self.camera.width() as usize, self.camera.height() as usize);
        let fx = intr.fx as f32;
        let cam_h = origin.z as f32;
        let sun = ill.sun_direction();
        let ground_light = ill.irradiance([0.0, 0.0, 1.0]);
        let inv_vis = 1.0 / ill.visibility_m.max(1.0);
        let mut slots: [Option<(TileKey, Arc<Tile>)>; 2] = [None, None];
        for y in 0..h {
            let v = y as f64 + 0.5;
            let row = b * v + d;
            for x in 0..w {
                let idx = y * w + x;
                let u = x as f64 + 0.5;
                let dir = a * u + row;
                let (dx, dy, dz) = (dir.x as f32, dir.y as f32, dir.z as f32);
                let len = (dx * dx + dy * dy + dz * dz).sqrt();
                let object_depth = self.depth[idx];
                if object_depth.is_finite() {
                    let dist = object_depth * len;
                    let f = (-dist * inv_vis).exp();
                    let c = &mut self.colour[idx];
                    *c = [0, 1, 2].map(|k| c[k] * f + ill.fog_rgb[k] * (1.0 - f));
                    continue;
                }
                let sky = sky_colour(ill, sun, dx / len, dy / len, dz / len);
                if dz >= -1e-4 {
                    self.colour[idx] = sky;
                    continue;
                }
                let t = -cam_h / dz;
                let gx = origin.x + f64::from(t) * dir.x;
                let gy = origin.y + f64::from(t) * dir.y;
                let dist = t * len;
                let grazing = (-dz / len).max(1e-3);
                let footprint = dist / fx / grazing.sqrt();
                let level = (footprint / BASE_TEXEL_M).max(1.0).log2().min(MAX_LEVEL as f32);
                let l0 = level.floor() as usize;
                let frac = level - l0 as f32;
                let s0 = self.sample_ground(&mut slots[0], gx, gy, l0);
                let texel = if frac > 0.01 && l0 < MAX_LEVEL {
                    let s1 = self.sample_ground(&mut slots[1], gx, gy, l0 + 1);
                    [0, 1, 2, 3].map(|k| s0[k] + (s1[k] - s0[k]) * frac)
                } else {
                    s0
                };
                let wet = ill.wetness * texel[3];
                let dim = 1.0 - 0.5 * wet;
                let reflect = 0.35 * wet * (1.0 - grazing).powi(2);
                let lit = [0, 1, 2].map(|k| texel[k] * ground_light[k] * dim + reflect * ill.sky_horizon_rgb[k]);
                let f = (-dist * inv_vis).exp();
                // Beyond the visibility the ground melts into the horizon sky, not into a line.
                let haze = [0, 1, 2].map(|k| 0.5 * (ill.fog_rgb[k] + sky[k]));
                self.colour[idx] = [0, 1, 2].map(|k| lit[k] * f + haze[k] * (1.0 - f));
            }
        }
    }

    /// Bilinear sample (albedo rgb, wettability) of the ground at level `level`.
    fn sample_ground(&self, slot: &mut Option<(TileKey, Arc<Tile>)>, gx: f64, gy: f64, level: usize) -> [f32; 4] {
        let texel_m = f64::from(BASE_TEXEL_M) * (1u32 << level) as f64;
        let tile_m = texel_m * TILE_TEXELS as f64;
        // Texel centres sit at +0.5; sample in texel units relative to the tile.
        let fx = gx / texel_m - 0.5;
        let fy = gy / texel_m - 0.5;
        let ix = fx.floor();
        let iy = fy.floor();
        let (tx, ty) = ((fx - ix) as f32, (fy - iy) as f32);
        let (ix, iy) = (ix as i64, iy as i64);
        let mut fetch = |x: i64, y: i64| -> [u8; 4] {
            let key = (x.div_euclid(TILE_TEXELS as i64) as i32, y.div_euclid(TILE_TEXELS as i64) as i32, level as u8);
            if slot.as_ref().is_none_or(|(k, _)| *k != key) {
                *slot = Some((key, self.tile(key, tile_m, texel_m)));
            }
            let (_, tile) = slot.as_ref().expect("slot filled above");
            let lx = x.rem_euclid(TILE_TEXELS as i64) as usize;
            let ly = y.rem_euclid(TILE_TEXELS as i64) as usize;
            tile.texels[ly * TILE_TEXELS + lx]
        };
        let t00 = fetch(ix, iy);
        let t10 = fetch(ix + 1, iy);
        let t01 = fetch(ix, iy + 1);
        let t11 = fetch(ix + 1, iy + 1);
        [0, 1, 2, 3].map(|k| {
            let top = f32::from(t00[k]) + (f32::from(t10[k]) - f32::from(t00[k])) * tx;
            let bottom = f32::from(t01[k]) + (f32::from(t11[k]) - f32::from(t01[k])) * tx;
            (top + (bottom - top) * ty) * (1.0 / 255.0)
        })
    }

    fn tile(&self, key: TileKey, tile_m: f64, texel_m: f64) -> Arc<Tile> {
        let mut tiles = self.tiles.borrow_mut();
        if let Some((tile, stamp)) = tiles.get_mut(&key) {
            *stamp = self.frame_counter;
            return tile.clone();
        }
        let tile = Arc::new(rasterise_tile(self.world, key, tile_m, texel_m));
        tiles.insert(key, (tile.clone(), self.frame_counter));
        tile
    }

    fn evict_tiles(&mut self) {
        let tiles = self.tiles.get_mut();
        if tiles.len() <= CACHE_TILES {
            return;
        }
        let mut stamps: Vec<u64> = tiles.values().map(|(_, s)| *s).collect();
        stamps.sort_unstable();
        let cutoff = stamps[tiles.len() - CACHE_TILES];
        tiles.retain(|_, (_, s)| *s >= cutoff);
    }

    fn finish(&self, ill: &Illumination, frame_seed: u32) -> RgbImage {
        let (w, h) = (self.camera.width(), self.camera.height());
        let mut out = RgbImage::new(w, h);
        let seed = hash32(frame_seed.wrapping_add(0x51ed));
        for (i, px) in out.pixels_mut().enumerate() {
            let c = self.colour[i];
            let g = ill.exposure * self.vignette[i];
            let noise = (hash32(i as u32 ^ seed) >> 24) as f32 * (1.0 / 255.0) - 0.5;
            px.0 = [0, 1, 2].map(|k| {
                let v = (c[k] * g + noise * 0.012).clamp(0.0, 1.0);
                self.srgb_lut[(v * 4095.0) as usize]
            });
        }
        out
    }
}

struct ScreenVertex {
    x: f32,
    y: f32,
    inv_z: f32,
    s_over_z: f32,
    h_over_z: f32,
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

/// Rasterises one ground tile: grass, sidewalk, kerb, asphalt and markings with analytic
/// coverage over the texel, plus material grain.
fn rasterise_tile(world: &World, key: TileKey, tile_m: f64, texel_m: f64) -> Tile {
    let (kx, ky, _) = key;
    let x0 = f64::from(kx) * tile_m;
    let y0 = f64::from(ky) * tile_m;
    let mut texels = Vec::with_capacity(TILE_TEXELS * TILE_TEXELS);
    let grain_scale = (1.0 / texel_m.max(0.04)) as f32;
    for j in 0..TILE_TEXELS {
        for i in 0..TILE_TEXELS {
            let p = Point2::new(x0 + (i as f64 + 0.5) * texel_m, y0 + (j as f64 + 0.5) * texel_m);
            let s = world.ground_sample(p, texel_m);
            let (px, py) = (p.x as f32, p.y as f32);
            // Fine grain fades out at coarse levels (it averages to its mean).
            let fine = (1.0 / (1.0 + texel_m as f32 * 6.0)).min(1.0);
            let grain = fine * (lattice((px * 25.0) as i32, (py * 25.0) as i32, 1) - 0.5);
            let patches = fractal_noise(px * 0.08, py * 0.08, 2);
            let grass_n = fractal_noise(px * 0.5, py * 0.5, 3);
            let grass = [0.16 + 0.1 * grass_n, 0.27 + 0.12 * grass_n + 0.1 * patches, 0.09 + 0.04 * grass_n];
            // Paving slabs 0.6 m with dark joints.
            let joint = {
                let (u, v) = ((px / 0.6).fract().abs(), (py / 0.6).fract().abs());
                let e = (0.04 * grain_scale.min(25.0)).min(1.0);
                if (u < 0.05 || v < 0.05) && e > 0.3 { 0.8 } else { 1.0 - 0.2 * (1.0 - e) * 0.1 }
            };
            let paving = [0.42 * joint, 0.41 * joint, 0.39 * joint];
            let kerb = [0.55, 0.55, 0.53];
            let tar = 0.17 + 0.05 * patches + 0.25 * grain * 0.5;
            let asphalt = [tar, tar, tar * 1.04];
            let wear = 0.8 + 0.2 * value_noise(px * 1.5, py * 1.5, 4);
            let paint = [0.78 * wear, 0.78 * wear, 0.74 * wear];
            let mix = |base: [f32; 3], top: [f32; 3], t: f32| [0, 1, 2].map(|k| base[k] + (top[k] - base[k]) * t);
            let mut c = mix(grass, paving, s.sidewalk);
            c = mix(c, kerb, s.kerb - s.asphalt.min(s.kerb));
            c = mix(c, asphalt, s.asphalt);
            c = mix(c, paint, s.marking);
            let wet = (s.asphalt + 0.5 * (s.sidewalk - s.asphalt).max(0.0)).min(1.0);
            let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
            texels.push([q(c[0]), q(c[1]), q(c[2]), q(wet)]);
        }
    }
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
}
