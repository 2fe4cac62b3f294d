//! `deepgoal train` (feature `train`): trains one network on a prepared dataset with libtorch.
//!
//! The run folder holds `checkpoint.safetensors` (both networks, optimizer moments, counters;
//! written atomically after every epoch), `weights.safetensors` (the network alone, what the
//! engines load), `steps.csv` (losses per batch), `log.csv` (per epoch), `losses.png` and
//! `samples/epoch_NNN.png` (camera | route | target | prediction of a few test frames).
//! `--resume` continues from the checkpoint; the same seed gives the same weights.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use deepgoal_core::net::torch::run::{self, RunEvent};
use deepgoal_core::net::torch::run_log::{loss_text, portable};
use deepgoal_core::net::torch::train::{GanLoss, TrainConfig, TrainDevice, Trainer};
use deepgoal_core::net::{ModelKind, NetConfig, Weights};
use indicatif::{ProgressBar, ProgressStyle};

/// Arguments of `deepgoal train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Which network: basic, lstm, pix2pix or e2e.
    #[arg(long)]
    pub model: Option<ModelKind>,
    /// The prepared dataset folder.
    #[arg(long)]
    pub dataset: PathBuf,
    /// Network config: a preset (demo, paper) or a NetConfig TOML file.
    #[arg(long, default_value = "demo")]
    pub config: String,
    /// The run folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the run in OUT from its checkpoint, with its settings (only --epochs and
    /// --threads may be given beside it).
    #[arg(
        long,
        conflicts_with_all = ["model", "init", "batch_size", "lr", "gan_loss", "seed", "max_batches", "limit", "mirror", "junctions", "encoder"]
    )]
    pub resume: bool,
    /// Weights or checkpoint to start from (required for lstm: a basic run).
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// lstm: take the frozen encoder from these weights (a basic run's) instead of --init's,
    /// e.g. to continue an lstm run's ConvLSTM and decoder on a newer basic.
    #[arg(long, requires = "init")]
    pub encoder: Option<PathBuf>,
    /// Epochs in all (with --resume: up to this many).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Samples per batch.
    #[arg(long)]
    pub batch_size: Option<usize>,
    /// Adam learning rate.
    #[arg(long)]
    pub lr: Option<f64>,
    /// Adversarial loss: least-squares or vanilla.
    #[arg(long)]
    pub gan_loss: Option<String>,
    /// Seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Stop every epoch after this many batches.
    #[arg(long)]
    pub max_batches: Option<usize>,
    /// Use at most this many training samples (evenly spread over the manifest).
    #[arg(long)]
    pub limit: Option<usize>,
    /// Train on the junction frames that have branch samples (`prepare --branches`), each with
    /// every branch's route and label so the route is the only cue: alone (a fine-tune), or
    /// as SHARE (0 < SHARE ≤ 1) of the samples, the rest from the other frames.
    #[arg(long, num_args = 0..=1, default_missing_value = "1", value_name = "SHARE")]
    pub junctions: Option<f64>,
    /// libtorch threads.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Mirror each sample left ↔ right with probability ½ (camera, route and target together).
    #[arg(long)]
    pub mirror: bool,
}

fn net_config(spec: &str) -> anyhow::Result<NetConfig> {
    if Path::new(spec).is_file() {
        let text = std::fs::read_to_string(spec).with_context(|| format!("reading {spec}"))?;
        return NetConfig::from_toml(&text).with_context(|| spec.to_string());
    }
    Ok(NetConfig::preset(spec)?)
}

fn train_config(args: &TrainArgs, model: ModelKind) -> anyhow::Result<TrainConfig> {
    let mut c = TrainConfig::defaults(model);
    c.epochs = args.epochs.unwrap_or(c.epochs);
    c.batch_size = args.batch_size.unwrap_or(c.batch_size);
    c.lr = args.lr.unwrap_or(c.lr);
    c.seed = args.seed.unwrap_or(c.seed);
    c.threads = args.threads.unwrap_or(c.threads);
    c.max_batches_per_epoch = args.max_batches.or(c.max_batches_per_epoch);
    c.mirror = args.mirror;
    c.limit = args.limit;
    c.junction_share = args.junctions;
    c.gan_loss = match args.gan_loss.as_deref() {
        None | Some("least-squares") => GanLoss::LeastSquares,
        Some("vanilla") => GanLoss::Vanilla,
        Some(other) => bail!("--gan-loss {other}: expected least-squares or vanilla"),
    };
    Ok(c)
}

/// Runs `deepgoal train`.
pub fn run(args: &TrainArgs) -> anyhow::Result<()> {
    let (mut trainer, mut steps) = if args.resume {
        let (mut trainer, steps) =
            run::resume(&args.out, TrainDevice::Cpu).context("--resume needs the run's checkpoint")?;
        if let Some(epochs) = args.epochs {
            trainer.set_epochs(epochs);
        }
        if let Some(threads) = args.threads {
            trainer.set_threads(threads);
        }
        println!(
            "resuming {} after epoch {} ({} batches)",
            args.out.display(),
            trainer.epochs_done,
            trainer.batches_done
        );
        (trainer, steps)
    } else {
        if args.out.join(run::CHECKPOINT).exists() {
            bail!("{} already holds a run; pass --resume to continue it", args.out.display());
        }
        let model = args.model.context("--model is required for a new run")?;
        let init = args.init.as_deref().map(Weights::read).transpose()?;
        let mut trainer = Trainer::new(train_config(args, model)?, net_config(&args.config)?, init.as_ref())?;
        if let Some(path) = &args.encoder {
            trainer.take_encoder(&Weights::read(path)?)?;
        }
        (trainer, Vec::new())
    };
    let model = trainer.config().model;
    let mut bar = ProgressBar::hidden();
    let mut on_event = |event: RunEvent<'_>| match event {
        RunEvent::Loaded { samples, frames, shown, seconds } => {
            println!(
                "{model}: {samples} training samples ({frames} frames), {shown} sample frames, loaded in {seconds:.1} s"
            );
        }
        RunEvent::EpochStart { epoch, epochs, batches } => {
            bar = ProgressBar::new(batches as u64);
            bar.set_style(
                ProgressStyle::with_template(&format!(
                    "   epoch {epoch}/{epochs} [{{bar:30}}] {{pos}}/{{len}} {{msg}} eta {{eta}}"
                ))
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
        }
        RunEvent::Batch(l) => {
            bar.set_message(loss_text(model, l));
            bar.inc(1);
        }
        RunEvent::EpochDone { epoch, mean, seconds } => {
            bar.finish();
            println!("epoch {epoch}: {} ({seconds:.0} s)", loss_text(model, mean));
        }
    };
    let provenance = provenance(args);
    run::train_run(&mut trainer, &mut steps, &args.dataset, &args.out, None, &provenance, &mut on_event)?;
    println!("weights: {}", args.out.join(run::WEIGHTS).display());
    Ok(())
}

/// What a weight file records about how it was made (no paths of the machine it ran on).
fn provenance(args: &TrainArgs) -> BTreeMap<String, String> {
    let command: Vec<String> =
        std::iter::once("deepgoal".to_string()).chain(std::env::args().skip(1).map(|a| portable(&a))).collect();
    BTreeMap::from([
        ("deepgoal.command".into(), command.join(" ")),
        ("deepgoal.dataset".into(), portable(&args.dataset.to_string_lossy())),
        ("deepgoal.version".into(), env!("CARGO_PKG_VERSION").into()),
        ("deepgoal.commit".into(), deepgoal_core::recipe::commit()),
    ])
}
