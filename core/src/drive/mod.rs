//! Drive folders (native and KITTI raw): reading with validation, atomic writing.
//!
//! A [`Drive`] keeps its metadata, poses, GPS fixes, route and file list in memory and loads
//! camera images and laser scans on demand. Everything a drive holds is checked when it is
//! opened, so a bad folder fails early with an error naming the file (and, for text files, the
//! line); the layout is docs/design.md#4-data.

pub mod archive;
mod frame;
mod geojson;
mod kitti;
mod meta;
mod native;
mod scan;
mod store;
mod tables;
mod writer;

#[cfg(test)]
mod fixture;

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use nalgebra::Point2;
use thiserror::Error;

use crate::geometry::{Camera, GeometryError, Laser, Pose3};

pub use meta::{CameraMeta, DriveMeta, LaserMeta, VehicleMeta};
pub use scan::{LaserPoint, LaserScan};
pub use writer::DriveWriter;

use store::Store;

/// The `drive.toml` format version this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;

/// A vehicle pose (map←vehicle) at a time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TimedPose {
    /// Seconds since the drive's first frame.
    pub t_s: f64,
    /// The vehicle origin's pose in the map frame.
    pub pose: Pose3,
}

/// One GPS fix.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GpsFix {
    /// Seconds on the same clock as the poses.
    pub t_s: f64,
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Receiver fix quality (NMEA GGA code for native drives, OXTS `posmode` for KITTI).
    pub fix_quality: u8,
}

/// Why a drive could not be read or written. Every variant names the file it is about.
#[derive(Debug, Error)]
pub enum DriveError {
    /// The file system refused a read or a write.
    #[error("{}: {source}", shown(path))]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A required file or folder does not exist.
    #[error("{}: not found ({what})", shown(path))]
    Missing {
        /// Where it was expected.
        path: PathBuf,
        /// What it would have held.
        what: String,
    },
    /// The drive folder holds nothing.
    #[error("{}: the folder is empty", shown(path))]
    EmptyFolder {
        /// The folder.
        path: PathBuf,
    },
    /// The folder is neither a native drive nor a KITTI raw drive.
    #[error("{}: not a drive folder (no drive.toml, and not a KITTI raw drive with image_02/ and oxts/)", shown(path))]
    NotADrive {
        /// The folder.
        path: PathBuf,
    },
    /// A file's text is malformed or holds a bad value.
    #[error("{}", located(path, *line, message))]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line, where known.
        line: Option<usize>,
        /// What is wrong, naming the field or column.
        message: String,
    },
    /// `drive.toml` declares a format version this build does not read.
    #[error("{}: format_version {found} is not supported (this build reads version {supported})", shown(path))]
    UnsupportedVersion {
        /// The file.
        path: PathBuf,
        /// The version in the file.
        found: i64,
        /// The version this build reads.
        supported: u32,
    },
    /// Camera or laser calibration that the geometry rejects.
    #[error("{}: {what}: {source}", shown(path))]
    Calibration {
        /// The file holding the calibration.
        path: PathBuf,
        /// Which sensor or field.
        what: &'static str,
        /// Why the geometry refused it.
        source: GeometryError,
    },
    /// Two things that must come in equal numbers do not.
    #[error("{}: {found} {found_what} but {expected} {expected_what}", shown(path))]
    CountMismatch {
        /// The folder or file counted.
        path: PathBuf,
        /// How many were found.
        found: usize,
        /// What was counted.
        found_what: &'static str,
        /// How many there should be.
        expected: usize,
        /// What the expected number counts.
        expected_what: String,
    },
    /// A file in a numbered sequence folder is misnamed or the numbering has a gap.
    #[error("{}: {message}", shown(path))]
    Layout {
        /// The offending file or folder.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An image that cannot be decoded or encoded.
    #[error("{}: {message}", shown(path))]
    Image {
        /// The image file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An image whose size differs from the camera calibration.
    #[error(
        "{}: image is {width}×{height} but the camera calibration says {expected_width}×{expected_height}",
        shown(path)
    )]
    ImageSize {
        /// The image file.
        path: PathBuf,
        /// Actual width, pixels.
        width: u32,
        /// Actual height, pixels.
        height: u32,
        /// Calibrated width, pixels.
        expected_width: u32,
        /// Calibrated height, pixels.
        expected_height: u32,
    },
    /// A laser scan that cannot be decoded or does not fit the laser's layout.
    #[error("{}: {message}", shown(path))]
    Laser {
        /// The scan file (empty for a scan not yet stored).
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A frame index past the end of the drive.
    #[error("{}: frame {index} does not exist (the drive has {len} frames)", shown(path))]
    NoSuchFrame {
        /// The drive.
        path: PathBuf,
        /// The requested index.
        index: usize,
        /// The number of frames.
        len: usize,
    },
    /// The writer's target folder already holds something.
    #[error("{}: exists and is not empty; a drive is never written over", shown(path))]
    TargetNotEmpty {
        /// The target folder.
        path: PathBuf,
    },
    /// Data handed to the writer that would make an invalid drive.
    #[error("{}: {message}", shown(path))]
    Invalid {
        /// The file the data was meant for.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl DriveError {
    /// The file or folder the error is about.
    pub fn path(&self) -> &Path {
        match self {
            Self::Io { path, .. }
            | Self::Missing { path, .. }
            | Self::EmptyFolder { path }
            | Self::NotADrive { path }
            | Self::Parse { path, .. }
            | Self::UnsupportedVersion { path, .. }
            | Self::Calibration { path, .. }
            | Self::CountMismatch { path, .. }
            | Self::Layout { path, .. }
            | Self::Image { path, .. }
            | Self::ImageSize { path, .. }
            | Self::Laser { path, .. }
            | Self::NoSuchFrame { path, .. }
            | Self::TargetNotEmpty { path }
            | Self::Invalid { path, .. } => path,
        }
    }

    /// A parse error at a 1-based line.
    fn at_line(path: PathBuf, line: usize, message: impl Into<String>) -> Self {
        Self::Parse { path, line: Some(line), message: message.into() }
    }

    /// A parse error about a whole file.
    fn in_file(path: PathBuf, message: impl Into<String>) -> Self {
        Self::Parse { path, line: None, message: message.into() }
    }

    /// An I/O error on `path`.
    fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io { path: path.to_path_buf(), source }
    }
}

/// A path for a message; scans not yet stored have none.
fn shown(path: &Path) -> Cow<'_, str> {
    if path.as_os_str().is_empty() { Cow::Borrowed("laser scan") } else { path.to_string_lossy() }
}

/// "file line N: message", or "file: message" when the line is unknown.
pub(crate) fn located(path: &Path, line: Option<usize>, message: &str) -> String {
    match line {
        Some(line) => format!("{} line {line}: {message}", shown(path)),
        None => format!("{}: {message}", shown(path)),
    }
}

/// One recorded drive: metadata, poses, GPS, route and lazily loaded images and laser scans.
pub struct Drive {
    store: Store,
    meta: DriveMeta,
    camera: Camera,
    laser: Laser,
    poses: Vec<TimedPose>,
    gps: Vec<GpsFix>,
    route: Vec<Point2<f64>>,
    /// Store keys of the frame images, in frame order.
    frames: Vec<String>,
    /// Store keys of the laser scans, one per frame, when the drive has a laser.
    scans: Option<Vec<String>>,
}

impl fmt::Debug for Drive {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Drive")
            .field("source", &self.store.name())
            .field("name", &self.meta.name)
            .field("frames", &self.frames.len())
            .field("laser", &self.scans.is_some())
            .finish_non_exhaustive()
    }
}

impl Drive {
    /// Opens a native drive folder, or a KITTI raw drive folder recognised by its layout.
    pub fn open(dir: &Path) -> Result<Drive, DriveError> {
        store::require_nonempty_dir(dir)?;
        if dir.join("drive.toml").exists() {
            Self::open_native(dir)
        } else if kitti::looks_like_kitti(dir) {
            Self::open_kitti(dir)
        } else {
            Err(DriveError::NotADrive { path: dir.to_path_buf() })
        }
    }

    /// Opens a native drive folder (docs/design.md#4-data).
    pub fn open_native(dir: &Path) -> Result<Drive, DriveError> {
        store::require_nonempty_dir(dir)?;
        native::load(Store::Folder(dir.to_path_buf()))
    }

    /// Opens a KITTI raw drive folder (`<date>_drive_XXXX_sync`).
    pub fn open_kitti(dir: &Path) -> Result<Drive, DriveError> {
        store::require_nonempty_dir(dir)?;
        kitti::load(dir)
    }

    /// Reads a native drive held in memory; keys are paths inside the drive folder such as
    /// `"drive.toml"` or `"frames/000000.jpg"`.
    pub fn from_memory(name: &str, files: BTreeMap<String, Vec<u8>>) -> Result<Drive, DriveError> {
        if files.is_empty() {
            return Err(DriveError::EmptyFolder { path: PathBuf::from(name) });
        }
        native::load(Store::Memory { name: name.to_string(), files })
    }

    /// The drive's metadata.
    pub fn meta(&self) -> &DriveMeta {
        &self.meta
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether the drive has no frames.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// One pose per frame, strictly increasing in time.
    pub fn poses(&self) -> &[TimedPose] {
        &self.poses
    }

    /// GPS fixes (possibly none), strictly increasing in time.
    pub fn gps(&self) -> &[GpsFix] {
        &self.gps
    }

    /// The global route in the map frame (at least two points).
    pub fn route(&self) -> &[Point2<f64>] {
        &self.route
    }

    /// The calibrated front camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The calibrated laser.
    pub fn laser(&self) -> &Laser {
        &self.laser
    }

    /// Whether the drive has one laser scan per frame.
    pub fn has_laser(&self) -> bool {
        self.scans.is_some()
    }

    /// Decodes frame `i`'s camera image; errors on a corrupt file or a size that differs from
    /// the calibration.
    pub fn frame_image(&self, i: usize) -> Result<image::RgbImage, DriveError> {
        let key = self.frame_key(i, &self.frames)?;
        let path = self.store.path(key);
        let bytes = self.store.read_required(key, "camera image")?;
        frame::decode_rgb(&bytes, &path, (self.camera.width(), self.camera.height()))
    }

    /// Decodes frame `i`'s laser scan, or `None` when the drive has no laser.
    pub fn laser_scan(&self, i: usize) -> Result<Option<LaserScan>, DriveError> {
        let Some(scans) = &self.scans else {
            return Ok(None);
        };
        let key = self.frame_key(i, scans)?;
        let path = self.store.path(key);
        let bytes = self.store.read_required(key, "laser scan")?;
        let scan = if key.ends_with(".bin") {
            LaserScan::decode_kitti_bin(&bytes, &path)?
        } else {
            LaserScan::decode_png(&bytes, &path)?
        };
        scan.check_layout(&self.laser, &path)?;
        Ok(Some(scan))
    }

    /// The folder path or memory name, for messages and the UI.
    pub fn source_name(&self) -> String {
        self.store.name()
    }

    /// The folder on disk, or `None` for a drive held in memory (the embedded demo).
    pub fn folder(&self) -> Option<&Path> {
        match &self.store {
            Store::Folder(dir) => Some(dir),
            Store::Memory { .. } => None,
        }
    }

    /// The bytes of the file `key` (`/`-separated, relative to the drive folder, e.g.
    /// `labels/000012.png`), or `None` when the drive has no such file.
    pub fn read_file(&self, key: &str) -> Result<Option<Vec<u8>>, DriveError> {
        Ok(self.store.read(key)?.map(std::borrow::Cow::into_owned))
    }

    /// The path shown in messages for the file `key` of this drive.
    pub fn file_path(&self, key: &str) -> PathBuf {
        self.store.path(key)
    }

    fn frame_key<'a>(&self, i: usize, keys: &'a [String]) -> Result<&'a str, DriveError> {
        keys.get(i).map(String::as_str).ok_or_else(|| DriveError::NoSuchFrame {
            path: self.store.path(""),
            index: i,
            len: keys.len(),
        })
    }
}
