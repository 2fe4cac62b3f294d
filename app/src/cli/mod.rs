//! The headless subcommands.

mod align;
mod bench_engine;
mod contact_sheet;
mod eval;
mod eval_branches;
mod eval_intention;
mod eval_worlds;
mod map;
mod pack;
mod predict;
mod prepare;
mod simulate;

#[cfg(feature = "train")]
mod reproduce;
#[cfg(feature = "train")]
mod train;

use clap::Parser;
use std::path::PathBuf;

/// DeepGoal: driving intention from human demonstration.
#[derive(Debug, Parser)]
#[command(name = "deepgoal", version, about)]
pub struct Cli {
    /// Drive folder to open in the GUI (default: the embedded demo drive).
    #[arg(long)]
    pub drive: Option<PathBuf>,
    /// Road map of that drive (.osm/.osm.pbf, a city spec .toml, builtin:grid or
    /// procedural:SEED): roads under the route, as the network was trained with.
    #[arg(long)]
    pub map: Option<String>,
    /// Start paused at this frame.
    #[arg(long)]
    pub frame: Option<usize>,
    /// Show the network this branch of the junction ahead of --frame.
    #[arg(long, value_enum)]
    pub branch: Option<BranchArg>,
    /// A weight file (basic, lstm, pix2pix or e2e) to use instead of the shipped one.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Start a live drive through the simulated city from --frame's pose.
    #[arg(long)]
    pub live: bool,
    /// Playback speed, 0.25–4 (kept from the last session when not given).
    #[arg(long)]
    pub speed: Option<f32>,
    #[command(subcommand)]
    pub command: Option<Subcommand>,
}

/// A junction branch on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum BranchArg {
    /// Turn left.
    Left,
    /// Go straight on.
    Straight,
    /// Turn right.
    Right,
}

impl BranchArg {
    /// The branch.
    pub fn branch(self) -> deepgoal_core::route::fake::Branch {
        use deepgoal_core::route::fake::Branch;
        match self {
            BranchArg::Left => Branch::Left,
            BranchArg::Straight => Branch::Straight,
            BranchArg::Right => Branch::Right,
        }
    }
}

/// The research pipeline's stages.
#[derive(Debug, clap::Subcommand)]
pub enum Subcommand {
    /// Simulate drives on a road map and write native drive folders.
    Simulate(simulate::SimulateArgs),
    /// What a map holds: road length, junctions by arms and shape, roundabouts, dead ends.
    MapStats(map::MapStatsArgs),
    /// Write a map (a procedural city, say) as an OSM XML file other tools open.
    MapExport(map::MapExportArgs),
    /// Compose a contact sheet of frames from several drives (laser projected on one).
    ContactSheet(contact_sheet::ContactSheetArgs),
    /// Align a drive to its global route with DTW and write the warping path.
    Align(align::AlignArgs),
    /// Prepare a training dataset: route images, labels and k-frame sequences.
    Prepare(prepare::PrepareArgs),
    /// Train a network on a prepared dataset (built with --features train).
    #[cfg(feature = "train")]
    Train(train::TrainArgs),
    /// Run a training recipe's whole chain in a run folder, resumably (built with --features train).
    #[cfg(feature = "train")]
    Reproduce(reproduce::ReproduceArgs),
    /// Run a weight file along a drive: intention masks, or e2e commands.
    Predict(predict::PredictArgs),
    /// Branch-following at junctions: does the intention follow the route it is shown?
    EvalBranches(eval_branches::EvalBranchesArgs),
    /// Intention metrics (IoU, cover_rate, Δyaw) on a dataset's test samples.
    EvalIntention(eval_intention::EvalIntentionArgs),
    /// The paper's experiments in one report: tables, figures and sample panels.
    Eval(eval::EvalArgs),
    /// Generalization: each world of a split (trained on or held out) with every generator.
    EvalWorlds(eval_worlds::EvalWorldsArgs),
    /// Write a drive (or a clip of its frames) as a zip: what the web app opens.
    ZipDrive(pack::ZipDriveArgs),
    /// Rewrite a weight file in another precision (f16 for the web demo's download).
    ConvertWeights(pack::ConvertWeightsArgs),
    /// The GUI's keys as the README's table (Markdown), from the command table.
    Keys,
    /// The per-frame pipeline's time per stage as the GUI plays a drive (probe, dropout, single route).
    BenchEngine(bench_engine::BenchEngineArgs),
    /// The GUI's frame time with every view open on the demo drive (inference excluded).
    BenchGui {
        /// Frames to step through.
        #[arg(long, default_value_t = 60)]
        frames: usize,
        /// First frame.
        #[arg(long, default_value_t = 60)]
        start: usize,
    },
}

/// A bar over `len` steps of a command, with the step's name as its message (drawn only on a
/// terminal; print beside it through `ProgressBar::suspend`).
pub(crate) fn steps_bar(len: u64) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template("[{bar:30}] {pos}/{len} {elapsed} {msg}") {
        bar.set_style(style);
    }
    bar
}

/// Progress of a core stage as terminal bars, one per step (drawn only on a terminal).
#[derive(Default)]
pub(crate) struct Bars {
    bar: std::sync::Mutex<Option<indicatif::ProgressBar>>,
}

impl Bars {
    fn current(&self) -> std::sync::MutexGuard<'_, Option<indicatif::ProgressBar>> {
        self.bar.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// A line on standard error, above the bar while one is drawn.
    #[cfg(feature = "train")]
    pub(crate) fn println(&self, line: &str) {
        match self.current().as_ref() {
            Some(bar) => bar.suspend(|| eprintln!("{line}")),
            None => eprintln!("{line}"),
        }
    }
}

impl deepgoal_core::progress::Progress for Bars {
    fn begin(&self, what: &str, total: u64) {
        let bar = indicatif::ProgressBar::new(total);
        if let Ok(style) =
            indicatif::ProgressStyle::with_template("{prefix:>12} [{bar:40}] {pos}/{len} {elapsed} eta {eta} {msg}")
        {
            bar.set_style(style);
        }
        bar.set_prefix(what.to_string());
        *self.current() = Some(bar);
    }

    fn advance(&self, n: u64) {
        if let Some(bar) = self.current().as_ref() {
            bar.inc(n);
        }
    }

    fn end(&self) {
        if let Some(bar) = self.current().take() {
            bar.finish_and_clear();
        }
    }

    fn skip(&self, done: u64) {
        if let Some(bar) = self.current().as_ref() {
            bar.set_position(done);
            bar.reset_eta();
        }
    }

    fn status(&self, text: &str) {
        if let Some(bar) = self.current().as_ref() {
            bar.set_message(text.to_string());
        }
    }
}

/// Runs one subcommand.
pub fn run(command: Subcommand) -> anyhow::Result<()> {
    match command {
        Subcommand::Simulate(args) => simulate::run(&args),
        Subcommand::MapStats(args) => map::stats(&args),
        Subcommand::MapExport(args) => map::export(&args),
        Subcommand::ContactSheet(args) => contact_sheet::run(&args),
        Subcommand::Align(args) => align::run(&args),
        Subcommand::Prepare(args) => prepare::run(&args),
        #[cfg(feature = "train")]
        Subcommand::Train(args) => train::run(&args),
        #[cfg(feature = "train")]
        Subcommand::Reproduce(args) => reproduce::run(&args),
        Subcommand::Predict(args) => predict::run(&args),
        Subcommand::EvalBranches(args) => eval_branches::run(&args),
        Subcommand::EvalIntention(args) => eval_intention::run(&args),
        Subcommand::Eval(args) => eval::run(&args),
        Subcommand::EvalWorlds(args) => eval_worlds::run(&args),
        Subcommand::ZipDrive(args) => pack::zip_drive(&args),
        Subcommand::ConvertWeights(args) => pack::convert_weights(&args),
        Subcommand::Keys => {
            print!("{}", crate::gui::commands::key_table());
            Ok(())
        }
        Subcommand::BenchEngine(args) => bench_engine::run(&args),
        Subcommand::BenchGui { frames, start } => crate::gui::bench::run(frames, start),
    }
}
