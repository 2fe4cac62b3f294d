//! Training recipes (`deepgoal reproduce`): one TOML file names the worlds to train on, how the
//! datasets are prepared, the arms (demonstrations only, or with branch samples), each model's
//! network and budget, and the worlds to evaluate on. [`Recipe::read`] checks it all before any
//! work starts; [`run`] keeps the run folder (lock, stage records, log); [`stages`] runs the
//! stages that need no libtorch, `reproduce` (feature `train`) the whole chain.
//!
//! ```toml
//! split = "worlds.toml"           # relative to the recipe
//!
//! [simulate]                      # training drives, per world of role "train"
//! worlds = ["procedural-1", "procedural-2"]
//! scenario = "random"
//! drives = 2
//! frames = 40
//! seed = 1
//!
//! [prepare]                       # as `deepgoal prepare` takes them
//! offset_level = "none"
//!
//! [[arm]]
//! name = "demonstrations"
//! branches = false
//!
//! [[arm]]
//! name = "branches"
//! branches = true
//! junction_share = 0.5
//!
//! [models.basic]                  # also lstm, pix2pix, e2e
//! config = "demo"                 # a preset or a NetConfig TOML relative to the recipe
//! budget = 2400                   # training samples seen (an lstm sequence of k frames: k)
//!
//! [eval]
//! worlds = ["procedural-1001"]
//! every = 5
//! ```

#[cfg(feature = "train")]
pub mod reproduce;
pub mod run;
pub mod stages;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::net::{ModelKind, NetConfig};
use crate::route::align::Source;
use crate::route::local::OffsetLevel;
use crate::sim::Scenario;
use crate::sim::split::{EvalDrives, Role, WorldSplit};

pub use run::commit;

/// Why a recipe was refused or its run failed; names the recipe or run file.
#[derive(Debug, Error)]
#[error("{}: {message}", path.display())]
pub struct RecipeError {
    /// The recipe, or the file of the run folder at fault.
    pub path: PathBuf,
    /// What is wrong (naming the field where one is at fault).
    pub message: String,
}

impl RecipeError {
    /// An error about `path`.
    pub fn new(path: &Path, message: impl std::fmt::Display) -> Self {
        Self { path: path.to_path_buf(), message: message.to_string() }
    }
}

/// `[simulate]`: the training drives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulateSection {
    /// Worlds of the split, each of role `train`.
    pub worlds: Vec<String>,
    /// The scenario (`random`, `balanced`, …).
    pub scenario: String,
    /// Drives per world.
    pub drives: usize,
    /// Frames per drive.
    pub frames: usize,
    /// Seed of the drives and of each world's objects.
    pub seed: u64,
    /// Each drive with a look drawn from its own seed (`simulate --randomize-appearance`).
    #[serde(default)]
    pub randomize_appearance: bool,
}

/// `[prepare]`: the dataset options of `deepgoal prepare` (the route image size is the
/// networks' input size).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PrepareSection {
    /// Localization error of the route images: none, minor, moderate, hard.
    pub offset_level: String,
    /// σ of the route's yaw error, degrees.
    pub yaw_sigma_deg: f64,
    /// Seed of the straight-frame sampling and the offsets.
    pub seed: u64,
    /// Track aligned to the route: poses or gps.
    pub source: String,
    /// Sakoe–Chiba band of the alignment, route points (0: the full matrix).
    pub window: usize,
}

impl Default for PrepareSection {
    fn default() -> Self {
        Self { offset_level: "none".into(), yaw_sigma_deg: 0.0, seed: 1, source: "poses".into(), window: 0 }
    }
}

/// `[[arm]]`: one way of making the training data, every model trained on it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arm {
    /// A folder name.
    pub name: String,
    /// With branch samples at junctions (else demonstrations only).
    pub branches: bool,
    /// With branches: the share of training samples from junction frames (`train --junctions`).
    #[serde(default)]
    pub junction_share: Option<f64>,
}

/// `[models.KIND]`: one network's training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSection {
    /// A `NetConfig` preset (demo, paper) or a TOML file relative to the recipe.
    #[serde(default = "demo_preset")]
    pub config: String,
    /// Training samples seen in all (a sequence of k frames counts k).
    pub budget: usize,
    /// Samples per batch (default: the model's).
    #[serde(default)]
    pub batch_size: Option<usize>,
    /// Adam learning rate (default: the model's).
    #[serde(default)]
    pub lr: Option<f64>,
    /// least-squares or vanilla.
    #[serde(default)]
    pub gan_loss: Option<String>,
    /// Seed of the init, shuffling and dropout.
    #[serde(default)]
    pub seed: Option<u64>,
    /// Mirror each sample left ↔ right with probability ½ (generators only: `train --mirror`).
    #[serde(default, skip_serializing_if = "is_false")]
    pub mirror: bool,
    /// Train on at most this many of the arm's training samples, evenly spread (`train
    /// --limit`: the windows of a sequence model over all of them may not fit in memory).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limit: Option<usize>,
}

fn is_false(value: &bool) -> bool {
    !*value
}

fn demo_preset() -> String {
    "demo".into()
}

/// `[models]`: which networks are trained.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Models {
    /// cgan_basic.
    pub basic: Option<ModelSection>,
    /// cgan_lstm, from each arm's basic, encoder frozen.
    pub lstm: Option<ModelSection>,
    /// pix2pix (no route).
    pub pix2pix: Option<ModelSection>,
    /// The end-to-end baseline.
    pub e2e: Option<ModelSection>,
}

impl Models {
    /// The sections given, with their kind, in training order.
    pub fn given(&self) -> Vec<(ModelKind, &ModelSection)> {
        [
            (ModelKind::Basic, &self.basic),
            (ModelKind::Lstm, &self.lstm),
            (ModelKind::Pix2pix, &self.pix2pix),
            (ModelKind::E2e, &self.e2e),
        ]
        .into_iter()
        .filter_map(|(kind, section)| section.as_ref().map(|s| (kind, s)))
        .collect()
    }
}

/// `[eval]`: the worlds each arm's generators are evaluated on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalSection {
    /// Worlds of the split (either role).
    pub worlds: Vec<String>,
    /// Every N-th frame for the intention metrics.
    #[serde(default = "every_default")]
    pub every: usize,
    /// Drives per world (default: the split's).
    #[serde(default)]
    pub drives: Option<usize>,
    /// Frames per drive (default: the split's).
    #[serde(default)]
    pub frames: Option<usize>,
    /// Seed of inference dropout.
    #[serde(default = "seed_default")]
    pub seed: u64,
}

fn every_default() -> usize {
    5
}

fn seed_default() -> u64 {
    1
}

/// `[[variant]]`: one generator trained once more on an arm's data with some of its settings
/// changed (the paper's vanilla GAN loss beside our least-squares one, say). It trains after
/// the arms, and the report sets its figures beside the arm's own model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// A folder name, unique among the variants.
    pub name: String,
    /// The arm whose dataset and model section it starts from.
    pub arm: String,
    /// basic, lstm (from the arm's basic) or pix2pix.
    pub model: String,
    /// The GAN loss instead of the section's.
    #[serde(default)]
    pub gan_loss: Option<String>,
    /// The learning rate instead of the section's.
    #[serde(default)]
    pub lr: Option<f64>,
    /// Mirroring instead of the section's.
    #[serde(default)]
    pub mirror: Option<bool>,
}

impl Variant {
    /// What it changes, in words: `gan_loss vanilla, lr 0.0001`.
    pub fn changes(&self) -> String {
        let mut changes = Vec::new();
        if let Some(loss) = &self.gan_loss {
            changes.push(format!("gan_loss {loss}"));
        }
        if let Some(lr) = self.lr {
            changes.push(format!("lr {lr}"));
        }
        if let Some(mirror) = self.mirror {
            changes.push(format!("mirror {mirror}"));
        }
        if changes.is_empty() { "nothing changed".into() } else { changes.join(", ") }
    }
}

/// A recipe file's contents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecipeFile {
    /// The split of worlds, relative to the recipe.
    pub split: String,
    /// The training drives.
    pub simulate: SimulateSection,
    /// The dataset options.
    #[serde(default)]
    pub prepare: PrepareSection,
    /// The arms.
    #[serde(rename = "arm")]
    pub arms: Vec<Arm>,
    /// The networks.
    #[serde(default)]
    pub models: Models,
    /// Generators trained once more with a setting changed.
    #[serde(default, rename = "variant")]
    pub variants: Vec<Variant>,
    /// The evaluation.
    #[serde(default)]
    pub eval: Option<EvalSection>,
}

/// A checked recipe with what it refers to loaded: the split and each model's network config.
#[derive(Debug, Clone)]
pub struct Recipe {
    /// The recipe file.
    pub path: PathBuf,
    /// Its contents.
    pub file: RecipeFile,
    /// The split it names.
    pub split: WorldSplit,
    /// The split file's text (its changes re-run the stages that read it).
    pub split_text: String,
    /// SHA-256 of the recipe file's bytes and of the split file's, in hex (what `sha256sum`
    /// prints): the weight files name the recipe they came from by them.
    pub sha256: (String, String),
    /// Each model's network config.
    pub nets: BTreeMap<ModelKind, NetConfig>,
}

fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes).iter().fold(String::with_capacity(64), |mut hex, b| {
        let _ = std::fmt::Write::write_fmt(&mut hex, format_args!("{b:02x}"));
        hex
    })
}

fn valid_name(name: &str) -> bool {
    !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

impl Recipe {
    /// Reads a recipe and checks every field against the split it names.
    pub fn read(path: &Path) -> Result<Recipe, RecipeError> {
        let error = |message: String| RecipeError::new(path, message);
        let text = std::fs::read_to_string(path).map_err(|e| error(e.to_string()))?;
        let file: RecipeFile = toml::from_str(&text).map_err(|e| error(e.to_string().trim_end().to_owned()))?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let split_path = base.join(&file.split);
        let split = WorldSplit::read(&split_path).map_err(|e| error(format!("split: {e}")))?;
        let split_text = std::fs::read_to_string(&split_path).map_err(|e| error(format!("split: {e}")))?;
        let mut nets = BTreeMap::new();
        for (kind, section) in file.models.given() {
            let net = net_config(&base, &section.config).map_err(|e| error(format!("models.{kind}.config: {e}")))?;
            nets.insert(kind, net);
        }
        let sha256 = (sha256_hex(text.as_bytes()), sha256_hex(split_text.as_bytes()));
        let recipe = Recipe { path: path.to_path_buf(), file, split, split_text, sha256, nets };
        recipe.check().map_err(error)?;
        Ok(recipe)
    }

    fn check(&self) -> Result<(), String> {
        let f = &self.file;
        let world = |field: &str, name: &str| {
            self.split.worlds.iter().find(|w| w.name == name).ok_or_else(|| {
                let names: Vec<&str> = self.split.worlds.iter().map(|w| w.name.as_str()).collect();
                format!("{field}: world {name:?} is not in the split (its worlds: {})", names.join(", "))
            })
        };
        let s = &f.simulate;
        if s.worlds.is_empty() {
            return Err("simulate.worlds: name at least one training world".into());
        }
        for name in &s.worlds {
            if world("simulate.worlds", name)?.role != Role::Train {
                return Err(format!("simulate.worlds: world {name:?} is held out, not a training world"));
            }
        }
        s.scenario.parse::<Scenario>().map_err(|e| format!("simulate.scenario: {e}"))?;
        if s.drives == 0 || s.frames == 0 {
            return Err("simulate: drives and frames must be at least 1".into());
        }
        f.prepare.offset_level.parse::<OffsetLevel>().map_err(|e| format!("prepare.offset_level: {e}"))?;
        f.prepare.source.parse::<Source>().map_err(|e| format!("prepare.source: {e}"))?;
        if f.arms.is_empty() {
            return Err("no [[arm]]".into());
        }
        for (i, arm) in f.arms.iter().enumerate() {
            if !valid_name(&arm.name) {
                return Err(format!("arm name {:?}: use letters, digits, - and _", arm.name));
            }
            if f.arms[..i].iter().any(|a| a.name == arm.name) {
                return Err(format!("arm {:?} is named twice", arm.name));
            }
            match arm.junction_share {
                Some(_) if !arm.branches => {
                    return Err(format!("arm {}: junction_share needs branches = true", arm.name));
                }
                Some(share) if !(share > 0.0 && share <= 1.0) => {
                    return Err(format!("arm {}: junction_share {share}: expected more than 0, at most 1", arm.name));
                }
                _ => {}
            }
        }
        for (kind, section) in f.models.given() {
            if section.budget == 0 {
                return Err(format!("models.{kind}.budget: a budget of zero samples trains nothing"));
            }
            if section.batch_size == Some(0) {
                return Err(format!("models.{kind}.batch_size: must be at least 1"));
            }
            check_gan_loss(&format!("models.{kind}"), section.gan_loss.as_deref())?;
            if section.mirror && kind == ModelKind::E2e {
                return Err(
                    "models.e2e.mirror: only the generators mirror (e2e's ω would need its sign flipped)".into()
                );
            }
            if section.limit == Some(0) {
                return Err(format!("models.{kind}.limit: a limit of zero samples trains nothing"));
            }
        }
        for (i, variant) in f.variants.iter().enumerate() {
            let field = format!("variant {:?}", variant.name);
            if !valid_name(&variant.name) {
                return Err(format!("{field}: use letters, digits, - and _ in its name"));
            }
            if f.variants[..i].iter().any(|v| v.name == variant.name) {
                return Err(format!("{field} is named twice"));
            }
            if !f.arms.iter().any(|a| a.name == variant.arm) {
                return Err(format!("{field}: arm {:?} is not one of the recipe's arms", variant.arm));
            }
            self.variant_section(variant)?;
            check_gan_loss(&field, variant.gan_loss.as_deref())?;
            if variant.lr.is_some_and(|lr| lr.is_nan() || lr <= 0.0) {
                return Err(format!("{field}.lr: expected more than 0"));
            }
        }
        if f.models.lstm.is_some() && f.models.basic.is_none() {
            return Err("models.lstm: fine-tunes each arm's basic, but there is no [models.basic]".into());
        }
        if let (Some(basic), Some(lstm)) = (self.nets.get(&ModelKind::Basic), self.nets.get(&ModelKind::Lstm))
            && (basic.depth != lstm.depth || basic.base_width != lstm.base_width)
        {
            return Err("models.lstm.config: its network differs from models.basic's, whose encoder it takes".into());
        }
        let mut sizes = self.nets.values().map(|n| (n.input_height, n.input_width));
        if let Some(first) = sizes.next()
            && sizes.any(|s| s != first)
        {
            return Err("models: every network must take the same input size (the datasets' route images)".into());
        }
        if let Some(eval) = &f.eval {
            if eval.worlds.is_empty() {
                return Err("eval.worlds: name at least one world".into());
            }
            for name in &eval.worlds {
                world("eval.worlds", name)?;
            }
            if eval.every == 0 || eval.drives == Some(0) || eval.frames == Some(0) {
                return Err("eval: every, drives and frames must be at least 1".into());
            }
            if self.generators().is_empty() {
                return Err("eval: no [models.basic], [models.lstm] or [models.pix2pix] to evaluate".into());
            }
        }
        Ok(())
    }

    /// A variant's model kind and its model section: the arm's section with the variant's
    /// settings in place of its own.
    pub fn variant_section(&self, variant: &Variant) -> Result<(ModelKind, ModelSection), String> {
        let field = format!("variant {:?}.model", variant.name);
        let kind: ModelKind = variant.model.parse().map_err(|e| format!("{field}: {e}"))?;
        if kind == ModelKind::E2e {
            return Err(format!("{field}: e2e is no GAN; variants are of basic, lstm or pix2pix"));
        }
        let mut section = self
            .file
            .models
            .given()
            .into_iter()
            .find(|(k, _)| *k == kind)
            .map(|(_, s)| s.clone())
            .ok_or_else(|| format!("{field}: the recipe has no [models.{kind}] to vary"))?;
        section.gan_loss = variant.gan_loss.clone().or(section.gan_loss);
        section.lr = variant.lr.or(section.lr);
        section.mirror = variant.mirror.unwrap_or(section.mirror);
        Ok((kind, section))
    }

    /// The variants of an arm, with their kind and model section.
    pub fn variants_of(&self, arm: &Arm) -> Vec<(&Variant, ModelKind, ModelSection)> {
        self.file
            .variants
            .iter()
            .filter(|v| v.arm == arm.name)
            .filter_map(|v| self.variant_section(v).ok().map(|(kind, section)| (v, kind, section)))
            .collect()
    }

    /// The generators trained (what `[eval]` evaluates), in training order.
    pub fn generators(&self) -> Vec<ModelKind> {
        self.file.models.given().into_iter().map(|(k, _)| k).filter(|&k| k != ModelKind::E2e).collect()
    }

    /// The input size of the networks (the route images'), the demo preset's without models.
    pub fn input_size(&self) -> (u32, u32) {
        let net = self.nets.values().next().cloned().unwrap_or_else(NetConfig::demo);
        (net.input_height as u32, net.input_width as u32)
    }

    /// The drives `[eval]` evaluates each world on: the split's, with the recipe's drives and
    /// frames where given.
    pub fn eval_drives(&self) -> Option<EvalDrives> {
        let eval = self.file.eval.as_ref()?;
        let mut drives = self.split.eval.clone();
        drives.drives = eval.drives.unwrap_or(drives.drives);
        drives.frames = eval.frames.unwrap_or(drives.frames);
        Some(drives)
    }

    /// The arm the models that train once (pix2pix and e2e, [`stages::trains_once`]) train on:
    /// the first without branch samples, else the first.
    pub fn shared_arm(&self) -> &Arm {
        self.file.arms.iter().find(|a| !a.branches).unwrap_or(&self.file.arms[0])
    }
}

fn check_gan_loss(field: &str, loss: Option<&str>) -> Result<(), String> {
    match loss {
        Some(loss) if !["least-squares", "vanilla"].contains(&loss) => {
            Err(format!("{field}.gan_loss: {loss:?}: expected least-squares or vanilla"))
        }
        _ => Ok(()),
    }
}

/// A preset name, or a `NetConfig` TOML file relative to `base`.
fn net_config(base: &Path, spec: &str) -> Result<NetConfig, String> {
    let path = base.join(spec);
    if path.is_file() {
        let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        return NetConfig::from_toml(&text).map_err(|e| format!("{}: {e}", path.display()));
    }
    NetConfig::preset(spec).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPLIT: &str = "[eval]\nscenario = \"random\"\ndrives = 1\nframes = 20\nseed = 5\n\
[[world]]\nname = \"a\"\nmap = \"builtin:grid\"\nrole = \"train\"\n\
[[world]]\nname = \"b\"\nmap = \"procedural:1001\"\nrole = \"held-out\"\n";

    const RECIPE: &str = "split = \"worlds.toml\"\n\
[simulate]\nworlds = [\"a\"]\nscenario = \"random\"\ndrives = 1\nframes = 20\nseed = 1\n\
[[arm]]\nname = \"demo\"\nbranches = false\n\
[models.basic]\nbudget = 8\nbatch_size = 2\n\
[eval]\nworlds = [\"b\"]\n";

    fn read(recipe: &str) -> Result<Recipe, RecipeError> {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("worlds.toml"), SPLIT).unwrap();
        let path = dir.path().join("r.toml");
        std::fs::write(&path, recipe).unwrap();
        Recipe::read(&path)
    }

    #[test]
    fn a_good_recipe_reads_with_its_split_and_network_configs() {
        let recipe = read(RECIPE).unwrap();
        assert_eq!(recipe.generators(), vec![ModelKind::Basic]);
        assert_eq!(recipe.input_size(), (128, 256));
        assert_eq!(recipe.eval_drives().map(|d| d.frames), Some(20));
        assert_eq!(recipe.shared_arm().name, "demo");
        // What `sha256sum` prints for the two files; a comment changes the recipe's.
        assert_eq!(sha256_hex(b"abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
        assert_eq!(recipe.sha256, (sha256_hex(RECIPE.as_bytes()), sha256_hex(SPLIT.as_bytes())));
        assert_ne!(read(&format!("# a comment\n{RECIPE}")).unwrap().sha256.0, recipe.sha256.0);
    }

    #[test]
    fn the_recipes_of_the_repo_read() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../recipes");
        for name in ["smoke.toml", "demo.toml", "paper.toml"] {
            let recipe = Recipe::read(&dir.join(name)).unwrap_or_else(|e| panic!("{e}"));
            assert!(!recipe.generators().is_empty(), "{name}");
        }
        let demo = Recipe::read(&dir.join("demo.toml")).unwrap();
        let budgets: Vec<usize> = demo.file.models.given().iter().map(|(_, m)| m.budget).collect();
        assert!(budgets.windows(2).all(|w| w[0] == w[1]), "the demo recipe's budgets are equal: {budgets:?}");
        assert_eq!(demo.file.arms.iter().map(|a| a.branches).collect::<Vec<_>>(), [false, true]);
    }

    #[test]
    fn a_variant_is_its_arms_model_section_with_its_own_settings() {
        let text = RECIPE.replace(
            "[eval]",
            "[[variant]]\nname = \"vanilla\"\narm = \"demo\"\nmodel = \"basic\"\ngan_loss = \"vanilla\"\n[eval]",
        );
        let recipe = read(&text).unwrap();
        let arm = &recipe.file.arms[0];
        let variants = recipe.variants_of(arm);
        assert_eq!(variants.len(), 1);
        let (variant, kind, section) = &variants[0];
        assert_eq!((variant.name.as_str(), *kind), ("vanilla", ModelKind::Basic));
        assert_eq!(section.gan_loss.as_deref(), Some("vanilla"));
        assert_eq!((section.budget, section.batch_size), (8, Some(2)));
    }

    #[test]
    fn a_bad_recipe_is_refused_naming_the_file_and_the_field() {
        for (from, to, expected) in [
            ("seed = 1\n", "seed = 1\ncolour = 3\n", "colour"),
            ("worlds = [\"a\"]", "worlds = [\"c\"]", "simulate.worlds: world \"c\" is not in the split"),
            ("worlds = [\"a\"]", "worlds = [\"b\"]", "held out"),
            ("budget = 8", "budget = 0", "models.basic.budget"),
            ("worlds = [\"b\"]\n", "worlds = [\"zz\"]\n", "eval.worlds"),
            ("[models.basic]", "[models.lstm]", "no [models.basic]"),
            ("branches = false", "branches = false\njunction_share = 0.5", "junction_share needs branches"),
            ("budget = 8", "budget = 8\nconfig = \"huge\"", "models.basic.config"),
            ("budget = 8", "budget = 8\ngan_loss = \"hinge\"", "models.basic.gan_loss"),
            ("split = \"worlds.toml\"", "split = \"none.toml\"", "split"),
            ("budget = 8", "budget = 8\nlimit = 0", "models.basic.limit"),
            ("[eval]", "[[variant]]\nname = \"v\"\narm = \"nope\"\nmodel = \"basic\"\n[eval]", "arm \"nope\""),
            ("[eval]", "[[variant]]\nname = \"v\"\narm = \"demo\"\nmodel = \"lstm\"\n[eval]", "no [models.lstm]"),
            ("[eval]", "[[variant]]\nname = \"v\"\narm = \"demo\"\nmodel = \"e2e\"\n[eval]", "e2e is no GAN"),
            (
                "[eval]",
                "[[variant]]\nname = \"v\"\narm = \"demo\"\nmodel = \"basic\"\ngan_loss = \"hinge\"\n[eval]",
                "variant \"v\".gan_loss",
            ),
        ] {
            assert!(RECIPE.contains(from), "{from}");
            let err = read(&RECIPE.replacen(from, to, 1)).unwrap_err().to_string();
            assert!(err.contains("r.toml") && err.contains(expected), "{expected}: {err}");
        }
    }
}
