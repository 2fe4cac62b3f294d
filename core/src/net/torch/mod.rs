//! The networks in libtorch (feature `train`): the reference forward pass the portable engine is
//! held to, and the trainer. Weights move between a `VarStore` and the shared [`Weights`] files.

pub mod adam;
pub mod models;
pub mod run;
pub mod run_log;
pub mod train;

use std::collections::BTreeMap;

use tch::{Device, Kind, Tensor, nn};

use super::{ModelKind, NamedTensor, NetConfig, NetError, Weights};

pub use models::{Discriminator, TorchE2e, TorchGenerator};

/// Keeps the memory libtorch frees in this process for its next tensors (glibc: no `mmap` per
/// large tensor, no trimming of the heap). By default glibc gives every block over its mmap
/// threshold its own mapping and unmaps it on free, so each batch's activations and gradients
/// come back as fresh pages the kernel zeroes and faults in: on the 2-core VM the kernel took
/// 18 % of the trainer's CPU, and a demo basic batch goes from 0.69–0.83 s to 0.53–0.55 s with
/// it (docs/benchmarks.md, "Training"). It changes no value. Called before a trainer is made
/// (once per process); elsewhere than glibc it does nothing.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        static ONCE: std::sync::Once = std::sync::Once::new();
        ONCE.call_once(|| {
            // 1 GB: above any tensor of a training batch here, so none is mapped on its own.
            const LIMIT: libc::c_int = 1_000_000_000;
            // SAFETY: mallopt only sets two of glibc's malloc parameters; it is called once,
            // before libtorch allocates anything of a trainer.
            unsafe {
                libc::mallopt(libc::M_MMAP_THRESHOLD, LIMIT);
                libc::mallopt(libc::M_TRIM_THRESHOLD, LIMIT);
            }
        });
    }
}

/// The variables of `vs` whose names start with `prefix`, as named f32 tensors.
pub fn export(vs: &nn::VarStore, prefix: &str) -> Vec<NamedTensor> {
    let mut out: Vec<NamedTensor> = vs
        .variables()
        .into_iter()
        .filter(|(name, _)| name.starts_with(prefix))
        .map(|(name, t)| named_tensor(name, &t))
        .collect();
    out.sort_by(|a, b| a.name.cmp(&b.name));
    out
}

/// A tensor's values as a [`NamedTensor`].
#[allow(clippy::expect_used, reason = "a float tensor converts to Vec<f32>")]
pub fn named_tensor(name: String, t: &Tensor) -> NamedTensor {
    let shape = t.size().iter().map(|&d| d as usize).collect();
    let flat = t.detach().to_kind(Kind::Float).to_device(Device::Cpu).contiguous().view([-1]);
    let values = Vec::<f32>::try_from(&flat).expect("a float tensor converts to Vec<f32>");
    NamedTensor { name, shape, values }
}

/// A tensor from a [`NamedTensor`].
pub fn to_tensor(t: &NamedTensor) -> Tensor {
    let shape: Vec<i64> = t.shape.iter().map(|&d| d as i64).collect();
    Tensor::from_slice(&t.values).view(shape.as_slice())
}

/// Copies every variable of `vs` under `prefix` from `weights` (same names and shapes); names in
/// `may_lack` (prefixes) may be absent, e.g. the ConvLSTM when starting cgan_lstm from a basic
/// run. Returns how many variables were copied.
pub fn import(vs: &nn::VarStore, weights: &Weights, prefix: &str, may_lack: &[&str]) -> Result<usize, NetError> {
    let mut copied = 0;
    let mut variables: Vec<(String, Tensor)> =
        vs.variables().into_iter().filter(|(n, _)| n.starts_with(prefix)).collect();
    variables.sort_by(|a, b| a.0.cmp(&b.0));
    for (name, mut var) in variables {
        let shape: Vec<usize> = var.size().iter().map(|&d| d as usize).collect();
        match weights.get(&name, &shape) {
            Ok(values) => {
                let source = Tensor::from_slice(values).view(var.size().as_slice());
                tch::no_grad(|| var.copy_(&source));
                copied += 1;
            }
            Err(_) if may_lack.iter().any(|p| name.starts_with(p)) && !weights.has(&name) => {}
            Err(e) => return Err(e),
        }
    }
    Ok(copied)
}

/// A network of any kind in a `VarStore`, with the forward pass the parity test compares.
#[derive(Debug)]
pub enum TorchNet {
    /// basic, lstm or pix2pix.
    Generator(TorchGenerator),
    /// The e2e baseline.
    E2e(TorchE2e),
}

/// Variable prefix of each network in a `VarStore` (and in weight files).
pub fn prefix_of(kind: ModelKind) -> &'static str {
    if kind == ModelKind::E2e { "e2e." } else { "g." }
}

impl TorchNet {
    /// Creates the network's variables in `vs` (randomly initialised).
    pub fn new(vs: &nn::VarStore, kind: ModelKind, config: &NetConfig) -> Result<Self, NetError> {
        config.validate()?;
        let root = vs.root();
        Ok(match kind {
            ModelKind::E2e => {
                super::e2e::check_input(&super::e2e::CAMERA_CONVS, config.input_height, config.input_width)?;
                TorchNet::E2e(TorchE2e::new(&(root / "e2e"), config))
            }
            _ => TorchNet::Generator(TorchGenerator::new(&(root / "g"), kind, config)),
        })
    }

    /// The network exported as a weight file.
    pub fn weights(vs: &nn::VarStore, kind: ModelKind, config: &NetConfig, extra: BTreeMap<String, String>) -> Weights {
        Weights::new(kind, config.clone(), export(vs, prefix_of(kind)), extra)
    }
}
