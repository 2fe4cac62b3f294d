//! Simulator cost per frame: one 648 × 314 camera frame plus one VLP-16 scan, rendered along a
//! drive so the ground-tile cache behaves as in `deepgoal simulate` (steady state).
//! Run: `cargo bench -p deepgoal-core --bench sim`.

use criterion::{Criterion, criterion_group, criterion_main};
use deepgoal_core::geometry::{Camera, Laser, Pose3};
use deepgoal_core::map::layout::{GridSpec, grid_layout};
use deepgoal_core::sim::illumination::Preset;
use deepgoal_core::sim::world::World;
use deepgoal_core::sim::{FrameRenderer, Scenario, SimConfig, plan_drives, plan_trajectory};
use std::hint::black_box;

fn bench_frame(c: &mut Criterion) {
    let map = grid_layout(&GridSpec::default());
    let config = SimConfig::default();
    let world = World::build(&map, &config.world, 1);
    let spec = plan_drives(&map, Scenario::Random, 1, 1, Some(300), Some(Preset::Noon))
        .expect("a route on the grid")
        .remove(0);
    let trajectory = plan_trajectory(&world, &map, &config, &spec);
    let poses: Vec<Pose3> = trajectory.poses.iter().map(|p| Pose3::planar(*p)).collect();
    let illumination = Preset::Noon.illumination();
    let mut renderer = FrameRenderer::new(&world, Camera::default_front(), Laser::vlp16());
    let mut i = 0usize;
    c.bench_function("sim frame 648x314 + VLP-16 scan", |b| {
        b.iter(|| {
            let k = i % poses.len();
            i += 1;
            black_box(renderer.render(&poses[k], trajectory.times_s[k], &illumination, k as u32))
        })
    });
    let mut camera_only = deepgoal_core::sim::render::Renderer::new(&world, Camera::default_front());
    c.bench_function("sim camera frame only", |b| {
        b.iter(|| {
            let k = i % poses.len();
            i += 1;
            black_box(camera_only.render(&poses[k], trajectory.times_s[k], &illumination, k as u32))
        })
    });
    let laser = Laser::vlp16();
    c.bench_function("sim laser scan only", |b| {
        b.iter(|| {
            let k = i % poses.len();
            i += 1;
            let p = &poses[k];
            let scene = world.scene_at(nalgebra::Point2::new(p.x_m, p.y_m), 110.0, trajectory.times_s[k]);
            black_box(deepgoal_core::sim::laser::cast_scan(&laser, &scene, p, k as u32))
        })
    });
}

criterion_group!(benches, bench_frame);
criterion_main!(benches);
