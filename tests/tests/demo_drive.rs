//! The committed demo drive (assets/demo) is what `deepgoal simulate` makes from the command
//! in assets/demo/README.md: its first frames are regenerated here and compared pixel by pixel.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

use deepgoal_core::drive::{Drive, LaserScan};
use deepgoal_core::map::osm::{MapOptions, read_osm};
use deepgoal_core::sim::scenario::count_turns;
use deepgoal_core::sim::world::World;
use deepgoal_core::sim::{Scenario, SimConfig, plan_drives, simulate_drive};
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// The seed of the README's command (`--seed 7`).
const SEED: u64 = 7;
const REGENERATED: usize = 3;

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
}

#[test]
fn the_first_frames_regenerate_from_the_readme_command() {
    let committed = Drive::open(&repo("assets/demo")).expect("assets/demo is a valid drive");
    let map = read_osm(&repo("assets/maps/helsinki.osm.pbf"), &MapOptions::default()).unwrap();
    let config = SimConfig::default();
    let world = World::build(&map, &config.world, SEED);
    let spec = plan_drives(&map, Scenario::Demo, 1, SEED, Some(REGENERATED), None).unwrap().remove(0);
    let route_committed = committed.route();
    assert_eq!(spec.route.points_m.len(), route_committed.len(), "route length in points");
    for (a, b) in spec.route.points_m.iter().zip(route_committed) {
        assert!((a - b).norm() < 1e-6, "route point {a} vs committed {b}");
    }

    let out = tempfile::tempdir().unwrap();
    let dir = simulate_drive(&world, &map, &config, &spec, &out.path().join("demo"), &mut |_, _| {}).unwrap();
    let fresh = Drive::open(&dir).unwrap();
    assert_eq!(fresh.len(), REGENERATED);
    assert_eq!(fresh.meta().seed, committed.meta().seed);
    for i in 0..REGENERATED {
        let (a, b) = (&fresh.poses()[i], &committed.poses()[i]);
        assert!((a.t_s - b.t_s).abs() < 1e-9 && (a.pose.x_m - b.pose.x_m).abs() < 1e-6, "pose {i}");
        assert!((a.pose.y_m - b.pose.y_m).abs() < 1e-6 && (a.pose.yaw_rad - b.pose.yaw_rad).abs() < 1e-6, "pose {i}");

        let (a, b) = (fresh.frame_image(i).unwrap(), committed.frame_image(i).unwrap());
        assert_eq!(a.dimensions(), b.dimensions());
        let diffs: Vec<u8> = a.as_raw().iter().zip(b.as_raw()).map(|(x, y)| x.abs_diff(*y)).collect();
        let mean = diffs.iter().map(|&d| f64::from(d)).sum::<f64>() / diffs.len() as f64;
        let max = diffs.iter().copied().max().unwrap_or(0);
        // The same encoder on the same pixels gives the same bytes; the tolerance covers a
        // float-rounding difference between machines, not a changed scene.
        assert!(mean < 0.5 && max <= 24, "frame {i}: mean |Δ| {mean:.3}, max {max}");

        let (Some(LaserScan::RangeImage { range_mm: a, .. }), Some(LaserScan::RangeImage { range_mm: b, .. })) =
            (fresh.laser_scan(i).unwrap(), committed.laser_scan(i).unwrap())
        else {
            panic!("frame {i}: both drives have range-image scans");
        };
        let differing = a.iter().zip(&b).filter(|(x, y)| x.abs_diff(**y) > 20).count();
        assert!(differing * 1000 <= a.len(), "frame {i}: {differing} of {} laser ranges differ by > 2 cm", a.len());
    }
}

#[test]
fn the_demo_drive_turns_left_and_right_at_junctions() {
    let committed = Drive::open(&repo("assets/demo")).unwrap();
    assert!((250..=320).contains(&committed.len()), "{} frames", committed.len());
    let map = read_osm(&repo("assets/maps/helsinki.osm.pbf"), &MapOptions::default()).unwrap();
    let spec = plan_drives(&map, Scenario::Demo, 1, SEED, None, None).unwrap().remove(0);
    let junctions: HashSet<usize> = map.junctions().into_iter().collect();
    let (left, right) = count_turns(&map, &junctions, &spec.route);
    assert!(left >= 1 && right >= 1, "{left} left and {right} right turns");
    let on_route = spec.route.nodes.iter().filter(|n| junctions.contains(n)).count();
    assert!(on_route >= 4, "the route crosses only {on_route} junctions");
    // The drive gets through the turns: the vehicle's heading changes by more than 90° overall.
    let mut heading = 0.0f64;
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for pair in committed.poses().windows(2) {
        let d = pair[1].pose.yaw_rad - pair[0].pose.yaw_rad;
        heading += d.sin().atan2(d.cos());
        (lo, hi) = (lo.min(heading), hi.max(heading));
    }
    assert!(hi - lo > std::f64::consts::FRAC_PI_2, "the heading spans only {:.2} rad", hi - lo);
}
