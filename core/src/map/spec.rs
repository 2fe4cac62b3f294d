//! What a user names a map by on the command line or in a drive's settings: a file (`.osm`
//! XML or `.osm.pbf`) or a built-in generated layout (`builtin:grid`).

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use super::{GridSpec, MapError, MapOptions, RoadMap, grid_layout, read_osm};

/// A map by name: a file or a built-in layout.
#[derive(Debug, Clone, PartialEq)]
pub enum MapSpec {
    /// An OpenStreetMap extract, `.osm` (XML) or `.osm.pbf`.
    File(PathBuf),
    /// The generated grid layout with its default parameters (`builtin:grid`).
    BuiltinGrid,
}

/// The prefix of the built-in maps' names.
const BUILTIN: &str = "builtin:";

impl FromStr for MapSpec {
    type Err = MapError;

    fn from_str(spec: &str) -> Result<Self, MapError> {
        match spec.strip_prefix(BUILTIN) {
            Some("grid") => Ok(MapSpec::BuiltinGrid),
            Some(other) => {
                Err(MapError::Spec(format!("unknown built-in map {other:?}; the built-in map is builtin:grid")))
            }
            None if spec.is_empty() => Err(MapError::Spec("an empty map name".into())),
            None => Ok(MapSpec::File(PathBuf::from(spec))),
        }
    }
}

impl fmt::Display for MapSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MapSpec::File(path) => write!(f, "{}", path.display()),
            MapSpec::BuiltinGrid => write!(f, "{BUILTIN}grid"),
        }
    }
}

impl MapSpec {
    /// Reads or generates the map.
    pub fn load(&self) -> Result<RoadMap, MapError> {
        match self {
            MapSpec::File(path) => read_osm(Path::new(path), &MapOptions::default()),
            MapSpec::BuiltinGrid => Ok(grid_layout(&GridSpec::default())),
        }
    }
}

/// Reads or generates the map named `spec` (see [`MapSpec`]).
pub fn load_map(spec: &str) -> Result<RoadMap, MapError> {
    spec.parse::<MapSpec>()?.load()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_to_files_and_built_in_layouts_and_print_back() {
        assert_eq!("builtin:grid".parse::<MapSpec>().unwrap(), MapSpec::BuiltinGrid);
        assert_eq!("a/b.osm.pbf".parse::<MapSpec>().unwrap(), MapSpec::File("a/b.osm.pbf".into()));
        for name in ["builtin:grid", "maps/x.osm"] {
            assert_eq!(name.parse::<MapSpec>().unwrap().to_string(), name);
        }
    }

    #[test]
    fn an_unknown_built_in_or_an_empty_name_is_refused_saying_what_exists() {
        let err = "builtin:ring".parse::<MapSpec>().unwrap_err().to_string();
        assert!(err.contains("\"ring\"") && err.contains("builtin:grid"), "{err}");
        assert!("".parse::<MapSpec>().is_err());
    }

    #[test]
    fn the_built_in_grid_loads_and_a_missing_file_names_itself() {
        assert!(!load_map("builtin:grid").unwrap().nodes.is_empty());
        let err = load_map("no/such/map.osm").unwrap_err().to_string();
        assert!(err.contains("no/such/map.osm"), "{err}");
    }
}
