//! What a GUI session opens and how the GUI starts: the embedded demo drive or a drive folder
//! (or zip), its road map, where its labels are saved, the models; the start options.

use std::path::PathBuf;
use std::sync::Arc;

use deepgoal_core::drive::Drive;
use deepgoal_core::map::RoadMap;
#[cfg(not(target_arch = "wasm32"))]
use deepgoal_core::net::Weights;
use deepgoal_core::route::fake::Branch;

#[cfg(not(target_arch = "wasm32"))]
use super::App;
#[cfg(not(target_arch = "wasm32"))]
use super::engine::Compute;
use super::engine::Models;
#[cfg(not(target_arch = "wasm32"))]
use super::engine::shipped_models;

/// The app's id for eframe's storage (settings, layout) and the demo drive's label folder.
#[cfg(not(target_arch = "wasm32"))]
pub const APP_ID: &str = "deepgoal";

/// The app's data folder (the demo drive's corrected labels, autosaves).
#[cfg(not(target_arch = "wasm32"))]
pub fn app_data_dir() -> Option<PathBuf> {
    eframe::storage_dir(APP_ID)
}

/// How the GUI starts (the web demo takes only `frame`, `branch` and `speed`, from the page's
/// query).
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
    /// Playback speed (else the saved setting).
    pub speed: Option<f32>,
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
        Ok(Self { drive: Arc::new(drive), map: Some(Arc::new(map)), label_dir, recovery_dir, models: shipped_models() })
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
        let map = map.map(deepgoal_core::map::load_map).transpose()?.map(Arc::new);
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
            models: shipped_models(),
        })
    }
}
