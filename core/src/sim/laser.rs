//! A multi-beam laser cast against the same world the camera sees: ground plane, prisms
//! (buildings, cars, trunks, poles, people) and tree crowns.

use super::noise::hash32;
use super::world::{Prism, Scene};
use crate::drive::LaserScan;
use crate::geometry::{Laser, Pose3};
use nalgebra::{Point2, Point3};

/// Range noise (1 σ), metres.
const RANGE_NOISE_M: f64 = 0.02;

/// Casts one full scan from the vehicle at `vehicle_pose` (planar: the simulated world is flat,
/// so poses carry no pitch or roll). `seed` drives the range noise.
pub fn cast_scan(laser: &Laser, scene: &Scene<'_>, vehicle_pose: &Pose3, seed: u32) -> LaserScan {
    let origin3 = vehicle_pose.to_isometry() * Point3::from(laser.vehicle_from_laser().translation.vector);
    let origin = Point2::new(origin3.x, origin3.y);
    let bins = laser.azimuth_bins();
    let beams = laser.beam_elevations_rad().len();
    let max_range = laser.max_range_m();
    let laser_yaw = vehicle_pose.yaw_rad + laser_yaw_in_vehicle(laser);
    let tau = std::f64::consts::TAU;

    // Bucket candidate objects by the azimuth bins their bounding circles cover.
    let prisms: Vec<&Prism> = scene.prisms().collect();
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); bins];
    let items = prisms
        .iter()
        .map(|p| (p.centre, p.radius_m))
        .chain(scene.crowns.iter().map(|c| (Point2::new(c.centre.x, c.centre.y), c.radius_m)));
    for (item, (centre, radius)) in items.enumerate() {
        let offset = centre - origin;
        let dist = offset.norm();
        if dist - radius > max_range {
            continue;
        }
        let bearing = offset.y.atan2(offset.x) - laser_yaw;
        let half = if dist <= radius { std::f64::consts::PI } else { (radius / dist).asin() + tau / bins as f64 };
        let first = ((bearing - half + std::f64::consts::PI) / tau * bins as f64).floor() as i64;
        let last = ((bearing + half + std::f64::consts::PI) / tau * bins as f64).ceil() as i64;
        let span = (last - first).min(bins as i64);
        for k in 0..=span {
            buckets[(first + k).rem_euclid(bins as i64) as usize].push(item as u32);
        }
    }

    let tans: Vec<f64> = laser.beam_elevations_rad().iter().map(|e| e.tan()).collect();
    let coss: Vec<f64> = laser.beam_elevations_rad().iter().map(|e| e.cos()).collect();
    let mut range_mm = vec![0u16; beams * bins];
    let mut best = vec![f64::INFINITY; beams];
    for (bin, bucket) in buckets.iter().enumerate() {
        let azimuth = laser_yaw + laser.azimuth_rad(bin);
        let dir = nalgebra::Vector2::new(azimuth.cos(), azimuth.sin());
        // Horizontal distance to the ground for downward beams.
        for (beam, b) in best.iter_mut().enumerate() {
            *b = if tans[beam] < -1e-9 { origin3.z / -tans[beam] } else { f64::INFINITY };
        }
        for &item in bucket {
            let item = item as usize;
            if let Some(prism) = prisms.get(item) {
                if let Some((enter, exit)) = ray_polygon_span(origin, dir, &prism.footprint) {
                    for beam in 0..beams {
                        let z_enter = origin3.z + enter * tans[beam];
                        let hit = if (prism.z0_m..=prism.z1_m).contains(&z_enter) {
                            Some(enter)
                        } else if z_enter > prism.z1_m && tans[beam] < 0.0 {
                            // Coming down onto the top face.
                            let s_top = (prism.z1_m - origin3.z) / tans[beam];
                            (s_top <= exit).then_some(s_top)
                        } else {
                            None
                        };
                        if let Some(s) = hit {
                            best[beam] = best[beam].min(s.max(0.0));
                        }
                    }
                }
            } else {
                let crown = &scene.crowns[item - prisms.len()];
                for beam in 0..beams {
                    let d3 = nalgebra::Vector3::new(dir.x * coss[beam], dir.y * coss[beam], tans[beam] * coss[beam]);
                    if let Some(t) = ray_sphere(origin3, d3, crown.centre, crown.radius_m) {
                        best[beam] = best[beam].min(t * coss[beam]);
                    }
                }
            }
        }
        for beam in 0..beams {
            let slant = best[beam] / coss[beam];
            if !slant.is_finite() || slant > max_range {
                continue;
            }
            let h = hash32(seed ^ ((beam * bins + bin) as u32).wrapping_mul(0x9e37_79b9));
            // Sum of two uniforms: a cheap, bounded bell curve with σ = RANGE_NOISE_M.
            let u1 = (h & 0xffff) as f64 / 65_536.0;
            let u2 = (h >> 16) as f64 / 65_536.0;
            let noise = (u1 + u2 - 1.0) * RANGE_NOISE_M * 6f64.sqrt();
            let mm = ((slant + noise) * 1000.0).round();
            range_mm[beam * bins + bin] = mm.clamp(1.0, f64::from(u16::MAX)) as u16;
        }
    }
    LaserScan::RangeImage { beams, bins, range_mm }
}

/// The laser's yaw in the vehicle frame (its x axis projected onto the ground).
fn laser_yaw_in_vehicle(laser: &Laser) -> f64 {
    let x = laser.vehicle_from_laser().rotation * nalgebra::Vector3::x();
    x.y.atan2(x.x)
}

/// Entry and exit distances of a 2D ray through a polygon (min and max crossing), if it
/// crosses any edge ahead of the origin.
fn ray_polygon_span(origin: Point2<f64>, dir: nalgebra::Vector2<f64>, poly: &[Point2<f64>]) -> Option<(f64, f64)> {
    let mut enter = f64::INFINITY;
    let mut exit = f64::NEG_INFINITY;
    let n = poly.len();
    for i in 0..n {
        let a = poly[i];
        let e = poly[(i + 1) % n] - a;
        let denom = dir.x * e.y - dir.y * e.x;
        if denom.abs() < 1e-12 {
            continue;
        }
        let ao = a - origin;
        let t = (ao.x * e.y - ao.y * e.x) / denom;
        let s = (ao.x * dir.y - ao.y * dir.x) / denom;
        if t > 0.0 && (0.0..=1.0).contains(&s) {
            enter = enter.min(t);
            exit = exit.max(t);
        }
    }
    enter.is_finite().then_some((enter, exit.max(enter)))
}

/// Nearest positive hit distance of a ray (unit `dir`) with a sphere.
fn ray_sphere(origin: Point3<f64>, dir: nalgebra::Vector3<f64>, centre: Point3<f64>, radius: f64) -> Option<f64> {
    let oc = origin - centre;
    let b = oc.dot(&dir);
    let c = oc.norm_squared() - radius * radius;
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let t = -b - disc.sqrt();
    (t > 0.0).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_through_a_square_enters_and_leaves_at_its_sides() {
        let sq = [Point2::new(5.0, -1.0), Point2::new(7.0, -1.0), Point2::new(7.0, 1.0), Point2::new(5.0, 1.0)];
        let (enter, exit) = ray_polygon_span(Point2::origin(), nalgebra::Vector2::x(), &sq).unwrap();
        assert!((enter - 5.0).abs() < 1e-12 && (exit - 7.0).abs() < 1e-12);
        assert!(ray_polygon_span(Point2::origin(), -nalgebra::Vector2::x(), &sq).is_none());
    }

    #[test]
    fn a_ray_hits_a_sphere_at_its_near_side() {
        let t = ray_sphere(Point3::origin(), nalgebra::Vector3::x(), Point3::new(10.0, 0.0, 0.0), 2.0).unwrap();
        assert!((t - 8.0).abs() < 1e-12);
        assert!(ray_sphere(Point3::origin(), nalgebra::Vector3::y(), Point3::new(10.0, 0.0, 0.0), 2.0).is_none());
    }
}
