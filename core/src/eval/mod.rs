//! Evaluation (paper §Experiments, docs/design.md#7-evaluation): multi-modality at junctions, the
//! branch-following share (docs/design.md#7-evaluation), the intention metrics (IoU,
//! cover_rate, Δyaw) and the motion metrics (accuracy per resolution and tolerance, local error
//! rate), and [`report`], which composes them into the paper's experiments section.

pub mod branches;
pub mod intention;
pub mod motion;
pub mod report;

use std::path::{Path, PathBuf};

use thiserror::Error;

/// Why an evaluation could not run or write its results.
#[derive(Debug, Error)]
pub enum EvalError {
    /// A drive's frames could not be read.
    #[error(transparent)]
    Drive(#[from] crate::drive::DriveError),
    /// A drive could not be aligned to its route.
    #[error("aligning {drive}: {source}")]
    Align {
        /// How the drive is named.
        drive: String,
        /// Why.
        source: crate::route::align::AlignError,
    },
    /// A route image could not be drawn.
    #[error(transparent)]
    Route(#[from] crate::route::local::LocalRouteError),
    /// A label could not be made.
    #[error(transparent)]
    Label(#[from] crate::label::LabelError),
    /// The motion planner refused its input.
    #[error(transparent)]
    Motion(#[from] crate::motion::MotionError),
    /// A network refused its weights or input.
    #[error(transparent)]
    Net(#[from] crate::net::NetError),
    /// An output file could not be written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// The inputs cannot be evaluated (no models, no frames).
    #[error("{0}")]
    Input(String),
}

/// Writes `image` as a PNG at `path`, whole or not at all.
pub fn write_png(path: &Path, image: &image::RgbImage) -> Result<(), EvalError> {
    crate::fsio::write_png(path, image).map_err(|source| EvalError::Io { path: path.to_path_buf(), source })
}
