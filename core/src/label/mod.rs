//! Intention labels from demonstration (paper, "Driving intention annotation"): the ground the
//! vehicle drives over next, projected into the current image and dilated to the vehicle
//! width, over obstacle / free / unknown from the concurrent laser scan.
//!
//! Which class a pixel gets, first match wins: a laser obstacle (demonstrations do not drive
//! through obstacles, so where the strip meets one the obstacle is in front of it); the
//! intention strip; free ground the laser vouches for (within `free_range_m` and the laser's
//! range, nearer than the first obstacle in the image column); unknown otherwise (above the
//! horizon, far ground, ground in an obstacle's shadow, everything but the strip when the drive
//! has no laser).

pub mod branch;
mod class;
mod config;
mod files;
mod obstacles;
pub mod overlay;
mod propagate;
mod raster;
mod strip;

use std::path::PathBuf;

use nalgebra::Point3;
use thiserror::Error;

use crate::drive::{Drive, DriveError, located};
use crate::geometry::{Camera, Laser, Pose2};

pub use class::{Class, ClassIdAt, LabelMap, UnknownClassId};
pub use config::LabelConfig;
pub use files::{
    PROVENANCE_KEY, Provenance, Source, label_key, read_label, read_label_dir, read_provenance, write_label,
};
pub use propagate::propagate_intention;
pub use raster::intention_mask;
pub use strip::IntentionStrip;

use obstacles::LaserSight;

/// Why a label could not be made, read or written. File errors name the file.
#[derive(Debug, Error)]
pub enum LabelError {
    /// A configuration value out of its range.
    #[error("label config: {field} must be {requirement}, got {value}")]
    Config {
        /// The field.
        field: &'static str,
        /// What it must be.
        requirement: &'static str,
        /// What it was.
        value: f64,
    },
    /// Reading the drive failed.
    #[error(transparent)]
    Drive(#[from] DriveError),
    /// A frame index past the end of the drive.
    #[error("{}: frame {frame} does not exist (the drive has {len} frames)", path.display())]
    NoSuchFrame {
        /// The drive.
        path: PathBuf,
        /// The requested frame.
        frame: usize,
        /// The number of frames.
        len: usize,
    },
    /// A label PNG holding a value that is no class id.
    #[error("{}: {source}", path.display())]
    ClassId {
        /// The label PNG.
        path: PathBuf,
        /// Where and which value.
        source: ClassIdAt,
    },
    /// A label PNG whose size differs from the frame's image.
    #[error(
        "{}: label is {width}×{height} but the camera image is {expected_width}×{expected_height}",
        path.display()
    )]
    Size {
        /// The label PNG.
        path: PathBuf,
        /// Actual width, pixels.
        width: u32,
        /// Actual height, pixels.
        height: u32,
        /// The camera's width, pixels.
        expected_width: u32,
        /// The camera's height, pixels.
        expected_height: u32,
    },
    /// A label PNG that cannot be decoded or encoded, or is not 8-bit grey.
    #[error("{}: {message}", path.display())]
    Image {
        /// The label PNG.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A malformed `provenance.csv`, or a label without its row.
    #[error("{}", located(path, *line, message))]
    Provenance {
        /// The provenance table.
        path: PathBuf,
        /// 1-based line, where known.
        line: Option<usize>,
        /// What is wrong, naming the column.
        message: String,
    },
    /// The file system refused a read or a write.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// Rear overhang assumed behind the vehicle origin (the rear axle), metres.
const EGO_REAR_M: f64 = 1.0;
/// Margin around the vehicle footprint within which laser returns are the vehicle's own.
const EGO_MARGIN_M: f64 = 0.3;

/// A generated label and the strip it was drawn from (shorter than the horizon near the end
/// of a drive: see [`IntentionStrip::reaches_horizon`]).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameLabel {
    /// The class of every pixel.
    pub map: LabelMap,
    /// The intention strip in the frame's vehicle frame.
    pub strip: IntentionStrip,
}

/// Draws frame `t`'s label from the drive's future poses (planar part, relative to pose `t`)
/// and its laser scan at `t`.
pub fn label_frame(drive: &Drive, t: usize, config: &LabelConfig) -> Result<FrameLabel, LabelError> {
    let Some(future) = drive.poses().get(t..).filter(|f| !f.is_empty()) else {
        return Err(LabelError::NoSuchFrame { path: drive.file_path(""), frame: t, len: drive.len() });
    };
    let track: Vec<Pose2> = future.iter().map(|p| p.pose.to_pose2()).collect();
    label_track(drive, t, &track, config)
}

/// The label of frame `t` of `drive` for the vehicle driving `track` (map-frame poses from
/// frame `t`'s on) instead of the demonstrated one: the intention strip along `track`, the
/// obstacles from frame `t`'s laser.
pub fn label_track(drive: &Drive, t: usize, track: &[Pose2], config: &LabelConfig) -> Result<FrameLabel, LabelError> {
    config.validate()?;
    let width_m = config.vehicle_width_m.unwrap_or(drive.meta().vehicle.width_m);
    let strip = IntentionStrip::from_track(track, config.horizon_m, width_m, config.sample_step_m)?;
    // Returns from the recording vehicle itself (mirrors, roof rack, a box around the sensor)
    // are not obstacles: drop points inside its footprint, origin at the rear axle.
    let vehicle = &drive.meta().vehicle;
    let on_ego = |p: &Point3<f64>| {
        (-EGO_REAR_M - EGO_MARGIN_M..=vehicle.length_m - EGO_REAR_M + EGO_MARGIN_M).contains(&p.x)
            && p.y.abs() <= vehicle.width_m / 2.0 + EGO_MARGIN_M
    };
    let points = drive.laser_scan(t)?.map(|scan| {
        let mut points = scan.points_vehicle(drive.laser());
        points.retain(|p| !on_ego(p));
        points
    });
    let map = compose_label(drive.camera(), drive.laser(), points.as_deref(), &strip, config);
    Ok(FrameLabel { map, strip })
}

/// The label of one image from an intention strip and the laser returns (vehicle frame) taken
/// with it; `None` for a drive without a laser. Precedence as in the module documentation.
pub fn compose_label(
    camera: &Camera,
    laser: &Laser,
    points_vehicle: Option<&[Point3<f64>]>,
    strip: &IntentionStrip,
    config: &LabelConfig,
) -> LabelMap {
    let intention = intention_mask(camera, strip);
    let sight = points_vehicle.map(|points| LaserSight::new(camera, laser, points, config));
    let mut map = LabelMap::filled(camera.width(), camera.height(), Class::Unknown);
    for v in 0..camera.height() {
        for u in 0..camera.width() {
            let class = if sight.as_ref().is_some_and(|s| s.is_obstacle(u, v)) {
                Class::Obstacle
            } else if intention.get_pixel(u, v).0[0] != 0 {
                Class::Intention
            } else {
                let ground = camera.back_project_ground(f64::from(u) + 0.5, f64::from(v) + 0.5);
                match (&sight, ground) {
                    (Some(sight), Some(ground)) if sight.sees_ground(u, &ground) => Class::Free,
                    _ => Class::Unknown,
                }
            };
            map.set(u, v, class);
        }
    }
    map
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A straight 25 m strip of width 2 m from the origin along +x.
    fn straight_strip() -> IntentionStrip {
        let track: Vec<Pose2> = (0..40).map(|i| Pose2::new(f64::from(i), 0.0, 0.0)).collect();
        IntentionStrip::from_track(&track, 25.0, 2.0, 0.25).unwrap()
    }

    /// Returns on a wall at `x_m` from `y_m.0` to `y_m.1`, on beams at the given heights.
    fn wall(x_m: f64, y_m: (f64, f64), heights_m: &[f64]) -> Vec<Point3<f64>> {
        let steps = ((y_m.1 - y_m.0) / 0.02) as usize;
        (0..=steps).flat_map(|i| heights_m.iter().map(move |&z| Point3::new(x_m, y_m.0 + 0.02 * i as f64, z))).collect()
    }

    fn pixel(camera: &Camera, p: Point3<f64>) -> (u32, u32) {
        let uv = camera.project_in_image(&p).unwrap();
        (uv.x as u32, uv.y as u32)
    }

    #[test]
    fn a_wall_in_the_laser_becomes_obstacle_down_to_the_ground_and_shadows_the_ground_behind() {
        let (camera, laser) = (Camera::default_front(), Laser::vlp16());
        let mut points = wall(15.0, (1.5, 3.0), &[0.4, 0.6]);
        points.push(Point3::new(12.0, 4.0, 0.05)); // a ground return
        points.push(Point3::new(14.0, -3.0, 3.5)); // a branch overhead
        let map = compose_label(&camera, &laser, Some(&points), &straight_strip(), &LabelConfig::default());
        let class = |p: Point3<f64>| {
            let (u, v) = pixel(&camera, p);
            map.class_at(u, v).unwrap()
        };
        for z in [0.05, 0.3, 0.55] {
            assert_eq!(class(Point3::new(15.0, 2.25, z)), Class::Obstacle, "wall at z = {z}");
        }
        // Seen over the wall's top return, the ground 30 m away is in the wall's laser shadow.
        assert_eq!(class(Point3::new(15.0, 2.25, 0.8)), Class::Unknown, "just above the top return");
        assert_eq!(class(Point3::new(30.0, 4.7, 0.0)), Class::Unknown, "ground behind the wall");
        assert_eq!(class(Point3::new(10.0, 1.5, 0.0)), Class::Free, "ground in front of the wall");
        assert_eq!(class(Point3::new(12.0, 4.0, 0.0)), Class::Free, "a ground return is no obstacle");
        assert_eq!(class(Point3::new(14.0, -3.0, 0.0)), Class::Free, "nor is a branch overhead");
        assert_eq!(class(Point3::new(10.0, 0.0, 0.0)), Class::Intention);
        assert_eq!(class(Point3::new(45.0, -5.0, 0.0)), Class::Unknown, "beyond free_range_m");
        assert_eq!(map.class_at(324, 20), Some(Class::Unknown), "sky");
        let obstacle_rows =
            (0..map.height()).filter(|&v| (0..map.width()).any(|u| map.class_at(u, v) == Some(Class::Obstacle)));
        assert!(obstacle_rows.count() > 10);
    }

    #[test]
    fn an_obstacle_on_the_strip_wins_over_intention() {
        let (camera, laser) = (Camera::default_front(), Laser::vlp16());
        let points = wall(12.0, (-0.3, 0.3), &[0.4]);
        let map = compose_label(&camera, &laser, Some(&points), &straight_strip(), &LabelConfig::default());
        let (u, v) = pixel(&camera, Point3::new(12.0, 0.0, 0.2));
        assert_eq!(map.class_at(u, v), Some(Class::Obstacle));
        let (u, v) = pixel(&camera, Point3::new(20.0, 0.0, 0.0));
        assert_eq!(map.class_at(u, v), Some(Class::Intention), "the strip seen over it stays intention");
    }

    #[test]
    fn without_a_laser_only_the_strip_is_known() {
        let (camera, laser) = (Camera::default_front(), Laser::vlp16());
        let strip = straight_strip();
        let map = compose_label(&camera, &laser, None, &strip, &LabelConfig::default());
        assert_eq!(map.count(Class::Free) + map.count(Class::Obstacle), 0);
        assert_eq!(map.mask(Class::Intention), intention_mask(&camera, &strip));
    }
}
