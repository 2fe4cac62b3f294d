//! Writing a native drive atomically: everything goes into a hidden sibling folder that
//! `finish` renames onto the target, so a killed writer never leaves a half drive behind.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use image::RgbImage;
use image::codecs::jpeg::JpegEncoder;
use nalgebra::Point2;

use super::{DriveError, DriveMeta, GpsFix, LaserScan, TimedPose, frame, tables};
use crate::fsio::sync_dir;
use crate::geometry::{Camera, Laser};

/// JPEG quality unless [`DriveWriter::set_jpeg_quality`] says otherwise.
const DEFAULT_JPEG_QUALITY: u8 = 90;
/// Native file names have six digits.
const MAX_FRAMES: usize = 1_000_000;

/// Writes one native drive folder frame by frame.
#[derive(Debug)]
pub struct DriveWriter {
    dir: PathBuf,
    partial: PathBuf,
    meta: DriveMeta,
    camera: Camera,
    laser: Laser,
    jpeg_quality: u8,
    poses: Vec<TimedPose>,
    gps: Vec<GpsFix>,
    /// Whether frames carry laser scans; set by the first frame.
    with_laser: Option<bool>,
    /// Set once the partial folder has become `dir`.
    finished: bool,
}

impl DriveWriter {
    /// Starts a drive at `dir`, which must not exist or be empty; files go into the sibling
    /// `.<name>.partial-<pid>` until [`DriveWriter::finish`].
    pub fn create(dir: &Path, meta: &DriveMeta) -> Result<Self, DriveError> {
        let (camera, laser) = meta.validate(&dir.join("drive.toml"))?;
        match fs::read_dir(dir) {
            Ok(mut entries) => {
                if entries.next().is_some() {
                    return Err(DriveError::TargetNotEmpty { path: dir.to_path_buf() });
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(DriveError::io(dir, e)),
        }
        let name = dir.file_name().ok_or_else(|| DriveError::Invalid {
            path: dir.to_path_buf(),
            message: "a drive folder needs a name".into(),
        })?;
        let parent = match dir.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        fs::create_dir_all(parent).map_err(|e| DriveError::io(parent, e))?;
        let partial = parent.join(format!(".{}.partial-{}", name.to_string_lossy(), std::process::id()));
        // A leftover from a killed writer that had the same process id.
        if partial.exists() {
            fs::remove_dir_all(&partial).map_err(|e| DriveError::io(&partial, e))?;
        }
        fs::create_dir(&partial).map_err(|e| DriveError::io(&partial, e))?;
        let writer = Self {
            dir: dir.to_path_buf(),
            partial,
            meta: meta.clone(),
            camera,
            laser,
            jpeg_quality: DEFAULT_JPEG_QUALITY,
            poses: Vec::new(),
            gps: Vec::new(),
            with_laser: None,
            finished: false,
        };
        let frames = writer.partial.join("frames");
        fs::create_dir(&frames).map_err(|e| DriveError::io(&frames, e))?;
        Ok(writer)
    }

    /// Sets the JPEG quality (1–100) of the frames pushed from now on.
    pub fn set_jpeg_quality(&mut self, q: u8) {
        self.jpeg_quality = q.clamp(1, 100);
    }

    /// Appends a frame: `frames/NNNNNN.jpg` and, when given, `laser/NNNNNN.png` (range image)
    /// or `laser/NNNNNN.bin` (points). Either every frame has a scan or none has.
    pub fn push_frame(
        &mut self,
        pose: TimedPose,
        image: &RgbImage,
        laser: Option<&LaserScan>,
    ) -> Result<(), DriveError> {
        let index = self.poses.len();
        let image_key = format!("frames/{index:06}.jpg");
        let invalid = |key: &str, message: String| DriveError::Invalid { path: self.dir.join(key), message };
        if index >= MAX_FRAMES {
            return Err(invalid(&image_key, format!("a drive holds at most {MAX_FRAMES} frames")));
        }
        pose.pose.validate().map_err(|e| invalid("poses.csv", format!("frame {index}: {e}")))?;
        check_time(self.poses.last().map(|p| p.t_s), pose.t_s)
            .map_err(|m| invalid("poses.csv", format!("frame {index}: {m}")))?;
        frame::check_size(&self.dir.join(&image_key), image.dimensions(), (self.camera.width(), self.camera.height()))?;
        let with_laser = *self.with_laser.get_or_insert(laser.is_some());
        if with_laser != laser.is_some() {
            return Err(invalid(
                "laser",
                format!(
                    "frame {index} {} a laser scan but frame 0 {}",
                    if laser.is_some() { "has" } else { "lacks" },
                    if with_laser { "had one" } else { "had none" }
                ),
            ));
        }
        let scan = match laser {
            Some(scan) => {
                let (key, bytes) = match scan {
                    LaserScan::RangeImage { .. } => (format!("laser/{index:06}.png"), scan.encode_png()),
                    LaserScan::Points(_) => (format!("laser/{index:06}.bin"), scan.encode_kitti_bin()),
                };
                let path = self.dir.join(&key);
                scan.check_layout(&self.laser, &path)?;
                let bytes = bytes.map_err(|e| match e {
                    DriveError::Laser { message, .. } => DriveError::Laser { path: path.clone(), message },
                    other => other,
                })?;
                Some((key, bytes))
            }
            None => None,
        };

        let quality = self.jpeg_quality;
        self.write_file(&image_key, |file| {
            JpegEncoder::new_with_quality(file, quality).encode_image(image).map_err(std::io::Error::other)
        })?;
        if let Some((key, bytes)) = scan {
            if index == 0 {
                let dir = self.partial.join("laser");
                fs::create_dir(&dir).map_err(|e| DriveError::io(&dir, e))?;
            }
            self.write_file(&key, |file| file.write_all(&bytes))?;
        }
        self.poses.push(pose);
        Ok(())
    }

    /// Appends a GPS fix; fixes must be finite, in range and strictly increasing in time.
    pub fn push_gps(&mut self, fix: GpsFix) -> Result<(), DriveError> {
        let invalid = |message: String| DriveError::Invalid {
            path: self.dir.join("gps.csv"),
            message: format!("fix {}: {message}", self.gps.len()),
        };
        if !(fix.lat_deg.abs() <= 90.0 && fix.lon_deg.abs() <= 180.0) {
            return Err(invalid(format!("({}, {}) is not a latitude/longitude in degrees", fix.lat_deg, fix.lon_deg)));
        }
        check_time(self.gps.last().map(|f| f.t_s), fix.t_s).map_err(invalid)?;
        self.gps.push(fix);
        Ok(())
    }

    /// Writes `drive.toml`, `poses.csv`, `gps.csv` and `route.csv`, flushes everything to disk
    /// and renames the finished folder onto the target, whose path it returns.
    pub fn finish(mut self, route: &[Point2<f64>]) -> Result<PathBuf, DriveError> {
        if self.poses.is_empty() {
            return Err(DriveError::Invalid {
                path: self.dir.join("poses.csv"),
                message: "no frames were pushed; a drive needs at least one".into(),
            });
        }
        tables::check_route(route, &self.dir.join("route.csv"))?;
        let toml = self.meta.to_toml().map_err(|e| DriveError::Invalid {
            path: self.dir.join("drive.toml"),
            message: format!("cannot encode the metadata: {e}"),
        })?;
        let texts = [
            ("drive.toml", toml),
            ("poses.csv", tables::poses_csv(&self.poses)),
            ("gps.csv", tables::gps_csv(&self.gps)),
            ("route.csv", tables::route_csv(route)),
        ];
        for (key, text) in texts {
            self.write_file(key, |file| file.write_all(text.as_bytes()))?;
        }
        for sub in ["frames", "laser"] {
            let dir = self.partial.join(sub);
            if dir.exists() {
                sync_dir(&dir).map_err(|e| DriveError::io(&dir, e))?;
            }
        }
        sync_dir(&self.partial).map_err(|e| DriveError::io(&self.partial, e))?;
        // `create` allowed an existing empty target; it must still be empty to be replaced.
        if self.dir.exists() {
            fs::remove_dir(&self.dir).map_err(|e| DriveError::io(&self.dir, e))?;
        }
        fs::rename(&self.partial, &self.dir).map_err(|e| DriveError::io(&self.dir, e))?;
        self.finished = true;
        if let Some(parent) = self.dir.parent().filter(|p| !p.as_os_str().is_empty()) {
            sync_dir(parent).map_err(|e| DriveError::io(parent, e))?;
        }
        Ok(self.dir.clone())
    }

    /// Writes one file inside the partial folder and flushes it to disk.
    fn write_file(
        &self,
        key: &str,
        write: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
    ) -> Result<(), DriveError> {
        let path = self.partial.join(key);
        let result = (|| {
            let mut file = BufWriter::new(File::create(&path)?);
            write(&mut file)?;
            file.into_inner().map_err(|e| e.into_error())?.sync_all()
        })();
        result.map_err(|e| DriveError::io(&path, e))
    }
}

impl Drop for DriveWriter {
    fn drop(&mut self) {
        if !self.finished {
            let _ = fs::remove_dir_all(&self.partial);
        }
    }
}

/// Errors unless `t_s` is finite and after `previous`.
fn check_time(previous: Option<f64>, t_s: f64) -> Result<(), String> {
    if !t_s.is_finite() {
        return Err(format!("t_s {t_s} is not finite"));
    }
    match previous {
        Some(p) if t_s <= p => Err(format!("t_s {t_s} is not after the previous {p} (times must strictly increase)")),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::super::Drive;
    use super::super::fixture::{self, FRAMES, write_drive};
    use super::*;

    #[test]
    fn a_written_drive_reads_back_within_jpeg_tolerance_and_exact_poses() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = write_drive(&tmp.path().join("drive"));
        let drive = Drive::open(&dir).unwrap();
        assert_eq!(drive.meta(), &fixture::meta());
        assert_eq!(drive.len(), FRAMES);
        assert_eq!(drive.camera(), &fixture::camera());
        assert_eq!(drive.laser(), &fixture::laser());
        assert_eq!(drive.route(), fixture::route().as_slice());
        assert_eq!(drive.gps().len(), 2);
        for i in 0..FRAMES {
            assert_eq!(drive.poses()[i], fixture::pose(i));
            let image = drive.frame_image(i).unwrap();
            let worst =
                image.as_raw().iter().zip(fixture::image(i).as_raw()).map(|(a, b)| a.abs_diff(*b)).max().unwrap();
            assert!(worst <= 12, "frame {i}: JPEG error {worst}");
            assert_eq!(drive.laser_scan(i).unwrap(), Some(fixture::scan(i)));
        }
        let names: Vec<_> = fs::read_dir(tmp.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, ["drive"], "no partial folder is left behind");
    }

    #[test]
    fn a_writer_dropped_before_finish_leaves_nothing() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("drive");
        let mut writer = DriveWriter::create(&dir, &fixture::meta()).unwrap();
        writer.push_frame(fixture::pose(0), &fixture::image(0), None).unwrap();
        assert!(!dir.exists());
        drop(writer);
        assert!(!dir.exists());
        assert_eq!(fs::read_dir(tmp.path()).unwrap().count(), 0);
    }

    #[test]
    fn a_non_empty_target_is_refused_and_an_empty_one_is_filled() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("drive");
        fs::create_dir(&dir).unwrap();
        fs::write(dir.join("keep.txt"), "mine").unwrap();
        let err = DriveWriter::create(&dir, &fixture::meta()).unwrap_err();
        assert!(err.to_string().contains("exists and is not empty"), "{err}");
        assert_eq!(fs::read(dir.join("keep.txt")).unwrap(), b"mine");
        fs::remove_file(dir.join("keep.txt")).unwrap();
        assert_eq!(write_drive(&dir), dir);
        assert!(Drive::open(&dir).is_ok());
    }

    #[test]
    fn bad_frames_are_refused_before_anything_is_written() {
        let tmp = tempfile::tempdir().unwrap();
        let mut writer = DriveWriter::create(&tmp.path().join("d"), &fixture::meta()).unwrap();
        let small = RgbImage::new(8, 8);
        let err = writer.push_frame(fixture::pose(0), &small, None).unwrap_err();
        assert!(err.to_string().contains("frames/000000.jpg: image is 8×8"), "{err}");
        writer.push_frame(fixture::pose(1), &fixture::image(0), None).unwrap();
        let err = writer.push_frame(fixture::pose(0), &fixture::image(0), None).unwrap_err();
        assert!(err.to_string().contains("poses.csv: frame 1: t_s 0 is not after"), "{err}");
        let err = writer.push_frame(fixture::pose(2), &fixture::image(0), Some(&fixture::scan(0))).unwrap_err();
        assert!(err.to_string().contains("frame 1 has a laser scan but frame 0 had none"), "{err}");
        let err = writer.finish(&[Point2::new(0.0, 0.0)]).unwrap_err();
        assert!(err.to_string().contains("route.csv: the route needs at least 2 points"), "{err}");
        assert_eq!(fs::read_dir(tmp.path()).unwrap().count(), 0);
    }
}
