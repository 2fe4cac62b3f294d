//! The headless subcommands.

mod align;
mod contact_sheet;
mod eval;
mod eval_branches;
mod eval_intention;
mod pack;
mod predict;
mod prepare;
mod simulate;

pub use simulate::load_map;
#[cfg(feature = "train")]
mod train;

use clap::{Parser, Subcommand};
use std::path::PathBuf;

/// DeepGoal: driving intention from human demonstration.
#[derive(Debug, Parser)]
#[command(name = "deepgoal", version, about)]
pub struct Cli {
    /// Drive folder to open in the GUI (default: the embedded demo drive).
    #[arg(long)]
    pub drive: Option<PathBuf>,
    /// Road map of that drive (.osm/.osm.pbf or builtin:grid): roads under the route, as the
    /// network was trained with.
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
    #[command(subcommand)]
    pub command: Option<Command>,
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
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate drives on a road map and write native drive folders.
    Simulate(simulate::SimulateArgs),
    /// Compose a contact sheet of frames from several drives (laser projected on one).
    ContactSheet(contact_sheet::ContactSheetArgs),
    /// Align a drive to its global route with DTW and write the warping path.
    Align(align::AlignArgs),
    /// Prepare a training dataset: route images, labels and k-frame sequences.
    Prepare(prepare::PrepareArgs),
    /// Train a network on a prepared dataset (built with --features train).
    #[cfg(feature = "train")]
    Train(train::TrainArgs),
    /// Run a weight file along a drive: intention masks, or e2e commands.
    Predict(predict::PredictArgs),
    /// Branch-following at junctions: does the intention follow the route it is shown?
    EvalBranches(eval_branches::EvalBranchesArgs),
    /// Intention metrics (IoU, cover_rate, Δyaw) on a dataset's test samples.
    EvalIntention(eval_intention::EvalIntentionArgs),
    /// The paper's experiments in one report: tables, figures and sample panels.
    Eval(eval::EvalArgs),
    /// Write a drive (or a clip of its frames) as a zip: what the web app opens.
    ZipDrive(pack::ZipDriveArgs),
    /// Rewrite a weight file in another precision (f16 for the web demo's download).
    ConvertWeights(pack::ConvertWeightsArgs),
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

/// Runs one subcommand.
pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Simulate(args) => simulate::run(&args),
        Command::ContactSheet(args) => contact_sheet::run(&args),
        Command::Align(args) => align::run(&args),
        Command::Prepare(args) => prepare::run(&args),
        #[cfg(feature = "train")]
        Command::Train(args) => train::run(&args),
        Command::Predict(args) => predict::run(&args),
        Command::EvalBranches(args) => eval_branches::run(&args),
        Command::EvalIntention(args) => eval_intention::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::ZipDrive(args) => pack::zip_drive(&args),
        Command::ConvertWeights(args) => pack::convert_weights(&args),
        Command::BenchGui { frames, start } => crate::gui::bench::run(frames, start),
    }
}
