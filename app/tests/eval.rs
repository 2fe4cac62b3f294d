//! `deepgoal eval` end to end on the embedded demo drive with the shipped weights, a few
//! frames only: the report and its figures are written, the tables hold numbers, bad inputs
//! are refused by name and leave no report behind.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

mod common;

use common::{fails, ok};

#[test]
fn the_report_has_every_table_and_figure() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report with spaces");
    ok(&["eval", "--every", "20", "--models", "basic,pix2pix,e2e", "--out", out.to_str().unwrap()]);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for heading in [
        "## Table I",
        "## Table II",
        "## Motion accuracy",
        "## Error-rate density",
        "## Time delay",
        "## Multi-modality at junctions",
        "## Sample panels",
    ] {
        assert!(report.contains(heading), "{heading} missing:\n{report}");
    }
    // Table I: a numeric IoU for cgan_basic with dropout on and off.
    for dropout in ["on", "off"] {
        let row = report.lines().find(|l| l.starts_with(&format!("| cgan_basic | {dropout} |"))).expect("a basic row");
        let iou: f64 = row.split('|').nth(3).unwrap().trim().parse().unwrap();
        assert!((0.0..=100.0).contains(&iou) && iou > 20.0, "{row}");
    }
    // The junction table's tally by branch shown adds up to its trials.
    let row = report
        .lines()
        .find(|l| l.starts_with("| cgan_basic |") && l.contains("straight "))
        .expect("a basic row in the junction table");
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    let trials: usize = cells[4].parse().unwrap();
    let tallied: usize =
        cells[6].split(", ").map(|part| part.rsplit('/').next().unwrap().parse::<usize>().unwrap()).sum();
    assert_eq!(tallied, trials, "{row}");
    // The accuracy table has a row per resolution, end-to-end included.
    let rows = report.lines().filter(|l| l.starts_with("| 3 |") || l.starts_with("| 23 |")).count();
    assert_eq!(rows, 2, "{report}");
    for figure in ["accuracy.png", "accuracy.svg", "time_delay.png", "error_density.png"] {
        let path = out.join(figure);
        assert!(path.is_file(), "{figure}");
        if figure.ends_with(".png") {
            let image = image::open(&path).unwrap().to_rgb8();
            let dark = image.pixels().filter(|p| p.0.iter().all(|&c| c < 100)).count();
            assert!(dark > 500, "{figure} has axes and text drawn: {dark} dark pixels");
        }
    }
    let samples = std::fs::read_dir(&out)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().starts_with("sample_"))
        .count();
    assert!(samples >= 2, "{samples} sample panels");
}

#[test]
fn unknown_models_and_bad_weight_files_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    let error = fails(&["eval", "--models", "basic,nonsense", "--out", out.to_str().unwrap()]);
    assert!(error.contains("nonsense"), "{error}");
    let bad = dir.path().join("broken.safetensors");
    std::fs::write(&bad, [0u8; 7]).unwrap();
    let error = fails(&["eval", "--weights", bad.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(error.contains("broken.safetensors"), "{error}");
    assert!(!out.exists(), "nothing written for a refused run");
}
