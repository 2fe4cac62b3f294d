//! The GUI's state and the commands that change it. Views never change the state directly:
//! they emit [`Action`]s, and [`State::apply`] is the one place they take effect, which is also
//! where undo and redo live. Nothing here draws, so it is tested (and fuzzed) without a window.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::sync::Arc;

use deepgoal_core::drive::Drive;
use deepgoal_core::label::{LabelMap, Provenance, Source, propagate_intention, write_label};
use deepgoal_core::motion::{MAX_CURVES, MIN_CURVES};
use serde::{Deserialize, Serialize};

use super::annotate::Edit;
use super::engine::{RouteChoice, stored_label};

/// The overlays of the camera view.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Overlay {
    /// The network's intention (green).
    Prediction,
    /// The demonstrated (label) intention (red).
    Demonstration,
    /// Where both agree (blue).
    Intersection,
    /// Spline-fitted boundaries of the predicted region.
    Boundaries,
    /// Laser points, coloured by range.
    Laser,
    /// The route image in the top-left corner.
    RouteInset,
    /// IoU / cover_rate / Δyaw in the top-right corner.
    Metrics,
    /// Where dropout samples disagree (orange), with dropout sampling on.
    Spread,
}

impl Overlay {
    /// Every overlay, in menu order.
    pub const ALL: [Overlay; 8] = [
        Overlay::Prediction,
        Overlay::Demonstration,
        Overlay::Intersection,
        Overlay::Boundaries,
        Overlay::Laser,
        Overlay::RouteInset,
        Overlay::Metrics,
        Overlay::Spread,
    ];

    /// The menu name.
    pub fn name(self) -> &'static str {
        match self {
            Overlay::Prediction => "prediction",
            Overlay::Demonstration => "demonstration",
            Overlay::Intersection => "intersection",
            Overlay::Boundaries => "boundaries",
            Overlay::Laser => "laser",
            Overlay::RouteInset => "route inset",
            Overlay::Metrics => "metrics",
            Overlay::Spread => "dropout spread",
        }
    }
}

/// What a drag on the camera view does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Tool {
    /// Pan (drag) and zoom (scroll).
    Navigate,
    /// Paint intention.
    Brush,
    /// Remove intention.
    Eraser,
    /// Click vertices, Enter (or a click on the first vertex) fills the polygon.
    Polygon,
    /// Flood-fill the clicked region with intention.
    Fill,
}

impl Tool {
    /// Every tool, in toolbar order.
    pub const ALL: [Tool; 5] = [Tool::Navigate, Tool::Brush, Tool::Eraser, Tool::Polygon, Tool::Fill];

    /// The toolbar name.
    pub fn name(self) -> &'static str {
        match self {
            Tool::Navigate => "navigate",
            Tool::Brush => "brush",
            Tool::Eraser => "eraser",
            Tool::Polygon => "polygon",
            Tool::Fill => "fill",
        }
    }
}

/// What persists between runs (eframe's storage).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Settings {
    /// Overlays shown.
    pub overlays: BTreeSet<Overlay>,
    /// Number of candidate curves (odd, 3–23).
    pub resolution_n: usize,
    /// Vision delay, frames.
    pub delay_frames: usize,
    /// Playback speed.
    pub speed: f32,
    /// Opacity of the intention overlays.
    pub opacity: f32,
    /// Brush radius, image pixels.
    pub brush_radius_px: f32,
    /// Frames a propagation reaches.
    pub propagate_frames: usize,
    /// The annotation tool.
    pub tool: Tool,
    /// Drive folders opened, newest first.
    pub recent_drives: Vec<PathBuf>,
    /// Inference dropout on: the intention is the mean of `dropout_samples` samples (the
    /// paper's test-time sampling), their spread shown over the camera.
    pub dropout: bool,
    /// Dropout samples per frame.
    pub dropout_samples: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            overlays: [
                Overlay::Prediction,
                Overlay::Demonstration,
                Overlay::Intersection,
                Overlay::RouteInset,
                Overlay::Metrics,
                Overlay::Spread,
            ]
            .into(),
            resolution_n: 7,
            delay_frames: 0,
            speed: 1.0,
            opacity: 0.5,
            brush_radius_px: 8.0,
            propagate_frames: 5,
            tool: Tool::Navigate,
            recent_drives: Vec::new(),
            dropout: false,
            dropout_samples: 4,
        }
    }
}

/// Drive folders remembered in File → recent drives.
pub const MAX_RECENT_DRIVES: usize = 10;

/// The most dropout samples a frame takes.
pub const MAX_DROPOUT_SAMPLES: usize = 16;

/// The longest vision delay the slider offers: 2 s at 0.3 s a frame.
pub const MAX_DELAY_FRAMES: usize = 7;

impl Settings {
    /// The settings with every value brought into its range (a stored file may be old or
    /// edited by hand).
    pub fn sanitized(mut self) -> Self {
        self.resolution_n = odd_resolution(self.resolution_n);
        self.delay_frames = self.delay_frames.min(MAX_DELAY_FRAMES);
        self.speed = if self.speed.is_finite() { self.speed.clamp(0.25, 4.0) } else { 1.0 };
        self.opacity = if self.opacity.is_finite() { self.opacity.clamp(0.05, 1.0) } else { 0.5 };
        self.brush_radius_px =
            if self.brush_radius_px.is_finite() { self.brush_radius_px.clamp(1.0, 60.0) } else { 8.0 };
        self.propagate_frames = self.propagate_frames.clamp(1, 30);
        self.recent_drives.truncate(MAX_RECENT_DRIVES);
        self.dropout_samples = self.dropout_samples.clamp(1, MAX_DROPOUT_SAMPLES);
        self
    }
}

/// `n` clamped to the odd resolutions 3…23.
fn odd_resolution(n: usize) -> usize {
    let n = n.clamp(MIN_CURVES, MAX_CURVES);
    if n.is_multiple_of(2) { n - 1 } else { n }
}

/// Everything a user can do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Play or pause.
    TogglePlay,
    /// Play (true) or pause.
    SetPlaying(bool),
    /// Playback moves on this many frames (stops at the last).
    Advance(usize),
    /// Step by frames (pauses).
    Step(i64),
    /// Go to a frame.
    Seek(usize),
    /// First frame.
    JumpStart,
    /// Last frame.
    JumpEnd,
    /// Playback speed.
    SetSpeed(f32),
    /// Show or hide an overlay.
    ToggleOverlay(Overlay),
    /// Number of candidate curves.
    SetResolution(usize),
    /// Vision delay, frames.
    SetDelay(usize),
    /// The annotation tool.
    SetTool(Tool),
    /// Brush radius, pixels.
    SetBrush(f32),
    /// Overlay opacity.
    SetOpacity(f32),
    /// The route shown to the network (undoable).
    SetRoute(RouteChoice),
    /// Edit the current frame's label (undoable).
    Edit(Edit),
    /// Carry the current frame's label to the next `propagate_frames` frames (undoable).
    Propagate,
    /// How many frames a propagation reaches.
    SetPropagateFrames(usize),
    /// Inference dropout on or off.
    ToggleDropout,
    /// Dropout samples per frame.
    SetDropoutSamples(usize),
    /// Show or hide the key table.
    ToggleHelp,
    /// A drive folder was opened: first in the recent drives.
    RememberDrive(PathBuf),
    /// Undo the last route change or label edit.
    Undo,
    /// Redo what was undone.
    Redo,
    /// Write the edited labels.
    Save,
    /// Live drive mode (handled by the app, which owns the simulation).
    Live(LiveAction),
}

/// What the user tells the live drive.
#[derive(Debug, Clone, PartialEq)]
pub enum LiveAction {
    /// Start from the current frame's pose, or stop.
    Toggle,
    /// Route to this map point.
    Goal(nalgebra::Point2<f64>),
    /// Steer by the chosen curvature, or by hand.
    ToggleAutoSteer,
    /// Change the speed by this much, m/s.
    Faster(f64),
    /// Hand steering curvature, 1/m (used when auto-steer is off).
    Steer(f64),
}

/// One undoable change.
#[derive(Debug, Clone, PartialEq)]
enum Change {
    Route { before: RouteChoice, after: RouteChoice },
    Labels(Vec<LabelChange>),
}

#[derive(Debug, Clone, PartialEq)]
struct LabelChange {
    frame: usize,
    before: Option<LabelMap>,
    after: LabelMap,
}

/// The open drive and what the user did to it.
pub struct Session {
    /// The drive.
    pub drive: Arc<Drive>,
    /// The current frame.
    pub frame: usize,
    /// Whether playback runs.
    pub playing: bool,
    /// The route shown to the network.
    pub route: RouteChoice,
    /// Edited labels by frame (saved or not).
    edits: BTreeMap<usize, LabelMap>,
    /// What the label files of edited frames hold (after open or the last save).
    on_disk: BTreeMap<usize, LabelMap>,
    /// Frames whose label on disk is a corrected one.
    corrected: BTreeSet<usize>,
    /// Where labels are saved: the drive folder, or a folder beside the embedded demo.
    pub label_dir: Option<PathBuf>,
    /// Where unsaved edits are autosaved, to recover them after a crash.
    pub recovery_dir: Option<PathBuf>,
    undo: Vec<Change>,
    redo: Vec<Change>,
    /// Bumped by every label change, so views know to redraw.
    pub label_revision: u64,
    /// Bumped by every save, so the pipeline reads the stored labels again.
    pub saved_revision: u64,
    /// Whether the key table is shown over the views.
    pub help_open: bool,
}

/// Who edits labels: the user's login name when there is one.
fn editor() -> String {
    std::env::var("USER")
        .ok()
        .filter(|u| !u.is_empty())
        .map_or_else(|| "deepgoal gui".into(), |u| format!("{u} (deepgoal gui)"))
}

fn now_rfc3339() -> String {
    time::OffsetDateTime::now_utc().format(&time::format_description::well_known::Rfc3339).unwrap_or_default()
}

impl Session {
    /// A session on `drive`; labels save into `label_dir`. Frames corrected on disk are found
    /// from the drive's provenance table.
    pub fn new(drive: Arc<Drive>, label_dir: Option<PathBuf>) -> Self {
        let corrected = deepgoal_core::label::read_provenance(&drive)
            .map(|t| t.into_iter().filter(|(_, p)| p.source == Source::Corrected).map(|(f, _)| f).collect())
            .unwrap_or_default();
        Self {
            drive,
            frame: 0,
            playing: false,
            route: RouteChoice::Recorded,
            edits: BTreeMap::new(),
            on_disk: BTreeMap::new(),
            corrected,
            label_dir,
            recovery_dir: None,
            undo: Vec::new(),
            redo: Vec::new(),
            label_revision: 0,
            saved_revision: 0,
            help_open: false,
        }
    }

    /// The edited label of `frame`, if the user changed it.
    pub fn edited(&self, frame: usize) -> Option<&LabelMap> {
        self.edits.get(&frame)
    }

    /// Frames with edits not yet saved.
    pub fn dirty_frames(&self) -> Vec<usize> {
        self.edits.iter().filter(|(f, m)| self.on_disk.get(f) != Some(*m)).map(|(f, _)| *f).collect()
    }

    /// Frames whose label is a correction (saved or edited).
    pub fn corrected_frames(&self) -> BTreeSet<usize> {
        self.corrected.iter().copied().chain(self.edits.keys().copied()).collect()
    }

    /// Whether anything can be undone / redone.
    pub fn can_undo(&self) -> (bool, bool) {
        (!self.undo.is_empty(), !self.redo.is_empty())
    }

    fn label_of(&self, frame: usize) -> Result<LabelMap, String> {
        match self.edits.get(&frame) {
            Some(m) => Ok(m.clone()),
            None => stored_label(&self.drive, frame).map(|(m, _)| m),
        }
    }

    fn set_label(&mut self, frame: usize, map: Option<LabelMap>) {
        match map {
            Some(m) => {
                self.edits.insert(frame, m);
            }
            None => {
                self.edits.remove(&frame);
            }
        }
        self.label_revision += 1;
    }

    /// Applies a change in one direction (`forward`: after, else before).
    fn replay(&mut self, change: &Change, forward: bool) {
        match change {
            Change::Route { before, after } => self.route = if forward { after } else { before }.clone(),
            Change::Labels(changes) => {
                for c in changes {
                    let map = if forward { Some(c.after.clone()) } else { c.before.clone() };
                    self.set_label(c.frame, map);
                }
            }
        }
    }

    fn record(&mut self, change: Change) {
        self.replay(&change, true);
        self.undo.push(change);
        self.redo.clear();
        // Label snapshots are ~200 kB each: keep the last hundred changes.
        if self.undo.len() > 100 {
            self.undo.remove(0);
        }
    }

    /// Writes the unsaved edits into the recovery folder (replacing what was there), so a
    /// crash loses at most the edits since the last autosave. Returns how many were written.
    pub fn autosave(&mut self) -> Result<usize, String> {
        let Some(dir) = self.recovery_dir.clone() else { return Ok(0) };
        let dirty = self.dirty_frames();
        let labels = dir.join("labels");
        // Frames saved (or undone) since the last autosave leave the folder.
        if let Ok(entries) = std::fs::read_dir(&labels) {
            for entry in entries.flatten() {
                let name = entry.file_name().to_string_lossy().into_owned();
                let frame = name.strip_suffix(".png").and_then(|n| n.parse::<usize>().ok());
                if frame.is_some_and(|f| !dirty.contains(&f)) {
                    std::fs::remove_file(entry.path()).map_err(|e| format!("{}: {e}", entry.path().display()))?;
                }
            }
        }
        let provenance = Provenance { source: Source::Corrected, editor: editor(), time: now_rfc3339() };
        for &frame in &dirty {
            write_label(&dir, frame, &self.edits[&frame], &provenance).map_err(|e| e.to_string())?;
        }
        Ok(dirty.len())
    }

    /// Takes in the edits an earlier session autosaved and never saved: they come back as
    /// unsaved edits. Returns how many.
    pub fn recover(&mut self) -> Result<usize, String> {
        let Some(dir) = &self.recovery_dir else { return Ok(0) };
        let size = (self.drive.camera().width(), self.drive.camera().height());
        let found = deepgoal_core::label::read_label_dir(dir, size).map_err(|e| e.to_string())?;
        let n = found.len();
        let len = self.drive.len();
        for (frame, map) in found.into_iter().filter(|(f, _)| *f < len) {
            self.set_label(frame, Some(map));
        }
        Ok(n)
    }

    /// Forgets the autosaved edits (after a save, or when the user quits without saving).
    pub fn clear_recovery(&mut self) -> Result<(), String> {
        match &self.recovery_dir {
            Some(dir) if dir.exists() => std::fs::remove_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display())),
            _ => Ok(()),
        }
    }

    /// The labels saved in this session, by frame.
    pub fn saved_labels(&self) -> Vec<(usize, LabelMap)> {
        self.on_disk.iter().map(|(f, m)| (*f, m.clone())).collect()
    }

    /// Writes the edited labels (class-id PNG + provenance "corrected", each atomically).
    fn save(&mut self) -> Result<usize, String> {
        let dirty = self.dirty_frames();
        if dirty.is_empty() {
            return Ok(0);
        }
        let dir = self.label_dir.clone().ok_or("this drive has no folder to save labels into")?;
        let provenance = Provenance { source: Source::Corrected, editor: editor(), time: now_rfc3339() };
        for &frame in &dirty {
            let map = &self.edits[&frame];
            write_label(&dir, frame, map, &provenance).map_err(|e| e.to_string())?;
            self.on_disk.insert(frame, map.clone());
            self.corrected.insert(frame);
        }
        self.saved_revision += 1;
        // What an earlier save killed mid-write left behind; the labels are saved either way.
        let _ = deepgoal_core::fsio::remove_stale_temps(&dir.join("labels"));
        self.clear_recovery()?;
        Ok(dirty.len())
    }
}

/// The whole state: persisted settings and the session.
pub struct State {
    /// Persisted between runs.
    pub settings: Settings,
    /// The open drive.
    pub session: Session,
    /// The last message for the status bar.
    pub status: String,
}

impl State {
    /// A state on `session`.
    pub fn new(settings: Settings, session: Session) -> Self {
        Self { settings: settings.sanitized(), session, status: String::new() }
    }

    fn last_frame(&self) -> usize {
        self.session.drive.len().saturating_sub(1)
    }

    /// Applies one command; an error is also left in `status`.
    pub fn apply(&mut self, command: Action) -> Result<(), String> {
        let result = self.apply_inner(command);
        if let Err(e) = &result {
            self.status = e.clone();
        }
        result
    }

    fn apply_inner(&mut self, command: Action) -> Result<(), String> {
        let last = self.last_frame();
        let s = &mut self.session;
        match command {
            Action::TogglePlay => {
                if !s.playing && s.frame >= last {
                    s.frame = 0;
                }
                s.playing = !s.playing;
            }
            Action::Step(delta) => {
                s.playing = false;
                s.frame = (s.frame as i64 + delta).clamp(0, last as i64) as usize;
            }
            Action::SetPlaying(playing) => s.playing = playing,
            Action::Advance(frames) => {
                s.frame = (s.frame + frames).min(last);
                if s.frame == last {
                    s.playing = false;
                }
            }
            Action::Seek(frame) => s.frame = frame.min(last),
            Action::JumpStart => s.frame = 0,
            Action::JumpEnd => s.frame = last,
            Action::SetSpeed(speed) => {
                self.settings.speed = if speed.is_finite() { speed.clamp(0.25, 4.0) } else { 1.0 }
            }
            Action::ToggleOverlay(o) => {
                if !self.settings.overlays.remove(&o) {
                    self.settings.overlays.insert(o);
                }
            }
            Action::SetResolution(n) => self.settings.resolution_n = odd_resolution(n),
            Action::SetDelay(d) => self.settings.delay_frames = d.min(MAX_DELAY_FRAMES),
            Action::SetTool(t) => self.settings.tool = t,
            Action::SetPropagateFrames(n) => self.settings.propagate_frames = n.clamp(1, 30),
            Action::ToggleDropout => self.settings.dropout = !self.settings.dropout,
            Action::SetDropoutSamples(n) => self.settings.dropout_samples = n.clamp(1, MAX_DROPOUT_SAMPLES),
            Action::ToggleHelp => s.help_open = !s.help_open,
            Action::RememberDrive(path) => {
                let recent = &mut self.settings.recent_drives;
                recent.retain(|p| p != &path);
                recent.insert(0, path);
                recent.truncate(MAX_RECENT_DRIVES);
            }
            Action::SetBrush(r) => self.settings.brush_radius_px = if r.is_finite() { r.clamp(1.0, 60.0) } else { 8.0 },
            Action::SetOpacity(a) => self.settings.opacity = if a.is_finite() { a.clamp(0.05, 1.0) } else { 0.5 },
            Action::SetRoute(route) => {
                if route != s.route {
                    let change = Change::Route { before: s.route.clone(), after: route };
                    s.record(change);
                }
            }
            Action::Edit(edit) => {
                let frame = s.frame;
                let before = s.edits.get(&frame).cloned();
                let mut after = s.label_of(frame)?;
                edit.apply(&mut after);
                s.record(Change::Labels(vec![LabelChange { frame, before, after }]));
            }
            Action::Propagate => {
                let from = s.frame;
                let source = s.label_of(from)?;
                let poses = s.drive.poses();
                let pose_from = poses[from].pose.to_pose2();
                let mut changes = Vec::new();
                let to = (from + self.settings.propagate_frames).min(last);
                for (frame, pose) in poses.iter().enumerate().take(to + 1).skip(from + 1) {
                    let target = s.label_of(frame)?;
                    let after =
                        propagate_intention(&source, &pose_from, &target, &pose.pose.to_pose2(), s.drive.camera());
                    changes.push(LabelChange { frame, before: s.edits.get(&frame).cloned(), after });
                }
                if changes.is_empty() {
                    return Err("the last frame has no next frames to propagate to".into());
                }
                let n = changes.len();
                s.record(Change::Labels(changes));
                self.status = format!("label of frame {from} carried to the next {n} frames");
            }
            Action::Undo => {
                if let Some(change) = s.undo.pop() {
                    s.replay(&change, false);
                    s.redo.push(change);
                }
            }
            Action::Redo => {
                if let Some(change) = s.redo.pop() {
                    s.replay(&change, true);
                    s.undo.push(change);
                }
            }
            // The app applies these: the live simulation is not part of the state.
            Action::Live(_) => {}
            Action::Save => {
                let n = s.save()?;
                let dir = s.label_dir.as_ref().map_or(String::new(), |d| d.display().to_string());
                self.status = format!("saved {n} label{} to {dir}", if n == 1 { "" } else { "s" });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use deepgoal_core::label::Class;

    fn state() -> State {
        let drive = Arc::new(crate::demo::demo_drive().unwrap());
        State::new(Settings::default(), Session::new(drive, None))
    }

    fn stroke() -> Action {
        Action::Edit(Edit::Stroke { points: vec![[100.0, 20.0], [200.0, 20.0]], radius_px: 6.0, erase: false })
    }

    #[test]
    fn steps_clamp_to_the_drive_and_pause_playback() {
        let mut s = state();
        s.apply(Action::TogglePlay).unwrap();
        assert!(s.session.playing);
        s.apply(Action::Step(-5)).unwrap();
        assert_eq!((s.session.frame, s.session.playing), (0, false));
        s.apply(Action::Seek(10_000)).unwrap();
        assert_eq!(s.session.frame, s.session.drive.len() - 1);
        s.apply(Action::SetResolution(8)).unwrap();
        assert_eq!(s.settings.resolution_n, 7);
        s.apply(Action::SetResolution(99)).unwrap();
        assert_eq!(s.settings.resolution_n, 23);
    }

    #[test]
    fn an_edit_undoes_and_redoes_to_the_same_label() {
        let mut s = state();
        s.apply(Action::Seek(40)).unwrap();
        let generated = stored_label(&s.session.drive, 40).unwrap().0;
        s.apply(stroke()).unwrap();
        let edited = s.session.edited(40).unwrap().clone();
        assert!(edited.count(Class::Intention) > generated.count(Class::Intention));
        assert_eq!(s.session.dirty_frames(), vec![40]);
        s.apply(Action::Undo).unwrap();
        assert!(s.session.edited(40).is_none());
        assert!(s.session.dirty_frames().is_empty());
        s.apply(Action::Redo).unwrap();
        assert_eq!(s.session.edited(40), Some(&edited));
        // A new edit clears the redo history.
        s.apply(Action::Undo).unwrap();
        s.apply(Action::SetRoute(RouteChoice::Offset(Default::default()))).unwrap();
        assert_eq!(s.session.can_undo(), (true, false));
    }

    #[test]
    fn saving_without_a_folder_is_an_error_and_keeps_the_edit() {
        let mut s = state();
        s.apply(stroke()).unwrap();
        let error = s.apply(Action::Save).unwrap_err();
        assert!(error.contains("no folder"), "{error}");
        assert_eq!(s.session.dirty_frames(), vec![0]);
    }

    #[test]
    fn saved_labels_are_corrected_on_disk_and_clean_in_the_session() {
        let dir = tempfile::tempdir().unwrap();
        let drive = Arc::new(crate::demo::demo_drive().unwrap());
        let mut s = State::new(Settings::default(), Session::new(drive, Some(dir.path().to_path_buf())));
        s.apply(Action::Seek(12)).unwrap();
        s.apply(stroke()).unwrap();
        // A save killed mid-write by a process that is gone (PID beyond the kernel's maximum).
        std::fs::create_dir_all(dir.path().join("labels")).unwrap();
        let stale = dir.path().join("labels/.000012.png.4194305.tmp");
        std::fs::write(&stale, b"half a png").unwrap();
        s.apply(Action::Save).unwrap();
        assert!(s.session.dirty_frames().is_empty(), "{}", s.status);
        assert!(dir.path().join("labels/000012.png").is_file());
        assert!(!stale.exists(), "the dead writer's temporary file is swept up by the save");
        let table = std::fs::read_to_string(dir.path().join("labels/provenance.csv")).unwrap();
        assert!(table.lines().any(|l| l.starts_with("12,corrected,")), "{table}");
        assert!(s.session.corrected_frames().contains(&12));
    }

    #[test]
    fn autosaved_edits_come_back_after_a_crash_and_go_when_saved() {
        let (labels, recovery) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let drive = Arc::new(crate::demo::demo_drive().unwrap());
        let session = |drive: &Arc<Drive>| {
            let mut s = Session::new(drive.clone(), Some(labels.path().to_path_buf()));
            s.recovery_dir = Some(recovery.path().join("demo"));
            State::new(Settings::default(), s)
        };
        let mut s = session(&drive);
        s.apply(Action::Seek(21)).unwrap();
        s.apply(stroke()).unwrap();
        assert_eq!(s.session.autosave().unwrap(), 1);
        let edited = s.session.edited(21).unwrap().clone();
        drop(s); // the crash: nothing saved

        let mut s = session(&drive);
        assert_eq!(s.session.recover().unwrap(), 1);
        assert_eq!(s.session.edited(21), Some(&edited));
        assert_eq!(s.session.dirty_frames(), vec![21], "recovered edits are unsaved");
        s.apply(Action::Save).unwrap();
        assert!(!recovery.path().join("demo").exists(), "a save clears the recovery folder");
        let mut s = session(&drive);
        assert_eq!(s.session.recover().unwrap(), 0);
    }

    #[test]
    fn propagation_fills_the_next_frames_and_undoes_as_one_step() {
        let mut s = state();
        s.apply(Action::Seek(30)).unwrap();
        s.apply(stroke()).unwrap();
        s.apply(Action::Propagate).unwrap();
        let frames: Vec<usize> = (31..=35).collect();
        for &f in &frames {
            assert!(s.session.edited(f).is_some(), "frame {f}");
        }
        s.apply(Action::Undo).unwrap();
        assert!(frames.iter().all(|&f| s.session.edited(f).is_none()));
        assert!(s.session.edited(30).is_some(), "the stroke itself stays");
    }

    #[test]
    fn stored_settings_out_of_range_are_brought_back() {
        let odd = Settings { resolution_n: 4, speed: f32::NAN, delay_frames: 50, ..Settings::default() }.sanitized();
        assert_eq!((odd.resolution_n, odd.speed, odd.delay_frames), (3, 1.0, MAX_DELAY_FRAMES));
        let text = toml::to_string(&Settings::default()).unwrap();
        assert_eq!(toml::from_str::<Settings>(&text).unwrap(), Settings::default());
    }

    /// Random command sequences (the GUI's fuzz): any sequence keeps the state valid, an
    /// undo after a redo (and a redo after an undo) returns the same state, and every save
    /// writes files that read back equal to the edits.
    mod fuzz {
        use super::*;
        use deepgoal_core::route::local::RouteOffset;
        use proptest::prelude::*;

        fn point() -> impl Strategy<Value = [f32; 2]> {
            // Inside the 648 × 314 image and well outside it.
            [(-100.0f32..760.0), (-100.0f32..420.0)]
        }

        fn command() -> impl Strategy<Value = Action> {
            let route = prop_oneof![
                Just(RouteChoice::Recorded),
                (-5.0f64..5.0, -5.0f64..5.0, -0.5f64..0.5)
                    .prop_map(|(dx_m, dy_m, dyaw_rad)| RouteChoice::Offset(RouteOffset { dx_m, dy_m, dyaw_rad })),
                prop::collection::vec((-200.0f64..200.0, -200.0f64..200.0), 0..5).prop_map(|p| RouteChoice::Fake {
                    name: "drawn".into(),
                    points_m: Arc::new(p.into_iter().map(|(x, y)| nalgebra::Point2::new(x, y)).collect()),
                }),
            ];
            let edit = prop_oneof![
                (prop::collection::vec(point(), 0..6), -5.0f32..80.0, any::<bool>())
                    .prop_map(|(points, radius_px, erase)| Edit::Stroke { points, radius_px, erase }),
                prop::collection::vec(point(), 0..7).prop_map(|vertices| Edit::Polygon { vertices }),
                ((0u32..800), (0u32..500), 0usize..4).prop_map(|(u, v, c)| Edit::Fill {
                    at: [u, v],
                    class: [Class::Unknown, Class::Free, Class::Obstacle, Class::Intention][c],
                }),
            ];
            prop_oneof![
                1 => Just(Action::TogglePlay),
                1 => (-400i64..400).prop_map(Action::Step),
                1 => (0usize..1000).prop_map(Action::Seek),
                1 => Just(Action::JumpStart),
                1 => Just(Action::JumpEnd),
                1 => any::<f32>().prop_map(Action::SetSpeed),
                1 => (0usize..40).prop_map(Action::SetResolution),
                1 => (0usize..40).prop_map(Action::SetDelay),
                1 => any::<f32>().prop_map(Action::SetBrush),
                1 => any::<f32>().prop_map(Action::SetOpacity),
                1 => (0usize..Overlay::ALL.len()).prop_map(|i| Action::ToggleOverlay(Overlay::ALL[i])),
                1 => (0usize..Tool::ALL.len()).prop_map(|i| Action::SetTool(Tool::ALL[i])),
                1 => route.prop_map(Action::SetRoute),
                3 => edit.prop_map(Action::Edit),
                1 => Just(Action::Propagate),
                3 => Just(Action::Undo),
                2 => Just(Action::Redo),
                1 => Just(Action::Save),
            ]
        }

        /// What undo/redo act on.
        fn snapshot(s: &State) -> (RouteChoice, BTreeMap<usize, LabelMap>) {
            (s.session.route.clone(), s.session.edits.clone())
        }

        proptest! {
            #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]
            #[test]
            fn random_command_sequences_keep_the_state_valid(commands in prop::collection::vec(command(), 1..30)) {
                let dir = tempfile::tempdir().unwrap();
                let drive = Arc::new(crate::demo::demo_drive().unwrap());
                let last = drive.len() - 1;
                let mut s = State::new(Settings::default(), Session::new(drive, Some(dir.path().to_path_buf())));
                for command in commands {
                    let saving = command == Action::Save;
                    // Errors are fine (a propagation from the last frame); panics are not.
                    let _ = s.apply(command);
                    let (st, se) = (&s.settings, &s.session);
                    prop_assert!(se.frame <= last);
                    prop_assert!(st.resolution_n % 2 == 1 && (3..=23).contains(&st.resolution_n));
                    prop_assert!(st.delay_frames <= MAX_DELAY_FRAMES);
                    prop_assert!((0.25..=4.0).contains(&st.speed) && (0.05..=1.0).contains(&st.opacity));
                    prop_assert!(st.brush_radius_px.is_finite() && st.brush_radius_px >= 1.0);
                    for map in se.edits.values() {
                        let size = (map.width(), map.height());
                        prop_assert_eq!(size, (se.drive.camera().width(), se.drive.camera().height()));
                    }
                    let (undo, redo) = se.can_undo();
                    let before = snapshot(&s);
                    if undo {
                        s.apply(Action::Undo).unwrap();
                        s.apply(Action::Redo).unwrap();
                        prop_assert!(snapshot(&s) == before, "undo then redo changed the state");
                    }
                    if redo {
                        s.apply(Action::Redo).unwrap();
                        s.apply(Action::Undo).unwrap();
                        prop_assert!(snapshot(&s) == before, "redo then undo changed the state");
                    }
                    if saving && s.session.dirty_frames().is_empty() {
                        // Everything saved reads back as it is in the session.
                        let reopened = crate::demo::demo_drive_with_labels(Some(dir.path())).unwrap();
                        for (frame, map) in &s.session.edits {
                            let (on_disk, corrected) = stored_label(&reopened, *frame).unwrap();
                            prop_assert!(corrected, "frame {} saved as corrected", frame);
                            prop_assert!(&on_disk == map, "frame {} reads back different", frame);
                        }
                    }
                }
            }
        }
    }
}
