//! Generalization across worlds: per world (a map, or a district of one), whether the models
//! were trained on it or it was held out, each generator's intention metrics and
//! branch-following with dropout off and on, beside the demonstration's own ceiling.

use std::fmt::Write;
use std::path::Path;

use super::{EvalDrive, load_drives, table_one};
use crate::drive::Drive;
use crate::eval::EvalError;
use crate::eval::branches::{
    BranchTrial, Tally, branch_trials, by_shape, demonstration_trials, mean_response, regions_response, summary,
};
use crate::label::branch::find_junctions;
use crate::map::{JunctionShape, RoadMap, junction_shapes};
use crate::net::{Generator, ModelKind};
use crate::progress::Progress;
use crate::route::fake::FakeRouteConfig;
use crate::route::local::RoadLayer;
use crate::sim::split::{EvalDrives, Role, WorldEntry, WorldSplit};

/// One row of the worlds table.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldRow {
    /// The world's name.
    pub world: String,
    /// Held out of training (else trained on).
    pub held_out: bool,
    /// The model; `None` for the demonstration's own labels (the ceiling).
    pub model: Option<ModelKind>,
    /// Dropout on at inference (the paper's sampling).
    pub dropout: bool,
    /// Mean IoU, cover_rate and Δyaw (degrees) over the evaluated frames (`None` for the
    /// demonstration, whose labels are the reference).
    pub intention: Option<(f64, f64, f64)>,
    /// Branch-following share, chance, and the number of trials.
    pub branches: (f64, f64, usize),
    /// The trials by the shape of their junction ([`by_shape`]).
    pub by_shape: Vec<(JunctionShape, Tally)>,
    /// Route response: how much a model's prediction changes with the route shown
    /// ([`mean_response`]); for the demonstration, the branches' own regions'
    /// ([`regions_response`]), what following every route exactly gives.
    pub response: Option<f64>,
}

/// The rows of one world: the demonstration, then each generator with dropout off and on.
pub fn evaluate_world(
    world: &str,
    held_out: bool,
    tests: &[EvalDrive],
    generators: &[&Generator],
    map: &RoadMap,
    roads: &RoadLayer,
    seed: u64,
) -> Result<Vec<WorldRow>, EvalError> {
    let fake = FakeRouteConfig { min_ahead_m: 8.0, max_ahead_m: 20.0, ..Default::default() };
    let found: Vec<_> = tests.iter().map(|t| find_junctions(&t.drive, &t.alignment, map, &fake, 2)).collect();
    let demonstrated: Vec<BranchTrial> = found.iter().flat_map(|junctions| demonstration_trials(junctions)).collect();
    let shapes = junction_shapes(map);
    let row = |model: Option<ModelKind>, dropout, intention, trials: &[BranchTrial]| {
        let (followed, chance) = summary(trials);
        let response = match model {
            None => regions_response(found.iter().flatten()),
            Some(_) => mean_response(trials),
        };
        WorldRow {
            world: world.to_owned(),
            held_out,
            model,
            dropout,
            intention,
            branches: (followed, chance, trials.len()),
            by_shape: by_shape(trials, &shapes),
            response,
        }
    };
    let mut rows = vec![row(None, false, None, &demonstrated)];
    let (intention, _) = table_one(tests, generators, roads, seed)?;
    for generator in generators {
        for dropout in [false, true] {
            let mut trials = Vec::new();
            for (test, junctions) in tests.iter().zip(&found) {
                trials.extend(branch_trials(generator, &test.drive, &test.alignment, roads, junctions, dropout, None)?);
            }
            let scores = intention
                .iter()
                .find(|r| r.model == generator.kind() && r.dropout == dropout)
                .map(|r| (r.iou, r.cover, r.dyaw_deg));
            rows.push(row(Some(generator.kind()), dropout, scores, &trials));
        }
    }
    Ok(rows)
}

/// Where the worlds' evaluation drives are kept and how they are judged.
pub struct WorldsEval<'a> {
    /// The split the worlds are from.
    pub split: &'a WorldSplit,
    /// The drives of every world (usually the split's own `[eval]`).
    pub drives: &'a EvalDrives,
    /// Each world's drives go into `drives_dir/WORLD/` (simulated once, reused after).
    pub drives_dir: &'a Path,
    /// Every N-th frame for the intention metrics.
    pub every: usize,
    /// Seed of inference dropout.
    pub seed: u64,
}

impl WorldsEval<'_> {
    /// The rows of each of `worlds` in turn (see [`evaluate_world`]), their drives simulated
    /// first where missing; `on_world` hears each world's rows and seconds as it finishes.
    pub fn evaluate(
        &self,
        worlds: &[&WorldEntry],
        generators: &[&Generator],
        progress: &dyn Progress,
        on_world: &mut dyn FnMut(&str, &[WorldRow], f64),
    ) -> Result<Vec<WorldRow>, EvalError> {
        let config = generators
            .first()
            .map(|g| g.config().clone())
            .ok_or_else(|| EvalError::Input("no generators to evaluate".into()))?;
        let mut rows = Vec::new();
        for entry in worlds {
            let started = std::time::Instant::now();
            let sim = |e: crate::sim::SimError| EvalError::Input(e.to_string());
            let maps = self.split.load(entry).map_err(EvalError::Input)?;
            let folders = WorldSplit::world_drives(&maps, self.drives, &self.drives_dir.join(&entry.name), &mut |_| {})
                .map_err(sim)?;
            let drives = folders
                .iter()
                .map(|p| {
                    let name = p.file_name().unwrap_or_default().to_string_lossy();
                    Ok((format!("{}/{name}", entry.name), Drive::open(p)?))
                })
                .collect::<Result<Vec<_>, EvalError>>()?;
            let tests = load_drives(drives, self.every, &config, progress)?;
            let roads = RoadLayer::new(&maps.full);
            let held_out = entry.role == Role::HeldOut;
            let world_rows = evaluate_world(&entry.name, held_out, &tests, generators, &maps.full, &roads, self.seed)?;
            on_world(&entry.name, &world_rows, started.elapsed().as_secs_f64());
            rows.extend(world_rows);
        }
        Ok(rows)
    }
}

/// The header of [`csv_rows`].
pub const CSV_HEADER: &str =
    "world,held_out,model,dropout,iou,cover_rate,dyaw_deg,branch_following,chance,trials,route_response";

/// The rows as CSV lines (no header).
pub fn csv_rows(rows: &[WorldRow]) -> String {
    let mut out = String::new();
    for r in rows {
        let model = r.model.map_or("demonstration", |m| super::paper_name(m));
        let (iou, cover, dyaw) = r.intention.map_or((String::new(), String::new(), String::new()), |(a, b, c)| {
            (format!("{a:.4}"), format!("{b:.4}"), format!("{c:.3}"))
        });
        let (followed, chance, trials) = r.branches;
        let response = r.response.map_or(String::new(), |v| format!("{v:.4}"));
        let _ = writeln!(
            out,
            "{},{},{model},{},{iou},{cover},{dyaw},{followed:.4},{chance:.4},{trials},{response}",
            r.world, r.held_out, r.dropout
        );
    }
    out
}

/// A row's role, model and dropout as the Markdown tables name them.
fn labels(r: &WorldRow) -> (&'static str, &'static str, &'static str) {
    let role = if r.held_out { "held out" } else { "trained on" };
    let model = r.model.map_or("demonstration (ceiling)", super::paper_name);
    let dropout = match r.model {
        None => "",
        Some(_) if r.dropout => "on",
        Some(_) => "off",
    };
    (role, model, dropout)
}

/// The rows as a Markdown table: per world, trained on or held out, each model's IoU, cover,
/// Δyaw, branch-following and route response, the demonstration's ceiling first.
pub fn markdown_table(rows: &[WorldRow]) -> String {
    let mut out = String::from(
        "| world | | model | dropout | IoU | cover | Δyaw | branch-following (chance, trials) | route response |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let (role, model, dropout) = labels(r);
        let intention = match r.intention {
            Some((iou, cover, dyaw)) => format!("{:.1} % | {:.1} % | {dyaw:.1}° |", iou * 100.0, cover * 100.0),
            None => "– | – | – |".to_owned(),
        };
        let (followed, chance, trials) = r.branches;
        let response = r.response.map_or("–".to_owned(), |v| format!("{v:.2}"));
        let _ = writeln!(
            out,
            "| {} | {role} | {model} | {dropout} | {intention} {:.1} % ({:.1} %, {trials}) | {response} |",
            r.world,
            followed * 100.0,
            chance * 100.0
        );
    }
    out
}

/// Branch-following by junction shape as a Markdown table: per world and model, followed /
/// trials at each shape any row has trials at ("–" where a row has none).
pub fn shapes_table(rows: &[WorldRow]) -> String {
    let shown: Vec<JunctionShape> = JunctionShape::ALL
        .into_iter()
        .filter(|s| rows.iter().any(|r| r.by_shape.iter().any(|(t, _)| t == s)))
        .collect();
    let mut out = String::from("| world | | model | dropout |");
    for s in &shown {
        let _ = write!(out, " {} |", s.name());
    }
    out.push_str(&format!("\n|---|---|---|---|{}\n", "---|".repeat(shown.len())));
    for r in rows {
        let (role, model, dropout) = labels(r);
        let _ = write!(out, "| {} | {role} | {model} | {dropout} |", r.world);
        for s in &shown {
            match r.by_shape.iter().find(|(t, _)| t == s) {
                Some((_, tally)) => {
                    let _ = write!(out, " {}/{} |", tally.followed, tally.trials);
                }
                None => out.push_str(" – |"),
            }
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(model: Option<ModelKind>, dropout: bool) -> WorldRow {
        WorldRow {
            world: "procedural:1001".into(),
            held_out: true,
            model,
            dropout,
            intention: model.map(|_| (0.8, 0.95, 3.5)),
            branches: (0.9, 0.5, 40),
            by_shape: vec![(JunctionShape::T, Tally { followed: 30, trials: 32 })],
            response: Some(if model.is_some() { 0.25 } else { 0.5 }),
        }
    }

    #[test]
    fn the_shapes_table_has_a_column_for_each_shape_judged_somewhere() {
        let mut lstm = row(Some(ModelKind::Lstm), false);
        lstm.by_shape.push((JunctionShape::Roundabout, Tally { followed: 2, trials: 8 }));
        let md = shapes_table(&[row(None, false), lstm]);
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(lines[0], "| world | | model | dropout | T | roundabout |");
        assert_eq!(lines[1], "|---|---|---|---|---|---|");
        assert_eq!(lines[2], "| procedural:1001 | held out | demonstration (ceiling) |  | 30/32 | – |");
        assert_eq!(lines[3], "| procedural:1001 | held out | cgan_lstm | off | 30/32 | 2/8 |");
        assert_eq!(lines.len(), 4);
    }

    #[test]
    fn the_table_names_each_world_role_and_model_with_its_figures() {
        let rows = [row(None, false), row(Some(ModelKind::Lstm), false), row(Some(ModelKind::Lstm), true)];
        let md = markdown_table(&rows);
        assert_eq!(md.lines().count(), 2 + 3);
        assert!(
            md.contains(
                "| procedural:1001 | held out | demonstration (ceiling) |  | – | – | – | 90.0 % (50.0 %, 40) | 0.50 |"
            ),
            "{md}"
        );
        assert!(md.contains("| off | 80.0 % | 95.0 % | 3.5° | 90.0 % (50.0 %, 40) | 0.25 |"), "{md}");
        assert!(md.contains("| on | 80.0 %"), "{md}");
        let csv = csv_rows(&rows);
        assert_eq!(csv.lines().count(), 3);
        assert_eq!(csv.lines().next(), Some("procedural:1001,true,demonstration,false,,,,0.9000,0.5000,40,0.5000"));
        assert_eq!(CSV_HEADER.split(',').count(), csv.lines().nth(1).map_or(0, |l| l.split(',').count()));
    }
}
