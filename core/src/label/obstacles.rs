//! What the concurrent laser scan says about the image (paper, "Driving intention
//! annotation": obstacle and unknown from the projection of the laser): obstacle pixels, and
//! per image column the range of the nearest obstacle, beyond which the ground is in its
//! shadow.

use nalgebra::{Point2, Point3};

use super::LabelConfig;
use super::raster::{centre_span, project_segment_clipped};
use crate::geometry::{Camera, Laser};

/// Obstacle pixels and the ground the laser can vouch for, in one camera's image.
pub(super) struct LaserSight {
    width: u32,
    obstacle: Vec<bool>,
    /// Per image column, the horizontal range from the laser of the nearest obstacle seen in it.
    nearest_obstacle_m: Vec<f64>,
    laser_xy: Point2<f64>,
    reach_m: f64,
}

impl LaserSight {
    /// Marks every return between the obstacle heights of `config` as an obstacle: the image
    /// segment from the point down to where its ground contact projects (the point hides the
    /// ground behind it in that column), so a sparse multi-beam scan gives solid regions.
    /// Segments are as wide as one azimuth bin's spacing where they fall in the image (wider
    /// towards the image sides), plus a pixel, so the columns of neighbouring bins join.
    pub(super) fn new(camera: &Camera, laser: &Laser, points_vehicle: &[Point3<f64>], config: &LabelConfig) -> Self {
        let (width, height) = (camera.width(), camera.height());
        let origin = laser.vehicle_from_laser().translation.vector;
        let mut sight = Self {
            width,
            obstacle: vec![false; width as usize * height as usize],
            nearest_obstacle_m: vec![f64::INFINITY; width as usize],
            laser_xy: Point2::new(origin.x, origin.y),
            reach_m: config.free_range_m.min(laser.max_range_m()),
        };
        let (sin_bin, cos_bin) = (std::f64::consts::TAU / laser.azimuth_bins() as f64).sin_cos();
        let heights_m = config.obstacle_height_m..config.obstacle_max_height_m;
        for point in points_vehicle.iter().filter(|p| heights_m.contains(&p.z)) {
            let contact = Point3::new(point.x, point.y, 0.0);
            let Some([top, bottom]) =
                project_segment_clipped(camera, &camera.to_camera(point), &camera.to_camera(&contact))
            else {
                continue;
            };
            let range_m = sight.range_m(&contact);
            // The same return one azimuth bin further round the laser's vertical axis.
            let (dx, dy) = (point.x - origin.x, point.y - origin.y);
            let neighbour =
                Point3::new(origin.x + cos_bin * dx - sin_bin * dy, origin.y + sin_bin * dx + cos_bin * dy, point.z);
            let bin_px = match (camera.project(point), camera.project(&neighbour)) {
                (Some(a), Some(b)) => (b.x - a.x).abs(),
                _ => 0.0,
            };
            let half_width_px = 0.5 * bin_px.min(f64::from(width)) + 0.5;
            let Some(rows) = centre_span(top.y.min(bottom.y) - 0.5, top.y.max(bottom.y) + 0.5, height) else {
                continue;
            };
            for row in rows.0..=rows.1 {
                let centre_v = (f64::from(row) + 0.5).clamp(top.y.min(bottom.y), top.y.max(bottom.y));
                let along = if (bottom.y - top.y).abs() > 1e-9 { (centre_v - top.y) / (bottom.y - top.y) } else { 0.0 };
                let u = top.x + (bottom.x - top.x) * along;
                if let Some((first, last)) = centre_span(u - half_width_px, u + half_width_px, width) {
                    for column in first..=last {
                        sight.obstacle[row as usize * width as usize + column as usize] = true;
                        let nearest = &mut sight.nearest_obstacle_m[column as usize];
                        *nearest = nearest.min(range_m);
                    }
                }
            }
        }
        sight
    }

    /// Whether pixel (u, v) shows an obstacle.
    pub(super) fn is_obstacle(&self, u: u32, v: u32) -> bool {
        self.obstacle[v as usize * self.width as usize + u as usize]
    }

    /// Whether the laser vouches for the ground point seen in column `u`: within reach and
    /// nearer than the first obstacle in that column.
    pub(super) fn sees_ground(&self, u: u32, ground: &Point3<f64>) -> bool {
        let range_m = self.range_m(ground);
        range_m <= self.reach_m && range_m <= self.nearest_obstacle_m[u as usize]
    }

    /// Horizontal range from the laser, metres.
    fn range_m(&self, p: &Point3<f64>) -> f64 {
        (Point2::new(p.x, p.y) - self.laser_xy).norm()
    }
}
