//! The two versions of each file the fault writer (`src/bin/fault_writer.rs`) alternates
//! between, so a test can tell a complete old or new file from anything else.

use deepgoal_core::dataset::{FrameClass, Sample, Split, manifest_csv};
use deepgoal_core::label::{Class, LabelMap, Provenance, Source};

/// Frames whose labels the writer rewrites.
pub const FRAMES: usize = 4;
/// Label size: the demo camera's, so a write takes as long as the GUI's.
pub const SIZE: (u32, u32) = (648, 314);

/// Version `v` (0 or 1) of a label and its provenance.
pub fn label_version(v: u8) -> (LabelMap, Provenance) {
    let mut map = LabelMap::filled(SIZE.0, SIZE.1, Class::Free);
    // Version 0 marks the left half as intention, version 1 the right half, over a noisy
    // obstacle pattern so the PNG is not trivially small.
    for y in 0..SIZE.1 {
        for x in 0..SIZE.0 {
            let half = if v == 0 { x < SIZE.0 / 2 } else { x >= SIZE.0 / 2 };
            let noise = (x.wrapping_mul(7919) ^ y.wrapping_mul(104_729)).is_multiple_of(5);
            let class = if half && y > SIZE.1 / 2 {
                Class::Intention
            } else if noise {
                Class::Obstacle
            } else {
                Class::Free
            };
            map.set(x, y, class);
        }
    }
    let provenance = Provenance { source: Source::Corrected, editor: format!("version {v}"), time: format!("t{v}") };
    (map, provenance)
}

/// Version `v` (0 or 1) of a weight file: random demo-config basic weights (10 MB, the size of
/// a shipped file), seeded by the version.
pub fn checkpoint_version(v: u8) -> deepgoal_core::net::Weights {
    use deepgoal_core::net::{ModelKind, NetConfig, Weights};
    Weights::random(ModelKind::Basic, &NetConfig::demo(), u64::from(v))
}

/// Version `v` (0 or 1) of a dataset manifest.
pub fn manifest_version(v: u8) -> String {
    let samples: Vec<Sample> = (0..2000)
        .map(|i| Sample {
            split: if i % 5 == 0 { Split::Test } else { Split::Train },
            drive: (i + usize::from(v)) % 21,
            frame: i + 3,
            frames: vec![i, i + 1, i + 2, i + 3],
            class: if (i + usize::from(v)) % 3 == 0 { FrameClass::Turning } else { FrameClass::Straight },
            branch: None,
        })
        .collect();
    manifest_csv(&samples)
}

/// A folder no one may write into, not even root (who ignores permission bits: `chattr +i`
/// then); writable again when dropped.
pub struct ReadOnlyDir {
    path: std::path::PathBuf,
    immutable: bool,
}

impl ReadOnlyDir {
    /// Makes `path` (an existing folder) read-only; panics where that cannot be done.
    pub fn new(path: &std::path::Path) -> Self {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o555)).unwrap();
        let probe = path.join(".write-probe");
        let mut immutable = false;
        if std::fs::write(&probe, b"x").is_ok() {
            // Root: permission bits do not stop it.
            std::fs::remove_file(&probe).unwrap();
            let status = std::process::Command::new("chattr").arg("+i").arg(path).status();
            assert!(
                status.is_ok_and(|s| s.success()),
                "chattr +i {} failed: cannot make a read-only folder",
                path.display()
            );
            immutable = true;
            assert!(std::fs::write(&probe, b"x").is_err(), "{} is still writable", path.display());
        }
        Self { path: path.to_path_buf(), immutable }
    }
}

impl Drop for ReadOnlyDir {
    fn drop(&mut self) {
        use std::os::unix::fs::PermissionsExt;
        if self.immutable {
            let _ = std::process::Command::new("chattr").arg("-i").arg(&self.path).status();
        }
        let _ = std::fs::set_permissions(&self.path, std::fs::Permissions::from_mode(0o755));
    }
}
