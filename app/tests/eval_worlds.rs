//! `deepgoal eval-worlds` on a tiny split: drives simulated once and reused, a row per world,
//! generator and dropout setting, and bad splits refused.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

mod common;

use common::{fails, ok};

const SPLIT: &str = "[eval]\nscenario = \"random\"\ndrives = 1\nframes = 30\nseed = 2\n\
[[world]]\nname = \"city-a\"\nmap = \"procedural:21,size_m=500\"\nrole = \"train\"\n\
[[world]]\nname = \"city-b\"\nmap = \"procedural:22,size_m=500\"\nrole = \"held-out\"\n";

#[test]
fn each_held_out_world_gets_its_rows_and_its_drives_are_reused() {
    let tmp = tempfile::tempdir().unwrap();
    let split = tmp.path().join("worlds.toml");
    std::fs::write(&split, SPLIT).unwrap();
    let out = tmp.path().join("out");
    let args = ["eval-worlds", "--split", split.to_str().unwrap(), "--out", out.to_str().unwrap(), "--held-out"];
    let args = [&args[..], &["--models", "lstm", "--every", "10"]].concat();
    ok(&args);
    let drive = out.join("drives/city-b/drive_00/drive.toml");
    let written = std::fs::metadata(&drive).unwrap().modified().unwrap();
    assert!(!out.join("drives/city-a").exists(), "only held-out worlds with --held-out");
    let md = std::fs::read_to_string(out.join("worlds.md")).unwrap();
    let (table, shapes) = md.split_once("## Branch-following by junction shape").expect("a table by junction shape");
    let rows: Vec<&str> = table.lines().filter(|l| l.starts_with("| city-b |")).collect();
    assert_eq!(rows.len(), 3, "the ceiling, lstm with dropout off and on:\n{md}");
    assert!(rows.iter().all(|r| r.contains("held out")), "{md}");
    // The last column: each row's route response ("–" here: this small world has no junction
    // frame to try branches at).
    assert!(table.contains("| route response |"), "{md}");
    assert!(rows.iter().all(|r| r.ends_with("| – |")), "{md}");
    let rows: Vec<&str> = shapes.lines().filter(|l| l.starts_with("| city-b |")).collect();
    assert_eq!(rows.len(), 3, "the same rows by junction shape:\n{md}");
    assert!(shapes.lines().any(|l| l.starts_with("| world | | model | dropout |")), "{md}");
    let csv = std::fs::read_to_string(out.join("worlds.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4, "{csv}");
    ok(&args);
    assert_eq!(std::fs::metadata(&drive).unwrap().modified().unwrap(), written, "the drives are reused");
}

#[test]
fn an_unknown_world_or_a_bad_split_is_refused_saying_which() {
    let tmp = tempfile::tempdir().unwrap();
    let split = tmp.path().join("worlds.toml");
    std::fs::write(&split, SPLIT).unwrap();
    let out = tmp.path().join("out");
    let err = fails(&[
        "eval-worlds",
        "--split",
        split.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--world",
        "city-z",
    ]);
    assert!(err.contains("city-z") && err.contains("city-a, city-b"), "{err}");
    std::fs::write(&split, SPLIT.replace("role = \"held-out\"", "role = \"unseen\"")).unwrap();
    let err = fails(&["eval-worlds", "--split", split.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(err.contains("worlds.toml") && err.contains("unseen"), "{err}");
    assert!(!out.exists(), "nothing is written");
}
