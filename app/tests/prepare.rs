//! `deepgoal simulate` → `deepgoal align` → `deepgoal prepare`, run as a user runs them.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

mod common;

use common::{deepgoal, fails, heading_change, ok, simulate_two_drives};
use deepgoal_core::dataset::{DatasetIndex, Split, layout};
use deepgoal_core::net::NetConfig;
use deepgoal_core::net::data::{Subset, TrainingSet};
use deepgoal_core::route::fake::Branch;
use std::path::Path;

#[test]
fn branch_samples_show_the_routes_the_drive_did_not_take_with_their_own_labels() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("ds");
    let args = ["prepare", "--drives", "../assets/demo", "--input-size", "64,128", "--out", out.to_str().unwrap()];
    let err = fails(&[&args[..], &["--branches"]].concat());
    assert!(err.contains("--branches") && err.contains("--map"), "{err}");
    assert!(!out.exists(), "nothing written");
    let log = ok(&[&args[..], &["--map", "../assets/maps/helsinki.osm.pbf", "--branches"]].concat());
    assert!(log.contains("branch samples"), "{log}");

    let poses: Vec<(f64, f64, f64)> = common::demo_poses();
    let config = NetConfig { input_height: 64, input_width: 128, ..NetConfig::demo() };
    let data = TrainingSet::load(&out, &config, Split::Train, Subset::default(), true).unwrap();
    let branch: Vec<_> = data.samples.iter().filter(|s| s.branch.is_some()).collect();
    assert!(branch.len() >= 10, "{} branch samples", branch.len());
    let mut clear_turns = 0;
    for s in &branch {
        let b = s.branch.unwrap();
        // Where the demonstration clearly turns one way, the branch samples go the others.
        if let Some(turn) = heading_change(&poses, s.frame, 40.0) {
            let taken = if turn > 0.6 {
                Some(Branch::Left)
            } else if turn < -0.6 {
                Some(Branch::Right)
            } else {
                None
            };
            if let Some(taken) = taken {
                assert_ne!(b, taken, "frame {}: the drive itself turned {b}", s.frame);
                clear_turns += 1;
            }
        }
        for &f in &s.frames {
            let (route, label) = layout::sample_frame(s, f);
            assert!(out.join(&route).exists() && out.join(&label).exists(), "{route}, {label}");
        }
        let frame = data.frame(s, s.frame);
        assert!(frame.command.is_none(), "no demonstrated command on a route not driven");
        // The same camera frame as the drive's own sample of that frame, another route and label.
        if let Some(own) = data.samples.iter().find(|o| o.branch.is_none() && o.frame == s.frame) {
            let own = data.frame(own, s.frame);
            assert_eq!(frame.camera, own.camera);
            assert_ne!(frame.route, own.route, "frame {}: the {b} route image", s.frame);
            let differ = frame.target.iter().zip(&own.target).filter(|(a, b)| a != b).count();
            assert!(differ > frame.target.len() / 100, "frame {}: the {b} label differs in {differ} pixels", s.frame);
        }
    }
    assert!(clear_turns >= 3, "{clear_turns} branch samples at clear turns");
}

#[test]
fn prepare_writes_a_deterministic_dataset_from_simulated_drives() {
    let tmp = tempfile::tempdir().unwrap();
    simulate_two_drives(tmp.path());
    let drives = tmp.path().join("drives");
    let prepare = |name: &str, extra: &[&str]| {
        let out = tmp.path().join(name);
        let mut args = vec!["prepare", "--drives", drives.to_str().unwrap(), "--map", "builtin:grid"];
        args.extend_from_slice(&["--out", out.to_str().unwrap(), "--test-drives", "drive_01", "--seed", "3"]);
        args.extend_from_slice(extra);
        let log = ok(&args);
        (out, log)
    };
    let (a, log) = prepare("a", &["--offset-level", "moderate", "--preview", "2", "--input-size", "64,128"]);
    assert!(log.contains("drive_00") && log.contains("DTW distance"), "{log}");
    let manifest = std::fs::read_to_string(a.join("manifest.csv")).unwrap();
    let rows: Vec<&str> = manifest.lines().skip(1).collect();
    assert!(!rows.is_empty(), "samples were made");
    assert!(
        rows.iter().any(|r| r.starts_with("train,0,")) && rows.iter().any(|r| r.starts_with("test,1,")),
        "split by drive"
    );
    // Every frame a sequence uses has a route image of the input size and a label.
    for row in &rows {
        let cols: Vec<&str> = row.split(',').collect();
        for f in cols[3].split(';') {
            let f: usize = f.parse().unwrap();
            let route = a.join(format!("drive_{:03}/route/{f:06}.png", cols[1].parse::<usize>().unwrap()));
            let label = a.join(format!("drive_{:03}/labels/{f:06}.png", cols[1].parse::<usize>().unwrap()));
            assert!(label.exists(), "{} exists", label.display());
            assert_eq!(image::image_dimensions(&route).unwrap(), (128, 64), "{}", route.display());
        }
    }
    assert_eq!(std::fs::read_dir(a.join("preview")).unwrap().count(), 2);
    let toml = std::fs::read_to_string(a.join("dataset.toml")).unwrap();
    assert!(toml.contains("offset_level = \"moderate\""), "{toml}");
    // Offsets are in the moderate range.
    let offsets = std::fs::read_to_string(a.join("offsets.csv")).unwrap();
    for line in offsets.lines().skip(1) {
        let c: Vec<f64> = line.split(',').skip(2).map(|v| v.parse().unwrap()).collect();
        let r = c[0].hypot(c[1]);
        assert!((1.0..=2.5).contains(&r), "offset {r} m outside 1–2.5 m");
    }

    // Same inputs and seed: the same bytes.
    let (b, _) = prepare("b", &["--offset-level", "moderate", "--input-size", "64,128"]);
    assert_eq!(manifest, std::fs::read_to_string(b.join("manifest.csv")).unwrap());
    assert_eq!(offsets, std::fs::read_to_string(b.join("offsets.csv")).unwrap());
    let first = rows[0].split(',').nth(2).unwrap().parse::<usize>().unwrap();
    let key = format!("drive_000/labels/{first:06}.png");
    assert_eq!(std::fs::read(a.join(&key)).unwrap(), std::fs::read(b.join(&key)).unwrap());
}

#[test]
fn prepare_refuses_an_existing_output_and_a_folder_without_drives() {
    let tmp = tempfile::tempdir().unwrap();
    let existing = tmp.path().join("exists");
    std::fs::create_dir(&existing).unwrap();
    std::fs::write(existing.join("keep.txt"), b"precious").unwrap();
    let out = deepgoal(&["prepare", "--drives", tmp.path().to_str().unwrap(), "--out", existing.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("already exists"));
    assert_eq!(std::fs::read(existing.join("keep.txt")).unwrap(), b"precious", "nothing was touched");

    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let target = tmp.path().join("ds");
    let out = deepgoal(&["prepare", "--drives", empty.to_str().unwrap(), "--out", target.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains(empty.to_str().unwrap()) && stderr.contains("no drive folders"),
        "{stderr}"
    );
    assert!(!target.exists(), "no half dataset left behind");
    let leftovers: Vec<_> =
        std::fs::read_dir(tmp.path()).unwrap().filter_map(Result::ok).map(|e| e.file_name()).collect();
    assert!(leftovers.iter().all(|n| !n.to_string_lossy().contains("partial")), "{leftovers:?}");
}

#[test]
fn prepare_uses_a_corrected_label_instead_of_generating_one() {
    use deepgoal_core::drive::Drive;
    use deepgoal_core::label::{Class, LabelMap, Provenance, Source, write_label};
    let tmp = tempfile::tempdir().unwrap();
    simulate_two_drives(tmp.path());
    let drive_dir = tmp.path().join("drives/drive_00");
    let used_frames = |out: &Path| -> Vec<usize> {
        let manifest = std::fs::read_to_string(out.join("manifest.csv")).unwrap();
        let mut used: Vec<usize> = manifest
            .lines()
            .skip(1)
            .flat_map(|r| r.split(',').nth(3).unwrap().split(';').map(|f| f.parse().unwrap()).collect::<Vec<usize>>())
            .collect();
        used.sort_unstable();
        used.dedup();
        used
    };
    let before = tmp.path().join("before");
    ok(&["prepare", "--drives", drive_dir.to_str().unwrap(), "--out", before.to_str().unwrap()]);
    let used = used_frames(&before);
    assert!(used.len() >= 2, "{used:?}");
    let (corrected_frame, generated_frame) = (used[0], used[1]);

    let drive = Drive::open(&drive_dir).unwrap();
    let (w, h) = (drive.camera().width(), drive.camera().height());
    // An annotator marked a whole frame obstacle (unmistakable in the output) ...
    let all_obstacle = LabelMap::filled(w, h, Class::Obstacle);
    let person =
        Provenance { source: Source::Corrected, editor: "annotator".into(), time: "2026-12-13T12:00:00Z".into() };
    write_label(&drive_dir, corrected_frame, &all_obstacle, &person).unwrap();
    // ... while a stale generated label is regenerated, not taken.
    let machine = Provenance { source: Source::Generated, editor: "old tool".into(), time: String::new() };
    write_label(&drive_dir, generated_frame, &all_obstacle, &machine).unwrap();

    let after = tmp.path().join("after");
    ok(&["prepare", "--drives", drive_dir.to_str().unwrap(), "--out", after.to_str().unwrap()]);
    assert_eq!(used_frames(&after), used, "the same samples");
    for (frame, expect_corrected) in [(corrected_frame, true), (generated_frame, false)] {
        let ids = image::open(after.join(format!("drive_000/labels/{frame:06}.png"))).unwrap().to_luma8();
        let obstacle_everywhere = ids.pixels().all(|p| p.0[0] == Class::Obstacle.id());
        assert_eq!(obstacle_everywhere, expect_corrected, "frame {frame}");
        let generated = std::fs::read(before.join(format!("drive_000/labels/{frame:06}.png"))).unwrap();
        let now = std::fs::read(after.join(format!("drive_000/labels/{frame:06}.png"))).unwrap();
        assert_eq!(generated == now, !expect_corrected, "frame {frame}");
    }
    let toml = std::fs::read_to_string(after.join("dataset.toml")).unwrap();
    assert!(toml.contains("corrected_labels = 1"), "{toml}");
}

#[test]
fn a_dataset_prepared_from_relative_paths_loads_from_any_folder() {
    let tmp = tempfile::tempdir().unwrap();
    simulate_two_drives(tmp.path());
    // As a user types it: drives and output relative to the folder prepare runs in.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_deepgoal"))
        .current_dir(tmp.path())
        .args(["prepare", "--drives", "drives", "--input-size", "64,128", "--out", "ds"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(tmp.path().join("ds/dataset.toml")).unwrap();
    let index: DatasetIndex = toml::from_str(&text).unwrap();
    assert_eq!(index.drives.len(), 2, "{text}");
    for d in &index.drives {
        let path = Path::new(&d.path);
        assert!(path.is_absolute() && path.join("drive.toml").exists(), "{}", d.path);
    }
    // The test runs in the crate's folder, not in tmp: the drives are still found.
    let config = NetConfig { input_height: 64, input_width: 128, ..NetConfig::demo() };
    let data = TrainingSet::load(&tmp.path().join("ds"), &config, Split::Train, Subset::limit(Some(4)), false).unwrap();
    assert_eq!(data.samples.len(), 4);
}
