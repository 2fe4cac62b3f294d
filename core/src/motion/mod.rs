//! Motion generation with driving intention (paper §"Motion generation with driving
//! intention", docs/design.md#6-motion-generation): intention pixels and laser points onto a vehicle-frame ground
//! grid, a Gaussian navigation score map, N candidate arcs scored on it, the best as the
//! command; [`delay`] keeps an intention across frames for when vision lags.
//!
//! Per frame: [`GroundProjector::intention_cells`] (one pass over the mask through a table
//! built once per camera) and [`obstacle_cells`] give the cells, [`ScoreMap::new`] the map,
//! [`CurveSet::evaluate`] the candidates and the [`CurveChoice`]. [`MotionPlanner`] holds the
//! per-camera and per-resolution parts and runs the three.
//!
//! # Candidate curves
//!
//! The 90° sector ahead is split into N direction sections, one per candidate: N arcs from
//! the vehicle origin, tangent to its heading, with curvatures evenly spaced over
//! [min, max] 1/m, index 0 the most negative (rightmost: vehicle y points left, so a
//! positive curvature turns left). Because an arc's direction from the origin, κ·s/2 at
//! travel s, grows with κ, the arcs fan out in index order and each points into its own
//! section.
//!
//! Every arc is `arc_length_m` long, but with |κ| up to 0.2 1/m an arc turns by κ·L (4 rad
//! for 20 m) and can come back behind the vehicle. An arc therefore ends where it first
//! leaves the grid, and only the part on the grid is scored: its line integral over the
//! score map, sampled every `arc_step_m` (bilinear), origin excluded. Scores are not
//! normalised by length, so an arc cut short by the grid's edge is not favoured.
//!
//! The default length is 10 m, not docs/design.md#6-motion-generation's 20 m. The human command is the curvature
//! over the next 5 m and the camera sees the ground from ≈ 3.8 m ahead, so a 10 m arc scores
//! the stretch the human command describes, where a 20 m arc is pulled by where the road
//! goes after it. On the demo drive with labels standing in for predictions, resolution 7
//! at Δg = 0 reaches 87.6 % with 10 m arcs against 64.5 % with 20 m (8 m 89.4 %, 12 m 80.1 %,
//! 15 m 71.6 %; σ and the weights matter far less).

mod cells;
mod config;
mod curves;
pub mod delay;
mod grid;
mod human;
mod laser;
mod score;

use image::GrayImage;
use nalgebra::Point3;
use thiserror::Error;

use crate::drive::{DriveError, LaserScan};
use crate::geometry::{Camera, GeometryError};
use crate::label::LabelError;

pub use cells::{GroundProjector, INTENTION_THRESHOLD, obstacle_cells};
pub use config::{MAX_CELLS_PER_SIDE, MAX_CURVES, MIN_CURVES, MotionConfig};
pub use curves::{Candidate, CurveChoice, CurveSet, Resolution, arc_point};
pub use grid::{Grid, GridSpec, Layout};
pub use human::{human_curvature, speed_mps};
pub use laser::LaserProjector;
pub use score::{ScoreMap, TRUNCATE_SIGMAS};

/// Why motion could not be generated.
#[derive(Debug, Error)]
pub enum MotionError {
    /// A configuration value out of its range.
    #[error("motion config: {field} must be {requirement}, got {value}")]
    Config {
        /// The field.
        field: &'static str,
        /// What it must be.
        requirement: &'static str,
        /// What it was.
        value: f64,
    },
    /// The calibration puts no ground seen by the camera on the grid.
    #[error(
        "bad camera calibration: no pixel sees ground within the grid's {ahead_m} m (horizon at row {}, image height {height})",
        horizon_row.map_or_else(|| "none".to_string(), |v| format!("{v:.1}"))
    )]
    NoGroundInGrid {
        /// The horizon row at the image centre, where there is one.
        horizon_row: Option<f64>,
        /// Image height, pixels.
        height: u32,
        /// Front edge of the grid, metres.
        ahead_m: f64,
    },
    /// An intention mask of another size than the camera's image.
    #[error("intention mask is {width}×{height} but the camera image is {expected_width}×{expected_height}")]
    MaskSize {
        /// Mask width, pixels.
        width: u32,
        /// Mask height, pixels.
        height: u32,
        /// Camera width, pixels.
        expected_width: u32,
        /// Camera height, pixels.
        expected_height: u32,
    },
    /// Two grids (or a grid and curves) made for different ground grids.
    #[error("{what} are on different ground grids")]
    GridMismatch {
        /// Which two.
        what: &'static str,
    },
    /// A pose with a NaN or infinite component.
    #[error("pose: {0}")]
    Pose(#[from] GeometryError),
    /// Reading the drive failed.
    #[error(transparent)]
    Drive(#[from] DriveError),
    /// Drawing the label that stands in for a prediction failed.
    #[error(transparent)]
    Label(#[from] LabelError),
    /// The intention prediction of a frame failed.
    #[error("frame {frame}: intention prediction failed: {message}")]
    Prediction {
        /// The frame.
        frame: usize,
        /// What went wrong.
        message: String,
    },
}

/// Everything one frame's motion generation produced, for the GUI to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Cells that see intention (paper Fig. (a), white).
    pub intention: Grid<bool>,
    /// Cells holding laser obstacles (paper Fig. (a), black).
    pub obstacles: Grid<bool>,
    /// The navigation score map (paper Fig. (b)).
    pub score_map: ScoreMap,
    /// All candidate curves with their scores (paper Fig. (c)).
    pub candidates: Vec<Candidate>,
    /// The best candidate (paper Fig. (d)).
    pub command: CurveChoice,
}

/// Motion generation for one camera and one configuration: the pixel→cell table and the
/// candidate arcs, built once.
#[derive(Debug, Clone)]
pub struct MotionPlanner {
    config: MotionConfig,
    projector: GroundProjector,
    curves: CurveSet,
}

impl MotionPlanner {
    /// Validates `config` and builds the table for `camera` and the arcs of `config.curves`.
    pub fn new(camera: &Camera, config: MotionConfig) -> Result<Self, MotionError> {
        let spec = GridSpec::from_config(&config)?;
        let projector = GroundProjector::new(camera, &spec)?;
        let curves = CurveSet::new(&spec, Resolution::of(&config)?, &config)?;
        Ok(Self { config, projector, curves })
    }

    /// The configuration.
    pub fn config(&self) -> &MotionConfig {
        &self.config
    }

    /// The ground grid.
    pub fn spec(&self) -> &GridSpec {
        self.projector.spec()
    }

    /// The camera's pixel→cell table.
    pub fn projector(&self) -> &GroundProjector {
        &self.projector
    }

    /// The candidate arcs.
    pub fn curves(&self) -> &CurveSet {
        &self.curves
    }

    /// The cells of one frame: intention from `mask` (camera size), obstacles from laser
    /// points in the vehicle frame.
    pub fn cells(
        &self,
        mask: &GrayImage,
        points_vehicle: &[Point3<f64>],
    ) -> Result<(Grid<bool>, Grid<bool>), MotionError> {
        let intention = self.projector.intention_cells(mask, Layout::RowMajor)?;
        let obstacles = obstacle_cells(points_vehicle, self.spec(), &self.config, Layout::RowMajor);
        Ok((intention, obstacles))
    }

    /// Motion generation for one frame.
    pub fn plan(&self, mask: &GrayImage, points_vehicle: &[Point3<f64>]) -> Result<Plan, MotionError> {
        let (intention, obstacles) = self.cells(mask, points_vehicle)?;
        self.plan_cells(intention, obstacles)
    }

    /// Motion generation for one frame from the laser's own scan (`None`: no scan, no
    /// obstacles), its obstacle cells through `lasers`, the drive laser's table over this
    /// planner's grid: the plan [`MotionPlanner::plan`] makes of the scan's points.
    pub fn plan_scan(
        &self,
        mask: &GrayImage,
        scan: Option<&LaserScan>,
        lasers: &LaserProjector,
    ) -> Result<Plan, MotionError> {
        if lasers.spec() != self.spec() {
            return Err(MotionError::GridMismatch { what: "the laser table and the planner" });
        }
        let intention = self.projector.intention_cells(mask, Layout::RowMajor)?;
        let obstacles = match scan {
            Some(scan) => lasers.obstacle_cells(scan, Layout::RowMajor),
            None => Grid::filled(*self.spec(), Layout::RowMajor, false),
        };
        self.plan_cells(intention, obstacles)
    }

    /// Motion generation from cells already on this planner's grid.
    pub fn plan_cells(&self, intention: Grid<bool>, obstacles: Grid<bool>) -> Result<Plan, MotionError> {
        let score_map = ScoreMap::new(&intention, &obstacles, &self.config)?;
        let (command, candidates) = self.curves.evaluate(&score_map)?;
        Ok(Plan { intention, obstacles, score_map, candidates, command })
    }
}
