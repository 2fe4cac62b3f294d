//! `deepgoal prepare`: drives → a training dataset (route image and label per frame, k-frame
//! sequences, manifest), and `--preview N` panels like the paper's figures.
//!
//! Everything is written into a hidden sibling folder and renamed onto `--out` at the end,
//! so an interrupted run leaves no half dataset behind. The per-frame images are plain writes
//! (a killed process cannot half-rename the folder); the manifest and `dataset.toml` are
//! written atomically last, so a folder with a manifest is complete.

use anyhow::{Context, bail};
use clap::Args;
use deepgoal_core::dataset::{
    DatasetConfig, DatasetDrive, FrameClass, Sample, Split, classify_frames, layout, manifest_csv, sample_drive,
    split_of,
};
use deepgoal_core::drive::Drive;
use deepgoal_core::fsio::write_atomic;
use deepgoal_core::label::{LabelConfig, LabelMap, label_track};
use deepgoal_core::map::RoadMap;
use deepgoal_core::route::align::{DriveAlignment, Source, Window, align_drive};
use deepgoal_core::route::fake::{Branch, FakeRouteConfig};
use deepgoal_core::route::local::{
    LocalRouteConfig, OffsetLevel, RoadLayer, RouteOffset, frame_route_image, render_local_route,
};
use image::ImageFormat;
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeSet;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use super::eval_branches::{Junction, JunctionFinder, branch_route_points};
use super::simulate::load_map;

/// Arguments of `deepgoal prepare`.
#[derive(Debug, Args)]
pub struct PrepareArgs {
    /// Drive folders, or folders holding drive folders.
    #[arg(long, num_args = 1.., required = true)]
    pub drives: Vec<PathBuf>,
    /// Output dataset folder (must not exist).
    #[arg(long)]
    pub out: PathBuf,
    /// Road map drawn grey under the route (an .osm/.osm.pbf file or builtin:grid); without
    /// it the route images show the route only.
    #[arg(long)]
    pub map: Option<String>,
    /// Localization error applied to the route images.
    #[arg(long, default_value = "none")]
    pub offset_level: OffsetLevel,
    /// σ of the route's yaw error, degrees (with a non-zero offset level).
    #[arg(long, default_value_t = 0.0)]
    pub yaw_sigma_deg: f64,
    /// Network input size H,W: the route image size.
    #[arg(long, default_value = "128,256", value_parser = parse_size)]
    pub input_size: (u32, u32),
    /// Seed of the straight-frame sampling and the offsets.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Track aligned to the route.
    #[arg(long, default_value = "poses")]
    pub source: Source,
    /// Sakoe–Chiba band of the DTW alignment, route points (0: the full matrix, exact; its
    /// direction bytes take frames × route metres, 18 MB for the paper's 4.8 km test drive).
    #[arg(long, default_value_t = 0)]
    pub window: usize,
    /// Names of the held-out drives (default: drives named test…).
    #[arg(long, value_delimiter = ',')]
    pub test_drives: Vec<String>,
    /// Also write N preview panels (camera, route inset, label) into OUT/preview.
    #[arg(long, default_value_t = 0)]
    pub preview: usize,
    /// Also write, for every training frame with a junction 8–20 m ahead (`eval-branches`'
    /// junction frames), a sample per branch the drive did not take there: that branch's route
    /// images and the labels of the track the simulator's driver drives along it from the
    /// recorded state (needs `--map`). The same camera frames then come with two or three
    /// routes and intentions, so the network has to read the route.
    #[arg(long)]
    pub branches: bool,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (h, w) = s.split_once(',').ok_or_else(|| format!("{s:?} is not H,W"))?;
    let parse = |v: &str| v.trim().parse::<u32>().map_err(|_| format!("{v:?} is not a pixel count"));
    let (h, w) = (parse(h)?, parse(w)?);
    if h == 0 || w == 0 {
        return Err(format!("input size {h},{w} has a zero side"));
    }
    Ok((h, w))
}

/// The folders among `paths` that are drives, expanding folders of drives one level.
fn drive_folders(paths: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for path in paths {
        if path.join("drive.toml").exists() || path.join("image_02").exists() {
            out.push(path.clone());
            continue;
        }
        let entries = std::fs::read_dir(path)
            .with_context(|| format!("{}: not a drive or a folder of drives", path.display()))?;
        let mut found: Vec<PathBuf> =
            entries.filter_map(Result::ok).map(|e| e.path()).filter(|p| p.join("drive.toml").exists()).collect();
        if found.is_empty() {
            bail!("{}: not a drive folder, and holds no drive folders", path.display());
        }
        found.sort();
        out.extend(found);
    }
    Ok(out)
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

/// The route offset of one frame: a pure function of the seed, drive and frame.
fn frame_offset(level: OffsetLevel, yaw_sigma_rad: f64, seed: u64, drive: usize, frame: usize) -> RouteOffset {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ ((drive as u64) << 40) ^ (frame as u64).wrapping_mul(0x9e37_79b9));
    level.sample(&mut rng, yaw_sigma_rad)
}

fn png_bytes(write: impl FnOnce(&mut Cursor<Vec<u8>>) -> image::ImageResult<()>) -> anyhow::Result<Vec<u8>> {
    let mut cursor = Cursor::new(Vec::new());
    write(&mut cursor)?;
    Ok(cursor.into_inner())
}

/// The label of frame `i`: a corrected one from the drive when there is one, else generated.
fn frame_label(drive: &Drive, i: usize, config: &LabelConfig) -> anyhow::Result<(LabelMap, bool)> {
    if let Some((label, provenance)) = deepgoal_core::label::read_label(drive, i)?
        && provenance.source == deepgoal_core::label::Source::Corrected
    {
        return Ok((label, true));
    }
    Ok((deepgoal_core::label::label_frame(drive, i, config)?.map, false))
}

/// Runs `deepgoal prepare`.
pub fn run(args: &PrepareArgs) -> anyhow::Result<()> {
    if args.out.exists() {
        bail!("{} already exists; choose another --out or remove it", args.out.display());
    }
    let config = DatasetConfig { seed: args.seed, ..DatasetConfig::default() };
    config.validate()?;
    let (height, width) = args.input_size;
    let route_config = LocalRouteConfig { height, width, ..LocalRouteConfig::default() };
    route_config.validate()?;
    let label_config = LabelConfig::default();
    let map = args.map.as_deref().map(load_map).transpose()?;
    if args.branches && map.is_none() {
        bail!("--branches finds the junctions on the road map: give --map too");
    }
    let roads = map.as_ref().map_or_else(RoadLayer::empty, RoadLayer::new);
    let yaw_sigma_rad = args.yaw_sigma_deg.to_radians();
    let window = if args.window == 0 { Window::Full } else { Window::Band(args.window) };

    let folders = drive_folders(&args.drives)?;
    let parent = args.out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    let file_name = args.out.file_name().with_context(|| format!("{}: not a folder name", args.out.display()))?;
    let staging = parent.join(format!(".{}.partial-{}", file_name.to_string_lossy(), std::process::id()));
    if staging.exists() {
        std::fs::remove_dir_all(&staging).with_context(|| format!("removing {}", staging.display()))?;
    }
    let result = prepare_into(
        &staging,
        args,
        &folders,
        &config,
        &route_config,
        &label_config,
        (map.as_ref(), &roads),
        yaw_sigma_rad,
        window,
    );
    match result {
        Ok(summary) => {
            std::fs::rename(&staging, &args.out)
                .with_context(|| format!("moving {} to {}", staging.display(), args.out.display()))?;
            eprintln!("{summary}\nwrote {}", args.out.display());
            Ok(())
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&staging);
            Err(e)
        }
    }
}

#[allow(clippy::too_many_arguments, reason = "one call site; the pieces are prepared separately in run")]
fn prepare_into(
    dir: &Path,
    args: &PrepareArgs,
    folders: &[PathBuf],
    config: &DatasetConfig,
    route_config: &LocalRouteConfig,
    label_config: &LabelConfig,
    (map, roads): (Option<&RoadMap>, &RoadLayer),
    yaw_sigma_rad: f64,
    window: Window,
) -> anyhow::Result<String> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut samples: Vec<Sample> = Vec::new();
    let mut drives: Vec<DatasetDrive> = Vec::new();
    let mut opened: Vec<(Drive, DriveAlignment)> = Vec::new();
    let mut lines = Vec::new();
    for (d, folder) in folders.iter().enumerate() {
        let drive = Drive::open(folder)?;
        let alignment =
            align_drive(&drive, args.source, window, 1.0).with_context(|| format!("aligning {}", folder.display()))?;
        let classes = classify_frames(drive.poses(), config);
        let split = split_of(&drive.meta().name, &args.test_drives);
        let drive_samples = sample_drive(&classes, d, split, config);
        let turning = drive_samples.iter().filter(|s| s.class == FrameClass::Turning).count();
        lines.push(format!(
            "{}: {} frames, {} samples ({} turning), {}, DTW distance {:.3} m",
            drive.meta().name,
            drive.len(),
            drive_samples.len(),
            turning,
            split.name(),
            alignment.distance()
        ));
        drives.push(DatasetDrive {
            name: drive.meta().name.clone(),
            // Absolute, so the dataset loads from any folder, not only the one prepare ran in.
            path: std::path::absolute(folder)
                .with_context(|| format!("{}: no absolute path", folder.display()))?
                .display()
                .to_string(),
            split,
            frames: drive.len(),
            dtw_distance_m: alignment.distance(),
            corrected_labels: 0,
        });
        samples.extend(drive_samples);
        opened.push((drive, alignment));
    }

    // Every frame some sequence uses gets a route image and a label.
    let needed: BTreeSet<(usize, usize)> =
        samples.iter().flat_map(|s| s.frames.iter().map(move |&f| (s.drive, f))).collect();
    let needed: Vec<(usize, usize)> = needed.into_iter().collect();
    let bar = ProgressBar::new(needed.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("   prepare [{bar:40}] {pos}/{len} frames {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let corrected: Vec<bool> = needed
        .par_iter()
        .map(|&(d, f)| -> anyhow::Result<bool> {
            let (drive, alignment) = &opened[d];
            let offset = frame_offset(args.offset_level, yaw_sigma_rad, config.seed, d, f);
            let route_image = frame_route_image(roads, alignment, drive, f, &offset, route_config)?;
            let (label, was_corrected) = frame_label(drive, f, label_config)?;
            let route_png = png_bytes(|c| route_image.write_to(c, ImageFormat::Png))?;
            let label_png = png_bytes(|c| label.ids().write_to(c, ImageFormat::Png))?;
            for (rel, bytes) in [(layout::route_image(d, f), route_png), (layout::label(d, f), label_png)] {
                let path = dir.join(&rel);
                if let Some(parent) = path.parent() {
                    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
                }
                // Plain writes: the whole folder is staged and renamed at the end, so a
                // per-file fsync (two per file, ~40 k for the paper's drives) buys nothing.
                std::fs::write(&path, &bytes).with_context(|| format!("writing {}", path.display()))?;
            }
            bar.inc(1);
            Ok(was_corrected)
        })
        .collect::<anyhow::Result<_>>()?;
    bar.finish();
    for (&(d, _), &c) in needed.iter().zip(&corrected) {
        drives[d].corrected_labels += usize::from(c);
    }
    if let Some(map) = map.filter(|_| args.branches) {
        let branch_samples = write_branch_samples(
            dir,
            args,
            &opened,
            &drives,
            map,
            roads,
            config,
            route_config,
            label_config,
            yaw_sigma_rad,
        )?;
        lines.push(format!("{} branch samples (routes the drives did not take at junctions)", branch_samples.len()));
        samples.extend(branch_samples);
    }

    let mut offsets = String::from("drive,frame,dx_m,dy_m,dyaw_rad\n");
    for &(d, f) in &needed {
        let o = frame_offset(args.offset_level, yaw_sigma_rad, config.seed, d, f);
        offsets.push_str(&format!("{d},{f},{},{},{}\n", o.dx_m, o.dy_m, o.dyaw_rad));
    }
    write_atomic(&dir.join("offsets.csv"), offsets.as_bytes()).context("writing offsets.csv")?;
    write_atomic(&dir.join(layout::MANIFEST_CSV), manifest_csv(&samples).as_bytes()).context("writing the manifest")?;
    let count = |split| samples.iter().filter(|s| s.split == split).count();
    let toml_text = toml::to_string(&DatasetToml {
        format_version: 1,
        input_height: route_config.height,
        input_width: route_config.width,
        offset_level: args.offset_level,
        yaw_sigma_deg: args.yaw_sigma_deg,
        source: args.source.to_string(),
        dataset: config,
        route: route_config,
        label: label_config,
        samples_train: count(Split::Train),
        samples_test: count(Split::Test),
        samples_branch: samples.iter().filter(|s| s.branch.is_some()).count(),
        drives: &drives,
    })
    .context("encoding dataset.toml")?;
    write_atomic(&dir.join(layout::DATASET_TOML), toml_text.as_bytes()).context("writing dataset.toml")?;

    if args.preview > 0 {
        write_previews(dir, &opened, &samples, args.preview)?;
    }
    lines.push(format!(
        "{} samples ({} train, {} test), {} frames rendered",
        samples.len(),
        count(Split::Train),
        count(Split::Test),
        needed.len()
    ));
    Ok(lines.join("\n"))
}

/// The branch samples of the training drives (`--branches`), their route images and labels
/// written under `dir`.
#[allow(clippy::too_many_arguments, reason = "one call site in prepare_into, which holds these")]
fn write_branch_samples(
    dir: &Path,
    args: &PrepareArgs,
    opened: &[(Drive, DriveAlignment)],
    drives: &[DatasetDrive],
    map: &RoadMap,
    roads: &RoadLayer,
    config: &DatasetConfig,
    route_config: &LocalRouteConfig,
    label_config: &LabelConfig,
    yaw_sigma_rad: f64,
) -> anyhow::Result<Vec<Sample>> {
    let fake = FakeRouteConfig { min_ahead_m: 8.0, max_ahead_m: 20.0, ..FakeRouteConfig::default() };
    let span = (config.k - 1) * config.stride;
    let mut out = Vec::new();
    for (d, (drive, alignment)) in opened.iter().enumerate() {
        if drives[d].split != Split::Train {
            continue;
        }
        let finder = JunctionFinder::new(drive, alignment, map, &fake);
        let found: Vec<(Junction, usize)> = (span..drive.len())
            .into_par_iter()
            .filter_map(|t| {
                let junction = finder.junction_at(t)?;
                let taken = junction.taken?;
                Some((junction, taken))
            })
            .collect();
        let bar = ProgressBar::new(found.len() as u64);
        bar.set_style(
            ProgressStyle::with_template(&format!(
                "   branches {} [{{bar:40}}] {{pos}}/{{len}} junction frames {{elapsed}}",
                drives[d].name
            ))
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        let samples: Vec<Vec<Sample>> = found
            .par_iter()
            .map(|(j, taken)| -> anyhow::Result<Vec<Sample>> {
                let frames: Vec<usize> = (0..config.k).map(|m| j.frame - span + m * config.stride).collect();
                let mut samples = Vec::new();
                for b in (0..j.routes.len()).filter(|b| b != taken) {
                    let branch = j.routes[b].branch;
                    let points = branch_route_points(alignment, j.frame, &j.centre_lines[b], route_config);
                    for &f in &frames {
                        let offset = frame_offset(args.offset_level, yaw_sigma_rad, config.seed, d, f);
                        let pose = drive.poses()[f].pose.to_pose2();
                        let route_image = render_local_route(roads, &points, &pose, &offset, route_config)?;
                        let label = label_track(drive, f, &finder.replay_from(f, &j.lanes[b]), label_config)?.map;
                        let route_png = png_bytes(|c| route_image.write_to(c, ImageFormat::Png))?;
                        let label_png = png_bytes(|c| label.ids().write_to(c, ImageFormat::Png))?;
                        for (rel, bytes) in [
                            (layout::branch_route_image(d, j.frame, branch, f), route_png),
                            (layout::branch_label(d, j.frame, branch, f), label_png),
                        ] {
                            let path = dir.join(&rel);
                            if let Some(parent) = path.parent() {
                                std::fs::create_dir_all(parent)
                                    .with_context(|| format!("creating {}", parent.display()))?;
                            }
                            std::fs::write(&path, &bytes).with_context(|| format!("writing {}", path.display()))?;
                        }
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
                bar.inc(1);
                Ok(samples)
            })
            .collect::<anyhow::Result<_>>()?;
        bar.finish();
        out.extend(samples.into_iter().flatten());
    }
    Ok(out)
}

/// Panels of `n` samples, alternating turning and straight, spread over the dataset: the
/// camera frame with the label overlaid and the route image inset top-left.
fn write_previews(dir: &Path, opened: &[(Drive, DriveAlignment)], samples: &[Sample], n: usize) -> anyhow::Result<()> {
    let preview_dir = dir.join("preview");
    std::fs::create_dir_all(&preview_dir).with_context(|| format!("creating {}", preview_dir.display()))?;
    let by_class = |class| samples.iter().filter(move |s| s.class == class).collect::<Vec<_>>();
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
    for (k, s) in chosen.into_iter().enumerate() {
        let drive = &opened[s.drive].0;
        let camera = drive.frame_image(s.frame)?;
        let (route_path, label_path) = layout::sample_frame(s, s.frame);
        let label_path = dir.join(label_path);
        let label = image::open(&label_path).with_context(|| format!("reading {}", label_path.display()))?.to_luma8();
        let route_path = dir.join(route_path);
        let route = image::open(&route_path).with_context(|| format!("reading {}", route_path.display()))?.to_rgb8();
        let panel = crate::overlay::compose(&camera, Some(&label), None, Some(&route));
        let route = s.branch.map_or(String::new(), |b| format!("_{b}"));
        let path = preview_dir.join(format!("{k:03}_{}_{}_{:06}{route}.png", s.class, drive.meta().name, s.frame));
        let bytes = png_bytes(|c| panel.write_to(c, ImageFormat::Png))?;
        write_atomic(&path, &bytes).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
