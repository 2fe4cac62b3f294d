//! `deepgoal eval-branches`: the multi-modality test at junctions (docs/design.md#7-evaluation). Along a
//! (held-out) drive, at every junction 8–20 m ahead (the labels reach 25 m, so at least 5 m of every branch is visible) with at least two branches on the road, the
//! network sees each branch's fake route in turn; it follows the branch when that branch's
//! exclusive intention region is the one its prediction covers most.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use deepgoal_core::drive::Drive;
use deepgoal_core::eval::branches::{
    BranchTrial, CSV_HEADER, branch_trials, breakdown, by_shape, csv_rows, demonstration_trials, regions_response,
    response_line, shape_summary, shown_tally, summary, summary_line, trial_panel,
};
use deepgoal_core::eval::write_png;
use deepgoal_core::fsio::write_atomic;
use deepgoal_core::label::branch::find_junctions;
use deepgoal_core::map::{junction_shapes, load_map};
use deepgoal_core::net::{Generator, Weights};
use deepgoal_core::pipeline::RouteChoice;
use deepgoal_core::pipeline::frame::{Viewpoint, route_image};
use deepgoal_core::route::align::{Source, Window, align_drive};
use deepgoal_core::route::fake::FakeRouteConfig;
use deepgoal_core::route::local::{LocalRouteConfig, RoadLayer};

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

/// Runs `deepgoal eval-branches`: each drive on its own, then (for several) all together.
pub fn run(args: &EvalBranchesArgs) -> anyhow::Result<()> {
    let map = load_map(&args.map)?;
    let shapes = junction_shapes(&map);
    let by_shape_line =
        |trials: &[BranchTrial]| format!("  followed by junction shape: {}", shape_summary(&by_shape(trials, &shapes)));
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

    let bar = super::steps_bar((args.drive.len() * (1 + generators.len())) as u64);
    let say = |line: String| bar.suspend(|| println!("{line}"));
    let mut csv = String::from(CSV_HEADER);
    let (mut all_demonstrated, mut all_trials) = (Vec::new(), vec![Vec::new(); generators.len()]);
    let mut all_found = Vec::new();
    for drive_path in &args.drive {
        let name = drive_path.display().to_string();
        bar.set_message(format!("{name}: junction frames"));
        let drive = Drive::open(drive_path)?;
        let alignment =
            align_drive(&drive, Source::Poses, Window::Full, 1.0).with_context(|| format!("aligning {name}"))?;
        let found = find_junctions(&drive, &alignment, &map, &fake, args.every);
        let possible = regions_response(&found);
        say(format!("{name}: {} junction frames with 2+ branches on the road", found.len()));
        let demonstrated = demonstration_trials(&found);
        say(format!(
            "the demonstration's own labels: branch-following {:.1} % at the {} junction frames where the drive's branch is known (what a network that learned the labels exactly would score)",
            100.0 * summary(&demonstrated).0,
            demonstrated.len()
        ));
        say(breakdown(&demonstrated));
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
                let at = Viewpoint::Drive { drive: &drive, alignment: &alignment, frame: j.frame };
                let route = route_image(&roads, &RouteChoice::Recorded, &at, &LocalRouteConfig::default())?;
                write_png(
                    &dir.join(format!("{:06}_demonstrated.png", j.frame)),
                    &trial_panel(&camera, j, demonstrated, &route),
                )?;
            }
        }
        csv.push_str(&csv_rows("demonstration", &name, &demonstrated));
        all_demonstrated.extend(demonstrated);
        bar.inc(1);

        for ((source, what, generator), all) in generators.iter().zip(&mut all_trials) {
            bar.set_message(format!("{name}: {source}"));
            let trials = branch_trials(generator, &drive, &alignment, &roads, &found, args.dropout, panels.as_deref())?;
            bar.inc(1);
            say(summary_line(what, &trials, found.len()));
            say(breakdown(&trials));
            say(by_shape_line(&trials));
            say(response_line(&trials, possible));
            csv.push_str(&csv_rows(source, &name, &trials));
            all.extend(trials);
        }
        all_found.push(found);
    }
    bar.finish_and_clear();
    if args.drive.len() > 1 {
        // Junction approaches are per drive (frames restart), so only the tally by branch here.
        println!("all {} drives:", args.drive.len());
        println!("{}", summary_line("the demonstration's own labels", &all_demonstrated, all_demonstrated.len()));
        let all_frames = all_found.iter().map(Vec::len).sum();
        let possible = regions_response(all_found.iter().flatten());
        for ((_, what, _), trials) in generators.iter().zip(&all_trials) {
            println!("{}\n{}", summary_line(what, trials, all_frames), shown_tally(trials));
            println!("{}\n{}", by_shape_line(trials), response_line(trials, possible));
        }
    }
    if let Some(out) = &args.out {
        write_atomic(out, csv.as_bytes()).with_context(|| format!("writing {}", out.display()))?;
    }
    Ok(())
}
