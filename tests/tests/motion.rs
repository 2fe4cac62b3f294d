//! Motion generation end to end: intention masks drawn through the camera give the curve a
//! driver would take, obstacles push it away, and on the demo drive (labels standing in for
//! predictions) the command matches the demonstrated curvature, also when vision lags.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

use deepgoal_core::drive::Drive;
use deepgoal_core::geometry::{Camera, Pose2, forward_camera_rotation};
use deepgoal_core::label::{Class, IntentionStrip, LabelConfig, intention_mask, label_frame};
use deepgoal_core::motion::delay::{DelayedFrame, evaluate_delay};
use deepgoal_core::motion::{
    CurveSet, GridSpec, GroundProjector, LaserProjector, Layout, MotionConfig, MotionError, MotionPlanner, Resolution,
    ScoreMap, arc_point, human_curvature, obstacle_cells, speed_mps,
};
use image::GrayImage;
use nalgebra::{Isometry3, Point3, Translation3};
use std::path::Path;

/// Frames slower than this are left out of motion metrics (docs/design.md#2-the-pipeline).
const MIN_SPEED_MPS: f64 = 0.5;

fn demo() -> Drive {
    Drive::open(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/demo")).expect("assets/demo is a valid drive")
}

/// The intention mask of a 1.8 m strip along the arc of `curvature_per_m` from the origin.
fn arc_mask(camera: &Camera, curvature_per_m: f64) -> GrayImage {
    let track: Vec<Pose2> = (0..120)
        .map(|i| {
            let s_m = 0.25 * f64::from(i);
            let p = arc_point(curvature_per_m, s_m);
            Pose2::new(p.x, p.y, curvature_per_m * s_m)
        })
        .collect();
    let strip = IntentionStrip::from_track(&track, 25.0, 1.8, 0.25).expect("valid strip");
    intention_mask(camera, &strip)
}

fn planner(curves: usize) -> MotionPlanner {
    MotionPlanner::new(&Camera::default_front(), MotionConfig { curves, ..MotionConfig::default() }).expect("valid")
}

#[test]
fn a_straight_intention_strip_picks_the_middle_curve_at_every_resolution() {
    let mask = arc_mask(&Camera::default_front(), 0.0);
    for n in (3..=23).step_by(2) {
        let plan = planner(n).plan(&mask, &[]).unwrap();
        assert_eq!(plan.command.index, n / 2, "N = {n}");
        assert_eq!(plan.command.curvature_per_m, 0.0);
        assert_eq!(plan.candidates.len(), n);
        assert!(plan.intention.count() > 50, "N = {n}: {} intention cells", plan.intention.count());
    }
}

#[test]
fn a_strip_bending_left_picks_a_left_curvature_and_its_mirror_the_mirrored_index() {
    let camera = Camera::default_front();
    let planner = planner(11);
    let resolution = Resolution::of(planner.config()).unwrap();
    for k in [0.04, 0.08, 0.12, 0.16, 0.2] {
        let left = planner.plan(&arc_mask(&camera, k), &[]).unwrap().command;
        let right = planner.plan(&arc_mask(&camera, -k), &[]).unwrap().command;
        assert!(left.curvature_per_m > 0.0, "κ = {k}: {left:?}");
        assert_eq!(right.index, 10 - left.index, "κ = {k}");
        // A 5 m-radius strip leaves the camera's view ≈ 6 m along, so the sharpest turns may
        // come out one step straighter.
        let nearest = resolution.nearest_index(k).unwrap();
        let tolerance = usize::from(k > 0.12);
        assert!(left.index.abs_diff(nearest) <= tolerance, "κ = {k}: index {} for nearest {nearest}", left.index);
    }
}

#[test]
fn an_obstacle_on_the_best_curve_moves_the_choice_away_from_it() {
    let camera = Camera::default_front();
    let planner = planner(7);
    // A road 9 m wide straight ahead: every gentle curve stays on it, the straight one wins.
    let track: Vec<Pose2> = (0..120).map(|i| Pose2::new(0.25 * f64::from(i), 0.0, 0.0)).collect();
    let wide = intention_mask(&camera, &IntentionStrip::from_track(&track, 25.0, 9.0, 0.25).unwrap());
    let free = planner.plan(&wide, &[]).unwrap();
    assert_eq!(free.command.index, 3);
    // The laser returns of a car's rear, 1.8 m wide, 7 m ahead on the straight line.
    let car: Vec<Point3<f64>> = (0..=18)
        .flat_map(|i| (0..=5).map(move |j| Point3::new(7.0, -0.9 + 0.1 * f64::from(i), 0.4 + 0.2 * f64::from(j))))
        .collect();
    let blocked = planner.plan(&wide, &car).unwrap();
    assert!(blocked.obstacles.count() > 0);
    assert_ne!(blocked.command.index, 3, "{:?}", blocked.command);
    let chosen = &blocked.candidates[blocked.command.index];
    let straight = &blocked.candidates[3];
    assert!(chosen.score > straight.score && straight.score < free.candidates[3].score);
    let spec = planner.spec();
    assert!(
        chosen
            .points_m
            .iter()
            .all(|p| spec.cell_of(p.x, p.y).is_none_or(|(r, c)| blocked.obstacles.get(r, c) == Some(false))),
        "the chosen curve crosses no obstacle cell"
    );
}

#[test]
fn the_plan_does_not_depend_on_the_grid_layout() {
    let drive = demo();
    let planner = planner(23);
    let mask = label_frame(&drive, 60, &LabelConfig::default()).unwrap().map.mask(Class::Intention);
    let points = drive.laser_scan(60).unwrap().map(|s| s.points_vehicle(drive.laser())).unwrap_or_default();
    let config = planner.config();
    let score = |layout: Layout| {
        let intention = planner.projector().intention_cells(&mask, layout).unwrap();
        let obstacles = obstacle_cells(&points, planner.spec(), config, layout);
        assert_eq!(intention.layout(), layout);
        let map = ScoreMap::new(&intention, &obstacles, config).unwrap();
        (map.grid().to_row_major_vec(), planner.curves().evaluate(&map).unwrap())
    };
    let (rows, (command_rows, candidates_rows)) = score(Layout::RowMajor);
    let (cols, (command_cols, candidates_cols)) = score(Layout::ColumnMajor);
    assert!(rows.iter().any(|&s| s > 0.0) && rows.iter().any(|&s| s < 0.0), "intention and obstacles both present");
    assert_eq!(rows, cols);
    assert_eq!(command_rows, command_cols);
    assert_eq!(candidates_rows, candidates_cols);
}

#[test]
fn the_laser_table_gives_the_cells_of_each_scans_points_on_the_demo_drive() {
    let drive = demo();
    let planner = planner(23);
    let (spec, config) = (planner.spec(), planner.config());
    let lasers = LaserProjector::new(drive.laser(), spec, config);
    let mut obstacle_cells_seen = 0;
    for t in (0..drive.len()).step_by(15) {
        let Some(scan) = drive.laser_scan(t).unwrap() else { continue };
        // The definition, point by point: a return between the heights, on the grid.
        let mut expected = vec![false; spec.len()];
        for p in scan.points_vehicle(drive.laser()) {
            let height = (config.obstacle_min_height_m..=config.obstacle_max_height_m).contains(&p.z);
            if let Some((row, col)) = spec.cell_of(p.x, p.y).filter(|_| height) {
                expected[row * spec.cols() + col] = true;
            }
        }
        let cells = lasers.obstacle_cells(&scan, Layout::RowMajor);
        assert_eq!(cells.values(), &expected[..], "frame {t}");
        obstacle_cells_seen += cells.count();
    }
    assert!(obstacle_cells_seen > 500, "{obstacle_cells_seen} obstacle cells over the frames tried");
    let mask = label_frame(&drive, 60, &LabelConfig::default()).unwrap().map.mask(Class::Intention);
    let scan = drive.laser_scan(60).unwrap().unwrap();
    let from_points = planner.plan(&mask, &scan.points_vehicle(drive.laser())).unwrap();
    assert_eq!(planner.plan_scan(&mask, Some(&scan), &lasers).unwrap(), from_points);
}

#[test]
fn a_camera_that_sees_no_ground_on_the_grid_is_a_clear_error_not_nan() {
    let intrinsics = *Camera::default_front().intrinsics();
    // Pitched 24° up the camera still sees ground at the bottom rows, ≈ 100 m away.
    let up = Isometry3::from_parts(Translation3::new(1.2, 0.0, 1.5), forward_camera_rotation(-24f64.to_radians()));
    let camera = Camera::new(intrinsics, up).unwrap();
    let err = MotionPlanner::new(&camera, MotionConfig::default()).unwrap_err();
    assert!(matches!(err, MotionError::NoGroundInGrid { .. }));
    assert!(err.to_string().contains("bad camera calibration"), "{err}");
    // Looking further up there is no ground at all: the camera itself is refused.
    let further = Isometry3::from_parts(Translation3::new(1.2, 0.0, 1.5), forward_camera_rotation(-60f64.to_radians()));
    assert!(Camera::new(intrinsics, further).is_err());
    // A grid the camera only partly sees still scores finitely everywhere.
    let spec = GridSpec::from_config(&MotionConfig { behind_m: 10.0, ..MotionConfig::default() }).unwrap();
    let projector = GroundProjector::new(&Camera::default_front(), &spec).unwrap();
    let full = GrayImage::from_pixel(648, 314, image::Luma([255]));
    let cells = projector.intention_cells(&full, Layout::RowMajor).unwrap();
    let map = ScoreMap::new(
        &cells,
        &obstacle_cells(&[], &spec, &MotionConfig::default(), Layout::RowMajor),
        &MotionConfig::default(),
    )
    .unwrap();
    assert!(map.grid().values().iter().all(|s| s.is_finite()));
}

#[test]
fn bad_config_is_refused_naming_the_field() {
    let camera = Camera::default_front();
    let base = MotionConfig::default();
    let cases = [
        ("cell_size_m", MotionConfig { cell_size_m: 0.0, ..base.clone() }),
        ("max_curvature_per_m", MotionConfig { min_curvature_per_m: 0.2, max_curvature_per_m: -0.2, ..base.clone() }),
        ("curves", MotionConfig { curves: 6, ..base.clone() }),
        ("curves", MotionConfig { curves: 25, ..base.clone() }),
        ("sigma_m", MotionConfig { sigma_m: -0.5, ..base }),
    ];
    for (field, config) in cases {
        let message = MotionPlanner::new(&camera, config).unwrap_err().to_string();
        assert!(message.contains(field), "{field}: {message}");
    }
}

/// Per judged frame of the demo drive: the score map (labels as predictions) and the human
/// curvature.
fn demo_frames(drive: &Drive, planner: &MotionPlanner) -> Vec<(ScoreMap, f64)> {
    let config = planner.config();
    (0..drive.len())
        .filter_map(|t| {
            let human = human_curvature(drive.poses(), t, config.human_lookahead_m)?;
            (speed_mps(drive.poses(), t)? >= MIN_SPEED_MPS).then_some((t, human))
        })
        .map(|(t, human)| {
            let mask = label_frame(drive, t, &LabelConfig::default()).unwrap().map.mask(Class::Intention);
            let points = drive.laser_scan(t).unwrap().map(|s| s.points_vehicle(drive.laser())).unwrap_or_default();
            let (intention, obstacles) = planner.cells(&mask, &points).unwrap();
            (ScoreMap::new(&intention, &obstacles, config).unwrap(), human)
        })
        .collect()
}

#[test]
fn on_the_demo_drive_labels_give_the_demonstrated_command_at_resolution_7() {
    let drive = demo();
    let planner = planner(7);
    let config = planner.config();
    let frames = demo_frames(&drive, &planner);
    let base = Resolution::of(config).unwrap();
    println!("motion accuracy on the demo drive, labels as predictions, {} frames judged", frames.len());
    println!("|  N | Δg=0 | Δg=1 | Δg=2 |");
    println!("|---:|-----:|-----:|-----:|");
    let mut at_7 = [0.0; 3];
    for n in (3..=23).step_by(2) {
        let resolution = base.with_n(n).unwrap();
        let curves = CurveSet::new(planner.spec(), resolution, config).unwrap();
        let mut hits = [0usize; 3];
        for (map, human) in &frames {
            let predicted = curves.command(&curves.scores(map).unwrap()).index;
            let demonstrated = resolution.nearest_index(*human).unwrap();
            for (dg, hit) in hits.iter_mut().enumerate() {
                *hit += usize::from(predicted.abs_diff(demonstrated) <= dg);
            }
        }
        let accuracy = hits.map(|h| 100.0 * h as f64 / frames.len() as f64);
        println!("| {n:2} | {:4.1} | {:4.1} | {:4.1} |", accuracy[0], accuracy[1], accuracy[2]);
        if n == 7 {
            at_7 = accuracy;
        }
    }
    assert!(frames.len() > 200, "{} frames judged", frames.len());
    assert!(at_7[0] >= 70.0 && at_7[1] >= 90.0, "resolution 7: Δg=0 {:.1} %, Δg=1 {:.1} %", at_7[0], at_7[1]);
}

/// Mean |curvature − human| over judged frames of a delay run, for the kept intention and for
/// holding the last command.
fn delay_errors(frames: &[DelayedFrame]) -> (f64, f64, usize) {
    let judged: Vec<(&DelayedFrame, f64)> = frames
        .iter()
        .filter(|f| f.age_frames > 0 && f.speed_mps.is_some_and(|v| v >= MIN_SPEED_MPS))
        .filter_map(|f| Some((f, f.human_curvature_per_m?)))
        .collect();
    let mean = |pick: &dyn Fn(&DelayedFrame) -> f64| {
        judged.iter().map(|(f, human)| (pick(f) - human).abs()).sum::<f64>() / judged.len() as f64
    };
    (mean(&|f| f.command.curvature_per_m), mean(&|f| f.held.curvature_per_m), judged.len())
}

#[test]
fn with_vision_seven_frames_late_the_kept_intention_follows_the_turn_better_than_holding() {
    let drive = demo();
    let planner = planner(23);
    let label = |t: usize| Ok(label_frame(&drive, t, &LabelConfig::default())?.map.mask(Class::Intention));
    let frames = evaluate_delay(&drive, 7, &planner, label).unwrap();
    assert_eq!(frames.len(), drive.len());
    assert_eq!(frames.iter().filter(|f| f.age_frames == 0).count(), drive.len().div_ceil(8));
    // Vision delivers at frame 48, as the right turn of frames ≈ 45…75 tightens, and next at 56.
    let window = &frames[48..56];
    assert_eq!(window[0].age_frames, 0);
    for f in window {
        println!(
            "frame {} age {}: human {:+.3}, kept {:+.3}, held {:+.3} 1/m",
            f.frame,
            f.age_frames,
            f.human_curvature_per_m.unwrap_or(f64::NAN),
            f.command.curvature_per_m,
            f.held.curvature_per_m
        );
    }
    let distinct: std::collections::BTreeSet<usize> = window.iter().map(|f| f.command.index).collect();
    assert!(distinct.len() > 1, "the commands change as the vehicle moves");
    let window_error = |pick: fn(&DelayedFrame) -> f64| {
        window.iter().filter_map(|f| Some((pick(f) - f.human_curvature_per_m?).abs())).sum::<f64>()
    };
    let (kept_turn, held_turn) =
        (window_error(|f| f.command.curvature_per_m), window_error(|f| f.held.curvature_per_m));
    assert!(kept_turn < held_turn, "into the turn: kept Σ|Δκ| {kept_turn:.3} vs held {held_turn:.3}");
    let (kept, held, judged) = delay_errors(&frames);
    println!(
        "7-frame delay, {judged} delayed frames: mean |Δκ| kept intention {kept:.4} 1/m, held command {held:.4} 1/m"
    );
    assert!(kept < held, "kept {kept:.4} vs held {held:.4}");
}

#[test]
fn delays_of_0_3_and_7_frames_compare_kept_intention_with_holding() {
    let drive = demo();
    let planner = planner(7);
    let resolution = Resolution::of(planner.config()).unwrap();
    println!("| delay (frames) | kept: mean |Δκ| | held: mean |Δκ| | kept Δg≤1 | held Δg≤1 |");
    println!("|---:|---:|---:|---:|---:|");
    for delay in [0, 3, 7] {
        let label = |t: usize| Ok(label_frame(&drive, t, &LabelConfig::default())?.map.mask(Class::Intention));
        let frames = evaluate_delay(&drive, delay, &planner, label).unwrap();
        let judged: Vec<(&DelayedFrame, usize)> = frames
            .iter()
            .filter(|f| f.speed_mps.is_some_and(|v| v >= MIN_SPEED_MPS))
            .filter_map(|f| Some((f, resolution.nearest_index(f.human_curvature_per_m?)?)))
            .collect();
        let share = |pick: fn(&DelayedFrame) -> usize| {
            100.0 * judged.iter().filter(|(f, human)| pick(f).abs_diff(*human) <= 1).count() as f64
                / judged.len() as f64
        };
        let mean = |pick: fn(&DelayedFrame) -> f64| {
            judged.iter().map(|(f, _)| (pick(f) - f.human_curvature_per_m.unwrap_or(0.0)).abs()).sum::<f64>()
                / judged.len() as f64
        };
        let (kept, held) = (mean(|f| f.command.curvature_per_m), mean(|f| f.held.curvature_per_m));
        println!(
            "| {delay} | {kept:.4} | {held:.4} | {:.1} % | {:.1} % |",
            share(|f| f.command.index),
            share(|f| f.held.index)
        );
        if delay == 0 {
            assert_eq!(kept, held, "without delay both are the fresh command");
        } else {
            assert!(kept <= held, "delay {delay}: kept {kept:.4} vs held {held:.4}");
        }
    }
}
