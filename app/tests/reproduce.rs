//! `deepgoal reproduce` end to end (feature `train`): the smoke recipe's whole chain, a rerun
//! that skips every stage, a changed section that re-runs only what is downstream of it, a run
//! killed at random points that resumes to the weights of an uninterrupted one, and the inputs
//! refused before any work.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

mod common;

use std::path::{Path, PathBuf};

use common::{fails, ok};
use deepgoal_core::net::Weights;

/// The smoke recipe and the files it names, copied into `dir` (so a test may edit them).
fn smoke_recipe(dir: &Path) -> PathBuf {
    let recipes = Path::new(env!("CARGO_MANIFEST_DIR")).join("../recipes");
    for file in ["smoke.toml", "smoke-net.toml", "worlds.toml"] {
        std::fs::copy(recipes.join(file), dir.join(file)).unwrap();
    }
    dir.join("smoke.toml")
}

fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

fn reproduce_args(recipe: &Path, out: &Path) -> Vec<String> {
    ["reproduce", "--recipe", &s(recipe), "--out", &s(out), "--threads", "1"].map(String::from).to_vec()
}

fn reproduce(recipe: &Path, out: &Path) -> String {
    ok(&reproduce_args(recipe, out).iter().map(String::as_str).collect::<Vec<_>>())
}

/// A weight file's tensors by name.
type Tensors = Vec<(String, Vec<f32>)>;

/// Every weight file under `run/models`, by its path there, as its tensors (a file's metadata
/// may list its keys in another order).
fn all_weights(run: &Path) -> Vec<(String, Tensors)> {
    let mut out = Vec::new();
    let mut stack = vec![run.join("models")];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap().map(Result::unwrap) {
            let path = entry.path();
            if path.is_dir() {
                stack.push(path);
            } else if path.file_name().is_some_and(|n| n == "weights.safetensors") {
                let weights = Weights::read(&path).unwrap();
                let tensors = weights.sorted().into_iter().map(|t| (t.name.clone(), t.values.clone())).collect();
                out.push((path.strip_prefix(run).unwrap().display().to_string(), tensors));
            }
        }
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

#[test]
fn the_smoke_recipe_runs_resumes_after_kills_and_reruns_only_what_changed() {
    let tmp = tempfile::tempdir().unwrap();
    let recipe = smoke_recipe(tmp.path());
    let straight = tmp.path().join("straight");
    let started = std::time::Instant::now();
    let log = reproduce(&recipe, &straight);
    let wall_ms = started.elapsed().as_millis() as u64;
    eprintln!("smoke run: {:.0} s", wall_ms as f64 / 1000.0);
    let report = std::fs::read_to_string(straight.join("report.md")).unwrap();
    for expected in [
        "## Arm demonstrations",
        "## Arm branches",
        "## Variant vanilla: cgan_basic on arm demonstrations, with gan_loss vanilla",
        "procedural-1001",
        "cgan_lstm",
        "| end-to-end | 32 |",
    ] {
        assert!(report.contains(expected), "{expected} in\n{report}\n{log}");
    }
    // The better arm's files, as assets/weights keeps them, naming the recipe by its hash.
    let shipped_arm = ["demonstrations", "branches"]
        .into_iter()
        .find(|arm| report.contains(&format!("`weights/` holds arm {arm}'s files")))
        .unwrap_or_else(|| panic!("no shipped arm in\n{report}"));
    let recipe_sha256: String = {
        use sha2::Digest;
        sha2::Sha256::digest(std::fs::read(&recipe).unwrap()).iter().map(|b| format!("{b:02x}")).collect()
    };
    for kind in ["basic", "lstm", "pix2pix", "e2e"] {
        let shipped = Weights::read(&straight.join(format!("weights/{kind}.safetensors"))).unwrap();
        let once = ["pix2pix", "e2e"].contains(&kind);
        let dir = if once { kind.to_string() } else { format!("{shipped_arm}/{kind}") };
        let trained = Weights::read(&straight.join(format!("models/{dir}/weights.safetensors"))).unwrap();
        assert!(shipped.sorted() == trained.sorted() && shipped.extra == trained.extra, "{kind}");
        assert_eq!(shipped.extra.get("deepgoal.recipe_sha256"), Some(&recipe_sha256), "{kind}");
        assert!(straight.join(format!("weights/logs/{kind}.log.csv")).is_file(), "{kind}");
    }
    let weights = all_weights(&straight);
    assert_eq!(
        weights.len(),
        2 * 2 + 2 + 1,
        "basic and lstm per arm, one pix2pix and one e2e (they never see the route), the vanilla basic: {:?}",
        weights.iter().map(|w| &w.0).collect::<Vec<_>>()
    );
    let run_log = std::fs::read_to_string(straight.join("run.log")).unwrap();
    assert_eq!(run_log.lines().count(), 1 + 2 + 4 + 2 + 1 + 1, "{run_log}");
    assert!(straight.join("stages/basic-branches.toml").is_file());
    assert!(straight.join("models/pix2pix/weights.safetensors").is_file());
    assert!(straight.join("models/demonstrations/basic-vanilla/weights.safetensors").is_file());
    // The arms' tables share the one pix2pix: the same rows in both.
    let pix2pix_rows = |arm: &str| -> Vec<String> {
        let csv = std::fs::read_to_string(straight.join(format!("eval/{arm}.csv"))).unwrap();
        csv.lines().filter(|l| l.contains(",pix2pix,")).map(String::from).collect()
    };
    assert!(!pix2pix_rows("demonstrations").is_empty());
    assert_eq!(pix2pix_rows("demonstrations"), pix2pix_rows("branches"));
    assert!(!straight.join("lock").exists(), "the lock is released");

    // Again: every stage is up to date.
    let log = reproduce(&recipe, &straight);
    assert!(!log.contains("starting"), "{log}");
    assert_eq!(log.matches("up to date").count(), 11, "{log}");

    // Killed at random moments, restarted with the same command: the same weights.
    use rand::{Rng, SeedableRng};
    let killed = tmp.path().join("killed");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut kills = 0;
    for _ in 0..3 {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_deepgoal"))
            .args(reproduce_args(&recipe, &killed))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(rng.random_range(wall_ms / 10..wall_ms * 6 / 10)));
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap();
            kills += 1;
        }
        child.wait().unwrap();
    }
    let log = reproduce(&recipe, &killed);
    assert!(kills >= 1, "no attempt was killed");
    assert!(all_weights(&killed) == weights, "resumed after {kills} kills ≠ the uninterrupted run\n{log}");

    // A changed pix2pix budget re-runs the pix2pix stage and the evaluation only.
    let text = std::fs::read_to_string(&recipe).unwrap();
    let changed = text.replacen(
        "[models.pix2pix]\nconfig = \"smoke-net.toml\"\nbudget = 16",
        "[models.pix2pix]\nconfig = \"smoke-net.toml\"\nbudget = 24",
        1,
    );
    assert_ne!(changed, text);
    std::fs::write(&recipe, changed).unwrap();
    let log = reproduce(&recipe, &straight);
    let started: Vec<&str> = log.lines().filter(|l| l.ends_with(": starting")).collect();
    assert_eq!(started, ["pix2pix: starting", "eval: starting"], "{log}");
}

#[test]
fn bad_recipes_and_a_busy_run_folder_are_refused_before_any_work() {
    let tmp = tempfile::tempdir().unwrap();
    let recipe = smoke_recipe(tmp.path());
    let text = std::fs::read_to_string(&recipe).unwrap();
    let out = tmp.path().join("run");
    let refused = |from: &str, to: &str| {
        assert!(text.contains(from), "{from}");
        std::fs::write(&recipe, text.replacen(from, to, 1)).unwrap();
        let err = fails(&["reproduce", "--recipe", &s(&recipe), "--out", &s(&out)]);
        assert!(!out.exists(), "a refused recipe leaves no run folder");
        err
    };
    let err = refused("seed = 1\n\n[prepare]", "seed = 1\ncolour = 2\n\n[prepare]");
    assert!(err.contains("smoke.toml") && err.contains("colour"), "{err}");
    let err = refused("\"procedural-2\"]", "\"procedural-1001\"]");
    assert!(err.contains("smoke.toml") && err.contains("procedural-1001") && err.contains("held out"), "{err}");
    let err = refused("\"procedural-2\"]", "\"atlantis\"]");
    assert!(err.contains("atlantis") && err.contains("not in the split"), "{err}");
    let err = refused("budget = 96", "budget = 0");
    assert!(err.contains("models.basic.budget"), "{err}");
    let err = refused("[models.basic]", "[models.unused]");
    assert!(err.contains("unused"), "{err}");
    std::fs::write(&recipe, &text).unwrap();

    if !tch::Cuda::is_available() {
        let err = fails(&["reproduce", "--recipe", &s(&recipe), "--out", &s(&out), "--device", "cuda"]);
        assert!(err.contains("cuda") && err.contains("CUDA"), "{err}");
        assert!(!out.exists(), "refused before any work");
    }

    // A run folder locked by a live process (this test's) is refused naming it.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("lock"), std::process::id().to_string()).unwrap();
    let err = fails(&["reproduce", "--recipe", &s(&recipe), "--out", &s(&out)]);
    assert!(err.contains(&format!("process {}", std::process::id())), "{err}");
    assert!(!out.join("stages").exists(), "nothing ran");
}

/// What a run showed of its progress, an event a line.
#[derive(Default)]
struct Shown(std::sync::Mutex<Vec<String>>);

impl Shown {
    fn push(&self, event: String) {
        self.0.lock().unwrap().push(event);
    }

    fn take(&self) -> Vec<String> {
        std::mem::take(&mut self.0.lock().unwrap())
    }
}

impl deepgoal_core::progress::Progress for Shown {
    fn begin(&self, what: &str, total: u64) {
        self.push(format!("begin {what} {total}"));
    }
    fn advance(&self, n: u64) {
        self.push(format!("advance {n}"));
    }
    fn end(&self) {
        self.push("end".into());
    }
    fn skip(&self, done: u64) {
        self.push(format!("skip {done}"));
    }
    fn status(&self, text: &str) {
        self.push(format!("status {text}"));
    }
}

/// The events of `stage`'s bar, from its begin to its end: (total, skipped, advanced, statuses).
fn stage_bar(events: &[String], stage: &str) -> (u64, u64, u64, Vec<String>) {
    let begin = format!("begin {stage} ");
    let first = events.iter().position(|e| e.starts_with(&begin)).unwrap_or_else(|| panic!("no {begin}in {events:?}"));
    let total = events[first][begin.len()..].parse().unwrap();
    let (mut skipped, mut advanced, mut statuses) = (0, 0, Vec::new());
    for event in events[first + 1..].iter().take_while(|e| *e != "end") {
        if let Some(n) = event.strip_prefix("skip ") {
            skipped += n.parse::<u64>().unwrap();
        } else if let Some(n) = event.strip_prefix("advance ") {
            advanced += n.parse::<u64>().unwrap();
        } else if let Some(text) = event.strip_prefix("status ") {
            statuses.push(text.to_string());
        }
    }
    (total, skipped, advanced, statuses)
}

#[test]
fn a_training_stage_shows_one_bar_over_its_budget_with_its_losses_and_resumes_it() {
    use deepgoal_core::recipe::Recipe;
    use deepgoal_core::recipe::reproduce::{Machine, reproduce};

    let tmp = tempfile::tempdir().unwrap();
    smoke_recipe(tmp.path());
    let recipe_path = tmp.path().join("basic.toml");
    std::fs::write(
        &recipe_path,
        "split = \"worlds.toml\"\n\
         [simulate]\nworlds = [\"procedural-1\"]\nscenario = \"random\"\ndrives = 2\nframes = 40\nseed = 1\n\
         [prepare]\noffset_level = \"none\"\nseed = 1\n\
         [[arm]]\nname = \"demonstrations\"\nbranches = false\n\
         [models.basic]\nconfig = \"smoke-net.toml\"\nbudget = 400\nbatch_size = 2\nseed = 1\n",
    )
    .unwrap();
    let recipe = Recipe::read(&recipe_path).unwrap();
    let (out, machine) = (tmp.path().join("run"), Machine { threads: Some(1), ..Machine::default() });
    let shown = Shown::default();

    // Stopped after its second epoch (a panic where a kill would be) ...
    let stopped = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        reproduce(&recipe, &out, &machine, &shown, &mut |line| {
            assert!(!line.contains(": epoch 2:"), "stopped here");
        })
    }));
    assert!(stopped.is_err(), "the run was stopped");
    let (total, skipped, advanced, statuses) = stage_bar(&shown.take(), "basic-demonstrations");
    // 400 samples in batches of 2, as whole epochs of at most 50 batches.
    assert!((200..250).contains(&total) && skipped == 0, "{total} {skipped}");
    assert!(advanced > 0 && advanced < total, "{advanced}");
    let planned = total;
    assert!(statuses.iter().any(|s| s.starts_with("epoch 1/") && s.contains("L1")), "{statuses:?}");

    // ... and resumed: the bar starts where the checkpoint is and ends at the budget.
    reproduce(&recipe, &out, &machine, &shown, &mut |_| {}).unwrap();
    let (total, skipped, advanced, statuses) = stage_bar(&shown.take(), "basic-demonstrations");
    assert_eq!(total, planned);
    let epochs: u64 = statuses[0].strip_prefix("epoch 3/").and_then(|e| e.parse().ok()).expect("resumed at epoch 3");
    assert_eq!(skipped, 2 * total / epochs, "the two epochs before the checkpoint");
    assert_eq!(skipped + advanced, total, "skipped {skipped} + advanced {advanced}");
}
