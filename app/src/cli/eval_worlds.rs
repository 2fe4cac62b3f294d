//! `deepgoal eval-worlds`: generalization across the worlds of a split
//! (`recipes/worlds.toml`): each world's evaluation drives are simulated once (kept under
//! `OUT/drives/WORLD/`, so a rerun or a run with other weights reuses them), then every
//! generator's IoU, cover, Δyaw and branch-following with dropout off and on are measured
//! beside the demonstration's ceiling (`core::eval::report::worlds`), into `worlds.md` and
//! `worlds.csv`.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use deepgoal_core::eval::report::worlds::{CSV_HEADER, WorldsEval, csv_rows, markdown_table, shapes_table};
use deepgoal_core::fsio::write_atomic;
use deepgoal_core::sim::split::{Role, WorldEntry, WorldSplit};

/// Arguments of `deepgoal eval-worlds`.
#[derive(Debug, Args)]
pub struct EvalWorldsArgs {
    /// The split of worlds.
    #[arg(long, default_value = "recipes/worlds.toml")]
    pub split: PathBuf,
    /// Output folder: `drives/WORLD/`, `worlds.md`, `worlds.csv`.
    #[arg(long)]
    pub out: PathBuf,
    /// Only these worlds (repeatable; default: every world of the split).
    #[arg(long = "world", value_name = "NAME")]
    pub worlds: Vec<String>,
    /// Only the held-out worlds.
    #[arg(long)]
    pub held_out: bool,
    /// Generators to evaluate, from the shipped weights.
    #[arg(long, value_delimiter = ',', default_value = "basic,lstm,pix2pix")]
    pub models: Vec<String>,
    /// Weight files instead of the shipped ones (each replaces the shipped file of its kind).
    #[arg(long, num_args = 1..)]
    pub weights: Vec<PathBuf>,
    /// Evaluate every N-th frame for the intention metrics.
    #[arg(long, default_value_t = 5)]
    pub every: usize,
    /// Seed of inference dropout.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// The worlds the arguments pick, in the split's order.
fn chosen<'a>(split: &'a WorldSplit, args: &EvalWorldsArgs) -> anyhow::Result<Vec<&'a WorldEntry>> {
    if let Some(unknown) = args.worlds.iter().find(|n| !split.worlds.iter().any(|w| &w.name == *n)) {
        let names: Vec<&str> = split.worlds.iter().map(|w| w.name.as_str()).collect();
        bail!("--world {unknown}: not in {} (its worlds: {})", args.split.display(), names.join(", "));
    }
    Ok(split
        .worlds
        .iter()
        .filter(|w| args.worlds.is_empty() || args.worlds.contains(&w.name))
        .filter(|w| !args.held_out || w.role == Role::HeldOut)
        .collect())
}

/// Runs `deepgoal eval-worlds`.
pub fn run(args: &EvalWorldsArgs) -> anyhow::Result<()> {
    let split = WorldSplit::read(&args.split)?;
    let worlds = chosen(&split, args)?;
    let models = super::eval::load_models(&args.models, &args.weights)?;
    let generators: Vec<_> = models.generators.iter().map(|(g, _)| g).collect();
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let bars = super::Bars::default();
    let drives_dir = args.out.join("drives");
    let eval =
        WorldsEval { split: &split, drives: &split.eval, drives_dir: &drives_dir, every: args.every, seed: args.seed };
    let rows = eval.evaluate(&worlds, &generators, &bars, &mut |name, world_rows, seconds| {
        print!("{}", markdown_table(world_rows).lines().skip(2).map(|l| format!("{l}\n")).collect::<String>());
        eprintln!("{name}: {seconds:.0} s");
    })?;
    let command: String = std::env::args().skip(1).map(|a| format!(" {a}")).collect();
    let sources: Vec<String> = models.generators.iter().map(|(g, s)| format!("{}: {s}", g.kind())).collect();
    let md = format!(
        "# Worlds\n\n`deepgoal{command}`\n\nWeights: {}.\n\n{}\n## Branch-following by junction shape\n\n{}",
        sources.join(", "),
        markdown_table(&rows),
        shapes_table(&rows)
    );
    let path = args.out.join("worlds.md");
    write_atomic(&path, md.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    let csv = format!("{CSV_HEADER}\n{}", csv_rows(&rows));
    let path = args.out.join("worlds.csv");
    write_atomic(&path, csv.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    println!("wrote {} and worlds.csv", args.out.join("worlds.md").display());
    Ok(())
}
