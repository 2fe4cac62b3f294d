//! `deepgoal simulate --only`: one drive of a plan, the same as in the whole set.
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
