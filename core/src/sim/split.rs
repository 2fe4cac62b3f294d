//! The benchmark split of worlds (`recipes/worlds.toml`): which worlds (a map, or the part of
//! one inside or outside a region) the models train on and which are held out to measure
//! generalization, and the drives every world is evaluated on.
//!
//! ```toml
//! [eval]                       # the evaluation drives of every world
//! scenario = "random"
//! drives = 3
//! frames = 200
//! seed = 5
//!
//! [[world]]
//! name = "helsinki-rest"
//! map = "../assets/maps/helsinki.osm.pbf"   # relative to this file; or procedural:SEED,…
//! exclude_region = "bbox:24.93,60.16,24.94,60.17"
//! role = "train"                           # or "held-out"
//! ```

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use thiserror::Error;

use super::Scenario;
use crate::map::{Keep, MapSpec, Region, RoadMap};

/// Why a split file was refused.
#[derive(Debug, Error)]
#[error("{}: {message}", path.display())]
pub struct SplitError {
    /// The split file.
    pub path: PathBuf,
    /// What is wrong.
    pub message: String,
}

/// Whether the models train on a world or it is held out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Role {
    /// Training drives come from it.
    Train,
    /// Never trained on: a test of generalization.
    HeldOut,
}

/// The drives every world is evaluated on.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalDrives {
    /// The scenario (`random`, `balanced`, …).
    pub scenario: String,
    /// Drives per world.
    pub drives: usize,
    /// Frames per drive.
    pub frames: usize,
    /// Seed of the drives (the world's own seed comes from its map).
    pub seed: u64,
    /// Each drive with a look drawn from its own seed ([`super::appearance`]).
    #[serde(default)]
    pub randomize_appearance: bool,
}

/// One world of the split.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldEntry {
    /// A name of its own (a folder name: letters, digits, `-`, `_`).
    pub name: String,
    /// The map: a file relative to the split file, or `procedural:…` / `builtin:grid`.
    pub map: String,
    /// Routes only inside this region (see [`Region`]).
    #[serde(default)]
    pub region: Option<String>,
    /// Routes only outside this region.
    #[serde(default)]
    pub exclude_region: Option<String>,
    /// Trained on or held out.
    pub role: Role,
}

/// A world's maps: the whole map (what the camera sees) and the part routes are planned on.
pub struct WorldMaps {
    /// The whole map.
    pub full: RoadMap,
    /// The roads routes may use (the whole map when the world has no region).
    pub routes: RoadMap,
}

/// The split file's contents.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSplit {
    /// The evaluation drives.
    pub eval: EvalDrives,
    /// The worlds.
    #[serde(rename = "world")]
    pub worlds: Vec<WorldEntry>,
    /// The folder the split file is in (map and polygon paths are relative to it).
    #[serde(skip)]
    pub base: PathBuf,
}

impl WorldSplit {
    /// Reads and checks a split file.
    pub fn read(path: &Path) -> Result<WorldSplit, SplitError> {
        let error = |message: String| SplitError { path: path.to_path_buf(), message };
        let text = std::fs::read_to_string(path).map_err(|e| error(e.to_string()))?;
        let mut split: WorldSplit = toml::from_str(&text).map_err(|e| error(e.message().trim_end().to_owned()))?;
        split.base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        split.check().map_err(error)?;
        Ok(split)
    }

    fn check(&self) -> Result<(), String> {
        self.eval.scenario.parse::<Scenario>().map_err(|e| format!("eval.scenario: {e}"))?;
        if self.eval.drives == 0 || self.eval.frames == 0 {
            return Err("eval: drives and frames must be at least 1".into());
        }
        if self.worlds.is_empty() {
            return Err("no [[world]]".into());
        }
        let mut names = HashSet::new();
        for w in &self.worlds {
            let valid = !w.name.is_empty() && w.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
            if !valid {
                return Err(format!("world name {:?}: use letters, digits, - and _", w.name));
            }
            if !names.insert(w.name.as_str()) {
                return Err(format!("world {:?} is named twice", w.name));
            }
            self.map_spec(w).map_err(|e| format!("world {}: {e}", w.name))?;
            self.regions(w).map_err(|e| format!("world {}: {e}", w.name))?;
        }
        // A district held out of a map that is also trained on must be cut out of every
        // training world of that map.
        for held in self.worlds.iter().filter(|w| w.role == Role::HeldOut) {
            for train in self.worlds.iter().filter(|w| w.role == Role::Train && w.map == held.map) {
                let Some(region) = &held.region else {
                    return Err(format!(
                        "world {} is held out but its map is trained on in world {}: hold out a region of it",
                        held.name, train.name
                    ));
                };
                if train.exclude_region.as_ref() != Some(region) {
                    return Err(format!(
                        "world {} trains on {} without exclude_region = {region:?}, the district world {} holds out",
                        train.name, train.map, held.name
                    ));
                }
            }
        }
        Ok(())
    }

    /// The worlds of a role.
    pub fn of_role(&self, role: Role) -> impl Iterator<Item = &WorldEntry> {
        self.worlds.iter().filter(move |w| w.role == role)
    }

    /// The map a world names, file paths taken relative to the split file.
    pub fn map_spec(&self, world: &WorldEntry) -> Result<MapSpec, crate::map::MapError> {
        Ok(match world.map.parse::<MapSpec>()? {
            MapSpec::File(path) if path.is_relative() => MapSpec::File(self.base.join(path)),
            other => other,
        })
    }

    fn region(&self, spec: &str) -> Result<Region, crate::map::RegionError> {
        let is_file = !spec.starts_with("bbox:") && !spec.starts_with("bbox-m:");
        if is_file && Path::new(spec).is_relative() {
            return self.base.join(spec).to_string_lossy().parse();
        }
        spec.parse()
    }

    /// A world's regions with the side of each that its routes keep.
    pub fn regions(&self, world: &WorldEntry) -> Result<Vec<(Region, Keep)>, crate::map::RegionError> {
        let inside = world.region.iter().map(|r| Ok((self.region(r)?, Keep::Inside)));
        let outside = world.exclude_region.iter().map(|r| Ok((self.region(r)?, Keep::Outside)));
        inside.chain(outside).collect()
    }

    /// Loads a world's maps.
    pub fn load(&self, world: &WorldEntry) -> Result<WorldMaps, String> {
        let full = self.map_spec(world).and_then(|m| m.load()).map_err(|e| format!("world {}: {e}", world.name))?;
        let regions = self.regions(world).map_err(|e| format!("world {}: {e}", world.name))?;
        let routes = if regions.is_empty() {
            full.clone()
        } else {
            full.restricted(&regions).map_err(|e| format!("world {}: {e}", world.name))?
        };
        Ok(WorldMaps { full, routes })
    }
}

impl WorldSplit {
    /// The drives that `drives` plans on a world's `maps` (see [`WorldSplit::load`]), as
    /// folders under `dir`, simulating the ones not there yet (each drive folder is written
    /// whole or not at all, so a killed run resumes at the drive it was on); `on_drive` hears
    /// the name of each drive simulated. The world is built from the whole map, the routes
    /// planned on the world's part of it.
    pub fn world_drives(
        maps: &WorldMaps,
        drives: &EvalDrives,
        dir: &Path,
        on_drive: &mut dyn FnMut(&str),
    ) -> Result<Vec<PathBuf>, super::SimError> {
        let scenario: Scenario = drives.scenario.parse().map_err(super::SimError::Scenario)?;
        let mut config = super::SimConfig::default();
        config.appearance.randomize = drives.randomize_appearance;
        let plan = super::plan_drives(&maps.routes, scenario, drives.drives, drives.seed, Some(drives.frames), None)?;
        std::fs::create_dir_all(dir).map_err(|e| super::SimError::World(format!("creating {}: {e}", dir.display())))?;
        let mut world = None;
        let mut folders = Vec::new();
        for spec in &plan {
            let folder = dir.join(&spec.name);
            if !folder.join("drive.toml").is_file() {
                let shared =
                    world.get_or_insert_with(|| super::world::World::build(&maps.full, &config.world, drives.seed));
                let drive_world = super::world_for_drive(shared, &maps.full, &config, spec, drives.seed);
                on_drive(&spec.name);
                super::simulate_drive(&drive_world, &maps.routes, &config, spec, &folder, &mut |_, _| {})?;
            }
            folders.push(folder);
        }
        Ok(folders)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, text: &str) -> PathBuf {
        let path = dir.join("worlds.toml");
        std::fs::write(&path, text).unwrap();
        path
    }

    const EVAL: &str = "[eval]\nscenario = \"random\"\ndrives = 2\nframes = 50\nseed = 5\n";

    #[test]
    fn the_repository_split_reads_and_holds_worlds_of_both_roles() {
        let split =
            WorldSplit::read(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../recipes/worlds.toml"))).unwrap();
        assert!(split.of_role(Role::Train).count() >= 4);
        assert!(split.of_role(Role::HeldOut).count() >= 3);
        let maps = split.load(&split.worlds[0]).unwrap();
        assert!(maps.routes.total_road_length_m() <= maps.full.total_road_length_m());
    }

    #[test]
    fn the_drawn_towns_are_held_out_and_no_training_world_is_one_of_them() {
        let recipes = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../recipes"));
        let towns = WorldSplit::read(&recipes.join("drawn-towns.toml")).unwrap();
        assert!(towns.worlds.len() >= 3 && towns.worlds.iter().all(|w| w.role == Role::HeldOut));
        let split = WorldSplit::read(&recipes.join("worlds.toml")).unwrap();
        let trained: Vec<MapSpec> = split.of_role(Role::Train).map(|w| split.map_spec(w).unwrap()).collect();
        for town in &towns.worlds {
            let spec = towns.map_spec(town).unwrap();
            assert!(matches!(spec, MapSpec::Procedural(_)), "{}", town.map);
            assert!(!trained.contains(&spec), "{} is trained on in recipes/worlds.toml", town.map);
        }
    }

    #[test]
    fn a_split_with_a_bad_field_or_world_is_refused_saying_which() {
        let dir = tempfile::tempdir().unwrap();
        for (worlds, expected) in [
            ("[[world]]\nname = \"a\"\nmap = \"procedural:1\"\nrole = \"train\"\ncolour = 3\n", "colour"),
            ("[[world]]\nname = \"a\"\nmap = \"procedural:1\"\nrole = \"test\"\n", "test"),
            ("[[world]]\nname = \"a b\"\nmap = \"procedural:1\"\nrole = \"train\"\n", "a b"),
            ("[[world]]\nname = \"a\"\nmap = \"procedural:1,block_m=-2\"\nrole = \"train\"\n", "block_m"),
            ("[[world]]\nname = \"a\"\nmap = \"procedural:1\"\nregion = \"bbox:1,2\"\nrole = \"train\"\n", "bbox:1,2"),
            (
                "[[world]]\nname = \"a\"\nmap = \"procedural:1\"\nrole = \"train\"\n[[world]]\nname = \"a\"\nmap = \"procedural:2\"\nrole = \"held-out\"\n",
                "named twice",
            ),
            (
                "[[world]]\nname = \"a\"\nmap = \"procedural:1\"\nrole = \"train\"\n[[world]]\nname = \"b\"\nmap = \"procedural:1\"\nregion = \"bbox-m:0,0,100,100\"\nrole = \"held-out\"\n",
                "without exclude_region",
            ),
        ] {
            let path = write(dir.path(), &format!("{EVAL}{worlds}"));
            let err = WorldSplit::read(&path).unwrap_err().to_string();
            assert!(err.contains("worlds.toml") && err.contains(expected), "{err}");
        }
        let path = write(
            dir.path(),
            "[eval]\nscenario = \"random\"\ndrives = 0\nframes = 5\nseed = 1\n[[world]]\nname = \"a\"\nmap = \"procedural:1\"\nrole = \"train\"\n",
        );
        assert!(WorldSplit::read(&path).unwrap_err().to_string().contains("at least 1"));
    }
}
