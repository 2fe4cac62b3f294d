//! `deepgoal eval-branches`: the multi-modality test at junctions (DESIGN.md §7). Along a
//! (held-out) drive, at every junction 8–20 m ahead (the labels reach 25 m, so at least 5 m of every branch is visible) with at least two branches on the road, the
//! network sees each branch's fake route in turn; it follows the branch when that branch's
//! exclusive intention region is the one its prediction covers most.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use deepgoal_core::drive::Drive;
use deepgoal_core::eval::branches::{
    BranchTrial, branch_region, by_junction, exclusive_cover, recorded_state, shown_summary, summary,
};
use deepgoal_core::fsio::write_atomic;
use deepgoal_core::geometry::Pose2;
use deepgoal_core::label::{IntentionStrip, LabelConfig};
use deepgoal_core::net::input::{generator_input, intention_mask};
use deepgoal_core::net::{Generator, Weights};
use deepgoal_core::route::align::{DriveAlignment, Source, Window, align_drive};
use deepgoal_core::route::fake::Branch;
use deepgoal_core::route::fake::{FakeRoute, FakeRouteConfig, JunctionSet, junction_choice};
use deepgoal_core::route::local::{
    LocalRouteConfig, RoadLayer, RouteOffset, frame_route_image, render_local_route, route_window,
};
use deepgoal_core::sim::driver::{DriverConfig, LanePath, lane_path_through, replay};
use image::{GrayImage, Rgb, RgbImage};
use nalgebra::Point2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::simulate::load_map;

/// Arguments of `deepgoal eval-branches`.
#[derive(Debug, Args)]
pub struct EvalBranchesArgs {
    /// The drives (held-out test drives): each is scored on its own, then all together.
    #[arg(long, num_args = 1.., required = true)]
    pub drive: Vec<PathBuf>,
    /// The road map the drive was made on (an .osm/.osm.pbf file or builtin:grid).
    #[arg(long)]
    pub map: String,
    /// Generator weight files to compare (basic, lstm, pix2pix).
    #[arg(long, num_args = 1.., required = true)]
    pub weights: Vec<PathBuf>,
    /// Try every N-th frame.
    #[arg(long, default_value_t = 5)]
    pub every: usize,
    /// Nearest junction considered, metres ahead along the road.
    #[arg(long, default_value_t = 8.0)]
    pub min_ahead_m: f64,
    /// Farthest junction considered, metres ahead along the road.
    #[arg(long, default_value_t = 20.0)]
    pub max_ahead_m: f64,
    /// Draw the map's roads grey under the route, as `prepare --map` did.
    #[arg(long)]
    pub roads: bool,
    /// Run the generator with dropout on, as in training (the paper's setting), seeded.
    #[arg(long)]
    pub dropout: bool,
    /// Write a panel per trial here: the camera with each branch's exclusive region tinted
    /// (left blue, straight green, right red), the prediction, and the route image shown.
    #[arg(long)]
    pub panels: Option<PathBuf>,
    /// Write every trial here (CSV).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// One junction frame: the branches on the road and their intention regions.
pub struct Junction {
    /// The frame.
    pub frame: usize,
    /// Map node of the junction.
    pub node: usize,
    /// The branches on the road.
    pub routes: Vec<FakeRoute>,
    /// Each branch's centre line from the vehicle (map frame).
    pub centre_lines: Vec<Vec<Point2<f64>>>,
    /// Each branch's lane path (the driver's, from the map's lanes).
    pub lanes: Vec<LanePath>,
    /// Each branch's intention region in the camera image.
    pub regions: Vec<GrayImage>,
    /// The branch the drive itself took (its centre line passes nearest the aligned route
    /// [`TAKEN_PAST_M`] past the junction), when one is within [`NODE_TOLERANCE_M`] of it.
    pub taken: Option<usize>,
    /// The demonstration's own intention region at this frame (what training labels show);
    /// `None` where the drive ends within the labels' horizon.
    pub demonstrated: Option<GrayImage>,
}

/// How far past the junction the aligned route tells which branch the drive took, metres.
const TAKEN_PAST_M: f64 = 10.0;

/// Farthest the aligned route may pass from the junction node for a frame to be judged, metres.
const NODE_TOLERANCE_M: f64 = 3.0;

/// Branch `route`'s centre line from the vehicle: the aligned route up to the junction, then the
/// fake route after it; `None` when the aligned route does not reach the junction node.
fn centre_line(
    alignment: &DriveAlignment,
    t: usize,
    node: Point2<f64>,
    distance_m: f64,
    route: &FakeRoute,
) -> Option<Vec<Point2<f64>>> {
    let approach = route_window(&alignment.route_m, alignment.frame_route_index[t], 0.0, distance_m);
    if (approach.last()? - node).norm() > NODE_TOLERANCE_M {
        return None;
    }
    let mut line = approach.to_vec();
    // Fake route points lie 1 m apart from the vehicle: those past the junction.
    line.extend(route.points_m.iter().skip(distance_m.ceil() as usize + 1).copied());
    Some(line)
}

/// Camera with the exclusive regions tinted | camera with the prediction | the route image.
fn trial_panel(camera: &RgbImage, junction: &Junction, prediction: &GrayImage, route: &RgbImage) -> RgbImage {
    let (w, h) = camera.dimensions();
    let mut out = RgbImage::new(2 * w + route.width(), h.max(route.height()));
    let tint = |p: &mut Rgb<u8>, c: [u8; 3]| {
        for (v, c) in p.0.iter_mut().zip(c) {
            *v = ((u16::from(*v) + u16::from(c)) / 2) as u8;
        }
    };
    let mut regions = camera.clone();
    for (x, y, p) in regions.enumerate_pixels_mut() {
        let inside: Vec<usize> =
            (0..junction.regions.len()).filter(|&b| junction.regions[b].get_pixel(x, y).0[0] != 0).collect();
        if let [b] = inside[..] {
            tint(
                p,
                match junction.routes[b].branch {
                    Branch::Left => [0, 80, 255],
                    Branch::Straight => [0, 220, 0],
                    Branch::Right => [255, 0, 0],
                },
            );
        } else if inside.len() > 1 {
            tint(p, [255, 255, 255]);
        }
    }
    let mut predicted = camera.clone();
    for (x, y, p) in predicted.enumerate_pixels_mut() {
        if prediction.get_pixel(x, y).0[0] != 0 {
            tint(p, [255, 0, 255]);
        }
    }
    image::imageops::replace(&mut out, &regions, 0, 0);
    image::imageops::replace(&mut out, &predicted, i64::from(w), 0);
    image::imageops::replace(&mut out, route, i64::from(2 * w), 0);
    out
}

/// What finding junction frames along one drive needs: the drive's poses and frame period,
/// the map, its junctions, and the driver that drives the branches.
pub struct JunctionFinder<'a> {
    drive: &'a Drive,
    alignment: &'a DriveAlignment,
    map: &'a deepgoal_core::map::RoadMap,
    junctions: JunctionSet,
    fake: FakeRouteConfig,
    /// Planar poses of the drive.
    poses: Vec<Pose2>,
    /// Their times, seconds.
    times_s: Vec<f64>,
    /// Seconds between frames: the replays are sampled like the drive.
    frame_period_s: f64,
    /// The branches' driver: the simulator's.
    driver: DriverConfig,
    label: LabelConfig,
}

impl<'a> JunctionFinder<'a> {
    /// Prepares to look for junctions along `drive`.
    pub fn new(
        drive: &'a Drive,
        alignment: &'a DriveAlignment,
        map: &'a deepgoal_core::map::RoadMap,
        fake: &FakeRouteConfig,
    ) -> Self {
        let poses: Vec<Pose2> = drive.poses().iter().map(|p| p.pose.to_pose2()).collect();
        let times_s: Vec<f64> = drive.poses().iter().map(|p| p.t_s).collect();
        let frame_period_s = match times_s[..] {
            [a, b, ..] if b > a => b - a,
            _ => 0.1,
        };
        Self {
            drive,
            alignment,
            map,
            junctions: JunctionSet::new(map),
            fake: fake.clone(),
            poses,
            times_s,
            frame_period_s,
            driver: DriverConfig::default(),
            label: LabelConfig::default(),
        }
    }

    /// The track the driver would drive from frame `t`'s recorded state along `lane`.
    pub fn replay_from(&self, t: usize, lane: &LanePath) -> Vec<Pose2> {
        let start = recorded_state(&self.poses, &self.times_s, t, lane);
        replay(lane, start, &self.driver, self.frame_period_s, self.label.horizon_m + 5.0)
    }

    /// Frame `t` when a junction 8–20 m ahead has two or more branches on the road that the
    /// camera can tell apart, with each branch's intention region.
    pub fn junction_at(&self, t: usize) -> Option<Junction> {
        let (label, width_m) = (&self.label, self.drive.meta().vehicle.width_m);
        let alignment = self.alignment;
        let choice = junction_choice(self.map, &self.junctions, &self.poses[t], &self.fake)?;
        let routes: Vec<FakeRoute> = choice.routes.into_iter().filter(|r| r.on_road).collect();
        if routes.len() < 2 {
            return None;
        }
        let node = self.map.nodes[choice.node];
        let centre_lines: Vec<Vec<Point2<f64>>> =
            routes.iter().map(|r| centre_line(alignment, t, node, choice.distance_m, r)).collect::<Option<_>>()?;
        let lanes: Vec<LanePath> =
            routes.iter().map(|r| LanePath::new(lane_path_through(self.map, &r.nodes))).collect();
        let regions: Vec<GrayImage> = lanes
            .iter()
            .map(|lane| {
                let track = self.replay_from(t, lane);
                branch_region(self.drive.camera(), &track, label.horizon_m, width_m, label.sample_step_m)
            })
            .collect::<Result<_, _>>()
            .ok()?;
        // A branch the camera cannot tell apart from the others cannot be judged.
        let blank = GrayImage::new(1, 1);
        let judged = exclusive_cover(regions.first().unwrap_or(&blank), &regions).iter().all(Option::is_some);
        if !judged {
            return None;
        }
        let past =
            *route_window(&alignment.route_m, alignment.frame_route_index[t], 0.0, choice.distance_m + TAKEN_PAST_M)
                .last()?;
        let taken = centre_lines
            .iter()
            .map(|c| c.iter().map(|p| (p - past).norm()).fold(f64::INFINITY, f64::min))
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .filter(|(_, d)| *d <= NODE_TOLERANCE_M)
            .map(|(b, _)| b);
        // Near the drive's end the demonstration is shorter than the labels' horizon.
        let demonstrated = IntentionStrip::from_track(&self.poses[t..], label.horizon_m, width_m, label.sample_step_m)
            .ok()
            .filter(IntentionStrip::reaches_horizon)
            .map(|strip| deepgoal_core::label::intention_mask(self.drive.camera(), &strip));
        Some(Junction { frame: t, node: choice.node, routes, centre_lines, lanes, regions, taken, demonstrated })
    }
}

/// The junction frames of `drive` (every `every`-th frame) with two or more branches on the
/// road that the camera can tell apart, with each branch's intention region.
pub fn find_junctions(
    drive: &Drive,
    alignment: &DriveAlignment,
    map: &deepgoal_core::map::RoadMap,
    fake: &FakeRouteConfig,
    every: usize,
) -> Vec<Junction> {
    let finder = JunctionFinder::new(drive, alignment, map, fake);
    (0..drive.len())
        .step_by(every.max(1))
        .collect::<Vec<_>>()
        .par_iter()
        .filter_map(|&t| finder.junction_at(t))
        .collect()
}

/// The route a branch sample shows at every frame of its window: the aligned route's last
/// metres behind the junction frame `at`, then the branch's centre line (as training's route
/// images, which run from behind the vehicle to ahead of it).
pub fn branch_route_points(
    alignment: &DriveAlignment,
    at: usize,
    centre_line: &[Point2<f64>],
    config: &LocalRouteConfig,
) -> Vec<Point2<f64>> {
    let mut points =
        route_window(&alignment.route_m, alignment.frame_route_index[at], config.route_behind_m, 0.0).to_vec();
    points.extend(centre_line.iter().skip(1).copied());
    points
}

/// Every branch of every junction shown to `generator` in turn: one trial each. With `panels`,
/// draws each trial there.
pub fn branch_trials(
    generator: &Generator,
    drive: &Drive,
    alignment: &DriveAlignment,
    roads: &RoadLayer,
    found: &[Junction],
    dropout: bool,
    panels: Option<&std::path::Path>,
) -> anyhow::Result<Vec<BranchTrial>> {
    let (kind, config) = (generator.kind(), generator.config().clone());
    let route_config = LocalRouteConfig::default();
    let pose = |t: usize| -> Pose2 { drive.poses()[t].pose.to_pose2() };
    Ok(found
        .par_iter()
        .map(|j| -> anyhow::Result<Vec<BranchTrial>> {
            let branches: Vec<_> = j.routes.iter().map(|r| r.branch).collect();
            // The window's camera frames, decoded once for every branch.
            let window = j.frame.saturating_sub(generator.window() - 1)..=j.frame;
            let cameras = window.clone().map(|f| drive.frame_image(f)).collect::<Result<Vec<_>, _>>()?;
            let mut out = Vec::new();
            for (route, centre) in j.routes.iter().zip(&j.centre_lines) {
                // As in training: the aligned route's last metres behind, then the branch.
                let points = branch_route_points(alignment, j.frame, centre, &route_config);
                let route_images = window
                    .clone()
                    .map(|f| render_local_route(roads, &points, &pose(f), &RouteOffset::default(), &route_config))
                    .collect::<Result<Vec<_>, _>>()?;
                let inputs: Vec<_> = cameras
                    .iter()
                    .zip(&route_images)
                    .map(|(camera, route_image)| generator_input(kind, &config, camera, route_image))
                    .collect();
                let mut rng = ChaCha8Rng::seed_from_u64(j.frame as u64 ^ ((route.branch as u64) << 32));
                let probability = generator.predict(&inputs, dropout.then_some(&mut rng));
                let mask = intention_mask(&probability, drive.camera().width(), drive.camera().height());
                let scores = exclusive_cover(&mask, &j.regions);
                // The window always holds the junction frame itself, last.
                if let (Some(dir), Some(camera), Some(route_image)) = (&panels, cameras.last(), route_images.last()) {
                    let panel = trial_panel(camera, j, &mask, route_image);
                    let path = dir.join(format!("{:06}_{}.png", j.frame, route.branch.name()));
                    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
                    panel.save(&path).with_context(|| format!("writing {}", path.display()))?;
                }
                out.push(BranchTrial {
                    frame: j.frame,
                    junction: j.node,
                    branches: branches.clone(),
                    shown: route.branch,
                    scores,
                });
            }
            Ok(out)
        })
        .collect::<anyhow::Result<Vec<_>>>()?
        .into_iter()
        .flatten()
        .collect())
}

/// The demonstrated labels scored as a prediction for the branch the drive took, one trial
/// per junction frame where that branch is known. Where labels and branch regions disagree,
/// a network that learned the labels exactly would not follow the branch by this measure
/// either.
pub fn demonstration_trials(found: &[Junction]) -> Vec<BranchTrial> {
    found
        .iter()
        .filter_map(|j| {
            Some(BranchTrial {
                frame: j.frame,
                junction: j.node,
                branches: j.routes.iter().map(|r| r.branch).collect(),
                shown: j.routes[j.taken?].branch,
                scores: exclusive_cover(j.demonstrated.as_ref()?, &j.regions),
            })
        })
        .collect()
}

/// Junction approaches named in [`breakdown`], the most missed first.
const WORST_APPROACHES: usize = 3;

/// The indented line under a summary: followed / trials by the branch shown.
fn shown_tally(trials: &[BranchTrial]) -> String {
    format!("  followed by branch shown: {}", shown_summary(trials))
}

/// Two indented lines under one drive's summary: [`shown_tally`], and the junction approaches
/// with the most misses (where to look with `--panels`).
fn breakdown(trials: &[BranchTrial]) -> String {
    let worst: Vec<String> = by_junction(trials)
        .iter()
        .filter(|j| j.tally.missed() > 0)
        .take(WORST_APPROACHES)
        .map(|j| {
            let (a, b) = j.frames;
            format!("frames {a}–{b} (node {}) {} of {} missed", j.junction, j.tally.missed(), j.tally.trials)
        })
        .collect();
    let worst = if worst.is_empty() { "none".to_owned() } else { worst.join(", ") };
    format!("{}\n  most missed junction approaches: {worst}", shown_tally(trials))
}

/// The trials as CSV rows under the name `source`, of the drive named `drive`.
fn csv_rows(source: &str, drive: &str, trials: &[BranchTrial]) -> String {
    let mut rows = String::new();
    for t in trials {
        let names: Vec<&str> = t.branches.iter().map(|b| b.name()).collect();
        let scores: Vec<String> = t.scores.iter().map(|s| s.map_or(String::new(), |s| format!("{s:.3}"))).collect();
        rows.push_str(&format!(
            "{source},{},{},{},{},{},{},{drive}\n",
            t.frame,
            names.join(";"),
            t.shown.name(),
            scores.join(";"),
            t.followed(),
            t.junction
        ));
    }
    rows
}

/// The summary line of one source's trials (`what` names it), `frames` junction frames judged.
fn summary_line(what: &str, trials: &[BranchTrial], frames: usize) -> String {
    let (share, chance) = summary(trials);
    format!(
        "{what}: branch-following {:.1} % over {} trials at {frames} junction frames (chance {:.1} %)",
        100.0 * share,
        trials.len(),
        100.0 * chance
    )
}

/// Runs `deepgoal eval-branches`: each drive on its own, then (for several) all together.
pub fn run(args: &EvalBranchesArgs) -> anyhow::Result<()> {
    let map = load_map(&args.map)?;
    let roads = if args.roads { RoadLayer::new(&map) } else { RoadLayer::empty() };
    let fake = FakeRouteConfig { min_ahead_m: args.min_ahead_m, max_ahead_m: args.max_ahead_m, ..Default::default() };
    let dropout = if args.dropout { "on" } else { "off" };
    // Each weight file: its path (the CSV's source), its summary lines' name, the network.
    let generators = args
        .weights
        .iter()
        .map(|path| {
            let generator = Generator::from_weights(&Weights::read(path)?)?;
            let source = path.display().to_string();
            let what = format!("{source} ({}, dropout {dropout})", generator.kind());
            Ok((source, what, generator))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;

    let mut csv = String::from("weights,frame,branches,shown,scores,followed,junction,drive\n");
    let (mut all_demonstrated, mut all_trials) = (Vec::new(), vec![Vec::new(); generators.len()]);
    let mut all_frames = 0;
    for drive_path in &args.drive {
        let name = drive_path.display().to_string();
        let drive = Drive::open(drive_path)?;
        let alignment =
            align_drive(&drive, Source::Poses, Window::Full, 1.0).with_context(|| format!("aligning {name}"))?;
        let found = find_junctions(&drive, &alignment, &map, &fake, args.every);
        all_frames += found.len();
        println!("{name}: {} junction frames with 2+ branches on the road", found.len());
        let demonstrated = demonstration_trials(&found);
        println!(
            "the demonstration's own labels: branch-following {:.1} % at the {} junction frames where the drive's branch is known (what a network that learned the labels exactly would score)",
            100.0 * summary(&demonstrated).0,
            demonstrated.len()
        );
        println!("{}", breakdown(&demonstrated));
        // Several drives: a folder of panels each, named after the drive.
        let panels = match (&args.panels, drive_path.file_name()) {
            (Some(dir), Some(leaf)) if args.drive.len() > 1 => Some(dir.join(leaf)),
            (dir, _) => dir.clone(),
        };
        if let Some(dir) = &panels {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
            for (j, demonstrated) in
                found.iter().filter(|j| j.taken.is_some()).filter_map(|j| Some((j, j.demonstrated.as_ref()?)))
            {
                let camera = drive.frame_image(j.frame)?;
                let route = frame_route_image(
                    &roads,
                    &alignment,
                    &drive,
                    j.frame,
                    &RouteOffset::default(),
                    &LocalRouteConfig::default(),
                )?;
                let path = dir.join(format!("{:06}_demonstrated.png", j.frame));
                trial_panel(&camera, j, demonstrated, &route)
                    .save(&path)
                    .with_context(|| format!("writing {}", path.display()))?;
            }
        }
        csv.push_str(&csv_rows("demonstration", &name, &demonstrated));
        all_demonstrated.extend(demonstrated);

        for ((source, what, generator), all) in generators.iter().zip(&mut all_trials) {
            let trials = branch_trials(generator, &drive, &alignment, &roads, &found, args.dropout, panels.as_deref())?;
            println!("{}", summary_line(what, &trials, found.len()));
            println!("{}", breakdown(&trials));
            csv.push_str(&csv_rows(source, &name, &trials));
            all.extend(trials);
        }
    }
    if args.drive.len() > 1 {
        // Junction approaches are per drive (frames restart), so only the tally by branch here.
        println!("all {} drives:", args.drive.len());
        println!("{}", summary_line("the demonstration's own labels", &all_demonstrated, all_demonstrated.len()));
        for ((_, what, _), trials) in generators.iter().zip(&all_trials) {
            println!("{}\n{}", summary_line(what, trials, all_frames), shown_tally(trials));
        }
    }
    if let Some(out) = &args.out {
        write_atomic(out, csv.as_bytes()).with_context(|| format!("writing {}", out.display()))?;
    }
    Ok(())
}
