//! Training (paper §Training, docs/design.md#5-the-network): cgan_basic and pix2pix with one D step then one G
//! step per batch (cGAN loss, least-squares by default, + λ·L1); cgan_lstm fine-tuned from a
//! basic run with the encoder frozen, the loss summed over the k steps; the e2e baseline by
//! regression of (v, ω). Seeded: the same seed, data and config give the same weights.

use std::collections::BTreeMap;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Reduction, Tensor, nn};

use super::adam::{Adam, AdamConfig};
use super::models::{Discriminator, TorchGenerator};
use super::{TorchNet, export, import, prefix_of};
use crate::dataset::Sample;
use crate::net::data::{Subset, TrainingSet};
use crate::net::e2e::{SPEED_SCALE_MPS, YAW_RATE_SCALE_RAD_S};
use crate::net::{ModelKind, NetConfig, NetError, Weights};

/// The adversarial term's form.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GanLoss {
    /// Least-squares GAN (the authors' code; the default).
    LeastSquares,
    /// The paper's log form (binary cross-entropy on logits).
    Vanilla,
}

/// Where a run trains (a setting of the machine, not of the run: not kept in its checkpoint).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TrainDevice {
    /// The CPU.
    #[default]
    Cpu,
    /// The first CUDA device.
    Cuda,
}

impl TrainDevice {
    fn tch(self) -> Device {
        match self {
            TrainDevice::Cpu => Device::Cpu,
            TrainDevice::Cuda => Device::Cuda(0),
        }
    }
}

/// How one run trains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Which network.
    pub model: ModelKind,
    /// Epochs (passes over the training samples).
    pub epochs: usize,
    /// Samples per batch.
    pub batch_size: usize,
    /// Adam learning rate (G and D alike for the GANs).
    pub lr: f64,
    /// Weight of the L1 term (λ = 100).
    pub lambda_l1: f64,
    /// Adversarial loss form.
    pub gan_loss: GanLoss,
    /// Seed of the shuffling, the init and the dropout masks.
    pub seed: u64,
    /// Stop each epoch after this many batches (tiny runs, CI).
    pub max_batches_per_epoch: Option<usize>,
    /// libtorch threads.
    pub threads: usize,
    /// Mirror each sample left ↔ right with probability ½ (camera, route image and target
    /// together): every junction is also seen with its turns swapped, so the turn can only come
    /// from the route, not from remembering the place. GANs only (e2e would need ω negated).
    #[serde(default)]
    pub mirror: bool,
    /// Train on at most this many of the dataset's training samples, evenly spread over its
    /// manifest (the lstm's windows of all of them may not fit in memory). Kept in the
    /// checkpoint so that a resumed run sees the same samples.
    #[serde(default)]
    pub limit: Option<usize>,
    /// The share of the training samples drawn from the junction frames with branch samples
    /// (`data::Subset::junction_share`; 1: only those).
    #[serde(default)]
    pub junction_share: Option<f64>,
}

impl TrainConfig {
    /// The paper's setting for `model`: Adam 2e-4 (1e-4 for the lstm fine-tune, 1e-3 for e2e,
    /// tuned), batch 12 (3 sequences of 4 frames for lstm and e2e), λ = 100, least squares.
    pub fn defaults(model: ModelKind) -> Self {
        let (lr, batch_size) = match model {
            ModelKind::Basic | ModelKind::Pix2pix => (2e-4, 12),
            ModelKind::Lstm => (1e-4, 3),
            ModelKind::E2e => (1e-3, 12),
        };
        Self {
            model,
            epochs: 10,
            batch_size,
            lr,
            lambda_l1: 100.0,
            gan_loss: GanLoss::LeastSquares,
            seed: 1,
            max_batches_per_epoch: None,
            threads: 2,
            mirror: false,
            limit: None,
            junction_share: None,
        }
    }

    /// The training samples this config selects from a dataset.
    pub fn subset(&self) -> Subset {
        Subset { limit: self.limit, junction_share: self.junction_share }
    }

    fn validate(&self) -> Result<(), NetError> {
        if self.batch_size == 0 || self.epochs == 0 || self.threads == 0 || self.lr <= 0.0 || self.lambda_l1 < 0.0 {
            return Err(NetError::Config(format!("train config: {self:?} has a zero or negative value")));
        }
        if let Some(share) = self.junction_share.filter(|s| !(*s > 0.0 && *s <= 1.0)) {
            return Err(NetError::Config(format!("junction share {share}: expected more than 0, at most 1")));
        }
        if self.mirror && self.model == ModelKind::E2e {
            return Err(NetError::Config(
                "mirror: only for the generators (e2e's ω would need its sign flipped)".into(),
            ));
        }
        Ok(())
    }
}

/// Losses of one batch.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepLosses {
    /// Discriminator loss (GANs).
    pub d: f64,
    /// Generator's adversarial term (GANs).
    pub g_gan: f64,
    /// L1 term, summed over the steps of a sequence (GANs).
    pub l1: f64,
    /// Mean squared error of the scaled (v, ω) (e2e).
    pub command: f64,
}

/// Refuses weights whose network has another depth or width than the run's (`--init`,
/// `--encoder`).
fn same_shape(weights: &Weights, config: &NetConfig) -> Result<(), NetError> {
    if weights.config.depth != config.depth || weights.config.base_width != config.base_width {
        return Err(NetError::Weights {
            origin: weights.origin.clone(),
            message: "config differs from the run's".into(),
        });
    }
    Ok(())
}

/// Metadata keys of a checkpoint.
const EPOCH_KEY: &str = "deepgoal.train.epochs_done";
const STEP_KEY: &str = "deepgoal.train.batches_done";
const CONFIG_KEY: &str = "deepgoal.train.config";

/// A training run in memory.
pub struct Trainer {
    config: TrainConfig,
    net_config: NetConfig,
    net_vs: nn::VarStore,
    net: TorchNet,
    critic: Option<(nn::VarStore, Discriminator, Adam)>,
    optimizer: Adam,
    frozen_encoder: bool,
    device: Device,
    /// Epochs completed.
    pub epochs_done: usize,
    /// Batches completed over all epochs.
    pub batches_done: usize,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer").field("config", &self.config).field("epochs_done", &self.epochs_done).finish()
    }
}

impl Trainer {
    /// A fresh run. cgan_lstm needs `init`: a basic run's weights or checkpoint, whose encoder
    /// it freezes (the discriminator too, when the file has one).
    pub fn new(config: TrainConfig, net_config: NetConfig, init: Option<&Weights>) -> Result<Self, NetError> {
        Self::new_on(config, net_config, init, TrainDevice::Cpu)
    }

    /// As [`Self::new`], training on `device`.
    pub fn new_on(
        config: TrainConfig,
        net_config: NetConfig,
        init: Option<&Weights>,
        device: TrainDevice,
    ) -> Result<Self, NetError> {
        config.validate()?;
        super::keep_freed_memory();
        tch::set_num_threads(config.threads as i32);
        tch::manual_seed(config.seed as i64);
        let device = device.tch();
        let net_vs = nn::VarStore::new(device);
        let net = TorchNet::new(&net_vs, config.model, &net_config)?;
        let critic_vs = nn::VarStore::new(device);
        let critic = match config.model {
            ModelKind::E2e => None,
            kind => Some(Discriminator::new(&(critic_vs.root() / "d"), 1 + kind.input_channels(), &net_config)),
        };
        let frozen_encoder = config.model == ModelKind::Lstm;
        match (config.model, init) {
            (ModelKind::Lstm, None) => {
                return Err(NetError::Config("cgan_lstm fine-tunes a basic run: give its weights (--init)".into()));
            }
            (_, Some(init)) => {
                same_shape(init, &net_config)?;
                import(&net_vs, init, prefix_of(config.model), &["g.lstm."])?;
                if init.has("d.out.weight") {
                    import(&critic_vs, init, "d.", &[])?;
                }
            }
            (_, None) => {}
        }
        if frozen_encoder {
            for (name, t) in net_vs.variables() {
                if name.starts_with("g.enc.") {
                    let _ = t.set_requires_grad(false);
                }
            }
        }
        let adam = |vs: &nn::VarStore| match config.model {
            ModelKind::E2e => Adam::new(vs, AdamConfig { lr: config.lr, beta1: 0.9, beta2: 0.999, eps: 1e-8 }),
            _ => Adam::new(vs, AdamConfig::gan(config.lr)),
        };
        let optimizer = adam(&net_vs);
        let critic = critic.map(|d| {
            let opt = adam(&critic_vs);
            (critic_vs, d, opt)
        });
        Ok(Self {
            config,
            net_config,
            net_vs,
            net,
            critic,
            optimizer,
            frozen_encoder,
            device,
            epochs_done: 0,
            batches_done: 0,
        })
    }

    /// cgan_lstm only: replaces the frozen encoder with `weights`' (a basic run's), e.g. to
    /// carry an lstm run's ConvLSTM and decoder (`init`) on to a newer basic. Call before
    /// training; returns how many encoder tensors were copied.
    pub fn take_encoder(&mut self, weights: &Weights) -> Result<usize, NetError> {
        let fail = |message: &str| NetError::Weights { origin: weights.origin.clone(), message: message.into() };
        if self.config.model != ModelKind::Lstm {
            return Err(fail("a separate encoder is only for cgan_lstm (its encoder is frozen)"));
        }
        same_shape(weights, &self.net_config)?;
        import(&self.net_vs, weights, "g.enc.", &[])
    }

    /// Continues the run a checkpoint describes.
    pub fn resume(checkpoint: &Weights) -> Result<Self, NetError> {
        Self::resume_on(checkpoint, TrainDevice::Cpu)
    }

    /// As [`Self::resume`], training on `device`.
    pub fn resume_on(checkpoint: &Weights, device: TrainDevice) -> Result<Self, NetError> {
        let fail = |message: String| NetError::Weights { origin: checkpoint.origin.clone(), message };
        let text =
            checkpoint.extra.get(CONFIG_KEY).ok_or_else(|| fail(format!("no '{CONFIG_KEY}': not a checkpoint")))?;
        let config: TrainConfig = toml::from_str(text).map_err(|e| fail(e.to_string()))?;
        let number = |key: &str| -> Result<usize, NetError> {
            checkpoint.extra.get(key).and_then(|v| v.parse().ok()).ok_or_else(|| fail(format!("no number '{key}'")))
        };
        let (epochs, batches) = (number(EPOCH_KEY)?, number(STEP_KEY)?);
        let init = if config.model == ModelKind::Lstm { Some(checkpoint) } else { None };
        let mut trainer = Self::new_on(config, checkpoint.config.clone(), init, device)?;
        import(&trainer.net_vs, checkpoint, prefix_of(trainer.config.model), &[])?;
        trainer.optimizer.restore(checkpoint, "adam.net.", batches as i64)?;
        if let Some((vs, _, opt)) = &mut trainer.critic {
            import(vs, checkpoint, "d.", &[])?;
            opt.restore(checkpoint, "adam.d.", batches as i64)?;
        }
        trainer.epochs_done = epochs;
        trainer.batches_done = batches;
        Ok(trainer)
    }

    /// Sets a fresh run's epochs from a budget of `batches` in all: epochs of at most
    /// `checkpoint_batches` (and at most one pass over `data`), as few as reach the budget.
    /// Returns the batches the run will train.
    pub fn plan_budget(
        &mut self,
        data: &TrainingSet,
        batches: usize,
        checkpoint_batches: usize,
    ) -> Result<usize, NetError> {
        let whole = self.usable(data).len() / self.config.batch_size;
        if whole == 0 || batches == 0 || checkpoint_batches == 0 {
            return Err(NetError::Dataset {
                path: data.dir.clone(),
                message: format!(
                    "{} usable samples: not one batch of {} for a budget of {batches} batches",
                    self.usable(data).len(),
                    self.config.batch_size
                ),
            });
        }
        // As few epochs as the checkpoint interval and the dataset allow, their batches spread
        // evenly, so the run overshoots the budget by less than one batch an epoch.
        let epochs = batches.div_ceil(whole.min(checkpoint_batches));
        let per_epoch = batches.div_ceil(epochs);
        self.config.max_batches_per_epoch = Some(per_epoch);
        self.config.epochs = epochs;
        Ok(epochs * per_epoch)
    }

    /// Raises (or lowers) the number of epochs of a resumed run.
    pub fn set_epochs(&mut self, epochs: usize) {
        self.config.epochs = epochs.max(1);
    }

    /// Runs a resumed run on another number of libtorch threads (a setting of the machine,
    /// not of the run; libtorch's CPU reductions may round differently with another count).
    pub fn set_threads(&mut self, threads: usize) {
        self.config.threads = threads.max(1);
        tch::set_num_threads(self.config.threads as i32);
    }

    /// The run's settings.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// The network's settings.
    pub fn net_config(&self) -> &NetConfig {
        &self.net_config
    }

    /// The samples an epoch can train on (e2e needs a demonstrated command at the last frame).
    pub fn usable<'a>(&self, data: &'a TrainingSet) -> Vec<&'a Sample> {
        data.samples
            .iter()
            .filter(|s| self.config.model != ModelKind::E2e || data.frame(s, s.frame).command.is_some())
            .collect()
    }

    /// Batches one epoch will run.
    pub fn batches_per_epoch(&self, data: &TrainingSet) -> usize {
        let n = self.usable(data).len() / self.config.batch_size;
        self.config.max_batches_per_epoch.map_or(n, |m| n.min(m))
    }

    /// Trains one epoch; `on_batch` sees each batch's losses. Shuffling is seeded by the
    /// run's seed and the epoch, dropout by the seed and the batch count.
    pub fn train_epoch(
        &mut self,
        data: &TrainingSet,
        mut on_batch: impl FnMut(&StepLosses),
    ) -> Result<StepLosses, NetError> {
        let mut order = self.usable(data);
        if order.len() < self.config.batch_size {
            return Err(NetError::Dataset {
                path: data.dir.clone(),
                message: format!("{} usable samples, fewer than one batch of {}", order.len(), self.config.batch_size),
            });
        }
        let mut rng =
            ChaCha8Rng::seed_from_u64(self.config.seed ^ (self.epochs_done as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        order.shuffle(&mut rng);
        let batches = self.batches_per_epoch(data);
        let mut sum = StepLosses::default();
        for chunk in order.chunks_exact(self.config.batch_size).take(batches) {
            tch::manual_seed((self.config.seed as i64).wrapping_add(1 + self.batches_done as i64));
            let losses = self.train_batch(data, chunk);
            on_batch(&losses);
            sum.d += losses.d;
            sum.g_gan += losses.g_gan;
            sum.l1 += losses.l1;
            sum.command += losses.command;
            self.batches_done += 1;
        }
        self.epochs_done += 1;
        let n = batches.max(1) as f64;
        Ok(StepLosses { d: sum.d / n, g_gan: sum.g_gan / n, l1: sum.l1 / n, command: sum.command / n })
    }

    #[allow(clippy::expect_used, reason = "usable samples have a command")]
    fn train_batch(&mut self, data: &TrainingSet, batch: &[&Sample]) -> StepLosses {
        let sequential = self.config.model.is_sequential();
        let device = self.device;
        let planes = |plane| batch_planes(data, batch, sequential, plane).to_device(device);
        let camera = planes(Plane::Camera);
        match (&self.net, &mut self.critic) {
            (TorchNet::E2e(net), _) => {
                let route = planes(Plane::Route);
                let targets: Vec<f32> = batch
                    .iter()
                    .flat_map(|s| {
                        let [v, omega] = data.frame(s, s.frame).command.expect("usable samples have a command");
                        [v / SPEED_SCALE_MPS, omega / YAW_RATE_SCALE_RAD_S]
                    })
                    .collect();
                let target = Tensor::from_slice(&targets).view([batch.len() as i64, 2]).to_device(device);
                let loss = net.forward(&camera, &route).mse_loss(&target, Reduction::Mean);
                self.optimizer.zero_grad();
                loss.backward();
                self.optimizer.step();
                StepLosses { command: loss.double_value(&[]), ..Default::default() }
            }
            (TorchNet::Generator(generator), Some((_, critic, critic_opt))) => {
                let input = if generator.kind.input_channels() == 6 {
                    Tensor::cat(&[camera, planes(Plane::Route)], 2)
                } else {
                    camera
                };
                let real = planes(Plane::Target);
                let (input, real) = if self.config.mirror { mirror_half(&input, &real) } else { (input, real) };
                gan_step(
                    generator,
                    critic,
                    critic_opt,
                    &mut self.optimizer,
                    &self.config,
                    &input,
                    &real,
                    self.frozen_encoder,
                )
            }
            (TorchNet::Generator(_), None) => unreachable!("GANs have a critic"),
        }
    }

    /// The network alone, as the weight file the engines load; `extra` goes into its metadata.
    pub fn weights(&self, extra: BTreeMap<String, String>) -> Weights {
        TorchNet::weights(&self.net_vs, self.config.model, &self.net_config, extra)
    }

    /// Everything a resume needs: both networks, both optimizers' moments, the counters.
    #[allow(clippy::expect_used, reason = "a TrainConfig serializes")]
    pub fn checkpoint(&self) -> Weights {
        let mut tensors = export(&self.net_vs, prefix_of(self.config.model));
        tensors.extend(self.optimizer.state("adam.net."));
        if let Some((vs, _, opt)) = &self.critic {
            tensors.extend(export(vs, "d."));
            tensors.extend(opt.state("adam.d."));
        }
        let extra = BTreeMap::from([
            (EPOCH_KEY.to_string(), self.epochs_done.to_string()),
            (STEP_KEY.to_string(), self.batches_done.to_string()),
            (CONFIG_KEY.to_string(), toml::to_string(&self.config).expect("a TrainConfig serializes")),
        ]);
        Weights::new(self.config.model, self.net_config.clone(), tensors, extra)
    }

    /// The generator's output probability in [0, 1] for `[b, t, c, H, W]` inputs, dropout off
    /// (sample predictions during training), on the CPU.
    pub fn predict(&self, input: &Tensor) -> Option<Tensor> {
        match &self.net {
            TorchNet::Generator(g) => Some(tch::no_grad(|| {
                let probability = (g.forward_sequence(&input.to_device(self.device), false, false) + 1.0) * 0.5;
                probability.to_device(Device::Cpu)
            })),
            TorchNet::E2e(_) => None,
        }
    }
}

/// Which bytes of a frame a batch tensor holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plane {
    /// Camera RGB.
    Camera,
    /// Route image RGB.
    Route,
    /// Intention target.
    Target,
}

/// `[b, t, c, H, W]` in [−1, 1] for a batch: t = k for sequential models, else 1 (the last frame).
pub fn batch_planes(data: &TrainingSet, batch: &[&Sample], sequential: bool, plane: Plane) -> Tensor {
    let (h, w) = (data.height as i64, data.width as i64);
    let channels = if plane == Plane::Target { 1 } else { 3 };
    let mut values = Vec::new();
    let mut t = 0;
    for s in batch {
        let frames = if sequential { &s.frames[..] } else { &s.frames[s.frames.len() - 1..] };
        t = frames.len() as i64;
        for &f in frames {
            let frame = data.frame(s, f);
            let bytes = match plane {
                Plane::Camera => &frame.camera,
                Plane::Route => &frame.route,
                Plane::Target => &frame.target,
            };
            values.extend(bytes.iter().map(|&v| f32::from(v) / 127.5 - 1.0));
        }
    }
    Tensor::from_slice(&values).view([batch.len() as i64, t, channels, h, w])
}

/// `input` and `target` (`[b, t, c, H, W]`) with the same samples, each with probability ½
/// (libtorch's generator, seeded per batch), mirrored left ↔ right.
pub fn mirror_half(input: &Tensor, target: &Tensor) -> (Tensor, Tensor) {
    let flip =
        Tensor::rand([input.size()[0], 1, 1, 1, 1], (Kind::Float, Device::Cpu)).lt(0.5).to_device(input.device());
    let mirrored = |x: &Tensor| x.flip([4]).where_self(&flip, x);
    (mirrored(input), mirrored(target))
}

fn adversarial(logits: &Tensor, real: bool, form: GanLoss) -> Tensor {
    let target = if real { logits.ones_like() } else { logits.zeros_like() };
    match form {
        GanLoss::LeastSquares => logits.mse_loss(&target, Reduction::Mean),
        GanLoss::Vanilla => logits.binary_cross_entropy_with_logits::<Tensor>(&target, None, None, Reduction::Mean),
    }
}

/// One D step then one G step on a batch of `[b, t, c, H, W]` inputs and `[b, t, 1, H, W]`
/// targets (in [−1, 1]).
#[allow(clippy::too_many_arguments)]
fn gan_step(
    generator: &TorchGenerator,
    critic: &Discriminator,
    critic_opt: &mut Adam,
    g_opt: &mut Adam,
    config: &TrainConfig,
    input: &Tensor,
    real: &Tensor,
    frozen_encoder: bool,
) -> StepLosses {
    let s = input.size();
    let frames = s[0] * s[1];
    let condition = input.view([frames, s[2], s[3], s[4]]);
    let fake = generator.forward_sequence(input, true, frozen_encoder);
    let fake_frames = fake.view([frames, 1, s[3], s[4]]);
    let real_frames = real.view([frames, 1, s[3], s[4]]);

    let d_real = critic.forward(&Tensor::cat(&[&real_frames, &condition], 1));
    let d_fake = critic.forward(&Tensor::cat(&[&fake_frames.detach(), &condition], 1));
    let d_loss = (adversarial(&d_real, true, config.gan_loss) + adversarial(&d_fake, false, config.gan_loss)) * 0.5;
    critic_opt.zero_grad();
    d_loss.backward();
    critic_opt.step();

    let g_gan = adversarial(&critic.forward(&Tensor::cat(&[&fake_frames, &condition], 1)), true, config.gan_loss);
    // L1 per step (mean over batch and pixels), summed over the k steps (docs/design.md#5-the-network).
    let l1 = (&fake - real).abs().mean_dim([0i64, 2, 3, 4].as_slice(), false, Kind::Float).sum(Kind::Float);
    let g_loss = &g_gan + &l1 * config.lambda_l1;
    g_opt.zero_grad();
    g_loss.backward();
    g_opt.step();
    StepLosses { d: d_loss.double_value(&[]), g_gan: g_gan.double_value(&[]), l1: l1.double_value(&[]), command: 0.0 }
}
