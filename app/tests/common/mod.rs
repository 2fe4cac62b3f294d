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

/// `deepgoal simulate` of two 40-frame drives on the built-in grid map (seed 5), less `--out`.
pub const TWO_DRIVES: [&str; 9] =
    ["simulate", "--map", "builtin:grid", "--drives", "2", "--frames", "40", "--seed", "5"];

/// Simulates [`TWO_DRIVES`] into `dir/drives`.
pub fn simulate_two_drives(dir: &Path) {
    let out = dir.join("drives");
    ok(&[&TWO_DRIVES[..], &["--out", out.to_str().unwrap()]].concat());
}

/// The demo drive's planar poses (x, y, yaw).
pub fn demo_poses() -> Vec<(f64, f64, f64)> {
    std::fs::read_to_string("../assets/demo/poses.csv")
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[1], v[2], v[4])
        })
        .collect()
}

/// Heading change of planar `poses` from frame `t` over the next `metres` of travel, radians;
/// `None` when they end first.
pub fn heading_change(poses: &[(f64, f64, f64)], t: usize, metres: f64) -> Option<f64> {
    let mut travelled = 0.0;
    let mut k = t;
    while k + 1 < poses.len() && travelled < metres {
        travelled += (poses[k + 1].0 - poses[k].0).hypot(poses[k + 1].1 - poses[k].1);
        k += 1;
    }
    let d = poses[k].2 - poses[t].2;
    (travelled >= metres).then(|| d.sin().atan2(d.cos()))
}
