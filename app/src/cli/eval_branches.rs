//! `deepgoal eval-branches`: the multi-modality test at junctions (DESIGN.md §7). Along a
//! (held-out) drive, at every junction 8–25 m ahead with at least two branches on the road, the
//! network sees each branch's fake route in turn; it follows the branch when that branch's
//! exclusive intention region is the one its prediction covers most.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use deepgoal_core::drive::Drive;
use deepgoal_core::eval::branches::{BranchTrial, branch_region, exclusive_cover, summary};
use deepgoal_core::fsio::write_atomic;
use deepgoal_core::geometry::Pose2;
use deepgoal_core::label::LabelConfig;
use deepgoal_core::net::input::{generator_input, intention_mask};
use deepgoal_core::net::{Generator, Weights};
use deepgoal_core::route::fake::{FakeRoute, FakeRouteConfig, JunctionSet, junction_choice};
use deepgoal_core::route::local::{LocalRouteConfig, RoadLayer, RouteOffset, render_local_route};
use image::GrayImage;
use nalgebra::Point2;
use rayon::prelude::*;

use super::simulate::load_map;

/// Arguments of `deepgoal eval-branches`.
#[derive(Debug, Args)]
pub struct EvalBranchesArgs {
    /// The drive (a held-out test drive).
    #[arg(long)]
    pub drive: PathBuf,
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
    #[arg(long, default_value_t = 25.0)]
    pub max_ahead_m: f64,
    /// Draw the map's roads grey under the route, as `prepare --map` did.
    #[arg(long)]
    pub roads: bool,
    /// Write every trial here (CSV).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// One junction frame: the branches on the road and their intention regions.
struct Junction {
    frame: usize,
    routes: Vec<FakeRoute>,
    regions: Vec<GrayImage>,
}

/// The route the network is shown for a branch: the last `behind_m` driven, then the branch.
fn shown_route(drive: &Drive, t: usize, route: &FakeRoute, behind_m: f64) -> Vec<Point2<f64>> {
    let mut behind = Vec::new();
    let mut travelled = 0.0;
    let mut prev = drive.poses()[t].pose.to_pose2().position();
    for p in drive.poses()[..t].iter().rev() {
        let here = p.pose.to_pose2().position();
        travelled += (here - prev).norm();
        if travelled > behind_m {
            break;
        }
        behind.push(here);
        prev = here;
    }
    behind.reverse();
    behind.extend(route.points_m.iter().copied());
    behind
}

/// Runs `deepgoal eval-branches`.
pub fn run(args: &EvalBranchesArgs) -> anyhow::Result<()> {
    let drive = Drive::open(&args.drive)?;
    let map = load_map(&args.map)?;
    let junctions = JunctionSet::new(&map);
    let roads = if args.roads { RoadLayer::new(&map) } else { RoadLayer::empty() };
    let fake = FakeRouteConfig { min_ahead_m: args.min_ahead_m, max_ahead_m: args.max_ahead_m, ..Default::default() };
    let label = LabelConfig::default();
    let route_config = LocalRouteConfig::default();
    let width_m = drive.meta().vehicle.width_m;
    let pose = |t: usize| -> Pose2 { drive.poses()[t].pose.to_pose2() };

    let found: Vec<Junction> = (0..drive.len())
        .step_by(args.every.max(1))
        .collect::<Vec<_>>()
        .par_iter()
        .filter_map(|&t| {
            let choice = junction_choice(&map, &junctions, &pose(t), &fake)?;
            let routes: Vec<FakeRoute> = choice.routes.into_iter().filter(|r| r.on_road).collect();
            if routes.len() < 2 {
                return None;
            }
            let regions: Vec<GrayImage> = routes
                .iter()
                .map(|r| branch_region(drive.camera(), &pose(t), r, label.horizon_m, width_m, label.sample_step_m))
                .collect::<Result<_, _>>()
                .ok()?;
            // A branch the camera cannot tell apart from the others cannot be judged.
            let blank = GrayImage::new(1, 1);
            let judged = exclusive_cover(regions.first().unwrap_or(&blank), &regions).iter().all(Option::is_some);
            judged.then_some(Junction { frame: t, routes, regions })
        })
        .collect();
    println!("{}: {} junction frames with 2+ branches on the road", args.drive.display(), found.len());

    let mut csv = String::from("weights,frame,branches,shown,scores,followed\n");
    for path in &args.weights {
        let generator = Generator::from_weights(&Weights::read(path)?)?;
        let (kind, config) = (generator.kind(), generator.config().clone());
        let trials: Vec<BranchTrial> = found
            .par_iter()
            .map(|j| -> anyhow::Result<Vec<BranchTrial>> {
                let branches: Vec<_> = j.routes.iter().map(|r| r.branch).collect();
                let mut out = Vec::new();
                for route in &j.routes {
                    let points = shown_route(&drive, j.frame, route, route_config.route_behind_m);
                    let window = j.frame.saturating_sub(generator.window() - 1)..=j.frame;
                    let inputs = window
                        .map(|f| -> anyhow::Result<_> {
                            let route_image =
                                render_local_route(&roads, &points, &pose(f), &RouteOffset::default(), &route_config)?;
                            Ok(generator_input(kind, &config, &drive.frame_image(f)?, &route_image))
                        })
                        .collect::<anyhow::Result<Vec<_>>>()?;
                    let probability = generator.predict(&inputs, None);
                    let mask = intention_mask(&probability, drive.camera().width(), drive.camera().height());
                    let scores = exclusive_cover(&mask, &j.regions);
                    out.push(BranchTrial { frame: j.frame, branches: branches.clone(), shown: route.branch, scores });
                }
                Ok(out)
            })
            .collect::<anyhow::Result<Vec<_>>>()?
            .into_iter()
            .flatten()
            .collect();
        let (share, chance) = summary(&trials);
        println!(
            "{} ({kind}): branch-following {:.1} % over {} trials at {} junction frames (chance {:.1} %)",
            path.display(),
            100.0 * share,
            trials.len(),
            found.len(),
            100.0 * chance
        );
        for t in &trials {
            let names: Vec<&str> = t.branches.iter().map(|b| b.name()).collect();
            let scores: Vec<String> = t.scores.iter().map(|s| s.map_or(String::new(), |s| format!("{s:.3}"))).collect();
            csv.push_str(&format!(
                "{},{},{},{},{},{}\n",
                path.display(),
                t.frame,
                names.join(";"),
                t.shown.name(),
                scores.join(";"),
                t.followed()
            ));
        }
    }
    if let Some(out) = &args.out {
        write_atomic(out, csv.as_bytes()).with_context(|| format!("writing {}", out.display()))?;
    }
    Ok(())
}
