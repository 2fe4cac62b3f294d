//! Drives as zip archives: what the web build opens (a browser has no folders to read, so a
//! user picks a zip of a native drive folder, and the demo clip is fetched as one), and clips
//! of a drive's frames written as a zip.

use std::collections::BTreeMap;
use std::io::{Cursor, Read, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};

use super::{Drive, DriveError};

/// The most a zip may unpack to (a guard against zip bombs): 2 GiB.
const MAX_UNPACKED_BYTES: u64 = 2 << 30;

/// The files of a zip of a drive folder, keyed as the drive folder's files (`drive.toml`,
/// `frames/000000.jpg`, …). A zip of the folder itself (every entry under one top folder, as
/// "Compress folder" makes them) loses that folder. `name` names the zip in errors.
pub fn read_zip(name: &str, bytes: &[u8]) -> Result<BTreeMap<String, Vec<u8>>, DriveError> {
    let path = || PathBuf::from(name);
    let bad = |message: String| DriveError::Invalid { path: path(), message };
    let mut archive = zip::ZipArchive::new(Cursor::new(bytes)).map_err(|e| bad(format!("not a zip archive ({e})")))?;
    let mut files = BTreeMap::new();
    let mut unpacked = 0u64;
    for i in 0..archive.len() {
        let mut entry = archive.by_index(i).map_err(|e| bad(format!("entry {i}: {e}")))?;
        if entry.is_dir() {
            continue;
        }
        let Some(key) = entry.enclosed_name().map(|p| p.to_string_lossy().replace('\\', "/")) else {
            return Err(bad(format!("entry {:?} points outside the archive", entry.name())));
        };
        unpacked += entry.size();
        if unpacked > MAX_UNPACKED_BYTES {
            return Err(bad(format!("unpacks to more than {} GiB", MAX_UNPACKED_BYTES >> 30)));
        }
        let mut data = Vec::with_capacity(entry.size().min(1 << 26) as usize);
        entry.read_to_end(&mut data).map_err(|e| bad(format!("{key}: {e}")))?;
        // Finder and Explorer add these; they are no part of a drive.
        if key.starts_with("__MACOSX/") || key.ends_with(".DS_Store") {
            continue;
        }
        files.insert(key, data);
    }
    if files.contains_key("drive.toml") {
        return Ok(files);
    }
    let tops: std::collections::BTreeSet<&str> = files.keys().filter_map(|k| k.split_once('/').map(|s| s.0)).collect();
    match tops.into_iter().collect::<Vec<_>>()[..] {
        [top] if files.keys().all(|k| k.starts_with(&format!("{top}/"))) => {
            let prefix = format!("{top}/");
            Ok(files.into_iter().map(|(k, v)| (k[prefix.len()..].to_string(), v)).collect())
        }
        _ => Err(DriveError::NotADrive { path: path() }),
    }
}

impl Drive {
    /// Opens a zip of a native drive folder (see [`read_zip`]), with the same checks as a folder.
    pub fn from_zip(name: &str, bytes: &[u8]) -> Result<Drive, DriveError> {
        Drive::from_memory(name, read_zip(name, bytes)?)
    }
}

/// The files of a native drive holding frames `frames` of `drive`, renumbered from 0: the
/// metadata and route as they are, the pose rows of those frames, the GPS fixes of that time
/// (one frame period either side), the camera images and laser scans byte for byte. Labels
/// are not carried (a clip is for watching; they are generated again from the demonstration).
pub fn clip(drive: &Drive, frames: Range<usize>) -> Result<BTreeMap<String, Vec<u8>>, DriveError> {
    let whole = drive.store.path("");
    if frames.is_empty() || frames.end > drive.len() {
        return Err(DriveError::Invalid {
            path: whole,
            message: format!(
                "frames {}..{} are not a part of the drive's 0..{}",
                frames.start,
                frames.end,
                drive.len()
            ),
        });
    }
    let mut out = BTreeMap::new();
    let required = |key: &str, what: &str| drive.store.read_required(key, what).map(|b| b.into_owned());
    out.insert("drive.toml".to_string(), required("drive.toml", "drive metadata")?);
    for route in ["route.csv", "route.geojson"] {
        if let Some(bytes) = drive.read_file(route)? {
            out.insert(route.to_string(), bytes);
        }
    }
    let poses_path = drive.file_path("poses.csv");
    let poses = required("poses.csv", "vehicle poses")?;
    out.insert("poses.csv".into(), csv_rows(&poses, &poses_path, |i, _| frames.contains(&i))?);
    if let Some(gps) = drive.read_file("gps.csv")? {
        let period = drive.meta().frame_period_s;
        let (t0, t1) = (drive.poses()[frames.start].t_s - period, drive.poses()[frames.end - 1].t_s + period);
        let in_time = |_: usize, row: &csv::StringRecord| {
            row.get(0).and_then(|t| t.trim().parse::<f64>().ok()).is_some_and(|t| (t0..=t1).contains(&t))
        };
        out.insert("gps.csv".into(), csv_rows(&gps, &drive.file_path("gps.csv"), in_time)?);
    }
    for (new, old) in frames.clone().enumerate() {
        let key = drive.frame_key(old, &drive.frames)?;
        out.insert(renumbered(key, new), required(key, "camera image")?);
        if let Some(scans) = &drive.scans {
            let key = drive.frame_key(old, scans)?;
            out.insert(renumbered(key, new), required(key, "laser scan")?);
        }
    }
    Ok(out)
}

/// `frames/000123.jpg` → `frames/<new, six digits>.jpg`.
fn renumbered(key: &str, new: usize) -> String {
    let (dir, file) = key.rsplit_once('/').unwrap_or(("", key));
    let ext = Path::new(file).extension().map_or(String::new(), |e| format!(".{}", e.to_string_lossy()));
    format!("{dir}/{new:06}{ext}")
}

/// The header and the rows `keep(row index, row)` selects of a CSV file.
fn csv_rows(
    bytes: &[u8],
    path: &Path,
    mut keep: impl FnMut(usize, &csv::StringRecord) -> bool,
) -> Result<Vec<u8>, DriveError> {
    let fail = |e: csv::Error| DriveError::Invalid { path: path.to_path_buf(), message: e.to_string() };
    let mut reader = csv::ReaderBuilder::new().has_headers(true).from_reader(bytes);
    let mut writer = csv::Writer::from_writer(Vec::new());
    writer.write_record(reader.headers().map_err(fail)?).map_err(fail)?;
    for (i, row) in reader.records().enumerate() {
        let row = row.map_err(fail)?;
        if keep(i, &row) {
            writer.write_record(&row).map_err(fail)?;
        }
    }
    writer.into_inner().map_err(|e| DriveError::Invalid { path: path.to_path_buf(), message: e.to_string() })
}

/// A zip of `files`: images (already compressed) stored, text deflated.
pub fn write_zip(files: &BTreeMap<String, Vec<u8>>) -> Result<Vec<u8>, DriveError> {
    let fail = |e: zip::result::ZipError| DriveError::Invalid { path: PathBuf::from("zip"), message: e.to_string() };
    let mut zip = zip::ZipWriter::new(Cursor::new(Vec::new()));
    for (key, bytes) in files {
        let packed = key.ends_with(".jpg") || key.ends_with(".jpeg") || key.ends_with(".png");
        let method = if packed { zip::CompressionMethod::Stored } else { zip::CompressionMethod::Deflated };
        let options = zip::write::SimpleFileOptions::default().compression_method(method).unix_permissions(0o644);
        zip.start_file(key.as_str(), options).map_err(fail)?;
        zip.write_all(bytes).map_err(|e| fail(e.into()))?;
    }
    Ok(zip.finish().map_err(fail)?.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::fixture;

    fn fixture_drive() -> (tempfile::TempDir, Drive) {
        let dir = tempfile::tempdir().unwrap();
        let path = fixture::write_drive(&dir.path().join("drive"));
        let drive = Drive::open(&path).unwrap();
        (dir, drive)
    }

    #[test]
    fn a_zip_of_a_drive_folder_opens_like_the_folder_with_or_without_its_top_folder() {
        let (_dir, drive) = fixture_drive();
        let files = clip(&drive, 0..drive.len()).unwrap();
        for prefix in ["", "my drive/"] {
            let named: BTreeMap<String, Vec<u8>> =
                files.iter().map(|(k, v)| (format!("{prefix}{k}"), v.clone())).collect();
            let zipped = write_zip(&named).unwrap();
            let back = Drive::from_zip("drive.zip", &zipped).unwrap();
            assert_eq!(back.len(), drive.len());
            assert_eq!(back.poses(), drive.poses());
            assert_eq!(back.gps(), drive.gps());
            assert_eq!(back.route(), drive.route());
            assert_eq!(back.frame_image(1).unwrap(), drive.frame_image(1).unwrap());
            assert_eq!(back.laser_scan(1).unwrap(), drive.laser_scan(1).unwrap());
        }
    }

    #[test]
    fn a_clip_holds_its_frames_renumbered_with_their_poses_and_gps() {
        let (_dir, drive) = fixture_drive();
        assert!(drive.len() >= 3 && !drive.gps().is_empty());
        let files = clip(&drive, 1..3).unwrap();
        let part = Drive::from_memory("clip", files).unwrap();
        assert_eq!(part.len(), 2);
        assert_eq!(part.poses(), &drive.poses()[1..3]);
        assert_eq!(part.frame_image(0).unwrap(), drive.frame_image(1).unwrap());
        assert_eq!(part.laser_scan(1).unwrap(), drive.laser_scan(2).unwrap());
        let (t0, t1) = (drive.poses()[1].t_s, drive.poses()[2].t_s);
        let period = drive.meta().frame_period_s;
        assert!(!part.gps().is_empty());
        assert!(part.gps().iter().all(|g| g.t_s >= t0 - period - 1e-9 && g.t_s <= t1 + period + 1e-9));
        let err = clip(&drive, 2..drive.len() + 1).unwrap_err().to_string();
        assert!(err.contains("are not a part of the drive"), "{err}");
    }

    #[test]
    fn bad_archives_are_refused_by_name() {
        let err = Drive::from_zip("x.zip", b"PK\x03\x04 not really").unwrap_err().to_string();
        assert!(err.contains("x.zip") && err.contains("not a zip archive"), "{err}");
        let other = write_zip(&BTreeMap::from([("a/notes.txt".to_string(), b"hi".to_vec())])).unwrap();
        let err = Drive::from_zip("notes.zip", &other).unwrap_err().to_string();
        assert!(err.contains("notes.zip"), "{err}");
        let (_dir, drive) = fixture_drive();
        let mut files = clip(&drive, 0..drive.len()).unwrap();
        files.remove("poses.csv");
        let err = Drive::from_zip("p.zip", &write_zip(&files).unwrap()).unwrap_err().to_string();
        assert!(err.contains("poses.csv"), "{err}");
        let whole = write_zip(&clip(&drive, 0..drive.len()).unwrap()).unwrap();
        let err = Drive::from_zip("cut.zip", &whole[..whole.len() / 2]).unwrap_err().to_string();
        assert!(err.contains("cut.zip"), "{err}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        #[test]
        fn damaged_zips_never_panic(
            flips in proptest::collection::vec((0usize..1 << 20, proptest::prelude::any::<u8>()), 0..8),
            cut in 0usize..1 << 20,
        ) {
            static ZIP: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
            let zip = ZIP.get_or_init(|| {
                let (_dir, drive) = fixture_drive();
                write_zip(&clip(&drive, 0..drive.len()).unwrap()).unwrap()
            });
            let mut bytes = zip.clone();
            for (at, value) in flips {
                let at = at % bytes.len();
                bytes[at] = value;
            }
            bytes.truncate(bytes.len() - cut % bytes.len());
            let _ = Drive::from_zip("fuzz.zip", &bytes);
        }
    }
}
