//! Simulator cost per frame: one 648 × 314 camera frame plus one VLP-16 scan, rendered along a
//! drive so the ground-tile cache behaves as in `deepgoal simulate` (steady state).
//!
//! Every iteration renders the same 40 consecutive frames of one route (from frame 40 on,
//! after 40 frames of warm-up), so runs compare the same work; criterion reports frames/s.
//! Run: `cargo bench -p deepgoal-core --bench sim`.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "a benchmark or example stops at the first bad step")]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use deepgoal_core::geometry::{Camera, Laser, Pose3};
use deepgoal_core::map::layout::{GridSpec, grid_layout};
use deepgoal_core::sim::illumination::Preset;
use deepgoal_core::sim::world::World;
use deepgoal_core::sim::{FrameRenderer, Scenario, SimConfig, plan_drives, plan_trajectory};
use std::hint::black_box;

const FRAMES: usize = 40;

/// Times `render` over the measured frames with a renderer from `make`, warmed on the frames
/// before them (so its ground-tile cache is as it is along a drive).
fn along_route<R, T>(b: &mut criterion::Bencher<'_>, make: impl Fn() -> R, render: impl Fn(&mut R, usize) -> T) {
    b.iter_batched_ref(
        || {
            let mut r = make();
            for k in 0..FRAMES {
                render(&mut r, k);
            }
            r
        },
        |r| {
            for k in FRAMES..2 * FRAMES {
                black_box(render(r, k));
            }
        },
        criterion::BatchSize::LargeInput,
    )
}

fn bench_frame(c: &mut Criterion) {
    let map = grid_layout(&GridSpec::default());
    let config = SimConfig::default();
    let world = World::build(&map, &config.world, 1);
    let spec = plan_drives(&map, Scenario::Random, 1, 1, Some(2 * FRAMES), Some(Preset::Noon))
        .expect("a route on the grid")
        .remove(0);
    let trajectory = plan_trajectory(&world, &map, &config, &spec);
    let poses: Vec<Pose3> = trajectory.poses.iter().map(|p| Pose3::planar(*p)).collect();
    assert_eq!(poses.len(), 2 * FRAMES, "the bench route is long enough");
    let times = &trajectory.times_s;
    let illumination = Preset::Noon.illumination();
    let measured = FRAMES..2 * FRAMES;

    let mut group = c.benchmark_group("sim");
    group.sample_size(10).throughput(Throughput::Elements(FRAMES as u64));
    group.bench_function("frame 648x314 + VLP-16 scan", |b| {
        along_route(
            b,
            || FrameRenderer::new(&world, Camera::default_front(), Laser::vlp16()),
            |r, k| r.render(&poses[k], times[k], &illumination, k as u32),
        )
    });
    // The camera alone in bands (as rendered), and as one band: the peer of the first (its new
    // ground tiles are still made by rows on every core).
    for (name, band_rows) in [("camera frame only", None), ("camera frame only, one band", Some(usize::MAX))] {
        group.bench_function(name, |b| {
            along_route(
                b,
                || {
                    let r = deepgoal_core::sim::render::Renderer::new(&world, Camera::default_front());
                    match band_rows {
                        Some(rows) => r.with_band_rows(rows),
                        None => r,
                    }
                },
                |r, k| r.render(&poses[k], times[k], &illumination, k as u32),
            )
        });
    }
    let laser = Laser::vlp16();
    group.bench_function("laser scan only", |b| {
        b.iter(|| {
            for k in measured.clone() {
                let p = &poses[k];
                let scene = world.scene_at(nalgebra::Point2::new(p.x_m, p.y_m), 110.0, times[k]);
                black_box(deepgoal_core::sim::laser::cast_scan(&laser, &scene, p, k as u32));
            }
        })
    });
    group.finish();
}

criterion_group!(benches, bench_frame);
criterion_main!(benches);
