//! The paper's experiments on held-out drives as typed results, one per section: Table I
//! (intention metrics per model, dropout on and off), Table II (per localization-error level),
//! motion accuracy against resolution (DeepGoal against end-to-end), the error-rate density
//! along each drive, the time-delay comparison, multi-modality at junctions and sample
//! panels. [`evaluate`] computes them; [`markdown`] writes the report text, and whoever draws
//! the figures reads the same [`Report`].
//!
//! Takes loaded networks and drives ([`EvalDrive`]), gives a [`Report`].

pub mod markdown;
pub mod worlds;

use std::collections::BTreeSet;
use std::path::Path;
use std::sync::Arc;

use image::{GrayImage, RgbImage};
use nalgebra::Point2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::EvalError;
use super::branches::{BranchTrial, branch_trials, demonstration_trials, shown_summary, summary};
use super::intention::{IntentionScores, score};
use super::motion::{MotionTrial, RESOLUTIONS, accuracy, local_error_rate};
use crate::dataset::{DatasetConfig, FrameClass, classify_frames};
use crate::drive::Drive;
use crate::geometry::Pose2;
use crate::label::branch::find_junctions;
use crate::label::overlay::sample_panel;
use crate::label::{Class, LabelConfig, label_frame};
use crate::map::RoadMap;
use crate::motion::delay::{DelayedFrame, evaluate_delay};
use crate::motion::{CurveSet, MotionConfig, MotionPlanner, Resolution, ScoreMap, human_curvature, speed_mps};
use crate::net::generator::Encoded;
use crate::net::input::{image_planes, intention_mask};
use crate::net::ops::Tensor;
use crate::net::stream::StreamingE2e;
use crate::net::{E2eNet, Generator, ModelKind, NetConfig};
use crate::parallel::try_map;
use crate::pipeline::RouteChoice;
use crate::pipeline::frame::{self, Viewpoint};
use crate::progress::Progress;
use crate::route::align::{DriveAlignment, Source, Window, align_drive};
use crate::route::fake::{FakeRouteConfig, JunctionSet};
use crate::route::local::{LocalRouteConfig, OffsetLevel, RoadLayer, RouteOffset};

/// Length of the route section of the time-delay comparison, frames.
pub const DELAY_SECTION_FRAMES: usize = 300;

/// The vision delays of the time-delay comparison, frames.
pub const DELAYS: [usize; 3] = [0, 3, 7];

/// Radius of the error-rate density, metres.
pub const DENSITY_RADIUS_M: f64 = 15.0;

/// The resolution the error-rate density is judged at.
pub const DENSITY_RESOLUTION: usize = 7;

/// The names the paper gives the models.
pub fn paper_name(kind: ModelKind) -> &'static str {
    match kind {
        ModelKind::Basic => "cgan_basic",
        ModelKind::Lstm => "cgan_lstm",
        ModelKind::Pix2pix => "pix2pix",
        ModelKind::E2e => "end-to-end",
    }
}

/// One test drive with what every section needs of it.
pub struct EvalDrive {
    /// How the report names it.
    pub name: String,
    /// The drive.
    pub drive: Arc<Drive>,
    /// Its alignment to its route (DTW of the poses).
    pub alignment: DriveAlignment,
    /// The evaluated frames.
    pub frames: Vec<usize>,
    /// Demonstrated intention per evaluated frame (camera size, 0/255).
    pub labels: Vec<GrayImage>,
    /// Obstacle pixels of each label (a proxy for traffic in view, for the sample panels).
    pub obstacle_pixels: Vec<usize>,
    /// Straight or turning per evaluated frame.
    pub classes: Vec<FrameClass>,
    /// Camera planes of every frame at the network input size.
    pub cameras: Vec<Tensor>,
}

/// Per-frame intention predictions of one model under one condition.
pub struct Predictions {
    /// Mask per evaluated frame.
    pub masks: Vec<GrayImage>,
    /// Scores against the labels per evaluated frame.
    pub scores: Vec<IntentionScores>,
}

/// The dropout generator of frame `f` under `seed` (`salt` tells the encoder's from the
/// decoder's): each frame has its own sample, whatever order frames run in.
fn frame_rng(seed: u64, salt: u64, f: usize) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed ^ salt ^ (f as u64).wrapping_mul(0x9e37_79b9))
}

impl EvalDrive {
    /// Aligns `drive`, labels every `every`-th frame and decodes every frame at `config`'s size.
    pub fn load(name: String, drive: Drive, every: usize, config: &NetConfig) -> Result<Self, EvalError> {
        let alignment = align_drive(&drive, Source::Poses, Window::Full, 1.0)
            .map_err(|source| EvalError::Align { drive: name.clone(), source })?;
        let frames: Vec<usize> = (0..drive.len()).step_by(every.max(1)).collect();
        let labelled = try_map(&frames, |&t| -> Result<_, EvalError> {
            let label = label_frame(&drive, t, &LabelConfig::default())?.map;
            Ok((label.mask(Class::Intention), label.count(Class::Obstacle)))
        })?;
        let (labels, obstacle_pixels) = labelled.into_iter().unzip();
        let all: Vec<usize> = (0..drive.len()).collect();
        let cameras = try_map(&all, |&f| -> Result<_, EvalError> { Ok(image_planes(&drive.frame_image(f)?, config)) })?;
        let all_classes = classify_frames(drive.poses(), &DatasetConfig::default());
        let classes = frames.iter().map(|&t| all_classes[t]).collect();
        Ok(Self { name, drive: Arc::new(drive), alignment, frames, labels, obstacle_pixels, classes, cameras })
    }

    /// The planar pose of frame `t`.
    pub fn pose(&self, t: usize) -> Pose2 {
        self.drive.poses()[t].pose.to_pose2()
    }

    /// The route image of frame `f` (the recorded route, displaced by `offset`), as the
    /// pipeline draws it.
    pub fn route_image(&self, roads: &RoadLayer, f: usize, offset: &RouteOffset) -> Result<RgbImage, EvalError> {
        let at = Viewpoint::Drive { drive: &self.drive, alignment: &self.alignment, frame: f };
        Ok(frame::route_image(roads, &RouteChoice::Offset(*offset), &at, &LocalRouteConfig::default())?)
    }

    /// The generator's masks at every evaluated frame, the recorded route displaced by
    /// `offset(f)` in frame f, with dropout seeded by `dropout` or without, scored.
    pub fn predict(
        &self,
        generator: &Generator,
        roads: &RoadLayer,
        offset: &(dyn Fn(usize) -> RouteOffset + Sync),
        dropout: Option<u64>,
    ) -> Result<Predictions, EvalError> {
        let masks = self.masks_at(&self.frames, generator, roads, offset, dropout)?;
        let scores = masks.iter().zip(&self.labels).map(|(m, l)| score(m, l)).collect();
        Ok(Predictions { masks, scores })
    }

    /// The generator's masks at `frames` (ascending), as [`EvalDrive::predict`] makes them.
    /// Each frame is encoded once (its own dropout sample, seeded by the frame) and the
    /// encodings are shared by the windows that hold it, as when streaming; frames go in
    /// chunks so memory stays bounded.
    pub fn masks_at(
        &self,
        frames: &[usize],
        generator: &Generator,
        roads: &RoadLayer,
        offset: &(dyn Fn(usize) -> RouteOffset + Sync),
        dropout: Option<u64>,
    ) -> Result<Vec<GrayImage>, EvalError> {
        let config = generator.config();
        let kind = generator.kind();
        let k = generator.window();
        let (w, h) = (self.drive.camera().width(), self.drive.camera().height());
        let mut masks = Vec::with_capacity(frames.len());
        for chunk in frames.chunks(128) {
            let (Some(&start), Some(&last)) = (chunk.first(), chunk.last()) else { continue };
            let first = start.saturating_sub(k - 1);
            let needed: BTreeSet<usize> = chunk.iter().flat_map(|&t| t.saturating_sub(k - 1)..=t).collect();
            let span: Vec<usize> = (first..=last).collect();
            let encoded: Vec<Option<Encoded>> = try_map(&span, |&f| -> Result<_, EvalError> {
                if !needed.contains(&f) {
                    return Ok(None);
                }
                // pix2pix reads no route: it is not drawn.
                let route = match kind {
                    ModelKind::Pix2pix => RgbImage::new(0, 0),
                    _ => self.route_image(roads, f, &offset(f))?,
                };
                let input = frame::generator_input(kind, config, &self.cameras[f].data, &route);
                let mut r = dropout.map(|seed| frame_rng(seed, 0x5eed_e7c0, f));
                Ok(Some(generator.encode(&input, r.as_mut())))
            })?;
            let chunk_masks = try_map(chunk, |&t| -> Result<_, EvalError> {
                let window: Vec<&Encoded> = (t.saturating_sub(k - 1)..=t)
                    .map(|f| encoded[f - first].as_ref())
                    .collect::<Option<_>>()
                    .ok_or_else(|| EvalError::Input(format!("frame {t}'s window was not encoded")))?;
                let bottleneck = generator.temporal_bottleneck(&window);
                let mut r = dropout.map(|seed| frame_rng(seed, 0xdec0_de00, t));
                let newest = window.last().ok_or_else(|| EvalError::Input("an empty window".into()))?;
                let probability = generator.decode(newest, &bottleneck, r.as_mut());
                Ok(intention_mask(&probability, w, h))
            })?;
            masks.extend(chunk_masks);
        }
        Ok(masks)
    }

    /// The e2e curvature of every frame (streaming along the drive, recorded route).
    pub fn e2e_curvatures(&self, net: &E2eNet, roads: &RoadLayer) -> Result<Vec<Option<f64>>, EvalError> {
        let config = net.config().clone();
        let mut stream = StreamingE2e::new(net.clone());
        (0..self.drive.len())
            .map(|t| -> Result<Option<f64>, EvalError> {
                let command = stream.predict(t, |f| -> Result<_, EvalError> {
                    let route = self.route_image(roads, f, &RouteOffset::default())?;
                    Ok((self.cameras[f].clone(), image_planes(&route, &config)))
                })?;
                Ok(command.curvature_per_m().map(f64::from))
            })
            .collect()
    }
}

/// Mean IoU, cover_rate and Δyaw over the scores of frames of `class` (all when `None`), and
/// how many frames that is.
pub fn mean_scores(
    scores: &[IntentionScores],
    classes: &[FrameClass],
    class: Option<FrameClass>,
) -> (f64, f64, f64, usize) {
    let picked: Vec<IntentionScores> =
        scores.iter().zip(classes).filter(|(_, c)| class.is_none_or(|k| **c == k)).map(|(s, _)| *s).collect();
    let (iou, cover, dyaw) = super::intention::mean(&picked);
    (iou, cover, dyaw, picked.len())
}

/// A row of Table I.
#[derive(Debug, Clone, PartialEq)]
pub struct IntentionRow {
    /// The model.
    pub model: ModelKind,
    /// Inference dropout on (the paper's setting).
    pub dropout: bool,
    /// Mean IoU, share.
    pub iou: f64,
    /// Mean cover_rate, share.
    pub cover: f64,
    /// Mean Δyaw, degrees.
    pub dyaw_deg: f64,
    /// Mean IoU of the straight frames.
    pub iou_straight: f64,
    /// Mean IoU of the turning frames.
    pub iou_turning: f64,
    /// Frames scored.
    pub frames: usize,
}

impl IntentionRow {
    /// The row of `model` over `scores` and their frames' `classes`.
    pub fn of(model: ModelKind, dropout: bool, scores: &[IntentionScores], classes: &[FrameClass]) -> Self {
        let (iou, cover, dyaw_deg, frames) = mean_scores(scores, classes, None);
        let (iou_straight, ..) = mean_scores(scores, classes, Some(FrameClass::Straight));
        let (iou_turning, ..) = mean_scores(scores, classes, Some(FrameClass::Turning));
        Self { model, dropout, iou, cover, dyaw_deg, iou_straight, iou_turning, frames }
    }
}

/// A row of Table II.
#[derive(Debug, Clone, PartialEq)]
pub struct LevelRow {
    /// The model.
    pub model: ModelKind,
    /// Inference dropout on.
    pub dropout: bool,
    /// The localization-error level of the route image.
    pub level: OffsetLevel,
    /// Mean IoU, share.
    pub iou: f64,
    /// Mean cover_rate, share.
    pub cover: f64,
    /// Mean Δyaw, degrees.
    pub dyaw_deg: f64,
}

/// Motion accuracy against resolution: DeepGoal's trials (dropout on and off) and end-to-end's.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MotionSection {
    /// The model whose masks DeepGoal plans on (the best route-conditioned one given).
    pub deepgoal: Option<ModelKind>,
    /// DeepGoal's trials, dropout on.
    pub deepgoal_trials: Vec<MotionTrial>,
    /// DeepGoal's trials, dropout off.
    pub deepgoal_off_trials: Vec<MotionTrial>,
    /// End-to-end's trials.
    pub e2e_trials: Vec<MotionTrial>,
    /// The demonstrated command's lookahead, metres.
    pub human_lookahead_m: f64,
}

impl MotionSection {
    /// Accuracy of DeepGoal (dropout on), end-to-end and DeepGoal (dropout off) at resolution
    /// slot `k` and tolerance `dg`, over the frames of `class` (all when `None`).
    pub fn accuracies(&self, class: Option<FrameClass>, k: usize, dg: usize) -> [Option<f64>; 3] {
        [&self.deepgoal_trials, &self.e2e_trials, &self.deepgoal_off_trials].map(|t| accuracy(t, class, k, dg))
    }
}

/// The error-rate density along one drive.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorDensity {
    /// Which drive (index in the evaluation's list).
    pub drive: usize,
    /// Position of each judged frame, map frame.
    pub positions: Vec<Point2<f64>>,
    /// The error share of the frames within [`DENSITY_RADIUS_M`] of each.
    pub rates: Vec<f64>,
}

/// The error-rate density of each drive with trials: every trial at its own drive's pose
/// (`position(drive, frame)`), judged at resolution slot `k`, tolerance 0.
pub fn error_densities(
    trials: &[MotionTrial],
    drives: usize,
    k: usize,
    position: impl Fn(usize, usize) -> Point2<f64>,
) -> Vec<ErrorDensity> {
    (0..drives)
        .filter_map(|drive| {
            let mine: Vec<&MotionTrial> = trials.iter().filter(|t| t.drive == drive).collect();
            if mine.is_empty() {
                return None;
            }
            let positions: Vec<Point2<f64>> = mine.iter().map(|t| position(drive, t.frame)).collect();
            let errors: Vec<bool> = mine.iter().map(|t| !t.hit(k, 0)).collect();
            let rates = local_error_rate(&positions, &errors, DENSITY_RADIUS_M);
            Some(ErrorDensity { drive, positions, rates })
        })
        .collect()
}

/// One vision delay of the time-delay comparison.
#[derive(Debug, Clone, PartialEq)]
pub struct DelayRun {
    /// Frames between deliveries minus one.
    pub delay_frames: usize,
    /// The frames of the section, DeepGoal's kept and held commands.
    pub frames: Vec<DelayedFrame>,
    /// End-to-end's command of the frame vision last delivered, held; per frame.
    pub e2e_held: Vec<Option<f64>>,
}

impl DelayRun {
    /// Mean |κ − κ_human| over the moving frames (v ≥ 0.5 m/s) for the curvature `pick(i)` of
    /// frame i, 1/m: DeepGoal's kept intention, its held command, end-to-end held.
    pub fn mean_error(&self, pick: &dyn Fn(usize) -> Option<f64>) -> f64 {
        let judged = (0..self.frames.len()).filter(|&i| {
            self.frames[i].speed_mps.is_some_and(|v| v >= 0.5) && self.frames[i].human_curvature_per_m.is_some()
        });
        let errs: Vec<f64> =
            judged.filter_map(|i| Some((pick(i)? - self.frames[i].human_curvature_per_m?).abs())).collect();
        errs.iter().sum::<f64>() / errs.len().max(1) as f64
    }

    /// The mean errors of DeepGoal (kept intention), DeepGoal (held command) and end-to-end.
    pub fn errors(&self) -> (f64, f64, f64) {
        (
            self.mean_error(&|i| Some(self.frames[i].command.curvature_per_m)),
            self.mean_error(&|i| Some(self.frames[i].held.curvature_per_m)),
            self.mean_error(&|i| self.e2e_held[i]),
        )
    }
}

/// The time-delay comparison on the first drive.
#[derive(Debug, Clone, PartialEq)]
pub struct DelaySection {
    /// Which drive.
    pub drive: usize,
    /// Its frame period, seconds (a delay of d frames is d times this).
    pub frame_period_s: f64,
    /// Whether end-to-end ran.
    pub e2e: bool,
    /// One run per delay of [`DELAYS`].
    pub runs: Vec<DelayRun>,
}

/// One model's row of the junction table.
#[derive(Debug, Clone, PartialEq)]
pub struct JunctionRow {
    /// The model; `None` for the demonstration's own labels (the ceiling).
    pub model: Option<ModelKind>,
    /// The trials.
    pub trials: Vec<BranchTrial>,
    /// Junction frames judged.
    pub frames: usize,
}

impl JunctionRow {
    /// Branch-following share and chance.
    pub fn summary(&self) -> (f64, f64) {
        summary(&self.trials)
    }

    /// Followed / trials by the branch shown, in words.
    pub fn shown(&self) -> String {
        shown_summary(&self.trials)
    }
}

/// Multi-modality at junctions.
#[derive(Debug, Clone, PartialEq)]
pub struct JunctionSection {
    /// The demonstration's labels first, then one row per generator.
    pub rows: Vec<JunctionRow>,
    /// Per route-conditioned generator: the mean share of the predicted region on the
    /// carriageway under fake routes the road does not allow, and how many trials.
    pub on_road: Vec<(ModelKind, f64, usize)>,
}

/// A sample panel: a frame's panels side by side, one per model shown.
pub struct SamplePanel {
    /// What the frame is (turning, straight, most obstacles in view).
    pub title: &'static str,
    /// The frame.
    pub frame: usize,
    /// The models, left to right.
    pub models: Vec<ModelKind>,
    /// The panels side by side.
    pub image: RgbImage,
}

impl SamplePanel {
    /// Its file name in the report folder.
    pub fn file_name(&self) -> String {
        format!("sample_{:06}.png", self.frame)
    }
}

/// Every section's results.
pub struct Report {
    /// The drives' names.
    pub drives: Vec<String>,
    /// Frames evaluated over all drives.
    pub frames: usize,
    /// The models: kind and where their weights came from.
    pub models: Vec<(ModelKind, String)>,
    /// Seed of the offsets and of inference dropout.
    pub seed: u64,
    /// Table I.
    pub intention: Vec<IntentionRow>,
    /// Table II.
    pub levels: Vec<LevelRow>,
    /// Motion accuracy.
    pub motion: MotionSection,
    /// Error-rate density per drive with DeepGoal trials.
    pub densities: Vec<ErrorDensity>,
    /// The time-delay comparison (with a route-conditioned generator).
    pub delay: Option<DelaySection>,
    /// Multi-modality at junctions (with a map).
    pub junctions: Option<JunctionSection>,
    /// Sample panels of the first drive.
    pub samples: Vec<SamplePanel>,
}

impl Report {
    /// Writes the sample panels into `dir`.
    pub fn write_panels(&self, dir: &Path) -> Result<(), EvalError> {
        for panel in &self.samples {
            super::write_png(&dir.join(panel.file_name()), &panel.image)?;
        }
        Ok(())
    }
}

/// The networks a report evaluates: generators (at most one of each kind, in kind order) and
/// the end-to-end baseline, each with where its weights came from.
pub struct ReportModels {
    /// The generators.
    pub generators: Vec<(Generator, String)>,
    /// The end-to-end baseline.
    pub e2e: Option<(E2eNet, String)>,
}

impl ReportModels {
    /// The input configuration the drives are decoded at.
    pub fn config(&self) -> Result<NetConfig, EvalError> {
        self.generators
            .first()
            .map(|(g, _)| g.config().clone())
            .or_else(|| self.e2e.as_ref().map(|(n, _)| n.config().clone()))
            .ok_or_else(|| EvalError::Input("no models to evaluate".into()))
    }
}

/// The predictions of every generator, dropout on and off, per drive (Table I's runs, reused).
struct Runs {
    on: Vec<(ModelKind, Vec<Predictions>)>,
    off: Vec<(ModelKind, Vec<Predictions>)>,
}

impl Runs {
    fn of(&self, kind: ModelKind, dropout: bool) -> Option<&[Predictions]> {
        let runs = if dropout { &self.on } else { &self.off };
        runs.iter().find(|(g, _)| *g == kind).map(|(_, p)| p.as_slice())
    }
}

/// Runs every section of the report on `tests` with `models`; `map` adds the junction section
/// (and, through `roads`, the map's roads under the route images).
pub fn evaluate(
    tests: &[EvalDrive],
    models: &ReportModels,
    map: Option<&RoadMap>,
    roads: &RoadLayer,
    seed: u64,
    progress: &dyn Progress,
) -> Result<Report, EvalError> {
    let Some(first) = tests.first() else { return Err(EvalError::Input("no drives to evaluate".into())) };
    let generators: Vec<&Generator> = models.generators.iter().map(|(g, _)| g).collect();
    let mut all_models: Vec<(ModelKind, String)> =
        models.generators.iter().map(|(g, source)| (g.kind(), source.clone())).collect();
    all_models.extend(models.e2e.iter().map(|(_, source)| (ModelKind::E2e, source.clone())));

    let step = |what: &str| progress.begin(what, 1);
    let done = || {
        progress.advance(1);
        progress.end();
    };
    step("Table I");
    let (intention, runs) = table_one(tests, &generators, roads, seed)?;
    done();
    step("Table II");
    let levels = table_two(tests, &generators, &runs, roads, seed)?;
    done();
    step("motion");
    let (motion, e2e_curvatures) = motion_section(tests, &runs, models.e2e.as_ref().map(|(n, _)| n), roads)?;
    let k7 = RESOLUTIONS.iter().position(|&n| n == DENSITY_RESOLUTION).unwrap_or(0);
    let densities = error_densities(&motion.deepgoal_trials, tests.len(), k7, |d, t| tests[d].pose(t).position());
    done();
    step("time delay");
    let delay = match motion.deepgoal.and_then(|kind| Some((kind, generators.iter().find(|g| g.kind() == kind)?))) {
        Some((kind, generator)) => {
            Some(delay_section(first, generator, runs.of(kind, true), e2e_curvatures.first(), roads, seed)?)
        }
        None => None,
    };
    done();
    step("junctions");
    let junctions = match map {
        Some(map) => Some(junction_section(tests, &generators, map, roads, seed)?),
        None => None,
    };
    done();
    step("sample panels");
    let samples = sample_panels(first, &runs, roads)?;
    done();
    Ok(Report {
        drives: tests.iter().map(|t| t.name.clone()).collect(),
        frames: tests.iter().map(|t| t.frames.len()).sum(),
        models: all_models,
        seed,
        intention,
        levels,
        motion,
        densities,
        delay,
        junctions,
        samples,
    })
}

/// Table I: intention metrics per model, dropout on (seeded by `seed`) and off, recorded route.
fn table_one(
    tests: &[EvalDrive],
    generators: &[&Generator],
    roads: &RoadLayer,
    seed: u64,
) -> Result<(Vec<IntentionRow>, Runs), EvalError> {
    let none = |_t: usize| RouteOffset::default();
    let mut rows = Vec::new();
    let mut runs = Runs { on: Vec::new(), off: Vec::new() };
    for generator in generators {
        for dropout in [Some(seed), None] {
            let mut all_scores = Vec::new();
            let mut all_classes = Vec::new();
            let mut per_drive = Vec::new();
            for test in tests {
                let p = test.predict(generator, roads, &none, dropout)?;
                all_scores.extend(p.scores.iter().copied());
                all_classes.extend(test.classes.iter().copied());
                per_drive.push(p);
            }
            rows.push(IntentionRow::of(generator.kind(), dropout.is_some(), &all_scores, &all_classes));
            let into = if dropout.is_some() { &mut runs.on } else { &mut runs.off };
            into.push((generator.kind(), per_drive));
        }
    }
    Ok((rows, runs))
}

/// Table II: the route image displaced by a random offset of each level per frame.
fn table_two(
    tests: &[EvalDrive],
    generators: &[&Generator],
    runs: &Runs,
    roads: &RoadLayer,
    seed: u64,
) -> Result<Vec<LevelRow>, EvalError> {
    let mut rows = Vec::new();
    for (generator, dropout) in
        generators.iter().filter(|g| g.kind() != ModelKind::Pix2pix).flat_map(|g| [(g, Some(seed)), (g, None)])
    {
        for level in OffsetLevel::ALL {
            let mut scores = Vec::new();
            let mut classes = Vec::new();
            if level == OffsetLevel::None {
                // The same run as Table I's.
                let kept = runs
                    .of(generator.kind(), dropout.is_some())
                    .ok_or_else(|| EvalError::Input(format!("{} has no Table I run", generator.kind())))?;
                for (test, p) in tests.iter().zip(kept) {
                    scores.extend(p.scores.iter().copied());
                    classes.extend(test.classes.iter().copied());
                }
            } else {
                for (k, test) in tests.iter().enumerate() {
                    let offset = move |t: usize| {
                        let mut rng =
                            ChaCha8Rng::seed_from_u64(seed ^ ((k as u64) << 40) ^ (t as u64).wrapping_mul(0x9e37_79b9));
                        level.sample(&mut rng, 3f64.to_radians())
                    };
                    let p = test.predict(generator, roads, &offset, dropout)?;
                    scores.extend(p.scores);
                    classes.extend(test.classes.iter().copied());
                }
            }
            let (iou, cover, dyaw_deg, _) = mean_scores(&scores, &classes, None);
            rows.push(LevelRow { model: generator.kind(), dropout: dropout.is_some(), level, iou, cover, dyaw_deg });
        }
    }
    Ok(rows)
}

/// End-to-end's curvature per frame of each drive (`None` where it has none).
type E2eCurvatures = Vec<Vec<Option<f64>>>;

/// Motion accuracy: DeepGoal (the lstm's masks, else basic's) against end-to-end; also every
/// drive's end-to-end curvatures (for the time delay).
fn motion_section(
    tests: &[EvalDrive],
    runs: &Runs,
    e2e: Option<&E2eNet>,
    roads: &RoadLayer,
) -> Result<(MotionSection, E2eCurvatures), EvalError> {
    let motion = MotionConfig::default();
    let Some(first) = tests.first() else { return Ok((MotionSection::default(), Vec::new())) };
    let planner = MotionPlanner::new(first.drive.camera(), motion.clone())?;
    let base = Resolution::of(&motion)?;
    let resolutions: Vec<Resolution> = RESOLUTIONS.iter().map(|&n| base.with_n(n)).collect::<Result<_, _>>()?;
    let curve_sets: Vec<CurveSet> =
        resolutions.iter().map(|r| CurveSet::new(planner.spec(), *r, &motion)).collect::<Result<_, _>>()?;
    let deepgoal = [ModelKind::Lstm, ModelKind::Basic].into_iter().find(|k| runs.of(*k, true).is_some());
    let mut section = MotionSection { deepgoal, human_lookahead_m: motion.human_lookahead_m, ..Default::default() };
    let mut e2e_curvatures = Vec::new();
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
        if let Some(kind) = deepgoal {
            for dropout in [true, false] {
                let Some(masks) = runs.of(kind, dropout).and_then(|p| p.get(k)).map(|p| &p.masks) else { continue };
                let trials = try_map(&judged, |&(i, t, human)| -> Result<MotionTrial, EvalError> {
                    let points =
                        test.drive.laser_scan(t)?.map(|s| s.points_vehicle(test.drive.laser())).unwrap_or_default();
                    let (intention, obstacles) = planner.cells(&masks[i], &points)?;
                    let map = ScoreMap::new(&intention, &obstacles, &motion)?;
                    Ok(MotionTrial::from_score_map(k, t, test.classes[i], &map, &curve_sets, human)?)
                })?;
                let out = if dropout { &mut section.deepgoal_trials } else { &mut section.deepgoal_off_trials };
                out.extend(trials);
            }
        }
        if let Some(net) = e2e {
            let curvatures = test.e2e_curvatures(net, roads)?;
            for &(i, t, human) in &judged {
                if let Some(c) = curvatures[t] {
                    section.e2e_trials.push(MotionTrial::from_curvature(k, t, test.classes[i], &resolutions, c, human));
                }
            }
            e2e_curvatures.push(curvatures);
        }
    }
    Ok((section, e2e_curvatures))
}

/// The time delay on `test`: DeepGoal's kept intention against end-to-end's held command.
/// `kept` are Table I's dropout-on predictions of `generator` (reused when they cover the
/// section's frames).
fn delay_section(
    test: &EvalDrive,
    generator: &Generator,
    kept: Option<&[Predictions]>,
    e2e_curvatures: Option<&Vec<Option<f64>>>,
    roads: &RoadLayer,
    seed: u64,
) -> Result<DelaySection, EvalError> {
    // A section of consecutive frames: vision delivers at every frame of it.
    let section: Vec<usize> = (0..test.drive.len().min(DELAY_SECTION_FRAMES)).collect();
    let masks = match kept.and_then(|p| p.first()) {
        // The same computation as Table I's, dropout on.
        Some(p) if test.frames == section => p.masks.clone(),
        _ => test.masks_at(&section, generator, roads, &|_| RouteOffset::default(), Some(seed))?,
    };
    let camera = test.drive.camera();
    let planner = MotionPlanner::new(camera, MotionConfig { curves: 7, ..MotionConfig::default() })?;
    let mut runs = Vec::new();
    for delay_frames in DELAYS {
        let mut frames = evaluate_delay(&test.drive, delay_frames, &planner, |t| {
            Ok(masks.get(t).cloned().unwrap_or_else(|| GrayImage::new(camera.width(), camera.height())))
        })?;
        frames.truncate(section.len());
        let e2e_held: Vec<Option<f64>> =
            frames.iter().map(|f| e2e_curvatures.and_then(|c| c[f.frame - f.age_frames])).collect();
        runs.push(DelayRun { delay_frames, frames, e2e_held });
    }
    Ok(DelaySection { drive: 0, frame_period_s: test.drive.meta().frame_period_s, e2e: e2e_curvatures.is_some(), runs })
}

/// Multi-modality at junctions: branch-following of every generator beside the
/// demonstration's labels, and how much of the prediction stays on the road under fake routes
/// the road does not allow.
fn junction_section(
    tests: &[EvalDrive],
    generators: &[&Generator],
    map: &RoadMap,
    roads: &RoadLayer,
    seed: u64,
) -> Result<JunctionSection, EvalError> {
    let fake = FakeRouteConfig { min_ahead_m: 8.0, max_ahead_m: 20.0, ..Default::default() };
    let found: Vec<_> = tests.iter().map(|t| find_junctions(&t.drive, &t.alignment, map, &fake, 2)).collect();
    // The demonstration's own labels for the branch each drive took: what a network that
    // learned its labels exactly would score.
    let demonstrated: Vec<BranchTrial> = found.iter().flat_map(|junctions| demonstration_trials(junctions)).collect();
    let frames: usize = found.iter().map(Vec::len).sum();
    let mut rows = vec![JunctionRow { model: None, frames: demonstrated.len(), trials: demonstrated }];
    for generator in generators {
        let mut trials = Vec::new();
        for (test, junctions) in tests.iter().zip(&found) {
            trials.extend(branch_trials(generator, &test.drive, &test.alignment, roads, junctions, true, None)?);
        }
        rows.push(JunctionRow { model: Some(generator.kind()), trials, frames });
    }
    let world = crate::sim::world::World::build(map, &crate::sim::world::WorldConfig::default(), 7);
    let junction_set = JunctionSet::new(map);
    let mut on_road = Vec::new();
    for generator in generators.iter().filter(|g| g.kind() != ModelKind::Pix2pix) {
        let mut shares = Vec::new();
        for test in tests {
            shares.extend(off_road_shares(test, generator, map, &junction_set, &world, &fake, roads, seed)?);
        }
        let mean = shares.iter().sum::<f64>() / shares.len().max(1) as f64;
        on_road.push((generator.kind(), mean, shares.len()));
    }
    Ok(JunctionSection { rows, on_road })
}

/// At every 2nd frame of `test` with a junction ahead, each fake route the road does not allow
/// shown to `generator`: the share of its predicted region (ground points, flat-ground
/// back-projection) that lies on the carriageway of `world`.
#[allow(clippy::too_many_arguments, reason = "one call site; the shared pieces are built once there")]
fn off_road_shares(
    test: &EvalDrive,
    generator: &Generator,
    map: &RoadMap,
    junction_set: &JunctionSet,
    world: &crate::sim::world::World,
    fake: &FakeRouteConfig,
    roads: &RoadLayer,
    seed: u64,
) -> Result<Vec<f64>, EvalError> {
    use crate::sim::world::Surface;
    let config = generator.config();
    let route_config = LocalRouteConfig::default();
    let trials: Vec<(usize, RouteChoice)> = (0..test.drive.len())
        .step_by(2)
        .flat_map(|t| {
            let behind = frame::route_behind(
                &test.alignment.route_m,
                test.alignment.frame_route_index[t],
                route_config.route_behind_m,
            );
            let branches = frame::branches_at_with(map, junction_set, &test.pose(t), behind, fake);
            branches.into_iter().filter(|b| !b.on_road).map(move |b| (t, b.route()))
        })
        .collect();
    let cam = test.drive.camera();
    let found = try_map(&trials, |(t, shown)| -> Result<Option<f64>, EvalError> {
        let inputs = (t.saturating_sub(generator.window() - 1)..=*t)
            .map(|f| -> Result<Tensor, EvalError> {
                let route = frame::route_image(roads, shown, &Viewpoint::Pose(test.pose(f)), &route_config)?;
                Ok(frame::generator_input(generator.kind(), config, &test.cameras[f].data, &route))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (*t as u64).wrapping_mul(0x9e37_79b9));
        let mask = intention_mask(&generator.predict(&inputs, Some(&mut rng)), cam.width(), cam.height());
        let pose = test.pose(*t);
        let (mut on, mut all) = (0usize, 0usize);
        for (u, v, p) in mask.enumerate_pixels() {
            if p.0[0] == 0 {
                continue;
            }
            let Some(g) = cam.back_project_ground(f64::from(u) + 0.5, f64::from(v) + 0.5) else { continue };
            all += 1;
            let surface = world.surface_at(pose.transform_point(Point2::new(g.x, g.y)));
            on += usize::from(matches!(surface, Surface::Asphalt | Surface::Marking));
        }
        Ok((all > 0).then(|| on as f64 / all as f64))
    })?;
    Ok(found.into_iter().flatten().collect())
}

/// Sample panels of `test`: a turning and a straight frame and the frame with the most traffic
/// in view (obstacle pixels in the label), cgan_lstm beside pix2pix (dropout on).
fn sample_panels(test: &EvalDrive, runs: &Runs, roads: &RoadLayer) -> Result<Vec<SamplePanel>, EvalError> {
    let pick = |class: FrameClass| test.classes.iter().enumerate().filter(|(_, c)| **c == class).map(|(i, _)| i).nth(5);
    let busiest = (0..test.frames.len()).max_by_key(|&i| test.obstacle_pixels[i]);
    let mut panels = Vec::new();
    for (title, i) in [
        ("turning", pick(FrameClass::Turning)),
        ("straight", pick(FrameClass::Straight)),
        ("most obstacles in view", busiest),
    ] {
        let Some(i) = i else { continue };
        let t = test.frames[i];
        let camera_image = test.drive.frame_image(t)?;
        let route = test.route_image(roads, t, &RouteOffset::default())?;
        let mut row = Vec::new();
        for (kind, predictions) in &runs.on {
            if matches!(kind, ModelKind::Lstm | ModelKind::Pix2pix) || runs.on.len() == 1 {
                row.push((*kind, sample_panel(&camera_image, &predictions[0].masks[i], &test.labels[i], &route)));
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
        panels.push(SamplePanel { title, frame: t, models: row.iter().map(|(k, _)| *k).collect(), image: sheet });
    }
    Ok(panels)
}

/// Drives with their names, loaded for evaluation ([`EvalDrive::load`]) in order.
pub fn load_drives(
    drives: Vec<(String, Drive)>,
    every: usize,
    config: &NetConfig,
    progress: &dyn Progress,
) -> Result<Vec<EvalDrive>, EvalError> {
    progress.begin("drives", drives.len() as u64);
    let loaded = drives
        .into_iter()
        .map(|(name, drive)| {
            let loaded = EvalDrive::load(name, drive, every, config);
            progress.advance(1);
            loaded
        })
        .collect();
    progress.end();
    loaded
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial(drive: usize, frame: usize, hit: bool) -> MotionTrial {
        MotionTrial {
            drive,
            frame,
            class: FrameClass::Straight,
            chosen: vec![3],
            demonstrated: vec![if hit { 3 } else { 0 }],
        }
    }

    #[test]
    fn each_drives_error_density_is_drawn_at_its_own_poses() {
        // Drive 0 runs along y = 0, drive 1 along y = 1000: a trial of drive 1 must land there.
        let position = |d: usize, t: usize| Point2::new(t as f64, 1000.0 * d as f64);
        let trials = [trial(0, 1, true), trial(0, 2, false), trial(1, 1, false), trial(1, 5, false)];
        let densities = error_densities(&trials, 2, 0, position);
        assert_eq!(densities.len(), 2);
        assert_eq!(densities[0].positions, [Point2::new(1.0, 0.0), Point2::new(2.0, 0.0)]);
        assert_eq!(densities[1].positions, [Point2::new(1.0, 1000.0), Point2::new(5.0, 1000.0)]);
        assert_eq!(densities[0].rates, [0.5, 0.5]);
        assert_eq!(densities[1].rates, [1.0, 1.0], "drive 0's hit is 1000 m away: not counted");
        // A drive without trials has no density.
        assert_eq!(error_densities(&trials[..2], 2, 0, position).len(), 1);
    }
}
