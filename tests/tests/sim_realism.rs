//! Realism is measured, not only looked at: presets change the light, the road looks unlike
//! its surroundings, and the Helsinki world's buildings are the map's footprints.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

use deepgoal_core::geometry::{Camera, Pose2, Pose3};
use deepgoal_core::map::layout::{GridSpec, grid_layout};
use deepgoal_core::map::osm::{MapOptions, read_osm};
use deepgoal_core::sim::illumination::Preset;
use deepgoal_core::sim::render::Renderer;
use deepgoal_core::sim::world::{ObjectKind, Surface, World, WorldConfig};
use image::RgbImage;
use std::path::Path;

/// A grid world without moving agents and a pose on its first road segment, looking along it.
fn grid_world_and_pose() -> (World, Pose3) {
    let map = grid_layout(&GridSpec::default());
    let config = WorldConfig {
        moving_cars_per_km: 0.0,
        pedestrians_per_km: 0.0,
        cyclists_per_km: 0.0,
        ..WorldConfig::default()
    };
    let world = World::build(&map, &config, 3);
    let seg = world.segments.iter().max_by(|a, b| a.length_m().total_cmp(&b.length_m())).unwrap().clone();
    let dir = (seg.b - seg.a).normalize();
    let start = seg.a + dir * 5.0 + nalgebra::Vector2::new(dir.y, -dir.x) * (seg.half_width_m / 2.0);
    (world, Pose3::planar(Pose2::new(start.x, start.y, dir.y.atan2(dir.x))))
}

fn mean_rgb(img: &RgbImage, keep: impl Fn(u32, u32) -> bool) -> ([f64; 3], usize) {
    let mut sum = [0.0; 3];
    let mut n = 0;
    for (u, v, p) in img.enumerate_pixels() {
        if keep(u, v) {
            for (s, &c) in sum.iter_mut().zip(&p.0) {
                *s += f64::from(c);
            }
            n += 1;
        }
    }
    (sum.map(|s| s / n.max(1) as f64), n)
}

#[test]
fn presets_differ_in_brightness_and_colour() {
    let (world, pose) = grid_world_and_pose();
    let means: Vec<(Preset, [f64; 3])> = Preset::ALL
        .iter()
        .map(|&p| {
            let img = Renderer::new(&world, Camera::default_front()).render(&pose, 0.0, &p.illumination(), 1);
            (p, mean_rgb(&img, |_, _| true).0)
        })
        .collect();
    for (i, (pa, a)) in means.iter().enumerate() {
        for (pb, b) in &means[i + 1..] {
            let l1: f64 = (0..3).map(|k| (a[k] - b[k]).abs()).sum();
            assert!(l1 > 4.0, "{pa} and {pb} look alike: mean RGB {a:.1?} vs {b:.1?}");
        }
    }
    let luma = |c: &[f64; 3]| 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2];
    let of = |p: Preset| luma(&means.iter().find(|(q, _)| *q == p).unwrap().1);
    assert!(of(Preset::Noon) > of(Preset::Evening) + 10.0, "noon is brighter than evening");
    assert!(of(Preset::Noon) > of(Preset::Overcast), "noon is brighter than overcast");
    let warmth = |p: Preset| {
        let c = means.iter().find(|(q, _)| *q == p).unwrap().1;
        c[0] - c[2]
    };
    assert!(warmth(Preset::Evening) > warmth(Preset::Noon), "evening light is warmer than noon");
}

#[test]
fn the_road_differs_from_its_surroundings_in_colour() {
    let (world, pose) = grid_world_and_pose();
    let camera = Camera::default_front();
    let img = Renderer::new(&world, camera.clone()).render(&pose, 0.0, &Preset::Noon.illumination(), 1);
    let iso = pose.to_isometry();
    // Ground truth per pixel from the world: the surface its ray meets (near ground only,
    // where nothing stands on it in this layout's first metres).
    let surface = |u: u32, v: u32| {
        let p = camera.back_project_ground(f64::from(u) + 0.5, f64::from(v) + 0.5)?;
        if p.x > 25.0 {
            return None;
        }
        let map = iso * p;
        Some(world.surface_at(nalgebra::Point2::new(map.x, map.y)))
    };
    let (road, n_road) = mean_rgb(&img, |u, v| surface(u, v) == Some(Surface::Asphalt));
    let (off, n_off) = mean_rgb(&img, |u, v| matches!(surface(u, v), Some(Surface::Grass | Surface::Sidewalk)));
    assert!(n_road > 5000 && n_off > 1000, "{n_road} road and {n_off} off-road pixels");
    let saturation =
        |c: &[f64; 3]| c.iter().cloned().fold(f64::MIN, f64::max) - c.iter().cloned().fold(f64::MAX, f64::min);
    assert!(saturation(&road) < 12.0, "asphalt is grey: {road:.1?}");
    let l1: f64 = (0..3).map(|k| (road[k] - off[k]).abs()).sum();
    assert!(l1 > 30.0, "road {road:.1?} vs off-road {off:.1?}");
}

#[test]
fn helsinki_buildings_are_the_map_footprints() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/maps/helsinki.osm.pbf");
    let map = read_osm(&path, &MapOptions::default()).unwrap();
    assert!(map.buildings.len() >= 400, "{} building footprints in the extract", map.buildings.len());
    let world = World::build(&map, &WorldConfig::default(), 1);
    // Footprints a drivable way runs through (passages, courtyard gates) are left open.
    assert_eq!(world.map_buildings + world.passage_buildings, map.buildings.len());
    // (In Helsinki these are mostly perimeter blocks whose courtyard a service way enters.)
    assert!(world.passage_buildings * 10 < map.buildings.len(), "{} passages", world.passage_buildings);
    let buildings: Vec<_> = world.prisms.iter().filter(|p| p.kind == ObjectKind::Building).collect();
    assert_eq!(buildings.len(), world.map_buildings, "no procedural buildings where the map has some");
    // Every other footprint became a prism with exactly its outline.
    let matched = map
        .buildings
        .iter()
        .filter(|b| {
            buildings.iter().any(|p| {
                p.footprint.len() == b.footprint_m.len()
                    && p.footprint.iter().zip(&b.footprint_m).all(|(a, c)| (a - c).norm() < 1e-9)
            })
        })
        .count();
    assert_eq!(matched, world.map_buildings);
}
