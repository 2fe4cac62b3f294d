//! The process the fault tests kill (tests/tests/faults.rs): it rewrites files in a loop,
//! alternating two versions, until it is killed.
//!
//! `fault_writer labels DIR`: frame labels `DIR/labels/00000{0..3}.png` and their
//! `provenance.csv` rows through `core::label::write_label` (the GUI's save).
//! `fault_writer manifest FILE`: a dataset manifest through `core::fsio::write_atomic` (what
//! `deepgoal prepare` writes last).
//! `fault_writer checkpoint FILE`: a weight file through `Weights::write` (how the trainer
//! writes `checkpoint.safetensors` and `weights.safetensors`).
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

use std::path::Path;

use deepgoal_tests::faults::{FRAMES, checkpoint_version, label_version, manifest_version};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(mode), Some(target)) = (args.get(1), args.get(2)) else {
        eprintln!("usage: fault_writer labels DIR | manifest FILE | checkpoint FILE");
        std::process::exit(2);
    };
    let target = Path::new(target);
    // The test times its kill from this line, not from the spawn: a process start on a busy
    // machine can take longer than the whole kill window.
    println!("ready");
    let _ = std::io::Write::flush(&mut std::io::stdout());
    for round in 0u64.. {
        // Every frame flips version once per pass over the frames, starting with version 1:
        // the test starts from version 0 on disk, so the first write already changes a file.
        let version = 1 - ((round / FRAMES as u64) % 2) as u8;
        let result = match mode.as_str() {
            "labels" => {
                let frame = (round as usize) % FRAMES;
                let (map, provenance) = label_version(version);
                deepgoal_core::label::write_label(target, frame, &map, &provenance).map_err(|e| e.to_string())
            }
            "manifest" => deepgoal_core::fsio::write_atomic(target, manifest_version(version).as_bytes())
                .map_err(|e| e.to_string()),
            "checkpoint" => checkpoint_version(1 - (round % 2) as u8).write(target).map_err(|e| e.to_string()),
            other => Err(format!("unknown mode {other}")),
        };
        if let Err(e) = result {
            eprintln!("fault_writer: {e}");
            std::process::exit(1);
        }
    }
}
