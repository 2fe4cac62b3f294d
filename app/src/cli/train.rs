//! `deepgoal train` (feature `train`): trains one network on a prepared dataset with libtorch.
//!
//! The run folder holds `checkpoint.safetensors` (both networks, optimizer moments, counters;
//! written atomically after every epoch), `weights.safetensors` (the network alone, what the
//! engines load), `steps.csv` (losses per batch), `log.csv` (per epoch), `losses.png` and
//! `samples/epoch_NNN.png` (camera | route | target | prediction of a few test frames).
//! `--resume` continues from the checkpoint; the same seed gives the same weights.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;
use deepgoal_core::dataset::Split;
use deepgoal_core::net::data::{Subset, TrainingSet};
use deepgoal_core::net::torch::run_log::{
    SAMPLE_FRAMES, append_log, loss_text, plot_losses, portable, read_steps, write_samples, write_steps,
};
use deepgoal_core::net::torch::train::{GanLoss, TrainConfig, Trainer};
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

const CHECKPOINT: &str = "checkpoint.safetensors";
const WEIGHTS: &str = "weights.safetensors";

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
    let checkpoint_path = args.out.join(CHECKPOINT);
    let (mut trainer, mut steps) = if args.resume {
        // A run killed while writing its checkpoint or logs leaves their temporary files.
        let _ = deepgoal_core::fsio::remove_stale_temps(&args.out);
        let checkpoint = Weights::read(&checkpoint_path).context("--resume needs the run's checkpoint")?;
        let mut trainer = Trainer::resume(&checkpoint)?;
        if let Some(epochs) = args.epochs {
            trainer.set_epochs(epochs);
        }
        if let Some(threads) = args.threads {
            trainer.set_threads(threads);
        }
        let steps = read_steps(&args.out.join("steps.csv"), trainer.batches_done)?;
        println!(
            "resuming {} after epoch {} ({} batches)",
            args.out.display(),
            trainer.epochs_done,
            trainer.batches_done
        );
        (trainer, steps)
    } else {
        if checkpoint_path.exists() {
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
    let config = trainer.config().clone();
    let net = trainer.net_config().clone();

    let started = Instant::now();
    let windows = config.model.is_sequential();
    let train = TrainingSet::load(&args.dataset, &net, Split::Train, config.subset(), windows)?;
    if config.junction_share.is_some() && !train.samples.iter().any(|s| s.branch.is_some()) {
        bail!(
            "{}: --junctions found no junction frame with branch samples (prepare the dataset with --branches)",
            args.dataset.display()
        );
    }
    let test = TrainingSet::load(&args.dataset, &net, Split::Test, Subset::limit(Some(SAMPLE_FRAMES)), windows)?;
    // The run folder appears only once its data has loaded: a refused run leaves nothing.
    std::fs::create_dir_all(args.out.join("samples")).with_context(|| format!("creating {}", args.out.display()))?;
    println!(
        "{}: {} training samples ({} frames), {} sample frames, loaded in {:.1} s",
        config.model,
        train.samples.len(),
        train.frame_count(),
        test.samples.len(),
        started.elapsed().as_secs_f64()
    );
    let batches = trainer.batches_per_epoch(&train);
    while trainer.epochs_done < config.epochs {
        let epoch = trainer.epochs_done + 1;
        let bar = ProgressBar::new(batches as u64);
        bar.set_style(
            ProgressStyle::with_template(&format!(
                "   epoch {epoch}/{} [{{bar:30}}] {{pos}}/{{len}} {{msg}} eta {{eta}}",
                config.epochs
            ))
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        let epoch_start = Instant::now();
        let mean = trainer.train_epoch(&train, |l| {
            steps.push(*l);
            bar.set_message(loss_text(config.model, l));
            bar.inc(1);
        })?;
        bar.finish();
        let seconds = epoch_start.elapsed().as_secs_f64();
        let extra = provenance(args, &config, trainer.batches_done);
        trainer.weights(extra).write(&args.out.join(WEIGHTS))?;
        write_steps(&args.out.join("steps.csv"), &steps)?;
        append_log(&args.out.join("log.csv"), epoch, trainer.batches_done, &mean, seconds)?;
        plot_losses(&args.out.join("losses.png"), config.model, &steps)?;
        if config.model != ModelKind::E2e {
            let shown = if test.samples.is_empty() { &train } else { &test };
            write_samples(&args.out.join(format!("samples/epoch_{epoch:03}.png")), &trainer, shown)?;
        }
        // Last: a crash before this line repeats the epoch on resume, never skips it.
        trainer.checkpoint().write(&checkpoint_path)?;
        println!("epoch {epoch}: {} ({seconds:.0} s)", loss_text(config.model, &mean));
    }
    println!("weights: {}", args.out.join(WEIGHTS).display());
    Ok(())
}

/// What a weight file records about how it was made (no paths of the machine it ran on).
fn provenance(args: &TrainArgs, config: &TrainConfig, batches: usize) -> BTreeMap<String, String> {
    let command: Vec<String> =
        std::iter::once("deepgoal".to_string()).chain(std::env::args().skip(1).map(|a| portable(&a))).collect();
    BTreeMap::from([
        ("deepgoal.command".into(), command.join(" ")),
        ("deepgoal.dataset".into(), portable(&args.dataset.to_string_lossy())),
        ("deepgoal.train_config".into(), toml::to_string(config).unwrap_or_default()),
        ("deepgoal.batches".into(), batches.to_string()),
        ("deepgoal.version".into(), env!("CARGO_PKG_VERSION").into()),
        ("deepgoal.commit".into(), commit()),
    ])
}

/// The commit of the working directory's repository, or `unknown` outside one.
fn commit() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "--short", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map_or_else(|| "unknown".into(), |o| String::from_utf8_lossy(&o.stdout).trim().to_string())
}
