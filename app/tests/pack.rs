//! `deepgoal zip-drive` and `deepgoal convert-weights` (what the web build downloads) as a user
//! runs them, with their bad inputs.
#![allow(clippy::unwrap_used, clippy::expect_used, reason = "test code: a failed unwrap is a failed test")]

mod common;

use common::{fails, ok};
use deepgoal_core::drive::Drive;
use deepgoal_core::net::Weights;

const DEMO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/demo");
const BASIC: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/weights/basic.safetensors");

#[test]
fn a_clip_of_the_demo_drive_zips_and_opens_as_a_drive() {
    let dir = tempfile::tempdir().unwrap();
    let zip = dir.path().join("clip with spaces.zip");
    ok(&["zip-drive", "--drive", DEMO, "--frames", "10..13", "--out", zip.to_str().unwrap()]);
    let clip = Drive::from_zip("clip", &std::fs::read(&zip).unwrap()).unwrap();
    let demo = Drive::open(std::path::Path::new(DEMO)).unwrap();
    assert_eq!(clip.len(), 3);
    assert_eq!(clip.poses(), &demo.poses()[10..13]);
    assert_eq!(clip.frame_image(2).unwrap(), demo.frame_image(12).unwrap());

    let err = fails(&["zip-drive", "--drive", DEMO, "--frames", "5..2", "--out", zip.to_str().unwrap()]);
    assert!(err.contains("5..2") && err.contains("empty"), "{err}");
    let err = fails(&["zip-drive", "--drive", DEMO, "--frames", "290..400", "--out", zip.to_str().unwrap()]);
    assert!(err.contains("290..400") && err.contains("0..300"), "{err}");
    // The failed runs left the earlier zip as it was.
    assert_eq!(Drive::from_zip("clip", &std::fs::read(&zip).unwrap()).unwrap().len(), 3);
}

#[test]
fn weights_convert_to_f16_at_half_the_size_and_bad_files_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("basic.f16.safetensors");
    ok(&["convert-weights", "--in", BASIC, "--f16", "--out", out.to_str().unwrap()]);
    let (full, half) = (Weights::read(std::path::Path::new(BASIC)).unwrap(), Weights::read(&out).unwrap());
    assert_eq!((half.kind, &half.config), (full.kind, &full.config));
    assert_eq!(half.extra, full.extra, "the training metadata is kept");
    let size = |p: &std::path::Path| std::fs::metadata(p).unwrap().len();
    assert!(size(&out) * 10 < size(std::path::Path::new(BASIC)) * 6);

    let junk = dir.path().join("junk.safetensors");
    std::fs::write(&junk, b"not weights").unwrap();
    let err = fails(&["convert-weights", "--in", junk.to_str().unwrap(), "--f16", "--out", out.to_str().unwrap()]);
    assert!(err.contains("junk.safetensors") && err.contains("not a safetensors file"), "{err}");
    assert!(Weights::read(&out).is_ok(), "the earlier output is intact");
}
