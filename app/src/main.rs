//! `deepgoal`: the DeepGoal GUI when run without a subcommand, the research pipeline with one.
//! Compiled to wasm32 it is the web demo: the same GUI, started by [`web::start`].

#[cfg(not(target_arch = "wasm32"))]
mod cli;
#[cfg(not(target_arch = "wasm32"))]
mod demo;
#[cfg(not(target_arch = "wasm32"))]
mod figures;
mod gui;
#[cfg(target_arch = "wasm32")]
mod web;

#[cfg(not(target_arch = "wasm32"))]
fn main() -> anyhow::Result<()> {
    use clap::Parser;
    let args = cli::Cli::parse();
    match args.command {
        None => gui::run(gui::Start {
            drive: args.drive,
            map: args.map,
            frame: args.frame,
            branch: args.branch.map(cli::BranchArg::branch),
            weights: args.weights,
            live: args.live,
            speed: args.speed,
        }),
        Some(command) => cli::run(command),
    }
}

#[cfg(target_arch = "wasm32")]
fn main() {
    web::start();
}
