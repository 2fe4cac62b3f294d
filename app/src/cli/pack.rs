//! `deepgoal zip-drive` and `deepgoal convert-weights`: what the web build downloads (a zip of
//! a drive, or of a clip of its frames; f16 weights), and what a user hands the web app.

use std::path::PathBuf;

use anyhow::Context;
use deepgoal_core::drive::Drive;
use deepgoal_core::drive::archive::{clip, write_zip};
use deepgoal_core::net::{StoredDtype, Weights};

/// Arguments of `deepgoal zip-drive`.
#[derive(Debug, clap::Args)]
pub struct ZipDriveArgs {
    /// The drive folder (native or KITTI raw; written out as a native drive).
    #[arg(long)]
    pub drive: PathBuf,
    /// Only these frames, renumbered from 0 (`START..END`, END exclusive; default: all).
    #[arg(long, value_parser = parse_range)]
    pub frames: Option<std::ops::Range<usize>>,
    /// The zip file to write.
    #[arg(long)]
    pub out: PathBuf,
}

fn parse_range(text: &str) -> Result<std::ops::Range<usize>, String> {
    let (a, b) = text.split_once("..").ok_or_else(|| format!("{text:?} is not START..END"))?;
    let parse = |s: &str| s.trim().parse::<usize>().map_err(|e| format!("{s:?} in {text:?}: {e}"));
    let (a, b) = (parse(a)?, parse(b)?);
    if a >= b {
        return Err(format!("{text:?} is empty (START must be below END)"));
    }
    Ok(a..b)
}

/// Writes the zip (atomically) and checks it opens as a drive.
pub fn zip_drive(args: &ZipDriveArgs) -> anyhow::Result<()> {
    let drive = Drive::open(&args.drive)?;
    let frames = args.frames.clone().unwrap_or(0..drive.len());
    let files = clip(&drive, frames.clone())?;
    let bytes = write_zip(&files)?;
    let name = args.out.display().to_string();
    let back = Drive::from_zip(&name, &bytes).context("the zip written does not open as a drive")?;
    deepgoal_core::fsio::write_atomic(&args.out, &bytes).with_context(|| format!("cannot write {name}"))?;
    println!(
        "{name}: frames {}..{} of {} ({} frames, {} bytes)",
        frames.start,
        frames.end,
        args.drive.display(),
        back.len(),
        bytes.len()
    );
    Ok(())
}

/// Arguments of `deepgoal convert-weights`.
#[derive(Debug, clap::Args)]
pub struct ConvertWeightsArgs {
    /// The weight file to read.
    #[arg(long = "in")]
    pub input: PathBuf,
    /// Store the tensors as f16 (half the size; values rounded) instead of f32.
    #[arg(long)]
    pub f16: bool,
    /// The weight file to write (metadata kept).
    #[arg(long)]
    pub out: PathBuf,
}

/// Rewrites a weight file with its tensors in another precision.
pub fn convert_weights(args: &ConvertWeightsArgs) -> anyhow::Result<()> {
    let weights = Weights::read(&args.input)?;
    let dtype = if args.f16 { StoredDtype::F16 } else { StoredDtype::F32 };
    let bytes = weights.to_bytes_as(dtype)?;
    let name = args.out.display().to_string();
    Weights::from_bytes(&bytes, &name).context("the converted file does not read back")?;
    deepgoal_core::fsio::write_atomic(&args.out, &bytes).with_context(|| format!("cannot write {name}"))?;
    println!("{name}: {} {dtype:?} ({} bytes)", weights.kind, bytes.len());
    Ok(())
}
