//! What a user names a map by on the command line or in a drive's settings: a file (`.osm`
//! XML or `.osm.pbf`, or a `.toml` procedural city spec), a built-in generated layout
//! (`builtin:grid`), a procedural city (`procedural:SEED[,FIELD=VALUE…]`, the fields of
//! [`CitySpec`]) or one whose fields are drawn from its seed (`random:SEED[,FIELD=VALUE…]`,
//! [`CitySpec::drawn`]; the fields given replace the drawn ones). A drawn city prints as the
//! `procedural:` name of what was drawn.

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use super::{CitySpec, GridSpec, MapError, MapOptions, RoadMap, city, grid_layout, read_osm};

/// A map by name: a file or a built-in layout.
#[derive(Debug, Clone, PartialEq)]
pub enum MapSpec {
    /// An OpenStreetMap extract, `.osm` (XML) or `.osm.pbf`.
    File(PathBuf),
    /// The generated grid layout with its default parameters (`builtin:grid`).
    BuiltinGrid,
    /// A procedural city (`procedural:SEED[,FIELD=VALUE…]`, or `random:SEED[,FIELD=VALUE…]`
    /// with the fields drawn).
    Procedural(Box<CitySpec>),
}

/// The prefix of the built-in maps' names.
const BUILTIN: &str = "builtin:";
/// The prefix of procedural cities' names.
const PROCEDURAL: &str = "procedural:";
/// The prefix of drawn procedural cities' names.
const RANDOM: &str = "random:";

/// Splits `SEED[,FIELD=VALUE…]` (after the prefix `kind`) into the seed and each field's
/// name and TOML line.
fn seed_and_fields(kind: &str, text: &str) -> Result<(u64, Vec<(String, String)>), MapError> {
    let mut parts = text.split(',');
    let seed_text = parts.next().unwrap_or_default().trim();
    let seed: u64 = seed_text
        .parse()
        .map_err(|_| MapError::Spec(format!("{kind}{text}: the seed {seed_text:?} is not a whole number ≥ 0")))?;
    let mut fields = Vec::new();
    for field in parts {
        let Some((key, value)) = field.split_once('=') else {
            return Err(MapError::Spec(format!("{kind}{text}: {field:?} is not FIELD=VALUE")));
        };
        let value = value.trim();
        // Ranges may be written low..high (a comma would end the field).
        let value = match value.split_once("..") {
            Some((lo, hi)) => format!("[{lo}, {hi}]"),
            None => value.to_owned(),
        };
        fields.push((key.trim().to_owned(), format!("{} = {value}", key.trim())));
    }
    Ok((seed, fields))
}

/// Parses `SEED[,FIELD=VALUE…]`: each value is read as in a TOML file of [`CitySpec`]'s fields.
fn parse_procedural(text: &str) -> Result<CitySpec, MapError> {
    let (seed, fields) = seed_and_fields(PROCEDURAL, text)?;
    let mut lines = vec![format!("seed = {seed}")];
    lines.extend(fields.into_iter().map(|(_, line)| line));
    city_spec_from_toml(&lines.join("\n"), &format!("{PROCEDURAL}{text}"))
}

/// Parses `SEED[,FIELD=VALUE…]` of a drawn city ([`CitySpec::drawn`]): the fields given
/// replace the drawn ones.
fn parse_random(text: &str) -> Result<CitySpec, MapError> {
    let (seed, fields) = seed_and_fields(RANDOM, text)?;
    let drawn = toml::to_string(&CitySpec::drawn(seed)).map_err(|e| MapError::Spec(format!("{RANDOM}{text}: {e}")))?;
    let given = |line: &str| fields.iter().any(|(key, _)| line.split('=').next().map(str::trim) == Some(key.as_str()));
    let mut lines: Vec<String> = drawn.lines().filter(|l| !given(l)).map(str::to_owned).collect();
    lines.extend(fields.into_iter().map(|(_, line)| line));
    city_spec_from_toml(&lines.join("\n"), &format!("{RANDOM}{text}"))
}

/// A [`CitySpec`] from TOML text, refused with the unknown or ill-typed field named.
pub fn city_spec_from_toml(text: &str, source: &str) -> Result<CitySpec, MapError> {
    let spec: CitySpec =
        toml::from_str(text).map_err(|e| MapError::Spec(format!("{source}: {}", e.message().trim_end())))?;
    spec.validate().map_err(|e| MapError::Spec(format!("{source}: {e}")))?;
    Ok(spec)
}

impl FromStr for MapSpec {
    type Err = MapError;

    fn from_str(spec: &str) -> Result<Self, MapError> {
        if let Some(rest) = spec.strip_prefix(PROCEDURAL) {
            return Ok(MapSpec::Procedural(Box::new(parse_procedural(rest)?)));
        }
        if let Some(rest) = spec.strip_prefix(RANDOM) {
            return Ok(MapSpec::Procedural(Box::new(parse_random(rest)?)));
        }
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
            MapSpec::Procedural(spec) => {
                write!(f, "{PROCEDURAL}{}", spec.seed)?;
                // Only the fields that differ from the defaults, in alphabetical order.
                let (Ok(toml::Value::Table(ours)), Ok(toml::Value::Table(defaults))) =
                    (toml::Value::try_from(spec.as_ref()), toml::Value::try_from(CitySpec::default()))
                else {
                    return Ok(());
                };
                for (key, value) in ours.iter().filter(|(k, v)| *k != "seed" && defaults.get(*k) != Some(v)) {
                    match value {
                        toml::Value::Array(range) if range.len() == 2 => {
                            write!(f, ",{key}={}..{}", range[0], range[1])?
                        }
                        _ => write!(f, ",{key}={value}")?,
                    }
                }
                Ok(())
            }
        }
    }
}

impl MapSpec {
    /// Reads or generates the map.
    pub fn load(&self) -> Result<RoadMap, MapError> {
        match self {
            MapSpec::File(path) if path.extension().is_some_and(|e| e == "toml") => {
                let text =
                    std::fs::read_to_string(path).map_err(|source| MapError::Io { path: path.clone(), source })?;
                city(&city_spec_from_toml(&text, &path.display().to_string())?)
            }
            MapSpec::File(path) => read_osm(Path::new(path), &MapOptions::default()),
            MapSpec::BuiltinGrid => Ok(grid_layout(&GridSpec::default())),
            MapSpec::Procedural(spec) => city(spec),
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
    fn procedural_names_carry_their_fields_and_print_back() {
        let spec: MapSpec = "procedural:7".parse().unwrap();
        assert_eq!(spec, MapSpec::Procedural(Box::new(CitySpec { seed: 7, ..CitySpec::default() })));
        let name = "procedural:3,block_m=70.0,lane_width_m=3.0..3.4,roundabouts=5";
        let MapSpec::Procedural(parsed) = name.parse::<MapSpec>().unwrap() else { panic!("not procedural") };
        assert_eq!((parsed.seed, parsed.block_m, parsed.roundabouts), (3, 70.0, 5));
        assert_eq!(parsed.lane_width_m, [3.0, 3.4]);
        assert_eq!(MapSpec::Procedural(parsed).to_string(), name);
    }

    #[test]
    fn a_procedural_name_or_spec_file_with_a_bad_field_is_refused_naming_it() {
        for (name, field) in [
            ("procedural:x", "seed"),
            ("procedural:1,no_such_field=2", "no_such_field"),
            ("procedural:1,block_m", "block_m"),
            ("procedural:1,lane_width_m=-3..3", "lane_width_m"),
            ("procedural:1,roundabout_radius_m=2..12", "roundabout_radius_m"),
            ("procedural:1,roundabouts=many", "many"),
        ] {
            let err = name.parse::<MapSpec>().unwrap_err().to_string();
            assert!(err.contains(field), "{name}: {err}");
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("city.toml");
        std::fs::write(&path, "seed = 4\nblock_m = 80.0\nlanes_per_road = 3\n").unwrap();
        let err = load_map(path.to_str().unwrap()).unwrap_err().to_string();
        assert!(err.contains("city.toml") && err.contains("lanes_per_road"), "{err}");
        std::fs::write(&path, "seed = 4\nblock_m = 80.0\n").unwrap();
        let from_file = load_map(path.to_str().unwrap()).unwrap();
        assert_eq!(from_file, load_map("procedural:4,block_m=80").unwrap());
    }

    #[test]
    fn a_drawn_city_is_its_seed_s_own_prints_as_its_procedural_name_and_takes_fields_given() {
        let MapSpec::Procedural(five) = "random:5".parse::<MapSpec>().unwrap() else { panic!("not procedural") };
        assert_eq!(*five, CitySpec::drawn(5));
        let again: MapSpec = MapSpec::Procedural(five.clone()).to_string().parse().unwrap();
        assert_eq!(again, MapSpec::Procedural(five.clone()), "its procedural: name gives the same city");
        let MapSpec::Procedural(given) = "random:5,block_m=70,roundabouts=0".parse::<MapSpec>().unwrap() else {
            panic!("not procedural")
        };
        assert_eq!(*given, CitySpec { block_m: 70.0, roundabouts: 0, ..CitySpec::drawn(5) });
        for (name, field) in
            [("random:x", "seed"), ("random:5,no_such_field=1", "no_such_field"), ("random:5,block_m=10", "block_m")]
        {
            let err = name.parse::<MapSpec>().unwrap_err().to_string();
            let whole = name.split(',').next().unwrap_or_default();
            assert!(err.contains(field) && err.contains(whole), "{name}: {err}");
        }
    }

    #[test]
    fn the_built_in_grid_loads_and_a_missing_file_names_itself() {
        assert!(!load_map("builtin:grid").unwrap().nodes.is_empty());
        let err = load_map("no/such/map.osm").unwrap_err().to_string();
        assert!(err.contains("no/such/map.osm"), "{err}");
    }
}
