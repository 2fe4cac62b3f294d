//! `deepgoal map-stats` and `deepgoal map-export`: what a map holds, and a map as an OSM file.

use anyhow::{Context, bail};
use clap::Args;
use deepgoal_core::map::{MapSpec, load_map, map_stats, write_osm_xml};
use std::path::PathBuf;

/// Arguments of `deepgoal map-stats`.
#[derive(Debug, Args)]
pub struct MapStatsArgs {
    /// The map: an OSM extract (.osm, .osm.pbf), a city spec (.toml), `builtin:grid`,
    /// `procedural:SEED[,FIELD=VALUE…]` or `random:SEED[,FIELD=VALUE…]`.
    pub map: String,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `deepgoal map-export`.
#[derive(Debug, Args)]
pub struct MapExportArgs {
    /// The map, named as for `map-stats`.
    pub map: String,
    /// The OSM XML file to write (`.osm`).
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `deepgoal map-stats`.
pub fn stats(args: &MapStatsArgs) -> anyhow::Result<()> {
    let spec: MapSpec = args.map.parse()?;
    let stats = map_stats(&spec.load()?);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&stats)?);
    } else {
        println!("map          {}", args.map);
        // A drawn city: the procedural name of what was drawn.
        if args.map.starts_with("random:") {
            println!("drawn        {spec}");
        }
        println!("{stats}");
    }
    Ok(())
}

/// Runs `deepgoal map-export`.
pub fn export(args: &MapExportArgs) -> anyhow::Result<()> {
    if args.out.extension().is_none_or(|e| e != "osm") {
        bail!("{}: map-export writes OSM XML; name the file .osm", args.out.display());
    }
    let map = load_map(&args.map)?;
    deepgoal_core::fsio::write_atomic(&args.out, write_osm_xml(&map).as_bytes())
        .with_context(|| format!("writing {}", args.out.display()))?;
    eprintln!("{} -> {} ({} ways, {} buildings)", args.map, args.out.display(), map.ways.len(), map.buildings.len());
    Ok(())
}
