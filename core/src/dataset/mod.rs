//! The training dataset as in the paper (§Training): frames classified straight or turning
//! from the demonstrated future heading change, straight frames down-sampled to about one
//! sixth, sequences of k = 4 frames (t − 0.9, −0.6, −0.3 s, t), and a split by drive, never
//! by frame.
//!
//! This module holds the pure parts (classification, sampling, split, the manifest format);
//! [`DatasetWriter`] renders the route images and labels the manifest points to and writes
//! the dataset folder (`deepgoal prepare`).

use crate::drive::TimedPose;
use crate::route::fake::Branch;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use thiserror::Error;

pub mod writer;

pub use writer::{DatasetSummary, DatasetWriter, PrepareOptions, drive_folders};

/// Why a dataset could not be made or read.
#[derive(Debug, Error)]
pub enum DatasetError {
    /// A configuration value is out of range.
    #[error("dataset config: {field} {problem}")]
    Config {
        /// The field.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// A manifest could not be read.
    #[error("{}", crate::drive::located(path, *line, message))]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// 1-based line, where known.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// A file or folder could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// The inputs cannot make a dataset (the message says why and names the path).
    #[error("{0}")]
    Input(String),
    /// A drive could not be read.
    #[error(transparent)]
    Drive(#[from] crate::drive::DriveError),
    /// A drive could not be aligned to its route.
    #[error("aligning {}: {source}", drive.display())]
    Align {
        /// The drive folder.
        drive: PathBuf,
        /// Why.
        source: crate::route::align::AlignError,
    },
    /// A route image could not be drawn.
    #[error(transparent)]
    Route(#[from] crate::route::local::LocalRouteError),
    /// A label could not be made or read.
    #[error(transparent)]
    Label(#[from] crate::label::LabelError),
}

/// Whether the demonstrated path ahead of a frame goes straight or turns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FrameClass {
    /// Heading changes less than the threshold over the horizon.
    Straight,
    /// Heading changes more.
    Turning,
}

impl FrameClass {
    /// Lower-case name, as in manifests.
    pub fn name(self) -> &'static str {
        match self {
            FrameClass::Straight => "straight",
            FrameClass::Turning => "turning",
        }
    }
}

impl fmt::Display for FrameClass {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for FrameClass {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "straight" => Ok(FrameClass::Straight),
            "turning" => Ok(FrameClass::Turning),
            _ => Err(format!("unknown frame class {s:?}; expected straight or turning")),
        }
    }
}

/// Which part of the dataset a drive belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training drives.
    Train,
    /// Held-out test drives.
    Test,
}

impl Split {
    /// Lower-case name, as in manifests.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Test => "test",
        }
    }
}

impl FromStr for Split {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "train" => Ok(Split::Train),
            "test" => Ok(Split::Test),
            _ => Err(format!("unknown split {s:?}; expected train or test")),
        }
    }
}

/// How frames are classified, sampled and grouped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DatasetConfig {
    /// Frames per sequence (the paper: 4).
    pub k: usize,
    /// Frames between sequence members (1 at 0.3 s gives t − 0.9, −0.6, −0.3 s, t).
    pub stride: usize,
    /// Travel ahead over which the heading change is measured, metres.
    pub turn_horizon_m: f64,
    /// Heading change above which a frame is turning, radians.
    pub turn_threshold_rad: f64,
    /// Share of straight frames kept (the paper: about one sixth).
    pub straight_keep: f64,
    /// Seed of the straight-frame sampling and the route offsets.
    pub seed: u64,
}

impl Default for DatasetConfig {
    fn default() -> Self {
        Self { k: 4, stride: 1, turn_horizon_m: 20.0, turn_threshold_rad: 0.35, straight_keep: 1.0 / 6.0, seed: 1 }
    }
}

impl DatasetConfig {
    /// Checks every value; the error names the field.
    pub fn validate(&self) -> Result<(), DatasetError> {
        let bad = |field: &'static str, problem: String| Err(DatasetError::Config { field, problem });
        if self.k == 0 {
            return bad("k", "must be at least 1 frame".into());
        }
        if self.stride == 0 {
            return bad("stride", "must be at least 1 frame".into());
        }
        if !(self.turn_horizon_m.is_finite() && self.turn_horizon_m > 0.0) {
            return bad("turn_horizon_m", format!("must be a positive number of metres, got {}", self.turn_horizon_m));
        }
        if !(self.turn_threshold_rad.is_finite() && self.turn_threshold_rad > 0.0) {
            return bad("turn_threshold_rad", format!("must be a positive angle, got {}", self.turn_threshold_rad));
        }
        if !(0.0..=1.0).contains(&self.straight_keep) {
            return bad("straight_keep", format!("must be a share in [0, 1], got {}", self.straight_keep));
        }
        Ok(())
    }
}

/// Heading change of the demonstrated path from each frame to the pose `horizon_m` of
/// travel later (wrapped to (−π, π], counter-clockwise positive), and whether the drive
/// still had that much travel left (`false` near the end: the change is then up to the last
/// pose).
pub fn future_heading_change(poses: &[TimedPose], horizon_m: f64) -> Vec<(f64, bool)> {
    let n = poses.len();
    let mut out = Vec::with_capacity(n);
    // Cumulative travel, then a forward-moving pointer.
    let mut s = vec![0.0; n];
    for i in 1..n {
        let (a, b) = (&poses[i - 1].pose, &poses[i].pose);
        s[i] = s[i - 1] + (b.x_m - a.x_m).hypot(b.y_m - a.y_m);
    }
    let mut j = 0;
    for i in 0..n {
        j = j.max(i);
        while j + 1 < n && s[j] - s[i] < horizon_m {
            j += 1;
        }
        let reached = s[j] - s[i] >= horizon_m;
        // Sum of wrapped increments, so a turn of more than 180° is not folded back.
        let change: f64 = (i..j)
            .map(|k| {
                let d = poses[k + 1].pose.yaw_rad - poses[k].pose.yaw_rad;
                d.sin().atan2(d.cos())
            })
            .sum();
        out.push((change, reached));
    }
    out
}

/// Straight or turning for every frame (see [`future_heading_change`]).
pub fn classify_frames(poses: &[TimedPose], config: &DatasetConfig) -> Vec<FrameClass> {
    future_heading_change(poses, config.turn_horizon_m)
        .into_iter()
        .map(
            |(change, _)| {
                if change.abs() > config.turn_threshold_rad { FrameClass::Turning } else { FrameClass::Straight }
            },
        )
        .collect()
}

/// One training sample: a sequence of frames of one drive ending at `frame`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Train or test.
    pub split: Split,
    /// Index of the drive in the dataset's drive list.
    pub drive: usize,
    /// The sequence's last (current) frame t.
    pub frame: usize,
    /// The sequence's frames, oldest first, ending with `frame`.
    pub frames: Vec<usize>,
    /// Straight or turning at t.
    pub class: FrameClass,
    /// `None`: the drive's own route and labels. `Some(b)`: a branch the drive did not take at
    /// the junction ahead of `frame`, its route images and labels (what the driver would have
    /// driven that way) made by `prepare --branches`.
    pub branch: Option<Branch>,
}

/// The samples of one drive: every frame with k − 1 predecessors `stride` apart, all turning
/// frames, and straight frames kept with probability `straight_keep` (seeded by the config
/// seed and the drive index, so adding a drive does not reshuffle the others).
pub fn sample_drive(classes: &[FrameClass], drive: usize, split: Split, config: &DatasetConfig) -> Vec<Sample> {
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ (drive as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let span = (config.k - 1) * config.stride;
    let mut out = Vec::new();
    for (t, &class) in classes.iter().enumerate() {
        // Draw for every frame so the choice of frame t does not depend on earlier ones.
        let keep_straight = rng.random_bool(config.straight_keep);
        if t < span || (class == FrameClass::Straight && !keep_straight) {
            continue;
        }
        let frames = (0..config.k).map(|m| t - span + m * config.stride).collect();
        out.push(Sample { split, drive, frame: t, frames, class, branch: None });
    }
    out
}

/// The split of a drive by its name: drives named `test…` are held out (the simulator's
/// paper scenario names them so), unless `test_drives` names the held-out drives explicitly.
pub fn split_of(name: &str, test_drives: &[String]) -> Split {
    let test = if test_drives.is_empty() { name.starts_with("test") } else { test_drives.iter().any(|d| d == name) };
    if test { Split::Test } else { Split::Train }
}

/// The manifest's header line.
pub const MANIFEST_HEADER: &str = "split,drive,frame,frames,class,route";

/// The header of manifests written before branch samples (every row the drive's own route).
pub const MANIFEST_HEADER_V1: &str = "split,drive,frame,frames,class";

/// The manifest's `route` value of a sample on the drive's own route.
const DEMONSTRATED: &str = "demonstrated";

/// Writes the samples as CSV text (one row per sample; `frames` separated by `;`).
pub fn manifest_csv(samples: &[Sample]) -> String {
    let mut out = String::from(MANIFEST_HEADER);
    out.push('\n');
    for s in samples {
        let frames: Vec<String> = s.frames.iter().map(usize::to_string).collect();
        let route = s.branch.map_or(DEMONSTRATED, Branch::name);
        out.push_str(&format!("{},{},{},{},{},{route}\n", s.split.name(), s.drive, s.frame, frames.join(";"), s.class));
    }
    out
}

fn parse_route(s: &str) -> Result<Option<Branch>, String> {
    match s {
        DEMONSTRATED => Ok(None),
        _ => Branch::ALL
            .into_iter()
            .find(|b| b.name() == s)
            .map(Some)
            .ok_or_else(|| format!("unknown route {s:?}; expected demonstrated, left, straight or right")),
    }
}

/// Reads a manifest written by [`manifest_csv`]; `path` names the file in errors.
pub fn parse_manifest(text: &str, path: &Path) -> Result<Vec<Sample>, DatasetError> {
    let bad =
        |line: usize, message: String| DatasetError::Manifest { path: path.to_path_buf(), line: Some(line), message };
    let mut lines = text.lines().enumerate();
    let columns = match lines.next() {
        Some((_, h)) if h.trim_end() == MANIFEST_HEADER => 6,
        Some((_, h)) if h.trim_end() == MANIFEST_HEADER_V1 => 5,
        Some((_, h)) => return Err(bad(1, format!("header is {h:?}, expected {MANIFEST_HEADER:?}"))),
        None => return Err(bad(1, "the manifest is empty".into())),
    };
    let mut out = Vec::new();
    for (i, line) in lines {
        let n = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let cols: Vec<&str> = line.trim_end().split(',').collect();
        if cols.len() != columns {
            return Err(bad(n, format!("expected {columns} columns, found {}", cols.len())));
        }
        let [split, drive, frame, frames, class] = [cols[0], cols[1], cols[2], cols[3], cols[4]];
        let route = cols.get(5).copied().unwrap_or(DEMONSTRATED);
        let split = split.parse().map_err(|e| bad(n, e))?;
        let drive = drive.parse().map_err(|_| bad(n, format!("drive {drive:?} is not an index")))?;
        let frame: usize = frame.parse().map_err(|_| bad(n, format!("frame {frame:?} is not an index")))?;
        let frames: Vec<usize> = frames
            .split(';')
            .map(|f| f.parse().map_err(|_| bad(n, format!("frames entry {f:?} is not an index"))))
            .collect::<Result<_, _>>()?;
        if frames.last() != Some(&frame) {
            return Err(bad(n, format!("the sequence {frames:?} does not end with frame {frame}")));
        }
        if frames.windows(2).any(|w| w[1] <= w[0]) {
            return Err(bad(n, format!("the sequence {frames:?} is not increasing")));
        }
        let class = class.parse().map_err(|e| bad(n, e))?;
        let branch = parse_route(route).map_err(|e| bad(n, e))?;
        out.push(Sample { split, drive, frame, frames, class, branch });
    }
    Ok(out)
}

/// File names inside a prepared dataset folder.
pub mod layout {
    /// The dataset's description: config and drive list (TOML).
    pub const DATASET_TOML: &str = "dataset.toml";
    /// The samples (CSV, [`super::MANIFEST_HEADER`]).
    pub const MANIFEST_CSV: &str = "manifest.csv";

    /// Route image of frame `frame` of drive `drive`, relative to the dataset folder.
    pub fn route_image(drive: usize, frame: usize) -> String {
        format!("drive_{drive:03}/route/{frame:06}.png")
    }

    /// Label (class ids) of frame `frame` of drive `drive`, relative to the dataset folder.
    pub fn label(drive: usize, frame: usize) -> String {
        format!("drive_{drive:03}/labels/{frame:06}.png")
    }

    /// The folder of a branch sample's images: the junction ahead of frame `at` of drive
    /// `drive`, left the way `branch`.
    fn branch_dir(drive: usize, at: usize, branch: crate::route::fake::Branch) -> String {
        format!("drive_{drive:03}/branches/{at:06}_{branch}")
    }

    /// Route image of window frame `frame` of the branch sample ending at frame `at`.
    pub fn branch_route_image(drive: usize, at: usize, branch: crate::route::fake::Branch, frame: usize) -> String {
        format!("{}/route_{frame:06}.png", branch_dir(drive, at, branch))
    }

    /// Label of window frame `frame` of the branch sample ending at frame `at`.
    pub fn branch_label(drive: usize, at: usize, branch: crate::route::fake::Branch, frame: usize) -> String {
        format!("{}/label_{frame:06}.png", branch_dir(drive, at, branch))
    }

    /// Route image and label of frame `frame` of `sample`'s window.
    pub fn sample_frame(sample: &super::Sample, frame: usize) -> (String, String) {
        match sample.branch {
            None => (route_image(sample.drive, frame), label(sample.drive, frame)),
            Some(b) => (
                branch_route_image(sample.drive, sample.frame, b, frame),
                branch_label(sample.drive, sample.frame, b, frame),
            ),
        }
    }
}

/// What a reader takes from `dataset.toml`: its drives (the rest is for people).
#[derive(Debug, Clone, Deserialize)]
pub struct DatasetIndex {
    /// The drives, in the order the manifest's `drive` column counts them.
    pub drives: Vec<DatasetDrive>,
}

/// One drive of a dataset, as listed in `dataset.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetDrive {
    /// The drive's name (drive.toml).
    pub name: String,
    /// Where the drive folder was when the dataset was prepared.
    pub path: String,
    /// Train or test.
    pub split: Split,
    /// Frames in the drive.
    pub frames: usize,
    /// Normalised DTW distance of its alignment to the route, metres.
    pub dtw_distance_m: f64,
    /// Frames whose label came from a correction rather than generation.
    pub corrected_labels: usize,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Pose2, Pose3};

    /// Poses 1 m apart: straight for 40 m, a 90° left turn of radius 10 m, straight again.
    fn l_turn() -> Vec<TimedPose> {
        let mut out = Vec::new();
        let mut push = |x: f64, y: f64, yaw: f64| {
            let t = out.len() as f64 * 0.3;
            out.push(TimedPose { t_s: t, pose: Pose3::planar(Pose2::new(x, y, yaw)) });
        };
        for i in 0..40 {
            push(f64::from(i), 0.0, 0.0);
        }
        for k in 1..=16 {
            let a = f64::from(k) / 16.0 * std::f64::consts::FRAC_PI_2;
            push(40.0 + 10.0 * a.sin(), 10.0 - 10.0 * a.cos(), a);
        }
        for i in 1..60 {
            push(50.0, 10.0 + f64::from(i), std::f64::consts::FRAC_PI_2);
        }
        out
    }

    #[test]
    fn frames_before_a_turn_are_turning_and_the_rest_straight() {
        let poses = l_turn();
        let classes = classify_frames(&poses, &DatasetConfig::default());
        assert_eq!(classes[0], FrameClass::Straight, "40 m before the turn");
        assert_eq!(classes[35], FrameClass::Turning, "5 m before the turn");
        assert_eq!(classes[45], FrameClass::Turning, "in the turn");
        assert_eq!(classes[80], FrameClass::Straight, "after the turn");
        let change = future_heading_change(&poses, 20.0);
        assert!((change[38].0 - std::f64::consts::FRAC_PI_2).abs() < 0.05, "{}", change[38].0);
        assert!(!change.last().unwrap().1, "the last frame has no travel left");
    }

    #[test]
    fn straight_frames_are_down_sampled_and_turning_ones_kept() {
        let mut classes = vec![FrameClass::Straight; 6000];
        for c in classes.iter_mut().skip(100).step_by(10) {
            *c = FrameClass::Turning;
        }
        let config = DatasetConfig::default();
        let samples = sample_drive(&classes, 0, Split::Train, &config);
        let turning = samples.iter().filter(|s| s.class == FrameClass::Turning).count();
        let straight = samples.iter().filter(|s| s.class == FrameClass::Straight).count();
        assert_eq!(turning, 590);
        let expected = (6000 - 590 - 3) as f64 / 6.0;
        assert!(
            (straight as f64 - expected).abs() < 4.0 * expected.sqrt(),
            "{straight} straight, ~{expected:.0} expected"
        );
        // Sequences of k = 4 consecutive frames ending at t.
        for s in &samples {
            assert_eq!(s.frames, vec![s.frame - 3, s.frame - 2, s.frame - 1, s.frame]);
        }
        assert_eq!(samples, sample_drive(&classes, 0, Split::Train, &config), "deterministic");
        assert_ne!(samples, sample_drive(&classes, 1, Split::Train, &config), "drives draw differently");
    }

    #[test]
    fn the_split_follows_drive_names_not_frames() {
        assert_eq!(split_of("train_03", &[]), Split::Train);
        assert_eq!(split_of("test_00", &[]), Split::Test);
        assert_eq!(split_of("test_00", &["demo".into()]), Split::Train);
        assert_eq!(split_of("demo", &["demo".into()]), Split::Test);
    }

    #[test]
    fn manifests_round_trip_and_bad_rows_name_their_line() {
        let samples = vec![
            Sample {
                split: Split::Train,
                drive: 0,
                frame: 7,
                frames: vec![4, 5, 6, 7],
                class: FrameClass::Turning,
                branch: None,
            },
            Sample {
                split: Split::Train,
                drive: 0,
                frame: 7,
                frames: vec![4, 5, 6, 7],
                class: FrameClass::Turning,
                branch: Some(Branch::Left),
            },
            Sample {
                split: Split::Test,
                drive: 2,
                frame: 30,
                frames: vec![24, 26, 28, 30],
                class: FrameClass::Straight,
                branch: None,
            },
        ];
        let text = manifest_csv(&samples);
        assert_eq!(parse_manifest(&text, Path::new("m.csv")).unwrap(), samples);
        let broken = text.replace("24;26;28;30", "24;26;x;30");
        let err = parse_manifest(&broken, Path::new("m.csv")).unwrap_err().to_string();
        assert!(err.starts_with("m.csv line 4:") && err.contains("\"x\""), "{err}");
        let err = parse_manifest("a,b\n", Path::new("m.csv")).unwrap_err().to_string();
        assert!(err.contains("header"), "{err}");
        let err = parse_manifest(&text.replace("4;5;6;7", "4;5;6;8"), Path::new("m.csv")).unwrap_err().to_string();
        assert!(err.contains("does not end with frame 7"), "{err}");
        let err = parse_manifest(&text.replace(",left", ",back"), Path::new("m.csv")).unwrap_err().to_string();
        assert!(err.starts_with("m.csv line 3:") && err.contains("\"back\""), "{err}");
        let err = parse_manifest(&text.replace(",left", ""), Path::new("m.csv")).unwrap_err().to_string();
        assert!(err.contains("expected 6 columns, found 5"), "{err}");
        // A manifest from before branch samples: every row the drive's own route.
        let v1 = format!("{MANIFEST_HEADER_V1}\ntrain,0,7,4;5;6;7,turning\n");
        assert_eq!(parse_manifest(&v1, Path::new("m.csv")).unwrap(), samples[..1]);
        assert!(parse_manifest(&format!("{v1}train,0,7,4;5;6;7,turning,left\n"), Path::new("m.csv")).is_err());
    }

    #[test]
    fn bad_config_values_are_named() {
        for (config, field) in [
            (DatasetConfig { k: 0, ..Default::default() }, "k"),
            (DatasetConfig { straight_keep: 1.5, ..Default::default() }, "straight_keep"),
            (DatasetConfig { turn_horizon_m: f64::NAN, ..Default::default() }, "turn_horizon_m"),
        ] {
            let err = config.validate().unwrap_err().to_string();
            assert!(err.contains(field), "{err}");
        }
    }
}
