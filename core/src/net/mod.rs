//! The driving-intention network (paper §Driving intention learning, docs/design.md#5-the-network).
//!
//! - [`config`]: `NetConfig` (the paper and demo presets) and the model kinds.
//! - [`weights`]: the safetensors weight files shared by every engine.
//! - [`input`]: camera + route images → the network's input tensor; masks back to images.
//! - [`ops`], [`generator`], [`e2e`], [`stream`]: the portable engine (pure Rust, default and
//!   wasm builds): the U-Net generator with its ConvLSTM, the end-to-end baseline, and the
//!   streaming predictor the GUI runs.
//! - `torch` (feature `train`): the same networks in libtorch (crate `tch`), the
//!   discriminator, and the trainer; the reference the portable engine is held to.

pub mod config;
pub mod data;
pub mod e2e;
pub mod generator;
pub mod input;
pub mod ops;
pub mod stream;
#[cfg(feature = "train")]
pub mod torch;
pub mod weights;

pub use config::{ModelKind, NetConfig};
pub use e2e::E2eNet;
pub use generator::Generator;
pub use weights::{NamedTensor, StoredDtype, Weights};

use thiserror::Error;

/// Why a network could not be built, loaded or run.
#[derive(Debug, Error)]
pub enum NetError {
    /// The configuration does not describe a network.
    #[error("network config: {0}")]
    Config(String),
    /// A weight file is unreadable or does not fit its config.
    #[error("weights {origin}: {message}")]
    Weights {
        /// The file (or embedded asset) the weights came from.
        origin: String,
        /// What is wrong.
        message: String,
    },
    /// A prepared dataset is unreadable.
    #[error("dataset {}: {message}", path.display())]
    Dataset {
        /// The file or folder.
        path: std::path::PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An input image or label is not usable.
    #[error("network input: {0}")]
    Input(String),
    /// A file of a training run's folder cannot be read or written.
    #[error("run file {}: {message}", path.display())]
    RunFile {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        message: String,
    },
}
