//! `deepgoal eval`: the paper's experiments on a (held-out) drive in one command: Table I
//! (intention metrics per model, dropout on and off), Table II (per localization-error level),
//! motion accuracy against resolution (overall / straight / turning, Δg = 0, 1, 2, DeepGoal vs
//! end-to-end), the error-rate density along the route, the time-delay comparison, the
//! junction multi-modality table and sample panels. Writes `report.md` with PNG and SVG
//! figures (plotters, rasterised with resvg). With no arguments: the embedded demo drive and
//! the shipped models.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;
use clap::Args;
use deepgoal_core::dataset::{DatasetConfig, FrameClass, classify_frames};
use deepgoal_core::drive::Drive;
use deepgoal_core::eval::branches::{shown_summary, summary};
use deepgoal_core::eval::intention::{IntentionScores, score};
use deepgoal_core::eval::motion::{MotionTrial, RESOLUTIONS, accuracy, local_error_rate};
use deepgoal_core::fsio::write_atomic;
use deepgoal_core::label::{Class, LabelConfig, label_frame};
use deepgoal_core::map::RoadMap;
use deepgoal_core::motion::delay::evaluate_delay;
use deepgoal_core::motion::{CurveSet, MotionConfig, MotionPlanner, Resolution, ScoreMap, human_curvature, speed_mps};
use deepgoal_core::net::input::{image_planes, intention_mask};
use deepgoal_core::net::ops::Tensor;
use deepgoal_core::net::stream::StreamingE2e;
use deepgoal_core::net::{E2eNet, Generator, ModelKind, NetConfig, Weights};
use deepgoal_core::route::align::{DriveAlignment, Source, Window, align_drive};
use deepgoal_core::route::fake::FakeRouteConfig;
use deepgoal_core::route::local::{
    LocalRouteConfig, OffsetLevel, RoadLayer, RouteOffset, frame_route_image, render_local_route, route_window,
};
use image::{GrayImage, RgbImage};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Point2;
use plotters::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::eval_branches::{branch_trials, demonstration_trials, find_junctions};

/// Arguments of `deepgoal eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Test drives (default: the embedded demo drive).
    #[arg(long, num_args = 1..)]
    pub drives: Vec<PathBuf>,
    /// Their road map (.osm/.osm.pbf or builtin:grid; default with the demo drive: the
    /// embedded Helsinki extract). Without one there is no junction table.
    #[arg(long)]
    pub map: Option<String>,
    /// Models to evaluate, from the shipped weights.
    #[arg(long, value_delimiter = ',', default_value = "basic,lstm,pix2pix,e2e")]
    pub models: Vec<String>,
    /// Weight files instead of the shipped ones (each replaces the shipped file of its kind).
    #[arg(long, num_args = 1..)]
    pub weights: Vec<PathBuf>,
    /// Evaluate every N-th frame (the time-delay section always takes consecutive frames).
    #[arg(long, default_value_t = 2)]
    pub every: usize,
    /// Seed of the offsets and of inference dropout.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Report folder.
    #[arg(long, default_value = "report")]
    pub out: PathBuf,
    /// Table II with dropout off as well (six more passes over the drives; the default run on
    /// the demo drive stays under a minute without them).
    #[arg(long)]
    pub full: bool,
}

/// Length of the route section of the time-delay comparison, frames.
const DELAY_SECTION_FRAMES: usize = 300;

/// The names the paper gives the models.
fn paper_name(kind: ModelKind) -> &'static str {
    match kind {
        ModelKind::Basic => "cgan_basic",
        ModelKind::Lstm => "cgan_lstm",
        ModelKind::Pix2pix => "pix2pix",
        ModelKind::E2e => "end-to-end",
    }
}

/// One test drive with what every table needs of it.
struct TestDrive {
    name: String,
    drive: Arc<Drive>,
    alignment: DriveAlignment,
    /// The evaluated frames.
    frames: Vec<usize>,
    /// Demonstrated intention per evaluated frame (camera size, 0/255).
    labels: Vec<GrayImage>,
    /// Obstacle pixels of each label (a proxy for traffic in view, for the sample panels).
    obstacle_pixels: Vec<usize>,
    classes: Vec<FrameClass>,
    /// Camera planes of every frame at the network input size.
    cameras: Vec<Tensor>,
}

/// Per-frame intention predictions of one model under one condition.
struct Predictions {
    masks: Vec<GrayImage>,
    scores: Vec<IntentionScores>,
}

fn mean_scores(
    scores: &[IntentionScores],
    classes: &[FrameClass],
    class: Option<FrameClass>,
) -> (f64, f64, f64, usize) {
    let picked: Vec<IntentionScores> =
        scores.iter().zip(classes).filter(|(_, c)| class.is_none_or(|k| **c == k)).map(|(s, _)| *s).collect();
    let (iou, cover, dyaw) = deepgoal_core::eval::intention::mean(&picked);
    (iou, cover, dyaw, picked.len())
}

fn concat(camera: &Tensor, route: &Tensor) -> Tensor {
    let mut data = camera.data.clone();
    data.extend_from_slice(&route.data);
    Tensor::from_data(6, camera.height, camera.width, data)
}

impl TestDrive {
    fn load(name: String, drive: Drive, every: usize, config: &NetConfig, bar: &ProgressBar) -> anyhow::Result<Self> {
        let alignment =
            align_drive(&drive, Source::Poses, Window::Full, 1.0).with_context(|| format!("aligning {name}"))?;
        let frames: Vec<usize> = (0..drive.len()).step_by(every.max(1)).collect();
        bar.set_message(format!("{name}: labels and camera frames"));
        let labelled: Vec<(GrayImage, usize)> = frames
            .par_iter()
            .map(|&t| -> anyhow::Result<_> {
                let label = label_frame(&drive, t, &LabelConfig::default())?.map;
                Ok((label.mask(Class::Intention), label.count(Class::Obstacle)))
            })
            .collect::<anyhow::Result<_>>()?;
        let (labels, obstacle_pixels) = labelled.into_iter().unzip();
        let cameras = (0..drive.len())
            .into_par_iter()
            .map(|f| Ok(image_planes(&drive.frame_image(f)?, config)))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let all_classes = classify_frames(drive.poses(), &DatasetConfig::default());
        let classes = frames.iter().map(|&t| all_classes[t]).collect();
        Ok(Self { name, drive: Arc::new(drive), alignment, frames, labels, obstacle_pixels, classes, cameras })
    }

    fn pose(&self, t: usize) -> deepgoal_core::geometry::Pose2 {
        self.drive.poses()[t].pose.to_pose2()
    }

    /// The route image of frame `f` (the recorded route, displaced by `offset`).
    fn route_image(&self, roads: &RoadLayer, f: usize, offset: &RouteOffset) -> anyhow::Result<RgbImage> {
        Ok(frame_route_image(roads, &self.alignment, &self.drive, f, offset, &LocalRouteConfig::default())?)
    }

    /// The generator's masks at every evaluated frame, the recorded route displaced by
    /// `offset(f)` in frame f, with or without dropout. Each frame is encoded once (its own
    /// dropout sample, seeded by the frame) and the encodings are shared by the windows that
    /// hold it, as when streaming; frames go in chunks so memory stays bounded.
    fn predict(
        &self,
        generator: &Generator,
        roads: &RoadLayer,
        offset: &(dyn Fn(usize) -> RouteOffset + Sync),
        dropout: Option<u64>,
    ) -> anyhow::Result<Predictions> {
        let masks = self.masks_at(&self.frames, generator, roads, offset, dropout)?;
        let scores = masks.iter().zip(&self.labels).map(|(m, l)| score(m, l)).collect();
        Ok(Predictions { masks, scores })
    }

    /// The generator's masks at `frames` (ascending), as [`TestDrive::predict`] makes them.
    fn masks_at(
        &self,
        frames: &[usize],
        generator: &Generator,
        roads: &RoadLayer,
        offset: &(dyn Fn(usize) -> RouteOffset + Sync),
        dropout: Option<u64>,
    ) -> anyhow::Result<Vec<GrayImage>> {
        let config = generator.config().clone();
        let kind = generator.kind();
        let k = generator.window();
        let (w, h) = (self.drive.camera().width(), self.drive.camera().height());
        let rng = |seed: u64, salt: u64, f: usize| {
            ChaCha8Rng::seed_from_u64(seed ^ salt ^ (f as u64).wrapping_mul(0x9e37_79b9))
        };
        let mut masks = Vec::with_capacity(frames.len());
        for chunk in frames.chunks(128) {
            let first = chunk[0].saturating_sub(k - 1);
            let last = *chunk.last().expect("chunks are not empty");
            let needed: std::collections::BTreeSet<usize> =
                chunk.iter().flat_map(|&t| t.saturating_sub(k - 1)..=t).collect();
            let encoded: Vec<Option<deepgoal_core::net::generator::Encoded>> = (first..=last)
                .into_par_iter()
                .map(|f| -> anyhow::Result<_> {
                    if !needed.contains(&f) {
                        return Ok(None);
                    }
                    let input = if kind == ModelKind::Pix2pix {
                        self.cameras[f].clone()
                    } else {
                        concat(&self.cameras[f], &image_planes(&self.route_image(roads, f, &offset(f))?, &config))
                    };
                    let mut r = dropout.map(|seed| rng(seed, 0x5eed_e7c0, f));
                    Ok(Some(generator.encode(&input, r.as_mut())))
                })
                .collect::<anyhow::Result<_>>()?;
            let chunk_masks: Vec<GrayImage> = chunk
                .par_iter()
                .map(|&t| {
                    let window: Vec<&deepgoal_core::net::generator::Encoded> = (t.saturating_sub(k - 1)..=t)
                        .map(|f| encoded[f - first].as_ref().expect("every window frame is encoded"))
                        .collect();
                    let bottleneck = generator.temporal_bottleneck(&window);
                    let mut r = dropout.map(|seed| rng(seed, 0xdec0_de00, t));
                    let probability =
                        generator.decode(window.last().expect("t is in its window"), &bottleneck, r.as_mut());
                    intention_mask(&probability, w, h)
                })
                .collect();
            masks.extend(chunk_masks);
        }
        Ok(masks)
    }

    /// The e2e curvature of every frame (streaming along the drive, recorded route).
    fn e2e_curvatures(&self, net: &E2eNet, roads: &RoadLayer) -> anyhow::Result<Vec<Option<f64>>> {
        let config = net.config().clone();
        let mut stream = StreamingE2e::new(net.clone());
        (0..self.drive.len())
            .map(|t| -> anyhow::Result<Option<f64>> {
                let command = stream.predict(t, |f| -> anyhow::Result<_> {
                    let route = self.route_image(roads, f, &RouteOffset::default())?;
                    Ok((self.cameras[f].clone(), image_planes(&route, &config)))
                })?;
                Ok(command.curvature_per_m().map(f64::from))
            })
            .collect()
    }
}

/// SVG of a chart drawn by `draw`, and its PNG rasterised with the bundled Hack font.
fn save_figure(
    out: &Path,
    name: &str,
    size: (u32, u32),
    draw: impl FnOnce(DrawingArea<SVGBackend<'_>, plotters::coord::Shift>) -> anyhow::Result<()>,
) -> anyhow::Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
        draw(root.clone())?;
        root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    let svg_path = out.join(format!("{name}.svg"));
    write_atomic(&svg_path, svg.as_bytes()).with_context(|| format!("writing {}", svg_path.display()))?;
    let mut options = resvg::usvg::Options::default();
    options.fontdb_mut().load_font_data(epaint_default_fonts::HACK_REGULAR.to_vec());
    options.fontdb_mut().set_sans_serif_family("Hack");
    options.font_family = "Hack".into();
    let tree =
        resvg::usvg::Tree::from_str(&svg, &options).with_context(|| format!("parsing {}", svg_path.display()))?;
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.0, size.1).context("an empty figure")?;
    resvg::render(&tree, resvg::tiny_skia::Transform::default(), &mut pixmap.as_mut());
    let png = pixmap.encode_png().context("encoding the figure")?;
    let png_path = out.join(format!("{name}.png"));
    write_atomic(&png_path, &png).with_context(|| format!("writing {}", png_path.display()))?;
    Ok(format!("{name}.png"))
}

fn plot_err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("plotting: {e}")
}

/// The series legend of a report chart, boxed at `position`.
fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<
        'a,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    position: SeriesLabelPosition,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(plot_err)
}

/// The paper's sample panel: prediction green, demonstration red, both blue, the prediction's
/// boundaries yellow, the route inset top-left.
fn sample_panel(camera: &RgbImage, prediction: &GrayImage, label: &GrayImage, route: &RgbImage) -> RgbImage {
    let mut out = camera.clone();
    for (u, v, px) in out.enumerate_pixels_mut() {
        let (p, d) = (prediction.get_pixel(u, v).0[0] != 0, label.get_pixel(u, v).0[0] != 0);
        let tint = match (p, d) {
            (true, true) => Some([40u16, 90, 240]),
            (true, false) => Some([40, 210, 60]),
            (false, true) => Some([230, 40, 40]),
            _ => None,
        };
        if let Some(t) = tint {
            px.0 = [0, 1, 2].map(|k| ((u16::from(px.0[k]) + t[k]) / 2) as u8);
        }
    }
    for line in crate::gui::camera_view::boundaries(prediction) {
        for w in line.windows(2) {
            for s in 0..=8 {
                let f = s as f32 / 8.0;
                let (u, v) = (w[0][0] + (w[1][0] - w[0][0]) * f, w[0][1] + (w[1][1] - w[0][1]) * f);
                if let Some(px) = out.get_pixel_mut_checked(u as u32, v as u32) {
                    px.0 = [255, 230, 0];
                }
            }
        }
    }
    crate::overlay::compose(&out, None, None, Some(route))
}

/// Runs `deepgoal eval`.
pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    let bar = ProgressBar::new(8);
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} {elapsed} {msg}").expect("a valid template"));
    // Models.
    let mut generators: Vec<Generator> = Vec::new();
    let mut e2e: Option<E2eNet> = None;
    let mut weights: Vec<(String, Weights)> = Vec::new();
    for name in &args.models {
        let w = crate::demo::shipped_weights(name).with_context(|| format!("no shipped weights named {name}"))??;
        weights.push((format!("assets/weights/{name}.safetensors"), w));
    }
    for path in &args.weights {
        let w = Weights::read(path)?;
        weights.retain(|(_, v)| v.kind != w.kind);
        weights.push((path.display().to_string(), w));
    }
    for (_, w) in &weights {
        match w.kind {
            ModelKind::E2e => e2e = Some(E2eNet::from_weights(w)?),
            _ => generators.push(Generator::from_weights(w)?),
        }
    }
    generators.sort_by_key(|g| g.kind() as u8);
    let config = generators
        .first()
        .map(|g| g.config().clone())
        .or_else(|| e2e.as_ref().map(|n| n.config().clone()))
        .context("no models")?;

    // Drives and map.
    let (drives, map): (Vec<(String, Drive)>, Option<RoadMap>) = if args.drives.is_empty() {
        let map = match &args.map {
            Some(m) => super::load_map(m)?,
            None => crate::demo::demo_map()?,
        };
        (vec![("demo drive (embedded)".into(), crate::demo::demo_drive_with_labels(None)?)], Some(map))
    } else {
        let drives = args
            .drives
            .iter()
            .map(|p| Ok((p.display().to_string(), Drive::open(p)?)))
            .collect::<anyhow::Result<_>>()?;
        (drives, args.map.as_deref().map(super::load_map).transpose()?)
    };
    let roads = map.as_ref().map_or_else(RoadLayer::empty, RoadLayer::new);
    let tests = drives
        .into_iter()
        .map(|(name, d)| TestDrive::load(name, d, args.every, &config, &bar))
        .collect::<anyhow::Result<Vec<_>>>()?;
    bar.inc(1);
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;

    let mut md = String::new();
    let drive_names: Vec<&str> = tests.iter().map(|t| t.name.as_str()).collect();
    let frame_count: usize = tests.iter().map(|t| t.frames.len()).sum();
    writeln!(md, "# DeepGoal evaluation report\n")?;
    writeln!(
        md,
        "Drives: {} ({frame_count} frames evaluated). Models: {}. Command: `deepgoal eval{}`.\n",
        drive_names.join(", "),
        weights.iter().map(|(p, w)| format!("{} ({p})", paper_name(w.kind))).collect::<Vec<_>>().join(", "),
        std::env::args().skip(2).map(|a| format!(" {a}")).collect::<String>()
    )?;

    // Table I: intention metrics per model, dropout on (the paper's setting) and off.
    bar.set_message("Table I: intention metrics");
    let mut fresh: Vec<(ModelKind, Vec<Predictions>)> = Vec::new();
    let mut fresh_off: Vec<(ModelKind, Vec<Predictions>)> = Vec::new();
    writeln!(md, "## Table I: intention metrics\n")?;
    writeln!(
        md,
        "IoU against the demonstrated region, cover_rate of the predicted centre line, Δyaw between centre lines (DESIGN.md §7); recorded route, no offset.\n"
    )?;
    writeln!(md, "| model | dropout | IoU % (all) | cover % | Δyaw ° | IoU % straight | IoU % turning | frames |")?;
    writeln!(md, "|---|---|---:|---:|---:|---:|---:|---:|")?;
    let none = |_t: usize| RouteOffset::default();
    for generator in &generators {
        let mut kept = Vec::new();
        for dropout in [Some(args.seed), None] {
            let mut all_scores = Vec::new();
            let mut all_classes = Vec::new();
            let mut per_drive = Vec::new();
            for test in &tests {
                let p = test.predict(generator, &roads, &none, dropout)?;
                all_scores.extend(p.scores.iter().copied());
                all_classes.extend(test.classes.iter().copied());
                per_drive.push(p);
            }
            let (iou, cover, dyaw, n) = mean_scores(&all_scores, &all_classes, None);
            let (iou_s, ..) = mean_scores(&all_scores, &all_classes, Some(FrameClass::Straight));
            let (iou_t, ..) = mean_scores(&all_scores, &all_classes, Some(FrameClass::Turning));
            writeln!(
                md,
                "| {} | {} | {:.2} | {:.1} | {:.2} | {:.2} | {:.2} | {n} |",
                paper_name(generator.kind()),
                if dropout.is_some() { "on" } else { "off" },
                100.0 * iou,
                100.0 * cover,
                dyaw,
                100.0 * iou_s,
                100.0 * iou_t
            )?;
            if dropout.is_some() {
                kept = per_drive;
            } else {
                fresh_off.push((generator.kind(), per_drive));
            }
        }
        fresh.push((generator.kind(), kept));
    }
    writeln!(
        md,
        "\nThe paper (its own data, dropout on): cgan_basic 62.06 / 95.9 / 13.71°, cgan_lstm 78.01 / 98.9 / 9.05°.\n"
    )?;
    bar.inc(1);

    // Table II: per localization-error level.
    bar.set_message("Table II: localization levels");
    writeln!(md, "## Table II: intention metrics per localization-error level\n")?;
    writeln!(md, "The route image displaced by a random offset of each level per frame (seed {}).\n", args.seed)?;
    writeln!(md, "| model | dropout | level | IoU % | cover % | Δyaw ° |")?;
    writeln!(md, "|---|---|---|---:|---:|---:|")?;
    for (generator, dropout) in
        generators.iter().filter(|g| g.kind() != ModelKind::Pix2pix).flat_map(|g| [(g, Some(args.seed)), (g, None)])
    {
        for level in OffsetLevel::ALL {
            let mut scores = Vec::new();
            let mut classes = Vec::new();
            if level == OffsetLevel::None {
                // The same run as Table I's.
                let runs = if dropout.is_some() { &fresh } else { &fresh_off };
                let kept = &runs.iter().find(|(g, _)| *g == generator.kind()).expect("every generator ran").1;
                for (test, p) in tests.iter().zip(kept) {
                    scores.extend(p.scores.iter().copied());
                    classes.extend(test.classes.iter().copied());
                }
            }
            for (k, test) in tests.iter().enumerate().filter(|_| level != OffsetLevel::None) {
                let seed = args.seed;
                let offset = move |t: usize| {
                    let mut rng =
                        ChaCha8Rng::seed_from_u64(seed ^ ((k as u64) << 40) ^ (t as u64).wrapping_mul(0x9e37_79b9));
                    level.sample(&mut rng, 3f64.to_radians())
                };
                let p = test.predict(generator, &roads, &offset, dropout)?;
                scores.extend(p.scores);
                classes.extend(test.classes.iter().copied());
            }
            let (iou, cover, dyaw, _) = mean_scores(&scores, &classes, None);
            writeln!(
                md,
                "| {} | {} | {} | {:.2} | {:.1} | {:.2} |",
                paper_name(generator.kind()),
                if dropout.is_some() { "on" } else { "off" },
                level.name(),
                100.0 * iou,
                100.0 * cover,
                dyaw
            )?;
        }
    }
    bar.inc(1);

    // Motion accuracy: DeepGoal (the best route-conditioned model) vs end-to-end.
    bar.set_message("motion accuracy");
    let motion = MotionConfig::default();
    let camera = tests[0].drive.camera().clone();
    let planner = MotionPlanner::new(&camera, motion.clone())?;
    let base = Resolution::of(&motion)?;
    let resolutions: Vec<Resolution> = RESOLUTIONS.iter().map(|&n| base.with_n(n)).collect::<Result<_, _>>()?;
    let curve_sets: Vec<CurveSet> =
        resolutions.iter().map(|r| CurveSet::new(planner.spec(), *r, &motion)).collect::<Result<_, _>>()?;
    let deepgoal_kind = [ModelKind::Lstm, ModelKind::Basic].into_iter().find(|k| fresh.iter().any(|(g, _)| g == k));
    let mut deepgoal_trials: Vec<MotionTrial> = Vec::new();
    let mut deepgoal_off_trials: Vec<MotionTrial> = Vec::new();
    let mut e2e_trials: Vec<MotionTrial> = Vec::new();
    let mut e2e_curvatures: Vec<Vec<Option<f64>>> = Vec::new();
    for (k, test) in tests.iter().enumerate() {
        let poses = test.drive.poses();
        let judged: Vec<(usize, usize, f64)> = test
            .frames
            .iter()
            .enumerate()
            .filter_map(|(i, &t)| {
                let human = human_curvature(poses, t, motion.human_lookahead_m)?;
                (speed_mps(poses, t)? >= 0.5).then_some((i, t, human))
            })
            .collect();
        if let Some(kind) = deepgoal_kind {
            for (runs, out) in [(&fresh, &mut deepgoal_trials), (&fresh_off, &mut deepgoal_off_trials)] {
                let masks = &runs.iter().find(|(g, _)| *g == kind).expect("found above").1[k].masks;
                let trials: Vec<MotionTrial> = judged
                    .par_iter()
                    .map(|&(i, t, human)| -> anyhow::Result<MotionTrial> {
                        let points =
                            test.drive.laser_scan(t)?.map(|s| s.points_vehicle(test.drive.laser())).unwrap_or_default();
                        let (intention, obstacles) = planner.cells(&masks[i], &points)?;
                        let map = ScoreMap::new(&intention, &obstacles, &motion)?;
                        Ok(MotionTrial::from_score_map(t, test.classes[i], &map, &curve_sets, human)?)
                    })
                    .collect::<anyhow::Result<_>>()?;
                out.extend(trials);
            }
        }
        if let Some(net) = &e2e {
            let curvatures = test.e2e_curvatures(net, &roads)?;
            for &(i, t, human) in &judged {
                if let Some(c) = curvatures[t] {
                    e2e_trials.push(MotionTrial::from_curvature(t, test.classes[i], &resolutions, c, human));
                }
            }
            e2e_curvatures.push(curvatures);
        }
    }
    writeln!(md, "## Motion accuracy against control resolution\n")?;
    writeln!(
        md,
        "Share of moving frames (v ≥ 0.5 m/s) whose chosen curve is within Δg sections of the demonstrated curvature (heading change over the next {} m), N = 3 … 23. DeepGoal = {} masks (dropout on; the last three columns with it off) → score map → curves; end-to-end = its curvature ω/v mapped to the same sections. The figure is with dropout on. {} DeepGoal trials, {} end-to-end trials.\n",
        motion.human_lookahead_m,
        deepgoal_kind.map_or("none", paper_name),
        deepgoal_trials.len(),
        e2e_trials.len()
    )?;
    writeln!(
        md,
        "| N | DeepGoal Δg=0 | Δg=1 | Δg=2 | end-to-end Δg=0 | Δg=1 | Δg=2 | DeepGoal dropout off Δg=0 | Δg=1 | Δg=2 |"
    )?;
    writeln!(md, "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")?;
    let pct = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{:.1}", 100.0 * v));
    for (k, n) in RESOLUTIONS.iter().enumerate() {
        writeln!(
            md,
            "| {n} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            pct(accuracy(&deepgoal_trials, None, k, 0)),
            pct(accuracy(&deepgoal_trials, None, k, 1)),
            pct(accuracy(&deepgoal_trials, None, k, 2)),
            pct(accuracy(&e2e_trials, None, k, 0)),
            pct(accuracy(&e2e_trials, None, k, 1)),
            pct(accuracy(&e2e_trials, None, k, 2)),
            pct(accuracy(&deepgoal_off_trials, None, k, 0)),
            pct(accuracy(&deepgoal_off_trials, None, k, 1)),
            pct(accuracy(&deepgoal_off_trials, None, k, 2)),
        )?;
    }
    let figure = save_figure(&args.out, "accuracy", (1500, 450), |root| {
        let panels = root.split_evenly((1, 3));
        let classes =
            [("overall", None), ("straight", Some(FrameClass::Straight)), ("turning", Some(FrameClass::Turning))];
        for (area, (title, class)) in panels.iter().zip(classes) {
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 22))
                .margin(12)
                .x_label_area_size(36)
                .y_label_area_size(44)
                .build_cartesian_2d(2.0..24.0, 0.0..100.0)
                .map_err(plot_err)?;
            chart.configure_mesh().x_desc("resolution N").y_desc("accuracy %").draw().map_err(plot_err)?;
            for (dg, colour) in [(0usize, RED), (1, BLUE), (2, GREEN)] {
                let series = |trials: &[MotionTrial]| -> Vec<(f64, f64)> {
                    RESOLUTIONS
                        .iter()
                        .enumerate()
                        .filter_map(|(k, n)| accuracy(trials, class, k, dg).map(|a| (*n as f64, 100.0 * a)))
                        .collect()
                };
                chart
                    .draw_series(LineSeries::new(series(&deepgoal_trials), colour.stroke_width(2)))
                    .map_err(plot_err)?
                    .label(format!("DeepGoal Δg={dg}"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
                chart
                    .draw_series(DashedLineSeries::new(series(&e2e_trials), 6, 4, colour.stroke_width(1)))
                    .map_err(plot_err)?
                    .label(format!("end-to-end Δg={dg}"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(1)));
            }
            legend(&mut chart, SeriesLabelPosition::LowerLeft)?;
        }
        Ok(())
    })?;
    writeln!(
        md,
        "\n![Accuracy against resolution: DeepGoal solid, end-to-end dashed; Δg = 0 red, 1 blue, 2 green]({figure}) ([SVG](accuracy.svg))\n"
    )?;
    bar.inc(1);

    // Error-rate density along the route (resolution 7, Δg = 0), first drive.
    bar.set_message("error density");
    let k7 = RESOLUTIONS.iter().position(|&n| n == 7).expect("7 is a resolution");
    let first: Vec<&MotionTrial> =
        deepgoal_trials.iter().filter(|t| t.frame < tests[0].drive.len()).take_while(|_| true).collect();
    if !first.is_empty() {
        let positions: Vec<Point2<f64>> = first.iter().map(|t| tests[0].pose(t.frame).position()).collect();
        let errors: Vec<bool> = first.iter().map(|t| !t.hit(k7, 0)).collect();
        let rate = local_error_rate(&positions, &errors, 15.0);
        let (x0, x1) = positions.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.x), b.max(p.x)));
        let (y0, y1) = positions.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.y), b.max(p.y)));
        let span = (x1 - x0).max(y1 - y0) + 40.0;
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let figure = save_figure(&args.out, "error_density", (700, 700), |root| {
            let mut chart = ChartBuilder::on(&root)
                .caption(format!("local error rate, N = 7, Δg = 0 ({})", tests[0].name), ("sans-serif", 18))
                .margin(12)
                .x_label_area_size(30)
                .y_label_area_size(44)
                .build_cartesian_2d(cx - span / 2.0..cx + span / 2.0, cy - span / 2.0..cy + span / 2.0)
                .map_err(plot_err)?;
            chart.configure_mesh().x_desc("east m").y_desc("north m").draw().map_err(plot_err)?;
            if let Some(map) = &map {
                chart
                    .draw_series(map.edges.iter().map(|e| {
                        let (a, b) = (map.nodes[e.from], map.nodes[e.to]);
                        PathElement::new(vec![(a.x, a.y), (b.x, b.y)], RGBColor(200, 200, 200).stroke_width(3))
                    }))
                    .map_err(plot_err)?;
            }
            chart
                .draw_series(positions.iter().zip(&rate).map(|(p, r)| {
                    let c = RGBColor((255.0 * r) as u8, (200.0 * (1.0 - r)) as u8, 40);
                    Circle::new((p.x, p.y), 4, c.filled())
                }))
                .map_err(plot_err)?;
            Ok(())
        })?;
        writeln!(
            md,
            "## Error-rate density along the route\n\nEach moving frame's position coloured by the error share (N = 7, Δg = 0) of the frames within 15 m: green none, red all.\n\n![Error density]({figure})\n"
        )?;
    }
    bar.inc(1);

    // Time delay: DeepGoal's kept intention vs end-to-end's held command, first drive.
    bar.set_message("time delay");
    if let Some(kind) = deepgoal_kind {
        let test = &tests[0];
        // A section of consecutive frames: vision delivers at every frame of it.
        let section: Vec<usize> = (0..test.drive.len().min(DELAY_SECTION_FRAMES)).collect();
        let generator = generators.iter().find(|g| g.kind() == kind).expect("found above");
        let masks = if test.frames == section {
            // The same computation as Table I's, dropout on.
            fresh.iter().find(|(g, _)| *g == kind).expect("found above").1[0].masks.clone()
        } else {
            test.masks_at(&section, generator, &roads, &none, Some(args.seed))?
        };
        let planner7 = MotionPlanner::new(&camera, MotionConfig { curves: 7, ..motion.clone() })?;
        writeln!(
            md,
            "## Time delay\n\nVision delivers every d + 1 frames (0.3 s each); in between DeepGoal moves its last intention by odometry and re-plans with the new laser scan, end-to-end holds its last command. Mean |κ − κ_human| over the moving frames of {}, 1/m:\n",
            test.name
        )?;
        writeln!(md, "| delay | DeepGoal (kept intention) | DeepGoal (held command) | end-to-end (held) |")?;
        writeln!(md, "|---|---:|---:|---:|")?;
        let mut curves = Vec::new();
        for delay in [0usize, 3, 7] {
            let mut frames = evaluate_delay(&test.drive, delay, &planner7, |t| {
                Ok(masks.get(t).cloned().unwrap_or_else(|| GrayImage::new(camera.width(), camera.height())))
            })?;
            frames.truncate(section.len());
            let e2e_held: Vec<Option<f64>> =
                frames.iter().map(|f| e2e_curvatures.first().and_then(|c| c[f.frame - f.age_frames])).collect();
            let judged: Vec<usize> = (0..frames.len())
                .filter(|&i| frames[i].speed_mps.is_some_and(|v| v >= 0.5) && frames[i].human_curvature_per_m.is_some())
                .collect();
            let mean = |pick: &dyn Fn(usize) -> Option<f64>| {
                let errs: Vec<f64> =
                    judged.iter().filter_map(|&i| Some((pick(i)? - frames[i].human_curvature_per_m?).abs())).collect();
                errs.iter().sum::<f64>() / errs.len().max(1) as f64
            };
            writeln!(
                md,
                "| {delay} frames ({:.1} s) | {:.4} | {:.4} | {} |",
                delay as f64 * 0.3,
                mean(&|i| Some(frames[i].command.curvature_per_m)),
                mean(&|i| Some(frames[i].held.curvature_per_m)),
                if e2e.is_some() { format!("{:.4}", mean(&|i| e2e_held[i])) } else { "–".into() }
            )?;
            curves.push((delay, frames, e2e_held));
        }
        let figure = save_figure(&args.out, "time_delay", (1400, 900), |root| {
            let rows = root.split_evenly((3, 1));
            for (area, (delay, frames, e2e_held)) in rows.iter().zip(&curves) {
                let n = frames.len() as f64;
                let mut chart = ChartBuilder::on(area)
                    .caption(format!("vision delay {delay} frames ({:.1} s)", *delay as f64 * 0.3), ("sans-serif", 18))
                    .margin(8)
                    .x_label_area_size(28)
                    .y_label_area_size(50)
                    .build_cartesian_2d(0.0..n, -0.22..0.22)
                    .map_err(plot_err)?;
                chart.configure_mesh().x_desc("frame").y_desc("κ 1/m").draw().map_err(plot_err)?;
                let line = |pick: &dyn Fn(usize) -> Option<f64>| -> Vec<(f64, f64)> {
                    (0..frames.len()).filter_map(|i| pick(i).map(|k| (i as f64, k))).collect()
                };
                chart
                    .draw_series(LineSeries::new(line(&|i| frames[i].human_curvature_per_m), BLACK.stroke_width(2)))
                    .map_err(plot_err)?
                    .label("demonstrated")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
                chart
                    .draw_series(LineSeries::new(
                        line(&|i| Some(frames[i].command.curvature_per_m)),
                        BLUE.stroke_width(2),
                    ))
                    .map_err(plot_err)?
                    .label("DeepGoal, kept intention")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
                chart
                    .draw_series(LineSeries::new(line(&|i| e2e_held[i]), MAGENTA.stroke_width(1)))
                    .map_err(plot_err)?
                    .label("end-to-end, held")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], MAGENTA.stroke_width(1)));
                legend(&mut chart, SeriesLabelPosition::UpperRight)?;
            }
            Ok(())
        })?;
        writeln!(md, "\n![Curvature along the drive under delay]({figure}) ([SVG](time_delay.svg))\n")?;
    }
    bar.inc(1);

    // Multi-modality at junctions.
    bar.set_message("junctions");
    if let Some(map) = &map {
        writeln!(
            md,
            "## Multi-modality at junctions\n\nAt every junction 8–20 m ahead with two or more branches on the road, each branch's fake route is shown in turn; the model follows it when that branch's exclusive region is the one its prediction covers most (`../shared/notes/feasibility.md`). pix2pix sees no route: its share is the chance baseline. Dropout on.\n"
        )?;
        writeln!(
            md,
            "| model | branch-following % | chance % | trials | junction frames | followed by branch shown |"
        )?;
        writeln!(md, "|---|---:|---:|---:|---:|---|")?;
        let fake = FakeRouteConfig { min_ahead_m: 8.0, max_ahead_m: 20.0, ..Default::default() };
        let found: Vec<_> = tests.iter().map(|t| find_junctions(&t.drive, &t.alignment, map, &fake, 2)).collect();
        // The demonstration's own labels for the branch each drive took: what a network that
        // learned its labels exactly would score.
        let demonstrated: Vec<_> = found.iter().flat_map(|junctions| demonstration_trials(junctions)).collect();
        let (share, chance) = summary(&demonstrated);
        writeln!(
            md,
            "| the demonstration's labels (ceiling) | {:.1} | {:.1} | {} | {} | {} |",
            100.0 * share,
            100.0 * chance,
            demonstrated.len(),
            demonstrated.len(),
            shown_summary(&demonstrated)
        )?;
        for generator in &generators {
            let mut trials = Vec::new();
            for (test, junctions) in tests.iter().zip(&found) {
                trials.extend(branch_trials(generator, &test.drive, &test.alignment, &roads, junctions, true, None)?);
            }
            let (share, chance) = summary(&trials);
            let frames: usize = found.iter().map(Vec::len).sum();
            writeln!(
                md,
                "| {} | {:.1} | {:.1} | {} | {frames} | {} |",
                paper_name(generator.kind()),
                100.0 * share,
                100.0 * chance,
                trials.len(),
                shown_summary(&trials)
            )?;
        }
        // Fake routes the road does not allow: how much of the prediction stays on the road.
        let world = deepgoal_core::sim::world::World::build(map, &deepgoal_core::sim::world::WorldConfig::default(), 7);
        let junction_set = deepgoal_core::route::fake::JunctionSet::new(map);
        writeln!(
            md,
            "\nFake routes the road does not allow (a straight line where no road goes): share of the predicted region (its ground points, flat-ground back-projection) that lies on the carriageway.\n"
        )?;
        writeln!(md, "| model | on-road share % | trials |")?;
        writeln!(md, "|---|---:|---:|")?;
        for generator in generators.iter().filter(|g| g.kind() != ModelKind::Pix2pix) {
            let mut shares = Vec::new();
            for test in &tests {
                let config = generator.config().clone();
                let route_config = LocalRouteConfig::default();
                let trials: Vec<(usize, Vec<Point2<f64>>)> = (0..test.drive.len())
                    .step_by(2)
                    .filter_map(|t| {
                        let choice =
                            deepgoal_core::route::fake::junction_choice(map, &junction_set, &test.pose(t), &fake)?;
                        let behind = route_window(
                            &test.alignment.route_m,
                            test.alignment.frame_route_index[t],
                            route_config.route_behind_m,
                            0.0,
                        );
                        let off: Vec<_> = choice
                            .routes
                            .into_iter()
                            .filter(|r| !r.on_road)
                            .map(|r| {
                                let mut points = behind.to_vec();
                                points.extend(r.points_m.iter().skip(1).copied());
                                (t, points)
                            })
                            .collect();
                        Some(off)
                    })
                    .flatten()
                    .collect();
                let cam = test.drive.camera().clone();
                let found: Vec<Option<f64>> = trials
                    .par_iter()
                    .map(|(t, points)| -> anyhow::Result<Option<f64>> {
                        let inputs = (t.saturating_sub(generator.window() - 1)..=*t)
                            .map(|f| -> anyhow::Result<Tensor> {
                                let route = render_local_route(
                                    &roads,
                                    points,
                                    &test.pose(f),
                                    &RouteOffset::default(),
                                    &route_config,
                                )?;
                                Ok(concat(&test.cameras[f], &image_planes(&route, &config)))
                            })
                            .collect::<anyhow::Result<Vec<_>>>()?;
                        let mut rng = ChaCha8Rng::seed_from_u64(args.seed ^ (*t as u64).wrapping_mul(0x9e37_79b9));
                        let mask =
                            intention_mask(&generator.predict(&inputs, Some(&mut rng)), cam.width(), cam.height());
                        let pose = test.pose(*t);
                        let (mut on, mut all) = (0usize, 0usize);
                        for (u, v, p) in mask.enumerate_pixels() {
                            if p.0[0] == 0 {
                                continue;
                            }
                            let Some(g) = cam.back_project_ground(f64::from(u) + 0.5, f64::from(v) + 0.5) else {
                                continue;
                            };
                            all += 1;
                            let surface = world.surface_at(pose.transform_point(Point2::new(g.x, g.y)));
                            on += usize::from(matches!(
                                surface,
                                deepgoal_core::sim::world::Surface::Asphalt
                                    | deepgoal_core::sim::world::Surface::Marking
                            ));
                        }
                        Ok((all > 0).then(|| on as f64 / all as f64))
                    })
                    .collect::<anyhow::Result<_>>()?;
                shares.extend(found.into_iter().flatten());
            }
            let mean = shares.iter().sum::<f64>() / shares.len().max(1) as f64;
            writeln!(md, "| {} | {:.1} | {} |", paper_name(generator.kind()), 100.0 * mean, shares.len())?;
        }
        writeln!(md)?;
    }
    bar.inc(1);

    // Sample panels: turning and straight frames, and the frame with the most traffic in view
    // (obstacle pixels in the label), cgan_lstm beside pix2pix.
    bar.set_message("sample panels");
    let test = &tests[0];
    let route_of = |t: usize| test.route_image(&roads, t, &RouteOffset::default());
    let pick = |class: FrameClass| test.classes.iter().enumerate().filter(|(_, c)| **c == class).map(|(i, _)| i).nth(5);
    let busiest = (0..test.frames.len()).max_by_key(|&i| test.obstacle_pixels[i]);
    writeln!(
        md,
        "## Sample panels\n\nPrediction green, demonstration red, both blue, the prediction's spline-fitted boundaries yellow, the route inset top-left (dropout on).\n"
    )?;
    for (title, i) in [
        ("turning", pick(FrameClass::Turning)),
        ("straight", pick(FrameClass::Straight)),
        ("most obstacles in view", busiest),
    ] {
        let Some(i) = i else { continue };
        let t = test.frames[i];
        let camera_image = test.drive.frame_image(t)?;
        let route = route_of(t)?;
        let mut row = Vec::new();
        for (kind, predictions) in &fresh {
            if matches!(kind, ModelKind::Lstm | ModelKind::Pix2pix) || fresh.len() == 1 {
                row.push((kind, sample_panel(&camera_image, &predictions[0].masks[i], &test.labels[i], &route)));
            }
        }
        if row.is_empty() {
            continue;
        }
        let (w, h) = camera_image.dimensions();
        let mut sheet = RgbImage::new(w * row.len() as u32, h);
        for (k, (_, panel)) in row.iter().enumerate() {
            image::imageops::replace(&mut sheet, panel, i64::from(w) * k as i64, 0);
        }
        let name = format!("sample_{t:06}.png");
        let mut png = Vec::new();
        image::DynamicImage::ImageRgb8(sheet).write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)?;
        write_atomic(&args.out.join(&name), &png).with_context(|| format!("writing {name}"))?;
        let models: Vec<&str> = row.iter().map(|(k, _)| paper_name(**k)).collect();
        writeln!(md, "{title}, frame {t} ({}):\n\n![{title}]({name})\n", models.join(" | "))?;
    }
    bar.inc(1);
    bar.finish_and_clear();
    writeln!(md, "---\nMade in {:.0} s.", started.elapsed().as_secs_f64())?;
    let report = args.out.join("report.md");
    write_atomic(&report, md.as_bytes()).with_context(|| format!("writing {}", report.display()))?;
    println!("wrote {} ({:.0} s)", report.display(), started.elapsed().as_secs_f64());
    Ok(())
}
