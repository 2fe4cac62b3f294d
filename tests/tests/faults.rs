//! Faults: a process killed while it saves never leaves a half-written file. The
//! helper binary `fault_writer` rewrites label files (the GUI's save) or a dataset manifest
//! (`prepare`'s last write) in a loop, alternating two versions; each round here kills it with
//! SIGKILL after a random delay and checks every file on disk is one complete version or the
//! other; the same for weight files (how the trainer writes its checkpoints). Killing the
//! trainer itself and resuming is `app/tests/train.rs` (feature train).
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use deepgoal_core::dataset::parse_manifest;
use deepgoal_core::label::read_label_dir;
use deepgoal_tests::faults::{FRAMES, SIZE, checkpoint_version, label_version, manifest_version};
use rand::{Rng, SeedableRng};

fn writer(mode: &str, target: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_fault_writer"))
        .args([mode, target.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("the fault writer starts")
}

/// Kills `child` a random 0–`max_ms` ms after it says it is ready (SIGKILL: no chance to clean
/// up). Timed from its "ready" line, not from the spawn, so a slow start on a busy machine does
/// not leave every kill before the first write.
fn kill_after(mut child: Child, rng: &mut impl Rng, max_ms: u64) {
    let mut line = String::new();
    let stdout = child.stdout.take().expect("the writer's stdout is piped");
    BufReader::new(stdout).read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "ready", "the writer's first line");
    std::thread::sleep(Duration::from_micros(rng.random_range(0..max_ms * 1000)));
    if let Some(status) = child.try_wait().unwrap() {
        panic!("the writer stopped by itself: {status}");
    }
    child.kill().unwrap();
    child.wait().unwrap();
}

/// 200 rounds of: start the writer in `mode` on `target`, kill it after 0–`max_ms` ms, and ask
/// `version_on_disk` which whole version (0 or 1) the files hold (it panics on anything else).
/// Asserts both versions were seen: kills landed on both sides of the rewrites.
fn kill_rounds(
    mode: &str,
    target: &Path,
    seed: u64,
    max_ms: u64,
    mut version_on_disk: impl FnMut(usize) -> [usize; 2],
) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut seen = [0usize; 2];
    for round in 0..200 {
        kill_after(writer(mode, target), &mut rng, max_ms);
        let counts = version_on_disk(round);
        seen = [seen[0] + counts[0], seen[1] + counts[1]];
    }
    assert!(seen[1] > 0 && seen[0] > 0, "{mode}: versions seen {seen:?}");
}

/// Files in `dir` (recursively) that are neither `keep` nor a writer's temporary file.
fn strays(dir: &Path, keep: &[&str]) -> Vec<String> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if entry.path().is_dir() {
            out.extend(strays(&entry.path(), keep).into_iter().map(|n| format!("{name}/{n}")));
        } else if !keep.contains(&name.as_str()) && !name.starts_with('.') && !name.ends_with(".tmp") {
            out.push(name);
        }
    }
    out
}

#[test]
fn a_label_save_killed_at_any_point_leaves_each_label_old_or_new() {
    let dir = tempfile::tempdir().unwrap();
    let versions = [label_version(0), label_version(1)];
    // Start from version 0 of every frame, written completely.
    for frame in 0..FRAMES {
        deepgoal_core::label::write_label(dir.path(), frame, &versions[0].0, &versions[0].1).unwrap();
    }
    kill_rounds("labels", dir.path(), 9, 40, |round| {
        let labels = read_label_dir(dir.path(), SIZE).unwrap_or_else(|e| panic!("round {round}: {e}"));
        assert_eq!(labels.len(), FRAMES, "round {round}: every label file is there");
        let mut seen = [0; 2];
        for (frame, map) in &labels {
            let v = versions.iter().position(|(m, _)| m == map);
            seen[v.unwrap_or_else(|| panic!("round {round}: frame {frame} is neither version"))] += 1;
        }
        // The provenance table parses and names a version for each frame.
        let table = std::fs::read_to_string(dir.path().join("labels/provenance.csv")).unwrap();
        let rows: Vec<&str> = table.lines().skip(1).collect();
        assert_eq!(rows.len(), FRAMES, "round {round}: {table}");
        assert!(rows.iter().all(|r| r.contains("version 0") || r.contains("version 1")), "round {round}: {table}");
        let stray = strays(dir.path(), &["provenance.csv"]);
        assert!(stray.iter().all(|n| n.starts_with("labels/") && n.ends_with(".png")), "round {round}: {stray:?}");
        seen
    });
}

#[test]
fn a_manifest_write_killed_at_any_point_leaves_the_old_or_the_new_manifest() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = dir.path().join("manifest.csv");
    let versions = [manifest_version(0), manifest_version(1)];
    std::fs::write(&manifest, &versions[0]).unwrap();
    kill_rounds("manifest", &manifest, 10, 25, |round| {
        let text = std::fs::read_to_string(&manifest).unwrap();
        let v = versions.iter().position(|m| *m == text);
        let v = v.unwrap_or_else(|| panic!("round {round}: a manifest of {} bytes is neither version", text.len()));
        parse_manifest(&text, &manifest).unwrap();
        assert!(strays(dir.path(), &["manifest.csv"]).is_empty());
        if v == 0 { [1, 0] } else { [0, 1] }
    });
}

#[test]
fn a_checkpoint_write_killed_at_any_point_leaves_the_old_or_the_new_checkpoint() {
    use deepgoal_core::net::Weights;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("checkpoint.safetensors");
    let versions = [checkpoint_version(0), checkpoint_version(1)];
    // By content: safetensors writes the metadata map in no fixed order.
    let tensors = |w: &Weights| w.sorted().into_iter().cloned().collect::<Vec<_>>();
    let contents = [tensors(&versions[0]), tensors(&versions[1])];
    versions[0].write(&path).unwrap();
    kill_rounds("checkpoint", &path, 11, 400, |round| {
        let on_disk = Weights::read(&path).unwrap_or_else(|e| panic!("round {round}: {e}"));
        let v = contents.iter().position(|c| *c == tensors(&on_disk));
        assert!(strays(dir.path(), &["checkpoint.safetensors"]).is_empty());
        match v {
            Some(0) => [1, 0],
            Some(_) => [0, 1],
            None => panic!("round {round}: the checkpoint is neither version"),
        }
    });
}

#[test]
fn writing_into_a_read_only_folder_fails_naming_it_and_keeps_what_was_there() {
    use deepgoal_core::label::{LabelMap, read_label_dir, write_label};
    use deepgoal_core::net::{ModelKind, NetConfig, Weights};
    use deepgoal_tests::faults::ReadOnlyDir;

    let dir = tempfile::tempdir().unwrap();
    let (old, old_provenance) = label_version(0);
    write_label(dir.path(), 0, &old, &old_provenance).unwrap();
    let labels = dir.path().join("labels");
    let weights_dir = dir.path().join("run");
    std::fs::create_dir(&weights_dir).unwrap();
    let locked = (ReadOnlyDir::new(&labels), ReadOnlyDir::new(&weights_dir));

    // The GUI's label save.
    let (new, new_provenance) = label_version(1);
    let err = write_label(dir.path(), 0, &new, &new_provenance).unwrap_err().to_string();
    assert!(err.contains("labels") && err.contains("000000.png"), "{err}");
    let on_disk: LabelMap = read_label_dir(dir.path(), SIZE).unwrap().remove(&0).unwrap();
    assert_eq!(on_disk, old, "the old label is still there");
    // A trainer's weights.
    let path = weights_dir.join("weights.safetensors");
    let err = Weights::random(ModelKind::Basic, &NetConfig::demo(), 1).write(&path).unwrap_err().to_string();
    assert!(err.contains("weights.safetensors"), "{err}");
    // A simulated drive's folder.
    let sim_target = weights_dir.join("drive_00");
    let drive =
        deepgoal_core::drive::Drive::open(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/demo")).unwrap();
    let err = deepgoal_core::drive::DriveWriter::create(&sim_target, drive.meta()).unwrap_err().to_string();
    assert!(err.contains("drive_00") || err.contains("run"), "{err}");
    drop(locked);
    assert_eq!(std::fs::read_dir(&weights_dir).unwrap().count(), 0, "nothing half-written in the locked folder");
}
