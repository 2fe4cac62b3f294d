//! The headless subcommands.

mod contact_sheet;
mod simulate;

use clap::{Parser, Subcommand};
use std::path::PathBuf;

/// DeepGoal: driving intention from human demonstration.
#[derive(Debug, Parser)]
#[command(name = "deepgoal", version, about)]
pub struct Cli {
    /// Drive folder to open in the GUI (default: the embedded demo drive).
    #[arg(long, global = true)]
    pub drive: Option<PathBuf>,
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
}

/// Runs one subcommand.
pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Simulate(args) => simulate::run(&args),
        Command::ContactSheet(args) => contact_sheet::run(&args),
    }
}
