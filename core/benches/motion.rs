//! Motion generation per frame: a 648 × 314 intention mask (frame 90 of the demo drive, its
//! label standing in for a prediction) and that frame's laser scan (the 16 × 1800 range image
//! the drive stores) → cells → navigation score map → 23 candidate curves → command, on one
//! core.
//!
//! The pixel→cell table, the laser's ray table and the arcs are built once, outside the timed
//! loop, as in use. `obstacle_cells_points` is the same obstacle step from the scan's points
//! already in the vehicle frame (what a point-cloud scan takes), without the conversion. With
//! `DEEPGOAL_MOTION_BENCH_DIR` set, the inputs, the camera, the grid, the arcs' curvatures and
//! our cells, score map and candidate scores are written there for `scripts/bench-motion.sh`.
//! Run: `cargo bench -p deepgoal-core --bench motion`.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "a benchmark or example stops at the first bad step")]

use criterion::{Criterion, criterion_group, criterion_main};
use deepgoal_core::drive::{Drive, LaserScan};
use deepgoal_core::label::{Class, LabelConfig, label_frame};
use deepgoal_core::motion::{LaserProjector, Layout, MotionConfig, MotionPlanner, Plan, ScoreMap, obstacle_cells};
use image::GrayImage;
use std::fmt::Write as _;
use std::hint::black_box;
use std::path::{Path, PathBuf};

/// The demo frame: a straight street at 8 m/s, 186 intention and 140 obstacle cells (frame 60,
/// inside a tight right turn, has 28 and 123).
const FRAME: usize = 90;
/// The finest control resolution of the paper.
const CURVES: usize = 23;

fn inputs() -> (Drive, GrayImage, LaserScan) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/demo");
    let drive = Drive::open(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let label = label_frame(&drive, FRAME, &LabelConfig::default()).unwrap_or_else(|e| panic!("label: {e}"));
    let scan = drive.laser_scan(FRAME).unwrap_or_else(|e| panic!("laser: {e}"));
    let scan = scan.unwrap_or_else(|| panic!("frame {FRAME} of the demo drive has no laser scan"));
    (drive, label.map.mask(Class::Intention), scan)
}

fn write(path: &Path, text: String) {
    std::fs::write(path, text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

fn bits(cells: &deepgoal_core::motion::Grid<bool>) -> Vec<u8> {
    cells.to_row_major_vec().into_iter().map(u8::from).collect()
}

/// Writes what `scripts/bench_motion.py` reads: mask.pgm (binary 8-bit PGM, so the peer needs
/// no image library), ranges.u16 (the range image, little-endian, row by row), rays.csv (each
/// ray's vehicle-frame direction, as `Laser::point` uses it) and case.json.
fn export(dir: &Path, drive: &Drive, mask: &GrayImage, scan: &LaserScan, planner: &MotionPlanner, plan: &Plan) {
    let mask_path = dir.join("mask.pgm");
    let mut pgm = format!("P5\n{} {}\n255\n", mask.width(), mask.height()).into_bytes();
    pgm.extend_from_slice(mask.as_raw());
    std::fs::write(&mask_path, pgm).unwrap_or_else(|e| panic!("{}: {e}", mask_path.display()));
    let LaserScan::RangeImage { beams, bins, range_mm } = scan else {
        panic!("the demo drive's scans are range images")
    };
    let ranges: Vec<u8> = range_mm.iter().flat_map(|mm| mm.to_le_bytes()).collect();
    std::fs::write(dir.join("ranges.u16"), ranges).unwrap_or_else(|e| panic!("ranges.u16: {e}"));
    let laser = drive.laser();
    let mut csv = String::from("dx,dy,dz\n");
    for beam in 0..laser.beam_elevations_rad().len() {
        for bin in 0..laser.azimuth_bins() {
            let d = laser.beam_direction_vehicle(beam, bin);
            let _ = writeln!(csv, "{:?},{:?},{:?}", d.x, d.y, d.z);
        }
    }
    write(&dir.join("rays.csv"), csv);
    let origin = laser.vehicle_from_laser().translation.vector;
    let laser_rotation = laser.vehicle_from_laser().rotation.to_rotation_matrix();
    let lr = laser_rotation.matrix();
    let camera = drive.camera();
    let mount = camera.vehicle_from_camera();
    let rotation = mount.rotation.to_rotation_matrix();
    let r = rotation.matrix();
    let i = camera.intrinsics();
    let spec = planner.spec();
    let resolution = planner.curves().resolution();
    let case = serde_json::json!({
        "camera": {
            "fx": i.fx, "fy": i.fy, "cx": i.cx, "cy": i.cy, "width": i.width, "height": i.height,
            "vehicle_from_camera_rotation": [[r[(0, 0)], r[(0, 1)], r[(0, 2)]], [r[(1, 0)], r[(1, 1)], r[(1, 2)]], [r[(2, 0)], r[(2, 1)], r[(2, 2)]]],
            "vehicle_from_camera_translation": [mount.translation.x, mount.translation.y, mount.translation.z],
        },
        "laser": {
            "beams": beams, "bins": bins,
            "beam_elevations_rad": laser.beam_elevations_rad(), "azimuth_bins": laser.azimuth_bins(),
            "vehicle_from_laser_rotation": [[lr[(0, 0)], lr[(0, 1)], lr[(0, 2)]], [lr[(1, 0)], lr[(1, 1)], lr[(1, 2)]], [lr[(2, 0)], lr[(2, 1)], lr[(2, 2)]]],
            "vehicle_from_laser_translation": [origin.x, origin.y, origin.z],
        },
        "grid": {
            "cell_size_m": spec.cell_size_m(), "x_min_m": spec.x_min_m(), "y_min_m": spec.y_min_m(),
            "rows": spec.rows(), "cols": spec.cols(),
        },
        "config": planner.config(),
        "curvatures_per_m": (0..resolution.n()).map(|k| resolution.curvature_per_m(k)).collect::<Vec<_>>(),
        "ours": {
            "table": planner.projector().pairs().map(|(pixel, cell)| [pixel, cell]).collect::<Vec<_>>(),
            "intention": bits(&plan.intention),
            "obstacles": bits(&plan.obstacles),
            "score_map": plan.score_map.grid().to_row_major_vec(),
            "scores": plan.candidates.iter().map(|c| c.score).collect::<Vec<_>>(),
            "best_index": plan.command.index,
        },
    });
    write(&dir.join("case.json"), case.to_string());
}

fn bench_motion(c: &mut Criterion) {
    let (drive, mask, scan) = inputs();
    let config = MotionConfig { curves: CURVES, ..MotionConfig::default() };
    let planner = MotionPlanner::new(drive.camera(), config).unwrap_or_else(|e| panic!("planner: {e}"));
    let lasers = LaserProjector::new(drive.laser(), planner.spec(), planner.config());
    let plan = planner.plan_scan(&mask, Some(&scan), &lasers).unwrap_or_else(|e| panic!("plan: {e}"));
    let points = scan.points_vehicle(drive.laser());
    assert_eq!(plan, planner.plan(&mask, &points).unwrap_or_else(|e| panic!("plan: {e}")), "scan and points differ");
    if let Some(dir) = std::env::var_os("DEEPGOAL_MOTION_BENCH_DIR") {
        export(&PathBuf::from(dir), &drive, &mask, &scan, &planner, &plan);
    }
    let mut group = c.benchmark_group("motion");
    group.bench_function("plan_648x314_n23", |b| {
        b.iter(|| planner.plan_scan(black_box(&mask), Some(black_box(&scan)), &lasers))
    });
    group.bench_function("intention_cells", |b| {
        b.iter(|| planner.projector().intention_cells(black_box(&mask), Layout::RowMajor))
    });
    group.bench_function("obstacle_cells_scan", |b| {
        b.iter(|| lasers.obstacle_cells(black_box(&scan), Layout::RowMajor))
    });
    group.bench_function("obstacle_cells_points", |b| {
        b.iter(|| obstacle_cells(black_box(&points), planner.spec(), planner.config(), Layout::RowMajor))
    });
    group.bench_function("score_map", |b| {
        b.iter(|| ScoreMap::new(black_box(&plan.intention), black_box(&plan.obstacles), planner.config()))
    });
    group.bench_function("curves_n23", |b| b.iter(|| planner.curves().evaluate(black_box(&plan.score_map))));
    group.finish();
}

criterion_group!(benches, bench_motion);
criterion_main!(benches);
