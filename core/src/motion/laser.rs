//! Obstacle cells straight from a laser's range image, through a table built once per laser.
//!
//! A return on ray i at r millimetres is the vehicle-frame point o + dᵢ·r/1000
//! ([`Laser::point`]). Each coordinate of it is a rounded product plus a rounded sum, so it is a
//! monotone function of r, and every test [`obstacle_cells`] makes of a point (height between
//! the configured bounds, x and y on the grid) holds for a prefix or a suffix of the possible
//! ranges. Together they hold for one interval of millimetres per ray, found once by binary
//! search over the 16-bit ranges with the very arithmetic of the point. Per frame a return
//! then costs two integer comparisons, and only the returns that are obstacles are turned
//! into points and cells: the same cells as [`obstacle_cells`] of the scan's points, to the
//! bit (tested below on every ray at its interval's edges and on the demo drive).

use super::MotionConfig;
use super::cells::obstacle_cells;
use super::grid::{CellMarker, Grid, GridSpec, Layout};
use crate::drive::LaserScan;
use crate::geometry::Laser;

/// The ranges (millimetres, inclusive) at which one ray's return is an obstacle on the grid;
/// `lo > hi` when there are none. 0 (no return) is never inside.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Interval {
    lo: u16,
    hi: u16,
}

const EMPTY: Interval = Interval { lo: 1, hi: 0 };

/// A laser's ray table over a grid: which ranges of each range-image cell are obstacles, and
/// the ray's direction for the cell they fall in.
#[derive(Debug, Clone)]
pub struct LaserProjector {
    laser: Laser,
    spec: GridSpec,
    config: MotionConfig,
    /// Mount origin in the vehicle frame (x, y), metres.
    origin_xy: [f64; 2],
    /// Per ray (beam-major, `azimuth_bins` per beam): the obstacle ranges.
    intervals: Vec<Interval>,
    /// Per ray: the vehicle-frame direction's x and y.
    directions_xy: Vec<[f64; 2]>,
    /// Per beam: the bins from its first to its last ray that can see an obstacle on the grid
    /// (a sector ahead; the rays behind and those that stay above or below the obstacle
    /// heights are never looked at).
    spans: Vec<std::ops::Range<usize>>,
}

impl LaserProjector {
    /// The table of `laser` over `spec` for the obstacle heights of `config`.
    pub fn new(laser: &Laser, spec: &GridSpec, config: &MotionConfig) -> Self {
        let origin = laser.vehicle_from_laser().translation.vector;
        let (beams, bins) = (laser.beam_elevations_rad().len(), laser.azimuth_bins());
        let mut intervals = Vec::with_capacity(beams * bins);
        let mut directions_xy = Vec::with_capacity(beams * bins);
        for beam in 0..beams {
            for bin in 0..bins {
                let d = laser.beam_direction_vehicle(beam, bin);
                // Exactly `Laser::point` at f64::from(mm) * 1e-3, then obstacle_cells' test.
                let is_obstacle = |mm: u16| {
                    let r = f64::from(mm) * 1e-3;
                    let (x, y, z) = (origin.x + d.x * r, origin.y + d.y * r, origin.z + d.z * r);
                    (z >= config.obstacle_min_height_m) & (z <= config.obstacle_max_height_m) & spec.contains(x, y)
                };
                let monotone = [
                    (d.z, origin.z, config.obstacle_min_height_m, Bound::AtLeast),
                    (d.z, origin.z, config.obstacle_max_height_m, Bound::AtMost),
                    (d.x, origin.x, spec.x_min_m(), Bound::AtLeast),
                    (d.x, origin.x, spec.x_max_m(), Bound::Below),
                    (d.y, origin.y, spec.y_min_m(), Bound::AtLeast),
                    (d.y, origin.y, spec.y_max_m(), Bound::Below),
                ];
                let mut interval = Interval { lo: 1, hi: u16::MAX };
                for (slope, start, limit, bound) in monotone {
                    let holds = |mm: u16| bound.holds(start + slope * (f64::from(mm) * 1e-3), limit);
                    interval = intersect(interval, true_interval(holds, interval));
                }
                debug_assert!(interval.lo > interval.hi || (is_obstacle(interval.lo) && is_obstacle(interval.hi)));
                intervals.push(interval);
                directions_xy.push([d.x, d.y]);
            }
        }
        let spans = intervals
            .chunks(bins)
            .map(|beam| {
                let seen = |i: &Interval| i.lo <= i.hi;
                match (beam.iter().position(seen), beam.iter().rposition(seen)) {
                    (Some(first), Some(last)) => first..last + 1,
                    _ => 0..0,
                }
            })
            .collect();
        let origin_xy = [origin.x, origin.y];
        Self { laser: laser.clone(), spec: *spec, config: config.clone(), origin_xy, intervals, directions_xy, spans }
    }

    /// The grid this table maps onto.
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    /// The cells holding an obstacle return of `scan`: [`obstacle_cells`] of its points. A
    /// range image goes through the table; a point scan has no rays and takes the points' way.
    pub fn obstacle_cells(&self, scan: &LaserScan, layout: Layout) -> Grid<bool> {
        let LaserScan::RangeImage { beams, bins, range_mm } = scan else {
            return obstacle_cells(&scan.points_vehicle(&self.laser), &self.spec, &self.config, layout);
        };
        let laser_bins = self.laser.azimuth_bins();
        // As `LaserScan::points_vehicle`: the rays both the scan and the laser have.
        let rows = (*beams).min(self.laser.beam_elevations_rad().len());
        let cols = (*bins).min(laser_bins);
        let (mut marker, mut cells) = (CellMarker::new(), vec![false; self.spec.len()]);
        for (beam, span) in self.spans.iter().enumerate().take(rows) {
            let span = span.start..span.end.min(cols);
            let Some(ranges) = range_mm.get(beam * bins + span.start..beam * bins + span.end) else {
                continue;
            };
            let rays = beam * laser_bins + span.start..beam * laser_bins + span.end;
            for ((&mm, interval), &[dx, dy]) in
                ranges.iter().zip(&self.intervals[rays.clone()]).zip(&self.directions_xy[rays])
            {
                // Obstacles come in long runs of neighbouring rays, so this branch predicts well.
                if (interval.lo <= mm) & (mm <= interval.hi) {
                    let r = f64::from(mm) * 1e-3;
                    let scaled = self.spec.scaled(self.origin_xy[0] + dx * r, self.origin_xy[1] + dy * r);
                    marker.mark(&self.spec, &mut cells, scaled);
                }
            }
        }
        Grid::from_row_major(self.spec, layout, cells)
    }
}

/// Which side of a limit a coordinate must be on.
#[derive(Debug, Clone, Copy)]
enum Bound {
    AtLeast,
    AtMost,
    Below,
}

impl Bound {
    fn holds(self, value: f64, limit: f64) -> bool {
        match self {
            Self::AtLeast => value >= limit,
            Self::AtMost => value <= limit,
            Self::Below => value < limit,
        }
    }
}

/// The millimetres of `within` where `holds` is true, for a `holds` that is monotone over
/// them (true on a prefix or on a suffix).
fn true_interval(holds: impl Fn(u16) -> bool, within: Interval) -> Interval {
    if within.lo > within.hi {
        return EMPTY;
    }
    let (lo, hi) = (within.lo, within.hi);
    match (holds(lo), holds(hi)) {
        (true, true) => within,
        (false, false) => EMPTY,
        // A prefix: the last true one.
        (true, false) => Interval { lo, hi: last_where(&holds, lo, hi) },
        // A suffix: the first true one.
        (false, true) => Interval { lo: last_where(|mm| !holds(mm), lo, hi) + 1, hi },
    }
}

/// The last mm in [lo, hi) where `p` holds, for `p` true at lo, false at hi and true on a
/// prefix in between.
fn last_where(p: impl Fn(u16) -> bool, mut lo: u16, mut hi: u16) -> u16 {
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if p(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

fn intersect(a: Interval, b: Interval) -> Interval {
    let i = Interval { lo: a.lo.max(b.lo), hi: a.hi.min(b.hi) };
    if i.lo > i.hi { EMPTY } else { i }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    use proptest::prelude::*;

    fn range_image(laser: &Laser, range_at: impl Fn(usize, usize) -> u16) -> LaserScan {
        let (beams, bins) = (laser.beam_elevations_rad().len(), laser.azimuth_bins());
        let range_mm = (0..beams * bins).map(|i| range_at(i / bins, i % bins)).collect();
        LaserScan::RangeImage { beams, bins, range_mm }
    }

    fn via_points(laser: &Laser, scan: &LaserScan, spec: &GridSpec, config: &MotionConfig) -> Grid<bool> {
        obstacle_cells(&scan.points_vehicle(laser), spec, config, Layout::RowMajor)
    }

    #[test]
    fn every_rays_interval_edges_agree_with_the_points_test() {
        // A tilted, offset mount, so every coordinate depends on the range with its own slope.
        let mount = Isometry3::from_parts(
            Translation3::new(0.7, -0.2, 1.85),
            UnitQuaternion::from_euler_angles(0.03, -0.05, 0.4),
        );
        let laser = Laser::new(mount, Laser::vlp16().beam_elevations_rad().to_vec(), 360, 100.0).unwrap();
        let config = MotionConfig::default();
        let spec = GridSpec::from_config(&config).unwrap();
        let table = LaserProjector::new(&laser, &spec, &config);
        let obstacle_rays = table.intervals.iter().filter(|i| i.lo <= i.hi).count();
        assert!(obstacle_rays > 100, "{obstacle_rays} rays can see an obstacle on the grid");
        // Each ray at its interval's first and last millimetre and one outside each edge.
        for offset in [-1i32, 0] {
            for edge in [Edge::Lo, Edge::Hi] {
                let scan = range_image(&laser, |beam, bin| {
                    let i = table.intervals[beam * 360 + bin];
                    let mm = match edge {
                        Edge::Lo if i.lo <= i.hi => i32::from(i.lo) + offset,
                        Edge::Hi if i.lo <= i.hi => i32::from(i.hi) - offset,
                        _ => 5_000,
                    };
                    mm.clamp(0, i32::from(u16::MAX)) as u16
                });
                let expected = via_points(&laser, &scan, &spec, &config);
                assert_eq!(table.obstacle_cells(&scan, Layout::RowMajor), expected, "{edge:?} {offset}");
            }
        }
    }

    #[derive(Debug, Clone, Copy)]
    enum Edge {
        Lo,
        Hi,
    }

    #[test]
    fn a_point_scan_takes_the_points_way_and_a_smaller_range_image_its_own_rays() {
        let laser = Laser::vlp16();
        let config = MotionConfig::default();
        let spec = GridSpec::from_config(&config).unwrap();
        let table = LaserProjector::new(&laser, &spec, &config);
        let points =
            LaserScan::Points(vec![crate::drive::LaserPoint { x_m: 8.1, y_m: 0.1, z_m: -0.9, intensity: 1.0 }]);
        assert_eq!(table.obstacle_cells(&points, Layout::RowMajor).set_cells(), vec![(16, 30)]);
        // 8 beams × 100 bins: rows and columns beyond are not the laser's rays; none panics.
        let small = LaserScan::RangeImage { beams: 8, bins: 100, range_mm: vec![4_000; 800] };
        assert_eq!(
            table.obstacle_cells(&small, Layout::ColumnMajor),
            via_points(&laser, &small, &spec, &config).to_layout(Layout::ColumnMajor)
        );
    }

    proptest! {
        #[test]
        fn any_range_image_gives_the_cells_of_its_points(seed in any::<u64>(), scale in 1u32..40) {
            let laser = Laser::new(Isometry3::translation(0.3, 0.1, 1.9), Laser::vlp16().beam_elevations_rad().to_vec(), 90, 100.0).unwrap();
            let config = MotionConfig::default();
            let spec = GridSpec::from_config(&config).unwrap();
            let table = LaserProjector::new(&laser, &spec, &config);
            let scan = range_image(&laser, |beam, bin| {
                let h = (seed ^ ((beam * 90 + bin) as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                ((h >> 40) as u32 % (scale * 1_000)) as u16
            });
            prop_assert_eq!(table.obstacle_cells(&scan, Layout::RowMajor), via_points(&laser, &scan, &spec, &config));
        }
    }
}
