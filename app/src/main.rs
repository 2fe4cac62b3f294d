//! `deepgoal`: the DeepGoal GUI when run without a subcommand, the research pipeline with one.

mod cli;
mod demo;
mod gui;
mod overlay;

use clap::Parser;

fn main() -> anyhow::Result<()> {
    let args = cli::Cli::parse();
    match args.command {
        None => gui::run(gui::Start {
            drive: args.drive,
            map: args.map,
            frame: args.frame,
            branch: args.branch.map(cli::BranchArg::branch),
            weights: args.weights,
            live: args.live,
        }),
        Some(command) => cli::run(command),
    }
}
