//! `deepgoal`: the DeepGoal GUI when run without a subcommand, the research pipeline with one.

mod cli;
mod demo;
mod gui;
mod overlay;

use clap::Parser;

fn main() -> anyhow::Result<()> {
    let args = cli::Cli::parse();
    match args.command {
        None => gui::run(args.drive, args.map),
        Some(command) => cli::run(command),
    }
}
