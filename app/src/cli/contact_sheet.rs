//! `deepgoal contact-sheet`: frames from several drives in one PNG, the laser projected on one.

use anyhow::{Context, bail};
use clap::Args;
use deepgoal_core::drive::Drive;
use image::{Rgb, RgbImage, imageops};
use std::path::PathBuf;

/// Arguments of `deepgoal contact-sheet`.
#[derive(Debug, Args)]
pub struct ContactSheetArgs {
    /// Drive folders.
    #[arg(required = true)]
    pub drives: Vec<PathBuf>,
    /// Frames taken from each drive, evenly spaced.
    #[arg(long, default_value_t = 2)]
    pub per_drive: usize,
    /// Tiles per row.
    #[arg(long, default_value_t = 3)]
    pub columns: u32,
    /// Output PNG.
    #[arg(long)]
    pub out: PathBuf,
}

/// Colour for a laser range: near red, far blue.
fn range_colour(range_m: f64) -> Rgb<u8> {
    let t = (range_m / 40.0).clamp(0.0, 1.0);
    Rgb([(255.0 * (1.0 - t)) as u8, (255.0 * (1.0 - (2.0 * t - 1.0).abs())) as u8, (255.0 * t) as u8])
}

/// Runs `deepgoal contact-sheet`.
pub fn run(args: &ContactSheetArgs) -> anyhow::Result<()> {
    let mut tiles: Vec<RgbImage> = Vec::new();
    for (d, path) in args.drives.iter().enumerate() {
        let drive = Drive::open(path)?;
        let n = drive.len();
        for k in 0..args.per_drive {
            let i = ((k as f64 + 0.5) / args.per_drive as f64 * n as f64) as usize;
            let i = i.min(n - 1);
            let mut image = drive.frame_image(i)?;
            if d == 0
                && k == 0
                && let Some(scan) = drive.laser_scan(i)?
            {
                let camera = drive.camera();
                for p in scan.points_vehicle(drive.laser()) {
                    if let Some(uv) = camera.project_in_image(&p) {
                        let range = (p - camera.centre()).norm();
                        image.put_pixel(uv.x as u32, uv.y as u32, range_colour(range));
                    }
                }
            }
            tiles.push(image);
        }
    }
    let Some(first) = tiles.first() else { bail!("no frames") };
    let (tw, th) = (first.width() / 2, first.height() / 2);
    let rows = (tiles.len() as u32).div_ceil(args.columns);
    let mut sheet =
        RgbImage::from_pixel(tw * args.columns + 2 * (args.columns + 1), th * rows + 2 * (rows + 1), Rgb([20, 20, 20]));
    for (i, tile) in tiles.iter().enumerate() {
        let small = imageops::resize(tile, tw, th, imageops::FilterType::Triangle);
        let (c, r) = (i as u32 % args.columns, i as u32 / args.columns);
        imageops::replace(&mut sheet, &small, i64::from(2 + c * (tw + 2)), i64::from(2 + r * (th + 2)));
    }
    sheet.save(&args.out).with_context(|| format!("writing {}", args.out.display()))?;
    eprintln!("{} frames -> {}", tiles.len(), args.out.display());
    Ok(())
}
