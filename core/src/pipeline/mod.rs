//! One frame of DeepGoal as the GUI, the web demo and `deepgoal bench-engine` run it: the
//! camera frame, its stored label, the route image of a route choice, the generator's
//! intention (streamed over the last k frames), the score map and candidate curves (fresh or
//! from an intention kept over a vision delay), the end-to-end baseline's command, the
//! junction ahead with its branches and, on request, the junction probe: the intention and
//! curve for every branch.
//!
//! [`Pipeline::compute`] is plain and synchronous. What a frame needs is cached by what it
//! depends on ([`cache`]), so playing forward costs one decode, one route image and one
//! encoder pass per route shown; the routes' predictions (the drive's and each probe branch)
//! and the e2e command run at once on the cores there are. [`Pipeline::slice`] does one small
//! piece of a frame's work, for callers without threads (the browser), who call it until it
//! returns false and then `compute`. [`FrameView::stages`] says where a frame's time went.

pub mod cache;
pub mod frame;
pub mod live;
mod networks;

use std::sync::Arc;

use image::{GrayImage, RgbImage};
use lru::LruCache;
use nalgebra::Point2;
use web_time::Instant;

use crate::drive::Drive;
use crate::eval::intention::{IntentionScores, score};
use crate::label::{Class, LabelConfig, LabelMap, Source as LabelSource, label_frame, read_label};
use crate::map::RoadMap;
use crate::motion::delay::DelayedIntention;
use crate::motion::{Layout, MotionConfig, MotionPlanner, Plan, human_curvature};
use crate::net::e2e::Control;
use crate::net::input::MASK_THRESHOLD;
use crate::net::stream::StreamingGenerator;
use crate::net::{E2eNet, Generator, ModelKind, Weights};
use crate::route::align::{DriveAlignment, Source, Window, align_drive};
use crate::route::fake::{Branch, JunctionSet};
use crate::route::local::{LocalRouteConfig, RoadLayer, RouteOffset};
pub use cache::{CacheSizes, Intention, RouteKey};
use networks::{Job, Networks, e2e_control, e2e_input, generator_input_from, on_route};

/// Which route the network is shown.
#[derive(Debug, Clone, PartialEq)]
pub enum RouteChoice {
    /// The drive's own route, aligned to the drive.
    Recorded,
    /// The recorded route displaced in the vehicle frame (a localization error).
    Offset(RouteOffset),
    /// A route fixed in the map frame: a junction preset or a polyline drawn on the map.
    Fake {
        /// What the user chose, for display ("left", "drawn").
        name: String,
        /// The route's points, map frame.
        points_m: Arc<Vec<Point2<f64>>>,
    },
}

impl RouteChoice {
    /// A short description.
    pub fn describe(&self) -> String {
        match self {
            RouteChoice::Recorded => "recorded route".into(),
            RouteChoice::Offset(o) => {
                format!("recorded, offset {:+.1} m, {:+.1} m, {:+.0}°", o.dx_m, o.dy_m, o.dyaw_rad.to_degrees())
            }
            RouteChoice::Fake { name, .. } => format!("fake route: {name}"),
        }
    }
}

/// One frame to compute.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// The frame.
    pub frame: usize,
    /// The route shown to the network.
    pub route: RouteChoice,
    /// Number of candidate curves (odd, 3–23).
    pub resolution_n: usize,
    /// Vision delay in frames: the intention is the one predicted this many frames ago.
    pub delay_frames: usize,
    /// Whether to run the junction probe (a prediction per branch more).
    pub probe: bool,
    /// Dropout samples of the intention (the paper's test-time sampling; the probe stays
    /// without); `None`: dropout off.
    pub dropout_samples: Option<usize>,
}

/// Seed of the pipeline's dropout samples (each frame's samples are the same every time).
const DROPOUT_SEED: u64 = 0x5a_3b1e;

impl Request {
    /// Frame `frame` with the recorded route, the default 7 curves, no delay, no probe and no
    /// dropout sampling.
    pub fn recorded(frame: usize) -> Self {
        Self {
            frame,
            route: RouteChoice::Recorded,
            resolution_n: 7,
            delay_frames: 0,
            probe: false,
            dropout_samples: None,
        }
    }
}

/// One way through the junction ahead.
#[derive(Debug, Clone, PartialEq)]
pub struct BranchRoute {
    /// The junction's map node.
    pub junction: usize,
    /// Which way.
    pub branch: Branch,
    /// Whether a road goes that way.
    pub on_road: bool,
    /// The route through it as the network sees it: the aligned route's last metres, then the
    /// branch (map frame).
    pub points_m: Arc<Vec<Point2<f64>>>,
}

impl BranchRoute {
    /// The branch as a route to show the network.
    pub fn route(&self) -> RouteChoice {
        RouteChoice::Fake { name: self.branch.name().into(), points_m: self.points_m.clone() }
    }

    /// Whether `other` is the same way through the same junction (seen from another frame).
    pub fn same_slot(&self, other: &BranchRoute) -> bool {
        self.junction == other.junction && self.branch == other.branch
    }
}

/// The junction probe's result for one branch.
#[derive(Debug, Clone)]
pub struct ProbeResult {
    /// Which way.
    pub branch: Branch,
    /// Whether a road goes that way.
    pub on_road: bool,
    /// The predicted intention mask, camera size.
    pub mask: Arc<GrayImage>,
    /// The route image shown.
    pub route_image: Arc<RgbImage>,
    /// Motion generation from that intention.
    pub plan: Option<Plan>,
}

/// A step of a frame's work, for [`FrameView::stages`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Stage {
    /// Decoding the camera frames of the window.
    Camera,
    /// The stored label (read or generated).
    Label,
    /// The laser scan, in the vehicle frame and in the image.
    Laser,
    /// Route images of every route shown, over the window.
    RouteImages,
    /// The generator on every route shown (the drive's and the probe's branches) and the
    /// e2e net, at once.
    Networks,
    /// Score maps and candidate curves (the drive's route, delayed or not, and each branch).
    Motion,
    /// The intention metrics against the label.
    Scores,
}

impl Stage {
    /// Every stage, in the order a frame runs them.
    pub const ALL: [Stage; 7] =
        [Stage::Camera, Stage::Label, Stage::Laser, Stage::RouteImages, Stage::Networks, Stage::Motion, Stage::Scores];

    /// Its name in tables and the profiler view.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Camera => "camera",
            Stage::Label => "label",
            Stage::Laser => "laser",
            Stage::RouteImages => "route images",
            Stage::Networks => "networks",
            Stage::Motion => "motion",
            Stage::Scores => "scores",
        }
    }
}

/// Everything the views draw for one frame.
#[derive(Debug, Clone)]
pub struct FrameView {
    /// What was asked.
    pub request: Request,
    /// The camera image.
    pub camera: Arc<RgbImage>,
    /// The stored label (corrected when the drive has one, else generated from the drive).
    pub label: Option<Arc<LabelMap>>,
    /// Whether `label` is a stored corrected label.
    pub label_corrected: bool,
    /// The network's intention probability at camera size, 0–255 (with dropout samples, their
    /// mean).
    pub probability: Option<Arc<GrayImage>>,
    /// With dropout samples, their standard deviation per pixel at camera size (0–255 for
    /// 0–0.5).
    pub spread: Option<Arc<GrayImage>>,
    /// The route image shown to the network.
    pub route_image: Option<Arc<RgbImage>>,
    /// Motion generation from the (possibly delayed) intention.
    pub plan: Option<Plan>,
    /// The vehicle's previous poses in the vehicle frame of now, during a delay.
    pub delay_track_m: Vec<Point2<f64>>,
    /// The demonstrated curvature, 1/m.
    pub human_curvature_per_m: Option<f64>,
    /// The end-to-end baseline's curvature, 1/m (moving frames only).
    pub e2e_curvature_per_m: Option<f64>,
    /// Laser points in the image: (u, v, range m).
    pub laser_uv: Vec<[f32; 3]>,
    /// The junction ahead's branches, when there is one.
    pub junction: Vec<BranchRoute>,
    /// The junction probe (when asked and a junction is ahead).
    pub probe: Vec<ProbeResult>,
    /// Intention metrics of the prediction against the label.
    pub scores: Option<IntentionScores>,
    /// Time to compute, milliseconds.
    pub latency_ms: f64,
    /// Milliseconds per stage, in the order they ran.
    pub stages: Vec<(Stage, f64)>,
    /// What went wrong, if anything (the rest is what could be computed).
    pub errors: Vec<String>,
    /// The generator that predicted, if any.
    pub model: Option<ModelKind>,
    /// Unique to this computation in the process: views key what they draw of a result by
    /// it (the camera image itself is shared by every result of its frame).
    pub id: u64,
}

/// A new [`FrameView::id`].
pub fn next_view_id() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// The models the pipeline runs.
#[derive(Clone, Default)]
pub struct Models {
    /// The intention generator (basic, lstm or pix2pix).
    pub generator: Option<Generator>,
    /// The end-to-end baseline.
    pub e2e: Option<E2eNet>,
}

impl Models {
    /// Loads a weight file into the slot its kind belongs to.
    pub fn load(&mut self, weights: &Weights) -> Result<ModelKind, crate::net::NetError> {
        if weights.kind == ModelKind::E2e {
            self.e2e = Some(E2eNet::from_weights(weights)?);
        } else {
            self.generator = Some(Generator::from_weights(weights)?);
        }
        Ok(weights.kind)
    }
}

/// How a pipeline is made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Options {
    /// The track the route is aligned to (poses, or the GPS fixes as a vehicle would have).
    pub source: Source,
    /// How much each cache keeps.
    pub caches: CacheSizes,
    /// Whether to find the junction ahead of every frame (the probe's branches).
    pub junctions: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self { source: Source::Poses, caches: CacheSizes::default(), junctions: true }
    }
}

/// The per-drive pipeline.
pub struct Pipeline {
    drive: Arc<Drive>,
    /// The junction branches ahead of each frame.
    branches: Arc<Vec<Vec<BranchRoute>>>,
    roads: RoadLayer,
    alignment: Option<DriveAlignment>,
    /// Why the drive's route could not be aligned, if it could not.
    route_error: Option<String>,
    route_config: LocalRouteConfig,
    planners: frame::Planners,
    /// The models and their caches of cameras, route images, streams and intentions.
    nets: Networks,
    labels: LruCache<usize, (Arc<LabelMap>, bool)>,
    /// Labels saved since the drive was opened, by frame (corrected).
    saved_labels: std::collections::HashMap<usize, Arc<LabelMap>>,
}

impl Pipeline {
    /// A pipeline for `drive` on `map` (roads under the route image, junction branches).
    pub fn new(drive: Arc<Drive>, map: Option<Arc<RoadMap>>, models: Models) -> Self {
        Self::with_options(drive, map, models, &Options::default())
    }

    /// [`Pipeline::new`] with the route aligned to another track, or caches of other sizes.
    pub fn with_options(drive: Arc<Drive>, map: Option<Arc<RoadMap>>, models: Models, options: &Options) -> Self {
        // A drive without a usable route shows no route image and no prediction.
        let (alignment, route_error) = match align_drive(&drive, options.source, Window::Full, 1.0) {
            Ok(alignment) => (Some(alignment), None),
            Err(e) => (None, Some(e.to_string())),
        };
        let sizes = options.caches;
        let roads = map.as_deref().map_or_else(RoadLayer::empty, RoadLayer::new);
        let route_config = LocalRouteConfig::default();
        let branches = match (map.as_deref().filter(|_| options.junctions), &alignment) {
            (Some(map), Some(alignment)) => {
                let junctions = JunctionSet::new(map);
                (0..drive.len())
                    .map(|t| branches_ahead(map, &junctions, alignment, &drive, t, route_config.route_behind_m))
                    .collect()
            }
            _ => Vec::new(),
        };
        let planners = frame::Planners::new(drive.camera().clone(), MotionConfig::default());
        let size = (drive.camera().width(), drive.camera().height());
        Self {
            nets: Networks::new(models, &sizes, size),
            drive,
            branches: Arc::new(branches),
            roads,
            alignment,
            route_error,
            route_config,
            planners,
            labels: cache::bounded(sizes.labels),
            saved_labels: std::collections::HashMap::new(),
        }
    }

    /// Replaces the models (every cached prediction goes).
    pub fn set_models(&mut self, models: Models) {
        self.nets.set_models(models);
    }

    /// Takes in labels saved since the drive was opened (frame, corrected label): they stand
    /// in for what the drive holds of those frames (a drive read into memory does not see the
    /// files written since), and the label cache forgets them.
    pub fn set_saved_labels(&mut self, labels: Vec<(usize, LabelMap)>) {
        for (frame, label) in labels {
            self.labels.pop(&frame);
            self.saved_labels.insert(frame, Arc::new(label));
        }
    }

    /// The drive.
    pub fn drive(&self) -> &Arc<Drive> {
        &self.drive
    }

    /// Why the drive's route could not be aligned to it (then no route image and no
    /// prediction is shown).
    pub fn route_error(&self) -> Option<&str> {
        self.route_error.as_deref()
    }

    /// The aligned route (map frame).
    pub fn route_m(&self) -> &[Point2<f64>] {
        self.alignment.as_ref().map_or(&[], |a| a.route_m.as_slice())
    }

    /// The branches of the junction ahead of frame `t`, as routes the network can be shown.
    pub fn junction(&self, t: usize) -> Vec<BranchRoute> {
        self.branches.get(t).cloned().unwrap_or_default()
    }

    /// The branches ahead of every frame (found once, when the pipeline is made).
    pub fn branches(&self) -> Arc<Vec<Vec<BranchRoute>>> {
        self.branches.clone()
    }

    /// The generator's kind, if there is one.
    pub fn model(&self) -> Option<ModelKind> {
        self.nets.model()
    }

    fn last_frame(&self) -> usize {
        self.drive.len().saturating_sub(1)
    }

    /// The decoded camera frame `f` (cached).
    pub fn camera(&mut self, f: usize) -> Result<Arc<RgbImage>, String> {
        if let Some(frame) = self.nets.cameras.get(&f) {
            return Ok(frame.image.clone());
        }
        let image = Arc::new(self.drive.frame_image(f).map_err(|e| e.to_string())?);
        self.nets.put_camera(f, image.clone());
        Ok(image)
    }

    /// Renders the route image of frame `f` for `route` (uncached).
    fn render_route(&self, route: &RouteChoice, f: usize) -> Result<RgbImage, String> {
        render_route(&self.roads, self.alignment.as_ref(), &self.drive, &self.route_config, route, f)
    }

    /// Renders, on every core, the route images `jobs` need over their windows that are not
    /// cached yet.
    fn ensure_route_images(&mut self, jobs: &[Job]) -> Vec<String> {
        let (roads, alignment, drive, config) = (&self.roads, self.alignment.as_ref(), &self.drive, &self.route_config);
        self.nets.ensure_route_images(jobs, |route, f| render_route(roads, alignment, drive, config, route, f))
    }

    /// The route image of frame `f` for `route` (cached).
    pub fn route_image(&mut self, route: &RouteChoice, f: usize) -> Result<Arc<RgbImage>, String> {
        let key = (RouteKey::of(route), f);
        if let Some(image) = self.nets.route_images.get(&key) {
            return Ok(image.clone());
        }
        let image = Arc::new(self.render_route(route, f)?);
        self.nets.route_images.put(key, image.clone());
        Ok(image)
    }

    /// The intention of frame `t` shown `route` and nothing else (no label, laser or motion):
    /// what `deepgoal predict` writes. `None` without a generator; an error where the drive
    /// has no route or a frame of the window cannot be read.
    pub fn intention(&mut self, t: usize, route: &RouteChoice) -> Result<Option<Intention>, String> {
        if self.nets.generator.is_none() {
            return Ok(None);
        }
        let job = Job::on_route(route, t, self.nets.window(), None);
        self.predict_one(&job).map(Some)
    }

    /// Decodes and renders what `job` needs, then runs it.
    fn predict_one(&mut self, job: &Job) -> Result<Intention, String> {
        for f in job.shown.iter().map(|(f, _, _)| *f) {
            // An earlier frame that does not decode is stood in for (`window_camera`).
            if let Err(e) = self.camera(f)
                && f == job.frame
            {
                return Err(e);
            }
        }
        if let Some(e) = self.ensure_route_images(std::slice::from_ref(job)).into_iter().next() {
            return Err(e);
        }
        let (mut intentions, _) = self.nets.run(std::slice::from_ref(job), None);
        intentions.remove(0)
    }

    /// The e2e net's command of frame `t` shown `route` (`None` without an e2e net).
    pub fn e2e_command(&mut self, t: usize, route: &RouteChoice) -> Result<Option<Control>, String> {
        if self.nets.e2e.is_none() {
            return Ok(None);
        }
        self.ready_window(t, route)?;
        let key = RouteKey::of(route);
        let Some(e2e) = &mut self.nets.e2e else { return Ok(None) };
        on_route(e2e, &mut self.nets.e2e_route, key);
        e2e_control(e2e, &self.nets.cameras, &self.nets.route_images, key, t).map(Some)
    }

    /// Decodes and renders what the window ending at `t` needs for `route`.
    fn ready_window(&mut self, t: usize, route: &RouteChoice) -> Result<(), String> {
        if self.alignment.is_none() {
            return Err("the drive has no route to show".into());
        }
        let job = Job::on_route(route, t, self.nets.window(), None);
        for f in job.shown.iter().map(|(f, _, _)| *f) {
            self.camera(f)?;
        }
        match self.ensure_route_images(std::slice::from_ref(&job)).into_iter().next() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// The probe's job for `branch` at frame `t`: its slot's stream, each frame of the window
    /// shown the branch as that frame saw it (the same junction's same branch; else `t`'s).
    fn branch_job(&self, t: usize, branch: &BranchRoute) -> Job {
        let window = (t.saturating_sub(self.nets.window() - 1)..=t)
            .map(|f| (f, self.branches.get(f).map_or(&[][..], Vec::as_slice)));
        slot_job(t, branch, window)
    }

    /// Does one small piece of `request`'s work ahead of [`Pipeline::compute`]: one frame of
    /// the drive's route's window that the generator (else the e2e net) has not encoded yet,
    /// its camera decoded and its route image rendered first. Returns whether it did any; once
    /// it returns false, `compute` has only the last frame's remaining work left. Errors are
    /// left for `compute` to report.
    pub fn slice(&mut self, request: &Request) -> bool {
        if self.alignment.is_none() {
            return false;
        }
        let t = request.frame.min(self.last_frame());
        let key = RouteKey::of(&request.route);
        if !self.nets.intentions.contains(&(key, t, request.dropout_samples))
            && let Some(generator) = self.nets.generator.clone()
        {
            let mut stream =
                self.nets.streams.pop(&key).unwrap_or_else(|| StreamingGenerator::shared(generator.clone()));
            let mut done = false;
            if let Some(f) = stream.missing_frames(t).first().copied()
                && self.camera(f).is_ok()
                && self.route_image(&request.route, f).is_ok()
            {
                let (kind, config) = (generator.kind(), generator.config().clone());
                let (cameras, route_images) = (&self.nets.cameras, &self.nets.route_images);
                done =
                    stream.warm(t, |g| generator_input_from(kind, &config, cameras, route_images, key, g)) == Ok(true);
            }
            self.nets.streams.put(key, stream);
            if done {
                return true;
            }
        }
        self.warm_e2e(&request.route, key, t)
    }

    /// Encodes one frame of the e2e net's window ending at `t` that is not cached yet.
    fn warm_e2e(&mut self, route: &RouteChoice, key: RouteKey, t: usize) -> bool {
        let Some(e2e) = &mut self.nets.e2e else { return false };
        on_route(e2e, &mut self.nets.e2e_route, key);
        let Some(f) = e2e.missing_frames(t).first().copied() else { return false };
        if self.camera(f).is_err() || self.route_image(route, f).is_err() {
            return false;
        }
        let Some(e2e) = &mut self.nets.e2e else { return false };
        let config = e2e.net().config().clone();
        let (cameras, route_images) = (&self.nets.cameras, &self.nets.route_images);
        e2e.warm(t, |f| e2e_input(&config, cameras, route_images, key, f)) == Ok(true)
    }

    /// The laser points of frame `t`, vehicle frame (none where it has no scan).
    pub fn laser_points(&self, t: usize) -> Vec<nalgebra::Point3<f64>> {
        laser_points(&self.drive, t)
    }

    /// Computes everything the views draw for `request`.
    pub fn compute(&mut self, request: &Request) -> FrameView {
        let started = Instant::now();
        let mut clock = Clock::new();
        let t = request.frame.min(self.last_frame());
        let mut errors = Vec::new();
        let window = self.nets.window();
        let delay = request.delay_frames.min(t);

        // Cameras of every window this frame reads: now's and, with a delay, then's.
        let first = t.saturating_sub(delay).saturating_sub(window - 1);
        let mut camera = None;
        for f in first..=t {
            match self.camera(f) {
                Ok(image) if f == t => camera = Some(image),
                Err(e) if f == t => errors.push(e),
                // An earlier frame that does not decode showed its error when it was played;
                // the window reads the next frame that does in its place.
                _ => {}
            }
        }
        let camera = camera.unwrap_or_else(|| {
            let (w, h) = (self.drive.camera().width(), self.drive.camera().height());
            Arc::new(RgbImage::new(w, h))
        });
        clock.lap(Stage::Camera);

        // The label and the laser scan need nothing of the rest: they run beside the route
        // images and the networks.
        let drive = self.drive.clone();
        let cached_label = match self.saved_labels.get(&t) {
            Some(saved) => Some((saved.clone(), true)),
            None => self.labels.get(&t).cloned(),
        };
        let side = move || {
            let clock = Instant::now();
            let label = cached_label.map_or_else(|| stored_label(&drive, t).map(|(m, c)| (Arc::new(m), c)), Ok);
            let label_ms = clock.elapsed().as_secs_f64() * 1e3;
            let points = laser_points(&drive, t);
            let laser_uv = frame::laser_in_image(drive.camera(), &points);
            (label, label_ms, points, laser_uv, clock.elapsed().as_secs_f64() * 1e3 - label_ms)
        };

        // The predictions this frame needs: the drive's route now (and a delay ago), and each
        // probe branch.
        let junction = self.junction(t);
        let key = RouteKey::of(&request.route);
        let has_route = self.alignment.is_some();
        let mut jobs = Vec::new();
        if has_route {
            jobs.push(Job::on_route(&request.route, t, window, request.dropout_samples));
            if delay > 0 {
                jobs.push(Job::on_route(&request.route, t - delay, window, request.dropout_samples));
            }
        }
        let probing = request.probe && has_route && self.nets.generator.is_some();
        if probing {
            for branch in &junction {
                jobs.push(self.branch_job(t, branch));
            }
        }
        let main = || {
            let clock = Instant::now();
            let errors = self.ensure_route_images(&jobs);
            let route_image = if has_route { self.nets.route_images.peek(&(key, t)).cloned() } else { None };
            let route_ms = clock.elapsed().as_secs_f64() * 1e3;
            let predicted = if self.nets.generator.is_some() { &jobs[..] } else { &[] };
            let networks = if has_route { self.nets.run(predicted, Some((key, t))) } else { (Vec::new(), None) };
            (errors, route_image, route_ms, networks, clock.elapsed().as_secs_f64() * 1e3 - route_ms)
        };
        let (
            (label, label_ms, points, laser_uv, laser_ms),
            (route_errors, route_image, route_ms, networks, networks_ms),
        ) = crate::parallel::join(side, main);
        let (label, label_corrected) = match label {
            Ok((l, c)) => {
                self.labels.put(t, (l.clone(), c));
                (Some(l), c)
            }
            Err(e) => {
                errors.push(e);
                (None, false)
            }
        };
        errors.extend(route_errors);
        let (intentions, e2e_curvature_per_m) = networks;
        clock.laps.extend([
            (Stage::Label, label_ms),
            (Stage::Laser, laser_ms),
            (Stage::RouteImages, route_ms),
            (Stage::Networks, networks_ms),
        ]);
        clock.restart();
        let e2e_curvature_per_m = match e2e_curvature_per_m {
            Some(Ok(c)) => c,
            Some(Err(e)) => {
                errors.push(e);
                None
            }
            None => None,
        };
        let mut intentions = intentions.into_iter();
        let now = intentions.next().and_then(|r| r.map_err(|e| errors.push(e)).ok());
        let then = if delay > 0 { intentions.next().and_then(|r| r.map_err(|e| errors.push(e)).ok()) } else { None };
        let branch_intentions: Vec<_> = intentions.collect();

        // Motion: from the intention of `delay_frames` ago, moved by odometry, with today's laser.
        let mut delay_track_m = Vec::new();
        let mut plan = None;
        let kept = if delay == 0 { now.as_ref() } else { then.as_ref() };
        let poses = self.drive.clone();
        let poses = poses.poses();
        let mut probe = Vec::new();
        match self.planners.get(request.resolution_n).map_err(|e| e.to_string()) {
            Ok(planner) => {
                if let Some(intention) = kept {
                    let mask = threshold(&intention.probability);
                    let result = if delay == 0 {
                        planner.plan(&mask, &points).map_err(|e| e.to_string())
                    } else {
                        let (past, now) = (&poses[t - delay].pose, &poses[t].pose);
                        planner
                            .projector()
                            .intention_cells(&mask, Layout::RowMajor)
                            .map_err(|e| e.to_string())
                            .and_then(|cells| DelayedIntention::new(&cells, past).map_err(|e| e.to_string()))
                            .and_then(|mut kept| {
                                for p in &poses[t - delay + 1..=t] {
                                    kept.record_pose(&p.pose).map_err(|e| e.to_string())?;
                                }
                                delay_track_m = kept.previous_positions_in(now);
                                kept.command_at(now, &points, planner).map_err(|e| e.to_string())
                            })
                    };
                    plan = result.map_err(|e| errors.push(e)).ok();
                }
                if probing {
                    let branch_jobs = &jobs[jobs.len() - junction.len()..];
                    let route_images = &self.nets.route_images;
                    probe = probe_results(planner, &junction, branch_intentions, branch_jobs, route_images, &points)
                        .into_iter()
                        .filter_map(|r| r.map_err(|e| errors.push(e)).ok())
                        .collect();
                }
            }
            Err(e) => errors.push(e),
        }
        clock.lap(Stage::Motion);

        let scores = match (&now, &label) {
            (Some(p), Some(l)) => Some(score(&threshold(&p.probability), &l.mask(Class::Intention))),
            _ => None,
        };
        let human_curvature_per_m = human_curvature(self.drive.poses(), t, self.planners.config().human_lookahead_m);
        clock.lap(Stage::Scores);
        FrameView {
            request: request.clone(),
            camera,
            label,
            label_corrected,
            probability: now.as_ref().map(|i| i.probability.clone()),
            spread: now.as_ref().and_then(|i| i.spread.clone()),
            route_image,
            plan,
            delay_track_m,
            human_curvature_per_m,
            e2e_curvature_per_m,
            laser_uv,
            junction,
            probe,
            scores,
            latency_ms: started.elapsed().as_secs_f64() * 1e3,
            stages: clock.laps,
            errors,
            model: self.model(),
            id: next_view_id(),
        }
    }

    /// The prediction and chosen curve of frame `t` shown `branch` (none without a
    /// generator): one branch of the probe, for callers that spread it over UI frames. An
    /// error names the branch ("probe left: …"), as the whole probe's do.
    pub fn probe_branch(
        &mut self,
        t: usize,
        branch: &BranchRoute,
        points: &[nalgebra::Point3<f64>],
        n: usize,
    ) -> Result<Option<ProbeResult>, String> {
        if self.nets.generator.is_none() {
            return Ok(None);
        }
        let job = self.branch_job(t, branch);
        let intention = self.predict_one(&job);
        let planner = self.planners.get(n).map_err(|e| format!("probe {}: {e}", branch.branch.name()))?;
        let jobs = std::slice::from_ref(&job);
        let mut results = probe_results(
            planner,
            std::slice::from_ref(branch),
            vec![intention],
            jobs,
            &self.nets.route_images,
            points,
        );
        results.remove(0).map(Some)
    }
}

/// The probe's job for `branch` at `t` over the window's frames (oldest first, each with the
/// branches ahead of it): the slot's stream, each frame shown the branch as that frame saw it,
/// and a frame that saw no such branch yet shown it as the nearest later frame that did. So
/// what a frame is shown is fixed once the frames after it are past, and the stream's
/// encodings stay right as the window moves on.
fn slot_job<'a>(t: usize, branch: &BranchRoute, window: impl Iterator<Item = (usize, &'a [BranchRoute])>) -> Job {
    let seen: Vec<(usize, Option<RouteChoice>)> = window
        .map(|(f, branches)| (f, branches.iter().find(|b| b.same_slot(branch)).map(BranchRoute::route)))
        .collect();
    let mut later = branch.route();
    let mut shown: Vec<_> = seen
        .into_iter()
        .rev()
        .map(|(f, then)| {
            if let Some(route) = then {
                later = route;
            }
            let key = RouteKey::of(&later);
            (f, later.clone(), key)
        })
        .collect();
    shown.reverse();
    Job { stream: RouteKey::slot(branch.junction, branch.branch), frame: t, samples: None, shown }
}

/// The junction probe's results at the last frame of `jobs` (one a branch of `junction`, with
/// its intention or why it has none): each branch's mask, planned with the laser `points`,
/// beside the route image the branch was shown.
fn probe_results(
    planner: &MotionPlanner,
    junction: &[BranchRoute],
    intentions: Vec<Result<Intention, String>>,
    jobs: &[Job],
    route_images: &LruCache<(RouteKey, usize), Arc<RgbImage>>,
    points: &[nalgebra::Point3<f64>],
) -> Vec<Result<ProbeResult, String>> {
    let branches: Vec<_> = junction.iter().zip(intentions).zip(jobs).collect();
    crate::parallel::map(&branches, |((branch, intention), job)| {
        let failed = |e: &str| format!("probe {}: {e}", branch.branch.name());
        let intention = intention.as_ref().map_err(|e| failed(e))?;
        let mask = threshold(&intention.probability);
        let plan = planner.plan(&mask, points).ok();
        let route_image = job
            .key_at(job.frame)
            .and_then(|key| route_images.peek(&(key, job.frame)))
            .cloned()
            .ok_or_else(|| failed("no route image"))?;
        Ok(ProbeResult { branch: branch.branch, on_road: branch.on_road, mask: Arc::new(mask), route_image, plan })
    })
}

/// The route image of frame `f` of `drive` for `route` (with `alignment`, the drive's route).
fn render_route(
    roads: &RoadLayer,
    alignment: Option<&DriveAlignment>,
    drive: &Drive,
    config: &LocalRouteConfig,
    route: &RouteChoice,
    f: usize,
) -> Result<RgbImage, String> {
    let alignment = alignment.ok_or("the drive has no route to show")?;
    let at = frame::Viewpoint::Drive { drive, alignment, frame: f };
    frame::route_image(roads, route, &at, config).map_err(|e| e.to_string())
}

/// The laser points of frame `t` of `drive`, vehicle frame (none where it has no scan).
fn laser_points(drive: &Drive, t: usize) -> Vec<nalgebra::Point3<f64>> {
    match drive.laser_scan(t) {
        Ok(Some(scan)) => scan.points_vehicle(drive.laser()),
        _ => Vec::new(),
    }
}

/// Milliseconds per stage of one frame.
struct Clock {
    last: Instant,
    laps: Vec<(Stage, f64)>,
}

impl Clock {
    fn new() -> Self {
        Self { last: Instant::now(), laps: Vec::new() }
    }

    /// Counts the next lap from now (after laps measured elsewhere).
    fn restart(&mut self) {
        self.last = Instant::now();
    }

    fn lap(&mut self, stage: Stage) {
        let now = Instant::now();
        self.laps.push((stage, (now - self.last).as_secs_f64() * 1e3));
        self.last = now;
    }
}

/// The branches of the junction ahead of frame `t`: the aligned route's last `behind_m` metres,
/// then each way through the junction.
fn branches_ahead(
    map: &RoadMap,
    junctions: &JunctionSet,
    alignment: &DriveAlignment,
    drive: &Drive,
    t: usize,
    behind_m: f64,
) -> Vec<BranchRoute> {
    let behind = frame::route_behind(&alignment.route_m, alignment.frame_route_index[t], behind_m);
    frame::branches_at(map, junctions, &drive.poses()[t].pose.to_pose2(), behind)
}

/// The stored label of `frame`: the drive's corrected label when it has one (true), else the
/// one generated from the demonstration and the laser (false).
pub fn stored_label(drive: &Drive, frame: usize) -> Result<(LabelMap, bool), String> {
    if let Some((map, provenance)) = read_label(drive, frame).map_err(|e| e.to_string())? {
        return Ok((map, provenance.source == LabelSource::Corrected));
    }
    label_frame(drive, frame, &LabelConfig::default()).map(|l| (l.map, false)).map_err(|e| e.to_string())
}

/// Probability (0–255) → mask (0 / 255) at the network's threshold.
pub fn threshold(probability: &GrayImage) -> GrayImage {
    let cut = (MASK_THRESHOLD * 255.0) as u8;
    let mut mask = probability.clone();
    mask.pixels_mut().for_each(|p| p.0[0] = if p.0[0] > cut { 255 } else { 0 });
    mask
}
