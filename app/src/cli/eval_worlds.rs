//! `deepgoal eval-worlds`: generalization across the worlds of a split
//! (`recipes/worlds.toml`): each world's evaluation drives are simulated once (kept under
//! `OUT/drives/WORLD/`, so a rerun or a run with other weights reuses them), then every
//! generator's IoU, cover, Δyaw and branch-following with dropout off and on are measured
//! beside the demonstration's ceiling (`core::eval::report::worlds`), into `worlds.md` and
//! `worlds.csv`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use deepgoal_core::drive::Drive;
use deepgoal_core::eval::report::load_drives;
use deepgoal_core::eval::report::worlds::{CSV_HEADER, WorldRow, csv_rows, evaluate_world, markdown_table};
use deepgoal_core::fsio::write_atomic;
use deepgoal_core::route::local::RoadLayer;
use deepgoal_core::sim::split::{Role, WorldEntry, WorldSplit};
use deepgoal_core::sim::world::World;
use deepgoal_core::sim::{Scenario, SimConfig};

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

/// The world's evaluation drives under `dir`, simulating the ones not there yet (each drive
/// folder is written whole or not at all, so a killed run resumes at the drive it was on).
fn world_drives(split: &WorldSplit, entry: &WorldEntry, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let maps = split.load(entry).map_err(anyhow::Error::msg)?;
    let scenario: Scenario = split.eval.scenario.parse().map_err(anyhow::Error::msg)?;
    let config = SimConfig::default();
    let plan = deepgoal_core::sim::plan_drives(
        &maps.routes,
        scenario,
        split.eval.drives,
        split.eval.seed,
        Some(split.eval.frames),
        None,
    )?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut world = None;
    let mut folders = Vec::new();
    for spec in &plan {
        let folder = dir.join(&spec.name);
        if !folder.join("drive.toml").is_file() {
            let world = world.get_or_insert_with(|| World::build(&maps.full, &config.world, split.eval.seed));
            eprintln!("{}: simulating {} ({} frames)", entry.name, spec.name, split.eval.frames);
            deepgoal_core::sim::simulate_drive(world, &maps.routes, &config, spec, &folder, &mut |_, _| {})?;
        }
        folders.push(folder);
    }
    Ok(folders)
}

/// Runs `deepgoal eval-worlds`.
pub fn run(args: &EvalWorldsArgs) -> anyhow::Result<()> {
    let split = WorldSplit::read(&args.split)?;
    let worlds = chosen(&split, args)?;
    let models = super::eval::load_models(&args.models, &args.weights)?;
    let config = models.config()?;
    let generators: Vec<_> = models.generators.iter().map(|(g, _)| g).collect();
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let bars = super::Bars::default();
    let mut rows: Vec<WorldRow> = Vec::new();
    for entry in worlds {
        let started = std::time::Instant::now();
        let folders = world_drives(&split, entry, &args.out.join("drives").join(&entry.name))?;
        let drives = folders
            .iter()
            .map(|p| {
                Ok((format!("{}/{}", entry.name, p.file_name().unwrap_or_default().to_string_lossy()), Drive::open(p)?))
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        let tests = load_drives(drives, args.every, &config, &bars)?;
        let maps = split.load(entry).map_err(anyhow::Error::msg)?;
        let roads = RoadLayer::new(&maps.full);
        let held_out = entry.role == Role::HeldOut;
        let world_rows = evaluate_world(&entry.name, held_out, &tests, &generators, &maps.full, &roads, args.seed)?;
        print!("{}", markdown_table(&world_rows).lines().skip(2).map(|l| format!("{l}\n")).collect::<String>());
        eprintln!("{}: {:.0} s", entry.name, started.elapsed().as_secs_f64());
        rows.extend(world_rows);
    }
    let command: String = std::env::args().skip(1).map(|a| format!(" {a}")).collect();
    let sources: Vec<String> = models.generators.iter().map(|(g, s)| format!("{}: {s}", g.kind())).collect();
    let md =
        format!("# Worlds\n\n`deepgoal{command}`\n\nWeights: {}.\n\n{}", sources.join(", "), markdown_table(&rows));
    let path = args.out.join("worlds.md");
    write_atomic(&path, md.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    let csv = format!("{CSV_HEADER}\n{}", csv_rows(&rows));
    let path = args.out.join("worlds.csv");
    write_atomic(&path, csv.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    println!("wrote {} and worlds.csv", args.out.join("worlds.md").display());
    Ok(())
}
