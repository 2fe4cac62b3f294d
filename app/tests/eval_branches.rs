//! `deepgoal eval-branches` on the embedded demo drive with the shipped weights: the network's
//! trials and the demonstration's own labels, one row per trial in the CSV; the branch the
//! drive took (found from the aligned route) agrees with where the drive's heading goes, and
//! the drive's own labels follow it.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

mod common;

use common::{demo_poses, heading_change, ok};

#[test]
fn the_demonstrations_branch_is_the_one_the_drive_took() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("trials.csv");
    let text = ok(&[
        "eval-branches",
        "--drive",
        "../assets/demo",
        "--map",
        "../assets/maps/helsinki.osm.pbf",
        "--roads",
        "--every",
        "8",
        "--weights",
        "../assets/weights/basic.safetensors",
        "--out",
        csv.to_str().unwrap(),
    ]);
    assert!(text.contains("the demonstration's own labels: branch-following"), "{text}");
    let poses = demo_poses();
    let rows: Vec<Vec<String>> = std::fs::read_to_string(&csv)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    let demonstrated: Vec<&Vec<String>> = rows.iter().filter(|r| r[0] == "demonstration").collect();
    let network = rows.len() - demonstrated.len();
    assert!(
        rows.iter().all(|r| r.len() == 9 && r[6].parse::<usize>().is_ok() && r[7] == "../assets/demo"),
        "a junction node and the drive per row"
    );
    // A route response per network trial (none for the demonstration's single prediction),
    // their mean printed under the network's lines beside the branch regions' own.
    assert!(demonstrated.iter().all(|r| r[8].is_empty()), "{demonstrated:?}");
    let responses: Vec<f64> =
        rows.iter().filter(|r| r[0] != "demonstration").map(|r| r[8].parse::<f64>().unwrap()).collect();
    assert!(responses.iter().all(|r| (0.0..=1.0).contains(r)), "{responses:?}");
    let mean = responses.iter().sum::<f64>() / responses.len() as f64;
    let line = text.lines().find(|l| l.trim_start().starts_with("route response")).unwrap();
    let figures: Vec<f64> =
        line.split(|c: char| !(c.is_ascii_digit() || c == '.')).filter_map(|w| w.parse::<f64>().ok()).collect();
    let (printed, possible) = (figures[0], figures[1]);
    assert!((printed - mean).abs() < 0.006, "{line}: the CSV's mean is {mean:.3}");
    // The shipped basic follows routes here, so what it predicts changes with the route shown.
    assert!(printed > 0.1 && possible > printed / 2.0, "{line}");
    // The tally printed under the network's line is the CSV's, per branch shown.
    let mut tally = Vec::new();
    for branch in ["left", "straight", "right"] {
        let shown: Vec<_> = rows.iter().filter(|r| r[0] != "demonstration" && r[3] == branch).collect();
        if !shown.is_empty() {
            tally.push(format!("{branch} {}/{}", shown.iter().filter(|r| r[5] == "true").count(), shown.len()));
        }
    }
    let printed = text.lines().skip_while(|l| !l.contains("(basic, dropout off)")).nth(1);
    assert_eq!(printed.map(str::trim), Some(format!("followed by branch shown: {}", tally.join(", ")).as_str()));
    assert!(demonstrated.len() >= 3, "{} demonstration rows", demonstrated.len());
    assert!(network >= 2 * demonstrated.len(), "a trial per branch per junction frame: {network}");
    // The branch regions are driven by the demonstrations' own driver: the drive's labels follow
    // the branch it took (a pursuit at the vehicle's lane offset scored 34.5 % here).
    let followed = demonstrated.iter().filter(|r| r[5] == "true").count();
    assert!(followed * 10 >= demonstrated.len() * 9, "{followed} of {} demonstration rows follow", demonstrated.len());
    let mut checked = 0;
    for row in &demonstrated {
        let (frame, branches, shown) = (row[1].parse::<usize>().unwrap(), &row[2], &row[3]);
        assert!(branches.split(';').any(|b| b == shown), "{row:?}");
        assert_eq!(row[4].split(';').count(), branches.split(';').count(), "a score per branch: {row:?}");
        // Over the 40 m after the frame the drive passes the junction (8–20 m ahead).
        let Some(turn) = heading_change(&poses, frame, 40.0) else { continue };
        let expected = if turn > 0.6 {
            "left"
        } else if turn < -0.6 {
            "right"
        } else if turn.abs() < 0.3 {
            "straight"
        } else {
            continue;
        };
        assert_eq!(shown, expected, "frame {frame}: the heading turns {turn:.2} rad");
        checked += 1;
    }
    assert!(checked >= 3, "only {checked} junction frames with a clear turn or none");
}

/// Several drives: each scored on its own, then all their trials together. The same drive twice
/// doubles every count and keeps every share.
#[test]
fn several_drives_are_scored_together() {
    let args = |drives: &[&str]| -> Vec<String> {
        let mut args: Vec<String> = vec!["eval-branches".into(), "--drive".into()];
        args.extend(drives.iter().map(|d| d.to_string()));
        for a in ["--map", "../assets/maps/helsinki.osm.pbf", "--roads", "--every", "16", "--weights"] {
            args.push(a.into());
        }
        args.push("../assets/weights/basic.safetensors".into());
        args
    };
    let run = |drives: &[&str]| ok(&args(drives).iter().map(String::as_str).collect::<Vec<_>>());
    let once = run(&["../assets/demo"]);
    let twice = run(&["../assets/demo", "../assets/demo"]);
    let network_line = |text: &str, nth: usize| -> String {
        text.lines().filter(|l| l.contains("(basic, dropout off)")).nth(nth).unwrap_or_default().to_string()
    };
    let single = network_line(&once, 0);
    // "…: branch-following S % over T trials at F junction frames (chance C %)"
    let numbers = |line: &str| -> Vec<f64> {
        line.split(|c: char| !(c.is_ascii_digit() || c == '.'))
            .filter_map(|w| w.trim_matches('.').parse::<f64>().ok())
            .collect()
    };
    let (a, b) = (numbers(&single), numbers(&network_line(&twice, 2)));
    assert!(twice.contains("all 2 drives:"), "{twice}");
    let response =
        |text: &str, nth: usize| text.lines().filter(|l| l.contains("route response")).nth(nth).map(str::to_owned);
    assert!(response(&once, 0).is_some(), "{once}");
    assert_eq!(response(&twice, 2), response(&once, 0), "the same drive twice keeps its route response");
    assert_eq!(network_line(&twice, 0), single, "each drive on its own as before");
    let n = a.len();
    assert!(n >= 4, "{single}");
    // The weights' path holds no digits, so the last four are share, trials, frames, chance.
    assert_eq!(
        (b[n - 4], b[n - 3], b[n - 2], b[n - 1]),
        (a[n - 4], 2.0 * a[n - 3], 2.0 * a[n - 2], a[n - 1]),
        "{twice}"
    );
}
