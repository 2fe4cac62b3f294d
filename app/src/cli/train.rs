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
use deepgoal_core::fsio::write_atomic;
use deepgoal_core::net::data::{Subset, TrainingSet};
use deepgoal_core::net::torch::train::{GanLoss, Plane, StepLosses, TrainConfig, Trainer, batch_planes};
use deepgoal_core::net::{ModelKind, NetConfig, Weights};
use image::{ImageFormat, Rgb, RgbImage};
use indicatif::{ProgressBar, ProgressStyle};
use tch::Tensor;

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
/// Test frames shown in each epoch's sample image.
const SAMPLE_FRAMES: usize = 4;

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

fn loss_text(model: ModelKind, l: &StepLosses) -> String {
    match model {
        ModelKind::E2e => format!("mse {:.4}", l.command),
        _ => format!("D {:.3} G {:.3} L1 {:.4}", l.d, l.g_gan, l.l1),
    }
}

/// A path as a weight file records it: absolute paths (of this machine) by their last component.
fn portable(arg: &str) -> String {
    let path = Path::new(arg);
    if path.is_absolute() {
        path.file_name().map_or_else(|| arg.to_string(), |n| n.to_string_lossy().into_owned())
    } else {
        arg.to_string()
    }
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

const STEPS_HEADER: &str = "batch,d,g_gan,l1,command";

fn write_steps(path: &Path, steps: &[StepLosses]) -> anyhow::Result<()> {
    let mut text = format!("{STEPS_HEADER}\n");
    for (i, s) in steps.iter().enumerate() {
        text.push_str(&format!("{},{},{},{},{}\n", i + 1, s.d, s.g_gan, s.l1, s.command));
    }
    write_atomic(path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))
}

/// The first `batches` rows of a run's steps.csv (the checkpoint's; later rows were lost work).
fn read_steps(path: &Path, batches: usize) -> anyhow::Result<Vec<StepLosses>> {
    let Ok(text) = std::fs::read_to_string(path) else { return Ok(Vec::new()) };
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1).take(batches) {
        let v: Vec<f64> = line
            .split(',')
            .skip(1)
            .map(str::parse)
            .collect::<Result<_, _>>()
            .with_context(|| format!("{} line {}: not numbers", path.display(), n + 1))?;
        let [d, g_gan, l1, command] = v[..] else { bail!("{} line {}: expected 5 columns", path.display(), n + 1) };
        out.push(StepLosses { d, g_gan, l1, command });
    }
    Ok(out)
}

fn append_log(path: &Path, epoch: usize, batches: usize, mean: &StepLosses, seconds: f64) -> anyhow::Result<()> {
    let mut text =
        std::fs::read_to_string(path).unwrap_or_else(|_| "epoch,batches,d,g_gan,l1,command,seconds\n".into());
    // A repeated epoch (resumed after a crash mid-epoch) replaces its row.
    let mut lines: Vec<&str> = text.lines().filter(|l| !l.starts_with(&format!("{epoch},"))).collect();
    let row = format!("{epoch},{batches},{},{},{},{},{seconds:.1}", mean.d, mean.g_gan, mean.l1, mean.command);
    lines.push(&row);
    text = lines.join("\n") + "\n";
    write_atomic(path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))
}

/// One panel per loss (D red, G adversarial blue, L1 green; e2e: MSE), a 25-batch moving mean,
/// each scaled to its own range.
fn plot_losses(path: &Path, model: ModelKind, steps: &[StepLosses]) -> anyhow::Result<()> {
    let series: Vec<(Vec<f64>, Rgb<u8>)> = match model {
        ModelKind::E2e => vec![(steps.iter().map(|s| s.command).collect(), Rgb([200, 120, 0]))],
        _ => vec![
            (steps.iter().map(|s| s.d).collect(), Rgb([200, 40, 40])),
            (steps.iter().map(|s| s.g_gan).collect(), Rgb([40, 80, 200])),
            (steps.iter().map(|s| s.l1).collect(), Rgb([30, 150, 60])),
        ],
    };
    let (w, panel_h) = (600u32, 150u32);
    let mut image = RgbImage::from_pixel(w, panel_h * series.len() as u32, Rgb([255, 255, 255]));
    for (p, (values, colour)) in series.iter().enumerate() {
        let smooth: Vec<f64> = (0..values.len())
            .map(|i| {
                let lo = i.saturating_sub(24);
                values[lo..=i].iter().sum::<f64>() / (i + 1 - lo) as f64
            })
            .collect();
        let (lo, hi) = smooth.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        let span = (hi - lo).max(1e-12);
        let top = p as u32 * panel_h;
        for x in 0..w {
            image.put_pixel(x, top + panel_h - 1, Rgb([180, 180, 180]));
        }
        for (i, v) in smooth.iter().enumerate() {
            let x = (i as u64 * u64::from(w - 1) / (smooth.len() as u64 - 1).max(1)) as u32;
            let y = top + 5 + ((hi - v) / span * f64::from(panel_h - 10)) as u32;
            image.put_pixel(x, y.min(top + panel_h - 2), *colour);
        }
    }
    let mut bytes = std::io::Cursor::new(Vec::new());
    image.write_to(&mut bytes, ImageFormat::Png)?;
    write_atomic(path, bytes.get_ref()).with_context(|| format!("writing {}", path.display()))
}

fn plane_image(t: &Tensor, h: usize, w: usize) -> RgbImage {
    let values = Vec::<f32>::try_from(&t.contiguous().view([-1])).unwrap_or_default();
    let channels = values.len() / (h * w);
    RgbImage::from_fn(w as u32, h as u32, |x, y| {
        let at = |c: usize| {
            let v = values[(c.min(channels - 1) * h + y as usize) * w + x as usize];
            ((v + 1.0) * 127.5).clamp(0.0, 255.0) as u8
        };
        Rgb([at(0), at(1), at(2)])
    })
}

/// Camera | route | target | prediction for the first test frames, one row each.
fn write_samples(path: &Path, trainer: &Trainer, data: &TrainingSet) -> anyhow::Result<()> {
    let (h, w) = (data.height, data.width);
    let model = trainer.config().model;
    let rows: Vec<_> = data.samples.iter().take(SAMPLE_FRAMES).collect();
    let mut sheet = RgbImage::from_pixel(4 * w as u32, (h * rows.len()) as u32, Rgb([0, 0, 0]));
    for (r, sample) in rows.iter().enumerate() {
        let one = [*sample];
        let last = |plane| batch_planes(data, &one, false, plane).select(1, 0).select(0, 0);
        let mut panels = vec![plane_image(&last(Plane::Camera), h, w), plane_image(&last(Plane::Route), h, w)];
        panels.push(plane_image(&last(Plane::Target), h, w));
        let sequential = model.is_sequential();
        let camera = batch_planes(data, &one, sequential, Plane::Camera);
        let input = if model.input_channels() == 6 {
            Tensor::cat(&[camera, batch_planes(data, &one, sequential, Plane::Route)], 2)
        } else {
            camera
        };
        if let Some(p) = trainer.predict(&input) {
            let steps = p.size()[1];
            let probability = p.select(1, steps - 1).select(0, 0) * 2.0 - 1.0;
            panels.push(plane_image(&probability, h, w));
        }
        for (c, panel) in panels.iter().enumerate() {
            image::imageops::replace(&mut sheet, panel, (c * w) as i64, (r * h) as i64);
        }
    }
    let mut bytes = std::io::Cursor::new(Vec::new());
    sheet.write_to(&mut bytes, ImageFormat::Png)?;
    write_atomic(path, bytes.get_ref()).with_context(|| format!("writing {}", path.display()))
}
