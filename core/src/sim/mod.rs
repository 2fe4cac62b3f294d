//! The drive simulator, the embedded default (docs/design.md#4-data): a world built from a road map,
//! a human-like driver along a planned route, the front camera rendered on the CPU, a
//! VLP-16-like laser, accurate poses and a noisy GPS track, written as native drive folders.

pub mod driver;
pub mod illumination;
pub mod laser;
pub mod noise;
pub mod render;
pub mod scenario;
pub mod split;
pub mod world;

use crate::drive::{
    CameraMeta, DriveError, DriveMeta, DriveWriter, GpsFix, LaserMeta, LaserScan, TimedPose, VehicleMeta,
};
use crate::driver::DriverConfig;
use crate::geometry::{Camera, GeometryError, Laser, Pose3};
use crate::map::{MapError, RoadMap};
use driver::{GpsConfig, Trajectory};
use illumination::Illumination;
use image::RgbImage;
use render::{Renderer, WorldRef};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;
use world::{World, WorldConfig};

pub use scenario::{DriveSpec, Scenario, plan_drives};

/// Why a simulation failed.
#[derive(Debug, Error)]
pub enum SimError {
    /// The map could not be read or routed on.
    #[error(transparent)]
    Map(#[from] MapError),
    /// Writing the drive failed.
    #[error(transparent)]
    Drive(#[from] DriveError),
    /// The configured camera or laser is invalid.
    #[error("simulator sensor configuration: {0}")]
    Geometry(#[from] GeometryError),
    /// The scenario cannot be made on this map.
    #[error("scenario: {0}")]
    Scenario(String),
    /// A world of a split could not be loaded (the message names it), or its drives' folder made.
    #[error("{0}")]
    World(String),
}

/// Everything that shapes a simulated drive except the route and seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimConfig {
    /// Time between frames, seconds (the paper: 0.3 s).
    pub frame_period_s: f64,
    /// Camera calibration (default: ZED left image size 648 × 314).
    pub camera: CameraMeta,
    /// Laser calibration (default: VLP-16).
    pub laser: LaserMeta,
    /// Vehicle footprint.
    pub vehicle: VehicleMeta,
    /// World contents.
    pub world: WorldConfig,
    /// Driver behaviour.
    pub driver: DriverConfig,
    /// GPS noise.
    pub gps: GpsConfig,
    /// JPEG quality of the frames, 1–100.
    pub jpeg_quality: u8,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            frame_period_s: 0.3,
            camera: (&Camera::default_front()).into(),
            laser: (&Laser::vlp16()).into(),
            vehicle: VehicleMeta { width_m: 1.8, length_m: 4.5 },
            world: WorldConfig::default(),
            driver: DriverConfig::default(),
            gps: GpsConfig::default(),
            jpeg_quality: 90,
        }
    }
}

impl SimConfig {
    /// The validated camera and laser.
    pub fn sensors(&self) -> Result<(Camera, Laser), GeometryError> {
        let meta = self.meta_template(&crate::map::GeoOrigin::default());
        Ok((meta.camera()?, meta.laser()?))
    }

    fn meta_template(&self, origin: &crate::map::GeoOrigin) -> DriveMeta {
        DriveMeta {
            format_version: crate::drive::FORMAT_VERSION,
            name: String::new(),
            frame_period_s: self.frame_period_s,
            camera: self.camera.clone(),
            laser: self.laser.clone(),
            vehicle: self.vehicle,
            map_origin: *origin,
            seed: None,
            preset: None,
        }
    }
}

/// A camera frame and its laser scan, rendered from one pose.
pub struct SensorFrame {
    /// Front camera image.
    pub image: RgbImage,
    /// Laser range image.
    pub scan: LaserScan,
}

/// Renders camera and laser for one pose; keeps the ground-tile cache between calls.
pub struct FrameRenderer<'w> {
    renderer: Renderer<'w>,
    laser: Laser,
    ego: Option<VehicleMeta>,
}

impl<'w> FrameRenderer<'w> {
    /// A renderer for the given sensors.
    pub fn new(world: impl Into<WorldRef<'w>>, camera: Camera, laser: Laser) -> Self {
        Self { renderer: Renderer::new(world, camera), laser, ego: None }
    }

    /// The world it draws.
    pub fn world(&self) -> &World {
        self.renderer.world()
    }

    /// Leaves out moving agents (whole, body and cabin together) that overlap the recording
    /// vehicle's footprint (1 m behind the origin to `length_m` − 1 m ahead, `width_m` across,
    /// plus a small margin): other road users would have braked, and sensors inside an
    /// agent's box see its inside.
    pub fn with_ego(mut self, vehicle: VehicleMeta) -> Self {
        self.ego = Some(vehicle);
        self
    }

    /// Camera image and laser scan at `pose` and world time `t_s`.
    pub fn render(&mut self, pose: &Pose3, t_s: f64, illumination: &Illumination, seed: u32) -> SensorFrame {
        let radius = render::DRAW_DISTANCE_M.max(self.laser.max_range_m() + 10.0);
        let planar = crate::geometry::Pose2::new(pose.x_m, pose.y_m, pose.yaw_rad);
        let world = self.renderer.world_ref().clone();
        let scene = world.scene_at_keeping(planar.position(), radius, t_s, |agent| {
            self.ego.as_ref().is_none_or(|ego| !agent.iter().any(|prism| overlaps_ego(prism, &planar, ego)))
        });
        let image = self.renderer.render_scene(&scene, pose, illumination, seed);
        let scan = laser::cast_scan(&self.laser, &scene, pose, seed ^ 0x1a5e);
        SensorFrame { image, scan }
    }
}

/// Margin around the recording vehicle within which agents are left out, metres: a little
/// more than touching, so a car stopped close ahead stays.
const EGO_MARGIN_M: f64 = 0.1;

/// Whether `prism` overlaps the vehicle footprint at `pose` (grown by [`EGO_MARGIN_M`]).
fn overlaps_ego(prism: &world::Prism, pose: &crate::geometry::Pose2, ego: &VehicleMeta) -> bool {
    let (x0, x1) = (-EGO_MARGIN_M - 1.0, ego.length_m + EGO_MARGIN_M - 1.0);
    let half = ego.width_m / 2.0 + EGO_MARGIN_M;
    let inside_box = |p: nalgebra::Point2<f64>| {
        let local = pose.inverse_transform_point(p);
        (x0..=x1).contains(&local.x) && local.y.abs() <= half
    };
    let corners = [(x0, -half), (x0, half), (x1, -half), (x1, half), ((x0 + x1) / 2.0, 0.0)]
        .map(|(x, y)| pose.transform_point(nalgebra::Point2::new(x, y)));
    prism.footprint.iter().any(|&p| inside_box(p)) || corners.iter().any(|&c| prism.contains(c))
}

/// Drives `spec.route` in `world` and writes the drive folder `out_dir` atomically.
/// `progress(done, total)` is called after every frame.
pub fn simulate_drive(
    world: &World,
    map: &RoadMap,
    config: &SimConfig,
    spec: &DriveSpec,
    out_dir: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<PathBuf, SimError> {
    let (camera, laser) = config.sensors()?;
    let trajectory = plan_trajectory(world, map, config, spec);
    if trajectory.poses.len() < 2 {
        return Err(SimError::Scenario(format!("drive {} is shorter than two frames", spec.name)));
    }
    let mut meta = config.meta_template(&map.origin);
    meta.name = spec.name.clone();
    meta.seed = Some(spec.seed);
    meta.preset = Some(spec.preset.name().to_string());
    let mut writer = DriveWriter::create(out_dir, &meta)?;
    writer.set_jpeg_quality(config.jpeg_quality);
    let illumination = spec.preset.illumination();
    let total = trajectory.poses.len();
    let frames = render_frames(world, &camera, &laser, &trajectory, spec, &illumination, config.vehicle);
    let mut done = 0;
    for batch in frames {
        for (i, frame) in batch {
            writer.push_frame(
                TimedPose { t_s: trajectory.times_s[i], pose: Pose3::planar(trajectory.poses[i]) },
                &frame.image,
                Some(&frame.scan),
            )?;
            let (lat_deg, lon_deg) = map.origin.to_geodetic(trajectory.gps_m[i]);
            writer.push_gps(GpsFix { t_s: trajectory.times_s[i], lat_deg, lon_deg, fix_quality: 1 })?;
            done += 1;
            progress(done, total);
        }
    }
    Ok(writer.finish(&spec.route.points_m)?)
}

/// The driven trajectory for a drive spec (no rendering).
pub fn plan_trajectory(world: &World, map: &RoadMap, config: &SimConfig, spec: &DriveSpec) -> Trajectory {
    driver::drive_route(
        world,
        map,
        &spec.route,
        &config.driver,
        &config.gps,
        config.frame_period_s,
        spec.max_frames,
        spec.seed,
    )
}

/// Renders the sensor frames of frame `i` of a trajectory exactly as `simulate_drive` does.
pub fn render_trajectory_frame(
    renderer: &mut FrameRenderer<'_>,
    trajectory: &Trajectory,
    spec: &DriveSpec,
    illumination: &Illumination,
    i: usize,
) -> SensorFrame {
    let t_world = trajectory.times_s[i] + spec.world_time_offset_s;
    renderer.render(&Pose3::planar(trajectory.poses[i]), t_world, illumination, frame_seed(spec.seed, i))
}

fn frame_seed(seed: u64, frame: usize) -> u32 {
    noise::hash32((seed as u32) ^ (seed >> 32) as u32 ^ (frame as u32).wrapping_mul(0x2c1b_3c6d))
}

/// Renders all frames in batches, in parallel where the `parallel` feature allows. Frames come
/// out in order; each worker keeps its own tile cache over a contiguous run of frames.
fn render_frames<'a>(
    world: &'a World,
    camera: &'a Camera,
    laser: &'a Laser,
    trajectory: &'a Trajectory,
    spec: &'a DriveSpec,
    illumination: &'a Illumination,
    vehicle: VehicleMeta,
) -> impl Iterator<Item = Vec<(usize, SensorFrame)>> + 'a {
    const BATCH: usize = 24;
    let total = trajectory.poses.len();
    #[cfg(feature = "parallel")]
    let workers = rayon::current_num_threads().max(1);
    #[cfg(not(feature = "parallel"))]
    let workers = 1;
    let mut renderers: Vec<FrameRenderer<'a>> =
        (0..workers).map(|_| FrameRenderer::new(world, camera.clone(), laser.clone()).with_ego(vehicle)).collect();
    (0..total.div_ceil(BATCH)).map(move |b| {
        let start = b * BATCH;
        let end = (start + BATCH).min(total);
        let per = (end - start).div_ceil(workers);
        let render_run = |(w, r): (usize, &mut FrameRenderer<'a>)| -> Vec<(usize, SensorFrame)> {
            let lo = (start + w * per).min(end);
            let hi = (lo + per).min(end);
            (lo..hi).map(|i| (i, render_trajectory_frame(r, trajectory, spec, illumination, i))).collect()
        };
        #[cfg(feature = "parallel")]
        let runs: Vec<Vec<(usize, SensorFrame)>> = {
            use rayon::prelude::*;
            renderers.par_iter_mut().enumerate().map(render_run).collect()
        };
        #[cfg(not(feature = "parallel"))]
        let runs: Vec<Vec<(usize, SensorFrame)>> = renderers.iter_mut().enumerate().map(render_run).collect();
        runs.into_iter().flatten().collect()
    })
}
