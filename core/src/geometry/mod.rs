//! Poses, the camera and the laser: the only place that projects and back-projects.
//!
//! Conventions (docs/design.md#3-conventions): map frame ENU, vehicle frame x forward / y left / z up with the
//! origin on the ground below the rear axle, camera optical frame x right / y down / z forward,
//! image u right / v down with pixel centres at +0.5.

use nalgebra::{Isometry3, Point2, Point3, Quaternion, Translation3, UnitQuaternion, Vector2, Vector3};

pub mod polyline;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Rays closer than this to the camera plane are treated as behind the camera.
const MIN_DEPTH_M: f64 = 1e-3;

/// Why a camera, laser or pose was rejected.
#[derive(Debug, Error, PartialEq)]
pub enum GeometryError {
    /// A value that must be finite and positive was not.
    #[error("{field} must be finite and > 0, got {value}")]
    NotPositive {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// A value that must be finite was not.
    #[error("{field} must be finite, got {value}")]
    NotFinite {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// A rotation quaternion that is zero or not finite.
    #[error("rotation quaternion [w,x,y,z] = {0:?} is not a valid rotation")]
    BadRotation([f64; 4]),
    /// The camera does not see the ground plane at all.
    #[error("the camera does not look at the ground: the horizon is below the image")]
    NoGroundInView,
    /// A laser with no beams or no azimuth bins.
    #[error("laser needs at least one beam and one azimuth bin")]
    EmptyLaser,
}

fn finite(field: &'static str, value: f64) -> Result<f64, GeometryError> {
    if value.is_finite() { Ok(value) } else { Err(GeometryError::NotFinite { field, value }) }
}

fn positive(field: &'static str, value: f64) -> Result<f64, GeometryError> {
    if value.is_finite() && value > 0.0 { Ok(value) } else { Err(GeometryError::NotPositive { field, value }) }
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let r = a.rem_euclid(t);
    if r > std::f64::consts::PI { r - t } else { r }
}

/// Heading change from direction `a` to direction `b`, radians in (−π, π] (left positive).
pub fn heading_change(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    wrap_angle(b.y.atan2(b.x) - a.y.atan2(a.x))
}

/// A planar pose: position in metres and yaw counter-clockwise from the x axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Pose2 {
    /// Position x (east in the map frame), metres.
    pub x_m: f64,
    /// Position y (north in the map frame), metres.
    pub y_m: f64,
    /// Heading, radians counter-clockwise from x.
    pub yaw_rad: f64,
}

impl Pose2 {
    /// A pose from its parts.
    pub fn new(x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
        Self { x_m, y_m, yaw_rad }
    }

    /// The position as a point.
    pub fn position(&self) -> Point2<f64> {
        Point2::new(self.x_m, self.y_m)
    }

    /// Maps a point from this pose's local frame into the parent frame.
    pub fn transform_point(&self, local: Point2<f64>) -> Point2<f64> {
        let (s, c) = self.yaw_rad.sin_cos();
        Point2::new(self.x_m + c * local.x - s * local.y, self.y_m + s * local.x + c * local.y)
    }

    /// Maps a point from the parent frame into this pose's local frame.
    pub fn inverse_transform_point(&self, parent: Point2<f64>) -> Point2<f64> {
        let (s, c) = self.yaw_rad.sin_cos();
        let dx = parent.x - self.x_m;
        let dy = parent.y - self.y_m;
        Point2::new(c * dx + s * dy, -s * dx + c * dy)
    }
}

/// A 3D pose with yaw, pitch and roll applied in Z-Y-X order (docs/design.md#3-conventions).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Pose3 {
    /// Position x, metres.
    pub x_m: f64,
    /// Position y, metres.
    pub y_m: f64,
    /// Position z, metres.
    pub z_m: f64,
    /// Rotation about z, radians.
    pub yaw_rad: f64,
    /// Rotation about the once-rotated y, radians.
    pub pitch_rad: f64,
    /// Rotation about the twice-rotated x, radians.
    pub roll_rad: f64,
}

impl Pose3 {
    /// A pose on the ground plane (z, pitch and roll zero).
    pub fn planar(pose: Pose2) -> Self {
        Self { x_m: pose.x_m, y_m: pose.y_m, yaw_rad: pose.yaw_rad, ..Self::default() }
    }

    /// The planar part of this pose.
    pub fn to_pose2(&self) -> Pose2 {
        Pose2::new(self.x_m, self.y_m, self.yaw_rad)
    }

    /// Rejects NaN or infinite components.
    pub fn validate(&self) -> Result<(), GeometryError> {
        finite("x_m", self.x_m)?;
        finite("y_m", self.y_m)?;
        finite("z_m", self.z_m)?;
        finite("yaw_rad", self.yaw_rad)?;
        finite("pitch_rad", self.pitch_rad)?;
        finite("roll_rad", self.roll_rad)?;
        Ok(())
    }

    /// parent←this transform (e.g. map←vehicle).
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let rotation = UnitQuaternion::from_euler_angles(self.roll_rad, self.pitch_rad, self.yaw_rad);
        Isometry3::from_parts(Translation3::new(self.x_m, self.y_m, self.z_m), rotation)
    }
}

/// A sensor mounting as stored in `drive.toml`: translation and a [w, x, y, z] quaternion of
/// vehicle←sensor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Extrinsic {
    /// Sensor origin in the vehicle frame, metres.
    pub translation_m: [f64; 3],
    /// Rotation vehicle←sensor as a quaternion [w, x, y, z].
    pub rotation_wxyz: [f64; 4],
}

impl Extrinsic {
    /// The encoding of a vehicle←sensor isometry.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let q = iso.rotation.quaternion();
        let t = iso.translation.vector;
        Self { translation_m: [t.x, t.y, t.z], rotation_wxyz: [q.w, q.i, q.j, q.k] }
    }

    /// The vehicle←sensor isometry, normalising the quaternion.
    pub fn to_isometry(&self) -> Result<Isometry3<f64>, GeometryError> {
        let [w, x, y, z] = self.rotation_wxyz;
        let norm = (w * w + x * x + y * y + z * z).sqrt();
        if !norm.is_finite() || norm < 1e-9 {
            return Err(GeometryError::BadRotation(self.rotation_wxyz));
        }
        for (field, v) in ["translation_m.x", "translation_m.y", "translation_m.z"].into_iter().zip(self.translation_m)
        {
            finite(field, v)?;
        }
        let [tx, ty, tz] = self.translation_m;
        Ok(Isometry3::from_parts(
            Translation3::new(tx, ty, tz),
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
        ))
    }
}

/// Pinhole intrinsics and image size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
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
}

/// The rotation vehicle←camera-optical for a camera looking forward, pitched down by
/// `pitch_down_rad` (optical z forward, x right, y down).
pub fn forward_camera_rotation(pitch_down_rad: f64) -> UnitQuaternion<f64> {
    // Columns are the optical axes expressed in the vehicle frame.
    let base = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ));
    let pitch = nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), pitch_down_rad);
    UnitQuaternion::from_rotation_matrix(&(pitch * base))
}

/// A pinhole camera with its mounting on the vehicle. It owns the only project and
/// back-project code of the project.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    intrinsics: Intrinsics,
    vehicle_from_camera: Isometry3<f64>,
    camera_from_vehicle: Isometry3<f64>,
}

impl Camera {
    /// Validates intrinsics and mounting; the camera must see some ground.
    pub fn new(intrinsics: Intrinsics, vehicle_from_camera: Isometry3<f64>) -> Result<Self, GeometryError> {
        positive("fx", intrinsics.fx)?;
        positive("fy", intrinsics.fy)?;
        finite("cx", intrinsics.cx)?;
        finite("cy", intrinsics.cy)?;
        positive("width", f64::from(intrinsics.width))?;
        positive("height", f64::from(intrinsics.height))?;
        positive("camera height above ground", vehicle_from_camera.translation.z)?;
        let camera = Self { intrinsics, vehicle_from_camera, camera_from_vehicle: vehicle_from_camera.inverse() };
        let bottom_centre = (f64::from(intrinsics.width) / 2.0, f64::from(intrinsics.height) - 0.5);
        if camera.back_project_ground(bottom_centre.0, bottom_centre.1).is_none() {
            return Err(GeometryError::NoGroundInView);
        }
        Ok(camera)
    }

    /// The default front camera: ZED left image size (648 × 314), ≈ 87° horizontal field of
    /// view, 1.5 m high, 1.2 m ahead of the rear axle, pitched 5° down.
    #[allow(clippy::expect_used, reason = "the built-in camera is valid")]
    pub fn default_front() -> Self {
        let intrinsics = Intrinsics { fx: 340.0, fy: 340.0, cx: 324.0, cy: 157.0, width: 648, height: 314 };
        let mount = Isometry3::from_parts(Translation3::new(1.2, 0.0, 1.5), forward_camera_rotation(5f64.to_radians()));
        Self::new(intrinsics, mount).expect("the built-in camera is valid")
    }

    /// Intrinsics and image size.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.intrinsics
    }

    /// vehicle←camera-optical transform.
    pub fn vehicle_from_camera(&self) -> &Isometry3<f64> {
        &self.vehicle_from_camera
    }

    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.intrinsics.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.intrinsics.height
    }

    /// The same camera for an image resized to `width` × `height`.
    pub fn resized(&self, width: u32, height: u32) -> Result<Self, GeometryError> {
        let sx = f64::from(width) / f64::from(self.intrinsics.width);
        let sy = f64::from(height) / f64::from(self.intrinsics.height);
        let i = self.intrinsics;
        Self::new(
            Intrinsics { fx: i.fx * sx, fy: i.fy * sy, cx: i.cx * sx, cy: i.cy * sy, width, height },
            self.vehicle_from_camera,
        )
    }

    /// Projects a point in the vehicle frame to continuous pixel coordinates (u, v); `None`
    /// when the point is behind (or on) the camera plane. The result may lie outside the image.
    pub fn project(&self, vehicle_point: &Point3<f64>) -> Option<Point2<f64>> {
        self.project_camera(&(self.camera_from_vehicle * vehicle_point))
    }

    /// Projects a point already in the camera optical frame.
    pub fn project_camera(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        if p.z.is_nan() || p.z <= MIN_DEPTH_M {
            return None;
        }
        let i = &self.intrinsics;
        Some(Point2::new(i.fx * p.x / p.z + i.cx, i.fy * p.y / p.z + i.cy))
    }

    /// Like [`Camera::project`] but `None` unless the pixel lies inside the image.
    pub fn project_in_image(&self, vehicle_point: &Point3<f64>) -> Option<Point2<f64>> {
        self.project(vehicle_point).filter(|uv| self.contains(uv))
    }

    /// Whether continuous pixel coordinates fall inside the image.
    pub fn contains(&self, uv: &Point2<f64>) -> bool {
        uv.x >= 0.0
            && uv.y >= 0.0
            && uv.x < f64::from(self.intrinsics.width)
            && uv.y < f64::from(self.intrinsics.height)
    }

    /// Transforms a vehicle-frame point into the camera optical frame.
    pub fn to_camera(&self, vehicle_point: &Point3<f64>) -> Point3<f64> {
        self.camera_from_vehicle * vehicle_point
    }

    /// The camera centre in the vehicle frame.
    pub fn centre(&self) -> Point3<f64> {
        Point3::from(self.vehicle_from_camera.translation.vector)
    }

    /// The direction (not normalised) of the ray through pixel (u, v), in the vehicle frame.
    pub fn ray_direction(&self, u: f64, v: f64) -> Vector3<f64> {
        let i = &self.intrinsics;
        let d = Vector3::new((u - i.cx) / i.fx, (v - i.cy) / i.fy, 1.0);
        self.vehicle_from_camera.rotation * d
    }

    /// The ground point (vehicle frame, z = 0) seen at pixel (u, v), or `None` when the ray
    /// does not reach the ground in front of the camera (flat-ground assumption).
    pub fn back_project_ground(&self, u: f64, v: f64) -> Option<Point3<f64>> {
        let origin = self.centre();
        let dir = self.ray_direction(u, v);
        if dir.z.is_nan() || dir.z >= -1e-9 {
            return None;
        }
        let t = -origin.z / dir.z;
        let p = origin + dir * t;
        Some(Point3::new(p.x, p.y, 0.0))
    }

    /// The image row of the horizon (rays parallel to the ground) at column `u`; `None` when the
    /// camera is rolled so far that no row at that column is horizontal.
    pub fn horizon_row_at(&self, u: f64) -> Option<f64> {
        // Ray z in the vehicle frame is linear in v: z(v) = a + b v.
        let z0 = self.ray_direction(u, 0.0).z;
        let z1 = self.ray_direction(u, 1.0).z;
        let b = z1 - z0;
        if b.abs() < 1e-12 {
            return None;
        }
        Some(-z0 / b)
    }

    /// The horizon row at the image's centre column.
    pub fn horizon_row(&self) -> Option<f64> {
        self.horizon_row_at(f64::from(self.intrinsics.width) / 2.0)
    }
}

/// A multi-beam laser scanner mounted on the vehicle (VLP-16 by default).
#[derive(Debug, Clone, PartialEq)]
pub struct Laser {
    vehicle_from_laser: Isometry3<f64>,
    beam_elevations_rad: Vec<f64>,
    azimuth_bins: usize,
    max_range_m: f64,
}

impl Laser {
    /// Validates the beam layout and the mounting.
    pub fn new(
        vehicle_from_laser: Isometry3<f64>,
        beam_elevations_rad: Vec<f64>,
        azimuth_bins: usize,
        max_range_m: f64,
    ) -> Result<Self, GeometryError> {
        if beam_elevations_rad.is_empty() || azimuth_bins == 0 {
            return Err(GeometryError::EmptyLaser);
        }
        for &e in &beam_elevations_rad {
            finite("beam elevation", e)?;
        }
        positive("max_range_m", max_range_m)?;
        Ok(Self { vehicle_from_laser, beam_elevations_rad, azimuth_bins, max_range_m })
    }

    /// A VLP-16: 16 beams from −15° to +15° every 2°, 1800 azimuth bins (0.2°), 100 m, mounted
    /// 1.9 m high above the rear axle.
    #[allow(clippy::expect_used, reason = "the built-in laser is valid")]
    pub fn vlp16() -> Self {
        let elevations = (0..16).map(|i| (-15.0 + 2.0 * f64::from(i)).to_radians()).collect();
        let mount = Isometry3::translation(0.0, 0.0, 1.9);
        Self::new(mount, elevations, 1800, 100.0).expect("the built-in laser is valid")
    }

    /// vehicle←laser transform.
    pub fn vehicle_from_laser(&self) -> &Isometry3<f64> {
        &self.vehicle_from_laser
    }

    /// Beam elevations in range-image row order (row 0 first), radians.
    pub fn beam_elevations_rad(&self) -> &[f64] {
        &self.beam_elevations_rad
    }

    /// Number of azimuth bins (range-image columns).
    pub fn azimuth_bins(&self) -> usize {
        self.azimuth_bins
    }

    /// Maximum range, metres.
    pub fn max_range_m(&self) -> f64 {
        self.max_range_m
    }

    /// Azimuth of a column's centre, radians counter-clockwise from the laser's x axis, in
    /// [−π, π): column 0 starts at −π (behind the vehicle).
    pub fn azimuth_rad(&self, bin: usize) -> f64 {
        -std::f64::consts::PI + std::f64::consts::TAU * (bin as f64 + 0.5) / self.azimuth_bins as f64
    }

    /// The column whose bin contains `azimuth_rad`.
    pub fn bin_of_azimuth(&self, azimuth_rad: f64) -> usize {
        let t = (azimuth_rad + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU;
        ((t * self.azimuth_bins as f64) as usize).min(self.azimuth_bins - 1)
    }

    /// Unit direction of a beam at a column, in the laser frame.
    pub fn beam_direction(&self, beam: usize, bin: usize) -> Vector3<f64> {
        let (se, ce) = self.beam_elevations_rad[beam].sin_cos();
        let (sa, ca) = self.azimuth_rad(bin).sin_cos();
        Vector3::new(ce * ca, ce * sa, se)
    }

    /// Unit direction of a beam at a column, in the vehicle frame.
    pub fn beam_direction_vehicle(&self, beam: usize, bin: usize) -> Vector3<f64> {
        self.vehicle_from_laser.rotation * self.beam_direction(beam, bin)
    }

    /// The vehicle-frame point of a return at `range_m` on `beam` and `bin`: the mount's origin
    /// plus `range_m` along [`Laser::beam_direction_vehicle`], coordinate by coordinate
    /// `origin + direction · range` (the form `motion::LaserProjector` reproduces exactly).
    pub fn point(&self, beam: usize, bin: usize, range_m: f64) -> Point3<f64> {
        Point3::from(self.vehicle_from_laser.translation.vector + self.beam_direction_vehicle(beam, bin) * range_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn ground_point_straight_ahead_lands_on_the_hand_computed_row() {
        let cam = Camera::default_front();
        // Camera 1.5 m high at x = 1.2, pitched 5° down. A ground point at x = 11.2 (10 m ahead
        // of the camera) is seen at depression angle atan(1.5 / 10); the row below the
        // principal point is fy · tan(depression − pitch).
        let depression = (1.5f64 / 10.0).atan();
        let expected_v = 157.0 + 340.0 * (depression - 5f64.to_radians()).tan();
        let uv = cam.project(&Point3::new(11.2, 0.0, 0.0)).unwrap();
        assert!((uv.x - 324.0).abs() < 1e-9, "u = {}", uv.x);
        assert!((uv.y - expected_v).abs() < 1e-9, "v = {} vs {}", uv.y, expected_v);
    }

    #[test]
    fn horizon_row_is_above_the_principal_point_by_the_pitch() {
        let cam = Camera::default_front();
        let expected = 157.0 - 340.0 * 5f64.to_radians().tan();
        assert!((cam.horizon_row().unwrap() - expected).abs() < 1e-9);
        assert!(cam.back_project_ground(100.0, expected - 1.0).is_none());
        assert!(cam.back_project_ground(100.0, expected + 1.0).is_some());
    }

    #[test]
    fn points_behind_the_camera_are_rejected_not_wrapped() {
        let cam = Camera::default_front();
        assert!(cam.project(&Point3::new(-5.0, 0.0, 0.0)).is_none());
        assert!(cam.project(&Point3::new(1.2, 3.0, 1.5)).is_none());
        assert!(cam.project(&Point3::new(-20.0, 1.0, 3.0)).is_none());
    }

    #[test]
    fn a_camera_looking_up_is_refused() {
        let intr = *Camera::default_front().intrinsics();
        let up = Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.5), forward_camera_rotation(-60f64.to_radians()));
        assert_eq!(Camera::new(intr, up), Err(GeometryError::NoGroundInView));
        let mut bad = intr;
        bad.fx = f64::NAN;
        assert!(Camera::new(bad, *Camera::default_front().vehicle_from_camera()).is_err());
    }

    #[test]
    fn extrinsic_encoding_round_trips() {
        let cam = Camera::default_front();
        let e = Extrinsic::from_isometry(cam.vehicle_from_camera());
        let back = e.to_isometry().unwrap();
        assert!((back.to_homogeneous() - cam.vehicle_from_camera().to_homogeneous()).norm() < 1e-12);
        let zero = Extrinsic { translation_m: [0.0; 3], rotation_wxyz: [0.0; 4] };
        assert!(zero.to_isometry().is_err());
    }

    #[test]
    fn laser_bins_cover_the_full_circle_in_order() {
        let laser = Laser::vlp16();
        assert_eq!(laser.bin_of_azimuth(-std::f64::consts::PI), 0);
        assert_eq!(laser.bin_of_azimuth(0.0), 900);
        for bin in [0, 1, 899, 900, 1799] {
            assert_eq!(laser.bin_of_azimuth(laser.azimuth_rad(bin)), bin);
        }
        // Bin 900 points straight ahead: its horizontal beam stays at the mount height.
        let p = laser.point(7, 900, 10.0);
        assert!(p.x > 9.9 && p.y.abs() < 0.1);
    }

    proptest! {
        #[test]
        fn back_projected_ground_points_project_to_their_pixel(
            u in 0.0f64..648.0, v in 130.0f64..314.0,
        ) {
            let cam = Camera::default_front();
            let g = cam.back_project_ground(u, v).unwrap();
            prop_assert!(g.z.abs() < 1e-12);
            let uv = cam.project(&g).unwrap();
            prop_assert!((uv.x - u).abs() < 1e-6 && (uv.y - v).abs() < 1e-6);
        }

        #[test]
        fn projected_ground_points_back_project_to_themselves(
            x in 3.0f64..80.0, y in -30.0f64..30.0, yaw in -0.1f64..0.1, pitch in 0.0f64..0.2,
        ) {
            let mount = Isometry3::from_parts(
                Translation3::new(1.0, 0.2, 1.6),
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw) * forward_camera_rotation(pitch),
            );
            let cam = Camera::new(*Camera::default_front().intrinsics(), mount).unwrap();
            let p = Point3::new(x, y, 0.0);
            if let Some(uv) = cam.project(&p) {
                let back = cam.back_project_ground(uv.x, uv.y).unwrap();
                prop_assert!((back - p).norm() < 1e-6 * (1.0 + x));
            }
        }

        #[test]
        fn pose_transforms_invert_each_other(
            x in -1e3f64..1e3, y in -1e3f64..1e3, yaw in -7.0f64..7.0, px in -50.0f64..50.0, py in -50.0f64..50.0,
        ) {
            let pose = Pose2::new(x, y, yaw);
            let p = Point2::new(px, py);
            let back = pose.inverse_transform_point(pose.transform_point(p));
            prop_assert!((back - p).norm() < 1e-9);
            let iso = Pose3::planar(pose).to_isometry();
            let q = iso * Point3::new(px, py, 0.0);
            let r = pose.transform_point(p);
            prop_assert!((q.x - r.x).abs() < 1e-9 && (q.y - r.y).abs() < 1e-9);
        }
    }
}
