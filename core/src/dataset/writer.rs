//! Writing a dataset folder: every frame a sequence uses gets its route image and label, the
//! junction frames of training drives optionally a sample per branch not taken, then the
//! manifest, `offsets.csv` and `dataset.toml` (and preview panels). Like [`crate::drive::DriveWriter`]
//! it writes into a hidden sibling folder and renames it onto the target at the end, so an
//! interrupted run leaves no half dataset behind; a writer dropped unfinished removes it.
//!
//! The per-frame images are plain writes (the whole folder is staged, so a per-file fsync,
//! two per file and ~40 k for the paper's drives, buys nothing); the manifest and
//! `dataset.toml` are written atomically last.

use std::collections::BTreeSet;
use std::fmt;
use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::{
    DatasetConfig, DatasetDrive, DatasetError, FrameClass, Sample, Split, classify_frames, layout, manifest_csv,
    sample_drive, split_of,
};
use crate::drive::Drive;
use crate::fsio::write_atomic;
use crate::label::branch::{Junction, JunctionFinder, branch_route_points};
use crate::label::{LabelConfig, LabelMap, Source as LabelSource, label_frame, label_track, read_label};
use crate::map::RoadMap;
use crate::parallel::try_map;
use crate::progress::Progress;
use crate::route::align::{DriveAlignment, Source, Window, align_drive};
use crate::route::fake::{Branch, FakeRouteConfig};
use crate::route::local::{
    LocalRouteConfig, OffsetLevel, RoadLayer, RouteOffset, frame_route_image, render_local_route,
};

/// How a dataset is made from drives.
#[derive(Debug, Clone)]
pub struct PrepareOptions {
    /// Classes, down-sampling, sequences, seed.
    pub dataset: DatasetConfig,
    /// The route images (their size is the network input size).
    pub route: LocalRouteConfig,
    /// The labels.
    pub label: LabelConfig,
    /// Localization error applied to the route images.
    pub offset_level: OffsetLevel,
    /// σ of the route's yaw error, degrees (with a non-zero offset level).
    pub yaw_sigma_deg: f64,
    /// The track aligned to the route.
    pub source: Source,
    /// The DTW band.
    pub window: Window,
    /// Names of the held-out drives (empty: drives named `test…`).
    pub test_drives: Vec<String>,
    /// A sample per branch not taken at every training junction frame (needs a map).
    pub branches: bool,
    /// Preview panels to write into `preview/`.
    pub preview: usize,
}

impl Default for PrepareOptions {
    fn default() -> Self {
        Self {
            dataset: DatasetConfig::default(),
            route: LocalRouteConfig::default(),
            label: LabelConfig::default(),
            offset_level: OffsetLevel::None,
            yaw_sigma_deg: 0.0,
            source: Source::Poses,
            window: Window::Full,
            test_drives: Vec::new(),
            branches: false,
            preview: 0,
        }
    }
}

/// What `dataset.toml` records.
#[derive(Debug, Serialize)]
struct DatasetToml<'a> {
    format_version: u32,
    input_height: u32,
    input_width: u32,
    offset_level: OffsetLevel,
    yaw_sigma_deg: f64,
    source: String,
    dataset: &'a DatasetConfig,
    route: &'a LocalRouteConfig,
    label: &'a LabelConfig,
    samples_train: usize,
    samples_test: usize,
    /// Training samples on routes the drives did not take (`--branches`).
    samples_branch: usize,
    drives: &'a [DatasetDrive],
}

/// What a finished dataset holds, a line per drive and one for the whole.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetSummary {
    /// The dataset folder.
    pub dir: PathBuf,
    /// One line per drive (frames, samples, split, DTW distance), then the branch samples.
    pub lines: Vec<String>,
    /// Training samples.
    pub train: usize,
    /// Test samples.
    pub test: usize,
    /// Branch samples (among the training samples).
    pub branch: usize,
    /// Frames rendered (route image and label each).
    pub frames: usize,
}

impl fmt::Display for DatasetSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for line in &self.lines {
            writeln!(f, "{line}")?;
        }
        write!(
            f,
            "{} samples ({} train, {} test), {} frames rendered",
            self.train + self.test,
            self.train,
            self.test,
            self.frames
        )
    }
}

/// The folders among `paths` that are drives, expanding folders of drives one level.
pub fn drive_folders(paths: &[PathBuf]) -> Result<Vec<PathBuf>, DatasetError> {
    let mut out = Vec::new();
    for path in paths {
        if path.join("drive.toml").exists() || path.join("image_02").exists() {
            out.push(path.clone());
            continue;
        }
        let entries = std::fs::read_dir(path)
            .map_err(|e| DatasetError::Input(format!("{}: not a drive or a folder of drives ({e})", path.display())))?;
        let mut found: Vec<PathBuf> =
            entries.filter_map(Result::ok).map(|e| e.path()).filter(|p| p.join("drive.toml").exists()).collect();
        if found.is_empty() {
            return Err(DatasetError::Input(format!(
                "{}: not a drive folder, and holds no drive folders",
                path.display()
            )));
        }
        found.sort();
        out.extend(found);
    }
    Ok(out)
}

/// The route offset of one frame: a pure function of the seed, drive and frame.
fn frame_offset(options: &PrepareOptions, drive: usize, frame: usize) -> RouteOffset {
    let seed = options.dataset.seed;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ ((drive as u64) << 40) ^ (frame as u64).wrapping_mul(0x9e37_79b9));
    options.offset_level.sample(&mut rng, options.yaw_sigma_deg.to_radians())
}

fn png_bytes<P, C>(image: &image::ImageBuffer<P, C>) -> Result<Vec<u8>, DatasetError>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    crate::fsio::png_bytes(image).map_err(|e| DatasetError::Input(format!("encoding a PNG: {e}")))
}

/// Writes `bytes` at `dir/rel`, creating its folder (a plain write: the folder is staged).
fn write_staged(dir: &Path, rel: impl AsRef<Path>, bytes: &[u8]) -> Result<(), DatasetError> {
    let path = dir.join(rel.as_ref());
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(|source| DatasetError::Io { path: parent.to_path_buf(), source })?;
    }
    std::fs::write(&path, bytes).map_err(|source| DatasetError::Io { path, source })
}

/// The label of frame `i`: a corrected one from the drive when there is one, else generated.
fn frame_label(drive: &Drive, i: usize, config: &LabelConfig) -> Result<(LabelMap, bool), DatasetError> {
    if let Some((label, provenance)) = read_label(drive, i)?
        && provenance.source == LabelSource::Corrected
    {
        return Ok((label, true));
    }
    Ok((label_frame(drive, i, config)?.map, false))
}

/// A dataset being written; see the module documentation.
pub struct DatasetWriter<'m> {
    out: PathBuf,
    staging: PathBuf,
    options: PrepareOptions,
    /// Each map drives are added on, with its roads; the first is `create`'s.
    maps: Vec<(Option<&'m RoadMap>, RoadLayer)>,
    /// The index into `maps` of each drive's map.
    drive_maps: Vec<usize>,
    drives: Vec<DatasetDrive>,
    opened: Vec<(Drive, DriveAlignment)>,
    samples: Vec<Sample>,
    lines: Vec<String>,
    finished: bool,
}

impl<'m> DatasetWriter<'m> {
    /// Starts a dataset at `out` (which must not exist) with `options`; `map`'s roads are drawn
    /// under the route images (and its junctions give the branch samples).
    pub fn create(out: &Path, options: PrepareOptions, map: Option<&'m RoadMap>) -> Result<Self, DatasetError> {
        if out.exists() {
            return Err(DatasetError::Input(format!(
                "{} already exists; choose another --out or remove it",
                out.display()
            )));
        }
        options.dataset.validate()?;
        options.route.validate()?;
        options.label.validate()?;
        if options.branches && map.is_none() {
            return Err(DatasetError::Input("--branches finds the junctions on the road map: give --map too".into()));
        }
        let parent = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| DatasetError::Io { path, source }
        };
        std::fs::create_dir_all(parent).map_err(io(parent))?;
        let file_name =
            out.file_name().ok_or_else(|| DatasetError::Input(format!("{}: not a folder name", out.display())))?;
        let staging = parent.join(format!(".{}.partial-{}", file_name.to_string_lossy(), std::process::id()));
        if staging.exists() {
            std::fs::remove_dir_all(&staging).map_err(io(&staging))?;
        }
        std::fs::create_dir_all(&staging).map_err(io(&staging))?;
        Ok(Self {
            out: out.to_path_buf(),
            staging,
            options,
            maps: vec![(map, map.map_or_else(RoadLayer::empty, RoadLayer::new))],
            drive_maps: Vec::new(),
            drives: Vec::new(),
            opened: Vec::new(),
            samples: Vec::new(),
            lines: Vec::new(),
            finished: false,
        })
    }

    /// Opens and aligns the drive in `folder` and chooses its samples; returns its summary line.
    pub fn add_drive(&mut self, folder: &Path) -> Result<&str, DatasetError> {
        self.add_opened(folder, 0)
    }

    /// As [`Self::add_drive`], for a drive of another world than `create`'s map: its route images
    /// show `map`'s roads and its branch samples come from `map`'s junctions.
    pub fn add_drive_on(&mut self, folder: &Path, map: &'m RoadMap) -> Result<&str, DatasetError> {
        let index = match self.maps.iter().position(|(m, _)| m.is_some_and(|m| std::ptr::eq(m, map))) {
            Some(index) => index,
            None => {
                self.maps.push((Some(map), RoadLayer::new(map)));
                self.maps.len() - 1
            }
        };
        self.add_opened(folder, index)
    }

    /// The map and roads of drive `d`.
    fn map_of(&self, d: usize) -> (Option<&'m RoadMap>, &RoadLayer) {
        let (map, roads) = &self.maps[self.drive_maps[d]];
        (*map, roads)
    }

    fn add_opened(&mut self, folder: &Path, map_index: usize) -> Result<&str, DatasetError> {
        let d = self.drives.len();
        let drive = Drive::open(folder)?;
        let alignment = align_drive(&drive, self.options.source, self.options.window, 1.0)
            .map_err(|source| DatasetError::Align { drive: folder.to_path_buf(), source })?;
        let classes = classify_frames(drive.poses(), &self.options.dataset);
        let split = split_of(&drive.meta().name, &self.options.test_drives);
        let drive_samples = sample_drive(&classes, d, split, &self.options.dataset);
        let turning = drive_samples.iter().filter(|s| s.class == FrameClass::Turning).count();
        self.lines.push(format!(
            "{}: {} frames, {} samples ({} turning), {}, DTW distance {:.3} m",
            drive.meta().name,
            drive.len(),
            drive_samples.len(),
            turning,
            split.name(),
            alignment.distance()
        ));
        // Absolute, so the dataset loads from any folder, not only the one prepare ran in.
        let path = std::path::absolute(folder).map_err(|source| DatasetError::Io { path: folder.into(), source })?;
        self.drive_maps.push(map_index);
        self.drives.push(DatasetDrive {
            name: drive.meta().name.clone(),
            path: path.display().to_string(),
            split,
            frames: drive.len(),
            dtw_distance_m: alignment.distance(),
            corrected_labels: 0,
        });
        self.samples.extend(drive_samples);
        self.opened.push((drive, alignment));
        Ok(self.lines.last().map_or("", String::as_str))
    }

    /// Renders every frame's route image and label, the branch samples, the manifest and
    /// `dataset.toml`, then moves the folder into place.
    pub fn finish(mut self, progress: &dyn Progress) -> Result<DatasetSummary, DatasetError> {
        let needed: BTreeSet<(usize, usize)> =
            self.samples.iter().flat_map(|s| s.frames.iter().map(move |&f| (s.drive, f))).collect();
        let needed: Vec<(usize, usize)> = needed.into_iter().collect();
        progress.begin("frames", needed.len() as u64);
        let corrected = try_map(&needed, |&(d, f)| {
            let was_corrected = self.write_frame(d, f)?;
            progress.advance(1);
            Ok::<_, DatasetError>(was_corrected)
        })?;
        progress.end();
        for (&(d, _), &c) in needed.iter().zip(&corrected) {
            self.drives[d].corrected_labels += usize::from(c);
        }
        if self.options.branches {
            let branch_samples = self.write_branch_samples(progress)?;
            self.lines
                .push(format!("{} branch samples (routes the drives did not take at junctions)", branch_samples.len()));
            self.samples.extend(branch_samples);
        }
        self.write_index(&needed)?;
        if self.options.preview > 0 {
            self.write_previews()?;
        }
        std::fs::rename(&self.staging, &self.out)
            .map_err(|source| DatasetError::Io { path: self.out.clone(), source })?;
        self.finished = true;
        let count = |split| self.samples.iter().filter(|s| s.split == split).count();
        Ok(DatasetSummary {
            dir: self.out.clone(),
            lines: std::mem::take(&mut self.lines),
            train: count(Split::Train),
            test: count(Split::Test),
            branch: self.samples.iter().filter(|s| s.branch.is_some()).count(),
            frames: needed.len(),
        })
    }

    /// Route image and label of frame `f` of drive `d`; whether the label was a corrected one.
    fn write_frame(&self, d: usize, f: usize) -> Result<bool, DatasetError> {
        let (drive, alignment) = &self.opened[d];
        let offset = frame_offset(&self.options, d, f);
        let route_image = frame_route_image(self.map_of(d).1, alignment, drive, f, &offset, &self.options.route)?;
        let (label, was_corrected) = frame_label(drive, f, &self.options.label)?;
        let route_png = png_bytes(&route_image)?;
        let label_png = png_bytes(label.ids())?;
        write_staged(&self.staging, layout::route_image(d, f), &route_png)?;
        write_staged(&self.staging, layout::label(d, f), &label_png)?;
        Ok(was_corrected)
    }

    /// The branch samples of the training drives, their route images and labels written.
    fn write_branch_samples(&self, progress: &dyn Progress) -> Result<Vec<Sample>, DatasetError> {
        let config = &self.options.dataset;
        let fake = FakeRouteConfig { min_ahead_m: 8.0, max_ahead_m: 20.0, ..FakeRouteConfig::default() };
        let span = (config.k - 1) * config.stride;
        let mut out = Vec::new();
        for (d, (drive, alignment)) in self.opened.iter().enumerate() {
            let Some(map) = self.map_of(d).0.filter(|_| self.drives[d].split == Split::Train) else {
                continue;
            };
            let finder = JunctionFinder::new(drive, alignment, map, &fake);
            let frames: Vec<usize> = (span..drive.len()).collect();
            let found: Vec<(Junction, usize)> = crate::parallel::map(&frames, |&t| {
                finder.junction_at(t).and_then(|junction| {
                    let taken = junction.taken?;
                    Some((junction, taken))
                })
            })
            .into_iter()
            .flatten()
            .collect();
            progress.begin(&format!("branches {}", self.drives[d].name), found.len() as u64);
            let samples = try_map(&found, |(j, taken)| {
                let samples = self.junction_samples(d, &finder, j, *taken)?;
                progress.advance(1);
                Ok::<_, DatasetError>(samples)
            })?;
            progress.end();
            out.extend(samples.into_iter().flatten());
        }
        Ok(out)
    }

    /// The samples of the branches not `taken` at junction frame `j` of drive `d`.
    fn junction_samples(
        &self,
        d: usize,
        finder: &JunctionFinder<'_>,
        j: &Junction,
        taken: usize,
    ) -> Result<Vec<Sample>, DatasetError> {
        let (config, route_config) = (&self.options.dataset, &self.options.route);
        let (drive, alignment) = &self.opened[d];
        let span = (config.k - 1) * config.stride;
        let frames: Vec<usize> = (0..config.k).map(|m| j.frame - span + m * config.stride).collect();
        let mut samples = Vec::new();
        for b in (0..j.routes.len()).filter(|&b| b != taken) {
            let branch = j.routes[b].branch;
            let points = branch_route_points(alignment, j.frame, &j.centre_lines[b], route_config);
            for &f in &frames {
                let offset = frame_offset(&self.options, d, f);
                let pose = drive.poses()[f].pose.to_pose2();
                let route_image = render_local_route(self.map_of(d).1, &points, &pose, &offset, route_config)?;
                let label = label_track(drive, f, &finder.replay_from(f, &j.lanes[b]), &self.options.label)?.map;
                let route_png = png_bytes(&route_image)?;
                let label_png = png_bytes(label.ids())?;
                write_staged(&self.staging, layout::branch_route_image(d, j.frame, branch, f), &route_png)?;
                write_staged(&self.staging, layout::branch_label(d, j.frame, branch, f), &label_png)?;
            }
            let class = if branch == Branch::Straight { FrameClass::Straight } else { FrameClass::Turning };
            samples.push(Sample {
                split: Split::Train,
                drive: d,
                frame: j.frame,
                frames: frames.clone(),
                class,
                branch: Some(branch),
            });
        }
        Ok(samples)
    }

    /// `offsets.csv`, the manifest and `dataset.toml`, each whole or not at all.
    fn write_index(&self, needed: &[(usize, usize)]) -> Result<(), DatasetError> {
        let write = |name: &str, bytes: &[u8]| {
            let path = self.staging.join(name);
            write_atomic(&path, bytes).map_err(|source| DatasetError::Io { path, source })
        };
        let mut offsets = String::from("drive,frame,dx_m,dy_m,dyaw_rad\n");
        for &(d, f) in needed {
            let o = frame_offset(&self.options, d, f);
            offsets.push_str(&format!("{d},{f},{},{},{}\n", o.dx_m, o.dy_m, o.dyaw_rad));
        }
        write("offsets.csv", offsets.as_bytes())?;
        write(layout::MANIFEST_CSV, manifest_csv(&self.samples).as_bytes())?;
        let count = |split| self.samples.iter().filter(|s| s.split == split).count();
        let options = &self.options;
        let toml_text = toml::to_string(&DatasetToml {
            format_version: 1,
            input_height: options.route.height,
            input_width: options.route.width,
            offset_level: options.offset_level,
            yaw_sigma_deg: options.yaw_sigma_deg,
            source: options.source.to_string(),
            dataset: &options.dataset,
            route: &options.route,
            label: &options.label,
            samples_train: count(Split::Train),
            samples_test: count(Split::Test),
            samples_branch: self.samples.iter().filter(|s| s.branch.is_some()).count(),
            drives: &self.drives,
        })
        .map_err(|e| DatasetError::Input(format!("encoding dataset.toml: {e}")))?;
        write(layout::DATASET_TOML, toml_text.as_bytes())
    }

    /// Panels of `preview` samples, alternating turning and straight, spread over the dataset:
    /// the camera frame with the label overlaid and the route image inset top-left.
    fn write_previews(&self) -> Result<(), DatasetError> {
        let n = self.options.preview;
        let preview_dir = self.staging.join("preview");
        std::fs::create_dir_all(&preview_dir)
            .map_err(|source| DatasetError::Io { path: preview_dir.clone(), source })?;
        let by_class = |class| self.samples.iter().filter(move |s| s.class == class).collect::<Vec<_>>();
        let (turning, straight) = (by_class(FrameClass::Turning), by_class(FrameClass::Straight));
        let mut chosen = Vec::new();
        for k in 0..n {
            let pool = if k % 2 == 0 && !turning.is_empty() || straight.is_empty() { &turning } else { &straight };
            if pool.is_empty() {
                break;
            }
            let m = k / 2;
            let per = n.div_ceil(2);
            chosen.push(pool[((m as f64 + 0.5) / per as f64 * pool.len() as f64) as usize % pool.len()]);
        }
        let read = |path: PathBuf| {
            image::open(&path).map_err(|e| DatasetError::Input(format!("reading {}: {e}", path.display())))
        };
        for (k, s) in chosen.into_iter().enumerate() {
            let drive = &self.opened[s.drive].0;
            let camera = drive.frame_image(s.frame)?;
            let (route_path, label_path) = layout::sample_frame(s, s.frame);
            let label = read(self.staging.join(label_path))?.to_luma8();
            let route = read(self.staging.join(route_path))?.to_rgb8();
            let panel = crate::label::overlay::compose(&camera, Some(&label), None, Some(&route));
            let route = s.branch.map_or(String::new(), |b| format!("_{b}"));
            let path = preview_dir.join(format!("{k:03}_{}_{}_{:06}{route}.png", s.class, drive.meta().name, s.frame));
            let bytes = png_bytes(&panel)?;
            write_atomic(&path, &bytes).map_err(|source| DatasetError::Io { path, source })?;
        }
        Ok(())
    }
}

impl Drop for DatasetWriter<'_> {
    fn drop(&mut self) {
        if !self.finished {
            // Nothing of an unfinished dataset is kept; a failure here leaves a hidden folder
            // that the next run with the same process id replaces.
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}
