//! The demo drive embedded in the binary (assets/demo), so the GUI opens with no files.

use deepgoal_core::drive::{Drive, DriveError};
use std::collections::BTreeMap;

include!(concat!(env!("OUT_DIR"), "/demo_files.rs"));

/// The embedded demo drive.
pub fn demo_drive() -> Result<Drive, DriveError> {
    let files: BTreeMap<String, Vec<u8>> =
        DEMO_FILES.iter().map(|(name, bytes)| (name.to_string(), bytes.to_vec())).collect();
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
