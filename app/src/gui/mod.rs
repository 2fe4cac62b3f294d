//! The desktop GUI (and, compiled to wasm, the web demo): a persisted [`state::State`] that
//! only [`state::State::apply`] changes, views as modules that emit [`state::Command`]s, an
//! [`engine::Engine`] that computes each frame's intention, score map and curves on a worker
//! thread, and a user-rearrangeable tile layout (egui_tiles) kept between runs.
//!
//! Views: camera (overlays, zoom/pan, annotation), map (routes, fake routes, offsets, junction
//! presets), BEV (score map, curves, delay), junction probe, metrics; the timeline sits below.

pub mod annotate;
#[cfg(not(target_arch = "wasm32"))]
pub mod bench;
pub mod bev_view;
pub mod camera_view;
pub mod engine;
pub mod live;
pub mod map_view;
pub mod panels;
pub mod state;
#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use deepgoal_core::dataset::{DatasetConfig, FrameClass, classify_frames};
use deepgoal_core::drive::Drive;
use deepgoal_core::map::RoadMap;
use deepgoal_core::net::Weights;
use deepgoal_core::route::align::gps_track_m;
use deepgoal_core::route::fake::Branch;
use serde::{Deserialize, Serialize};

use engine::{Compute, Engine, FrameView, Job, Models, Request, RouteChoice, Worker};
use map_view::MapData;
use panels::{FrameMetrics, Markers};
use state::{Command, LiveCommand, Overlay, Session, Settings, State, Tool};

/// The app's id for eframe's storage (settings, layout) and the demo drive's label folder.
#[cfg(not(target_arch = "wasm32"))]
pub const APP_ID: &str = "deepgoal";

/// The app's data folder (the demo drive's corrected labels, autosaves).
#[cfg(not(target_arch = "wasm32"))]
pub fn app_data_dir() -> Option<PathBuf> {
    eframe::storage_dir(APP_ID)
}

/// How the GUI starts (the web demo takes only `frame` and `branch`, from the page's query).
#[derive(Debug, Clone, Default)]
#[cfg_attr(target_arch = "wasm32", allow(dead_code))]
pub struct Start {
    /// A drive folder (default: the embedded demo drive).
    pub drive: Option<PathBuf>,
    /// Its road map.
    pub map: Option<String>,
    /// Start paused at this frame (default: play from the first).
    pub frame: Option<usize>,
    /// Show the network this branch of the junction ahead of `frame`.
    pub branch: Option<Branch>,
    /// A weight file to load instead of the shipped one of its kind.
    pub weights: Option<PathBuf>,
    /// Start a live drive from `frame`'s pose.
    pub live: bool,
}

/// Opens the GUI as `start` says: a drive folder (roads from its map when given) or the
/// embedded demo drive and its map.
#[cfg(not(target_arch = "wasm32"))]
pub fn run(start: Start) -> anyhow::Result<()> {
    let mut setup = match &start.drive {
        Some(path) => Setup::folder(path, start.map.as_deref())?,
        None => Setup::demo(app_data_dir().map(|d| d.join("demo-drive")))?,
    };
    if let Some(path) = &start.weights {
        setup.models.load(&Weights::read(path)?)?;
    }
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size([1400.0, 860.0]).with_title("DeepGoal"),
        ..Default::default()
    };
    eframe::run_native(
        APP_ID,
        options,
        Box::new(move |cc| {
            let mut app = App::new(&cc.egui_ctx, cc.storage, setup, Compute::Thread);
            app.start(&cc.egui_ctx, &start);
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| anyhow::anyhow!("cannot open a window: {e}"))
}

/// What a session opens: a drive, its road map, where its labels are saved, the models.
pub struct Setup {
    /// The drive.
    pub drive: Arc<Drive>,
    /// Its road map (roads in the route image, junction presets).
    pub map: Option<Arc<RoadMap>>,
    /// Where corrected labels are written.
    pub label_dir: Option<PathBuf>,
    /// Where unsaved edits are autosaved (recovered at the next open).
    pub recovery_dir: Option<PathBuf>,
    /// The networks.
    pub models: Models,
}

impl Setup {
    /// The embedded demo drive, its map and the shipped weights; labels corrected earlier are
    /// read from (and saved to) `label_dir`.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn demo(label_dir: Option<PathBuf>) -> anyhow::Result<Self> {
        use anyhow::Context as _;
        let drive = crate::demo::demo_drive_with_labels(label_dir.as_deref()).context("the embedded demo drive")?;
        let map = crate::demo::demo_map().context("the embedded map")?;
        let recovery_dir = label_dir.as_ref().map(|d| d.join("recovery"));
        Ok(Self {
            drive: Arc::new(drive),
            map: Some(Arc::new(map)),
            label_dir,
            recovery_dir,
            models: Models::shipped(),
        })
    }

    /// A drive, its map and models already in memory (the web build fetches them); corrected
    /// labels are not saved anywhere.
    pub fn in_memory(drive: Drive, map: Option<RoadMap>, models: Models) -> Self {
        Self { drive: Arc::new(drive), map: map.map(Arc::new), label_dir: None, recovery_dir: None, models }
    }

    /// A zip of a drive folder (`name` names it in messages), with the shipped models and no
    /// road map; corrected labels are not saved anywhere.
    pub fn zip(name: &str, bytes: &[u8], models: Models) -> anyhow::Result<Self> {
        Ok(Self::in_memory(Drive::from_zip(name, bytes)?, None, models))
    }

    /// A drive folder (native or KITTI raw), with the road map `map` (a file or builtin:grid).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn folder(path: &std::path::Path, map: Option<&str>) -> anyhow::Result<Self> {
        let drive = Drive::open(path)?;
        let map = map.map(crate::cli::load_map).transpose()?.map(Arc::new);
        // Autosaves live in the app's data folder, one per drive folder.
        let recovery_dir = app_data_dir().map(|d| {
            use std::hash::{Hash, Hasher};
            let mut h = std::collections::hash_map::DefaultHasher::new();
            path.canonicalize().unwrap_or_else(|_| path.to_path_buf()).hash(&mut h);
            d.join("recovery").join(format!("{:016x}", h.finish()))
        });
        Ok(Self {
            drive: Arc::new(drive),
            map,
            label_dir: Some(path.to_path_buf()),
            recovery_dir,
            models: Models::shipped(),
        })
    }
}

/// The panes of the tile layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Pane {
    /// The camera view.
    Camera,
    /// The map view.
    Map,
    /// The bird's-eye view.
    Bev,
    /// The junction probe.
    Probe,
    /// The metrics plots.
    Metrics,
}

impl Pane {
    fn title(self) -> &'static str {
        match self {
            Pane::Camera => "Camera",
            Pane::Map => "Map",
            Pane::Bev => "Score map & curves",
            Pane::Probe => "Junction probe",
            Pane::Metrics => "Metrics",
        }
    }
}

/// The default layout: camera over the probe and metrics on the left, map over BEV on the right.
pub fn default_layout() -> egui_tiles::Tree<Pane> {
    let mut tiles = egui_tiles::Tiles::default();
    let camera = tiles.insert_pane(Pane::Camera);
    let probe = tiles.insert_pane(Pane::Probe);
    let metrics = tiles.insert_pane(Pane::Metrics);
    let lower = tiles.insert_tab_tile(vec![probe, metrics]);
    let left = tiles.insert_vertical_tile(vec![camera, lower]);
    let map = tiles.insert_pane(Pane::Map);
    let bev = tiles.insert_pane(Pane::Bev);
    let right = tiles.insert_vertical_tile(vec![bev, map]);
    let root = tiles.insert_horizontal_tile(vec![left, right]);
    egui_tiles::Tree::new(egui::Id::unique("deepgoal layout"), root, tiles)
}

struct Views {
    camera: camera_view::CameraView,
    map: map_view::MapView,
    bev: bev_view::BevView,
    probe: panels::ProbeView,
}

struct Behavior<'a> {
    views: &'a mut Views,
    state: &'a State,
    view: Option<&'a FrameView>,
    data: &'a MapData,
    history: &'a BTreeMap<usize, FrameMetrics>,
    commands: &'a mut Vec<Command>,
}

impl egui_tiles::Behavior<Pane> for Behavior<'_> {
    fn pane_ui(&mut self, ui: &mut egui::Ui, _tile: egui_tiles::TileId, pane: &mut Pane) -> egui_tiles::UiResponse {
        match pane {
            Pane::Camera => self.views.camera.ui(ui, self.state, self.view, self.commands),
            Pane::Map => self.views.map.ui(ui, self.state, self.view, self.data, self.commands),
            Pane::Bev => self.views.bev.ui(ui, self.state, self.view, self.commands),
            Pane::Probe => self.views.probe.ui(ui, self.view),
            Pane::Metrics => panels::metrics_ui(ui, self.history, self.state.session.frame),
        }
        egui_tiles::UiResponse::None
    }

    fn tab_title_for_pane(&mut self, pane: &Pane) -> egui::WidgetText {
        pane.title().into()
    }

    fn simplification_options(&self) -> egui_tiles::SimplificationOptions {
        egui_tiles::SimplificationOptions { all_panes_must_have_tabs: true, ..Default::default() }
    }
}

/// The app.
pub struct App {
    /// The state every command goes through.
    pub state: State,
    worker: Worker,
    /// The newest computed frame.
    pub view: Option<FrameView>,
    requested: Option<Request>,
    tree: egui_tiles::Tree<Pane>,
    views: Views,
    data: MapData,
    markers: Markers,
    /// The junction branches of every frame (computed once, for presets before a frame's
    /// results arrive).
    junctions: Arc<Vec<Vec<engine::BranchRoute>>>,
    /// Metrics of the frames seen with the recorded route and no delay.
    pub history: BTreeMap<usize, FrameMetrics>,
    elapsed_s: f64,
    rate_hz: f64,
    last_result: Option<web_time::Instant>,
    confirm_close: bool,
    closing: bool,
    compute: Compute,
    live: Option<Live>,
    last_autosave: web_time::Instant,
    /// A drive folder (or zip) being opened.
    opening: Option<(PathBuf, std::sync::mpsc::Receiver<anyhow::Result<Setup>>)>,
    /// A weight file being read (the browser's file dialog answers later).
    picked_weights: Option<std::sync::mpsc::Receiver<(String, Vec<u8>)>>,
    /// A drive zip being read (the browser's file dialog answers later).
    #[cfg(target_arch = "wasm32")]
    picked_drive: Option<std::sync::mpsc::Receiver<(String, Vec<u8>)>>,
    /// The models the engine runs (a drive opened next gets them too).
    models: Models,
    /// Frame results taken in so far.
    pub results: u64,
}

/// How often unsaved label edits are autosaved.
const AUTOSAVE_EVERY: std::time::Duration = std::time::Duration::from_secs(20);

/// A live drive in progress.
struct Live {
    handle: live::LiveHandle,
    control: live::Control,
    view: Option<FrameView>,
    map: map_view::LiveMap,
    message: Option<String>,
}

const SETTINGS_KEY: &str = "settings";
const LAYOUT_KEY: &str = "layout";

impl App {
    /// The app on `setup`; settings and layout come from `storage` when given; `compute` says
    /// where the engine runs.
    pub fn new(ctx: &egui::Context, storage: Option<&dyn eframe::Storage>, setup: Setup, compute: Compute) -> Self {
        let settings: Settings = storage.and_then(|s| eframe::get_value(s, SETTINGS_KEY)).unwrap_or_default();
        let tree = storage.and_then(|s| eframe::get_value(s, LAYOUT_KEY)).unwrap_or_else(default_layout);
        let Setup { drive, map, label_dir, recovery_dir, models } = setup;
        let engine = Engine::new(drive.clone(), map.clone(), models.clone());
        let junctions = engine.branches();
        let markers = markers(&drive, &junctions);
        let data = MapData {
            map: map.clone(),
            route_m: engine.route_m().to_vec(),
            track_m: drive.poses().iter().map(|p| p.pose.to_pose2().position()).collect(),
            gps_m: gps_track_m(&drive),
            live: None,
        };
        let worker = match compute {
            Compute::Thread => {
                let ctx = ctx.clone();
                Worker::spawn(engine, move || ctx.request_repaint())
            }
            Compute::Inline => Worker::inline(engine),
            Compute::Sliced => Worker::sliced(engine),
        };
        let mut session = Session::new(drive, label_dir);
        session.recovery_dir = recovery_dir;
        let mut state = State::new(settings, session);
        match state.session.recover() {
            Ok(0) => {}
            Ok(n) => {
                state.status =
                    format!("recovered {n} unsaved label corrections from an earlier session (Ctrl+S saves them)")
            }
            Err(e) => state.status = format!("cannot recover autosaved labels: {e}"),
        }
        Self {
            state,
            worker,
            view: None,
            requested: None,
            tree,
            views: Views {
                camera: Default::default(),
                map: Default::default(),
                bev: Default::default(),
                probe: Default::default(),
            },
            data,
            markers,
            junctions,
            history: BTreeMap::new(),
            elapsed_s: 0.0,
            rate_hz: 0.0,
            last_result: None,
            confirm_close: false,
            closing: false,
            compute,
            live: None,
            last_autosave: web_time::Instant::now(),
            opening: None,
            picked_weights: None,
            #[cfg(target_arch = "wasm32")]
            picked_drive: None,
            models,
            results: 0,
        }
    }

    /// Applies the start options: the frame (paused there; else play from the first), a live
    /// drive, a junction branch.
    pub fn start(&mut self, ctx: &egui::Context, start: &Start) {
        match start.frame {
            Some(frame) => self.state.session.frame = frame.min(self.state.session.drive.len().saturating_sub(1)),
            None => self.state.session.playing = true,
        }
        if start.live {
            self.live_command(ctx, LiveCommand::Toggle);
        }
        if let Some(branch) = start.branch {
            let t = self.state.session.frame;
            match self.engine_junction(t).into_iter().find(|b| b.branch == branch) {
                Some(b) => {
                    let route = RouteChoice::Fake { name: branch.name().into(), points_m: b.points_m };
                    let _ = self.state.apply(Command::SetRoute(route));
                }
                None => self.state.status = format!("no {} branch ahead of frame {t}", branch.name()),
            }
        }
    }

    /// Where the camera image was drawn last (screen points): the web page reports it.
    #[cfg_attr(not(any(test, target_arch = "wasm32")), allow(dead_code))]
    pub fn camera_rect(&self) -> Option<egui::Rect> {
        self.views.camera.image_rect
    }

    /// Results taken in per second (smoothed).
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// Applies a live-drive command.
    fn live_command(&mut self, ctx: &egui::Context, command: LiveCommand) {
        if command == LiveCommand::Toggle {
            if self.live.take().is_some() {
                self.state.status = "live drive stopped".into();
                return;
            }
            if self.compute != Compute::Thread {
                self.state.status = "the live drive simulates on a thread: it runs in the desktop app".into();
                return;
            }
            let Some(map) = self.data.map.clone() else {
                self.state.status = "live drive needs the drive's road map (--map)".into();
                return;
            };
            let s = &self.state.session;
            let pose = s.drive.poses()[s.frame].pose.to_pose2();
            // Follow the recorded route from here on.
            let route: Vec<_> = self.data.route_m.clone();
            let nearest = route
                .iter()
                .enumerate()
                .min_by(|a, b| (a.1 - pose.position()).norm().total_cmp(&(b.1 - pose.position()).norm()))
                .map_or(0, |(k, _)| k);
            let route = route[nearest.saturating_sub(10)..].to_vec();
            let generator = Models::shipped().generator;
            match live::LiveSim::new(map, generator, pose, route.clone()) {
                Ok(sim) => {
                    let control =
                        live::Control { resolution_n: self.state.settings.resolution_n, ..Default::default() };
                    let wake = ctx.clone();
                    let handle = live::LiveHandle::spawn(sim, control.clone(), move || wake.request_repaint());
                    self.state.session.playing = false;
                    self.live = Some(Live {
                        handle,
                        control,
                        view: None,
                        map: map_view::LiveMap { pose, route_m: Arc::new(route), track_m: vec![pose.position()] },
                        message: None,
                    });
                    self.state.status = "live drive: Left/Right steer (auto-steer off with A), Up/Down speed, click a goal on the map, L stops".into();
                }
                Err(e) => self.state.status = format!("cannot start the live drive: {e:#}"),
            }
            return;
        }
        let Some(live) = &mut self.live else { return };
        match command {
            LiveCommand::Toggle => {}
            LiveCommand::Goal(p) => live.control.goal = Some(p),
            LiveCommand::ToggleAutoSteer => live.control.auto_steer = !live.control.auto_steer,
            LiveCommand::Faster(d) => live.control.speed_mps = (live.control.speed_mps + d).clamp(0.0, 12.0),
            LiveCommand::Steer(k) => live.control.curvature_per_m = k.clamp(-0.2, 0.2),
        }
        live.control.resolution_n = self.state.settings.resolution_n;
        live.handle.send(live.control.clone());
        live.control.goal = None;
    }

    /// Takes in the live drive's newest frame.
    fn sync_live(&mut self) {
        let Some(live) = &mut self.live else { return };
        if live.control.resolution_n != self.state.settings.resolution_n {
            live.control.resolution_n = self.state.settings.resolution_n;
            live.handle.send(live.control.clone());
        }
        match live.handle.receive() {
            Some(Ok(frame)) => {
                live.map.pose = frame.pose;
                live.map.route_m = frame.route_m;
                live.map.track_m.push(frame.pose.position());
                live.message = frame.message;
                live.view = Some(frame.view);
            }
            Some(Err(e)) => live.message = Some(e),
            None => {}
        }
    }

    /// The frame markers of the timeline.
    #[cfg(test)]
    pub fn markers(&self) -> &Markers {
        &self.markers
    }

    /// The branches of the junction ahead of frame `t`.
    pub fn engine_junction(&self, t: usize) -> Vec<engine::BranchRoute> {
        self.junctions.get(t).cloned().unwrap_or_default()
    }

    /// Replaces the session with another drive (same settings, layout and models kind).
    fn open(&mut self, ctx: &egui::Context, setup: Setup) {
        let settings = self.state.settings.clone();
        let storage: Option<&dyn eframe::Storage> = None;
        let mut next = App::new(ctx, storage, setup, self.compute);
        next.state.settings = settings;
        next.tree = std::mem::replace(&mut self.tree, default_layout());
        *self = next;
    }

    /// Opens a drive folder (or a zip of one) on a thread (a long drive takes a while to
    /// validate); the app goes on with the current drive and shows a spinner until it is there.
    #[cfg(not(target_arch = "wasm32"))]
    fn open_folder(&mut self, path: PathBuf) {
        use anyhow::Context as _;
        let (send, receive) = std::sync::mpsc::channel();
        let folder = path.clone();
        std::thread::spawn(move || {
            let setup = if folder.extension().is_some_and(|e| e.eq_ignore_ascii_case("zip")) {
                std::fs::read(&folder)
                    .with_context(|| format!("cannot read {}", folder.display()))
                    .and_then(|bytes| Setup::zip(&folder.display().to_string(), &bytes, Models::shipped()))
            } else {
                Setup::folder(&folder, None)
            };
            // The app may have closed meanwhile.
            let _ = send.send(setup);
        });
        self.opening = Some((path, receive));
    }

    /// Opens the bytes of a zip of a drive folder (a file dropped on the page or picked in the
    /// browser), keeping the current models.
    #[cfg(target_arch = "wasm32")]
    fn open_zip(&mut self, name: String, bytes: Vec<u8>) {
        let (send, receive) = std::sync::mpsc::channel();
        let _ = send.send(Setup::zip(&name, &bytes, self.models.clone()));
        self.opening = Some((PathBuf::from(name), receive));
    }

    /// Asks the browser for a file (rfd's async dialog; the answer comes in a later frame).
    #[cfg(target_arch = "wasm32")]
    fn pick_file(filter: (&'static str, &'static [&'static str])) -> std::sync::mpsc::Receiver<(String, Vec<u8>)> {
        let (send, receive) = std::sync::mpsc::channel();
        wasm_bindgen_futures::spawn_local(async move {
            if let Some(file) = rfd::AsyncFileDialog::new().add_filter(filter.0, filter.1).pick_file().await {
                let _ = send.send((file.file_name(), file.read().await));
            }
        });
        receive
    }

    /// Takes in a file the browser's dialog picked.
    fn poll_picked(&mut self) {
        if let Some((name, bytes)) = self.picked_weights.as_ref().and_then(|r| r.try_recv().ok()) {
            self.picked_weights = None;
            self.load_weight_bytes(&name, &bytes);
        }
        #[cfg(target_arch = "wasm32")]
        if let Some((name, bytes)) = self.picked_drive.as_ref().and_then(|r| r.try_recv().ok()) {
            self.picked_drive = None;
            self.open_zip(name, bytes);
        }
    }

    /// Takes in a drive folder that finished opening.
    fn poll_open(&mut self, ctx: &egui::Context) {
        let Some((path, receive)) = &self.opening else { return };
        let result = match receive.try_recv() {
            Ok(result) => result,
            Err(std::sync::mpsc::TryRecvError::Empty) => {
                ctx.request_repaint_after(std::time::Duration::from_millis(100));
                return;
            }
            Err(std::sync::mpsc::TryRecvError::Disconnected) => Err(anyhow::anyhow!("the loader stopped")),
        };
        let path = path.clone();
        self.opening = None;
        match result {
            Ok(setup) => {
                let mut settings = self.state.settings.clone();
                settings.recent_drives.retain(|p| p != &path);
                settings.recent_drives.insert(0, path.clone());
                settings.recent_drives.truncate(10);
                self.open(ctx, setup);
                self.state.settings = settings;
                self.state.status = format!("opened {}", path.display());
            }
            Err(e) => self.state.status = format!("cannot open {}: {e:#}", path.display()),
        }
    }

    #[cfg(not(target_arch = "wasm32"))]
    fn load_weights(&mut self, path: &std::path::Path) {
        match std::fs::read(path) {
            Ok(bytes) => self.load_weight_bytes(&path.display().to_string(), &bytes),
            Err(e) => self.state.status = format!("cannot load {}: {e}", path.display()),
        }
    }

    /// Loads a weight file's bytes (`name` names it) into the slot of its kind.
    fn load_weight_bytes(&mut self, name: &str, bytes: &[u8]) {
        let result = Weights::from_bytes(bytes, name).map_err(anyhow::Error::from).and_then(|w| {
            let mut models = self.models.clone();
            let kind = models.load(&w)?;
            Ok((models, kind))
        });
        match result {
            Ok((models, kind)) => {
                self.models = models.clone();
                self.worker.send(Job::Models(Box::new(models)));
                self.requested = None;
                self.state.status = format!("loaded {kind} weights from {name}");
            }
            Err(e) => self.state.status = format!("cannot load {name}: {e:#}"),
        }
    }

    /// The request the current state calls for.
    pub fn wanted(&self) -> Request {
        let probe_visible = self.tree.active_tiles().iter().any(|t| self.tree.tiles.get_pane(t) == Some(&Pane::Probe));
        Request {
            frame: self.state.session.frame,
            route: self.state.session.route.clone(),
            resolution_n: self.state.settings.resolution_n,
            delay_frames: self.state.settings.delay_frames,
            probe: probe_visible,
        }
    }

    /// Sends the wanted request when it differs from the last, takes in results.
    pub fn sync(&mut self) {
        if let Some(view) = self.worker.receive() {
            self.take(view);
        }
        let wanted = self.wanted();
        if self.requested.as_ref() != Some(&wanted) {
            self.requested = Some(wanted.clone());
            self.worker.send(Job::Frame(wanted));
            if let Some(view) = self.worker.receive() {
                // Inline: the result is there at once.
                self.take(view);
            }
        }
    }

    /// Takes in a computed frame. The same request again (the sliced engine's frame with its
    /// junction probe added) is no new result for the rate.
    fn take(&mut self, view: FrameView) {
        let again = self.view.as_ref().is_some_and(|v| v.request == view.request);
        if !again {
            self.results += 1;
            let now = web_time::Instant::now();
            if let Some(last) = self.last_result {
                let hz = 1.0 / now.duration_since(last).as_secs_f64().max(1e-3);
                self.rate_hz = if self.rate_hz == 0.0 { hz } else { 0.8 * self.rate_hz + 0.2 * hz };
            }
            self.last_result = Some(now);
        }
        if view.request.route == RouteChoice::Recorded && view.request.delay_frames == 0 {
            self.history.insert(view.request.frame, FrameMetrics::of(&view));
        }
        self.view = Some(view);
    }

    fn advance(&mut self, ctx: &egui::Context) {
        if !self.state.session.playing {
            self.elapsed_s = 0.0;
            return;
        }
        let dt = ctx.input(|i| f64::from(i.stable_dt)).min(0.1);
        self.elapsed_s += dt * f64::from(self.state.settings.speed);
        let period = self.state.session.drive.meta().frame_period_s.max(1e-3);
        while self.elapsed_s >= period {
            self.elapsed_s -= period;
            if self.state.session.frame + 1 < self.state.session.drive.len() {
                self.state.session.frame += 1;
            } else {
                self.state.session.playing = false;
            }
        }
        ctx.request_repaint();
    }

    /// The commands the keyboard asks for.
    fn keys(&self, ctx: &egui::Context) -> Vec<Command> {
        let mut out = Vec::new();
        if ctx.egui_wants_keyboard_input() {
            return out;
        }
        let s = &self.state.settings;
        let junction = |b: Branch| {
            self.view
                .as_ref()
                .and_then(|v| v.junction.iter().find(|r| r.branch == b))
                .map(|r| Command::SetRoute(RouteChoice::Fake { name: b.name().into(), points_m: r.points_m.clone() }))
        };
        let live = self.live.is_some();
        ctx.input_mut(|i| {
            use egui::{Key, KeyboardShortcut, Modifiers};
            if i.key_pressed(Key::L) && !i.modifiers.command {
                out.push(Command::Live(LiveCommand::Toggle));
            }
            if live {
                if i.key_pressed(Key::A) {
                    out.push(Command::Live(LiveCommand::ToggleAutoSteer));
                }
                if i.key_pressed(Key::ArrowUp) {
                    out.push(Command::Live(LiveCommand::Faster(1.0)));
                }
                if i.key_pressed(Key::ArrowDown) {
                    out.push(Command::Live(LiveCommand::Faster(-1.0)));
                }
                let steer = if i.key_down(Key::ArrowLeft) {
                    0.1
                } else if i.key_down(Key::ArrowRight) {
                    -0.1
                } else {
                    0.0
                };
                if self.live.as_ref().is_some_and(|l| l.control.curvature_per_m != steer) {
                    out.push(Command::Live(LiveCommand::Steer(steer)));
                }
                i.consume_key(Modifiers::NONE, Key::ArrowLeft);
                i.consume_key(Modifiers::NONE, Key::ArrowRight);
            }
            let redo = KeyboardShortcut::new(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
            if i.consume_shortcut(&redo) || i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::Y)) {
                out.push(Command::Redo);
            }
            if i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::Z)) {
                out.push(Command::Undo);
            }
            if i.consume_shortcut(&KeyboardShortcut::new(Modifiers::COMMAND, Key::S)) {
                out.push(Command::Save);
            }
            if i.modifiers.command {
                return;
            }
            let pressed = |i: &egui::InputState, k| i.key_pressed(k);
            let table: [(Key, Command); 12] = [
                (Key::Space, Command::TogglePlay),
                (Key::ArrowRight, Command::Step(1)),
                (Key::ArrowLeft, Command::Step(-1)),
                (Key::Home, Command::JumpStart),
                (Key::End, Command::JumpEnd),
                (Key::Plus, Command::SetSpeed(s.speed * 2.0)),
                (Key::Equals, Command::SetSpeed(s.speed * 2.0)),
                (Key::Minus, Command::SetSpeed(s.speed / 2.0)),
                (Key::Period, Command::SetResolution(s.resolution_n + 2)),
                (Key::Comma, Command::SetResolution(s.resolution_n.saturating_sub(2))),
                (Key::CloseBracket, Command::SetDelay(s.delay_frames + 1)),
                (Key::OpenBracket, Command::SetDelay(s.delay_frames.saturating_sub(1))),
            ];
            for (key, command) in table {
                if pressed(i, key) {
                    out.push(command);
                }
            }
            for o in Overlay::ALL {
                if pressed(i, o.key()) {
                    out.push(Command::ToggleOverlay(o));
                }
            }
            for t in Tool::ALL {
                if pressed(i, t.key()) {
                    out.push(Command::SetTool(t));
                }
            }
            if pressed(i, Key::T) {
                out.push(Command::Propagate);
            }
            if pressed(i, Key::Num0) {
                out.push(Command::SetRoute(RouteChoice::Recorded));
            }
            for (key, branch) in [(Key::Num1, Branch::Left), (Key::Num2, Branch::Straight), (Key::Num3, Branch::Right)]
            {
                if pressed(i, key)
                    && let Some(c) = junction(branch)
                {
                    out.push(c);
                }
            }
        });
        out
    }

    fn menu(&mut self, ui: &mut egui::Ui, commands: &mut Vec<Command>) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| {
                #[cfg(not(target_arch = "wasm32"))]
                {
                    if ui.button("Open drive folder…").clicked()
                        && let Some(path) = rfd::FileDialog::new().pick_folder()
                    {
                        self.open_folder(path);
                    }
                    if ui.button("Open drive zip…").clicked()
                        && let Some(path) = rfd::FileDialog::new().add_filter("zip", &["zip"]).pick_file()
                    {
                        self.open_folder(path);
                    }
                    if ui.button("Open the demo drive").clicked() {
                        match Setup::demo(app_data_dir().map(|d| d.join("demo-drive"))) {
                            Ok(setup) => self.open(&ui.ctx().clone(), setup),
                            Err(e) => self.state.status = format!("{e:#}"),
                        }
                    }
                    ui.menu_button("Recent drives", |ui| {
                        for path in self.state.settings.recent_drives.clone() {
                            if ui.button(path.display().to_string()).clicked() {
                                self.open_folder(path);
                            }
                        }
                    });
                    if ui.button("Load weights…").clicked()
                        && let Some(path) =
                            rfd::FileDialog::new().add_filter("safetensors", &["safetensors"]).pick_file()
                    {
                        self.load_weights(&path);
                    }
                }
                #[cfg(target_arch = "wasm32")]
                {
                    // A browser has no folders to read: a zip of a drive folder instead.
                    if ui.button("Open drive zip…").on_hover_text("a zip of a native drive folder").clicked() {
                        self.picked_drive = Some(Self::pick_file(("zip", &["zip"])));
                    }
                    if ui.button("Load weights…").clicked() {
                        self.picked_weights = Some(Self::pick_file(("safetensors", &["safetensors"])));
                    }
                }
                if ui.button("Save labels (Ctrl+S)").clicked() {
                    commands.push(Command::Save);
                }
            });
            ui.menu_button("Edit", |ui| {
                let (undo, redo) = self.state.session.can_undo();
                if ui.add_enabled(undo, egui::Button::new("Undo (Ctrl+Z)")).clicked() {
                    commands.push(Command::Undo);
                }
                if ui.add_enabled(redo, egui::Button::new("Redo (Ctrl+Shift+Z)")).clicked() {
                    commands.push(Command::Redo);
                }
                if ui.button("Propagate label (T)").clicked() {
                    commands.push(Command::Propagate);
                }
                let mut frames = self.state.settings.propagate_frames;
                if ui.add(egui::Slider::new(&mut frames, 1..=30).text("frames to propagate to")).changed() {
                    self.state.settings.propagate_frames = frames;
                }
            });
            ui.menu_button("View", |ui| {
                if ui.button("Reset layout").clicked() {
                    self.tree = default_layout();
                }
            });
            let live = if self.live.is_some() { "Stop live drive (L)" } else { "Live drive (L)" };
            if ui.button(live).on_hover_text("drive the simulated city from this frame's pose").clicked() {
                commands.push(Command::Live(LiveCommand::Toggle));
            }
            ui.separator();
            if let Some(view) = &self.view {
                ui.label(view.model.map_or("no network".to_string(), |k| format!("network: {k}")));
                ui.label(format!("inference {:.0} ms · {:.1} Hz", view.latency_ms, self.rate_hz()));
                if let Some(e) = view.errors.first() {
                    ui.colored_label(egui::Color32::RED, e);
                }
            }
            if let Some((path, _)) = &self.opening {
                ui.spinner();
                ui.label(format!("opening {}…", path.display()));
            }
            let dirty = self.state.session.dirty_frames().len();
            if dirty > 0 {
                ui.colored_label(
                    egui::Color32::YELLOW,
                    format!("{dirty} unsaved label{}", if dirty == 1 { "" } else { "s" }),
                );
            }
        });
    }

    /// Asks before closing with unsaved labels.
    fn close_prompt(&mut self, ctx: &egui::Context) {
        if ctx.input(|i| i.viewport().close_requested())
            && !self.closing
            && !self.state.session.dirty_frames().is_empty()
        {
            ctx.send_viewport_cmd(egui::ViewportCommand::CancelClose);
            self.confirm_close = true;
        }
        if !self.confirm_close {
            return;
        }
        let mut choice = None;
        egui::Modal::new(egui::Id::unique("unsaved labels")).show(ctx, |ui| {
            ui.heading("Unsaved label corrections");
            ui.label(format!(
                "{} frames have corrections that are not saved.",
                self.state.session.dirty_frames().len()
            ));
            ui.horizontal(|ui| {
                if ui.button("Save and quit").clicked() {
                    choice = Some(true);
                }
                if ui.button("Quit without saving").clicked() {
                    choice = Some(false);
                }
                if ui.button("Cancel").clicked() {
                    self.confirm_close = false;
                }
            });
        });
        if let Some(save) = choice {
            if save && self.state.apply(Command::Save).is_err() {
                return;
            }
            // Quitting without saving is a decision, not a crash: nothing to recover next time.
            let _ = self.state.session.clear_recovery();
            self.confirm_close = false;
            self.closing = true;
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    /// One frame of the UI.
    pub fn frame_ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        let mut commands = self.keys(&ctx);
        // Drives dropped on the window open: folders (or zips) natively, zips in the browser.
        if let Some(file) = ctx.input(|i| i.raw.dropped_files.first().cloned()) {
            #[cfg(not(target_arch = "wasm32"))]
            self.open_folder(file.path().to_path_buf());
            #[cfg(target_arch = "wasm32")]
            {
                let (send, receive) = std::sync::mpsc::channel();
                wasm_bindgen_futures::spawn_local(async move {
                    let name = file.path().display().to_string();
                    if let Ok(bytes) = file.bytes_async().await {
                        let _ = send.send((name, bytes));
                    }
                });
                self.picked_drive = Some(receive);
            }
        }
        self.poll_open(&ctx);
        self.poll_picked();
        self.advance(&ctx);
        egui::Panel::top("menu").show(ui, |ui| self.menu(ui, &mut commands));
        let status = self.state.status.clone();
        egui::Panel::bottom("timeline").show(ui, |ui| {
            panels::timeline_ui(ui, &self.state, &self.markers, &self.history, &status, &mut commands);
        });
        if let Some(live) = &self.live {
            egui::Panel::bottom("live").show(ui, |ui| {
                ui.horizontal(|ui| {
                    ui.strong("LIVE");
                    let c = &live.control;
                    let steer = if c.auto_steer {
                        "auto-steer (A)".to_string()
                    } else {
                        format!("hand steer κ = {:+.2}", c.curvature_per_m)
                    };
                    ui.label(format!("{:.0} m/s (Up/Down) · {steer}", c.speed_mps));
                    if let Some(v) = &live.view {
                        ui.label(format!("frame {} · {:.0} ms", v.request.frame, v.latency_ms));
                    }
                    if let Some(m) = &live.message {
                        ui.colored_label(egui::Color32::YELLOW, m);
                    }
                    if ui.button("stop (L)").clicked() {
                        commands.push(Command::Live(LiveCommand::Toggle));
                    }
                });
            });
        }
        self.data.live = self.live.as_ref().map(|l| map_view::LiveMap {
            pose: l.map.pose,
            route_m: l.map.route_m.clone(),
            track_m: l.map.track_m.clone(),
        });
        let shown = match &self.live {
            Some(live) => live.view.as_ref(),
            None => self.view.as_ref(),
        };
        egui::CentralPanel::default().show(ui, |ui| {
            let mut behavior = Behavior {
                views: &mut self.views,
                state: &self.state,
                view: shown,
                data: &self.data,
                history: &self.history,
                commands: &mut commands,
            };
            self.tree.ui(&mut behavior, ui);
        });
        for command in commands {
            match command {
                Command::Live(c) => self.live_command(&ctx, c),
                // Errors are shown in the status line.
                other => {
                    let _ = self.state.apply(other);
                }
            }
        }
        self.sync_live();
        if self.live.is_none() {
            self.sync();
        }
        if self.worker.busy() {
            // Sliced computation: the next slice runs next frame.
            ctx.request_repaint();
        }
        if self.last_autosave.elapsed() >= AUTOSAVE_EVERY {
            self.last_autosave = web_time::Instant::now();
            if let Err(e) = self.state.session.autosave() {
                self.state.status = format!("autosave failed: {e}");
            }
        }
        self.close_prompt(&ctx);
        let dirty = if self.state.session.dirty_frames().is_empty() { "" } else { " •" };
        ctx.send_viewport_cmd(egui::ViewportCommand::Title(format!(
            "DeepGoal — {}{dirty}",
            self.state.session.drive.source_name()
        )));
    }
}

/// Junction frames (two or more branches on the road ahead) and turning frames of a drive.
fn markers(drive: &Drive, junctions: &[Vec<engine::BranchRoute>]) -> Markers {
    let turning = classify_frames(drive.poses(), &DatasetConfig::default())
        .iter()
        .enumerate()
        .filter(|(_, c)| **c == FrameClass::Turning)
        .map(|(t, _)| t)
        .collect();
    let junctions = (0..drive.len()).filter(|&t| junctions[t].iter().filter(|b| b.on_road).count() >= 2).collect();
    Markers { junctions, turning }
}

impl eframe::App for App {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.frame_ui(ui);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, SETTINGS_KEY, &self.state.settings);
        eframe::set_value(storage, LAYOUT_KEY, &self.tree);
    }
}
