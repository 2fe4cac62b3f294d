//! `deepgoal align` on the demo drive and on bad input, run as a user runs it.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

mod common;

use common::deepgoal;
use std::path::Path;

fn demo() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/demo").display().to_string()
}

#[test]
fn align_writes_a_monotone_path_and_compares_gps_with_poses() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("path.csv");
    let run = deepgoal(&["align", "--drive", &demo(), "--source", "gps", "--out", out.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&run.stdout).to_string() + &String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stdout}");
    assert!(stdout.contains("normalised DTW distance") && stdout.contains("GPS vs poses"), "{stdout}");
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("pose_index,route_index,distance_m"));
    let rows: Vec<(usize, usize, f64)> = lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (c[0].parse().unwrap(), c[1].parse().unwrap(), c[2].parse().unwrap())
        })
        .collect();
    assert_eq!((rows[0].0, rows[0].1), (0, 0), "the path starts at the first pose and route point");
    for w in rows.windows(2) {
        let (di, dj) = (w[1].0 - w[0].0, w[1].1 - w[0].1);
        assert!(matches!((di, dj), (1, 0) | (0, 1) | (1, 1)), "step {di},{dj}");
    }
    // GPS noise is a few metres, never tens.
    assert!(rows.iter().all(|r| r.2 < 15.0), "max step distance {}", rows.iter().map(|r| r.2).fold(0.0, f64::max));
}

#[test]
fn align_on_a_folder_that_is_no_drive_names_it_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("notes.txt"), b"not a drive").unwrap();
    let out = tmp.path().join("path.csv");
    let run = deepgoal(&["align", "--drive", tmp.path().to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(stderr.contains(tmp.path().to_str().unwrap()) && stderr.contains("not a drive"), "{stderr}");
    assert!(!out.exists());
}
