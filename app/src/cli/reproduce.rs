//! `deepgoal reproduce` (feature `train`): a training recipe's whole chain in a run folder,
//! resumable and skipping what is up to date (`core::recipe`).

use std::path::PathBuf;

use clap::Args;
use deepgoal_core::recipe::Recipe;
use deepgoal_core::recipe::reproduce::{DeviceChoice, Machine, reproduce};

/// Arguments of `deepgoal reproduce`.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// The recipe (TOML), e.g. recipes/smoke.toml.
    #[arg(long)]
    pub recipe: PathBuf,
    /// The run folder: drives, datasets, models, stage records, run.log, report.md.
    #[arg(long)]
    pub out: PathBuf,
    /// Where training runs: auto (cuda when present), cpu or cuda.
    #[arg(long, default_value = "cpu")]
    pub device: DeviceChoice,
    /// libtorch threads.
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Runs `deepgoal reproduce`.
pub fn run(args: &ReproduceArgs) -> anyhow::Result<()> {
    let recipe = Recipe::read(&args.recipe)?;
    let machine = Machine { device: args.device, threads: args.threads };
    let started = std::time::Instant::now();
    let bars = super::Bars::default();
    reproduce(&recipe, &args.out, &machine, &bars, &mut |line| bars.println(line))?;
    println!("{}: done in {:.0} s", args.out.display(), started.elapsed().as_secs_f64());
    Ok(())
}
