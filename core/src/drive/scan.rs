//! Laser scans: native 16-bit range-image PNGs and KITTI-style point files.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageBuffer, ImageFormat, Luma};
use nalgebra::Point3;

use super::DriveError;
use crate::geometry::Laser;

/// Bytes of one KITTI velodyne point: x, y, z, intensity as little-endian f32.
const KITTI_POINT_BYTES: usize = 16;

/// One laser return in the laser frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LaserPoint {
    /// x, metres.
    pub x_m: f32,
    /// y, metres.
    pub y_m: f32,
    /// z, metres.
    pub z_m: f32,
    /// Reflectance as the sensor reports it (KITTI: 0…1).
    pub intensity: f32,
}

/// One laser scan. Native drives store a 16-bit range image (rows = beams in `LaserMeta`
/// order, columns = azimuth bins as [`Laser::azimuth_rad`], millimetres, 0 = no return); KITTI
/// stores points.
#[derive(Debug, Clone, PartialEq)]
pub enum LaserScan {
    /// Ranges on the laser's beam × azimuth grid, row-major.
    RangeImage {
        /// Rows.
        beams: usize,
        /// Columns.
        bins: usize,
        /// `beams × bins` ranges in millimetres, 0 where there was no return.
        range_mm: Vec<u16>,
    },
    /// Unordered points in the laser frame.
    Points(Vec<LaserPoint>),
}

impl LaserScan {
    /// The returns as points in the vehicle frame. Range-image cells outside the laser's beam
    /// × bin layout are skipped (a drive checks the layout when it loads a scan).
    pub fn points_vehicle(&self, laser: &Laser) -> Vec<Point3<f64>> {
        match self {
            Self::RangeImage { beams, bins, range_mm } => {
                let rows = (*beams).min(laser.beam_elevations_rad().len());
                let cols = (*bins).min(laser.azimuth_bins());
                let mut points = Vec::new();
                for beam in 0..rows {
                    for bin in 0..cols {
                        match range_mm.get(beam * bins + bin) {
                            Some(&mm) if mm > 0 => {
                                points.push(laser.point(beam, bin, f64::from(mm) * 1e-3));
                            }
                            _ => {}
                        }
                    }
                }
                points
            }
            Self::Points(points) => points
                .iter()
                .map(|p| laser.vehicle_from_laser() * Point3::new(f64::from(p.x_m), f64::from(p.y_m), f64::from(p.z_m)))
                .collect(),
        }
    }

    /// Encodes a range image as a 16-bit grey PNG; point scans have no PNG form.
    pub fn encode_png(&self) -> Result<Vec<u8>, DriveError> {
        let problem = |message: String| DriveError::Laser { path: PathBuf::new(), message };
        let Self::RangeImage { beams, bins, range_mm } = self else {
            return Err(problem("a point scan cannot be stored as a range-image PNG".into()));
        };
        let size = |n: usize| u32::try_from(n).ok().filter(|&n| n > 0);
        let (Some(width), Some(height)) = (size(*bins), size(*beams)) else {
            return Err(problem(format!("range image {bins}×{beams} has no pixels")));
        };
        let buffer: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_raw(width, height, range_mm.clone())
            .ok_or_else(|| {
                problem(format!("range image {bins}×{beams} needs {} values, has {}", bins * beams, range_mm.len()))
            })?;
        let mut bytes = Cursor::new(Vec::new());
        DynamicImage::ImageLuma16(buffer)
            .write_to(&mut bytes, ImageFormat::Png)
            .map_err(|e| problem(format!("cannot encode range image: {e}")))?;
        Ok(bytes.into_inner())
    }

    /// Decodes a 16-bit grey range-image PNG; `source` names the file in errors.
    pub fn decode_png(bytes: &[u8], source: &Path) -> Result<Self, DriveError> {
        let problem = |message: String| DriveError::Laser { path: source.to_path_buf(), message };
        let image = image::load_from_memory_with_format(bytes, ImageFormat::Png)
            .map_err(|e| problem(format!("cannot decode range-image PNG: {e}")))?;
        let DynamicImage::ImageLuma16(buffer) = image else {
            return Err(problem(format!("range image must be a 16-bit grey PNG, found {:?}", image.color())));
        };
        Ok(Self::RangeImage {
            beams: buffer.height() as usize,
            bins: buffer.width() as usize,
            range_mm: buffer.into_raw(),
        })
    }

    /// Decodes a KITTI velodyne `.bin` (little-endian f32 x, y, z, intensity per point);
    /// `source` names the file in errors.
    pub fn decode_kitti_bin(bytes: &[u8], source: &Path) -> Result<Self, DriveError> {
        if !bytes.len().is_multiple_of(KITTI_POINT_BYTES) {
            return Err(DriveError::Laser {
                path: source.to_path_buf(),
                message: format!(
                    "{} bytes is not a whole number of 16-byte points (x, y, z, intensity as f32)",
                    bytes.len()
                ),
            });
        }
        let f = |b: &[u8]| f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        Ok(Self::Points(
            bytes
                .chunks_exact(KITTI_POINT_BYTES)
                .map(|p| LaserPoint { x_m: f(&p[0..4]), y_m: f(&p[4..8]), z_m: f(&p[8..12]), intensity: f(&p[12..16]) })
                .collect(),
        ))
    }

    /// Encodes a point scan as a KITTI velodyne `.bin`; range images have no such form.
    pub fn encode_kitti_bin(&self) -> Result<Vec<u8>, DriveError> {
        let Self::Points(points) = self else {
            return Err(DriveError::Laser {
                path: PathBuf::new(),
                message: "a range image cannot be stored as KITTI points".into(),
            });
        };
        Ok(points.iter().flat_map(|p| [p.x_m, p.y_m, p.z_m, p.intensity]).flat_map(f32::to_le_bytes).collect())
    }

    /// Errors unless a range image has exactly the laser's beams × bins; point scans always
    /// fit. `path` names the scan in errors.
    pub(super) fn check_layout(&self, laser: &Laser, path: &Path) -> Result<(), DriveError> {
        if let Self::RangeImage { beams, bins, range_mm } = self {
            let expected = (laser.beam_elevations_rad().len(), laser.azimuth_bins());
            if (*beams, *bins) != expected || range_mm.len() != beams * bins {
                return Err(DriveError::Laser {
                    path: path.to_path_buf(),
                    message: format!(
                        "range image has {beams} rows × {bins} columns but the laser has {} beams × {} azimuth bins",
                        expected.0, expected.1
                    ),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_image_png_round_trips_every_value() {
        let scan = LaserScan::RangeImage { beams: 3, bins: 5, range_mm: (0..15).map(|i| i * 4000 + 1).collect() };
        let png = scan.encode_png().unwrap();
        assert_eq!(LaserScan::decode_png(&png, Path::new("a.png")).unwrap(), scan);
    }

    #[test]
    fn an_8_bit_png_is_not_a_range_image() {
        let mut bytes = Cursor::new(Vec::new());
        DynamicImage::ImageLuma8(ImageBuffer::new(4, 2)).write_to(&mut bytes, ImageFormat::Png).unwrap();
        let err = LaserScan::decode_png(bytes.get_ref(), Path::new("laser/000000.png")).unwrap_err();
        assert!(err.to_string().contains("laser/000000.png"), "{err}");
        assert!(err.to_string().contains("16-bit"), "{err}");
    }

    #[test]
    fn kitti_points_round_trip_and_a_ragged_file_is_refused() {
        let scan = LaserScan::Points(vec![LaserPoint { x_m: 1.5, y_m: -2.0, z_m: 0.25, intensity: 0.5 }; 3]);
        let bin = scan.encode_kitti_bin().unwrap();
        assert_eq!(bin.len(), 48);
        assert_eq!(LaserScan::decode_kitti_bin(&bin, Path::new("x.bin")).unwrap(), scan);
        let err = LaserScan::decode_kitti_bin(&bin[..47], Path::new("velo/0.bin")).unwrap_err();
        assert!(err.to_string().contains("velo/0.bin") && err.to_string().contains("47 bytes"));
    }

    #[test]
    fn range_image_points_sit_at_their_range_along_the_beam() {
        let laser = Laser::vlp16();
        let mut range_mm = vec![0u16; 16 * 1800];
        range_mm[7 * 1800 + 900] = 10_000;
        let scan = LaserScan::RangeImage { beams: 16, bins: 1800, range_mm };
        let points = scan.points_vehicle(&laser);
        assert_eq!(points.len(), 1);
        assert!((points[0] - laser.point(7, 900, 10.0)).norm() < 1e-12);
    }
}
