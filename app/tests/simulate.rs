//! `deepgoal simulate --only`: one drive of a plan, the same as in the whole set;
//! `--region`, `--exclude-region`: routes kept to a part of the map.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{TWO_DRIVES, fails, ok, simulate_two_drives};

/// Every file under `dir`, by its path relative to `dir`, with its bytes.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(folder) = stack.pop() {
        for entry in std::fs::read_dir(&folder).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let name = path.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                out.insert(name, std::fs::read(&path).unwrap());
            }
        }
    }
    out
}

#[test]
fn only_simulates_the_named_drive_byte_for_byte_as_in_the_whole_set() {
    let tmp = tempfile::tempdir().unwrap();
    simulate_two_drives(tmp.path());
    let alone = tmp.path().join("alone");
    ok(&[&TWO_DRIVES[..], &["--only", "drive_01", "--out", alone.to_str().unwrap()]].concat());

    let names: Vec<String> =
        std::fs::read_dir(&alone).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(names, ["drive_01"], "only the named drive is written");
    let whole = files(&tmp.path().join("drives/drive_01"));
    let single = files(&alone.join("drive_01"));
    assert!(whole.len() > 3, "a drive has its frames and metadata: {:?}", whole.keys());
    assert_eq!(whole.keys().collect::<Vec<_>>(), single.keys().collect::<Vec<_>>());
    for (name, bytes) in &whole {
        assert!(single[name] == *bytes, "{name} differs between the whole set and --only");
    }
}

#[test]
fn only_with_a_name_not_in_the_plan_is_refused_naming_it_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("drives");
    let err = fails(&[&TWO_DRIVES[..], &["--only", "drive_07", "--out", out.to_str().unwrap()]].concat());
    assert!(err.contains("--only drive_07"), "{err}");
    assert!(err.contains("drive_00, drive_01"), "the error lists the plan's drives: {err}");
    assert!(!out.exists(), "nothing is written");
}

/// `deepgoal simulate` of one short drive on the built-in grid (x −180…180 m, y −135…135 m)
/// with `extra` flags into `out`, which must succeed; the route points of its drive.
fn route_of_one_drive(out: &Path, extra: &[&str]) -> Vec<(f64, f64)> {
    let args = ["simulate", "--map", "builtin:grid", "--frames", "4", "--seed", "5", "--out", out.to_str().unwrap()];
    let log = ok(&[&args[..], extra].concat());
    assert!(log.contains("routes on "), "the restriction is reported: {log}");
    std::fs::read_to_string(out.join("drive_00/route.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|line| {
            let (x, y) = line.split_once(',').unwrap();
            (x.parse().unwrap(), y.parse().unwrap())
        })
        .collect()
}

#[test]
fn a_region_keeps_every_route_point_inside_it() {
    let tmp = tempfile::tempdir().unwrap();
    let route = route_of_one_drive(&tmp.path().join("west"), &["--region", "bbox-m:-200,-200,100,200"]);
    assert!(route.len() > 5, "{route:?}");
    assert!(route.iter().all(|&(x, _)| x <= 100.0), "a route point east of x = 100 m: {route:?}");
}

#[test]
fn an_excluded_region_holds_no_route_point() {
    let tmp = tempfile::tempdir().unwrap();
    let route = route_of_one_drive(&tmp.path().join("rest"), &["--exclude-region", "bbox-m:-20,-60,20,60"]);
    assert!(route.len() > 5, "{route:?}");
    let inside = |&(x, y): &(f64, f64)| (-20.0..=20.0).contains(&x) && (-60.0..=60.0).contains(&y);
    assert!(!route.iter().any(inside), "a route point in the excluded box: {route:?}");
}

#[test]
fn a_region_beside_the_map_is_refused_and_nothing_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("drives");
    let err =
        fails(&[&TWO_DRIVES[..], &["--region", "bbox-m:1000,1000,2000,2000", "--out", out.to_str().unwrap()]].concat());
    assert!(err.contains("bbox-m:1000,1000,2000,2000 lies outside the map's bounds"), "{err}");
    assert!(!out.exists(), "nothing is written");
}

#[test]
fn a_malformed_region_is_refused_saying_what_is_wrong_and_nothing_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("drives");
    for (flag, spec, expected) in [
        ("--region", "bbox:24.9,60.1,24.95", "expected four numbers MINLON,MINLAT,MAXLON,MAXLAT, found 3"),
        ("--exclude-region", "bbox-m:0,a,1,1", "MINY \"a\" is not a number"),
        ("--region", "no/such/district.geojson", "no/such/district.geojson"),
    ] {
        let err = fails(&[&TWO_DRIVES[..], &[flag, spec, "--out", out.to_str().unwrap()]].concat());
        assert!(err.contains(flag) && err.contains(expected), "{flag} {spec}: {err}");
        assert!(!out.exists(), "nothing is written");
    }
}
