//! Time-delay mode (paper §"Discussion: robustness to time delay"): when vision lags, the last
//! intention is kept in the map frame, moved into each later vehicle frame by odometry (the
//! drive's poses), fused with that frame's laser obstacles, and scored as usual.
//!
//! A delay of d frames means vision delivers a prediction every d + 1 frames: the prediction
//! of frame t₀ serves frames t₀ … t₀ + d (ages 0 … d), the next arrives at t₀ + d + 1. A model
//! that keeps no intention can only hold the command of t₀ for those frames; [`DelayedFrame`]
//! records both.

use image::GrayImage;
use nalgebra::{Point2, Point3};

use super::curves::CurveChoice;
use super::grid::{Grid, GridSpec, Layout};
use super::human::{human_curvature, speed_mps};
use super::{MotionError, MotionPlanner, Plan};
use crate::drive::Drive;
use crate::geometry::{Pose2, Pose3};

/// Points kept per cell side. Kept points are binned into a new grid after every move; 2 × 2
/// points per cell leave no holes where the new grid is rotated against the old one, and at
/// no motion every point falls back into its own cell.
const POINTS_PER_CELL_SIDE: usize = 2;

/// An intention seen at one pose, kept as map-frame ground points, with the poses the
/// vehicle has been at since (the paper's figure marks them in the score map).
#[derive(Debug, Clone, PartialEq)]
pub struct DelayedIntention {
    points_map: Vec<Point2<f64>>,
    captured_at: Pose2,
    previous_poses: Vec<Pose2>,
}

impl DelayedIntention {
    /// Keeps the intention cells seen from `pose_at_capture` (map←vehicle).
    pub fn new(intention: &Grid<bool>, pose_at_capture: &Pose3) -> Result<Self, MotionError> {
        pose_at_capture.validate()?;
        let captured_at = pose_at_capture.to_pose2();
        let spec = intention.spec();
        let offsets_m: Vec<f64> = (0..POINTS_PER_CELL_SIDE)
            .map(|i| ((i as f64 + 0.5) / POINTS_PER_CELL_SIDE as f64 - 0.5) * spec.cell_size_m())
            .collect();
        let points_map = intention
            .set_cells()
            .into_iter()
            .flat_map(|(row, col)| {
                let centre = spec.cell_centre(row, col);
                let offsets_m = &offsets_m;
                offsets_m
                    .iter()
                    .flat_map(move |&dx| offsets_m.iter().map(move |&dy| Point2::new(centre.x + dx, centre.y + dy)))
            })
            .map(|p| captured_at.transform_point(p))
            .collect();
        Ok(Self { points_map, captured_at, previous_poses: vec![captured_at] })
    }

    /// Where the intention was seen (map frame).
    pub fn captured_at(&self) -> Pose2 {
        self.captured_at
    }

    /// The kept intention as map-frame ground points, metres.
    pub fn points_map(&self) -> &[Point2<f64>] {
        &self.points_map
    }

    /// Adds a pose the vehicle has reached since the capture.
    pub fn record_pose(&mut self, pose: &Pose3) -> Result<(), MotionError> {
        pose.validate()?;
        self.previous_poses.push(pose.to_pose2());
        Ok(())
    }

    /// The capture pose and every recorded pose since, oldest first (map frame).
    pub fn previous_poses(&self) -> &[Pose2] {
        &self.previous_poses
    }

    /// [`DelayedIntention::previous_poses`] in the vehicle frame of `pose_now`, metres.
    pub fn previous_positions_in(&self, pose_now: &Pose3) -> Vec<Point2<f64>> {
        let now = pose_now.to_pose2();
        self.previous_poses.iter().map(|p| now.inverse_transform_point(p.position())).collect()
    }

    /// The kept intention moved into the vehicle frame of `pose_now`, binned onto `spec`.
    pub fn intention_at(&self, pose_now: &Pose3, spec: &GridSpec, layout: Layout) -> Result<Grid<bool>, MotionError> {
        pose_now.validate()?;
        let now = pose_now.to_pose2();
        let mut cells = Grid::filled(*spec, layout, false);
        for p in &self.points_map {
            let local = now.inverse_transform_point(*p);
            if let Some((row, col)) = spec.cell_of(local.x, local.y) {
                cells.set(row, col, true);
            }
        }
        Ok(cells)
    }

    /// Motion generation at `pose_now` from the kept intention and the laser points of now
    /// (vehicle frame).
    pub fn command_at(
        &self,
        pose_now: &Pose3,
        points_vehicle: &[Point3<f64>],
        planner: &MotionPlanner,
    ) -> Result<Plan, MotionError> {
        let intention = self.intention_at(pose_now, planner.spec(), Layout::RowMajor)?;
        let obstacles = super::obstacle_cells(points_vehicle, planner.spec(), planner.config(), Layout::RowMajor);
        planner.plan_cells(intention, obstacles)
    }
}

/// One frame of a delay evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DelayedFrame {
    /// The frame.
    pub frame: usize,
    /// Frames since the intention in use was predicted (0 = fresh).
    pub age_frames: usize,
    /// Speed at the frame, m/s (frames below 0.5 m/s are left out of motion metrics).
    pub speed_mps: Option<f64>,
    /// The demonstrated curvature, 1/m; `None` near the end of the drive.
    pub human_curvature_per_m: Option<f64>,
    /// The command from the kept intention moved by odometry and the laser of this frame.
    pub command: CurveChoice,
    /// The command of the frame the intention was predicted at, held.
    pub held: CurveChoice,
}

/// Runs a drive with vision delivering every `delay_frames + 1` frames: `predict(t)` gives
/// frame t's intention mask (camera size; labels can stand in), and is only called for the
/// frames it is delivered at.
pub fn evaluate_delay(
    drive: &Drive,
    delay_frames: usize,
    planner: &MotionPlanner,
    mut predict: impl FnMut(usize) -> Result<GrayImage, MotionError>,
) -> Result<Vec<DelayedFrame>, MotionError> {
    let poses = drive.poses();
    let lookahead_m = planner.config().human_lookahead_m;
    let mut kept: Option<(DelayedIntention, CurveChoice)> = None;
    let mut frames = Vec::with_capacity(poses.len());
    for (t, timed) in poses.iter().enumerate() {
        let points = drive.laser_scan(t)?.map(|scan| scan.points_vehicle(drive.laser())).unwrap_or_default();
        let age_frames = t % delay_frames.saturating_add(1);
        let (intention, held) = match kept.take() {
            Some((mut intention, held)) if age_frames > 0 => {
                intention.record_pose(&timed.pose)?;
                (intention, held)
            }
            _ => {
                let plan = planner.plan(&predict(t)?, &points)?;
                (DelayedIntention::new(&plan.intention, &timed.pose)?, plan.command)
            }
        };
        let command = if age_frames == 0 { held } else { intention.command_at(&timed.pose, &points, planner)?.command };
        frames.push(DelayedFrame {
            frame: t,
            age_frames,
            speed_mps: speed_mps(poses, t),
            human_curvature_per_m: human_curvature(poses, t, lookahead_m),
            command,
            held,
        });
        kept = Some((intention, held));
    }
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Camera;
    use crate::motion::MotionConfig;
    use std::f64::consts::FRAC_PI_2;

    fn planner() -> MotionPlanner {
        MotionPlanner::new(&Camera::default_front(), MotionConfig::default()).unwrap()
    }

    /// An L of intention in the vehicle frame at the origin: 12 m straight ahead, then 15 m to
    /// the left.
    fn l_shape(spec: &GridSpec) -> Grid<bool> {
        Grid::from_fn(*spec, Layout::RowMajor, |r, c| {
            let p = spec.cell_centre(r, c);
            let up = (0.0..13.0).contains(&p.x) && p.y.abs() < 1.0;
            let left = (11.0..13.0).contains(&p.x) && (0.0..15.0).contains(&p.y);
            up || left
        })
    }

    #[test]
    fn without_motion_the_kept_intention_is_the_captured_one_and_so_is_the_command() {
        let planner = planner();
        let intention = l_shape(planner.spec());
        let pose = Pose3::planar(Pose2::new(100.0, -40.0, 0.7));
        let kept = DelayedIntention::new(&intention, &pose).unwrap();
        assert_eq!(kept.intention_at(&pose, planner.spec(), Layout::RowMajor).unwrap(), intention);
        let direct =
            planner.plan_cells(intention.clone(), Grid::filled(*planner.spec(), Layout::RowMajor, false)).unwrap();
        assert_eq!(kept.command_at(&pose, &[], &planner).unwrap().command, direct.command);
    }

    #[test]
    fn the_kept_intention_moves_against_the_vehicle() {
        let planner = planner();
        let spec = planner.spec();
        let mut intention = Grid::filled(*spec, Layout::RowMajor, false);
        intention.set(20, 30, true); // centre (10.25, 0.25)
        let mut kept = DelayedIntention::new(&intention, &Pose3::planar(Pose2::new(5.0, 5.0, FRAC_PI_2))).unwrap();
        // Driven 4 m north (forward): the cell is 4 m nearer.
        let ahead = Pose3::planar(Pose2::new(5.0, 9.0, FRAC_PI_2));
        kept.record_pose(&ahead).unwrap();
        assert_eq!(kept.intention_at(&ahead, spec, Layout::ColumnMajor).unwrap().set_cells(), vec![(12, 30)]);
        // Turned right by 90° there: the cell is 6 m to the left and behind the rear axle, off the grid.
        let turned = Pose3::planar(Pose2::new(5.0, 9.0, 0.0));
        assert_eq!(kept.intention_at(&turned, spec, Layout::RowMajor).unwrap().count(), 0);
        let trail = kept.previous_positions_in(&ahead);
        assert!((trail[0] - Point2::new(-4.0, 0.0)).norm() < 1e-9 && trail[1].coords.norm() < 1e-9);
    }

    #[test]
    fn a_nan_pose_is_refused() {
        let planner = planner();
        let intention = l_shape(planner.spec());
        let bad = Pose3 { yaw_rad: f64::NAN, ..Pose3::default() };
        assert!(matches!(DelayedIntention::new(&intention, &bad), Err(MotionError::Pose(_))));
        let kept = DelayedIntention::new(&intention, &Pose3::default()).unwrap();
        assert!(kept.command_at(&bad, &[], &planner).is_err());
    }
}
