//! What the binary embeds so the GUI opens with no files: the demo drive (assets/demo), the
//! Helsinki map it was made on (its route images show the roads, as in training) and the
//! shipped weights (assets/weights). Not in the web build: it fetches a clip of the drive, the
//! map and the weights from the page's origin instead (`crate::web`).

use deepgoal_core::drive::{Drive, DriveError};
use deepgoal_core::map::{MapError, MapOptions, RoadMap, read_osm_pbf};
use deepgoal_core::net::{NetError, Weights};
use std::collections::BTreeMap;
use std::path::Path;

include!(concat!(env!("OUT_DIR"), "/demo_files.rs"));
include!(concat!(env!("OUT_DIR"), "/weight_files.rs"));

/// The map extract the demo drive was simulated on.
static HELSINKI_PBF: &[u8] = include_bytes!("../../assets/maps/helsinki.osm.pbf");

/// The road map of the demo drive.
pub fn demo_map() -> Result<RoadMap, MapError> {
    read_osm_pbf(HELSINKI_PBF, Path::new("embedded assets/maps/helsinki.osm.pbf"), &MapOptions::default())
}

/// The shipped weights of `kind` (`basic`, `lstm`, …), when the binary embeds them.
pub fn shipped_weights(kind: &str) -> Option<Result<Weights, NetError>> {
    let file = format!("{kind}.safetensors");
    WEIGHT_FILES
        .iter()
        .find(|(name, _)| *name == file)
        .map(|(name, bytes)| Weights::from_bytes(bytes, &format!("embedded assets/weights/{name}")))
}

/// The embedded demo drive.
#[cfg(test)]
pub fn demo_drive() -> Result<Drive, DriveError> {
    demo_drive_with_labels(None)
}

/// The embedded demo drive with its files changed by `edit` first (a corrupt frame, say).
#[cfg(test)]
pub fn demo_drive_edited(edit: impl FnOnce(&mut BTreeMap<String, Vec<u8>>)) -> Result<Drive, DriveError> {
    let mut files: BTreeMap<String, Vec<u8>> =
        DEMO_FILES.iter().map(|(name, bytes)| (name.to_string(), bytes.to_vec())).collect();
    edit(&mut files);
    Drive::from_memory("edited demo drive", files)
}

/// The embedded demo drive with the label files saved in `label_dir` (`labels/*.png` and
/// `labels/provenance.csv`, as the GUI writes them) laid over it; a missing folder adds none.
pub fn demo_drive_with_labels(label_dir: Option<&Path>) -> Result<Drive, DriveError> {
    let mut files: BTreeMap<String, Vec<u8>> =
        DEMO_FILES.iter().map(|(name, bytes)| (name.to_string(), bytes.to_vec())).collect();
    if let Some(entries) = label_dir.and_then(|d| std::fs::read_dir(d.join("labels")).ok()) {
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let saved = name.ends_with(".png") || name == "provenance.csv";
            if saved && let Ok(bytes) = std::fs::read(entry.path()) {
                files.insert(format!("labels/{name}"), bytes);
            }
        }
    }
    Drive::from_memory("embedded demo drive", files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_demo_drive_opens_and_decodes() {
        let drive = demo_drive().expect("the embedded demo drive is valid");
        assert!(drive.len() >= 250, "{} frames", drive.len());
        let last = drive.len() - 1;
        for i in [0, last] {
            let image = drive.frame_image(i).unwrap();
            assert_eq!((image.width(), image.height()), (drive.camera().width(), drive.camera().height()));
        }
        assert!(drive.laser_scan(last).unwrap().is_some(), "the demo drive has laser scans");
    }
}
