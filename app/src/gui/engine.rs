//! What the GUI computes per frame, away from the UI thread: the camera frame, its label, the
//! route image of the chosen route, the network's intention, the score map and candidate
//! curves (fresh or from an intention kept over a vision delay), the end-to-end baseline's
//! command, the junction ahead with its branches and, on request, the junction probe.
//!
//! [`Engine::compute`] is plain and synchronous; [`Worker`] runs it on a thread natively
//! (latest request wins, stale ones are dropped), inline in tests, and in slices spread over UI
//! frames where there are no threads (wasm): [`Engine::slice`] encodes one missing frame of the
//! streaming window at a time, and `compute` runs once the window is warm.

use std::sync::Arc;

use web_time::Instant;

use deepgoal_core::drive::Drive;
use deepgoal_core::eval::intention::{IntentionScores, score};
use deepgoal_core::geometry::Pose2;
use deepgoal_core::label::{Class, LabelConfig, LabelMap, Source as LabelSource, label_frame, read_label};
use deepgoal_core::map::RoadMap;
use deepgoal_core::motion::delay::DelayedIntention;
use deepgoal_core::motion::{Layout, MotionConfig, MotionPlanner, Plan, human_curvature};
use deepgoal_core::net::input::{generator_input, image_planes, probability_image, sample_mean_spread};
use deepgoal_core::net::ops::Tensor;
use deepgoal_core::net::stream::{StreamingE2e, StreamingGenerator};
use deepgoal_core::net::{E2eNet, Generator, ModelKind, NetConfig, Weights};
use deepgoal_core::route::align::{DriveAlignment, Source, Window, align_drive};
use deepgoal_core::route::fake::{Branch, FakeRouteConfig, JunctionSet, junction_choice};
use deepgoal_core::route::local::{
    LocalRouteConfig, RoadLayer, RouteOffset, frame_route_image, render_local_route, route_window,
};
use image::{GrayImage, RgbImage};
use nalgebra::Point2;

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
    /// Whether to run the junction probe (three predictions more).
    pub probe: bool,
    /// Dropout samples of the intention (the paper's test-time sampling; the probe stays
    /// without); `None`: dropout off.
    pub dropout_samples: Option<usize>,
}

/// Seed of the GUI's dropout samples (each frame's samples are the same every time).
const DROPOUT_SEED: u64 = 0x5a_3b1e;

impl Request {
    /// Frame `frame` with the recorded route, the default 7 curves, no delay, no probe and no
    /// dropout sampling.
    #[cfg(test)]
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
    /// Which way.
    pub branch: Branch,
    /// Whether a road goes that way.
    pub on_road: bool,
    /// The route through it as the network sees it: the aligned route's last metres, then the
    /// branch (map frame).
    pub points_m: Arc<Vec<Point2<f64>>>,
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
    /// What went wrong, if anything (the rest is what could be computed).
    pub errors: Vec<String>,
    /// The generator that predicted, if any.
    pub model: Option<ModelKind>,
}

/// The models the engine runs.
#[derive(Clone)]
pub struct Models {
    /// The intention generator (basic, lstm or pix2pix).
    pub generator: Option<Generator>,
    /// The end-to-end baseline.
    pub e2e: Option<E2eNet>,
}

impl Models {
    /// The shipped models embedded in the binary: cgan_lstm (else cgan_basic) and e2e.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn shipped() -> Self {
        let generator = ["lstm", "basic"]
            .into_iter()
            .find_map(crate::demo::shipped_weights)
            .and_then(Result::ok)
            .and_then(|w| Generator::from_weights(&w).ok());
        let e2e = crate::demo::shipped_weights("e2e").and_then(Result::ok).and_then(|w| E2eNet::from_weights(&w).ok());
        Self { generator, e2e }
    }

    /// None: the web build embeds no weights (it fetches them).
    #[cfg(target_arch = "wasm32")]
    pub fn shipped() -> Self {
        Self { generator: None, e2e: None }
    }

    /// Loads a weight file into the slot its kind belongs to.
    pub fn load(&mut self, weights: &Weights) -> anyhow::Result<ModelKind> {
        if weights.kind == ModelKind::E2e {
            self.e2e = Some(E2eNet::from_weights(weights)?);
        } else {
            self.generator = Some(Generator::from_weights(weights)?);
        }
        Ok(weights.kind)
    }
}

/// The per-drive computation.
pub struct Engine {
    drive: Arc<Drive>,
    /// The junction branches ahead of each frame.
    branches: Arc<Vec<Vec<BranchRoute>>>,
    roads: RoadLayer,
    alignment: Option<DriveAlignment>,
    generator: Option<StreamingGenerator>,
    e2e: Option<StreamingE2e>,
    /// The route the streaming caches were filled with.
    cached_route: Option<RouteChoice>,
    planners: Vec<(usize, MotionPlanner)>,
    route_config: LocalRouteConfig,
    motion: MotionConfig,
}

impl Engine {
    /// An engine for `drive` on `map` (roads under the route image, junction presets).
    pub fn new(drive: Arc<Drive>, map: Option<Arc<RoadMap>>, models: Models) -> Self {
        // A drive without a usable route shows no route image and no prediction.
        let alignment = align_drive(&drive, Source::Poses, Window::Full, 1.0).ok();
        let roads = map.as_deref().map_or_else(RoadLayer::empty, RoadLayer::new);
        let route_config = LocalRouteConfig::default();
        let branches = match (map.as_deref(), &alignment) {
            (Some(map), Some(alignment)) => {
                let junctions = JunctionSet::new(map);
                (0..drive.len())
                    .map(|t| branches_ahead(map, &junctions, alignment, &drive, t, route_config.route_behind_m))
                    .collect()
            }
            _ => Vec::new(),
        };
        let mut engine = Self {
            drive,
            branches: Arc::new(branches),
            roads,
            alignment,
            generator: None,
            e2e: None,
            cached_route: None,
            planners: Vec::new(),
            route_config,
            motion: MotionConfig::default(),
        };
        engine.set_models(models);
        engine
    }

    /// Replaces the models.
    pub fn set_models(&mut self, models: Models) {
        self.generator = models.generator.map(StreamingGenerator::new);
        self.e2e = models.e2e.map(StreamingE2e::new);
        self.cached_route = None;
    }

    /// The aligned route (map frame).
    pub fn route_m(&self) -> &[Point2<f64>] {
        self.alignment.as_ref().map_or(&[], |a| a.route_m.as_slice())
    }

    #[allow(clippy::expect_used, reason = "just pushed")]
    fn planner(&mut self, n: usize) -> Result<&MotionPlanner, String> {
        if let Some(k) = self.planners.iter().position(|(m, _)| *m == n) {
            return Ok(&self.planners[k].1);
        }
        let mut config = self.motion.clone();
        config.curves = n;
        let planner = MotionPlanner::new(self.drive.camera(), config).map_err(|e| e.to_string())?;
        self.planners.push((n, planner));
        Ok(&self.planners.last().expect("just pushed").1)
    }

    fn pose(&self, frame: usize) -> Pose2 {
        self.drive.poses()[frame].pose.to_pose2()
    }

    /// The route image of frame `f` for `route`.
    fn route_image(&self, route: &RouteChoice, f: usize) -> Result<RgbImage, String> {
        let alignment = self.alignment.as_ref().ok_or("the drive has no route to show")?;
        let config = &self.route_config;
        let result = match route {
            RouteChoice::Recorded => {
                frame_route_image(&self.roads, alignment, &self.drive, f, &RouteOffset::default(), config)
            }
            RouteChoice::Offset(offset) => frame_route_image(&self.roads, alignment, &self.drive, f, offset, config),
            RouteChoice::Fake { points_m, .. } => {
                render_local_route(&self.roads, points_m, &self.pose(f), &RouteOffset::default(), config)
            }
        };
        result.map_err(|e| e.to_string())
    }

    /// The branches of the junction ahead of frame `t`, as routes the network can be shown.
    pub fn junction(&self, t: usize) -> Vec<BranchRoute> {
        self.branches.get(t).cloned().unwrap_or_default()
    }

    /// The branches ahead of every frame (found once, when the engine is made).
    pub fn branches(&self) -> Arc<Vec<Vec<BranchRoute>>> {
        self.branches.clone()
    }

    /// Forgets the streaming caches when the route shown changes (their inputs change).
    fn use_route(&mut self, route: &RouteChoice) {
        if self.cached_route.as_ref() != Some(route) {
            if let Some(g) = &mut self.generator {
                g.clear();
            }
            if let Some(e) = &mut self.e2e {
                e.clear();
            }
            self.cached_route = Some(route.clone());
        }
    }

    /// Does one slice of `request`'s work ahead of [`Engine::compute`]: encodes one frame of the
    /// generator's (else the e2e net's) window that is not cached yet. Returns whether it did
    /// any; once it returns false, `compute` has only the last frame's remaining work left.
    /// Errors are left for `compute` to report.
    pub fn slice(&mut self, request: &Request) -> bool {
        if self.alignment.is_none() {
            return false;
        }
        let t = request.frame.min(self.drive.len().saturating_sub(1));
        self.use_route(&request.route);
        let route = &request.route;
        if let Some(mut generator) = self.generator.take() {
            let (kind, config) = (generator.generator().kind(), generator.generator().config().clone());
            let done = generator.warm(t, |f| self.generator_input_of(kind, &config, route, f));
            self.generator = Some(generator);
            if done == Ok(true) {
                return true;
            }
        }
        if let Some(mut e2e) = self.e2e.take() {
            let config = e2e.net().config().clone();
            let done = e2e.warm(t, |f| self.e2e_input_of(&config, route, f));
            self.e2e = Some(e2e);
            if done == Ok(true) {
                return true;
            }
        }
        false
    }

    /// The generator's input of frame `f` shown `route`.
    fn generator_input_of(
        &self,
        kind: ModelKind,
        config: &NetConfig,
        route: &RouteChoice,
        f: usize,
    ) -> Result<Tensor, String> {
        let camera = self.drive.frame_image(f).map_err(|e| e.to_string())?;
        // pix2pix reads no route: draw none.
        let route_image = if kind == ModelKind::Pix2pix { camera.clone() } else { self.route_image(route, f)? };
        Ok(generator_input(kind, config, &camera, &route_image))
    }

    /// The e2e net's (camera, route) planes of frame `f` shown `route`.
    fn e2e_input_of(&self, config: &NetConfig, route: &RouteChoice, f: usize) -> Result<(Tensor, Tensor), String> {
        let camera = self.drive.frame_image(f).map_err(|e| e.to_string())?;
        let route_image = self.route_image(route, f)?;
        Ok((image_planes(&camera, config), image_planes(&route_image, config)))
    }

    /// The intention probability of `frame` for `route`, camera size.
    /// The intention probability of `frame` under `route` at camera size: one pass without
    /// dropout, or the mean of `samples` dropout samples with their spread.
    fn probability(
        &mut self,
        frame: usize,
        route: &RouteChoice,
        samples: Option<usize>,
    ) -> Result<Option<(GrayImage, Option<GrayImage>)>, String> {
        if self.alignment.is_none() {
            return Ok(None);
        }
        self.use_route(route);
        let Some(mut generator) = self.generator.take() else { return Ok(None) };
        let (kind, config) = (generator.generator().kind(), generator.generator().config().clone());
        let input_of = |f| self.generator_input_of(kind, &config, route, f);
        let result = match samples {
            None => generator.predict(frame, input_of).map(|p| (p, None)),
            Some(n) => generator.predict_samples(frame, input_of, n.max(1), DROPOUT_SEED).and_then(|samples| {
                let (mean, spread) = sample_mean_spread(&samples).ok_or_else(|| "no dropout samples".to_string())?;
                Ok((mean, Some(spread)))
            }),
        };
        self.generator = Some(generator);
        let (w, h) = (self.drive.camera().width(), self.drive.camera().height());
        result.map(|(p, spread)| {
            // 0.5, the largest spread of a probability, shows as 255.
            let spread = spread.map(|mut s| {
                s.data.iter_mut().for_each(|v| *v *= 2.0);
                probability_image(&s, w, h)
            });
            Some((probability_image(&p, w, h), spread))
        })
    }

    fn e2e_curvature(&mut self, frame: usize, route: &RouteChoice) -> Result<Option<f64>, String> {
        let Some(mut e2e) = self.e2e.take() else { return Ok(None) };
        let config = e2e.net().config().clone();
        let result = e2e.predict(frame, |f| self.e2e_input_of(&config, route, f));
        self.e2e = Some(e2e);
        Ok(result?.curvature_per_m().map(f64::from))
    }

    fn laser_points(&self, frame: usize) -> Vec<nalgebra::Point3<f64>> {
        match self.drive.laser_scan(frame) {
            Ok(Some(scan)) => scan.points_vehicle(self.drive.laser()),
            _ => Vec::new(),
        }
    }

    /// Computes everything the views draw for `request`.
    pub fn compute(&mut self, request: &Request) -> FrameView {
        let started = Instant::now();
        let t = request.frame.min(self.drive.len().saturating_sub(1));
        let mut errors = Vec::new();
        let mut keep = |r: Result<(), String>| {
            if let Err(e) = r {
                errors.push(e);
            }
        };
        let camera = match self.drive.frame_image(t) {
            Ok(image) => image,
            Err(e) => {
                let (w, h) = (self.drive.camera().width(), self.drive.camera().height());
                keep(Err(e.to_string()));
                RgbImage::new(w, h)
            }
        };
        let (label, label_corrected) = match stored_label(&self.drive, t) {
            Ok((l, c)) => (Some(l), c),
            Err(e) => {
                keep(Err(e));
                (None, false)
            }
        };
        let route_image = match self.alignment {
            Some(_) => self.route_image(&request.route, t).map_err(|e| keep(Err(e))).ok(),
            None => None,
        };
        let (probability, spread) =
            match self.probability(t, &request.route, request.dropout_samples).map_err(|e| keep(Err(e))) {
                Ok(Some((p, spread))) => (Some(p), spread),
                _ => (None, None),
            };
        let points = self.laser_points(t);

        // Motion: from the intention of `delay_frames` ago, moved by odometry, with today's laser.
        let mut plan = None;
        let mut delay_track_m = Vec::new();
        let delay = request.delay_frames.min(t);
        let delayed_probability = if delay == 0 {
            probability.clone()
        } else {
            let past = self.probability(t - delay, &request.route, request.dropout_samples);
            past.map_err(|e| keep(Err(e))).ok().flatten().map(|(p, _)| p)
        };
        if let Some(p) = &delayed_probability {
            let mask = threshold(p);
            let drive = self.drive.clone();
            let poses = drive.poses();
            let result = self.planner(request.resolution_n).and_then(|planner| {
                if delay == 0 {
                    return planner.plan(&mask, &points).map_err(|e| e.to_string());
                }
                let (past, now) = (&poses[t - delay].pose, &poses[t].pose);
                let cells = planner.projector().intention_cells(&mask, Layout::RowMajor);
                let mut kept =
                    DelayedIntention::new(&cells.map_err(|e| e.to_string())?, past).map_err(|e| e.to_string())?;
                for p in &poses[t - delay + 1..=t] {
                    kept.record_pose(&p.pose).map_err(|e| e.to_string())?;
                }
                delay_track_m = kept.previous_positions_in(now);
                kept.command_at(now, &points, planner).map_err(|e| e.to_string())
            });
            plan = result.map_err(|e| keep(Err(e))).ok();
        }
        let e2e_curvature_per_m = self.e2e_curvature(t, &request.route).map_err(|e| keep(Err(e))).ok().flatten();
        let human_curvature_per_m = human_curvature(self.drive.poses(), t, self.motion.human_lookahead_m);
        let camera_model = self.drive.camera();
        let laser_uv = points
            .iter()
            .filter_map(|p| {
                let uv = camera_model.project_in_image(p)?;
                Some([uv.x as f32, uv.y as f32, p.coords.xy().norm() as f32])
            })
            .collect();
        let junction = self.junction(t);
        let probe =
            if request.probe { self.probe(t, &junction, &points, request.resolution_n, &mut keep) } else { Vec::new() };
        let scores = match (&probability, &label) {
            (Some(p), Some(l)) => Some(score(&threshold(p), &l.mask(Class::Intention))),
            _ => None,
        };
        FrameView {
            request: request.clone(),
            camera: Arc::new(camera),
            label: label.map(Arc::new),
            label_corrected,
            probability: probability.map(Arc::new),
            spread: spread.map(Arc::new),
            route_image: route_image.map(Arc::new),
            plan,
            delay_track_m,
            human_curvature_per_m,
            e2e_curvature_per_m,
            laser_uv,
            junction,
            probe,
            scores,
            latency_ms: started.elapsed().as_secs_f64() * 1e3,
            errors,
            model: self.generator.as_ref().map(|g| g.generator().kind()),
        }
    }

    /// The prediction and chosen curve for each branch of the junction at `t`.
    fn probe(
        &mut self,
        t: usize,
        junction: &[BranchRoute],
        points: &[nalgebra::Point3<f64>],
        n: usize,
        keep: &mut impl FnMut(Result<(), String>),
    ) -> Vec<ProbeResult> {
        let mut out = Vec::new();
        for branch in junction {
            match self.probe_branch(t, branch, points, n) {
                Ok(Some(r)) => out.push(r),
                Ok(None) => {}
                Err(e) => keep(Err(format!("probe {}: {e}", branch.branch.name()))),
            }
        }
        out
    }

    /// The prediction and chosen curve of frame `t` shown `branch` (none without a generator).
    fn probe_branch(
        &mut self,
        t: usize,
        branch: &BranchRoute,
        points: &[nalgebra::Point3<f64>],
        n: usize,
    ) -> Result<Option<ProbeResult>, String> {
        let Some(generator) = self.generator.as_ref().map(|g| g.generator().clone()) else { return Ok(None) };
        let (kind, config) = (generator.kind(), generator.config().clone());
        let window = t.saturating_sub(generator.window() - 1)..=t;
        let route = RouteChoice::Fake { name: branch.branch.name().into(), points_m: branch.points_m.clone() };
        let mut inputs = Vec::new();
        let mut shown = None;
        for f in window {
            let camera = self.drive.frame_image(f).map_err(|e| e.to_string())?;
            let route_image = self.route_image(&route, f)?;
            inputs.push(generator_input(kind, &config, &camera, &route_image));
            shown = Some(route_image);
        }
        let (w, h) = (self.drive.camera().width(), self.drive.camera().height());
        let mask = threshold(&probability_image(&generator.predict(&inputs, None), w, h));
        let plan = self.planner(n)?.plan(&mask, points).ok();
        Ok(Some(ProbeResult {
            branch: branch.branch,
            on_road: branch.on_road,
            mask: Arc::new(mask),
            route_image: Arc::new(shown.ok_or("an empty window")?),
            plan,
        }))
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
    let pose = drive.poses()[t].pose.to_pose2();
    let Some(choice) = junction_choice(map, junctions, &pose, &FakeRouteConfig::default()) else {
        return Vec::new();
    };
    let behind = route_window(&alignment.route_m, alignment.frame_route_index[t], behind_m, 0.0);
    choice
        .routes
        .into_iter()
        .map(|r| {
            let mut points = behind.to_vec();
            points.extend(r.points_m.iter().skip(1).copied());
            BranchRoute { branch: r.branch, on_road: r.on_road, points_m: Arc::new(points) }
        })
        .collect()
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
    let cut = (deepgoal_core::net::input::MASK_THRESHOLD * 255.0) as u8;
    let mut mask = probability.clone();
    mask.pixels_mut().for_each(|p| p.0[0] = if p.0[0] > cut { 255 } else { 0 });
    mask
}

/// How the app runs its engine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compute {
    /// On a worker thread (the desktop).
    Thread,
    /// On the UI thread, at once (tests).
    #[cfg_attr(target_arch = "wasm32", allow(dead_code))]
    Inline,
    /// On the UI thread, one slice per UI frame (the browser: no threads).
    #[cfg_attr(not(any(test, target_arch = "wasm32")), allow(dead_code))]
    Sliced,
}

/// Runs the engine: on a thread natively, inline in tests, in slices where there are no threads.
pub enum Worker {
    /// A thread; the newest request wins.
    Thread {
        /// Requests to the thread.
        to: std::sync::mpsc::Sender<Job>,
        /// Results from it.
        from: std::sync::mpsc::Receiver<FrameView>,
    },
    /// Computed when asked, on the caller's thread.
    Inline {
        /// The engine.
        engine: Box<Engine>,
        /// The result of the last request.
        ready: Option<Box<FrameView>>,
    },
    /// Computed a slice per [`Worker::receive`] call, on the caller's thread.
    Sliced {
        /// The engine.
        engine: Box<Engine>,
        /// The newest request not computed yet.
        pending: Option<Request>,
        /// A frame shown without its junction probe yet, with the probe's next branch.
        probing: Option<(Box<FrameView>, usize)>,
    },
}

/// What the worker thread is asked to do.
pub enum Job {
    /// Compute a frame.
    Frame(Request),
    /// Replace the models.
    Models(Box<Models>),
}

impl Worker {
    /// A worker thread around `engine`; `wake` is called after each result.
    pub fn spawn(mut engine: Engine, wake: impl Fn() + Send + 'static) -> Self {
        let (to, jobs) = std::sync::mpsc::channel::<Job>();
        let (results, from) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            while let Ok(job) = jobs.recv() {
                let mut pending = Some(job);
                let mut frame = None;
                // Drain: apply every model change, keep only the newest frame request.
                while let Some(job) = pending.take().or_else(|| jobs.try_recv().ok()) {
                    match job {
                        Job::Frame(r) => frame = Some(r),
                        Job::Models(m) => engine.set_models(*m),
                    }
                }
                if let Some(request) = frame {
                    if results.send(engine.compute(&request)).is_err() {
                        break;
                    }
                    wake();
                }
            }
        });
        Worker::Thread { to, from }
    }

    /// A worker that computes on the caller's thread.
    pub fn inline(engine: Engine) -> Self {
        Worker::Inline { engine: Box::new(engine), ready: None }
    }

    /// A worker that computes a slice of the newest request each time it is polled.
    pub fn sliced(engine: Engine) -> Self {
        Worker::Sliced { engine: Box::new(engine), pending: None, probing: None }
    }

    /// Whether a request is still being worked on in slices (the caller should poll again
    /// next UI frame).
    pub fn busy(&self) -> bool {
        matches!(self, Worker::Sliced { pending: Some(_), .. } | Worker::Sliced { probing: Some(_), .. })
    }

    /// Asks for a job.
    pub fn send(&mut self, job: Job) {
        match self {
            Worker::Thread { to, .. } => {
                // The thread only stops when the app does.
                let _ = to.send(job);
            }
            Worker::Inline { engine, ready } => match job {
                Job::Frame(request) => *ready = Some(Box::new(engine.compute(&request))),
                Job::Models(m) => engine.set_models(*m),
            },
            Worker::Sliced { engine, pending, probing } => {
                *probing = None;
                match job {
                    Job::Frame(request) => *pending = Some(request),
                    Job::Models(m) => engine.set_models(*m),
                }
            }
        }
    }

    /// The newest result, if one arrived. A sliced worker does one slice of work here.
    pub fn receive(&mut self) -> Option<FrameView> {
        match self {
            Worker::Thread { from, .. } => from.try_iter().last(),
            Worker::Inline { ready, .. } => ready.take().map(|v| *v),
            Worker::Sliced { engine, pending, probing } => {
                if let Some((view, next)) = probing {
                    // One branch of the probe per slice; the frame was shown meanwhile.
                    let Some(branch) = view.junction.get(*next).cloned() else {
                        return probing.take().map(|(v, _)| *v);
                    };
                    *next += 1;
                    let (t, n) = (view.request.frame, view.request.resolution_n);
                    let points = engine.laser_points(t);
                    match engine.probe_branch(t, &branch, &points, n) {
                        Ok(Some(r)) => view.probe.push(r),
                        Ok(None) => {}
                        Err(e) => view.errors.push(format!("probe {}: {e}", branch.branch.name())),
                    }
                    return None;
                }
                if engine.slice(pending.as_ref()?) {
                    return None;
                }
                let request = pending.take()?;
                // The frame without the probe first, then the probe a branch at a time.
                let mut view = engine.compute(&Request { probe: false, ..request.clone() });
                view.request = request.clone();
                if request.probe && !view.junction.is_empty() && view.model.is_some() {
                    *probing = Some((Box::new(view.clone()), 0));
                }
                Some(view)
            }
        }
    }
}
