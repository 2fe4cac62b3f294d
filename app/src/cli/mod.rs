//! The headless subcommands.

mod align;
mod contact_sheet;
mod eval_branches;
mod eval_intention;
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
    #[command(subcommand)]
    pub command: Option<Command>,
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
    }
}
