//! Geodetic ↔ local ENU conversion on the WGS84 ellipsoid (altitude 0).
//!
//! A point's ENU coordinates are its ECEF offset from the origin rotated into the origin's
//! east/north/up frame; the up component is dropped, so the map is the orthographic projection
//! of the ellipsoid surface onto the origin's tangent plane.
use nalgebra::{Matrix2, Point2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// WGS84 semi-major axis, metres.
const WGS84_A_M: f64 = 6_378_137.0;
/// WGS84 flattening.
const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// First eccentricity squared, f (2 − f).
const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// Newton iterations of [`GeoOrigin::to_geodetic`]; each roughly squares the relative error,
/// and the start is already within ~1e-3 of the answer a few km out.
const INVERSE_MAX_ITERATIONS: usize = 8;
/// Residual (metres) at which [`GeoOrigin::to_geodetic`] stops early.
const INVERSE_TOLERANCE_M: f64 = 1e-9;

/// Geodetic origin of a local ENU frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct GeoOrigin {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
}

/// ECEF position (metres) of a point on the ellipsoid surface.
fn ecef(lat_rad: f64, lon_rad: f64) -> Vector3<f64> {
    let (sin_lat, cos_lat) = lat_rad.sin_cos();
    let (sin_lon, cos_lon) = lon_rad.sin_cos();
    let n = prime_vertical_radius_m(sin_lat);
    Vector3::new(n * cos_lat * cos_lon, n * cos_lat * sin_lon, n * (1.0 - WGS84_E2) * sin_lat)
}

/// Radius of curvature in the prime vertical, N(φ).
fn prime_vertical_radius_m(sin_lat: f64) -> f64 {
    WGS84_A_M / (1.0 - WGS84_E2 * sin_lat * sin_lat).sqrt()
}

/// Meridional radius of curvature, M(φ).
fn meridian_radius_m(sin_lat: f64) -> f64 {
    WGS84_A_M * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * sin_lat * sin_lat).powf(1.5)
}

impl GeoOrigin {
    /// Unit east and north axes of the origin's tangent frame, in ECEF.
    fn east_north_axes(&self) -> (Vector3<f64>, Vector3<f64>) {
        let (sin_lat, cos_lat) = self.lat_deg.to_radians().sin_cos();
        let (sin_lon, cos_lon) = self.lon_deg.to_radians().sin_cos();
        (Vector3::new(-sin_lon, cos_lon, 0.0), Vector3::new(-sin_lat * cos_lon, -sin_lat * sin_lon, cos_lat))
    }

    /// Local ENU position (x east, y north, metres) of a point on the ellipsoid.
    pub fn to_enu(&self, lat_deg: f64, lon_deg: f64) -> Point2<f64> {
        let (east, north) = self.east_north_axes();
        let origin = ecef(self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let d = ecef(lat_deg.to_radians(), lon_deg.to_radians()) - origin;
        Point2::new(east.dot(&d), north.dot(&d))
    }

    /// Latitude and longitude (degrees) of the ellipsoid point whose ENU position is `p`:
    /// the inverse of [`GeoOrigin::to_enu`], solved by Newton's method.
    pub fn to_geodetic(&self, p: Point2<f64>) -> (f64, f64) {
        let (east, north) = self.east_north_axes();
        let lat0_rad = self.lat_deg.to_radians();
        let sin_lat0 = lat0_rad.sin();
        let mut lat_rad = lat0_rad + p.y / meridian_radius_m(sin_lat0);
        let mut lon_rad = self.lon_deg.to_radians() + p.x / (prime_vertical_radius_m(sin_lat0) * lat0_rad.cos());
        for _ in 0..INVERSE_MAX_ITERATIONS {
            let estimate = self.to_enu(lat_rad.to_degrees(), lon_rad.to_degrees());
            let residual = p - estimate;
            let residual_m = residual.norm();
            if residual_m.is_nan() || residual_m <= INVERSE_TOLERANCE_M {
                break;
            }
            let (sin_lat, cos_lat) = lat_rad.sin_cos();
            let (sin_lon, cos_lon) = lon_rad.sin_cos();
            let d_dlat = meridian_radius_m(sin_lat) * Vector3::new(-sin_lat * cos_lon, -sin_lat * sin_lon, cos_lat);
            let d_dlon = prime_vertical_radius_m(sin_lat) * cos_lat * Vector3::new(-sin_lon, cos_lon, 0.0);
            let jacobian = Matrix2::new(east.dot(&d_dlat), east.dot(&d_dlon), north.dot(&d_dlat), north.dot(&d_dlon));
            let Some(inverse) = jacobian.try_inverse() else {
                break;
            };
            let step: Vector2<f64> = inverse * residual;
            lat_rad += step.x;
            lon_rad += step.y;
        }
        (lat_rad.to_degrees(), lon_rad.to_degrees())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const HELSINKI: GeoOrigin = GeoOrigin { lat_deg: 60.17, lon_deg: 24.94 };

    #[test]
    fn origin_maps_to_zero() {
        let p = HELSINKI.to_enu(HELSINKI.lat_deg, HELSINKI.lon_deg);
        assert!(p.coords.norm() < 1e-9);
    }

    #[test]
    fn one_millidegree_north_is_about_111_metres() {
        let p = HELSINKI.to_enu(HELSINKI.lat_deg + 1e-3, HELSINKI.lon_deg);
        // M(60.17°) ≈ 6 383 km, so 1e-3° ≈ 111.4 m.
        assert!(p.x.abs() < 1e-6);
        assert!((p.y - 111.41).abs() < 0.05, "{p}");
    }

    #[test]
    fn east_is_shortened_by_cos_latitude() {
        let p = HELSINKI.to_enu(HELSINKI.lat_deg, HELSINKI.lon_deg + 1e-3);
        // N cos φ ≈ 6 394 km × 0.4975 ⇒ 1e-3° ≈ 55.5 m.
        assert!((p.x - 55.52).abs() < 0.05, "{p}");
        assert!(p.y.abs() < 0.01);
    }

    proptest! {
        #[test]
        fn geodetic_round_trip_is_sub_millimetre_within_5_km(
            lat0 in -80.0f64..80.0,
            lon0 in -180.0f64..180.0,
            x in -5000.0f64..5000.0,
            y in -5000.0f64..5000.0,
        ) {
            let origin = GeoOrigin { lat_deg: lat0, lon_deg: lon0 };
            let p = Point2::new(x, y);
            let (lat, lon) = origin.to_geodetic(p);
            let back = origin.to_enu(lat, lon);
            prop_assert!((back - p).norm() < 1e-3, "{p} -> ({lat}, {lon}) -> {back}");
        }

        #[test]
        fn enu_round_trip_recovers_coordinates(
            dlat in -0.04f64..0.04,
            dlon in -0.08f64..0.08,
        ) {
            let (lat, lon) = HELSINKI.to_geodetic(
                HELSINKI.to_enu(HELSINKI.lat_deg + dlat, HELSINKI.lon_deg + dlon),
            );
            prop_assert!((lat - HELSINKI.lat_deg - dlat).abs() < 1e-9);
            prop_assert!((lon - HELSINKI.lon_deg - dlon).abs() < 1e-9);
        }
    }
}
