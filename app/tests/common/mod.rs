//! Running the `deepgoal` binary as a user does, shared by the end-to-end tests.
#![allow(dead_code, reason = "each test crate uses its own part of the helpers")]

use std::path::Path;
use std::process::{Command, Output};

/// Runs `deepgoal args`.
pub fn deepgoal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_deepgoal")).args(args).output().expect("the deepgoal binary runs")
}

/// Runs `deepgoal args`, which must succeed; its stderr then stdout.
pub fn ok(args: &[&str]) -> String {
    let out = deepgoal(args);
    let text = String::from_utf8_lossy(&out.stderr).to_string() + &String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "deepgoal {args:?} failed:\n{text}");
    text
}

/// Runs `deepgoal args`, which must fail; its stderr.
pub fn fails(args: &[&str]) -> String {
    let out = deepgoal(args);
    assert!(!out.status.success(), "deepgoal {args:?} should fail");
    String::from_utf8_lossy(&out.stderr).to_string()
}

/// Simulates two 40-frame drives on the built-in grid map (seed 5) into `dir/drives`.
pub fn simulate_two_drives(dir: &Path) {
    let out = dir.join("drives");
    ok(&[
        "simulate",
        "--map",
        "builtin:grid",
        "--drives",
        "2",
        "--frames",
        "40",
        "--seed",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]);
}
