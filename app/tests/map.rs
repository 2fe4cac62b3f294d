//! Procedural cities from the command line: `simulate --map procedural:…`, `map-stats`,
//! `map-export`, and city specs that are refused.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

mod common;

use common::{fails, ok};

#[test]
fn a_procedural_city_is_simulated_with_nothing_downloaded() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("drives");
    ok(&["simulate", "--map", "procedural:7", "--drives", "2", "--frames", "12", "--out", out.to_str().unwrap()]);
    for drive in ["drive_00", "drive_01"] {
        let frames = std::fs::read_dir(out.join(drive).join("frames")).unwrap().count();
        assert_eq!(frames, 12, "{drive}");
    }
}

/// The value of a `map-stats --json` field.
fn stat(json: &str, field: &str) -> serde_json::Value {
    let value: serde_json::Value = serde_json::from_str(json).unwrap();
    value[field].clone()
}

#[test]
fn two_seeds_give_measurably_different_cities() {
    let a = ok(&["map-stats", "procedural:7", "--json"]);
    let b = ok(&["map-stats", "procedural:8", "--json"]);
    assert_ne!(stat(&a, "road_km"), stat(&b, "road_km"));
    assert_ne!(stat(&a, "junctions_by_arms"), stat(&b, "junctions_by_arms"));
    assert!(stat(&a, "roundabouts").as_u64().unwrap() >= 1, "{a}");
    let text = ok(&["map-stats", "procedural:7"]);
    assert!(text.contains("junctions") && text.contains("roundabouts"), "{text}");
}

/// A drawn city prints the procedural name of what was drawn, and that name is the same city.
#[test]
fn a_drawn_city_names_what_was_drawn() {
    let text = ok(&["map-stats", "random:3"]);
    let drawn = text.lines().find_map(|l| l.strip_prefix("drawn")).map(str::trim).expect("a drawn line");
    assert!(drawn.starts_with("procedural:3,"), "{text}");
    assert_eq!(ok(&["map-stats", drawn, "--json"]), ok(&["map-stats", "random:3", "--json"]));
    assert!(!ok(&["map-stats", "procedural:3"]).contains("drawn"));
}

#[test]
fn an_exported_city_reads_back_with_the_same_figures() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("city.osm");
    ok(&["map-export", "procedural:3", "--out", file.to_str().unwrap()]);
    let generated = ok(&["map-stats", "procedural:3", "--json"]);
    let read_back = ok(&["map-stats", file.to_str().unwrap(), "--json"]);
    for field in ["junctions_by_arms", "roundabouts", "buildings", "dead_ends", "nodes"] {
        assert_eq!(stat(&generated, field), stat(&read_back, field), "{field}");
    }
    let km = |json: &str| stat(json, "road_km").as_f64().unwrap();
    assert!((km(&generated) - km(&read_back)).abs() < 1e-3);
}

#[test]
fn a_city_spec_with_an_unknown_field_or_an_impossible_value_is_refused_naming_it_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = tmp.path().join("city.toml");
    let out = tmp.path().join("drives");
    for (text, field) in [
        ("seed = 1\nlane_count = 3\n", "lane_count"),
        ("seed = 1\nlane_width_m = [-3.0, 3.0]\n", "lane_width_m"),
        ("seed = 1\nroundabout_radius_m = [3.0, 12.0]\n", "roundabout_radius_m"),
    ] {
        std::fs::write(&spec, text).unwrap();
        let err =
            fails(&["simulate", "--map", spec.to_str().unwrap(), "--frames", "5", "--out", out.to_str().unwrap()]);
        assert!(err.contains(field) && err.contains("city.toml"), "{err}");
        assert!(!out.exists(), "nothing is written");
    }
    let err = fails(&["simulate", "--map", "procedural:2,block_m=-4", "--out", out.to_str().unwrap()]);
    assert!(err.contains("block_m"), "{err}");
    assert!(!out.exists());
    let err = fails(&["map-export", "procedural:2", "--out", tmp.path().join("city.txt").to_str().unwrap()]);
    assert!(err.contains(".osm"), "{err}");
}
