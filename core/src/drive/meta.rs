//! `drive.toml`: the drive's metadata and calibration.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{DriveError, FORMAT_VERSION};
use crate::geometry::{Camera, Extrinsic, GeometryError, Intrinsics, Laser};
use crate::map::GeoOrigin;

/// Camera calibration as stored: pinhole intrinsics, image size and the vehicle←camera-optical
/// mounting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraMeta {
    /// Focal length along u, pixels.
    pub fx: f64,
    /// Focal length along v, pixels.
    pub fy: f64,
    /// Principal point u, pixels.
    pub cx: f64,
    /// Principal point v, pixels.
    pub cy: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Camera centre in the vehicle frame, metres.
    pub translation_m: [f64; 3],
    /// Rotation vehicle←camera-optical as a quaternion [w, x, y, z].
    pub rotation_wxyz: [f64; 4],
}

impl CameraMeta {
    /// The validated camera.
    pub fn to_camera(&self) -> Result<Camera, GeometryError> {
        let mount = Extrinsic { translation_m: self.translation_m, rotation_wxyz: self.rotation_wxyz }.to_isometry()?;
        let (fx, fy, cx, cy, width, height) = (self.fx, self.fy, self.cx, self.cy, self.width, self.height);
        Camera::new(Intrinsics { fx, fy, cx, cy, width, height }, mount)
    }
}

impl From<&Camera> for CameraMeta {
    fn from(camera: &Camera) -> Self {
        let i = camera.intrinsics();
        let e = Extrinsic::from_isometry(camera.vehicle_from_camera());
        Self {
            fx: i.fx,
            fy: i.fy,
            cx: i.cx,
            cy: i.cy,
            width: i.width,
            height: i.height,
            translation_m: e.translation_m,
            rotation_wxyz: e.rotation_wxyz,
        }
    }
}

/// Laser calibration as stored: vehicle←laser mounting and the beam layout of the range image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaserMeta {
    /// Laser origin in the vehicle frame, metres.
    pub translation_m: [f64; 3],
    /// Rotation vehicle←laser as a quaternion [w, x, y, z].
    pub rotation_wxyz: [f64; 4],
    /// Beam elevations in range-image row order, radians.
    pub beam_elevations_rad: Vec<f64>,
    /// Azimuth bins (range-image columns) over the full circle.
    pub azimuth_bins: usize,
    /// Maximum range, metres.
    pub max_range_m: f64,
}

impl From<&Laser> for LaserMeta {
    fn from(laser: &Laser) -> Self {
        let e = Extrinsic::from_isometry(laser.vehicle_from_laser());
        Self {
            translation_m: e.translation_m,
            rotation_wxyz: e.rotation_wxyz,
            beam_elevations_rad: laser.beam_elevations_rad().to_vec(),
            azimuth_bins: laser.azimuth_bins(),
            max_range_m: laser.max_range_m(),
        }
    }
}

/// The vehicle's footprint (labels dilate the driven path by the width).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleMeta {
    /// Width, metres.
    pub width_m: f64,
    /// Length, metres.
    pub length_m: f64,
}

/// The content of `drive.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveMeta {
    /// Format version; this build reads [`FORMAT_VERSION`].
    pub format_version: u32,
    /// Human-readable drive name.
    pub name: String,
    /// Nominal time between frames, seconds.
    pub frame_period_s: f64,
    /// Front camera calibration.
    pub camera: CameraMeta,
    /// Laser calibration.
    pub laser: LaserMeta,
    /// Vehicle footprint.
    pub vehicle: VehicleMeta,
    /// Geodetic origin of the map frame.
    pub map_origin: GeoOrigin,
    /// Simulator seed that generated the drive, if simulated.
    #[serde(default, skip_serializing_if = "Option::is_none", with = "seed_text")]
    pub seed: Option<u64>,
    /// Simulator preset that generated the drive, if simulated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// The look the simulator drew for the drive, if it drew one (`sim::appearance::Appearance`
    /// reads it); kept as a table so that reading a drive needs nothing of the simulator.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub appearance: Option<toml::Table>,
}

impl DriveMeta {
    /// Metadata of the current format version with no seed or preset.
    pub fn new(
        name: &str,
        frame_period_s: f64,
        camera: &Camera,
        laser: &Laser,
        vehicle: VehicleMeta,
        map_origin: GeoOrigin,
    ) -> Self {
        Self {
            format_version: FORMAT_VERSION,
            name: name.to_string(),
            frame_period_s,
            camera: camera.into(),
            laser: laser.into(),
            vehicle,
            map_origin,
            seed: None,
            preset: None,
            appearance: None,
        }
    }

    /// The validated camera.
    pub fn camera(&self) -> Result<Camera, GeometryError> {
        self.camera.to_camera()
    }

    /// The validated laser.
    pub fn laser(&self) -> Result<Laser, GeometryError> {
        let l = &self.laser;
        let mount = Extrinsic { translation_m: l.translation_m, rotation_wxyz: l.rotation_wxyz }.to_isometry()?;
        Laser::new(mount, l.beam_elevations_rad.clone(), l.azimuth_bins, l.max_range_m)
    }

    /// Checks everything a reader relies on; returns the validated camera and laser. `path`
    /// names `drive.toml` in errors.
    pub(super) fn validate(&self, path: &Path) -> Result<(Camera, Laser), DriveError> {
        let calibration = |what, source| DriveError::Calibration { path: path.to_path_buf(), what, source };
        if self.format_version != FORMAT_VERSION {
            return Err(DriveError::UnsupportedVersion {
                path: path.to_path_buf(),
                found: i64::from(self.format_version),
                supported: FORMAT_VERSION,
            });
        }
        for (what, value) in [
            ("frame_period_s", self.frame_period_s),
            ("vehicle.width_m", self.vehicle.width_m),
            ("vehicle.length_m", self.vehicle.length_m),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(DriveError::in_file(
                    path.to_path_buf(),
                    GeometryError::NotPositive { field: what, value }.to_string(),
                ));
            }
        }
        let origin = self.map_origin;
        if !(origin.lat_deg.abs() <= 90.0 && origin.lon_deg.abs() <= 180.0) {
            return Err(DriveError::in_file(
                path.to_path_buf(),
                format!("map_origin ({}, {}) is not a latitude/longitude in degrees", origin.lat_deg, origin.lon_deg),
            ));
        }
        let camera = self.camera().map_err(|e| calibration("camera", e))?;
        let laser = self.laser().map_err(|e| calibration("laser", e))?;
        Ok((camera, laser))
    }

    /// Parses `drive.toml`: the version is checked before the rest so a newer format gets a
    /// version error rather than a confusing field error. `path` names the file in errors.
    pub(super) fn parse(bytes: &[u8], path: &Path) -> Result<Self, DriveError> {
        let text = std::str::from_utf8(bytes)
            .map_err(|e| DriveError::at_line(path.to_path_buf(), line_of(bytes, e.valid_up_to()), "not UTF-8 text"))?;
        let toml_error = |e: toml::de::Error| {
            let message = e.message().trim();
            match e.span() {
                Some(span) => {
                    let message = match field_at(text, span.clone()) {
                        Some(field) => format!("{field}: {message}"),
                        None => message.to_string(),
                    };
                    DriveError::at_line(path.to_path_buf(), line_of(bytes, span.start), message)
                }
                None => DriveError::in_file(path.to_path_buf(), message),
            }
        };
        let table: toml::Table = toml::from_str(text).map_err(toml_error)?;
        match table.get("format_version") {
            None => {
                return Err(DriveError::in_file(path.to_path_buf(), "missing field `format_version`"));
            }
            Some(toml::Value::Integer(v)) if *v != i64::from(FORMAT_VERSION) => {
                return Err(DriveError::UnsupportedVersion {
                    path: path.to_path_buf(),
                    found: *v,
                    supported: FORMAT_VERSION,
                });
            }
            Some(_) => {}
        }
        toml::from_str(text).map_err(toml_error)
    }

    /// The `drive.toml` text.
    pub(super) fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }
}

/// The dotted name of the TOML field an error span points at (toml's messages leave it
/// out): the `key = value` line it lies on, or the `[table]` header it starts at.
fn field_at(text: &str, span: std::ops::Range<usize>) -> Option<String> {
    let start = text.get(..span.start)?.rfind('\n').map_or(0, |i| i + 1);
    let end = text.get(span.start..)?.find('\n').map_or(text.len(), |i| span.start + i);
    let line = text[start..end].trim();
    let table = text[..start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim());
    if line.starts_with('[') {
        return Some(line.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    }
    let (key, _) = line.split_once('=').filter(|_| span.end <= end + 1)?;
    let key = key.trim().trim_matches('"');
    Some(match table {
        Some(table) => format!("{table}.{key}"),
        None => key.to_string(),
    })
}

/// 1-based line of byte offset `at`.
pub(super) fn line_of(bytes: &[u8], at: usize) -> usize {
    1 + bytes[..at.min(bytes.len())].iter().filter(|&&b| b == b'\n').count()
}

/// TOML integers are signed 64-bit, so seeds above `i64::MAX` are stored as decimal strings;
/// both forms are read.
mod seed_text {
    use serde::de::{self, Visitor};
    use serde::{Deserializer, Serializer};
    use std::fmt;

    pub fn serialize<S: Serializer>(seed: &Option<u64>, s: S) -> Result<S::Ok, S::Error> {
        match seed {
            None => s.serialize_none(),
            Some(v) => match i64::try_from(*v) {
                Ok(small) => s.serialize_some(&small),
                Err(_) => s.serialize_some(&v.to_string()),
            },
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<u64>, D::Error> {
        d.deserialize_option(SeedVisitor)
    }

    struct SeedVisitor;

    impl<'de> Visitor<'de> for SeedVisitor {
        type Value = Option<u64>;

        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a non-negative integer or a decimal string")
        }

        fn visit_none<E: de::Error>(self) -> Result<Self::Value, E> {
            Ok(None)
        }

        fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
            d.deserialize_any(self)
        }

        fn visit_i64<E: de::Error>(self, v: i64) -> Result<Self::Value, E> {
            u64::try_from(v).map(Some).map_err(|_| E::custom(format!("seed must be ≥ 0, got {v}")))
        }

        fn visit_u64<E: de::Error>(self, v: u64) -> Result<Self::Value, E> {
            Ok(Some(v))
        }

        fn visit_str<E: de::Error>(self, v: &str) -> Result<Self::Value, E> {
            v.parse().map(Some).map_err(|_| E::custom(format!("seed {v:?} is not a non-negative integer")))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta() -> DriveMeta {
        DriveMeta::new(
            "t",
            0.3,
            &Camera::default_front(),
            &Laser::vlp16(),
            VehicleMeta { width_m: 1.8, length_m: 4.5 },
            GeoOrigin { lat_deg: 48.1, lon_deg: 11.5 },
        )
    }

    #[test]
    fn metadata_round_trips_through_toml_with_any_seed() {
        for seed in [None, Some(7), Some(u64::MAX)] {
            let mut m = meta();
            m.seed = seed;
            m.preset = seed.map(|_| "town".to_string());
            let text = m.to_toml().unwrap();
            let back = DriveMeta::parse(text.as_bytes(), Path::new("drive.toml")).unwrap();
            assert_eq!(back, m);
            let (camera, laser) = back.validate(Path::new("drive.toml")).unwrap();
            assert!(camera.width() == 648 && laser.azimuth_bins() == 1800);
        }
    }

    #[test]
    fn an_appearance_table_round_trips_and_a_drive_toml_without_one_still_reads() {
        let old = meta().to_toml().unwrap();
        assert!(!old.contains("appearance"), "no table is written when there is none");
        let back = DriveMeta::parse(old.as_bytes(), Path::new("drive.toml")).unwrap();
        assert_eq!(back.appearance, None);

        let mut m = meta();
        let table: toml::Table =
            toml::from_str("asphalt_tone = 0.2\nkerb_rgb = [0.5, 0.5, 0.48]\njpeg_quality = 70").unwrap();
        m.appearance = Some(table);
        let text = m.to_toml().unwrap();
        assert!(text.contains("[appearance]"), "{text}");
        let back = DriveMeta::parse(text.as_bytes(), Path::new("drive.toml")).unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn a_negative_seed_is_refused_with_its_line() {
        let text = format!("seed = -3\n{}", meta().to_toml().unwrap());
        let err = DriveMeta::parse(text.as_bytes(), Path::new("drive.toml")).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("drive.toml line") && msg.contains("seed must be ≥ 0"), "{msg}");
    }
}
