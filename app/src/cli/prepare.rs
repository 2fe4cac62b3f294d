//! `deepgoal prepare`: drives → a training dataset (route image and label per frame, k-frame
//! sequences, manifest), and `--preview N` panels like the paper's figures. The dataset is
//! written by `core::dataset::DatasetWriter`, whole or not at all.

use std::path::PathBuf;

use clap::Args;
use deepgoal_core::dataset::{DatasetConfig, DatasetWriter, PrepareOptions, drive_folders};
use deepgoal_core::map::load_map;
use deepgoal_core::route::align::{Source, Window};
use deepgoal_core::route::local::{LocalRouteConfig, OffsetLevel};

/// Arguments of `deepgoal prepare`.
#[derive(Debug, Args)]
pub struct PrepareArgs {
    /// Drive folders, or folders holding drive folders.
    #[arg(long, num_args = 1.., required = true)]
    pub drives: Vec<PathBuf>,
    /// Output dataset folder (must not exist).
    #[arg(long)]
    pub out: PathBuf,
    /// Road map drawn grey under the route (an .osm/.osm.pbf file or builtin:grid); without
    /// it the route images show the route only.
    #[arg(long)]
    pub map: Option<String>,
    /// Localization error applied to the route images.
    #[arg(long, default_value = "none")]
    pub offset_level: OffsetLevel,
    /// σ of the route's yaw error, degrees (with a non-zero offset level).
    #[arg(long, default_value_t = 0.0)]
    pub yaw_sigma_deg: f64,
    /// Network input size H,W: the route image size.
    #[arg(long, default_value = "128,256", value_parser = parse_size)]
    pub input_size: (u32, u32),
    /// Seed of the straight-frame sampling and the offsets.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Track aligned to the route.
    #[arg(long, default_value = "poses")]
    pub source: Source,
    /// Sakoe–Chiba band of the DTW alignment, route points (0: the full matrix, exact; its
    /// direction bytes take frames × route metres, 18 MB for the paper's 4.8 km test drive).
    #[arg(long, default_value_t = 0)]
    pub window: usize,
    /// Names of the held-out drives (default: drives named test…).
    #[arg(long, value_delimiter = ',')]
    pub test_drives: Vec<String>,
    /// Also write N preview panels (camera, route inset, label) into OUT/preview.
    #[arg(long, default_value_t = 0)]
    pub preview: usize,
    /// Also write, for every training frame with a junction 8–20 m ahead (`eval-branches`'
    /// junction frames), a sample per branch the drive did not take there: that branch's route
    /// images and the labels of the track the simulator's driver drives along it from the
    /// recorded state (needs `--map`). The same camera frames then come with two or three
    /// routes and intentions, so the network has to read the route.
    #[arg(long)]
    pub branches: bool,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (h, w) = s.split_once(',').ok_or_else(|| format!("{s:?} is not H,W"))?;
    let parse = |v: &str| v.trim().parse::<u32>().map_err(|_| format!("{v:?} is not a pixel count"));
    let (h, w) = (parse(h)?, parse(w)?);
    if h == 0 || w == 0 {
        return Err(format!("input size {h},{w} has a zero side"));
    }
    Ok((h, w))
}

/// Runs `deepgoal prepare`.
pub fn run(args: &PrepareArgs) -> anyhow::Result<()> {
    let (height, width) = args.input_size;
    let options = PrepareOptions {
        dataset: DatasetConfig { seed: args.seed, ..DatasetConfig::default() },
        route: LocalRouteConfig { height, width, ..LocalRouteConfig::default() },
        offset_level: args.offset_level,
        yaw_sigma_deg: args.yaw_sigma_deg,
        source: args.source,
        window: if args.window == 0 { Window::Full } else { Window::Band(args.window) },
        test_drives: args.test_drives.clone(),
        branches: args.branches,
        preview: args.preview,
        ..PrepareOptions::default()
    };
    let map = args.map.as_deref().map(load_map).transpose()?;
    // The writer before the drives: an existing --out is refused before any drive is read.
    let mut writer = DatasetWriter::create(&args.out, options, map.as_ref())?;
    for folder in &drive_folders(&args.drives)? {
        writer.add_drive(folder)?;
    }
    let summary = writer.finish(&super::Bars::default())?;
    eprintln!("{summary}\nwrote {}", args.out.display());
    Ok(())
}
