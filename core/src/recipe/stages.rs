//! The stages of a recipe that need no libtorch: simulating the training worlds' drives,
//! preparing each arm's dataset, and evaluating each arm's generators on the recipe's worlds
//! (the code of `deepgoal eval-worlds`) into `report.md`, then shipping the better arm's files
//! into `weights/`. Where each stage keeps its outputs in the run folder, and the section of
//! the recipe each depends on.

use std::fmt::Write;
use std::path::{Path, PathBuf};

use super::run::remove_partials;
use super::{Arm, Recipe, RecipeError};
use crate::dataset::{DatasetConfig, DatasetWriter, PrepareOptions, drive_folders};
use crate::eval::report::paper_name;
use crate::eval::report::worlds::{CSV_HEADER, WorldRow, WorldsEval, csv_rows, markdown_table, shapes_table};
use crate::fsio::write_atomic;
use crate::net::{Generator, ModelKind, Weights};
use crate::progress::Progress;
use crate::route::align::Window;
use crate::route::local::LocalRouteConfig;
use crate::sim::split::{EvalDrives, WorldEntry, WorldSplit};

/// The name of the simulate stage.
pub const SIMULATE: &str = "simulate";

/// The name of the eval stage.
pub const EVAL: &str = "eval";

/// The name of an arm's prepare stage.
pub fn prepare_stage(arm: &Arm) -> String {
    format!("prepare-{}", arm.name)
}

/// Whether a model trains once for all arms, on [`Recipe::shared_arm`]: pix2pix and e2e never
/// see the route, so what tells the arms apart (branch samples: one camera frame with each
/// branch's route and label) would only show them one image with several labels. The arms'
/// tables then share them.
pub fn trains_once(kind: ModelKind) -> bool {
    matches!(kind, ModelKind::Pix2pix | ModelKind::E2e)
}

/// The name of a model's training stage: `KIND-ARM`, or `KIND` for one that
/// [`trains_once`].
pub fn train_stage(kind: ModelKind, arm: &Arm) -> String {
    if trains_once(kind) { kind.to_string() } else { format!("{kind}-{}", arm.name) }
}

/// The name of a model's training stage, or of its variant's: `KIND-ARM-VARIANT` (a variant
/// trains on its own arm).
pub fn variant_stage(kind: ModelKind, arm: &Arm, variant: Option<&str>) -> String {
    match variant {
        Some(variant) => format!("{kind}-{}-{variant}", arm.name),
        None => train_stage(kind, arm),
    }
}

/// A model's training run folder, or its variant's: `RUN/models/ARM/KIND-VARIANT`.
pub fn variant_dir(run: &Path, kind: ModelKind, arm: &Arm, variant: Option<&str>) -> PathBuf {
    match variant {
        Some(variant) => run.join("models").join(&arm.name).join(format!("{kind}-{variant}")),
        None => model_dir(run, kind, arm),
    }
}

/// `RUN/drives/WORLD`: a training world's drives.
pub fn drives_dir(run: &Path, world: &str) -> PathBuf {
    run.join("drives").join(world)
}

/// `RUN/datasets/ARM`: an arm's dataset.
pub fn dataset_dir(run: &Path, arm: &Arm) -> PathBuf {
    run.join("datasets").join(&arm.name)
}

/// `RUN/models/ARM/KIND` (`RUN/models/KIND` for one that [`trains_once`]): a model's
/// training run folder.
pub fn model_dir(run: &Path, kind: ModelKind, arm: &Arm) -> PathBuf {
    if trains_once(kind) {
        run.join("models").join(kind.name())
    } else {
        run.join("models").join(&arm.name).join(kind.name())
    }
}

fn toml_text<T: serde::Serialize>(value: &T) -> String {
    toml::to_string(value).unwrap_or_default()
}

impl Recipe {
    fn entry(&self, name: &str) -> Result<&WorldEntry, RecipeError> {
        self.split
            .worlds
            .iter()
            .find(|w| w.name == name)
            .ok_or_else(|| RecipeError::new(&self.path, format!("world {name:?} is not in the split")))
    }

    fn training_drives(&self) -> EvalDrives {
        let s = &self.file.simulate;
        EvalDrives {
            scenario: s.scenario.clone(),
            drives: s.drives,
            frames: s.frames,
            seed: s.seed,
            randomize_appearance: s.randomize_appearance,
        }
    }

    /// What the simulate stage depends on: `[simulate]` and the split.
    pub fn simulate_section(&self) -> String {
        format!("{}\n{}", toml_text(&self.file.simulate), self.split_text)
    }

    /// What an arm's prepare stage depends on: `[prepare]`, whether the arm has branch samples
    /// and the networks' input size.
    pub fn prepare_section(&self, arm: &Arm) -> String {
        format!("{}\nbranches = {}\ninput = {:?}", toml_text(&self.file.prepare), arm.branches, self.input_size())
    }

    /// What `[eval]` depends on: its section, the split and the models evaluated.
    pub fn eval_section(&self) -> String {
        format!("{}\n{}", toml_text(&self.file.eval), self.split_text)
    }
}

/// Simulates the training worlds' drives into `RUN/drives/WORLD/` (drives already there are
/// kept: each is written whole, so a killed run resumes at the next one).
pub fn simulate(recipe: &Recipe, run: &Path, on_line: &mut dyn FnMut(&str)) -> Result<(), RecipeError> {
    let drives = recipe.training_drives();
    for name in &recipe.file.simulate.worlds {
        let entry = recipe.entry(name)?;
        let dir = drives_dir(run, name);
        remove_partials(&dir)?;
        let maps = recipe.split.load(entry).map_err(|e| RecipeError::new(&dir, e))?;
        WorldSplit::world_drives(&maps, &drives, &dir, &mut |drive| on_line(&format!("{name}: simulating {drive}")))
            .map_err(|e| RecipeError::new(&dir, e))?;
    }
    Ok(())
}

/// Prepares an arm's dataset at `RUN/datasets/ARM` from every training world's drives, each
/// drive's route images over its own world's roads (written whole or not at all).
pub fn prepare(recipe: &Recipe, arm: &Arm, run: &Path, progress: &dyn Progress) -> Result<String, RecipeError> {
    let p = &recipe.file.prepare;
    let fail = |e: String| RecipeError::new(&recipe.path, e);
    let (height, width) = recipe.input_size();
    let options = PrepareOptions {
        dataset: DatasetConfig { seed: p.seed, ..DatasetConfig::default() },
        route: LocalRouteConfig { height, width, ..LocalRouteConfig::default() },
        offset_level: p.offset_level.parse().map_err(|e| fail(format!("prepare.offset_level: {e}")))?,
        yaw_sigma_deg: p.yaw_sigma_deg,
        source: p.source.parse().map_err(|e| fail(format!("prepare.source: {e}")))?,
        window: if p.window == 0 { Window::Full } else { Window::Band(p.window) },
        test_drives: Vec::new(),
        branches: arm.branches,
        preview: 0,
        ..PrepareOptions::default()
    };
    let mut worlds = Vec::new();
    for name in &recipe.file.simulate.worlds {
        let maps = recipe.split.load(recipe.entry(name)?).map_err(fail)?;
        worlds.push((drives_dir(run, name), maps.full));
    }
    let out = dataset_dir(run, arm);
    remove_partials(&run.join("datasets"))?;
    let dataset_error = |e: crate::dataset::DatasetError| RecipeError::new(&out, e);
    let first = worlds.first().map(|(_, map)| map);
    let mut writer = DatasetWriter::create(&out, options, first).map_err(dataset_error)?;
    for (dir, map) in &worlds {
        for folder in drive_folders(std::slice::from_ref(dir)).map_err(dataset_error)? {
            writer.add_drive_on(&folder, map).map_err(dataset_error)?;
        }
    }
    let summary = writer.finish(progress).map_err(dataset_error)?;
    Ok(summary.to_string())
}

/// A table of the report: the models' budgets and their rows per world.
struct Table {
    markdown: String,
    rows: Vec<WorldRow>,
}

/// Evaluates the generators among `models` (kind, section, run folder) on `worlds`; e2e's
/// only line is its budget.
fn evaluate_models(
    eval: &WorldsEval<'_>,
    worlds: &[&WorldEntry],
    models: &[(ModelKind, super::ModelSection, PathBuf)],
    label: &str,
    progress: &dyn Progress,
    on_line: &mut dyn FnMut(&str),
) -> Result<Table, RecipeError> {
    let mut generators = Vec::new();
    let mut budgets = String::from("| model | budget (samples) | seen (samples) |\n|---|---|---|\n");
    for (kind, model, dir) in models {
        let path = dir.join("weights.safetensors");
        let weights = Weights::read(&path).map_err(|e| RecipeError::new(&path, e))?;
        let seen = samples_seen(&weights).map_or_else(|| "?".to_string(), |n| n.to_string());
        let _ = writeln!(budgets, "| {} | {} | {seen} |", paper_name(*kind), model.budget);
        if *kind != ModelKind::E2e {
            generators.push(Generator::from_weights(&weights).map_err(|e| RecipeError::new(&path, e))?);
        }
    }
    let refs: Vec<&Generator> = generators.iter().collect();
    let rows: Vec<WorldRow> = eval
        .evaluate(worlds, &refs, progress, &mut |world, _, seconds| {
            on_line(&format!("eval {label}: {world} ({seconds:.0} s)"));
        })
        .map_err(|e| RecipeError::new(eval.drives_dir, e))?;
    let markdown =
        format!("{budgets}\n{}\nBranch-following by junction shape:\n\n{}", markdown_table(&rows), shapes_table(&rows));
    Ok(Table { markdown, rows })
}

fn write_csv(path: &Path, rows: &[WorldRow]) -> Result<(), RecipeError> {
    let csv = format!("{CSV_HEADER}\n{}", csv_rows(rows));
    write_atomic(path, csv.as_bytes()).map_err(|e| RecipeError::new(path, e))
}

/// How many training samples a weight file's run saw: batches × batch size (× k for a model
/// of sequences), from its metadata.
fn samples_seen(weights: &Weights) -> Option<usize> {
    let batches: usize = weights.extra.get("deepgoal.batches")?.parse().ok()?;
    let config: toml::Table = weights.extra.get("deepgoal.train_config")?.parse().ok()?;
    let batch_size = usize::try_from(config.get("batch_size")?.as_integer()?).ok()?;
    let frames = if weights.kind.is_sequential() { weights.config.frames } else { 1 };
    Some(batches * batch_size * frames)
}

/// Evaluates each arm's generators on `[eval]`'s worlds (their drives simulated once into
/// `RUN/eval/drives-HASH/WORLD/`, HASH of the drives' settings) and writes `RUN/report.md`
/// (and `RUN/eval/ARM.csv`): per arm its models' budgets and the worlds table. Then the arm
/// `choose_arm` picks ships: its files go into [`shipped_dir`] (which is emptied when no arm
/// can be judged, and the report says so).
pub fn eval(
    recipe: &Recipe,
    run: &Path,
    progress: &dyn Progress,
    on_line: &mut dyn FnMut(&str),
) -> Result<(), RecipeError> {
    let (Some(section), Some(drives)) = (&recipe.file.eval, recipe.eval_drives()) else { return Ok(()) };
    let worlds = section.worlds.iter().map(|n| recipe.entry(n)).collect::<Result<Vec<_>, _>>()?;
    // Keyed by the drives' settings: drives of other settings under the same names are not reused.
    let drives_dir = run.join("eval").join(format!("drives-{}", super::run::text_hash(&format!("{drives:?}"))));
    for world in &section.worlds {
        remove_partials(&drives_dir.join(world))?;
    }
    let eval = WorldsEval {
        split: &recipe.split,
        drives: &drives,
        drives_dir: &drives_dir,
        every: section.every,
        seed: section.seed,
    };
    let mut md = format!(
        "# Reproduced: {}\n\nEvaluated on {} ({} drives of {} frames each, every {}th frame).\n",
        recipe.path.file_name().unwrap_or_default().to_string_lossy(),
        section.worlds.join(", "),
        drives.drives,
        drives.frames,
        section.every
    );
    let mut arm_rows = Vec::new();
    for arm in &recipe.file.arms {
        let models: Vec<_> = recipe
            .file
            .models
            .given()
            .into_iter()
            .map(|(kind, m)| (kind, m.clone(), model_dir(run, kind, arm)))
            .collect();
        let share = arm.junction_share.map_or(String::new(), |s| format!(", junction share {s}"));
        let kind = if arm.branches { "with branch samples" } else { "demonstrations only" };
        let label = format!("arm {}", arm.name);
        let table = evaluate_models(&eval, &worlds, &models, &label, progress, on_line)?;
        let _ = write!(md, "\n## Arm {} ({kind}{share})\n\n{}", arm.name, table.markdown);
        write_csv(&run.join("eval").join(format!("{}.csv", arm.name)), &table.rows)?;
        arm_rows.push((arm, table.rows));
        for (variant, kind, section) in recipe.variants_of(arm) {
            let models = [(kind, section, variant_dir(run, kind, arm, Some(&variant.name)))];
            let label = format!("variant {}", variant.name);
            let table = evaluate_models(&eval, &worlds, &models, &label, progress, on_line)?;
            let _ = write!(
                md,
                "\n## Variant {}: {} on arm {}, with {}\n\n{}",
                variant.name,
                paper_name(kind),
                arm.name,
                variant.changes(),
                table.markdown
            );
            write_csv(&run.join("eval").join(format!("{}-{}.csv", arm.name, variant.name)), &table.rows)?;
        }
    }
    match choose_arm(&arm_rows) {
        Some(choice) => {
            let arm = arm_rows[choice.index].0;
            ship(recipe, run, arm)?;
            let kinds: Vec<ModelKind> = recipe.file.models.given().iter().map(|(kind, _)| *kind).collect();
            md.push_str(&choice.markdown(&kinds, &arm_rows));
        }
        None => {
            super::run::remove(&shipped_dir(run))?;
            md.push_str(
                "\n## Shipped\n\nNothing: no held-out world has a cgan_lstm or cgan_basic row to choose an arm by.\n",
            );
        }
    }
    let path = run.join("report.md");
    write_atomic(&path, md.as_bytes()).map_err(|e| RecipeError::new(&path, e))
}

/// `RUN/weights`: the weight files a run ships, as `assets/weights/` keeps them.
pub fn shipped_dir(run: &Path) -> PathBuf {
    run.join("weights")
}

/// The arm that ships, and by what.
#[derive(Debug, Clone, PartialEq)]
struct Choice {
    /// Its index among the evaluated arms.
    index: usize,
    /// The generator the arms were compared by.
    judged: ModelKind,
    /// Per arm: the mean branch-following and the mean IoU of that generator over the held-out
    /// worlds, dropout off and on.
    scores: Vec<(f64, f64)>,
}

impl Choice {
    /// The report's section: which arm ships its files of `kinds`, and both arms' scores.
    fn markdown(&self, kinds: &[ModelKind], arms: &[(&Arm, Vec<WorldRow>)]) -> String {
        let files: Vec<String> = kinds.iter().map(|kind| format!("`{kind}`")).collect();
        let mut md = format!(
            "\n## Shipped\n\n`weights/` holds arm {}'s files ({}), with their logs: its {} \
             follows the route shown most often on the held-out worlds (mean over worlds, dropout off \
             and on; IoU breaks a tie).\n\n| arm | branch-following | IoU |\n|---|---|---|\n",
            arms[self.index].0.name,
            files.join(", "),
            paper_name(self.judged)
        );
        for ((arm, _), (followed, iou)) in arms.iter().zip(&self.scores) {
            let _ = writeln!(md, "| {} | {:.1} % | {:.1} % |", arm.name, followed * 100.0, iou * 100.0);
        }
        md
    }
}

/// The arm to ship: the one whose cgan_lstm (cgan_basic where no arm has one) has the highest
/// mean branch-following over the held-out worlds, dropout off and on, each world counting the
/// same; a tie goes to the higher mean IoU, then to the earlier arm. `None` without a held-out
/// row of either generator.
fn choose_arm(arms: &[(&Arm, Vec<WorldRow>)]) -> Option<Choice> {
    let judged = [ModelKind::Lstm, ModelKind::Basic]
        .into_iter()
        .find(|&kind| arms.iter().any(|(_, rows)| rows.iter().any(|r| r.held_out && r.model == Some(kind))))?;
    let mean =
        |values: Vec<f64>| if values.is_empty() { 0.0 } else { values.iter().sum::<f64>() / values.len() as f64 };
    let scores: Vec<(f64, f64)> = arms
        .iter()
        .map(|(_, rows)| {
            let judged: Vec<&WorldRow> = rows.iter().filter(|r| r.held_out && r.model == Some(judged)).collect();
            let iou = judged.iter().filter_map(|r| r.intention.map(|(iou, _, _)| iou)).collect();
            (mean(judged.iter().map(|r| r.branches.0).collect()), mean(iou))
        })
        .collect();
    let mut index = 0;
    for (i, score) in scores.iter().enumerate() {
        if score.0 > scores[index].0 || (score.0 == scores[index].0 && score.1 > scores[index].1) {
            index = i;
        }
    }
    Some(Choice { index, judged, scores })
}

/// Writes `arm`'s weight files (and those of the models that [`trains_once`]) into [`shipped_dir`] as
/// `KIND.safetensors`, and each run's `log.csv` and `losses.png` as `logs/KIND.log.csv` and
/// `logs/KIND.losses.png`; what the folder held before goes.
fn ship(recipe: &Recipe, run: &Path, arm: &Arm) -> Result<(), RecipeError> {
    let out = shipped_dir(run);
    super::run::remove(&out)?;
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).map_err(|e| RecipeError::new(&logs, e))?;
    for (kind, _) in recipe.file.models.given() {
        let dir = model_dir(run, kind, arm);
        let files = [
            ("weights.safetensors", out.join(format!("{kind}.safetensors"))),
            ("log.csv", logs.join(format!("{kind}.log.csv"))),
            ("losses.png", logs.join(format!("{kind}.losses.png"))),
        ];
        for (name, to) in files {
            let from = dir.join(name);
            if name != "weights.safetensors" && !from.is_file() {
                continue;
            }
            let bytes = std::fs::read(&from).map_err(|e| RecipeError::new(&from, e))?;
            write_atomic(&to, &bytes).map_err(|e| RecipeError::new(&to, e))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm(name: &str) -> Arm {
        Arm { name: name.into(), branches: false, junction_share: None }
    }

    fn row(world: &str, held_out: bool, model: Option<ModelKind>, followed: f64, iou: f64) -> WorldRow {
        WorldRow {
            world: world.into(),
            held_out,
            model,
            dropout: false,
            intention: model.map(|_| (iou, 0.9, 5.0)),
            branches: (followed, 0.4, 100),
            by_shape: Vec::new(),
            response: None,
        }
    }

    #[test]
    fn the_arm_whose_lstm_follows_held_out_routes_best_ships() {
        let (a, b) = (arm("a"), arm("b"));
        let lstm = Some(ModelKind::Lstm);
        let basic = Some(ModelKind::Basic);
        // a's basic is better everywhere and its lstm is better on the trained-on world, but b's
        // lstm follows more routes on the held-out ones.
        let rows_a = vec![
            row("train", false, lstm, 0.99, 0.9),
            row("x", true, None, 1.0, 0.0),
            row("x", true, basic, 0.95, 0.9),
            row("x", true, lstm, 0.80, 0.9),
            row("y", true, lstm, 0.70, 0.9),
        ];
        let rows_b = vec![
            row("train", false, lstm, 0.50, 0.5),
            row("x", true, basic, 0.60, 0.5),
            row("x", true, lstm, 0.90, 0.5),
            row("y", true, lstm, 0.70, 0.5),
        ];
        let arms = [(&a, rows_a.clone()), (&b, rows_b)];
        let choice = choose_arm(&arms).unwrap();
        assert_eq!(choice.index, 1);
        assert_eq!(choice.judged, ModelKind::Lstm);
        assert!((choice.scores[0].0 - 0.75).abs() < 1e-12 && (choice.scores[1].0 - 0.80).abs() < 1e-12);
        let md = choice.markdown(&[ModelKind::Basic, ModelKind::Lstm], &arms);
        assert!(md.contains("arm b's files (`basic`, `lstm`)") && md.contains("its cgan_lstm follows"), "{md}");
        assert!(md.contains("| a | 75.0 % | 90.0 % |") && md.contains("| b | 80.0 % | 50.0 % |"), "{md}");

        // Equal branch-following: the higher IoU; equal both: the earlier arm.
        let same_but_worse_iou: Vec<WorldRow> = rows_a
            .iter()
            .map(|r| WorldRow { intention: r.intention.map(|(_, c, d)| (0.1, c, d)), ..r.clone() })
            .collect();
        assert_eq!(choose_arm(&[(&a, same_but_worse_iou), (&b, rows_a.clone())]).unwrap().index, 1);
        assert_eq!(choose_arm(&[(&a, rows_a.clone()), (&b, rows_a.clone())]).unwrap().index, 0);

        // No lstm anywhere: judged by basic; no held-out generator row: no choice.
        let basic_only: Vec<WorldRow> = rows_a.iter().filter(|r| r.model != lstm).cloned().collect();
        assert_eq!(choose_arm(&[(&a, basic_only)]).unwrap().judged, ModelKind::Basic);
        assert_eq!(choose_arm(&[(&a, vec![row("train", false, lstm, 0.9, 0.9)])]), None);
    }
}
