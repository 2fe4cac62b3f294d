//! The desktop GUI (and, compiled to wasm, the web demo): a persisted [`state::State`] that
//! only [`state::State::apply`] changes, views as modules that emit [`state::Action`]s, one
//! table of key and menu commands ([`commands::UiCommand`]), an [`engine::Pipeline`] that
//! computes each frame's intention, score map and curves on a worker thread, and a
//! user-rearrangeable tile layout (egui_tiles) kept between runs.
//!
//! Views: camera (overlays, zoom/pan, annotation), map (routes, fake routes, offsets, junction
//! presets), BEV (score map, curves, delay), junction probe, metrics; the timeline sits below.
//! The rest of this module is the glue: [`App`] takes the keys ([`keys`]) and the menu
//! ([`menu`]) as commands, runs them, and keeps the engine fed.

pub mod annotate;
#[cfg(not(target_arch = "wasm32"))]
pub mod bench;
pub mod bev_view;
pub mod camera_view;
pub mod commands;
pub mod engine;
mod keys;
pub mod layout;
pub mod live;
pub mod map_view;
mod menu;
mod open;
pub mod panels;
pub mod setup;
pub mod state;
#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use deepgoal_core::dataset::{DatasetConfig, FrameClass, classify_frames};
use deepgoal_core::drive::Drive;
use deepgoal_core::route::align::gps_track_m;

use commands::UiCommand;
use engine::{Compute, FrameView, Job, Models, Pipeline, Request, RouteChoice, Worker};
use layout::{Behavior, Pane, Views, default_layout};
use map_view::MapData;
use panels::{FrameMetrics, Markers};
pub use setup::{Setup, Start};
#[cfg(not(target_arch = "wasm32"))]
pub use setup::{app_data_dir, run};
use state::{Action, LiveAction, Session, Settings, State};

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
    /// Where the last frames' time went (the metrics pane's profiler plot).
    pub profile: panels::Profile,
    elapsed_s: f64,
    rate_hz: f64,
    last_result: Option<web_time::Instant>,
    confirm_close: bool,
    closing: bool,
    compute: Compute,
    live: Option<Live>,
    last_autosave: web_time::Instant,
    /// The window's title as last set.
    title: String,
    /// The session's `saved_revision` the pipeline's stored labels are of.
    labels_read: u64,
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
    control: live::LiveControl,
    view: Option<FrameView>,
    map: map_view::LiveMap,
    message: Option<String>,
}

/// Asks for one UI frame, for a result that arrived: egui's `request_repaint` paints twice, and
/// a UI frame costs the CPU where the drawing is software (lavapipe, SwiftShader).
pub fn wake(ctx: &egui::Context) {
    ctx.request_repaint_after(std::time::Duration::from_millis(1));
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
        let engine = Pipeline::new(drive.clone(), map.clone(), models.clone());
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
                Worker::spawn(engine, move || wake(&ctx))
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
            profile: panels::Profile::default(),
            elapsed_s: 0.0,
            rate_hz: 0.0,
            last_result: None,
            confirm_close: false,
            closing: false,
            compute,
            live: None,
            last_autosave: web_time::Instant::now(),
            title: String::new(),
            labels_read: 0,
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
        let _ = match start.frame {
            Some(frame) => self.state.apply(Action::Seek(frame)),
            None => self.state.apply(Action::SetPlaying(true)),
        };
        if let Some(speed) = start.speed {
            let _ = self.state.apply(Action::SetSpeed(speed));
        }
        if start.live {
            self.live_action(ctx, LiveAction::Toggle);
        }
        if let Some(branch) = start.branch {
            let t = self.state.session.frame;
            match self.engine_junction(t).into_iter().find(|b| b.branch == branch) {
                Some(b) => {
                    let route = RouteChoice::Fake { name: branch.name().into(), points_m: b.points_m };
                    let _ = self.state.apply(Action::SetRoute(route));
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

    /// Applies a live-drive action.
    fn live_action(&mut self, ctx: &egui::Context, command: LiveAction) {
        if command == LiveAction::Toggle {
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
            // The models the recorded drive runs (those loaded, else the shipped ones).
            match live::LiveSim::new(map, self.models.clone(), pose, route.clone()) {
                Ok(sim) => {
                    let control =
                        live::LiveControl { resolution_n: self.state.settings.resolution_n, ..Default::default() };
                    let wake = ctx.clone();
                    let handle = live::LiveHandle::spawn(sim, control.clone(), move || self::wake(&wake));
                    let _ = self.state.apply(Action::SetPlaying(false));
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
            LiveAction::Toggle => {}
            LiveAction::Goal(p) => live.control.goal = Some(p),
            LiveAction::ToggleAutoSteer => live.control.auto_steer = !live.control.auto_steer,
            LiveAction::Faster(d) => live.control.speed_mps = (live.control.speed_mps + d).clamp(0.0, 12.0),
            LiveAction::Steer(k) => live.control.curvature_per_m = k.clamp(-0.2, 0.2),
        }
        live.control.resolution_n = self.state.settings.resolution_n;
        live.handle.send(live.control.clone());
        live.control.goal = None;
    }

    /// Takes in the live drive's newest frame.
    fn sync_live(&mut self) {
        let probe = self.probe_visible();
        let Some(live) = &mut self.live else { return };
        if live.control.resolution_n != self.state.settings.resolution_n || live.control.probe != probe {
            live.control.resolution_n = self.state.settings.resolution_n;
            live.control.probe = probe;
            live.handle.send(live.control.clone());
        }
        self.receive();
    }

    /// Takes in the results that arrived: the worker's, the live drive's.
    fn receive(&mut self) {
        if let Some(live) = &mut self.live {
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
        } else if let Some(view) = self.worker.receive() {
            self.take(view);
        }
    }

    /// Whether the junction probe's pane is shown (then its predictions are asked for).
    fn probe_visible(&self) -> bool {
        self.tree.active_tiles().iter().any(|t| self.tree.tiles.get_pane(t) == Some(&Pane::Probe))
    }

    /// The frame markers of the timeline.
    #[cfg(test)]
    pub fn markers(&self) -> &Markers {
        &self.markers
    }

    /// The sliced worker's state (the browser's), for the pump that runs it between UI frames.
    #[cfg(target_arch = "wasm32")]
    pub fn sliced_state(&self) -> Option<std::rc::Rc<std::cell::RefCell<engine::Sliced>>> {
        self.worker.sliced_state()
    }

    /// The branches of the junction ahead of frame `t`.
    pub fn engine_junction(&self, t: usize) -> Vec<engine::BranchRoute> {
        self.junctions.get(t).cloned().unwrap_or_default()
    }

    /// The request the current state calls for.
    pub fn wanted(&self) -> Request {
        let probe_visible = self.probe_visible();
        Request {
            frame: self.state.session.frame,
            route: self.state.session.route.clone(),
            resolution_n: self.state.settings.resolution_n,
            delay_frames: self.state.settings.delay_frames,
            probe: probe_visible,
            dropout_samples: self.state.settings.dropout.then_some(self.state.settings.dropout_samples),
        }
    }

    /// Sends the wanted request when it differs from the last, takes in results.
    pub fn sync(&mut self) {
        self.receive();
        if self.labels_read != self.state.session.saved_revision {
            // Saved labels: the pipeline's stored ones are stale; ask for the frame again.
            self.labels_read = self.state.session.saved_revision;
            self.worker.send(Job::Labels(self.state.session.saved_labels()));
            self.requested = None;
        }
        let wanted = self.wanted();
        if self.requested.as_ref() != Some(&wanted) {
            self.requested = Some(wanted.clone());
            // Playing, a sliced worker gives each frame out once, with its probe: a UI frame per
            // result. Paused, the frame shows before its probe.
            self.worker.set_probe_after(!self.state.session.playing);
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
            self.profile.add(&view);
        }
        if view.request.route == RouteChoice::Recorded
            && view.request.delay_frames == 0
            && view.request.dropout_samples.is_none()
        {
            self.history.insert(view.request.frame, FrameMetrics::of(&view));
        }
        self.view = Some(view);
    }

    fn advance(&mut self, ctx: &egui::Context) {
        if !self.state.session.playing {
            self.elapsed_s = 0.0;
            return;
        }
        // The time since the last UI frame, at most a second. Playback moves on a frame at a
        // time and waits for the frame it asked for: a frame skipped would cost the next one
        // its streaming encodings (every route's window encoded afresh), so a pipeline slower
        // than playback slows playback instead of falling further behind. Time waited is kept
        // up to a frame, so a pipeline faster than playback keeps its pace.
        let speed = f64::from(self.state.settings.speed).max(1e-3);
        let period = self.state.session.drive.meta().frame_period_s.max(1e-3);
        let dt = ctx.input(|i| f64::from(i.unstable_dt)).min(1.0);
        self.elapsed_s = (self.elapsed_s + dt * speed).min(2.0 * period);
        if self.waiting() || self.worker.pumping() {
            return;
        }
        // (A frame's worth of time added to a remainder of nothing is a frame, rounding aside.)
        if self.elapsed_s / period + 1e-9 >= 1.0 {
            self.elapsed_s -= period;
            let _ = self.state.apply(Action::Advance(1));
        }
    }

    /// Playing, paints again when the next frame is due, not at the display's rate, unless a
    /// result is on its way: it wakes the UI itself. A UI frame costs CPU that the pipeline
    /// shares (lavapipe and SwiftShader draw on the CPU).
    fn schedule_playback(&self, ctx: &egui::Context) {
        if !self.state.session.playing || self.worker.pumping() || self.waiting() {
            return;
        }
        let speed = f64::from(self.state.settings.speed).max(1e-3);
        let period = self.state.session.drive.meta().frame_period_s.max(1e-3);
        let due_s = ((period - self.elapsed_s) / speed).clamp(0.0, 1.0);
        ctx.request_repaint_after(std::time::Duration::from_secs_f64(due_s));
    }

    /// Whether the frame last asked for has not come back yet from the worker thread (the
    /// browser's pump: [`Worker::pumping`]).
    fn waiting(&self) -> bool {
        matches!(self.worker, Worker::Thread { .. })
            && self.requested.as_ref().is_some_and(|r| self.view.as_ref().map(|v| &v.request) != Some(r))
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
            if save && self.state.apply(Action::Save).is_err() {
                return;
            }
            // Quitting without saving is a decision, not a crash: nothing to recover next time.
            let _ = self.state.session.clear_recovery();
            self.confirm_close = false;
            self.closing = true;
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    /// Runs a key or menu command: most become actions on the state, the rest open files,
    /// reset the layout or drive live.
    fn run_command(&mut self, ctx: &egui::Context, command: UiCommand, actions: &mut Vec<Action>) {
        use UiCommand as C;
        let s = &self.state.settings;
        let action = match command {
            C::OpenFolder | C::OpenZip | C::OpenDemo | C::LoadWeights => {
                self.open_command(ctx, command);
                return;
            }
            C::ResetLayout => {
                self.tree = default_layout();
                return;
            }
            C::Save => Action::Save,
            C::Undo => Action::Undo,
            C::Redo => Action::Redo,
            C::Propagate => Action::Propagate,
            C::ToggleOverlay(o) => Action::ToggleOverlay(o),
            C::ToggleHelp => Action::ToggleHelp,
            C::TogglePlay => Action::TogglePlay,
            C::StepForward => Action::Step(1),
            C::StepBack => Action::Step(-1),
            C::FirstFrame => Action::JumpStart,
            C::LastFrame => Action::JumpEnd,
            C::Slower => Action::SetSpeed(s.speed / 2.0),
            C::Faster => Action::SetSpeed(s.speed * 2.0),
            C::RecordedRoute => Action::SetRoute(RouteChoice::Recorded),
            C::Branch(b) => match self.view.as_ref().and_then(|v| v.junction.iter().find(|r| r.branch == b)) {
                Some(r) => Action::SetRoute(RouteChoice::Fake { name: b.name().into(), points_m: r.points_m.clone() }),
                None => {
                    self.state.status = format!("no {} branch at the junction ahead", b.name());
                    return;
                }
            },
            C::FewerCurves => Action::SetResolution(s.resolution_n.saturating_sub(2)),
            C::MoreCurves => Action::SetResolution(s.resolution_n + 2),
            C::LessDelay => Action::SetDelay(s.delay_frames.saturating_sub(1)),
            C::MoreDelay => Action::SetDelay(s.delay_frames + 1),
            C::ToggleDropout => Action::ToggleDropout,
            C::SetTool(t) => Action::SetTool(t),
            C::ToggleLive => Action::Live(LiveAction::Toggle),
            C::ToggleAutoSteer => Action::Live(LiveAction::ToggleAutoSteer),
            C::LiveFaster => Action::Live(LiveAction::Faster(1.0)),
            C::LiveSlower => Action::Live(LiveAction::Faster(-1.0)),
            C::SteerLeft => Action::Live(LiveAction::Steer(0.1)),
            C::SteerRight => Action::Live(LiveAction::Steer(-0.1)),
        };
        actions.push(action);
    }

    /// One frame of the UI.
    pub fn frame_ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        let mut ui_commands = self.keys(&ctx);
        let mut commands: Vec<Action> = Vec::new();
        if let Some(k) = self.held_steering(&ctx) {
            commands.push(Action::Live(LiveAction::Steer(k)));
        }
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
        // What arrived since the last UI frame is drawn in this one (a result wakes one UI
        // frame), and playback moves on from it; requests go out at the end, after this frame's
        // commands.
        self.receive();
        self.advance(&ctx);
        egui::Panel::top("menu").show(ui, |ui| self.menu_bar_ui(ui, &mut ui_commands, &mut commands));
        self.help_ui(&ctx, &mut commands);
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
                        commands.push(Action::Live(LiveAction::Toggle));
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
                profile: &self.profile,
                commands: &mut commands,
            };
            self.tree.ui(&mut behavior, ui);
        });
        for command in ui_commands {
            self.run_command(&ctx, command, &mut commands);
        }
        for command in commands {
            match command {
                Action::Live(c) => self.live_action(&ctx, c),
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
        self.schedule_playback(&ctx);
        if self.worker.busy() {
            // Sliced computation without a pump: the next slice runs next frame.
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
        // Only a new title: a viewport command asks for another UI frame.
        let title = format!("DeepGoal — {}{dirty}", self.state.session.drive.source_name());
        if self.title != title {
            ctx.send_viewport_cmd(egui::ViewportCommand::Title(title.clone()));
            self.title = title;
        }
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
