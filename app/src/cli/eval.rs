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

#[cfg(test)]
mod tests {
    use deepgoal_core::eval::report::EvalDrive;
    use deepgoal_core::net::generator::Encoded;
    use deepgoal_core::net::input::{image_planes, intention_mask};
    use deepgoal_core::route::align::{Source, Window, align_drive};
    use deepgoal_core::route::local::{LocalRouteConfig, RouteOffset, frame_route_image};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// `eval`'s masks, built from the pipeline's frame pieces, are what its own composition
    /// made before (kept here): the recorded route displaced frame by frame, dropout off and
    /// seeded, for a model with a window and one without, on the demo drive.
    #[test]
    fn evals_masks_are_what_its_own_composition_made() {
        let map = crate::demo::demo_map().unwrap();
        let roads = RoadLayer::new(&map);
        let offset = |f: usize| RouteOffset {
            dx_m: 0.3 * (f % 3) as f64,
            dy_m: -0.2 * (f % 2) as f64,
            dyaw_rad: 0.01 * (f % 5) as f64,
        };
        let frame_rng = |seed: u64, salt: u64, f: usize| {
            ChaCha8Rng::seed_from_u64(seed ^ salt ^ (f as u64).wrapping_mul(0x9e37_79b9))
        };
        let frames = [0, 1, 2, 3, 40, 41, 90];
        for name in ["lstm", "basic"] {
            let generator = Generator::from_weights(&crate::demo::shipped_weights(name).unwrap().unwrap()).unwrap();
            let config = generator.config().clone();
            let test = EvalDrive::load("demo".into(), crate::demo::demo_drive().unwrap(), 30, &config).unwrap();
            let drive = &test.drive;
            let alignment = align_drive(drive, Source::Poses, Window::Full, 1.0).unwrap();
            let k = generator.window();
            for dropout in [None, Some(5)] {
                let masks = test.masks_at(&frames, &generator, &roads, &offset, dropout).unwrap();
                for (&t, mask) in frames.iter().zip(&masks) {
                    // The old composition: route image, camera planes ++ route planes, encode
                    // each frame with its own seed, the window's bottleneck, decode.
                    let encoded: Vec<Encoded> = (t.saturating_sub(k - 1)..=t)
                        .map(|f| {
                            let route = frame_route_image(
                                &roads,
                                &alignment,
                                drive,
                                f,
                                &offset(f),
                                &LocalRouteConfig::default(),
                            )
                            .unwrap();
                            let input = test.cameras[f].concat(&image_planes(&route, &config));
                            let mut r = dropout.map(|seed| frame_rng(seed, 0x5eed_e7c0, f));
                            generator.encode(&input, r.as_mut())
                        })
                        .collect();
                    let window: Vec<&Encoded> = encoded.iter().collect();
                    let bottleneck = generator.temporal_bottleneck(&window);
                    let mut r = dropout.map(|seed| frame_rng(seed, 0xdec0_de00, t));
                    let probability = generator.decode(&encoded[encoded.len() - 1], &bottleneck, r.as_mut());
                    let old = intention_mask(&probability, drive.camera().width(), drive.camera().height());
                    assert!(*mask == old, "{name}, frame {t}, dropout {dropout:?}: the masks differ");
                }
                assert!(masks.iter().any(|m| m.pixels().any(|p| p.0[0] != 0)), "{name}: some intention predicted");
            }
        }
    }
}
