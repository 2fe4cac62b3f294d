//! KITTI raw drives (`<date>/<date>_drive_XXXX_sync/`): left colour camera `image_02`, OXTS
//! poses, Velodyne HDL-64 scans and the three calibration files.
//!
//! Decisions, since KITTI and this project's conventions differ:
//! - Poses follow the devkit's `convertOxtsToPose`: Mercator with the scale of the first
//!   latitude on a sphere of radius 6 378 137 m, R = Rz(yaw) Ry(pitch) Rx(roll). Positions are
//!   taken relative to the first fix and orientations stay absolute (OXTS yaw is
//!   counter-clockwise from east), so the map frame is ENU with its origin at the first fix
//!   (`map_origin`) and z = 0 on the ground below it. Over a few km this sphere differs from the
//!   WGS84 tangent plane of `GeoOrigin::to_enu` by up to ~0.4 % of the distance to the origin.
//! - The vehicle frame is the IMU frame (x forward, y left, z up, as REP-103) moved down by
//!   [`IMU_HEIGHT_M`] to the ground; the KITTI IMU sits roughly above the rear axle.
//! - Times are seconds since the first camera timestamp; GPS fixes use the OXTS timestamps on
//!   the same clock (so the first may be a few milliseconds negative). `fix_quality` is the
//!   OXTS `posmode` field.
//! - KITTI has no planned route: the route is the driven track (the vehicle positions).

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Point2, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::native::{check_count, numbered_files};
use super::store::Store;
use super::{Drive, DriveError, DriveMeta, GpsFix, TimedPose, frame, meta::VehicleMeta};
use crate::geometry::{Camera, Intrinsics, Laser, Pose3};
use crate::map::GeoOrigin;

/// Height of the KITTI OXTS IMU above the ground (KITTI setup sheet: 0.93 m).
const IMU_HEIGHT_M: f64 = 0.93;
/// Earth radius the devkit's Mercator projection uses.
const EARTH_RADIUS_M: f64 = 6_378_137.0;
/// Digits in KITTI file names (`0000000000.png`).
const KITTI_DIGITS: usize = 10;
/// Fields in one OXTS line.
const OXTS_FIELDS: usize = 30;
/// Index of `posmode` in an OXTS line.
const OXTS_POSMODE: usize = 27;
/// Frame period when a drive has a single frame (KITTI records at 10 Hz).
const NOMINAL_PERIOD_S: f64 = 0.1;
/// The recording car, a VW Passat B6.
const VEHICLE: VehicleMeta = VehicleMeta { width_m: 1.82, length_m: 4.77 };
/// Velodyne HDL-64E: 64 beams from −24.9° to +2°, about 0.18° azimuth steps, 100 m.
const HDL64_BEAMS: usize = 64;
const HDL64_LOWEST_DEG: f64 = -24.9;
const HDL64_HIGHEST_DEG: f64 = 2.0;
const HDL64_AZIMUTH_BINS: usize = 2000;
const HDL64_MAX_RANGE_M: f64 = 100.0;

const CAM_TO_CAM: &str = "calib_cam_to_cam.txt";
const VELO_TO_CAM: &str = "calib_velo_to_cam.txt";
const IMU_TO_VELO: &str = "calib_imu_to_velo.txt";

/// Whether `dir` has the KITTI raw layout.
pub(super) fn looks_like_kitti(dir: &Path) -> bool {
    dir.join("image_02").is_dir() && dir.join("oxts").is_dir()
}

/// Reads and validates a KITTI raw drive folder.
pub(super) fn load(dir: &Path) -> Result<Drive, DriveError> {
    let store = Store::Folder(dir.to_path_buf());
    let (camera, laser) = calibration(dir)?;

    let frames = required_sequence(&store, "image_02/data", "png", "left colour camera images")?;
    if frames.is_empty() {
        return Err(DriveError::Layout {
            path: store.path("image_02/data"),
            message: "no images: a drive needs at least one frame".into(),
        });
    }
    let image_times = timestamps(&store, "image_02/timestamps.txt")?;
    check_count(
        &store,
        "image_02/timestamps.txt",
        image_times.len(),
        "timestamps",
        frames.len(),
        "images in image_02/data",
    )?;
    let oxts = required_sequence(&store, "oxts/data", "txt", "OXTS poses")?;
    check_count(&store, "oxts/data", oxts.len(), "OXTS files", frames.len(), "images in image_02/data")?;
    let oxts_times = timestamps(&store, "oxts/timestamps.txt")?;
    check_count(&store, "oxts/timestamps.txt", oxts_times.len(), "timestamps", oxts.len(), "files in oxts/data")?;
    let scans = numbered_files(&store, "velodyne_points/data", KITTI_DIGITS, &["bin"])?;
    if let Some(scans) = &scans {
        check_count(&store, "velodyne_points/data", scans.len(), "scans", frames.len(), "images in image_02/data")?;
    }

    let records = oxts.iter().map(|key| oxts_record(&store, key)).collect::<Result<Vec<_>, _>>()?;
    let start_ns = image_times[0];
    let seconds = |ns: i64| (ns - start_ns) as f64 * 1e-9;
    let poses: Vec<TimedPose> = vehicle_poses(&records)
        .into_iter()
        .zip(&image_times)
        .map(|(pose, &ns)| TimedPose { t_s: seconds(ns), pose })
        .collect();
    let gps = records
        .iter()
        .zip(&oxts_times)
        .map(|(r, &ns)| GpsFix { t_s: seconds(ns), lat_deg: r.lat_deg, lon_deg: r.lon_deg, fix_quality: r.posmode })
        .collect();
    let mut route: Vec<Point2<f64>> = poses.iter().map(|p| p.pose.to_pose2().position()).collect();
    if route.len() == 1 {
        route.push(route[0]);
    }

    let first_path = store.path(&frames[0]);
    let size = frame::dimensions(&store.read_required(&frames[0], "camera image")?, &first_path)?;
    frame::check_size(&first_path, size, (camera.width(), camera.height()))?;

    let name = dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into_owned());
    let frame_period_s = match poses.as_slice() {
        [first, .., last] => (last.t_s - first.t_s) / (poses.len() - 1) as f64,
        _ => NOMINAL_PERIOD_S,
    };
    let meta = DriveMeta::new(
        &name,
        frame_period_s,
        &camera,
        &laser,
        VEHICLE,
        GeoOrigin { lat_deg: records[0].lat_deg, lon_deg: records[0].lon_deg },
    );
    Ok(Drive { store, meta, camera, laser, poses, gps, route, frames, scans })
}

/// A numbered KITTI folder that must exist.
fn required_sequence(store: &Store, dir: &str, extension: &str, what: &str) -> Result<Vec<String>, DriveError> {
    numbered_files(store, dir, KITTI_DIGITS, &[extension])?
        .ok_or_else(|| DriveError::Missing { path: store.path(dir), what: what.to_string() })
}

/// The fields of an OXTS line the drive uses.
struct OxtsRecord {
    lat_deg: f64,
    lon_deg: f64,
    alt_m: f64,
    roll_rad: f64,
    pitch_rad: f64,
    yaw_rad: f64,
    posmode: u8,
}

fn oxts_record(store: &Store, key: &str) -> Result<OxtsRecord, DriveError> {
    let path = store.path(key);
    let bytes = store.read_required(key, "OXTS record")?;
    let text = String::from_utf8_lossy(&bytes);
    let (line, values) = text
        .lines()
        .enumerate()
        .find(|(_, l)| !l.trim().is_empty())
        .ok_or_else(|| DriveError::in_file(path.clone(), "empty OXTS file"))?;
    let line = line + 1;
    let fields = numbers(values, &path, line, "OXTS record")?;
    if fields.len() != OXTS_FIELDS {
        return Err(DriveError::at_line(
            path,
            line,
            format!("expected {OXTS_FIELDS} numbers (lat lon alt roll pitch yaw …), found {}", fields.len()),
        ));
    }
    let names = ["lat", "lon", "alt", "roll", "pitch", "yaw"];
    for (name, v) in names.iter().zip(&fields) {
        if !v.is_finite() {
            return Err(DriveError::at_line(path, line, format!("{name} is {v}")));
        }
    }
    if fields[0].abs() >= 90.0 || fields[1].abs() > 180.0 {
        return Err(DriveError::at_line(
            path,
            line,
            format!("({}, {}) is not a latitude/longitude in degrees", fields[0], fields[1]),
        ));
    }
    let posmode = fields[OXTS_POSMODE];
    Ok(OxtsRecord {
        lat_deg: fields[0],
        lon_deg: fields[1],
        alt_m: fields[2],
        roll_rad: fields[3],
        pitch_rad: fields[4],
        yaw_rad: fields[5],
        posmode: if (0.0..=255.0).contains(&posmode) { posmode as u8 } else { 0 },
    })
}

/// Vehicle poses from OXTS records (devkit `convertOxtsToPose`, see the module comment).
fn vehicle_poses(records: &[OxtsRecord]) -> Vec<Pose3> {
    let Some(first) = records.first() else {
        return Vec::new();
    };
    let scale = first.lat_deg.to_radians().cos();
    let mercator = |r: &OxtsRecord| {
        Vector3::new(
            scale * EARTH_RADIUS_M * r.lon_deg.to_radians(),
            scale * EARTH_RADIUS_M * (std::f64::consts::PI * (90.0 + r.lat_deg) / 360.0).tan().ln(),
            r.alt_m,
        )
    };
    // The map origin is the ground below the first fix.
    let origin = mercator(first) - Vector3::new(0.0, 0.0, IMU_HEIGHT_M);
    records
        .iter()
        .map(|r| {
            let rotation = UnitQuaternion::from_euler_angles(r.roll_rad, r.pitch_rad, r.yaw_rad);
            let imu = mercator(r) - origin;
            let ground = imu + rotation * Vector3::new(0.0, 0.0, -IMU_HEIGHT_M);
            Pose3 {
                x_m: ground.x,
                y_m: ground.y,
                z_m: ground.z,
                yaw_rad: r.yaw_rad,
                pitch_rad: r.pitch_rad,
                roll_rad: r.roll_rad,
            }
        })
        .collect()
}

/// Timestamps ("2011-09-26 13:02:25.964389445", one a line) as nanoseconds since 1970,
/// strictly increasing.
fn timestamps(store: &Store, key: &str) -> Result<Vec<i64>, DriveError> {
    let path = store.path(key);
    let bytes = store.read_required(key, "timestamps")?;
    let text = String::from_utf8_lossy(&bytes);
    let mut times: Vec<i64> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let ns = parse_timestamp(line).ok_or_else(|| {
            DriveError::at_line(
                path.clone(),
                i + 1,
                format!("cannot read timestamp {line:?}: expected YYYY-MM-DD HH:MM:SS.fffffffff"),
            )
        })?;
        if times.last().is_some_and(|&previous| ns <= previous) {
            return Err(DriveError::at_line(
                path,
                i + 1,
                format!("timestamp {line} is not after the previous line's (times must strictly increase)"),
            ));
        }
        times.push(ns);
    }
    Ok(times)
}

/// Nanoseconds since 1970-01-01 of a KITTI timestamp.
fn parse_timestamp(text: &str) -> Option<i64> {
    let (date, time) = text.split_once(' ')?;
    let mut ymd = date.split('-').map(|p| p.parse::<i64>().ok());
    let (year, month, day) = (ymd.next()??, ymd.next()??, ymd.next()??);
    let mut hms = time.trim().split(':');
    let (hour, minute, second) = (hms.next()?, hms.next()?, hms.next()?);
    if ymd.next().is_some() || hms.next().is_some() {
        return None;
    }
    let (whole, fraction) = second.split_once('.').unwrap_or((second, ""));
    let (hour, minute, whole): (i64, i64, i64) = (hour.parse().ok()?, minute.parse().ok()?, whole.parse().ok()?);
    if !(1..=12).contains(&month)
        || !(1..=31).contains(&day)
        || !(0..24).contains(&hour)
        || !(0..60).contains(&minute)
        || !(0..=60).contains(&whole)
        || fraction.len() > 9
        || !fraction.bytes().all(|b| b.is_ascii_digit())
    {
        return None;
    }
    let nanos: i64 = format!("{fraction:0<9}").parse().ok()?;
    let seconds = days_from_civil(year, month, day) * 86_400 + hour * 3600 + minute * 60 + whole;
    seconds.checked_mul(1_000_000_000)?.checked_add(nanos)
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's algorithm).
fn days_from_civil(year: i64, month: i64, day: i64) -> i64 {
    let y = if month <= 2 { year - 1 } else { year };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (month + 9) % 12;
    let doy = (153 * mp + 2) / 5 + day - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Whitespace-separated numbers of one line.
fn numbers(text: &str, path: &Path, line: usize, what: &str) -> Result<Vec<f64>, DriveError> {
    text.split_whitespace()
        .map(|t| {
            t.parse()
                .map_err(|_| DriveError::at_line(path.to_path_buf(), line, format!("{what}: {t:?} is not a number")))
        })
        .collect()
}

/// A KITTI calibration file: `key: numbers` lines.
struct CalibFile {
    path: PathBuf,
    /// Key → (1-based line, text after the colon).
    entries: BTreeMap<String, (usize, String)>,
}

impl CalibFile {
    /// Finds `name` in the drive folder or its parent (where KITTI puts it) and reads it.
    fn find(dir: &Path, name: &str) -> Result<Self, DriveError> {
        let here = dir.join(name);
        let parent = dir.parent().map(|p| p.join(name));
        let path = if here.is_file() {
            here
        } else {
            match parent {
                Some(p) if p.is_file() => p,
                _ => {
                    return Err(DriveError::Missing {
                        path: parent.unwrap_or(here),
                        what: format!("KITTI calibration {name}, looked for in the drive folder and its parent"),
                    });
                }
            }
        };
        let bytes = fs::read(&path).map_err(|e| DriveError::io(&path, e))?;
        let entries = String::from_utf8_lossy(&bytes)
            .lines()
            .enumerate()
            .filter_map(|(i, l)| l.split_once(':').map(|(k, v)| (k.trim().to_string(), (i + 1, v.to_string()))))
            .collect();
        Ok(Self { path, entries })
    }

    /// The `n` numbers under `key`.
    fn values(&self, key: &str, n: usize) -> Result<Vec<f64>, DriveError> {
        let (line, text) =
            self.entries.get(key).ok_or_else(|| DriveError::in_file(self.path.clone(), format!("no {key} entry")))?;
        let values = numbers(text, &self.path, *line, key)?;
        if values.len() != n || values.iter().any(|v| !v.is_finite()) {
            return Err(DriveError::at_line(
                self.path.clone(),
                *line,
                format!("{key} needs {n} finite numbers, found {}", text.split_whitespace().count()),
            ));
        }
        Ok(values)
    }

    /// A 3 × 3 rotation stored row-major under `key`.
    fn rotation(&self, key: &str) -> Result<UnitQuaternion<f64>, DriveError> {
        let m = Matrix3::from_row_slice(&self.values(key, 9)?);
        let orthonormal = (m.transpose() * m - Matrix3::identity()).norm() < 1e-3;
        if !orthonormal || m.determinant() <= 0.0 {
            let line = self.entries.get(key).map(|(l, _)| *l);
            return Err(DriveError::Parse {
                path: self.path.clone(),
                line,
                message: format!("{key} is not a rotation matrix"),
            });
        }
        Ok(UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&m)))
    }

    /// The rigid transform of the `R` and `T` entries.
    fn rigid(&self) -> Result<Isometry3<f64>, DriveError> {
        let t = self.values("T", 3)?;
        Ok(Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), self.rotation("R")?))
    }
}

/// Camera (image_02) and laser calibration in the vehicle frame.
fn calibration(dir: &Path) -> Result<(Camera, Laser), DriveError> {
    let cam_to_cam = CalibFile::find(dir, CAM_TO_CAM)?;
    let velo_to_cam = CalibFile::find(dir, VELO_TO_CAM)?;
    let imu_to_velo = CalibFile::find(dir, IMU_TO_VELO)?;

    let p = cam_to_cam.values("P_rect_02", 12)?;
    let size = cam_to_cam.values("S_rect_02", 2)?;
    let pixels = |v: f64| (v.is_finite() && v >= 1.0 && v <= f64::from(u32::MAX)).then(|| v.round() as u32);
    let (Some(width), Some(height)) = (pixels(size[0]), pixels(size[1])) else {
        return Err(DriveError::in_file(cam_to_cam.path.clone(), "S_rect_02 is not an image size"));
    };
    let intrinsics = Intrinsics { fx: p[0], fy: p[5], cx: p[2], cy: p[6], width, height };
    // P_rect_02 = K [I | t]: t is camera 2's offset from the rectified camera 0 (the baseline).
    let tz = p[11];
    let ty = (p[7] - intrinsics.cy * tz) / intrinsics.fy;
    let tx = (p[3] - intrinsics.cx * tz) / intrinsics.fx;
    let cam2_from_rect0 = Isometry3::translation(tx, ty, tz);
    let rect0_from_cam0 = Isometry3::from_parts(Translation3::identity(), cam_to_cam.rotation("R_rect_00")?);
    let cam0_from_velo = velo_to_cam.rigid()?;
    let velo_from_imu = imu_to_velo.rigid()?;
    let vehicle_from_imu = Isometry3::translation(0.0, 0.0, IMU_HEIGHT_M);

    let cam2_from_imu = cam2_from_rect0 * rect0_from_cam0 * cam0_from_velo * velo_from_imu;
    let vehicle_from_cam2 = vehicle_from_imu * cam2_from_imu.inverse();
    let vehicle_from_velo = vehicle_from_imu * velo_from_imu.inverse();

    let camera = Camera::new(intrinsics, vehicle_from_cam2).map_err(|source| DriveError::Calibration {
        path: cam_to_cam.path.clone(),
        what: "image_02 camera",
        source,
    })?;
    let step = (HDL64_HIGHEST_DEG - HDL64_LOWEST_DEG) / (HDL64_BEAMS - 1) as f64;
    let elevations = (0..HDL64_BEAMS).map(|i| (HDL64_LOWEST_DEG + step * i as f64).to_radians()).collect();
    let laser = Laser::new(vehicle_from_velo, elevations, HDL64_AZIMUTH_BINS, HDL64_MAX_RANGE_M)
        .map_err(|source| DriveError::Calibration { path: imu_to_velo.path.clone(), what: "velodyne", source })?;
    Ok((camera, laser))
}

#[cfg(test)]
mod tests {
    use super::super::LaserScan;
    use super::*;
    use nalgebra::Point3;

    const LAT0: f64 = 49.011;
    const LON0: f64 = 8.4235;
    const ALT0: f64 = 112.0;

    /// Writes a two-frame KITTI drive (real 2011-09-26 extrinsics, tiny rectified images)
    /// under `root/2011_09_26/` and returns the drive folder.
    fn write_kitti(root: &Path) -> PathBuf {
        let date = root.join("2011_09_26");
        let dir = date.join("2011_09_26_drive_0001_sync");
        for sub in ["image_02/data", "oxts/data", "velodyne_points/data"] {
            fs::create_dir_all(dir.join(sub)).unwrap();
        }
        fs::write(
            date.join(CAM_TO_CAM),
            "calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\n\
             S_rect_02: 4.800000e+01 1.600000e+01\n\
             R_rect_00: 9.999239e-01 9.837760e-03 -7.445048e-03 -9.869795e-03 9.999421e-01 -4.278459e-03 7.402527e-03 4.351614e-03 9.999631e-01\n\
             P_rect_02: 3.000000e+01 0.000000e+00 2.400000e+01 1.800000e+00 0.000000e+00 3.000000e+01 6.000000e+00 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00\n",
        )
        .unwrap();
        fs::write(
            date.join(VELO_TO_CAM),
            "calib_time: 15-Mar-2012 11:37:16\n\
             R: 7.533745e-03 -9.999714e-01 -6.166020e-04 1.480249e-02 7.280733e-04 -9.998902e-01 9.998621e-01 7.523790e-03 1.480755e-02\n\
             T: -4.069766e-03 -7.631618e-02 -2.717806e-01\n\
             delta_f: 0.000000e+00 0.000000e+00\ndelta_c: 0.000000e+00 0.000000e+00\n",
        )
        .unwrap();
        fs::write(
            date.join(IMU_TO_VELO),
            "calib_time: 25-May-2012 16:47:16\n\
             R: 9.999976e-01 7.553071e-04 -2.035826e-03 -7.854027e-04 9.998898e-01 -1.482298e-02 2.024406e-03 1.482454e-02 9.998881e-01\n\
             T: -8.086759e-01 3.195559e-01 -7.997231e-01\n",
        )
        .unwrap();
        // Second fix 10 m north and 5 m east of the first (sphere of the devkit's radius).
        let dlat = (10.0 / EARTH_RADIUS_M).to_degrees();
        let dlon = (5.0 / (EARTH_RADIUS_M * LAT0.to_radians().cos())).to_degrees();
        for (i, (lat, lon, alt)) in [(LAT0, LON0, ALT0), (LAT0 + dlat, LON0 + dlon, ALT0 + 0.5)].into_iter().enumerate()
        {
            let mut fields = vec![format!("{lat}"), format!("{lon}"), format!("{alt}")];
            fields.extend(["0.01", "0.02", "1.2"].map(String::from));
            fields.extend((6..OXTS_FIELDS).map(|k| if k == OXTS_POSMODE { "4".into() } else { "0.5".into() }));
            fs::write(dir.join(format!("oxts/data/{i:010}.txt")), fields.join(" ") + "\n").unwrap();
            image::RgbImage::from_pixel(48, 16, image::Rgb([10, 20, 30 + i as u8]))
                .save(dir.join(format!("image_02/data/{i:010}.png")))
                .unwrap();
            let scan = LaserScan::Points(vec![Default::default(); 2 + i]);
            fs::write(dir.join(format!("velodyne_points/data/{i:010}.bin")), scan.encode_kitti_bin().unwrap()).unwrap();
        }
        let times = "2011-09-26 13:02:25.964389445\n2011-09-26 13:02:26.068700000\n";
        fs::write(dir.join("image_02/timestamps.txt"), times).unwrap();
        fs::write(dir.join("oxts/timestamps.txt"), "2011-09-26 13:02:25.951199337\n2011-09-26 13:02:26.051230389\n")
            .unwrap();
        dir
    }

    #[test]
    fn timestamps_become_nanoseconds_since_1970() {
        assert_eq!(parse_timestamp("1970-01-01 00:00:00.000000001"), Some(1));
        assert_eq!(parse_timestamp("2000-03-01 00:00:00"), Some(951_868_800_000_000_000));
        assert_eq!(parse_timestamp("2011-09-26 13:02:25.964389445"), Some(1_317_042_145_964_389_445));
        for bad in ["", "2011-09-26", "2011-13-26 13:02:25.9", "2011-09-26 13:02:25.9643894451", "x y"] {
            assert_eq!(parse_timestamp(bad), None, "{bad}");
        }
    }

    #[test]
    fn a_kitti_drive_reads_with_devkit_poses_and_its_calibration() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = write_kitti(tmp.path());
        let drive = Drive::open(&dir).unwrap();
        assert_eq!(drive.len(), 2);
        assert_eq!(drive.meta().name, "2011_09_26_drive_0001_sync");
        assert_eq!(drive.meta().map_origin, GeoOrigin { lat_deg: LAT0, lon_deg: LON0 });

        let [a, b] = drive.poses() else { panic!("two poses") };
        assert_eq!(a.t_s, 0.0);
        assert!((b.t_s - 0.104310555).abs() < 1e-9, "{}", b.t_s);
        assert!(a.pose.x_m.abs() < 0.05 && a.pose.y_m.abs() < 0.05 && a.pose.z_m.abs() < 0.01, "{:?}", a.pose);
        let (dx, dy, dz) = (b.pose.x_m - a.pose.x_m, b.pose.y_m - a.pose.y_m, b.pose.z_m - a.pose.z_m);
        assert!((dx - 5.0).abs() < 1e-3 && (dy - 10.0).abs() < 2e-3 && (dz - 0.5).abs() < 1e-6, "{dx} {dy} {dz}");
        assert_eq!((b.pose.yaw_rad, b.pose.pitch_rad, b.pose.roll_rad), (1.2, 0.02, 0.01));
        assert_eq!(drive.route().len(), 2);
        assert!(drive.gps()[0].t_s < 0.0 && drive.gps()[1].fix_quality == 4);

        let i = drive.camera().intrinsics();
        assert_eq!((i.fx, i.fy, i.cx, i.cy, i.width, i.height), (30.0, 30.0, 24.0, 6.0, 48, 16));
        // The camera sits ~1.65 m above the ground looking forward; the HDL-64 at ~1.73 m.
        let c = drive.camera().centre();
        assert!((c.z - 1.65).abs() < 0.02 && c.x > 0.0, "{c}");
        let forward = drive.camera().vehicle_from_camera() * Point3::new(0.0, 0.0, 1.0) - c;
        assert!((forward - Vector3::x()).norm() < 0.03, "{forward}");
        // Camera 2 is 6 cm left of camera 0 (P_rect_02 baseline 1.8 / 30 px).
        let cam0 = drive.camera().vehicle_from_camera() * Point3::new(0.06, 0.0, 0.0);
        assert!((cam0.y - (c.y - 0.06)).abs() < 0.005, "{cam0} {c}");
        let v = drive.laser().vehicle_from_laser().translation.vector;
        assert!((v.z - 1.73).abs() < 0.01 && (v.x - 0.81).abs() < 0.02, "{v}");
        assert_eq!(drive.laser().beam_elevations_rad().len(), 64);

        assert_eq!(drive.frame_image(1).unwrap().get_pixel(0, 0).0, [10, 20, 31]);
        assert_eq!(drive.laser_scan(1).unwrap(), Some(LaserScan::Points(vec![Default::default(); 3])));
    }

    #[test]
    fn calibration_files_in_the_drive_folder_are_found_too() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = write_kitti(tmp.path());
        for name in [CAM_TO_CAM, VELO_TO_CAM, IMU_TO_VELO] {
            fs::rename(dir.parent().unwrap().join(name), dir.join(name)).unwrap();
        }
        assert!(Drive::open_kitti(&dir).is_ok());
    }

    #[test]
    fn a_missing_calibration_file_is_named() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = write_kitti(tmp.path());
        fs::remove_file(dir.parent().unwrap().join(VELO_TO_CAM)).unwrap();
        let msg = Drive::open(&dir).unwrap_err().to_string();
        assert!(msg.contains("calib_velo_to_cam.txt: not found"), "{msg}");
    }

    #[test]
    fn bad_kitti_files_are_named_with_their_line() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = write_kitti(tmp.path());
        let oxts = dir.join("oxts/data/0000000001.txt");
        fs::write(&oxts, "49.0 8.4 112 0 0 0\n").unwrap();
        let msg = Drive::open(&dir).unwrap_err().to_string();
        assert!(msg.contains("0000000001.txt line 1: expected 30 numbers"), "{msg}");

        let dir = write_kitti(&tmp.path().join("b"));
        fs::write(dir.join("image_02/timestamps.txt"), "2011-09-26 13:02:25.9\n2011-09-26 13:02:25.1\n").unwrap();
        let msg = Drive::open(&dir).unwrap_err().to_string();
        assert!(msg.contains("image_02/timestamps.txt line 2: timestamp"), "{msg}");

        let dir = write_kitti(&tmp.path().join("c"));
        let calib = dir.parent().unwrap().join(CAM_TO_CAM);
        let text = fs::read_to_string(&calib).unwrap().replace("S_rect_02: 4.800000e+01 ", "S_rect_02: ");
        fs::write(&calib, text).unwrap();
        let msg = Drive::open(&dir).unwrap_err().to_string();
        assert!(msg.contains("calib_cam_to_cam.txt line 3: S_rect_02 needs 2 finite numbers, found 1"), "{msg}");

        let dir = write_kitti(&tmp.path().join("d"));
        fs::remove_file(dir.join("velodyne_points/data/0000000001.bin")).unwrap();
        let msg = Drive::open(&dir).unwrap_err().to_string();
        assert!(msg.contains("velodyne_points/data: 1 scans but 2 images"), "{msg}");
    }
}
