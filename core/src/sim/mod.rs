//! The drive simulator, the embedded default (docs/design.md#4-data): a world built from a road map,
//! a human-like driver along a planned route, the front camera rendered on the CPU, a
//! VLP-16-like laser, accurate poses and a noisy GPS track, written as native drive folders.

pub mod appearance;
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
use appearance::{Appearance, AppearanceConfig};
use driver::{GpsConfig, Trajectory};
use illumination::Illumination;
use image::RgbImage;
use render::{Look, Renderer, WorldRef};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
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
    /// Whether each drive draws its own look (off by default).
    pub appearance: AppearanceConfig,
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
            appearance: AppearanceConfig::default(),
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
            appearance: None,
        }
    }

    /// What drive `spec` is made with beyond its route: the configuration's camera, world,
    /// light and JPEG quality, or, with appearances on, those of the drive's own appearance.
    fn drive_setup(&self, spec: &DriveSpec) -> DriveSetup {
        match self.appearance.for_drive(spec.seed) {
            None => DriveSetup {
                camera: self.camera.clone(),
                world: self.world.clone(),
                illumination: spec.preset.illumination(),
                look: Look::default(),
                jpeg_quality: self.jpeg_quality,
                appearance: None,
            },
            Some(appearance) => DriveSetup {
                camera: appearance.camera(&self.camera),
                world: appearance.world_config(&self.world),
                illumination: appearance.illumination(spec.preset),
                look: appearance.look(),
                jpeg_quality: appearance.jpeg_quality,
                appearance: Some(appearance),
            },
        }
    }
}

/// One drive's camera, world contents, light, look and JPEG quality, and the appearance they
/// came from.
struct DriveSetup {
    camera: CameraMeta,
    world: WorldConfig,
    illumination: Illumination,
    look: Look,
    jpeg_quality: u8,
    appearance: Option<Appearance>,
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

    /// Paints the camera image with `look` instead of the default one.
    pub fn with_look(mut self, look: Look) -> Self {
        self.renderer = self.renderer.with_look(look);
        self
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
        // The scan beside the camera's bands: it reads nothing the renderer writes.
        let (renderer, sensor) = (&mut self.renderer, &self.laser);
        let (image, scan) = crate::parallel::join(
            || renderer.render_scene(&scene, pose, illumination, seed),
            || laser::cast_scan(sensor, &scene, pose, seed ^ 0x1a5e),
        );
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

/// The world drive `spec` is simulated in: `shared` (built from `config.world` and
/// `world_seed`), or, when the drive's appearance changes the world's contents, a world of its
/// own built from the same seed, so that a drive comes out the same whichever drives are made
/// beside it.
pub fn world_for_drive<'w>(
    shared: &'w World,
    map: &RoadMap,
    config: &SimConfig,
    spec: &DriveSpec,
    world_seed: u64,
) -> Cow<'w, World> {
    let wanted = config.drive_setup(spec).world;
    if shared.config == wanted { Cow::Borrowed(shared) } else { Cow::Owned(World::build(map, &wanted, world_seed)) }
}

/// Drives `spec.route` in `world` and writes the drive folder `out_dir` atomically.
/// With appearances on, `world` must be the drive's own ([`world_for_drive`]), and the drive
/// is rendered with the camera, light and look of its appearance, which its `drive.toml`
/// records. `progress(done, total)` is called after every frame.
pub fn simulate_drive(
    world: &World,
    map: &RoadMap,
    config: &SimConfig,
    spec: &DriveSpec,
    out_dir: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<PathBuf, SimError> {
    let setup = config.drive_setup(spec);
    if setup.appearance.is_some() && world.config != setup.world {
        return Err(SimError::Scenario(format!(
            "drive {}: the world was built with other contents than the drive's appearance asks for",
            spec.name
        )));
    }
    let mut meta = config.meta_template(&map.origin);
    meta.name = spec.name.clone();
    meta.seed = Some(spec.seed);
    meta.preset = Some(spec.preset.name().to_string());
    meta.camera = setup.camera.clone();
    meta.appearance = setup.appearance.as_ref().map(Appearance::to_table);
    let (camera, laser) = (meta.camera()?, meta.laser()?);
    let trajectory = plan_trajectory(world, map, config, spec);
    if trajectory.poses.len() < 2 {
        return Err(SimError::Scenario(format!("drive {} is shorter than two frames", spec.name)));
    }
    let mut writer = DriveWriter::create(out_dir, &meta)?;
    writer.set_jpeg_quality(setup.jpeg_quality);
    let total = trajectory.poses.len();
    let make_renderer =
        || FrameRenderer::new(world, camera.clone(), laser.clone()).with_ego(config.vehicle).with_look(setup.look);
    let frames = render_frames(make_renderer, &trajectory, spec, &setup.illumination);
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
/// out in order; each worker keeps its own renderer (from `make_renderer`), and so its own
/// tile cache, over a contiguous run of frames.
fn render_frames<'a>(
    make_renderer: impl Fn() -> FrameRenderer<'a>,
    trajectory: &'a Trajectory,
    spec: &'a DriveSpec,
    illumination: &'a Illumination,
) -> impl Iterator<Item = Vec<(usize, SensorFrame)>> + 'a {
    const BATCH: usize = 24;
    let total = trajectory.poses.len();
    #[cfg(feature = "parallel")]
    let workers = rayon::current_num_threads().max(1);
    #[cfg(not(feature = "parallel"))]
    let workers = 1;
    let mut renderers: Vec<FrameRenderer<'a>> = (0..workers).map(|_| make_renderer()).collect();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::Drive;
    use crate::map::layout::{GridSpec, grid_layout};
    use std::collections::BTreeMap;

    const WORLD_SEED: u64 = 4;

    fn randomized() -> SimConfig {
        SimConfig { appearance: AppearanceConfig { randomize: true }, ..SimConfig::default() }
    }

    /// Every file of a drive folder, by name.
    fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
        let mut out = BTreeMap::new();
        let mut stack = vec![dir.to_path_buf()];
        while let Some(folder) = stack.pop() {
            for entry in std::fs::read_dir(&folder).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    stack.push(path);
                } else {
                    out.insert(path.strip_prefix(dir).unwrap().display().to_string(), std::fs::read(&path).unwrap());
                }
            }
        }
        out
    }

    /// Simulates `spec` as `deepgoal simulate` does, in a world shared from `WORLD_SEED`.
    fn simulate(map: &RoadMap, config: &SimConfig, shared: &World, spec: &DriveSpec, out: &Path) -> Drive {
        let world = world_for_drive(shared, map, config, spec, WORLD_SEED);
        let dir = simulate_drive(&world, map, config, spec, &out.join(&spec.name), &mut |_, _| {}).unwrap();
        Drive::open(&dir).unwrap()
    }

    #[test]
    fn appearances_are_off_by_default_and_turned_on_by_randomize_in_the_configuration() {
        assert!(!SimConfig::default().appearance.randomize);
        let config: SimConfig = toml::from_str("jpeg_quality = 80\n[appearance]\nrandomize = true\n").unwrap();
        assert_eq!(config, SimConfig { jpeg_quality: 80, ..randomized() });
    }

    #[test]
    fn with_appearances_off_a_drive_has_the_configured_camera_and_records_no_appearance() {
        let map = grid_layout(&GridSpec::default());
        let config = SimConfig::default();
        let shared = World::build(&map, &config.world, WORLD_SEED);
        let spec = plan_drives(&map, Scenario::Random, 1, 2, Some(2), None).unwrap().remove(0);
        assert!(matches!(world_for_drive(&shared, &map, &config, &spec, WORLD_SEED), Cow::Borrowed(_)));
        let out = tempfile::tempdir().unwrap();
        let drive = simulate(&map, &config, &shared, &spec, out.path());
        assert_eq!(drive.meta().appearance, None);
        assert_eq!(drive.meta().camera, config.camera);
    }

    #[test]
    fn with_appearances_on_a_drive_records_the_appearance_of_its_seed_and_the_camera_it_was_rendered_with() {
        let map = grid_layout(&GridSpec::default());
        let config = randomized();
        let shared = World::build(&map, &config.world, WORLD_SEED);
        let spec = plan_drives(&map, Scenario::Random, 1, 2, Some(2), None).unwrap().remove(0);
        let out = tempfile::tempdir().unwrap();
        let drive = simulate(&map, &config, &shared, &spec, out.path());
        let table = drive.meta().appearance.as_ref().expect("an [appearance] table");
        let appearance = Appearance::from_table(table).unwrap();
        assert_eq!(appearance, Appearance::draw(spec.seed));
        assert_eq!(drive.meta().camera, appearance.camera(&config.camera));
        assert_ne!(drive.meta().camera, config.camera);
        assert_eq!(drive.camera(), &appearance.camera(&config.camera).to_camera().unwrap());

        let world = world_for_drive(&shared, &map, &config, &spec, WORLD_SEED);
        let trajectory = plan_trajectory(&world, &map, &config, &spec);
        let render = |look: Look, illumination: &Illumination| {
            let mut renderer = FrameRenderer::new(&*world, drive.camera().clone(), drive.laser().clone())
                .with_ego(config.vehicle)
                .with_look(look);
            render_trajectory_frame(&mut renderer, &trajectory, &spec, illumination, 0).image
        };
        let stored = drive.frame_image(0).unwrap();
        let mean_difference = |image: &RgbImage| {
            let sum: f64 = image.as_raw().iter().zip(stored.as_raw()).map(|(a, b)| f64::from(a.abs_diff(*b))).sum();
            sum / image.as_raw().len() as f64
        };
        let drawn = mean_difference(&render(appearance.look(), &appearance.illumination(spec.preset)));
        let plain = mean_difference(&render(Look::default(), &spec.preset.illumination()));
        assert!(drawn < 4.0, "the stored frame is the drawn look through JPEG: mean |Δ| {drawn:.2}");
        assert!(plain > 2.0 * drawn, "the default look differs more: mean |Δ| {plain:.2} against {drawn:.2}");
    }

    #[test]
    fn with_appearances_on_a_drive_comes_out_the_same_alone_as_after_another() {
        let map = grid_layout(&GridSpec::default());
        let config = randomized();
        let specs = plan_drives(&map, Scenario::Random, 2, 3, Some(2), None).unwrap();
        let (whole, alone) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let shared = World::build(&map, &config.world, WORLD_SEED);
        for spec in &specs {
            simulate(&map, &config, &shared, spec, whole.path());
        }
        let fresh = World::build(&map, &config.world, WORLD_SEED);
        simulate(&map, &config, &fresh, &specs[1], alone.path());
        let (a, b) = (files(&whole.path().join(&specs[1].name)), files(&alone.path().join(&specs[1].name)));
        assert!(a.len() > 3 && a == b, "drive {} differs between the whole set and alone", specs[1].name);
        let worlds = specs.iter().map(|s| world_for_drive(&shared, &map, &config, s, WORLD_SEED).into_owned());
        let [w0, w1]: [World; 2] = worlds.collect::<Vec<_>>().try_into().unwrap();
        assert_ne!(w0.crowns, w1.crowns, "each drive has trees of its own");
    }

    #[test]
    fn a_world_built_without_the_drives_appearance_is_refused() {
        let map = grid_layout(&GridSpec::default());
        let config = randomized();
        let shared = World::build(&map, &config.world, WORLD_SEED);
        let spec = plan_drives(&map, Scenario::Random, 1, 2, Some(2), None).unwrap().remove(0);
        let out = tempfile::tempdir().unwrap();
        let err = simulate_drive(&shared, &map, &config, &spec, &out.path().join("d"), &mut |_, _| {}).unwrap_err();
        assert!(err.to_string().contains("appearance"), "{err}");
        assert!(!out.path().join("d").exists());
    }
}
