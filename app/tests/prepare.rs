//! `deepgoal simulate` → `deepgoal align` → `deepgoal prepare`, run as a user runs them.

use std::path::Path;
use std::process::Command;

fn deepgoal(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_deepgoal")).args(args).output().expect("the deepgoal binary runs")
}

fn ok(args: &[&str]) -> String {
    let out = deepgoal(args);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "deepgoal {args:?} failed:\n{stderr}");
    stderr + &String::from_utf8_lossy(&out.stdout)
}

fn simulate(dir: &Path) {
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

#[test]
fn prepare_writes_a_deterministic_dataset_from_simulated_drives() {
    let tmp = tempfile::tempdir().unwrap();
    simulate(tmp.path());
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
