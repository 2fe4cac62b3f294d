//! Label files of a drive folder (docs/design.md#4-data): `labels/NNNNNN.png`, 8-bit grey class ids of
//! the frame's image size, and `labels/provenance.csv` with one row per labelled frame.

use std::collections::BTreeMap;
use std::fs;
use std::io::ErrorKind;
use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageFormat};

use super::{LabelError, LabelMap};
use crate::drive::Drive;
use crate::fsio::write_atomic;

/// The key of the provenance table inside a drive folder.
pub const PROVENANCE_KEY: &str = "labels/provenance.csv";

/// The columns of the provenance table, in order.
const PROVENANCE_HEADER: [&str; 4] = ["frame", "source", "editor", "time"];

/// Where a label came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Source {
    /// Drawn by [`super::label_frame`] from the demonstration and the laser.
    Generated,
    /// Edited by a person.
    Corrected,
}

impl Source {
    /// The name stored in `provenance.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Source::Generated => "generated",
            Source::Corrected => "corrected",
        }
    }

    /// The source stored as `name`, if it is one.
    pub fn from_name(name: &str) -> Option<Self> {
        [Source::Generated, Source::Corrected].into_iter().find(|s| s.name() == name)
    }
}

/// Who made a frame's label, and when: one row of `provenance.csv`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Provenance {
    /// Generated or corrected.
    pub source: Source,
    /// Who: a tool name and version for generated labels, a person for corrected ones.
    pub editor: String,
    /// When, as the writer gives it (RFC 3339 by convention).
    pub time: String,
}

/// The key of frame `frame`'s label PNG inside a drive folder.
pub fn label_key(frame: usize) -> String {
    format!("labels/{frame:06}.png")
}

/// Saves frame `frame`'s label into the drive folder `dir` and records its provenance,
/// replacing an earlier label of that frame and keeping the other rows. Each file is written
/// atomically; the PNG goes first, so a crash in between leaves the new label with the old
/// provenance row, never a row without its label. A malformed `provenance.csv` is an error
/// before anything is written.
pub fn write_label(dir: &Path, frame: usize, label: &LabelMap, provenance: &Provenance) -> Result<(), LabelError> {
    let labels = dir.join("labels");
    let png_path = key_path(dir, &label_key(frame));
    let table_path = key_path(dir, PROVENANCE_KEY);
    let mut table = match fs::read(&table_path) {
        Ok(bytes) => parse_provenance(&bytes, &table_path)?,
        Err(e) if e.kind() == ErrorKind::NotFound => BTreeMap::new(),
        Err(source) => return Err(LabelError::Io { path: table_path, source }),
    };
    table.insert(frame, provenance.clone());
    let png = encode_png(label, &png_path)?;
    let csv = provenance_csv(&table, &table_path)?;
    fs::create_dir_all(&labels).map_err(|source| LabelError::Io { path: labels.clone(), source })?;
    write_atomic(&png_path, &png).map_err(|source| LabelError::Io { path: png_path, source })?;
    write_atomic(&table_path, &csv).map_err(|source| LabelError::Io { path: table_path, source })
}

/// Frame `frame`'s label and provenance, or `None` when the frame has no label. Errors name
/// the file: a PNG that is not 8-bit grey, differs from the camera's image size or holds an
/// id that is no class, or a label without a provenance row.
pub fn read_label(drive: &Drive, frame: usize) -> Result<Option<(LabelMap, Provenance)>, LabelError> {
    if frame >= drive.len() {
        return Err(LabelError::NoSuchFrame { path: drive.file_path(""), frame, len: drive.len() });
    }
    let key = label_key(frame);
    let Some(bytes) = drive.read_file(&key)? else {
        return Ok(None);
    };
    let path = drive.file_path(&key);
    let map = decode_png(&bytes, &path, (drive.camera().width(), drive.camera().height()))?;
    let provenance = read_provenance(drive)?.remove(&frame).ok_or_else(|| LabelError::Provenance {
        path: drive.file_path(PROVENANCE_KEY),
        line: None,
        message: format!("no row for frame {frame}, which has {key}"),
    })?;
    Ok(Some((map, provenance)))
}

/// The label PNGs saved in a folder laid out like a drive's (`dir/labels/NNNNNN.png`), by
/// frame, each checked against the camera's image size; a missing folder holds none. Used for
/// labels kept outside a drive (the GUI's autosave).
pub fn read_label_dir(dir: &Path, size: (u32, u32)) -> Result<BTreeMap<usize, LabelMap>, LabelError> {
    let labels = dir.join("labels");
    let entries = match fs::read_dir(&labels) {
        Ok(entries) => entries,
        Err(e) if e.kind() == ErrorKind::NotFound => return Ok(BTreeMap::new()),
        Err(source) => return Err(LabelError::Io { path: labels, source }),
    };
    let mut out = BTreeMap::new();
    for entry in entries {
        let entry = entry.map_err(|source| LabelError::Io { path: labels.clone(), source })?;
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(frame) = name.strip_suffix(".png").and_then(|n| n.parse::<usize>().ok()) else { continue };
        let bytes = fs::read(&path).map_err(|source| LabelError::Io { path: path.clone(), source })?;
        out.insert(frame, decode_png(&bytes, &path, size)?);
    }
    Ok(out)
}

/// Every row of the drive's `provenance.csv` by frame; empty when the drive has none.
pub fn read_provenance(drive: &Drive) -> Result<BTreeMap<usize, Provenance>, LabelError> {
    match drive.read_file(PROVENANCE_KEY)? {
        Some(bytes) => parse_provenance(&bytes, &drive.file_path(PROVENANCE_KEY)),
        None => Ok(BTreeMap::new()),
    }
}

/// The path of `key` (`/`-separated) inside the folder `dir`.
fn key_path(dir: &Path, key: &str) -> PathBuf {
    key.split('/').fold(dir.to_path_buf(), |p, part| p.join(part))
}

/// The label as an 8-bit grey PNG; `path` names it in errors.
fn encode_png(label: &LabelMap, path: &Path) -> Result<Vec<u8>, LabelError> {
    crate::fsio::png_bytes(label.ids())
        .map_err(|e| LabelError::Image { path: path.to_path_buf(), message: format!("cannot encode: {e}") })
}

/// Decodes a label PNG that must be 8-bit grey of `size` (width, height) holding class ids.
fn decode_png(bytes: &[u8], path: &Path, size: (u32, u32)) -> Result<LabelMap, LabelError> {
    let image = image::load_from_memory_with_format(bytes, ImageFormat::Png)
        .map_err(|e| LabelError::Image { path: path.to_path_buf(), message: format!("cannot decode: {e}") })?;
    let DynamicImage::ImageLuma8(ids) = image else {
        return Err(LabelError::Image {
            path: path.to_path_buf(),
            message: format!("a label must be an 8-bit grey PNG of class ids, found {:?}", image.color()),
        });
    };
    if ids.dimensions() != size {
        return Err(LabelError::Size {
            path: path.to_path_buf(),
            width: ids.width(),
            height: ids.height(),
            expected_width: size.0,
            expected_height: size.1,
        });
    }
    LabelMap::from_ids(ids).map_err(|source| LabelError::ClassId { path: path.to_path_buf(), source })
}

/// Parses `provenance.csv`; `path` names it in errors, with the line.
fn parse_provenance(bytes: &[u8], path: &Path) -> Result<BTreeMap<usize, Provenance>, LabelError> {
    let error = |line: Option<u64>, message: String| LabelError::Provenance {
        path: path.to_path_buf(),
        line: line.and_then(|l| usize::try_from(l).ok()),
        message,
    };
    let mut reader = csv::ReaderBuilder::new().has_headers(false).flexible(true).from_reader(bytes);
    let mut records = reader.records();
    match records.next() {
        None => return Err(error(None, format!("empty; the first line must be `{}`", PROVENANCE_HEADER.join(",")))),
        Some(Err(e)) => return Err(error(e.position().map(csv::Position::line), e.to_string())),
        Some(Ok(header)) if header.iter().ne(PROVENANCE_HEADER) => {
            return Err(error(
                Some(1),
                format!(
                    "header must be `{}`, found `{}`",
                    PROVENANCE_HEADER.join(","),
                    header.iter().collect::<Vec<_>>().join(",")
                ),
            ));
        }
        Some(Ok(_)) => {}
    }
    let mut table = BTreeMap::new();
    let mut first_line = BTreeMap::new();
    for record in records {
        let record = record.map_err(|e| error(e.position().map(csv::Position::line), e.to_string()))?;
        let line = record.position().map(csv::Position::line);
        if record.len() != PROVENANCE_HEADER.len() {
            let message = format!("expected 4 fields ({}), found {}", PROVENANCE_HEADER.join(", "), record.len());
            return Err(error(line, message));
        }
        let (frame, source, editor, time) = (&record[0], &record[1], &record[2], &record[3]);
        let frame: usize =
            frame.trim().parse().map_err(|_| error(line, format!("frame `{frame}` is not a frame number")))?;
        let source = Source::from_name(source.trim())
            .ok_or_else(|| error(line, format!("source `{source}` is not `generated` or `corrected`")))?;
        if let Some(previous) = first_line.insert(frame, line) {
            let previous = previous.map_or(String::new(), |l| format!(" (first on line {l})"));
            return Err(error(line, format!("frame {frame} appears twice{previous}")));
        }
        table.insert(frame, Provenance { source, editor: editor.to_string(), time: time.to_string() });
    }
    Ok(table)
}

/// The text of `provenance.csv` for `table`; `path` names it in errors.
fn provenance_csv(table: &BTreeMap<usize, Provenance>, path: &Path) -> Result<Vec<u8>, LabelError> {
    let failed =
        |e: csv::Error| LabelError::Provenance { path: path.to_path_buf(), line: None, message: e.to_string() };
    let mut writer = csv::Writer::from_writer(Vec::new());
    writer.write_record(PROVENANCE_HEADER).map_err(failed)?;
    for (frame, row) in table {
        writer.write_record([frame.to_string().as_str(), row.source.name(), &row.editor, &row.time]).map_err(failed)?;
    }
    writer.into_inner().map_err(|e| failed(e.into_error().into()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::{DriveMeta, DriveWriter, TimedPose, VehicleMeta};
    use crate::geometry::{Camera, Laser, Pose2, Pose3};
    use crate::label::{Class, LabelConfig, label_frame};
    use crate::map::GeoOrigin;
    use image::{GrayImage, Luma, RgbImage};
    use nalgebra::Point2;

    const FRAMES: usize = 4;

    /// A 64 × 32 drive of `FRAMES` frames driving along +x, without a laser.
    fn tiny_drive(parent: &Path) -> Drive {
        let camera = Camera::default_front().resized(64, 32).unwrap();
        let vehicle = VehicleMeta { width_m: 1.8, length_m: 4.5 };
        let meta = DriveMeta::new("tiny", 0.3, &camera, &Laser::vlp16(), vehicle, GeoOrigin::default());
        let mut writer = DriveWriter::create(&parent.join("tiny"), &meta).unwrap();
        for i in 0..FRAMES {
            let pose = Pose3::planar(Pose2::new(2.0 * i as f64, 0.0, 0.0));
            writer.push_frame(TimedPose { t_s: 0.3 * i as f64, pose }, &RgbImage::new(64, 32), None).unwrap();
        }
        let dir = writer.finish(&[Point2::new(0.0, 0.0), Point2::new(10.0, 0.0)]).unwrap();
        Drive::open(&dir).unwrap()
    }

    fn generated() -> Provenance {
        Provenance { source: Source::Generated, editor: "deepgoal 0.1".into(), time: "2024-05-01T10:00:00Z".into() }
    }

    fn png(image: DynamicImage) -> Vec<u8> {
        let mut bytes = std::io::Cursor::new(Vec::new());
        image.write_to(&mut bytes, ImageFormat::Png).unwrap();
        bytes.into_inner()
    }

    #[test]
    fn a_label_round_trips_and_a_second_write_replaces_it_keeping_other_rows() {
        let parent = tempfile::tempdir().unwrap();
        let drive = tiny_drive(parent.path());
        let dir = drive.folder().unwrap().to_path_buf();
        assert!(read_label(&drive, 1).unwrap().is_none());

        let label = label_frame(&drive, 1, &LabelConfig::default()).unwrap().map;
        assert!(label.count(Class::Intention) > 0 && label.count(Class::Free) == 0, "no laser, no free ground");
        write_label(&dir, 1, &label, &generated()).unwrap();
        write_label(&dir, 3, &LabelMap::filled(64, 32, Class::Unknown), &generated()).unwrap();
        assert_eq!(read_label(&drive, 1).unwrap(), Some((label.clone(), generated())));

        let mut corrected = label;
        corrected.set(5, 30, Class::Obstacle);
        let by_hand = Provenance { source: Source::Corrected, editor: "Ann, \"QA\"".into(), time: "2024-05-02".into() };
        write_label(&dir, 1, &corrected, &by_hand).unwrap();
        assert_eq!(read_label(&drive, 1).unwrap(), Some((corrected, by_hand.clone())));
        let table = read_provenance(&drive).unwrap();
        assert_eq!(table.into_iter().collect::<Vec<_>>(), vec![(1, by_hand), (3, generated())]);
        let mut names: Vec<String> = fs::read_dir(dir.join("labels"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into())
            .collect();
        names.sort();
        assert_eq!(names, ["000001.png", "000003.png", "provenance.csv"], "no temporary files are left");
        let text = fs::read_to_string(dir.join("labels/provenance.csv")).unwrap();
        assert!(text.starts_with("frame,source,editor,time\n1,corrected,"), "{text}");
    }

    #[test]
    fn a_bad_label_png_is_refused_naming_the_file_and_the_problem() {
        let parent = tempfile::tempdir().unwrap();
        let drive = tiny_drive(parent.path());
        let dir = drive.folder().unwrap().to_path_buf();
        write_label(&dir, 2, &LabelMap::filled(64, 32, Class::Free), &generated()).unwrap();
        let path = dir.join("labels/000002.png");
        let mut ids = GrayImage::from_pixel(64, 32, Luma([1]));
        ids.put_pixel(7, 9, Luma([9]));
        let cases = [
            (png(DynamicImage::ImageLuma8(ids)), "pixel (7, 9) holds class id 9"),
            (png(DynamicImage::ImageLuma8(GrayImage::new(32, 16))), "label is 32×16 but the camera image is 64×32"),
            (png(DynamicImage::ImageRgb8(RgbImage::new(64, 32))), "8-bit grey"),
            (b"not a png".to_vec(), "cannot decode"),
        ];
        for (bytes, expected) in cases {
            fs::write(&path, bytes).unwrap();
            let message = read_label(&drive, 2).unwrap_err().to_string();
            assert!(message.contains("000002.png") && message.contains(expected), "{message}");
        }
        let message = read_label(&drive, FRAMES).unwrap_err().to_string();
        assert!(message.contains("frame 4 does not exist"), "{message}");
    }

    #[test]
    fn a_malformed_provenance_table_is_refused_naming_file_and_line() {
        let parent = tempfile::tempdir().unwrap();
        let drive = tiny_drive(parent.path());
        let dir = drive.folder().unwrap().to_path_buf();
        write_label(&dir, 0, &LabelMap::filled(64, 32, Class::Free), &generated()).unwrap();
        let table = dir.join("labels/provenance.csv");
        let header = "frame,source,editor,time\n";
        let cases = [
            (format!("{header}0,generated,a,t\n1,drawn,b,t\n"), "line 3: source `drawn`"),
            (format!("{header}x,generated,a,t\n"), "line 2: frame `x`"),
            (format!("{header}0,generated,a\n"), "line 2: expected 4 fields"),
            (format!("{header}0,generated,a,t\n0,corrected,b,t\n"), "line 3: frame 0 appears twice (first on line 2)"),
            ("frame,source,who,when\n0,generated,a,t\n".to_string(), "line 1: header must be"),
            (String::new(), "empty"),
            (format!("{header}1,generated,a,t\n"), "no row for frame 0"),
        ];
        for (text, expected) in cases {
            fs::write(&table, text).unwrap();
            let message = read_label(&drive, 0).unwrap_err().to_string();
            assert!(message.contains("provenance.csv") && message.contains(expected), "{message}");
        }
        fs::write(&table, format!("{header}1,drawn,b,t\n")).unwrap();
        let err = write_label(&dir, 2, &LabelMap::filled(64, 32, Class::Free), &generated()).unwrap_err();
        assert!(err.to_string().contains("provenance.csv line 2"), "{err}");
        assert!(!dir.join("labels/000002.png").exists(), "nothing is written over a malformed table");
    }
}
