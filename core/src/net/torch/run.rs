//! One training run in its folder, epoch by epoch: what `deepgoal train` and a recipe's
//! training stages both run. After every epoch it writes `weights.safetensors`, `steps.csv`,
//! `log.csv`, `losses.png`, the epoch's sample sheet and, last, `checkpoint.safetensors`, so a
//! run killed at any moment resumes from its last whole epoch ([`resume`]).

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use super::run_log::{SAMPLE_FRAMES, append_log, plot_losses, read_steps, write_samples, write_steps};
use super::train::{StepLosses, TrainDevice, Trainer};
use crate::dataset::Split;
use crate::net::data::{Subset, TrainingSet};
use crate::net::{ModelKind, NetError, Weights};

/// The checkpoint's file name in a run folder.
pub const CHECKPOINT: &str = "checkpoint.safetensors";

/// The weight file's name in a run folder.
pub const WEIGHTS: &str = "weights.safetensors";

/// What a run reports while it trains.
#[derive(Debug)]
pub enum RunEvent<'a> {
    /// The dataset is in memory.
    Loaded {
        /// Training samples.
        samples: usize,
        /// Frames they read.
        frames: usize,
        /// Frames of the sample sheets.
        shown: usize,
        /// Loading time, seconds.
        seconds: f64,
    },
    /// An epoch starts.
    EpochStart {
        /// Its number, from 1.
        epoch: usize,
        /// Epochs in all.
        epochs: usize,
        /// Batches it runs.
        batches: usize,
    },
    /// A batch was trained.
    Batch(&'a StepLosses),
    /// An epoch's files (checkpoint last) are written.
    EpochDone {
        /// Its number, from 1.
        epoch: usize,
        /// Its mean losses.
        mean: &'a StepLosses,
        /// Its time, seconds.
        seconds: f64,
    },
}

/// A training budget: batches in all, run as epochs of at most `checkpoint_batches` each (an
/// epoch ends with a checkpoint).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Budget {
    /// Batches in all (at least; rounded up to whole epochs).
    pub batches: usize,
    /// The most batches between two checkpoints.
    pub checkpoint_batches: usize,
}

/// The trainer (on `device`) and the per-batch losses of the run in `out`, from its checkpoint
/// (temporary files a kill left behind are removed first).
pub fn resume(out: &Path, device: TrainDevice) -> Result<(Trainer, Vec<StepLosses>), NetError> {
    // A run killed while writing its checkpoint or logs leaves their temporary files.
    let _ = crate::fsio::remove_stale_temps(out);
    let checkpoint = Weights::read(&out.join(CHECKPOINT))?;
    let trainer = Trainer::resume_on(&checkpoint, device)?;
    let steps = read_steps(&out.join("steps.csv"), trainer.batches_done)?;
    Ok((trainer, steps))
}

/// Trains `trainer` on `dataset` up to its configured epochs, writing the run folder `out`
/// after every epoch; `steps` are the losses of the batches already done (a resumed run's).
/// A `budget` sets the epochs of a fresh run from the dataset's size (a resumed run keeps the
/// ones its checkpoint holds). `provenance` goes into the weight file's metadata, beside the
/// train config and the batch count.
pub fn train_run(
    trainer: &mut Trainer,
    steps: &mut Vec<StepLosses>,
    dataset: &Path,
    out: &Path,
    budget: Option<Budget>,
    provenance: &BTreeMap<String, String>,
    on_event: &mut dyn FnMut(RunEvent<'_>),
) -> Result<(), NetError> {
    let started = Instant::now();
    let (config, net) = (trainer.config().clone(), trainer.net_config().clone());
    let windows = config.model.is_sequential();
    let train = TrainingSet::load(dataset, &net, Split::Train, config.subset(), windows)?;
    if config.junction_share.is_some() && !train.samples.iter().any(|s| s.branch.is_some()) {
        return Err(NetError::Dataset {
            path: dataset.to_path_buf(),
            message: "--junctions found no junction frame with branch samples (prepare the dataset with --branches)"
                .into(),
        });
    }
    let test = TrainingSet::load(dataset, &net, Split::Test, Subset::limit(Some(SAMPLE_FRAMES)), windows)?;
    if let Some(budget) = budget.filter(|_| trainer.batches_done == 0) {
        trainer.plan_budget(&train, budget.batches, budget.checkpoint_batches)?;
    }
    let config = trainer.config().clone();
    // The run folder appears only once its data has loaded: a refused run leaves nothing.
    let io = |e: std::io::Error| NetError::RunFile { path: out.to_path_buf(), message: e.to_string() };
    std::fs::create_dir_all(out.join("samples")).map_err(io)?;
    on_event(RunEvent::Loaded {
        samples: train.samples.len(),
        frames: train.frame_count(),
        shown: test.samples.len(),
        seconds: started.elapsed().as_secs_f64(),
    });
    let batches = trainer.batches_per_epoch(&train);
    while trainer.epochs_done < config.epochs {
        let epoch = trainer.epochs_done + 1;
        on_event(RunEvent::EpochStart { epoch, epochs: config.epochs, batches });
        let epoch_start = Instant::now();
        let mean = trainer.train_epoch(&train, |l| {
            steps.push(*l);
            on_event(RunEvent::Batch(l));
        })?;
        let seconds = epoch_start.elapsed().as_secs_f64();
        let mut extra = provenance.clone();
        extra.insert("deepgoal.train_config".into(), toml::to_string(&config).unwrap_or_default());
        extra.insert("deepgoal.batches".into(), trainer.batches_done.to_string());
        trainer.weights(extra).write(&out.join(WEIGHTS))?;
        write_steps(&out.join("steps.csv"), steps)?;
        append_log(&out.join("log.csv"), epoch, trainer.batches_done, &mean, seconds)?;
        plot_losses(&out.join("losses.png"), config.model, steps)?;
        if config.model != ModelKind::E2e {
            let shown = if test.samples.is_empty() { &train } else { &test };
            write_samples(&out.join(format!("samples/epoch_{epoch:03}.png")), trainer, shown)?;
        }
        // Last: a crash before this line repeats the epoch on resume, never skips it.
        trainer.checkpoint().write(&out.join(CHECKPOINT))?;
        on_event(RunEvent::EpochDone { epoch, mean: &mean, seconds });
    }
    Ok(())
}
