//! The whole chain of a recipe (feature `train`): simulate → prepare (per arm) → basic → lstm
//! (from that arm's basic, encoder frozen) → pix2pix and e2e (once each) → eval, each stage skipped
//! when its record matches, resumed when it was interrupted (training from its last epoch
//! checkpoint), run afresh when its section or an input changed.

use std::collections::BTreeMap;
use std::path::Path;
use std::str::FromStr;
use std::time::Instant;

use super::run::{RunFolder, RunLock, StageRecord, Start, remove};
use super::stages::{
    self, EVAL, SIMULATE, dataset_dir, model_dir, prepare_stage, train_stage, variant_dir, variant_stage,
};
use super::{Arm, ModelSection, Recipe, RecipeError};
use crate::net::torch::run::{self as train_run, Budget, CHECKPOINT, RunEvent};
use crate::net::torch::run_log::{loss_text, portable};
use crate::net::torch::train::{GanLoss, TrainConfig, TrainDevice, Trainer};
use crate::net::{ModelKind, Weights};
use crate::progress::Progress;

/// The most batches between two checkpoints of a recipe's training: a kill loses at most
/// this much work.
pub const CHECKPOINT_BATCHES: usize = 50;

/// Where training runs: `cpu`, `cuda`, or `auto` (cuda when libtorch sees one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DeviceChoice {
    /// The CPU.
    #[default]
    Cpu,
    /// The first CUDA device; refused where there is none.
    Cuda,
    /// CUDA when available, else the CPU.
    Auto,
}

impl FromStr for DeviceChoice {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "cpu" => Ok(Self::Cpu),
            "cuda" => Ok(Self::Cuda),
            "auto" => Ok(Self::Auto),
            _ => Err(format!("device {s:?}: expected auto, cpu or cuda")),
        }
    }
}

impl DeviceChoice {
    /// The device training runs on; `cuda` without CUDA is an error.
    pub fn resolve(self) -> Result<TrainDevice, String> {
        let cuda = tch::Cuda::is_available();
        match self {
            Self::Cpu => Ok(TrainDevice::Cpu),
            Self::Cuda if cuda => Ok(TrainDevice::Cuda),
            Self::Cuda => Err("--device cuda: libtorch finds no CUDA device (use cpu or auto)".into()),
            Self::Auto => Ok(if cuda { TrainDevice::Cuda } else { TrainDevice::Cpu }),
        }
    }
}

/// How a recipe runs on this machine (not part of the recipe: it does not change the results
/// a stage records).
#[derive(Debug, Clone, Copy, Default)]
pub struct Machine {
    /// Where training runs.
    pub device: DeviceChoice,
    /// libtorch threads (default: the train config's).
    pub threads: Option<usize>,
}

/// Runs every stage of `recipe` in the run folder `out`; `on_line` hears a line per event
/// worth a line (a stage skipped, started or finished, an epoch), `progress` the long steps.
pub fn reproduce(
    recipe: &Recipe,
    out: &Path,
    machine: &Machine,
    progress: &dyn Progress,
    on_line: &mut dyn FnMut(&str),
) -> Result<(), RecipeError> {
    let device = machine.device.resolve().map_err(|e| RecipeError::new(&recipe.path, e))?;
    let _lock = RunLock::take(out)?;
    let run = RunFolder::new(out, super::commit());
    let f = &recipe.file;

    let record = run.expected(SIMULATE, &recipe.simulate_section(), &[])?;
    stage(&run, SIMULATE, &record, on_line, |start, on_line| {
        if start == Start::Fresh {
            remove(&out.join("drives"))?;
        }
        stages::simulate(recipe, out, on_line)
    })?;

    for arm in &f.arms {
        let name = prepare_stage(arm);
        let record = run.expected(&name, &recipe.prepare_section(arm), &[SIMULATE.into()])?;
        stage(&run, &name, &record, on_line, |start, on_line| {
            let dir = dataset_dir(out, arm);
            if start == Start::Fresh || !dir.join("manifest.csv").is_file() {
                remove(&dir)?;
                let summary = stages::prepare(recipe, arm, out, progress)?;
                on_line(&summary);
            }
            Ok(())
        })?;
    }

    // A model for every arm before the next model: the arms' basics, which tell most about
    // them, are done first. pix2pix and e2e train once.
    let mut trained = Vec::new();
    for (kind, section) in f.models.given() {
        let arms: Vec<&Arm> =
            if stages::trains_once(kind) { vec![recipe.shared_arm()] } else { f.arms.iter().collect() };
        for arm in arms {
            let model = Model { kind, section, arm, variant: None };
            trained.push(train(recipe, &run, &model, device, machine, progress, on_line)?);
        }
    }
    for arm in &f.arms {
        for (variant, kind, section) in recipe.variants_of(arm) {
            let model = Model { kind, section: &section, arm, variant: Some(&variant.name) };
            trained.push(train(recipe, &run, &model, device, machine, progress, on_line)?);
        }
    }

    if f.eval.is_some() {
        let record = run.expected(EVAL, &recipe.eval_section(), &trained)?;
        stage(&run, EVAL, &record, on_line, |_, on_line| stages::eval(recipe, out, progress, on_line))?;
    }
    Ok(())
}

/// Runs one stage unless its record matches: `work` gets whether to resume.
fn stage(
    run: &RunFolder,
    name: &str,
    record: &StageRecord,
    on_line: &mut dyn FnMut(&str),
    work: impl FnOnce(Start, &mut dyn FnMut(&str)) -> Result<(), RecipeError>,
) -> Result<(), RecipeError> {
    let start = run.begin(name, record)?;
    match start {
        Start::Done => {
            on_line(&format!("{name}: up to date"));
            return Ok(());
        }
        Start::Resume => on_line(&format!("{name}: resuming")),
        Start::Fresh => on_line(&format!("{name}: starting")),
    }
    let started = Instant::now();
    work(start, on_line)?;
    let seconds = started.elapsed().as_secs_f64();
    run.finish(name, record, seconds)?;
    on_line(&format!("{name}: done in {seconds:.1} s"));
    Ok(())
}

/// The train config of a model section on an arm.
fn train_config(kind: ModelKind, section: &ModelSection, arm: &Arm, machine: &Machine) -> TrainConfig {
    let mut c = TrainConfig::defaults(kind);
    c.batch_size = section.batch_size.unwrap_or(c.batch_size);
    c.lr = section.lr.unwrap_or(c.lr);
    c.seed = section.seed.unwrap_or(c.seed);
    c.threads = machine.threads.unwrap_or(c.threads);
    c.gan_loss = if section.gan_loss.as_deref() == Some("vanilla") { GanLoss::Vanilla } else { GanLoss::LeastSquares };
    c.mirror = section.mirror;
    c.limit = section.limit;
    // e2e skips branch samples, so a junction share would pick its samples by another rule.
    c.junction_share = if kind == ModelKind::E2e { None } else { arm.junction_share };
    c
}

/// One model a training stage trains: its kind and section, the arm whose data it learns, and
/// the variant it is, if one.
struct Model<'a> {
    kind: ModelKind,
    section: &'a ModelSection,
    arm: &'a Arm,
    variant: Option<&'a str>,
}

/// Trains one model (a stage); returns the stage's name.
fn train(
    recipe: &Recipe,
    run: &RunFolder,
    model: &Model<'_>,
    device: TrainDevice,
    machine: &Machine,
    progress: &dyn Progress,
    on_line: &mut dyn FnMut(&str),
) -> Result<String, RecipeError> {
    let Model { kind, section, arm, variant } = *model;
    let name = variant_stage(kind, arm, variant);
    let net =
        recipe.nets.get(&kind).cloned().ok_or_else(|| RecipeError::new(&recipe.path, format!("models.{kind}")))?;
    let config = train_config(kind, section, arm, machine);
    let section_text = format!(
        "{}\n{}\njunction_share = {:?}",
        toml::to_string(section).unwrap_or_default(),
        toml::to_string(&net).unwrap_or_default(),
        config.junction_share
    );
    let mut inputs = vec![prepare_stage(arm)];
    if kind == ModelKind::Lstm {
        inputs.push(train_stage(ModelKind::Basic, arm));
    }
    let record = run.expected(&name, &section_text, &inputs)?;
    let dir = variant_dir(&run.dir, kind, arm, variant);
    let dataset = dataset_dir(&run.dir, arm);
    let frames = if kind.is_sequential() { net.frames } else { 1 };
    let budget =
        Budget { batches: section.budget.div_ceil(config.batch_size * frames), checkpoint_batches: CHECKPOINT_BATCHES };
    let provenance = BTreeMap::from([
        ("deepgoal.recipe".to_string(), portable(&recipe.path.to_string_lossy())),
        ("deepgoal.recipe_sha256".to_string(), recipe.sha256.0.clone()),
        ("deepgoal.split_sha256".to_string(), recipe.sha256.1.clone()),
        ("deepgoal.stage".to_string(), name.clone()),
        ("deepgoal.budget_samples".to_string(), section.budget.to_string()),
        ("deepgoal.version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ("deepgoal.commit".to_string(), super::commit()),
    ]);
    stage(run, &name, &record, on_line, |start, on_line| {
        let failed = |e: crate::net::NetError| RecipeError::new(&dir, e);
        if start == Start::Fresh {
            remove(&dir)?;
        }
        let (mut trainer, mut steps) = if dir.join(CHECKPOINT).is_file() {
            let (mut trainer, steps) = train_run::resume(&dir, device).map_err(failed)?;
            if let Some(threads) = machine.threads {
                trainer.set_threads(threads);
            }
            on_line(&format!("{name}: from the checkpoint after epoch {}", trainer.epochs_done));
            (trainer, steps)
        } else {
            let init = if kind == ModelKind::Lstm {
                let path = model_dir(&run.dir, ModelKind::Basic, arm).join(CHECKPOINT);
                Some(Weights::read(&path).map_err(|e| RecipeError::new(&path, e))?)
            } else {
                None
            };
            (Trainer::new_on(config.clone(), net.clone(), init.as_ref(), device).map_err(failed)?, Vec::new())
        };
        // One bar over the stage's batches (its ETA the stage's, begun at the first epoch the
        // run does: the budget becomes epochs once the data is loaded), the losses beside it.
        let mut epoch_of = String::new();
        let mut on_event = |event: RunEvent<'_>| match event {
            RunEvent::Loaded { samples, frames, .. } => {
                on_line(&format!("{name}: {samples} training samples ({frames} frames)"));
            }
            RunEvent::EpochStart { epoch, epochs, batches } => {
                if epoch_of.is_empty() {
                    progress.begin(&name, (epochs * batches) as u64);
                    progress.skip(((epoch - 1) * batches) as u64);
                }
                epoch_of = format!("epoch {epoch}/{epochs}");
                progress.status(&epoch_of);
            }
            RunEvent::Batch(losses) => {
                progress.advance(1);
                progress.status(&format!("{epoch_of}: {}", loss_text(kind, losses)));
            }
            RunEvent::EpochDone { epoch, mean, seconds } => {
                on_line(&format!("{name}: epoch {epoch}: {} ({seconds:.0} s)", loss_text(kind, mean)));
            }
        };
        let result =
            train_run::train_run(&mut trainer, &mut steps, &dataset, &dir, Some(budget), &provenance, &mut on_event);
        progress.end();
        result.map_err(failed)
    })?;
    Ok(name)
}
