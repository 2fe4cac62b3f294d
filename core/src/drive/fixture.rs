//! A tiny synthetic drive for the tests of this module.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use image::RgbImage;
use nalgebra::{Isometry3, Point2, Translation3};

use super::{DriveMeta, DriveWriter, GpsFix, LaserScan, TimedPose, VehicleMeta};
use crate::geometry::{Camera, Intrinsics, Laser, Pose3, forward_camera_rotation};
use crate::map::GeoOrigin;

/// Frames in the fixture drive.
pub(super) const FRAMES: usize = 3;
/// Laser beams × azimuth bins of the fixture laser.
pub(super) const BEAMS: usize = 4;
pub(super) const BINS: usize = 8;

/// A 32 × 16 camera, 1.5 m high, pitched 5° down.
pub(super) fn camera() -> Camera {
    Camera::new(
        Intrinsics { fx: 20.0, fy: 20.0, cx: 16.0, cy: 8.0, width: 32, height: 16 },
        Isometry3::from_parts(Translation3::new(1.0, 0.0, 1.5), forward_camera_rotation(5f64.to_radians())),
    )
    .unwrap()
}

/// A 4-beam, 8-bin laser 1.8 m high.
pub(super) fn laser() -> Laser {
    Laser::new(Isometry3::translation(0.0, 0.0, 1.8), vec![-0.2, -0.1, 0.0, 0.1], BINS, 50.0).unwrap()
}

/// Metadata of the fixture drive.
pub(super) fn meta() -> DriveMeta {
    let mut meta = DriveMeta::new(
        "fixture",
        0.3,
        &camera(),
        &laser(),
        VehicleMeta { width_m: 1.8, length_m: 4.5 },
        GeoOrigin { lat_deg: 48.15, lon_deg: 11.58 },
    );
    meta.seed = Some(42);
    meta
}

/// A smooth image (JPEG keeps it within a few grey levels).
pub(super) fn image(i: usize) -> RgbImage {
    RgbImage::from_fn(32, 16, |x, y| image::Rgb([(x * 6) as u8, (y * 12) as u8, (60 + 40 * i) as u8]))
}

/// A range image with some empty cells.
pub(super) fn scan(i: usize) -> LaserScan {
    LaserScan::RangeImage {
        beams: BEAMS,
        bins: BINS,
        range_mm: (0..BEAMS * BINS).map(|k| if k % 5 == 0 { 0 } else { (1000 * (k + i) + 7) as u16 }).collect(),
    }
}

/// Frame `i`'s pose, with values that need all digits.
pub(super) fn pose(i: usize) -> TimedPose {
    let k = i as f64;
    TimedPose {
        t_s: 0.3 * k,
        pose: Pose3 {
            x_m: 1.0 / 3.0 + 2.5 * k,
            y_m: -0.1 * k,
            z_m: 0.0,
            yaw_rad: 0.01 * k,
            pitch_rad: 1e-4,
            roll_rad: -2e-4,
        },
    }
}

/// The fixture route.
pub(super) fn route() -> Vec<Point2<f64>> {
    vec![Point2::new(0.0, 0.0), Point2::new(10.0, 0.5), Point2::new(30.0, -1.0)]
}

/// Writes the fixture drive to `dir` and returns `dir`.
pub(super) fn write_drive(dir: &Path) -> PathBuf {
    let mut writer = DriveWriter::create(dir, &meta()).unwrap();
    for i in 0..FRAMES {
        writer.push_frame(pose(i), &image(i), Some(&scan(i))).unwrap();
    }
    for i in 0..2 {
        writer
            .push_gps(GpsFix { t_s: 0.5 * i as f64, lat_deg: 48.15 + 1e-5 * i as f64, lon_deg: 11.58, fix_quality: 4 })
            .unwrap();
    }
    writer.finish(&route()).unwrap()
}

/// Every file under `dir`, keyed by its `/`-separated path inside `dir`.
pub(super) fn files_of(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for entry in fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(root, &path, out);
            } else {
                let key = path.strip_prefix(root).unwrap().to_string_lossy().replace('\\', "/");
                out.insert(key, fs::read(&path).unwrap());
            }
        }
    }
    let mut files = BTreeMap::new();
    walk(dir, dir, &mut files);
    files
}

/// Rewrites the text file `name` inside `dir` with `edit`.
pub(super) fn edit(dir: &Path, name: &str, edit: impl FnOnce(String) -> String) {
    let path = dir.join(name);
    let text = fs::read_to_string(&path).unwrap();
    fs::write(&path, edit(text)).unwrap();
}
