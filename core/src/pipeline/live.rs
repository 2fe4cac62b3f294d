//! The pipeline of a drive rendered live (the GUI's live drive): each frame comes from the
//! simulator with its pose and laser points instead of from a recorded drive, and the network
//! is shown the planned route near the vehicle. It runs the networks of a recorded drive's
//! [`Pipeline`](super::Pipeline) on the same caches: the route's stream (each frame of the
//! window shows the route as that frame was shown it), the junction probe's stream per branch,
//! the e2e net's window and the motion planners.

use std::collections::VecDeque;
use std::sync::Arc;

use image::RgbImage;
use nalgebra::{Point2, Point3};
use web_time::Instant;

use super::cache::{CacheSizes, RouteKey};
use super::frame::{self, Planners, Viewpoint};
use super::networks::{Job, Networks};
use super::{
    BranchRoute, FrameView, Models, Request, RouteChoice, Stage, next_view_id, probe_results, slot_job, threshold,
};
use crate::geometry::{Camera, Pose2};
use crate::map::RoadMap;
use crate::motion::MotionConfig;
use crate::route::fake::JunctionSet;
use crate::route::local::{LocalRouteConfig, RoadLayer, route_window};

/// One frame rendered live.
pub struct LiveInput {
    /// Its index: 0, 1, 2, … along the live drive, one after another (another index starts
    /// the networks' windows afresh).
    pub frame: usize,
    /// The camera image.
    pub image: RgbImage,
    /// The vehicle's pose when it was rendered (map frame).
    pub pose: Pose2,
    /// The laser's points, vehicle frame.
    pub points: Vec<Point3<f64>>,
}

/// What a live frame asks of the pipeline.
#[derive(Debug, Clone)]
pub struct LiveRequest {
    /// The route being followed (map frame).
    pub route_m: Arc<Vec<Point2<f64>>>,
    /// The route point nearest the vehicle.
    pub route_index: usize,
    /// Number of candidate curves.
    pub resolution_n: usize,
    /// Whether to run the junction probe.
    pub probe: bool,
}

/// A live frame as the window of later frames reads it.
struct Seen {
    frame: usize,
    pose: Pose2,
    /// The route the network was shown (the planned route near the vehicle).
    route: RouteChoice,
    /// The branches of the junction ahead, as the network would be shown them.
    branches: Vec<BranchRoute>,
}

/// The live drive's pipeline.
pub struct LivePipeline {
    camera: Camera,
    map: Arc<RoadMap>,
    junctions: JunctionSet,
    roads: RoadLayer,
    route_config: LocalRouteConfig,
    nets: Networks,
    planners: Planners,
    /// The last frames, oldest first (as many as the longest window).
    seen: VecDeque<Seen>,
    /// Set when the route changed: the next frame's window shows the new route.
    new_route: bool,
}

/// The stream and route-image key of the live route (each frame's image is the route as that
/// frame was shown it).
fn live_key() -> RouteKey {
    RouteKey::of(&RouteChoice::Fake { name: "live".into(), points_m: Arc::new(Vec::new()) })
}

impl LivePipeline {
    /// A live pipeline on `map` (roads under the route image, junction branches) with
    /// `models`, for `camera`'s images.
    pub fn new(map: Arc<RoadMap>, models: Models, camera: Camera) -> Self {
        let size = (camera.width(), camera.height());
        Self {
            planners: Planners::new(camera.clone(), MotionConfig::default()),
            camera,
            junctions: JunctionSet::new(&map),
            roads: RoadLayer::new(&map),
            map,
            route_config: LocalRouteConfig::default(),
            nets: Networks::new(models, &CacheSizes::default(), size),
            seen: VecDeque::new(),
            new_route: false,
        }
    }

    /// The route changed: from the next frame on, its whole window is shown the new route
    /// (a window's work once), not the old one.
    pub fn route_changed(&mut self) {
        self.new_route = true;
    }

    /// Runs `input` through the networks and motion generation: the route near the vehicle,
    /// the junction probe when asked (and a junction is ahead), the e2e net.
    pub fn compute(&mut self, input: LiveInput, request: &LiveRequest) -> FrameView {
        let started = Instant::now();
        let mut stages = Vec::new();
        let lap = |stages: &mut Vec<(Stage, f64)>, stage: Stage| {
            let before: f64 = stages.iter().map(|(_, ms)| ms).sum();
            stages.push((stage, started.elapsed().as_secs_f64() * 1e3 - before));
        };
        let LiveInput { frame: t, image, pose, points } = input;
        let camera = Arc::new(image);
        self.nets.put_camera(t, camera.clone());
        lap(&mut stages, Stage::Camera);

        // What the network is shown: the route from a little behind to far ahead of the vehicle.
        let config = &self.route_config;
        let (route, index) = (&request.route_m, request.route_index.min(request.route_m.len().saturating_sub(1)));
        let piece = route_window(route, index, config.route_behind_m, config.route_ahead_m).to_vec();
        let shown = RouteChoice::Fake { name: "live".into(), points_m: Arc::new(piece) };
        let behind = frame::route_behind(route, index, config.route_behind_m);
        let branches = frame::branches_at(&self.map, &self.junctions, &pose, behind);
        let key = live_key();
        // Frames come one after another; any other frame starts the window afresh.
        let restart = self.seen.back().is_some_and(|s| s.frame + 1 != t);
        if restart {
            self.seen.clear();
            self.nets.streams.clear();
            self.nets.intentions.clear();
            self.nets.e2e_route = None;
        }
        if std::mem::take(&mut self.new_route) {
            // The window's frames are shown the new route and its branches from their poses.
            for seen in &mut self.seen {
                seen.route = shown.clone();
                seen.branches = branches.clone();
                self.nets.route_images.pop(&(key, seen.frame));
            }
            self.nets.streams.clear();
            self.nets.e2e_route = None;
        }
        let window = self.nets.window();
        self.seen.push_back(Seen { frame: t, pose, route: shown, branches: branches.clone() });
        while self.seen.len() > window.max(1) {
            self.seen.pop_front();
        }

        let mut jobs = vec![self.route_job(t)];
        let probing = request.probe && self.nets.generator.is_some();
        if probing {
            jobs.extend(branches.iter().map(|b| self.branch_job(t, b)));
        }
        let (roads, seen) = (&self.roads, &self.seen);
        let mut errors = self.nets.ensure_route_images(&jobs, |route, f| {
            let pose = seen.iter().find(|s| s.frame == f).map_or(pose, |s| s.pose);
            frame::route_image(roads, route, &Viewpoint::Pose(pose), config).map_err(|e| e.to_string())
        });
        let route_image = self.nets.route_images.peek(&(key, t)).cloned();
        lap(&mut stages, Stage::RouteImages);
        let predicted = if self.nets.generator.is_some() { &jobs[..] } else { &jobs[..0] };
        let (intentions, e2e) = self.nets.run(predicted, Some((key, t)));
        lap(&mut stages, Stage::Networks);

        let mut intentions = intentions.into_iter();
        let now = intentions.next().and_then(|r| r.map_err(|e| errors.push(e)).ok());
        let e2e_curvature_per_m = e2e.and_then(|r| r.map_err(|e| errors.push(e)).ok()).flatten();
        let laser_uv = frame::laser_in_image(&self.camera, &points);
        let (mut plan, mut probe) = (None, Vec::new());
        match self.planners.get(request.resolution_n) {
            Ok(planner) => {
                if let Some(intention) = &now {
                    plan = planner
                        .plan(&threshold(&intention.probability), &points)
                        .map_err(|e| errors.push(e.to_string()))
                        .ok();
                }
                if probing {
                    let results = probe_results(
                        planner,
                        &branches,
                        intentions.collect(),
                        &jobs[1..],
                        &self.nets.route_images,
                        &points,
                    );
                    probe = results.into_iter().filter_map(|r| r.map_err(|e| errors.push(e)).ok()).collect();
                }
            }
            Err(e) => errors.push(e.to_string()),
        }
        lap(&mut stages, Stage::Motion);
        FrameView {
            request: Request {
                frame: t,
                route: RouteChoice::Fake { name: "live".into(), points_m: request.route_m.clone() },
                resolution_n: request.resolution_n,
                delay_frames: 0,
                probe: request.probe,
                dropout_samples: None,
            },
            camera,
            label: None,
            label_corrected: false,
            probability: now.as_ref().map(|i| i.probability.clone()),
            spread: None,
            route_image,
            plan,
            delay_track_m: Vec::new(),
            human_curvature_per_m: None,
            e2e_curvature_per_m,
            laser_uv,
            junction: branches,
            probe,
            scores: None,
            latency_ms: started.elapsed().as_secs_f64() * 1e3,
            stages,
            errors,
            model: self.nets.model(),
            id: next_view_id(),
        }
    }

    /// The live route's job at `t`: each frame of the window shown the route it was shown.
    fn route_job(&self, t: usize) -> Job {
        let key = live_key();
        let shown = self.seen.iter().map(|s| (s.frame, s.route.clone(), key)).collect();
        Job { stream: key, frame: t, samples: None, shown }
    }

    /// The probe's job for `branch` at `t` (as a recorded drive's: [`slot_job`]).
    fn branch_job(&self, t: usize, branch: &BranchRoute) -> Job {
        slot_job(t, branch, self.seen.iter().map(|s| (s.frame, s.branches.as_slice())))
    }
}
