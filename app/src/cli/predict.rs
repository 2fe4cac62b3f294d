//! `deepgoal predict`: runs a weight file along a drive through the per-frame pipeline
//! (`deepgoal_core::pipeline`, the portable engine) and writes the intention mask of every frame
//! (PNG, camera resolution), or for e2e weights the command CSV.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use clap::Args;
use deepgoal_core::drive::Drive;
use deepgoal_core::fsio::write_atomic;
use deepgoal_core::motion::{human_curvature, speed_mps};
use deepgoal_core::net::data::COMMAND_LOOKAHEAD_M as E2E_LOOKAHEAD_M;
use deepgoal_core::net::e2e::MIN_CURVATURE_SPEED_MPS;
use deepgoal_core::net::{ModelKind, Weights};
use deepgoal_core::pipeline::{Models, Options, Pipeline, RouteChoice, threshold};
use deepgoal_core::route::align::Source;
use image::ImageFormat;
use indicatif::{ProgressBar, ProgressStyle};

use deepgoal_core::map::load_map;

/// Arguments of `deepgoal predict`.
#[derive(Debug, Args)]
pub struct PredictArgs {
    /// The drive folder.
    #[arg(long)]
    pub drive: PathBuf,
    /// A weight file (basic, lstm, pix2pix or e2e).
    #[arg(long)]
    pub weights: PathBuf,
    /// Output folder: NNNNNN.png masks, or commands.csv for e2e weights.
    #[arg(long)]
    pub out: PathBuf,
    /// Road map drawn under the route images (as in `prepare`).
    #[arg(long)]
    pub map: Option<String>,
    /// Track aligned to the route.
    #[arg(long, default_value = "poses")]
    pub source: Source,
}

/// Runs `deepgoal predict`.
pub fn run(args: &PredictArgs) -> anyhow::Result<()> {
    let weights = Weights::read(&args.weights)?;
    let drive = Arc::new(Drive::open(&args.drive)?);
    let map = args.map.as_deref().map(load_map).transpose()?.map(Arc::new);
    let mut models = Models::default();
    let kind = models.load(&weights)?;
    let options = Options { source: args.source, junctions: false, ..Options::default() };
    let mut pipeline = Pipeline::with_options(drive.clone(), map, models, &options);
    if let Some(e) = pipeline.route_error() {
        anyhow::bail!("aligning {}: {e}", args.drive.display());
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let bar = ProgressBar::new(drive.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("   predict [{bar:40}] {pos}/{len} frames {per_sec} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let route = RouteChoice::Recorded;
    let frame_error = |t: usize, e: String| anyhow::anyhow!("{}: frame {t}: {e}", args.drive.display());
    if kind == ModelKind::E2e {
        let mut csv = String::from("frame,speed_mps,yaw_rate_rad_s,curvature_per_m,human_curvature_per_m\n");
        let mut errors = Vec::new();
        for t in 0..drive.len() {
            let command = pipeline.e2e_command(t, &route).map_err(|e| frame_error(t, e))?.context("no e2e net")?;
            // The demonstrated curvature over the same lookahead as the e2e training target.
            let human = human_curvature(drive.poses(), t, E2E_LOOKAHEAD_M);
            let predicted = command.curvature_per_m();
            let moving = speed_mps(drive.poses(), t).is_some_and(|v| v >= f64::from(MIN_CURVATURE_SPEED_MPS));
            if let (Some(k), Some(h), true) = (predicted, human, moving) {
                errors.push((f64::from(k) - h).abs());
            }
            let show = |k: Option<f64>| k.map_or(String::new(), |k| k.to_string());
            csv.push_str(&format!(
                "{t},{},{},{},{}\n",
                command.speed_mps,
                command.yaw_rate_rad_s,
                show(predicted.map(f64::from)),
                show(human)
            ));
            bar.inc(1);
        }
        if !errors.is_empty() {
            errors.sort_by(f64::total_cmp);
            let mean = errors.iter().sum::<f64>() / errors.len() as f64;
            println!(
                "e2e curvature error over {} moving frames: mean {mean:.4} 1/m, median {:.4} 1/m",
                errors.len(),
                errors[errors.len() / 2]
            );
        }
        let path = args.out.join("commands.csv");
        write_atomic(&path, csv.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    } else {
        for t in 0..drive.len() {
            let intention = pipeline.intention(t, &route).map_err(|e| frame_error(t, e))?.context("no generator")?;
            let mask = threshold(&intention.probability);
            let mut bytes = std::io::Cursor::new(Vec::new());
            mask.write_to(&mut bytes, ImageFormat::Png)?;
            let path = args.out.join(format!("{t:06}.png"));
            write_atomic(&path, bytes.get_ref()).with_context(|| format!("writing {}", path.display()))?;
            bar.inc(1);
        }
    }
    bar.finish();
    println!("{} frames of {} predicted into {}", drive.len(), args.drive.display(), args.out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use deepgoal_core::net::input::{generator_input, image_planes, intention_mask};
    use deepgoal_core::net::stream::{StreamingE2e, StreamingGenerator};
    use deepgoal_core::net::{E2eNet, Generator};
    use deepgoal_core::route::align::{Source, Window, align_drive};
    use deepgoal_core::route::local::{LocalRouteConfig, RoadLayer, RouteOffset, frame_route_image};

    use super::*;

    /// `predict` through the pipeline writes what its own loop wrote before (that loop, kept
    /// here): the same masks and the same e2e commands along the demo drive.
    #[test]
    fn the_pipeline_predicts_what_predicts_own_loop_did() {
        let drive = Arc::new(crate::demo::demo_drive().unwrap());
        let map = crate::demo::demo_map().unwrap();
        let alignment = align_drive(&drive, Source::Poses, Window::Full, 1.0).unwrap();
        let roads = RoadLayer::new(&map);
        let config = LocalRouteConfig::default();
        let images = |f: usize| {
            let camera = drive.frame_image(f).unwrap();
            let route = frame_route_image(&roads, &alignment, &drive, f, &RouteOffset::default(), &config).unwrap();
            Ok::<_, String>((camera, route))
        };
        let (w, h) = (drive.camera().width(), drive.camera().height());
        let options = Options { junctions: false, ..Options::default() };
        let map = Some(Arc::new(map.clone()));
        let frames = [0, 1, 2, 3, 4, 5, 40, 41, 90, 12, 13];

        let lstm = Generator::from_weights(&crate::demo::shipped_weights("lstm").unwrap().unwrap()).unwrap();
        let (kind, net) = (lstm.kind(), lstm.config().clone());
        let mut old = StreamingGenerator::new(lstm.clone());
        let models = Models { generator: Some(lstm), e2e: None };
        let mut pipeline = Pipeline::with_options(drive.clone(), map.clone(), models, &options);
        for t in frames {
            let probability = old
                .predict(t, |f| images(f).map(|(camera, route)| generator_input(kind, &net, &camera, &route)))
                .unwrap();
            let new = pipeline.intention(t, &RouteChoice::Recorded).unwrap().unwrap();
            assert!(intention_mask(&probability, w, h) == threshold(&new.probability), "frame {t}");
        }

        let e2e = E2eNet::from_weights(&crate::demo::shipped_weights("e2e").unwrap().unwrap()).unwrap();
        let net = e2e.config().clone();
        let mut old = StreamingE2e::new(e2e.clone());
        let models = Models { generator: None, e2e: Some(e2e) };
        let mut pipeline = Pipeline::with_options(drive.clone(), map, models, &options);
        for t in frames {
            let command = old
                .predict(t, |f| {
                    images(f).map(|(camera, route)| (image_planes(&camera, &net), image_planes(&route, &net)))
                })
                .unwrap();
            let new = pipeline.e2e_command(t, &RouteChoice::Recorded).unwrap().unwrap();
            assert_eq!((command.speed_mps, command.yaw_rate_rad_s), (new.speed_mps, new.yaw_rate_rad_s), "frame {t}");
        }
    }
}
