//! Opening drives and weight files: folders and zips on a thread natively, the browser's file
//! dialog and dropped files on the web; the session is replaced when the drive is there.

use std::path::PathBuf;

use deepgoal_core::net::Weights;

use super::App;
use super::commands::UiCommand;
use super::engine::Job;
#[cfg(not(target_arch = "wasm32"))]
use super::engine::shipped_models;
use super::layout::default_layout;
use super::setup::Setup;
use super::state::Action;

impl App {
    /// The File menu's commands that open something, through a native file dialog or the
    /// browser's (which answers in a later frame).
    pub(super) fn open_command(&mut self, ctx: &egui::Context, command: UiCommand) {
        #[cfg(target_arch = "wasm32")]
        let _ = ctx;
        match command {
            #[cfg(not(target_arch = "wasm32"))]
            UiCommand::OpenFolder => {
                if let Some(path) = rfd::FileDialog::new().pick_folder() {
                    self.open_folder(path);
                }
            }
            #[cfg(not(target_arch = "wasm32"))]
            UiCommand::OpenZip => {
                if let Some(path) = rfd::FileDialog::new().add_filter("zip", &["zip"]).pick_file() {
                    self.open_folder(path);
                }
            }
            #[cfg(not(target_arch = "wasm32"))]
            UiCommand::OpenDemo => match Setup::demo(super::app_data_dir().map(|d| d.join("demo-drive"))) {
                Ok(setup) => self.open(ctx, setup),
                Err(e) => self.state.status = format!("{e:#}"),
            },
            #[cfg(not(target_arch = "wasm32"))]
            UiCommand::LoadWeights => {
                if let Some(path) = rfd::FileDialog::new().add_filter("safetensors", &["safetensors"]).pick_file() {
                    self.load_weights(&path);
                }
            }
            #[cfg(target_arch = "wasm32")]
            UiCommand::OpenZip => self.picked_drive = Some(Self::pick_file(("zip", &["zip"]))),
            #[cfg(target_arch = "wasm32")]
            UiCommand::LoadWeights => self.picked_weights = Some(Self::pick_file(("safetensors", &["safetensors"]))),
            _ => {}
        }
    }

    /// Replaces the session with another drive (same settings, layout and models kind).
    pub(super) fn open(&mut self, ctx: &egui::Context, setup: Setup) {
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
    pub(super) fn open_folder(&mut self, path: PathBuf) {
        use anyhow::Context as _;
        let (send, receive) = std::sync::mpsc::channel();
        let folder = path.clone();
        std::thread::spawn(move || {
            let setup = if folder.extension().is_some_and(|e| e.eq_ignore_ascii_case("zip")) {
                std::fs::read(&folder)
                    .with_context(|| format!("cannot read {}", folder.display()))
                    .and_then(|bytes| Setup::zip(&folder.display().to_string(), &bytes, shipped_models()))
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
    pub(super) fn open_zip(&mut self, name: String, bytes: Vec<u8>) {
        let (send, receive) = std::sync::mpsc::channel();
        let _ = send.send(Setup::zip(&name, &bytes, self.models.clone()));
        self.opening = Some((PathBuf::from(name), receive));
    }

    /// Asks the browser for a file (rfd's async dialog; the answer comes in a later frame).
    #[cfg(target_arch = "wasm32")]
    pub(super) fn pick_file(
        filter: (&'static str, &'static [&'static str]),
    ) -> std::sync::mpsc::Receiver<(String, Vec<u8>)> {
        let (send, receive) = std::sync::mpsc::channel();
        wasm_bindgen_futures::spawn_local(async move {
            if let Some(file) = rfd::AsyncFileDialog::new().add_filter(filter.0, filter.1).pick_file().await {
                let _ = send.send((file.file_name(), file.read().await));
            }
        });
        receive
    }

    /// Takes in a file the browser's dialog picked.
    pub(super) fn poll_picked(&mut self) {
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
    pub(super) fn poll_open(&mut self, ctx: &egui::Context) {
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
                self.open(ctx, setup);
                let _ = self.state.apply(Action::RememberDrive(path.clone()));
                self.state.status = format!("opened {}", path.display());
            }
            Err(e) => self.state.status = format!("cannot open {}: {e:#}", path.display()),
        }
    }

    #[cfg(not(target_arch = "wasm32"))]
    pub(super) fn load_weights(&mut self, path: &std::path::Path) {
        match std::fs::read(path) {
            Ok(bytes) => self.load_weight_bytes(&path.display().to_string(), &bytes),
            Err(e) => self.state.status = format!("cannot load {}: {e}", path.display()),
        }
    }

    /// Loads a weight file's bytes (`name` names it) into the slot of its kind.
    pub(super) fn load_weight_bytes(&mut self, name: &str, bytes: &[u8]) {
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
}
