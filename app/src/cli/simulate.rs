//! `deepgoal simulate`: drives from a road map.

use anyhow::{Context, bail};
use clap::Args;
use deepgoal_core::map::{Keep, Region};
use deepgoal_core::sim::illumination::Preset;
use deepgoal_core::sim::world::World;
use deepgoal_core::sim::{Scenario, SimConfig, plan_drives, simulate_drive, world_for_drive};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

/// Arguments of `deepgoal simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Road map: an OSM extract (.osm, .osm.pbf), a procedural city (`procedural:SEED`, with
    /// `,FIELD=VALUE` for its fields, or a city spec .toml) or `builtin:grid`.
    #[arg(long, default_value = "builtin:grid")]
    pub map: String,
    /// Plan routes only on the roads inside this region: `bbox:MINLON,MINLAT,MAXLON,MAXLAT`
    /// (degrees), `bbox-m:MINX,MINY,MAXX,MAXY` (metres, the map's frame) or a .geojson polygon
    /// file. The world the camera sees is still the whole map.
    #[arg(long, value_name = "SPEC")]
    pub region: Option<Region>,
    /// Plan routes only on the roads outside this region (forms as for --region): a district
    /// held out of training.
    #[arg(long, value_name = "SPEC")]
    pub exclude_region: Option<Region>,
    /// Number of drives: scenario `random` (1 when 0) and the training drives of `balanced`
    /// (21 when 0); the other scenarios have fixed drives.
    #[arg(long, default_value_t = 0)]
    pub drives: usize,
    /// Seed of everything random.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder; each drive becomes a sub-folder named after it.
    #[arg(long)]
    pub out: PathBuf,
    /// Stop each drive after this many frames.
    #[arg(long)]
    pub frames: Option<usize>,
    /// Lighting preset for every drive (default: cycle through all).
    #[arg(long)]
    pub preset: Option<Preset>,
    /// random | demo | paper | varied (the paper's test drive, 21 training drives on routes of
    /// their own) | balanced (the paper's test drive, training drives that leave each junction
    /// approach by every exit in turn)
    #[arg(long, default_value = "random")]
    pub scenario: Scenario,
    /// Simulator configuration (TOML, fields of SimConfig; missing fields take defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Simulate only the named drives of the plan (repeatable), e.g. a validation drive of a
    /// `balanced` set: every drive has its own seed and the world is built from `--seed`, so a
    /// drive comes out the same as in the whole set.
    #[arg(long = "only", value_name = "NAME")]
    pub only: Vec<String>,
    /// Give each drive a look of its own drawn from its seed (ground, markings, trees, parked
    /// cars, buildings, light and weather, camera height and pitch, exposure, noise, JPEG
    /// quality), as `[appearance] randomize = true` in `--config` does.
    #[arg(long)]
    pub randomize_appearance: bool,
}

fn load_config(path: Option<&Path>) -> anyhow::Result<SimConfig> {
    let Some(path) = path else { return Ok(SimConfig::default()) };
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("{}: not a valid simulator configuration", path.display()))
}

/// Runs `deepgoal simulate`.
pub fn run(args: &SimulateArgs) -> anyhow::Result<()> {
    let mut config = load_config(args.config.as_deref())?;
    config.appearance.randomize |= args.randomize_appearance;
    config.sensors().context("simulator configuration")?;
    let map = deepgoal_core::map::load_map(&args.map)?;
    let regions: Vec<(Region, Keep)> = (args.region.iter().map(|r| (r.clone(), Keep::Inside)))
        .chain(args.exclude_region.iter().map(|r| (r.clone(), Keep::Outside)))
        .collect();
    // Routes are planned and driven on the restricted map (a route's nodes index the map it was
    // planned on, and the restricted map keeps the whole map's positions and ways, so the lane
    // path is the same); the world is built from the whole map, so the surroundings are there.
    let restricted = if regions.is_empty() { None } else { Some(map.restricted(&regions)?) };
    let route_map = restricted.as_ref().unwrap_or(&map);
    if let Some(cut) = &restricted {
        eprintln!(
            "routes on {:.1} of {:.1} km of road, {} of {} junctions",
            cut.total_road_length_m() / 1000.0,
            map.total_road_length_m() / 1000.0,
            cut.junctions().len(),
            map.junctions().len()
        );
    }
    let mut drives = plan_drives(route_map, args.scenario, args.drives, args.seed, args.frames, args.preset)?;
    if !args.only.is_empty() {
        if let Some(missing) = args.only.iter().find(|name| !drives.iter().any(|d| &d.name == *name)) {
            let names: Vec<&str> = drives.iter().map(|d| d.name.as_str()).collect();
            bail!("--only {missing}: no such drive in this plan (its drives: {})", names.join(", "));
        }
        drives.retain(|d| args.only.contains(&d.name));
    }
    for spec in &drives {
        let target = args.out.join(&spec.name);
        if target.exists() {
            bail!("{} already exists; choose another --out or remove it", target.display());
        }
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let world = World::build(&map, &config.world, args.seed);
    eprintln!(
        "world: {} road segments, {} buildings ({} from the map), {} trees, {} moving agents",
        world.segments.len(),
        world.prisms.iter().filter(|p| p.kind == deepgoal_core::sim::world::ObjectKind::Building).count(),
        world.map_buildings,
        world.crowns.len(),
        world.agents.len()
    );
    for spec in &drives {
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template("{msg:>10} [{bar:40}] {pos}/{len} frames {elapsed}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar.set_message(spec.name.clone());
        let dir = args.out.join(&spec.name);
        let drive_world = world_for_drive(&world, &map, &config, spec, args.seed);
        let written = simulate_drive(&drive_world, route_map, &config, spec, &dir, &mut |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        })?;
        bar.finish();
        eprintln!(
            "{}: {:.0} m route, preset {}, seed {} -> {}",
            spec.name,
            spec.route.length_m,
            spec.preset,
            spec.seed,
            written.display()
        );
    }
    Ok(())
}
