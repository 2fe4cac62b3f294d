//! DTW cost on route-sized inputs: a 2D random-walk route of N points and, as the poses, the
//! same route driven at a varying pace with 0.5 m noise, also N points (seed 1).
//!
//! The `squared` cases time [`dtw_squared_distance`], the quantity `dtaidistance.dtw_ndim`
//! computes, so `scripts/bench-dtw.sh` can compare the two; the `path` case times [`dtw`] with
//! its warping path. With `DEEPGOAL_DTW_BENCH_DIR` set, every case's inputs and distance are
//! written there for that script. Run: `cargo bench -p deepgoal-core --bench dtw`.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "a benchmark or example stops at the first bad step")]

use criterion::{Criterion, criterion_group, criterion_main};
use deepgoal_core::route::align::{Window, dtw, dtw_squared_distance};
use nalgebra::{Point2, Vector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::fmt::Write as _;
use std::hint::black_box;
use std::path::{Path, PathBuf};

/// Bench cases: id, points per side, band half-width (None: full matrix).
const CASES: [(&str, usize, Option<usize>); 3] =
    [("n5000_full", 5_000, None), ("n5000_w200", 5_000, Some(200)), ("n20000_w200", 20_000, Some(200))];

/// The route and the poses of one case.
fn inputs(n: usize) -> (Vec<Point2<f64>>, Vec<Point2<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let turn = Normal::new(0.0, 0.05).unwrap_or_else(|e| panic!("turn noise: {e}"));
    let mut heading_rad: f64 = 0.0;
    let mut route = vec![Point2::origin()];
    for _ in 1..n {
        heading_rad += turn.sample(&mut rng);
        let last = route[route.len() - 1];
        route.push(last + Vector2::new(heading_rad.cos(), heading_rad.sin()));
    }
    let last = (n - 1) as f64;
    let poses = (0..n)
        .map(|k| {
            // Ahead of and behind the route by up to 20 points, so the path leaves the diagonal.
            let t = (k as f64 + 20.0 * (6.0 * std::f64::consts::PI * k as f64 / last).sin()).clamp(0.0, last);
            let (j, f) = (t.floor() as usize, t.fract());
            let p = route[j] + (route[(j + 1).min(n - 1)] - route[j]) * f;
            p + Vector2::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5))
        })
        .collect();
    (route, poses)
}

fn window_of(half_width: Option<usize>) -> Window {
    half_width.map_or(Window::Full, Window::Band)
}

fn write_csv(path: &Path, points: &[Point2<f64>]) {
    let mut text = String::from("x,y\n");
    for p in points {
        let _ = writeln!(text, "{},{}", p.x, p.y);
    }
    std::fs::write(path, text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

/// Writes each case's inputs and our distance where `scripts/bench-dtw.sh` reads them.
fn export_cases(dir: &Path) {
    let mut cases = String::from("id,poses_csv,route_csv,window,distance\n");
    for (id, n, half_width) in CASES {
        let (route, poses) = inputs(n);
        let (poses_csv, route_csv) = (dir.join(format!("{id}_poses.csv")), dir.join(format!("{id}_route.csv")));
        write_csv(&poses_csv, &poses);
        write_csv(&route_csv, &route);
        let d = dtw_squared_distance(&poses, &route, window_of(half_width)).unwrap_or_else(|e| panic!("{id}: {e}"));
        let w = half_width.map_or("full".to_string(), |w| w.to_string());
        let _ = writeln!(cases, "{id},{},{},{w},{d:e}", poses_csv.display(), route_csv.display());
    }
    let path = dir.join("cases.csv");
    std::fs::write(&path, cases).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

fn bench_dtw(c: &mut Criterion) {
    if let Some(dir) = std::env::var_os("DEEPGOAL_DTW_BENCH_DIR") {
        export_cases(&PathBuf::from(dir));
    }
    let mut group = c.benchmark_group("dtw");
    group.sample_size(10);
    for (id, n, half_width) in CASES {
        let (route, poses) = inputs(n);
        group.bench_function(format!("squared_{id}"), |b| {
            b.iter(|| dtw_squared_distance(black_box(&poses), black_box(&route), window_of(half_width)))
        });
    }
    let (route, poses) = inputs(20_000);
    group.bench_function("path_n20000_w200", |b| {
        b.iter(|| dtw(black_box(&poses), black_box(&route), Window::Band(200)).map(|a| a.distance))
    });
    group.finish();
}

criterion_group!(benches, bench_dtw);
criterion_main!(benches);
