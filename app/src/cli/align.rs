//! `deepgoal align`: DTW of a drive against its global route, written as the warping path.

use anyhow::Context;
use clap::Args;
use deepgoal_core::drive::Drive;
use deepgoal_core::fsio::write_atomic;
use deepgoal_core::route::align::{DriveAlignment, Source, Window, align_drive, alignment_error_m};
use std::fmt::Write as _;
use std::path::PathBuf;

/// Arguments of `deepgoal align`.
#[derive(Debug, Args)]
pub struct AlignArgs {
    /// Drive folder (native or KITTI raw).
    #[arg(long)]
    pub drive: PathBuf,
    /// Track aligned to the route: poses | gps (gps also aligns the poses and compares).
    #[arg(long, default_value = "poses")]
    pub source: Source,
    /// Half-width of the Sakoe–Chiba band, route points (default: the full matrix).
    #[arg(long)]
    pub window: Option<usize>,
    /// Spacing of the discretized route, metres.
    #[arg(long, default_value_t = 1.0)]
    pub spacing: f64,
    /// Warping path CSV: pose_index,route_index,distance_m (pose_index counts GPS fixes with
    /// `--source gps`).
    #[arg(long)]
    pub out: PathBuf,
}

/// The warping path as CSV text.
fn path_csv(a: &DriveAlignment) -> String {
    let mut csv = String::from("pose_index,route_index,distance_m\n");
    for (&(i, j), w) in a.alignment.path.iter().zip(&a.alignment.step_m) {
        // Writing to a String cannot fail.
        let _ = writeln!(csv, "{i},{j},{w}");
    }
    csv
}

/// Runs `deepgoal align`.
pub fn run(args: &AlignArgs) -> anyhow::Result<()> {
    let steps = if args.source == Source::Gps { 4 } else { 3 };
    let bar = super::steps_bar(steps);
    bar.set_message("opening the drive");
    let drive = Drive::open(&args.drive).with_context(|| format!("opening drive {}", args.drive.display()))?;
    bar.inc(1);
    bar.set_message(format!("DTW of the {} against the route", args.source));
    let window = args.window.map_or(Window::Full, Window::Band);
    let aligned = align_drive(&drive, args.source, window, args.spacing)
        .with_context(|| format!("aligning {} ({}) to its route", args.drive.display(), args.source))?;
    bar.inc(1);
    let say = |line: String| bar.suspend(|| println!("{line}"));
    say(format!(
        "{}: {} frames, {} route points at {} m; source {}, {}",
        args.drive.display(),
        drive.len(),
        aligned.route_m.len(),
        args.spacing,
        args.source,
        args.window.map_or("full matrix".to_string(), |w| format!("band ±{w}")),
    ));
    say(format!(
        "normalised DTW distance (1/K)·sqrt(Σ w_k): {:.6} (K = {})",
        aligned.distance(),
        aligned.alignment.path.len()
    ));
    if args.source == Source::Gps {
        bar.set_message("DTW of the poses, to compare");
        let from_poses = align_drive(&drive, Source::Poses, window, args.spacing)
            .with_context(|| format!("aligning {} (poses) to its route", args.drive.display()))?;
        bar.inc(1);
        let (mean_m, max_m) = alignment_error_m(&aligned, &from_poses);
        say(format!("GPS vs poses along the route: mean {mean_m:.2} m, max {max_m:.2} m"));
    }
    bar.set_message("writing the path");
    write_atomic(&args.out, path_csv(&aligned).as_bytes())
        .with_context(|| format!("writing {}", args.out.display()))?;
    bar.finish_and_clear();
    println!("wrote {} ({} path cells)", args.out.display(), aligned.alignment.path.len());
    Ok(())
}
