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
