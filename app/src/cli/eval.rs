//! `deepgoal eval`: the paper's experiments on (held-out) drives in one report
//! (`core::eval::report`): the tables in `report.md`, the figures beside it (PNG and SVG),
//! the sample panels. With no arguments: the embedded demo drive and the shipped models.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use deepgoal_core::drive::Drive;
use deepgoal_core::eval::report::markdown::markdown;
use deepgoal_core::eval::report::{ReportModels, evaluate, load_drives};
use deepgoal_core::fsio::write_atomic;
use deepgoal_core::map::{RoadMap, load_map};
use deepgoal_core::net::{E2eNet, Generator, ModelKind, Weights};
use deepgoal_core::route::local::RoadLayer;

/// Arguments of `deepgoal eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Test drives (default: the embedded demo drive).
    #[arg(long, num_args = 1..)]
    pub drives: Vec<PathBuf>,
    /// Their road map (.osm/.osm.pbf or builtin:grid; default with the demo drive: the
    /// embedded Helsinki extract). Without one there is no junction table.
    #[arg(long)]
    pub map: Option<String>,
    /// Models to evaluate, from the shipped weights.
    #[arg(long, value_delimiter = ',', default_value = "basic,lstm,pix2pix,e2e")]
    pub models: Vec<String>,
    /// Weight files instead of the shipped ones (each replaces the shipped file of its kind).
    #[arg(long, num_args = 1..)]
    pub weights: Vec<PathBuf>,
    /// Evaluate every N-th frame (the time-delay section always takes consecutive frames).
    #[arg(long, default_value_t = 2)]
    pub every: usize,
    /// Seed of the offsets and of inference dropout.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Report folder.
    #[arg(long, default_value = "report")]
    pub out: PathBuf,
}

/// The weight files to evaluate: the shipped ones named by `--models`, each replaced by a
/// `--weights` file of its kind; each with where it came from.
fn models(args: &EvalArgs) -> anyhow::Result<ReportModels> {
    load_models(&args.models, &args.weights)
}

/// The shipped weights named in `names`, each replaced by a file of `files` of its kind; each
/// with where it came from.
pub(crate) fn load_models(names: &[String], files: &[PathBuf]) -> anyhow::Result<ReportModels> {
    let mut weights: Vec<(String, Weights)> = Vec::new();
    for name in names {
        let w = crate::demo::shipped_weights(name).with_context(|| format!("no shipped weights named {name}"))??;
        weights.push((format!("assets/weights/{name}.safetensors"), w));
    }
    for path in files {
        let w = Weights::read(path)?;
        weights.retain(|(_, v)| v.kind != w.kind);
        weights.push((path.display().to_string(), w));
    }
    let mut models = ReportModels { generators: Vec::new(), e2e: None };
    for (source, w) in &weights {
        match w.kind {
            ModelKind::E2e => models.e2e = Some((E2eNet::from_weights(w)?, source.clone())),
            _ => models.generators.push((Generator::from_weights(w)?, source.clone())),
        }
    }
    models.generators.sort_by_key(|(g, _)| g.kind() as u8);
    Ok(models)
}

/// Drives with the names the report gives them.
type NamedDrives = Vec<(String, Drive)>;

/// The drives (named as the report names them) and their map: the embedded demo drive and
/// its map when no drive is given.
fn drives(args: &EvalArgs) -> anyhow::Result<(NamedDrives, Option<RoadMap>)> {
    if args.drives.is_empty() {
        let map = match &args.map {
            Some(m) => load_map(m)?,
            None => crate::demo::demo_map()?,
        };
        return Ok((vec![("demo drive (embedded)".into(), crate::demo::demo_drive_with_labels(None)?)], Some(map)));
    }
    let drives =
        args.drives.iter().map(|p| Ok((p.display().to_string(), Drive::open(p)?))).collect::<anyhow::Result<_>>()?;
    Ok((drives, args.map.as_deref().map(load_map).transpose()?))
}

/// Runs `deepgoal eval`.
pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    let models = models(args)?;
    let config = models.config()?;
    let (drives, map) = drives(args)?;
    let roads = map.as_ref().map_or_else(RoadLayer::empty, RoadLayer::new);
    // An unwritable --out fails now, not after the evaluation.
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let bars = super::Bars::default();
    let tests = load_drives(drives, args.every, &config, &bars)?;
    let report = evaluate(&tests, &models, map.as_ref(), &roads, args.seed, &bars)?;
    crate::figures::report_figures(&args.out, &report, map.as_ref())?;
    report.write_panels(&args.out)?;
    let command: String = std::env::args().skip(2).map(|a| format!(" {a}")).collect();
    let md = markdown(&report, &command, started.elapsed().as_secs_f64());
    let path = args.out.join("report.md");
    write_atomic(&path, md.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    println!("wrote {} ({:.0} s)", path.display(), started.elapsed().as_secs_f64());
    Ok(())
}
