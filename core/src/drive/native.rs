//! Reading the native drive folder (docs/design.md#4-data) from a [`Store`], with every check made at
//! open time.

use super::store::Store;
use super::{Drive, DriveError, DriveMeta, frame, geojson, tables};

/// Digits in native frame and scan file names (`000000.jpg`).
const NATIVE_DIGITS: usize = 6;

/// Reads and validates a native drive.
pub(super) fn load(store: Store) -> Result<Drive, DriveError> {
    let meta_path = store.path("drive.toml");
    let meta = DriveMeta::parse(&store.read_required("drive.toml", "drive metadata")?, &meta_path)?;
    let (camera, laser) = meta.validate(&meta_path)?;

    let poses = tables::parse_poses(&store.read_required("poses.csv", "vehicle poses")?, &store.path("poses.csv"))?;
    if poses.is_empty() {
        return Err(DriveError::in_file(store.path("poses.csv"), "no rows: a drive needs at least one frame"));
    }
    let gps = match store.read("gps.csv")? {
        Some(bytes) => tables::parse_gps(&bytes, &store.path("gps.csv"))?,
        None => Vec::new(),
    };
    let route = read_route(&store)?;

    let frames = numbered_files(&store, "frames", NATIVE_DIGITS, &["jpg", "jpeg", "png"])?
        .ok_or_else(|| DriveError::Missing { path: store.path("frames"), what: "camera images folder".into() })?;
    check_count(&store, "frames", frames.len(), "images", poses.len(), "rows in poses.csv")?;
    let scans = numbered_files(&store, "laser", NATIVE_DIGITS, &["png", "bin"])?;
    if let Some(scans) = &scans {
        check_count(&store, "laser", scans.len(), "scans", frames.len(), "frames")?;
    }

    let first = &frames[0];
    let first_path = store.path(first);
    let size = frame::dimensions(&store.read_required(first, "camera image")?, &first_path)?;
    frame::check_size(&first_path, size, (camera.width(), camera.height()))?;
    if let Some(first_scan) = scans.as_ref().and_then(|s| s.first()).filter(|k| k.ends_with(".png")) {
        let path = store.path(first_scan);
        let (bins, beams) = frame::dimensions(&store.read_required(first_scan, "laser scan")?, &path)?;
        let expected = (laser.beam_elevations_rad().len(), laser.azimuth_bins());
        if (beams as usize, bins as usize) != expected {
            return Err(DriveError::Laser {
                path,
                message: format!(
                    "range image has {beams} rows × {bins} columns but drive.toml's laser has {} beams × {} azimuth bins",
                    expected.0, expected.1
                ),
            });
        }
    }

    Ok(Drive { store, meta, camera, laser, poses, gps, route, frames, scans })
}

/// The route from `route.csv` or `route.geojson` (exactly one of them).
fn read_route(store: &Store) -> Result<Vec<nalgebra::Point2<f64>>, DriveError> {
    let csv = store.read("route.csv")?;
    let geojson = store.read("route.geojson")?;
    match (csv, geojson) {
        (Some(_), Some(_)) => Err(DriveError::Layout {
            path: store.path("route.geojson"),
            message: "both route.csv and route.geojson exist; keep one".into(),
        }),
        (Some(bytes), None) => tables::parse_route(&bytes, &store.path("route.csv")),
        (None, Some(bytes)) => geojson::parse_route(&bytes, &store.path("route.geojson")),
        (None, None) => Err(DriveError::Missing {
            path: store.path("route.csv"),
            what: "global route: route.csv or route.geojson".into(),
        }),
    }
}

/// Errors unless a folder holds as many files as expected.
pub(super) fn check_count(
    store: &Store,
    dir: &str,
    found: usize,
    found_what: &'static str,
    expected: usize,
    expected_what: &str,
) -> Result<(), DriveError> {
    if found == expected {
        Ok(())
    } else {
        Err(DriveError::CountMismatch {
            path: store.path(dir),
            found,
            found_what,
            expected,
            expected_what: expected_what.to_string(),
        })
    }
}

/// The store keys of the files in `dir`, which must be named by consecutive `digits`-digit
/// numbers from zero with one of `extensions`; `None` when the folder does not exist.
pub(super) fn numbered_files(
    store: &Store,
    dir: &str,
    digits: usize,
    extensions: &[&str],
) -> Result<Option<Vec<String>>, DriveError> {
    let Some(names) = store.list(dir)? else {
        return Ok(None);
    };
    let pattern = format!("{:0digits$}.{}", 0, extensions.join("/"));
    let mut numbered = Vec::with_capacity(names.len());
    for name in names {
        let index = name.rsplit_once('.').and_then(|(stem, ext)| {
            let known = extensions.iter().any(|e| e.eq_ignore_ascii_case(ext));
            let numeric = stem.len() == digits && stem.bytes().all(|b| b.is_ascii_digit());
            (known && numeric).then(|| stem.parse::<usize>().ok()).flatten()
        });
        match index {
            Some(index) => numbered.push((index, name)),
            None => {
                return Err(DriveError::Layout {
                    path: store.path(&format!("{dir}/{name}")),
                    message: format!("unexpected file: {dir}/ holds only files named like {pattern}"),
                });
            }
        }
    }
    numbered.sort();
    for (expected, (index, name)) in numbered.iter().enumerate() {
        if *index != expected {
            let what = if *index < expected { "a second file for" } else { "no file for" };
            let number = if *index < expected { *index } else { expected };
            return Err(DriveError::Layout {
                path: store.path(&format!("{dir}/{name}")),
                message: format!(
                    "{what} number {number:0digits$}: files must be numbered consecutively from {:0digits$}",
                    0
                ),
            });
        }
    }
    Ok(Some(numbered.into_iter().map(|(_, name)| format!("{dir}/{name}")).collect()))
}

#[cfg(test)]
mod tests {
    use std::fs;
    use std::path::{Path, PathBuf};

    use proptest::prelude::*;

    use super::super::fixture::{FRAMES, edit, files_of, write_drive};
    use super::super::{FORMAT_VERSION, LaserScan};
    use super::*;

    /// A fresh fixture drive in a temporary folder.
    fn drive_dir() -> (tempfile::TempDir, PathBuf) {
        let tmp = tempfile::tempdir().unwrap();
        let dir = write_drive(&tmp.path().join("d"));
        (tmp, dir)
    }

    fn open_err(dir: &Path) -> String {
        Drive::open(dir).unwrap_err().to_string()
    }

    fn assert_names(msg: &str, parts: &[&str]) {
        for part in parts {
            assert!(msg.contains(part), "{msg:?} should contain {part:?}");
        }
    }

    #[test]
    fn an_empty_or_missing_folder_is_refused_by_name() {
        let tmp = tempfile::tempdir().unwrap();
        let msg = open_err(tmp.path());
        assert_names(&msg, &[&tmp.path().display().to_string(), "the folder is empty"]);
        let missing = tmp.path().join("nope");
        assert_names(&open_err(&missing), &["nope", "not found"]);
        assert!(Drive::from_memory("m", Default::default()).is_err());
    }

    #[test]
    fn a_folder_without_drive_toml_is_not_a_drive() {
        let (_tmp, dir) = drive_dir();
        fs::remove_file(dir.join("drive.toml")).unwrap();
        assert_names(&open_err(&dir), &["not a drive folder"]);
        let msg = Drive::open_native(&dir).unwrap_err().to_string();
        assert_names(&msg, &["drive.toml", "not found"]);
    }

    #[test]
    fn a_missing_drive_toml_field_is_named_with_its_line() {
        let (_tmp, dir) = drive_dir();
        edit(&dir, "drive.toml", |t| t.lines().filter(|l| !l.starts_with("fy ")).collect::<Vec<_>>().join("\n"));
        let msg = open_err(&dir);
        assert_names(&msg, &["drive.toml line ", "missing field `fy`"]);
    }

    #[test]
    fn a_drive_toml_field_of_the_wrong_type_is_named_with_its_line() {
        let (_tmp, dir) = drive_dir();
        edit(&dir, "drive.toml", |t| t.replace("width = 32", "width = \"wide\""));
        let msg = open_err(&dir);
        assert_names(&msg, &["drive.toml line ", "camera.width: invalid type", "wide"]);
        let line: usize = msg.split("line ").nth(1).unwrap().split(':').next().unwrap().parse().unwrap();
        let text = fs::read_to_string(dir.join("drive.toml")).unwrap();
        assert!(text.lines().nth(line - 1).unwrap().contains("wide"));
    }

    #[test]
    fn an_unknown_format_version_is_refused_before_other_fields() {
        let (_tmp, dir) = drive_dir();
        edit(&dir, "drive.toml", |t| {
            t.replace(&format!("format_version = {FORMAT_VERSION}"), "format_version = 2\nnew_field = 1")
        });
        assert_names(&open_err(&dir), &["drive.toml", "format_version 2 is not supported"]);
    }

    #[test]
    fn unparsable_or_unknown_drive_toml_content_is_refused() {
        let (_tmp, dir) = drive_dir();
        edit(&dir, "drive.toml", |t| t.replace("fx = 20.0", "fx = 20.0\nfocal = 3"));
        let msg = open_err(&dir);
        assert_names(&msg, &["drive.toml line ", "focal"]);
        edit(&dir, "drive.toml", |t| format!("{t}\n[[[oops"));
        assert_names(&open_err(&dir), &["drive.toml line "]);
    }

    #[test]
    fn calibration_the_geometry_rejects_is_refused() {
        let (_tmp, dir) = drive_dir();
        edit(&dir, "drive.toml", |t| t.replace("fx = 20.0", "fx = -20.0"));
        assert_names(&open_err(&dir), &["drive.toml: camera: fx must be finite and > 0"]);
        let (_tmp, dir) = drive_dir();
        edit(&dir, "drive.toml", |t| t.replace("azimuth_bins = 8", "azimuth_bins = 0"));
        assert_names(&open_err(&dir), &["drive.toml: laser:"]);
        let (_tmp, dir) = drive_dir();
        edit(&dir, "drive.toml", |t| t.replace("frame_period_s = 0.3", "frame_period_s = 0.0"));
        assert_names(&open_err(&dir), &["drive.toml: frame_period_s must be finite and > 0, got 0"]);
    }

    #[test]
    fn a_frame_count_that_differs_from_the_poses_names_both_numbers() {
        let (_tmp, dir) = drive_dir();
        fs::remove_file(dir.join("frames/000002.jpg")).unwrap();
        assert_names(&open_err(&dir), &["frames: 2 images but 3 rows in poses.csv"]);
    }

    #[test]
    fn a_gap_or_a_stray_file_in_frames_is_named() {
        let (_tmp, dir) = drive_dir();
        fs::rename(dir.join("frames/000001.jpg"), dir.join("frames/000007.jpg")).unwrap();
        assert_names(&open_err(&dir), &["frames/000002.jpg", "no file for number 000001"]);
        let (_tmp, dir) = drive_dir();
        fs::write(dir.join("frames/notes.txt"), "x").unwrap();
        assert_names(&open_err(&dir), &["frames/notes.txt", "unexpected file"]);
        let (_tmp, dir) = drive_dir();
        fs::copy(dir.join("frames/000001.jpg"), dir.join("frames/000001.png")).unwrap();
        assert_names(&open_err(&dir), &["a second file for number 000001"]);
    }

    #[test]
    fn a_laser_folder_must_have_one_scan_per_frame() {
        let (_tmp, dir) = drive_dir();
        fs::remove_file(dir.join("laser/000001.png")).unwrap();
        fs::rename(dir.join("laser/000002.png"), dir.join("laser/000001.png")).unwrap();
        assert_names(&open_err(&dir), &["laser: 2 scans but 3 frames"]);
        let (_tmp, dir) = drive_dir();
        fs::remove_dir_all(dir.join("laser")).unwrap();
        let drive = Drive::open(&dir).unwrap();
        assert!(!drive.has_laser() && drive.laser_scan(0).unwrap().is_none());
    }

    #[test]
    fn a_truncated_jpeg_fails_when_loaded_naming_the_file() {
        let (_tmp, dir) = drive_dir();
        let path = dir.join("frames/000001.jpg");
        let bytes = fs::read(&path).unwrap();
        fs::write(&path, &bytes[..bytes.len() * 2 / 3]).unwrap();
        let drive = Drive::open(&dir).unwrap();
        assert!(drive.frame_image(0).is_ok());
        let msg = drive.frame_image(1).unwrap_err().to_string();
        assert_names(&msg, &["frames/000001.jpg", "truncated"]);
        fs::write(&path, b"not an image").unwrap();
        assert_names(&drive.frame_image(1).unwrap_err().to_string(), &["frames/000001.jpg"]);
        assert_names(&drive.frame_image(9).unwrap_err().to_string(), &["frame 9 does not exist"]);
    }

    #[test]
    fn an_image_of_the_wrong_size_is_refused_naming_the_file() {
        let (_tmp, dir) = drive_dir();
        let small = image::RgbImage::new(31, 16);
        small.save(dir.join("frames/000002.png")).unwrap();
        fs::remove_file(dir.join("frames/000002.jpg")).unwrap();
        let drive = Drive::open(&dir).unwrap();
        let msg = drive.frame_image(2).unwrap_err().to_string();
        assert_names(&msg, &["frames/000002.png", "image is 31×16", "says 32×16"]);
        small.save(dir.join("frames/000000.png")).unwrap();
        fs::remove_file(dir.join("frames/000000.jpg")).unwrap();
        assert_names(&open_err(&dir), &["frames/000000.png", "image is 31×16"]);
    }

    #[test]
    fn kitti_style_laser_bins_are_read_and_a_ragged_one_is_named() {
        let (_tmp, dir) = drive_dir();
        for i in 0..FRAMES {
            fs::remove_file(dir.join(format!("laser/{i:06}.png"))).unwrap();
            let points = LaserScan::Points(vec![Default::default(); i + 1]);
            fs::write(dir.join(format!("laser/{i:06}.bin")), points.encode_kitti_bin().unwrap()).unwrap();
        }
        fs::write(dir.join("laser/000002.bin"), [0u8; 33]).unwrap();
        let drive = Drive::open(&dir).unwrap();
        assert_eq!(drive.laser_scan(1).unwrap(), Some(LaserScan::Points(vec![Default::default(); 2])));
        let msg = drive.laser_scan(2).unwrap_err().to_string();
        assert_names(&msg, &["laser/000002.bin", "33 bytes is not a whole number of 16-byte points"]);
    }

    #[test]
    fn a_range_image_that_does_not_fit_the_laser_is_named() {
        let (_tmp, dir) = drive_dir();
        let wrong = LaserScan::RangeImage { beams: 3, bins: 8, range_mm: vec![1; 24] };
        fs::write(dir.join("laser/000001.png"), wrong.encode_png().unwrap()).unwrap();
        let drive = Drive::open(&dir).unwrap();
        assert_names(&drive.laser_scan(1).unwrap_err().to_string(), &["laser/000001.png", "3 rows × 8 columns"]);
        fs::write(dir.join("laser/000000.png"), wrong.encode_png().unwrap()).unwrap();
        assert_names(&open_err(&dir), &["laser/000000.png", "4 beams × 8 azimuth bins"]);
    }

    #[test]
    fn a_nan_pose_names_the_line_and_column() {
        let (_tmp, dir) = drive_dir();
        edit(&dir, "poses.csv", |t| {
            let mut lines: Vec<String> = t.lines().map(String::from).collect();
            let mut fields: Vec<&str> = lines[2].split(',').collect();
            fields[3] = "NaN";
            lines[2] = fields.join(",");
            lines.join("\n")
        });
        assert_names(&open_err(&dir), &["poses.csv line 3: z_m is NaN"]);
    }

    #[test]
    fn time_that_does_not_increase_names_the_line() {
        let (_tmp, dir) = drive_dir();
        edit(&dir, "poses.csv", |t| {
            let lines: Vec<&str> = t.lines().collect();
            [lines[0], lines[1], lines[3], lines[2]].join("\n")
        });
        assert_names(&open_err(&dir), &["poses.csv line 4: t_s 0.3 is not after the previous row's 0.6"]);
    }

    #[test]
    fn a_missing_pose_column_is_named() {
        let (_tmp, dir) = drive_dir();
        edit(&dir, "poses.csv", |t| t.replacen("pitch_rad", "pitch", 1));
        assert_names(&open_err(&dir), &["poses.csv line 1: column pitch_rad is missing"]);
    }

    #[test]
    fn a_route_with_one_point_is_refused() {
        let (_tmp, dir) = drive_dir();
        fs::write(dir.join("route.csv"), "x_m,y_m\n1,2\n").unwrap();
        assert_names(&open_err(&dir), &["route.csv: the route needs at least 2 points, found 1"]);
        fs::write(dir.join("route.csv"), "x_m,y_m\n1,2\n3,inf\n").unwrap();
        assert_names(&open_err(&dir), &["route.csv line 3: y_m is infinite"]);
    }

    #[test]
    fn a_geojson_route_replaces_route_csv_but_not_both() {
        let (_tmp, dir) = drive_dir();
        let geojson = r#"{"type":"Feature","geometry":{"type":"LineString","coordinates":[[0,0],[5,1]]}}"#;
        fs::write(dir.join("route.geojson"), geojson).unwrap();
        assert_names(&open_err(&dir), &["both route.csv and route.geojson"]);
        fs::remove_file(dir.join("route.csv")).unwrap();
        let drive = Drive::open(&dir).unwrap();
        assert_eq!(drive.route(), [nalgebra::Point2::new(0.0, 0.0), nalgebra::Point2::new(5.0, 1.0)]);
        fs::remove_file(dir.join("route.geojson")).unwrap();
        assert_names(&open_err(&dir), &["route.csv: not found"]);
    }

    #[test]
    fn a_bad_gps_row_names_its_line_and_gps_is_optional() {
        let (_tmp, dir) = drive_dir();
        edit(&dir, "gps.csv", |t| format!("{t}2,48.2,x,4\n"));
        assert_names(&open_err(&dir), &["gps.csv line 4: lon_deg is not a number"]);
        fs::remove_file(dir.join("gps.csv")).unwrap();
        assert!(Drive::open(&dir).unwrap().gps().is_empty());
    }

    #[test]
    fn paths_with_spaces_and_non_ascii_letters_open() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = write_drive(&tmp.path().join("my drives").join("Fahrt über die Brücke 1"));
        let drive = Drive::open(&dir).unwrap();
        assert_eq!(drive.len(), FRAMES);
        assert!(drive.source_name().contains("Fahrt über die Brücke 1"));
        fs::write(dir.join("route.csv"), "x_m,y_m\n").unwrap();
        assert_names(&open_err(&dir), &["Fahrt über die Brücke 1/route.csv"]);
    }

    #[test]
    fn a_memory_drive_reads_the_same_as_its_folder() {
        let (_tmp, dir) = drive_dir();
        let disk = Drive::open(&dir).unwrap();
        let memory = Drive::from_memory("demo", files_of(&dir)).unwrap();
        assert_eq!(memory.meta(), disk.meta());
        assert_eq!(memory.poses(), disk.poses());
        assert_eq!(memory.gps(), disk.gps());
        assert_eq!(memory.route(), disk.route());
        assert_eq!(memory.camera(), disk.camera());
        assert_eq!(memory.laser(), disk.laser());
        assert_eq!(memory.len(), disk.len());
        for i in 0..disk.len() {
            assert_eq!(memory.frame_image(i).unwrap(), disk.frame_image(i).unwrap());
            assert_eq!(memory.laser_scan(i).unwrap(), disk.laser_scan(i).unwrap());
        }
        assert_eq!(memory.source_name(), "demo");
        let mut files = files_of(&dir);
        files.remove("poses.csv");
        let msg = Drive::from_memory("demo", files).unwrap_err().to_string();
        assert_names(&msg, &["demo/poses.csv: not found"]);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]
        #[test]
        fn arbitrary_bytes_in_a_text_file_never_panic(
            which in 0usize..5,
            bytes in prop_oneof![
                proptest::collection::vec(any::<u8>(), 0..300),
                "[ -~\n]{0,300}".prop_map(String::into_bytes),
            ],
        ) {
            static BASE: std::sync::OnceLock<std::collections::BTreeMap<String, Vec<u8>>> =
                std::sync::OnceLock::new();
            let mut files = BASE
                .get_or_init(|| {
                    let tmp = tempfile::tempdir().unwrap();
                    files_of(&write_drive(&tmp.path().join("d")))
                })
                .clone();
            let name = ["drive.toml", "poses.csv", "route.csv", "gps.csv", "route.geojson"][which];
            if name == "route.geojson" {
                // A GeoJSON route instead of the CSV one.
                files.remove("route.csv");
                files.insert(name.into(), br#"{"type": "LineString", "coordinates": [[0, 0], [10, 0], [20, 5]]}"#.to_vec());
            }
            let mut mutated = files.get(name).unwrap().clone();
            mutated.truncate(mutated.len() / 2);
            mutated.extend_from_slice(&bytes);
            files.insert(name.to_string(), bytes);
            let _ = Drive::from_memory("p", files.clone());
            files.insert(name.to_string(), mutated);
            let _ = Drive::from_memory("p", files);
        }
    }
}
