//! What one frame of one route is made of, wherever it is computed: the route image of a
//! [`RouteChoice`] seen from a frame, the generator's input from the camera's planes and that
//! route image, the laser drawn in the image, the junction's branches as routes, and the
//! motion planners by number of curves. The streaming [`Pipeline`](super::Pipeline), the batch
//! evaluations (`eval`'s masks, `eval-branches`' trials) and the GUI's live drive build their
//! frames from these, so a frame is the same wherever it is made.

use std::sync::Arc;

use image::RgbImage;
use nalgebra::{Point2, Point3};

use super::{BranchRoute, RouteChoice};
use crate::drive::Drive;
use crate::geometry::{Camera, Pose2};
use crate::map::RoadMap;
use crate::motion::{MotionConfig, MotionError, MotionPlanner};
use crate::net::input::generator_input_from_planes;
use crate::net::ops::Tensor;
use crate::net::{ModelKind, NetConfig};
use crate::route::align::DriveAlignment;
use crate::route::fake::{FakeRouteConfig, JunctionSet, junction_choice, route_through};
use crate::route::local::{
    LocalRouteConfig, LocalRouteError, RoadLayer, RouteOffset, frame_route_image, render_local_route, route_window,
};

/// Where a route image is seen from.
#[derive(Debug, Clone, Copy)]
pub enum Viewpoint<'a> {
    /// Frame `frame` of a drive whose route is aligned to it: every route choice can be drawn.
    Drive {
        /// The drive.
        drive: &'a Drive,
        /// Its route, aligned.
        alignment: &'a DriveAlignment,
        /// The frame.
        frame: usize,
    },
    /// A vehicle pose alone (a frame rendered live): only a route fixed in the map frame.
    Pose(Pose2),
}

impl Viewpoint<'_> {
    /// The vehicle's planar pose.
    pub fn pose(&self) -> Pose2 {
        match self {
            Viewpoint::Drive { drive, frame, .. } => drive.poses()[*frame].pose.to_pose2(),
            Viewpoint::Pose(pose) => *pose,
        }
    }
}

/// The route image of `route` seen from `at`, with `roads` grey under it.
pub fn route_image(
    roads: &RoadLayer,
    route: &RouteChoice,
    at: &Viewpoint<'_>,
    config: &LocalRouteConfig,
) -> Result<RgbImage, LocalRouteError> {
    let recorded = |offset: &RouteOffset| match at {
        Viewpoint::Drive { drive, alignment, frame } => {
            frame_route_image(roads, alignment, drive, *frame, offset, config)
        }
        Viewpoint::Pose(_) => Err(LocalRouteError::NoRecordedRoute),
    };
    match route {
        RouteChoice::Recorded => recorded(&RouteOffset::default()),
        RouteChoice::Offset(offset) => recorded(offset),
        RouteChoice::Fake { points_m, .. } => {
            render_local_route(roads, points_m, &at.pose(), &RouteOffset::default(), config)
        }
    }
}

/// The generator's input of one frame: the camera's planes at `config`'s input size, then (but
/// for pix2pix, which reads the camera alone) the route image's.
pub fn generator_input(kind: ModelKind, config: &NetConfig, camera_planes: &[f32], route: &RgbImage) -> Tensor {
    if kind == ModelKind::Pix2pix {
        return Tensor::from_data(3, config.input_height, config.input_width, camera_planes.to_vec());
    }
    generator_input_from_planes(kind, config, camera_planes, route)
}

/// `points` (vehicle frame) that fall in `camera`'s image: (u, v, range on the ground, m).
pub fn laser_in_image(camera: &Camera, points: &[Point3<f64>]) -> Vec<[f32; 3]> {
    points
        .iter()
        .filter_map(|p| {
            let uv = camera.project_in_image(p)?;
            Some([uv.x as f32, uv.y as f32, p.coords.xy().norm() as f32])
        })
        .collect()
}

/// The ways through the junction ahead of `pose`, each as the network is shown it: `behind`
/// (the route's last metres up to the vehicle), then the branch. None without a junction ahead.
pub fn branches_at(map: &RoadMap, junctions: &JunctionSet, pose: &Pose2, behind: &[Point2<f64>]) -> Vec<BranchRoute> {
    branches_at_with(map, junctions, pose, behind, &FakeRouteConfig::default())
}

/// [`branches_at`] with junctions looked for as `fake` says (how far ahead, how long a branch).
pub fn branches_at_with(
    map: &RoadMap,
    junctions: &JunctionSet,
    pose: &Pose2,
    behind: &[Point2<f64>],
    fake: &FakeRouteConfig,
) -> Vec<BranchRoute> {
    let Some(choice) = junction_choice(map, junctions, pose, fake) else {
        return Vec::new();
    };
    let junction = choice.node;
    choice
        .routes
        .into_iter()
        .map(|r| BranchRoute {
            junction,
            branch: r.branch,
            on_road: r.on_road,
            points_m: Arc::new(route_through(behind, &r.points_m)),
        })
        .collect()
}

/// The route's last `behind_m` metres up to `index` (a point of `route_m`).
pub fn route_behind(route_m: &[Point2<f64>], index: usize, behind_m: f64) -> &[Point2<f64>] {
    route_window(route_m, index, behind_m, 0.0)
}

/// Motion planners for one camera, one per number of curves asked for, each made the first time.
pub struct Planners {
    camera: Camera,
    config: MotionConfig,
    made: Vec<(usize, MotionPlanner)>,
}

impl Planners {
    /// No planner yet, for `camera`, each made with `config` and its own number of curves.
    pub fn new(camera: Camera, config: MotionConfig) -> Self {
        Self { camera, config, made: Vec::new() }
    }

    /// The planner of `curves` curves.
    pub fn get(&mut self, curves: usize) -> Result<&MotionPlanner, MotionError> {
        let k = match self.made.iter().position(|(n, _)| *n == curves) {
            Some(k) => k,
            None => {
                let config = MotionConfig { curves, ..self.config.clone() };
                self.made.push((curves, MotionPlanner::new(&self.camera, config)?));
                self.made.len() - 1
            }
        };
        Ok(&self.made[k].1)
    }

    /// The motion configuration the planners share (but for the number of curves).
    pub fn config(&self) -> &MotionConfig {
        &self.config
    }
}
