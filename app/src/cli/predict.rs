//! `deepgoal predict`: runs a weight file along a drive with the portable engine and writes the
//! intention mask of every frame (PNG, camera resolution), or for e2e weights the command CSV.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use deepgoal_core::drive::Drive;
use deepgoal_core::fsio::write_atomic;
use deepgoal_core::motion::{human_curvature, speed_mps};
use deepgoal_core::net::data::COMMAND_LOOKAHEAD_M as E2E_LOOKAHEAD_M;
use deepgoal_core::net::e2e::MIN_CURVATURE_SPEED_MPS;
use deepgoal_core::net::input::{generator_input, image_planes, intention_mask};
use deepgoal_core::net::stream::{StreamingE2e, StreamingGenerator};
use deepgoal_core::net::{E2eNet, Generator, ModelKind, Weights};
use deepgoal_core::route::align::{Source, Window, align_drive};
use deepgoal_core::route::local::{LocalRouteConfig, RoadLayer, RouteOffset, frame_route_image};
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
    let drive = Drive::open(&args.drive)?;
    let alignment = align_drive(&drive, args.source, Window::Full, 1.0)
        .with_context(|| format!("aligning {}", args.drive.display()))?;
    let roads = match &args.map {
        Some(spec) => RoadLayer::new(&load_map(spec)?),
        None => RoadLayer::empty(),
    };
    let route_config = LocalRouteConfig::default();
    let (width, height) = (drive.camera().width(), drive.camera().height());
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let images = |f: usize| -> anyhow::Result<_> {
        let camera = drive.frame_image(f)?;
        let route = frame_route_image(&roads, &alignment, &drive, f, &RouteOffset::default(), &route_config)?;
        Ok((camera, route))
    };
    let bar = ProgressBar::new(drive.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("   predict [{bar:40}] {pos}/{len} frames {per_sec} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    if weights.kind == ModelKind::E2e {
        let net = E2eNet::from_weights(&weights)?;
        let config = net.config().clone();
        let mut stream = StreamingE2e::new(net);
        let mut csv = String::from("frame,speed_mps,yaw_rate_rad_s,curvature_per_m,human_curvature_per_m\n");
        let mut errors = Vec::new();
        for t in 0..drive.len() {
            let command = stream.predict(t, |f| {
                let (camera, route) = images(f)?;
                Ok::<_, anyhow::Error>((image_planes(&camera, &config), image_planes(&route, &config)))
            })?;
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
        let generator = Generator::from_weights(&weights)?;
        let (kind, config) = (generator.kind(), generator.config().clone());
        let mut stream = StreamingGenerator::new(generator);
        for t in 0..drive.len() {
            let probability = stream.predict(t, |f| {
                let (camera, route) = images(f)?;
                Ok::<_, anyhow::Error>(generator_input(kind, &config, &camera, &route))
            })?;
            let mask = intention_mask(&probability, width, height);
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
