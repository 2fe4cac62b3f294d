//! Polylines in the map frame: arc lengths, the pose at an arc length, lateral offsets,
//! point-in-polygon. Roads, lane paths, agent paths and footprints are all polylines.

use nalgebra::{Point2, Vector2};

use super::Pose2;

/// Resamples `points` every `step_m` and offsets each sample to the left by the offset
/// interpolated from `offsets_m` (negative = right), along a smoothed normal.
pub fn offset_polyline(points: &[Point2<f64>], offsets_m: &[f64], step_m: f64) -> Vec<Point2<f64>> {
    let cumulative = cumulative_lengths(points);
    let total = *cumulative.last().unwrap_or(&0.0);
    if points.len() < 2 || total <= 0.0 {
        return Vec::new();
    }
    let n = (total / step_m).ceil() as usize + 1;
    let samples: Vec<(Point2<f64>, f64)> = (0..n)
        .map(|i| {
            let s = (i as f64 * step_m).min(total);
            let k = cumulative.partition_point(|&c| c <= s).clamp(1, points.len() - 1);
            let seg = (cumulative[k] - cumulative[k - 1]).max(1e-9);
            let f = ((s - cumulative[k - 1]) / seg).clamp(0.0, 1.0);
            let p = points[k - 1] + (points[k] - points[k - 1]) * f;
            let o = offsets_m[k - 1] + (offsets_m[k] - offsets_m[k - 1]) * f;
            (p, o)
        })
        .collect();
    // Smooth the tangent over ±3 m so offsets round corners instead of folding over.
    let half = (3.0 / step_m).round() as usize;
    (0..n)
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + half).min(n - 1);
            let t = samples[hi].0 - samples[lo].0;
            let t = if t.norm() > 1e-9 { t.normalize() } else { Vector2::x() };
            let normal = Vector2::new(-t.y, t.x);
            samples[i].0 + normal * samples[i].1
        })
        .collect()
}

/// Length of a polyline, metres.
pub fn length_m(points: &[Point2<f64>]) -> f64 {
    points.windows(2).map(|p| (p[1] - p[0]).norm()).sum()
}

/// Arc length at each vertex of a polyline.
pub fn cumulative_lengths(points: &[Point2<f64>]) -> Vec<f64> {
    let mut out = Vec::with_capacity(points.len());
    let mut acc = 0.0;
    for (i, p) in points.iter().enumerate() {
        if i > 0 {
            acc += (p - points[i - 1]).norm();
        }
        out.push(acc);
    }
    out
}

/// The pose (position and heading) at arc length `s` along a polyline.
pub fn point_at_arc(points: &[Point2<f64>], cumulative: &[f64], s: f64) -> Pose2 {
    let k = cumulative.partition_point(|&c| c <= s).clamp(1, points.len() - 1);
    let seg = (cumulative[k] - cumulative[k - 1]).max(1e-9);
    let f = ((s - cumulative[k - 1]) / seg).clamp(0.0, 1.0);
    let d = points[k] - points[k - 1];
    let p = points[k - 1] + d * f;
    Pose2::new(p.x, p.y, d.y.atan2(d.x))
}

/// Even-odd point-in-polygon test.
pub fn point_in_polygon(poly: &[Point2<f64>], p: Point2<f64>) -> bool {
    let mut inside = false;
    let n = poly.len();
    let mut j = n.wrapping_sub(1);
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            inside = !inside;
        }
        j = i;
    }
    inside
}
