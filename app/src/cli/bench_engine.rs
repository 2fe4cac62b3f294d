//! `deepgoal bench-engine`: plays frames through the per-frame pipeline as the GUI does
//! (`deepgoal_core::pipeline`: recorded route, 7 curves, e2e on) and prints p50 / p95 of each
//! stage and of the whole frame: with the junction probe and dropout off (the GUI's default),
//! with dropout samples, and a `predict`-style frame (the recorded route only, no probe), each
//! from cold caches, in one run, so their ratios are of one machine and one moment.

use std::path::PathBuf;
use std::sync::Arc;

use clap::Args;
use deepgoal_core::drive::Drive;
use deepgoal_core::map::load_map;
use deepgoal_core::net::Weights;
use deepgoal_core::pipeline::{FrameView, Models, Options, Pipeline, Request, Stage};

/// Arguments of `deepgoal bench-engine`.
#[derive(Debug, Args)]
pub struct BenchEngineArgs {
    /// A drive folder (default: the embedded demo drive, on its map).
    #[arg(long)]
    pub drive: Option<PathBuf>,
    /// The drive's road map (needed for the junction probe of a drive of your own).
    #[arg(long)]
    pub map: Option<String>,
    /// Weight files to use instead of the shipped ones (a generator, an e2e net, or both).
    #[arg(long)]
    pub weights: Vec<PathBuf>,
    /// Frames to play.
    #[arg(long, default_value_t = 120)]
    pub frames: usize,
    /// First frame.
    #[arg(long, default_value_t = 0)]
    pub start: usize,
    /// Dropout samples of the dropout run (0: leave that run out).
    #[arg(long, default_value_t = 8)]
    pub dropout_samples: usize,
    /// Only the GUI's run with the probe (no dropout run, no single-route run).
    #[arg(long)]
    pub probe_only: bool,
    /// Leave the e2e net out (what its command costs is the difference).
    #[arg(long)]
    pub no_e2e: bool,
    /// Also play the live drive: the simulator renders each frame from the drive's pose at
    /// `--start` on along its route (auto-steer), through the live pipeline with the probe; its
    /// camera stage is the simulator's frame.
    #[arg(long)]
    pub live: bool,
}

/// One run's frame times: each stage's and the whole frame's, milliseconds.
struct Times {
    name: String,
    whole: Vec<f64>,
    stages: Vec<(Stage, Vec<f64>)>,
    probed: usize,
    errors: usize,
}

impl Times {
    fn new(name: &str) -> Self {
        Self {
            name: name.into(),
            whole: Vec::new(),
            stages: Stage::ALL.map(|s| (s, Vec::new())).to_vec(),
            probed: 0,
            errors: 0,
        }
    }

    fn add(&mut self, view: &FrameView) {
        self.whole.push(view.latency_ms);
        for (stage, ms) in &view.stages {
            if let Some((_, times)) = self.stages.iter_mut().find(|(s, _)| s == stage) {
                times.push(*ms);
            }
        }
        self.probed += usize::from(!view.probe.is_empty());
        self.errors += view.errors.len();
    }
}

/// The `q` quantile of `values` (nearest rank), 0 when empty.
fn quantile(values: &[f64], q: f64) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted.get(((sorted.len().max(1) - 1) as f64 * q).round() as usize).copied().unwrap_or(0.0)
}

/// Plays `frames` frames from `start` through a fresh pipeline asking `request` of each.
fn play(
    name: &str,
    drive: &Arc<Drive>,
    map: &Option<Arc<deepgoal_core::map::RoadMap>>,
    models: &Models,
    frames: std::ops::Range<usize>,
    options: &Options,
    request: impl Fn(usize) -> Request,
) -> Times {
    let mut pipeline = Pipeline::with_options(drive.clone(), map.clone(), models.clone(), options);
    let mut times = Times::new(name);
    for t in frames {
        let view = pipeline.compute(&request(t));
        times.add(&view);
    }
    times
}

/// Plays `frames` frames of the live drive from frame `start`'s pose along `drive`'s route.
fn play_live(
    drive: &Drive,
    map: Option<&Arc<deepgoal_core::map::RoadMap>>,
    models: &Models,
    start: usize,
    frames: usize,
) -> anyhow::Result<Times> {
    use crate::gui::live::{LiveControl, LiveSim};
    let map = map.ok_or_else(|| anyhow::anyhow!("--live needs the drive's road map (--map)"))?;
    let pose = drive.poses()[start].pose.to_pose2();
    let route = crate::gui::map_view::resample(drive.route(), 1.0);
    let mut sim = LiveSim::new(map.clone(), models.clone(), pose, route)?;
    let control = LiveControl { probe: true, ..LiveControl::default() };
    let mut times = Times::new("live drive: probe on, simulator as camera");
    for _ in 0..frames {
        times.add(&sim.step(&control)?.view);
    }
    Ok(times)
}

/// Runs `deepgoal bench-engine`.
pub fn run(args: &BenchEngineArgs) -> anyhow::Result<()> {
    let (drive, map) = match &args.drive {
        Some(dir) => (Drive::open(dir)?, args.map.as_deref().map(load_map).transpose()?),
        None => (crate::demo::demo_drive_with_labels(None)?, Some(crate::demo::demo_map()?)),
    };
    let mut models = crate::gui::engine::shipped_models();
    for path in &args.weights {
        models.load(&Weights::read(path)?)?;
    }
    if args.no_e2e {
        models.e2e = None;
    }
    let drive = Arc::new(drive);
    let map = map.map(Arc::new);
    let first = args.start.min(drive.len().saturating_sub(1));
    let frames = first..(first + args.frames).min(drive.len());
    let played = frames.len();
    let gui = |t: usize| Request { probe: true, ..Request::recorded(t) };
    let options = Options::default();
    let mut runs = vec![play("GUI: probe on, dropout off", &drive, &map, &models, frames.clone(), &options, gui)];
    if !args.probe_only {
        if args.dropout_samples > 0 {
            let samples = args.dropout_samples;
            let name = format!("GUI: probe on, dropout on ({samples} samples)");
            let dropout = |t| Request { dropout_samples: Some(samples), ..gui(t) };
            runs.push(play(&name, &drive, &map, &models, frames.clone(), &options, dropout));
        }
        let single = Request::recorded;
        runs.push(play("predict-style: recorded route only", &drive, &map, &models, frames.clone(), &options, single));
    }

    if args.live {
        runs.push(play_live(&drive, map.as_ref(), &models, first, played)?);
    }

    let threads = std::thread::available_parallelism().map_or(1, usize::from);
    println!(
        "bench-engine: {played} frames from {first} of {} ({} with its probe), {} model, e2e {}, {threads} threads",
        args.drive.as_ref().map_or("the demo drive".to_string(), |d| d.display().to_string()),
        runs[0].probed,
        models.generator.as_ref().map_or("no".to_string(), |g| g.kind().to_string()),
        if models.e2e.is_some() { "on" } else { "off" },
    );
    let mut header = String::from("| stage |");
    let mut rule = String::from("|---|");
    for run in &runs {
        header.push_str(&format!(" {} p50 / p95 ms |", run.name));
        rule.push_str("---:|");
    }
    println!("{header}\n{rule}");
    for stage in Stage::ALL {
        let mut line = format!("| {} |", stage.name());
        for run in &runs {
            let times = run.stages.iter().find(|(s, _)| *s == stage).map_or(&[][..], |(_, t)| &t[..]);
            line.push_str(&format!(" {:.1} / {:.1} |", quantile(times, 0.5), quantile(times, 0.95)));
        }
        println!("{line}");
    }
    let mut line = String::from("| **whole frame** |");
    for run in &runs {
        line.push_str(&format!(" **{:.1} / {:.1}** |", quantile(&run.whole, 0.5), quantile(&run.whole, 0.95)));
    }
    println!("{line}");
    let p50 = |run: &Times| quantile(&run.whole, 0.5).max(1e-9);
    for run in &runs[1..] {
        println!("{}: {:.2}× the GUI run's p50", run.name, p50(run) / p50(&runs[0]));
    }
    for run in runs.iter().filter(|r| r.errors > 0) {
        println!("{}: {} errors along the way", run.name, run.errors);
    }
    Ok(())
}
