//! Embeds the demo drive folder (assets/demo) and the shipped weights (assets/weights) into the
//! binary as tables of files.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a build script reports a failure by panicking with its message"
)]

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

fn collect(dir: &Path, root: &Path, out: &mut Vec<(String, PathBuf)>) {
    let Ok(entries) = fs::read_dir(dir) else { return };
    let mut entries: Vec<_> = entries.filter_map(Result::ok).map(|e| e.path()).collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            collect(&path, root, out);
        } else if let Ok(rel) = path.strip_prefix(root) {
            let name = rel.to_string_lossy().replace('\\', "/");
            if !name.starts_with('.') && name != "README.md" {
                out.push((name, path.clone()));
            }
        }
    }
}

fn main() {
    // With `train`, an rpath to the libtorch torch-sys linked (scripts/install-libtorch.sh says why).
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    if std::env::var_os("CARGO_FEATURE_TRAIN").is_some()
        && let Some(libtorch) = std::env::var_os("LIBTORCH")
    {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", Path::new(&libtorch).join("lib").display());
    }
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let out_dir = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    let assets = manifest.join("../assets");
    embed(&assets.join("demo"), "DEMO_FILES", "every file of the demo drive", &out_dir.join("demo_files.rs"));
    // The shipped weights (assets/weights/*.safetensors; the folder may not exist yet).
    embed(&assets.join("weights"), "WEIGHT_FILES", "every shipped weight file", &out_dir.join("weight_files.rs"));
}

/// Writes a table `name: &[(relative path, bytes)]` of the files under `dir`.
fn embed(dir: &Path, name: &str, what: &str, out: &Path) {
    println!("cargo:rerun-if-changed={}", dir.display());
    let mut files = Vec::new();
    collect(dir, dir, &mut files);
    let mut f = fs::File::create(out).expect("OUT_DIR is writable");
    writeln!(f, "/// (relative path, content) of {what}.").unwrap();
    writeln!(f, "pub static {name}: &[(&str, &[u8])] = &[").unwrap();
    for (rel, path) in &files {
        println!("cargo:rerun-if-changed={}", path.display());
        writeln!(f, "    ({rel:?}, include_bytes!({:?})),", path.display().to_string()).unwrap();
    }
    writeln!(f, "];").unwrap();
}
