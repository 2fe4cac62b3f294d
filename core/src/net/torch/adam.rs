//! Adam (Kingma & Ba) over the trainable variables of a `VarStore`, with its moments as named
//! tensors so a checkpoint restores training exactly (tch's optimizers keep their state inside
//! libtorch, out of reach of a checkpoint file).

use tch::{Tensor, nn};

use super::{named_tensor, to_tensor};
use crate::net::{NamedTensor, NetError, Weights};

/// Adam's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay β₁.
    pub beta1: f64,
    /// Second-moment decay β₂.
    pub beta2: f64,
    /// Denominator epsilon.
    pub eps: f64,
}

impl AdamConfig {
    /// The pix2pix setting: β = (0.5, 0.999).
    pub fn gan(lr: f64) -> Self {
        Self { lr, beta1: 0.5, beta2: 0.999, eps: 1e-8 }
    }
}

struct Param {
    name: String,
    value: Tensor,
    m: Tensor,
    v: Tensor,
}

/// The optimizer of one network.
pub struct Adam {
    config: AdamConfig,
    /// Updates applied so far.
    pub step: i64,
    params: Vec<Param>,
}

impl std::fmt::Debug for Adam {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Adam")
            .field("config", &self.config)
            .field("step", &self.step)
            .field("params", &self.params.len())
            .finish()
    }
}

impl Adam {
    /// An optimizer for the variables of `vs` that require a gradient, sorted by name.
    pub fn new(vs: &nn::VarStore, config: AdamConfig) -> Self {
        let mut params: Vec<Param> = vs
            .variables()
            .into_iter()
            .filter(|(_, t)| t.requires_grad())
            .map(|(name, value)| Param { m: value.zeros_like(), v: value.zeros_like(), name, value })
            .collect();
        params.sort_by(|a, b| a.name.cmp(&b.name));
        Self { config, step: 0, params }
    }

    /// Clears the gradients.
    pub fn zero_grad(&mut self) {
        for p in &mut self.params {
            p.value.zero_grad();
        }
    }

    /// One update from the current gradients (variables without one are left alone).
    pub fn step(&mut self) {
        self.step += 1;
        let c = self.config;
        let correction1 = 1.0 - c.beta1.powi(self.step as i32);
        let correction2 = 1.0 - c.beta2.powi(self.step as i32);
        tch::no_grad(|| {
            for p in &mut self.params {
                let grad = p.value.grad();
                if !grad.defined() {
                    continue;
                }
                let _ = p.m.g_mul_scalar_(c.beta1).g_add_(&(&grad * (1.0 - c.beta1)));
                let _ = p.v.g_mul_scalar_(c.beta2).g_add_(&(&grad * &grad * (1.0 - c.beta2)));
                let denom = (&p.v / correction2).sqrt() + c.eps;
                let update = (&p.m / correction1) / denom * c.lr;
                let _ = p.value.g_sub_(&update);
            }
        });
    }

    /// The moments as named tensors `{prefix}m.{name}` and `{prefix}v.{name}`.
    pub fn state(&self, prefix: &str) -> Vec<NamedTensor> {
        self.params
            .iter()
            .flat_map(|p| {
                [
                    named_tensor(format!("{prefix}m.{}", p.name), &p.m),
                    named_tensor(format!("{prefix}v.{}", p.name), &p.v),
                ]
            })
            .collect()
    }

    /// Restores the moments written by [`Adam::state`] and the step count.
    pub fn restore(&mut self, checkpoint: &Weights, prefix: &str, step: i64) -> Result<(), NetError> {
        for p in &mut self.params {
            let shape: Vec<usize> = p.m.size().iter().map(|&d| d as usize).collect();
            for (which, moment) in [("m", &mut p.m), ("v", &mut p.v)] {
                let name = format!("{prefix}{which}.{}", p.name);
                let values = checkpoint.get(&name, &shape)?;
                let t = to_tensor(&NamedTensor { name, shape: shape.clone(), values: values.to_vec() });
                tch::no_grad(|| moment.copy_(&t));
            }
        }
        self.step = step;
        Ok(())
    }
}
