//! Ground geometry into the image: clipped at a near plane in front of the camera, projected
//! with [`Camera`], and filled by pixel centre (+0.5, docs/design.md#3-conventions), without anti-aliasing.

use image::{GrayImage, Luma};
use nalgebra::{Point2, Point3};

use super::strip::IntentionStrip;
use crate::geometry::Camera;

/// Depth in front of the camera at which ground geometry is clipped, metres. Clipping (rather
/// than dropping the vertices behind the camera) keeps a strip that starts under the vehicle
/// reaching the image's bottom edge; ground in front of the camera always projects below the
/// horizon, so this is also the horizon clip.
const NEAR_DEPTH_M: f64 = 0.05;

/// The intention region of `strip` as a 0/255 mask of the camera's image size.
pub fn intention_mask(camera: &Camera, strip: &IntentionStrip) -> GrayImage {
    let mut mask = GrayImage::new(camera.width(), camera.height());
    for quad in strip.quads() {
        let corners = quad.map(|p| camera.to_camera(&Point3::new(p.x, p.y, 0.0)));
        let polygon = project_clipped(camera, &corners);
        fill_polygon(&polygon, camera.width(), camera.height(), |u, v| mask.put_pixel(u, v, Luma([255])));
    }
    mask
}

/// Clips a polygon given in the camera optical frame to depth ≥ [`NEAR_DEPTH_M`]
/// (Sutherland–Hodgman against that one plane) and projects it to pixel coordinates.
fn project_clipped(camera: &Camera, polygon: &[Point3<f64>]) -> Vec<Point2<f64>> {
    let inside = |p: &Point3<f64>| p.z >= NEAR_DEPTH_M;
    let mut clipped = Vec::with_capacity(polygon.len() + 1);
    for (i, current) in polygon.iter().enumerate() {
        let previous = &polygon[(i + polygon.len() - 1) % polygon.len()];
        if inside(current) != inside(previous) {
            clipped.push(near_crossing(previous, current));
        }
        if inside(current) {
            clipped.push(*current);
        }
    }
    clipped.iter().filter_map(|p| camera.project_camera(p)).collect()
}

/// The segment `a`–`b` (camera optical frame) clipped to depth ≥ [`NEAR_DEPTH_M`] and
/// projected, or `None` when all of it lies closer.
pub(super) fn project_segment_clipped(camera: &Camera, a: &Point3<f64>, b: &Point3<f64>) -> Option<[Point2<f64>; 2]> {
    let clip = |p: &Point3<f64>, other: &Point3<f64>| if p.z >= NEAR_DEPTH_M { *p } else { near_crossing(p, other) };
    if a.z < NEAR_DEPTH_M && b.z < NEAR_DEPTH_M {
        return None;
    }
    Some([camera.project_camera(&clip(a, b))?, camera.project_camera(&clip(b, a))?])
}

/// Where the segment `a`–`b`, which crosses the near plane, meets it.
fn near_crossing(a: &Point3<f64>, b: &Point3<f64>) -> Point3<f64> {
    let t = (NEAR_DEPTH_M - a.z) / (b.z - a.z);
    a + (b - a) * t
}

/// Calls `visit(u, v)` for every pixel of a `width` × `height` image whose centre lies inside
/// `polygon` (even-odd rule; a centre exactly on an edge counts for the polygon on its right or
/// below, so polygons sharing an edge neither overlap nor leave a gap). Polygons with
/// non-finite vertices draw nothing.
pub(super) fn fill_polygon(polygon: &[Point2<f64>], width: u32, height: u32, mut visit: impl FnMut(u32, u32)) {
    if polygon.len() < 3 || polygon.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
        return;
    }
    let (min_v, max_v) =
        polygon.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p.y), hi.max(p.y)));
    let Some(rows) = centre_span(min_v, max_v, height) else {
        return;
    };
    let mut crossings = Vec::new();
    for row in rows.0..=rows.1 {
        let centre_v = f64::from(row) + 0.5;
        crossings.clear();
        for (i, a) in polygon.iter().enumerate() {
            let b = &polygon[(i + 1) % polygon.len()];
            if (a.y <= centre_v) != (b.y <= centre_v) {
                crossings.push(a.x + (centre_v - a.y) * (b.x - a.x) / (b.y - a.y));
            }
        }
        crossings.sort_by(f64::total_cmp);
        for pair in crossings.chunks_exact(2) {
            if let Some((first, last)) = centre_span(pair[0], pair[1], width) {
                (first..=last).for_each(|column| visit(column, row));
            }
        }
    }
}

/// The pixel indices in `0..len` whose centres (index + 0.5) lie in `[lo, hi)`, as an
/// inclusive range, or `None` when there are none.
pub(super) fn centre_span(lo: f64, hi: f64, len: u32) -> Option<(u32, u32)> {
    let first = (lo - 0.5).ceil().max(0.0);
    let last = ((hi - 0.5).ceil() - 1.0).min(f64::from(len) - 1.0);
    // Both are whole numbers in 0..len when first <= last, so the casts are exact.
    (first <= last).then_some((first as u32, last as u32))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose2;
    use crate::label::strip::tests::left_turn;

    fn filled(polygon: &[Point2<f64>], width: u32, height: u32) -> Vec<(u32, u32)> {
        let mut pixels = Vec::new();
        fill_polygon(polygon, width, height, |u, v| pixels.push((u, v)));
        pixels
    }

    #[test]
    fn a_square_fills_exactly_the_pixels_whose_centres_it_contains() {
        let square = [Point2::new(1.0, 1.0), Point2::new(3.0, 1.0), Point2::new(3.0, 3.0), Point2::new(1.0, 3.0)];
        assert_eq!(filled(&square, 8, 8), vec![(1, 1), (2, 1), (1, 2), (2, 2)]);
        let shifted = square.map(|p| Point2::new(p.x + 0.6, p.y + 0.6));
        assert_eq!(filled(&shifted, 8, 8), vec![(2, 2), (3, 2), (2, 3), (3, 3)]);
        let clipped = square.map(|p| Point2::new(p.x * 10.0 - 20.0, p.y * 10.0 - 20.0));
        assert_eq!(filled(&clipped, 4, 3).len(), 12, "a polygon larger than the image fills all of it");
        assert!(filled(&[Point2::new(f64::NAN, 0.0), Point2::new(5.0, 0.0), Point2::new(5.0, 5.0)], 8, 8).is_empty());
    }

    #[test]
    fn polygons_sharing_an_edge_neither_overlap_nor_leave_a_gap() {
        let p = |x: f64, y: f64| Point2::new(x, y);
        // The first diagonal runs through pixel centres, the second between them.
        for (top, bottom) in [(p(0.0, 0.0), p(8.0, 8.0)), (p(0.3, 0.0), p(7.7, 8.0))] {
            let left = filled(&[p(0.0, 0.0), top, bottom, p(0.0, 8.0)], 8, 8);
            let right = filled(&[top, p(8.0, 0.0), p(8.0, 8.0), bottom], 8, 8);
            let mut all: Vec<_> = left.iter().chain(&right).copied().collect();
            all.sort_unstable();
            all.dedup();
            assert_eq!((all.len(), left.len() + right.len()), (64, 64), "diagonal {top}–{bottom}");
        }
    }

    #[test]
    fn a_straight_strip_projects_to_the_analytic_trapezoid() {
        let camera = Camera::default_front();
        let track: Vec<Pose2> = (0..40).map(|i| Pose2::new(f64::from(i), 0.0, 0.0)).collect();
        let strip = IntentionStrip::from_track(&track, 25.0, 2.0, 0.25).unwrap();
        let mask = intention_mask(&camera, &strip);
        let far_row = camera.project(&Point3::new(25.0, 0.0, 0.0)).unwrap().y;
        assert_eq!(mask.get_pixel(324, 313).0[0], 255, "the strip reaches the image bottom");
        for v in [(far_row + 2.0) as u32, 200, 250, 313] {
            let ground = camera.back_project_ground(camera.intrinsics().cx, f64::from(v) + 0.5).unwrap();
            let left = camera.project(&Point3::new(ground.x, 1.0, 0.0)).unwrap().x;
            let right = camera.project(&Point3::new(ground.x, -1.0, 0.0)).unwrap().x;
            let row: Vec<u32> = (0..camera.width()).filter(|&u| mask.get_pixel(u, v).0[0] == 255).collect();
            let (first, last) = (f64::from(row[0]), f64::from(row[row.len() - 1]) + 1.0);
            assert!(
                (first - left).abs() <= 1.0 && (last - right).abs() <= 1.0,
                "row {v}: {first}..{last} vs {left:.2}..{right:.2}"
            );
            assert_eq!(row.len() as u32, row[row.len() - 1] - row[0] + 1, "row {v} has no holes");
        }
        assert!(
            (0..camera.width()).all(|u| mask.get_pixel(u, (far_row - 1.0) as u32).0[0] == 0),
            "nothing beyond 25 m"
        );
    }

    #[test]
    fn a_left_turn_bends_the_region_left_with_distance() {
        let camera = Camera::default_front();
        let strip = IntentionStrip::from_track(&left_turn(30.0, 1.5, 30), 25.0, 2.0, 0.25).unwrap();
        let mask = intention_mask(&camera, &strip);
        let centre_column = |v: u32| {
            let row: Vec<u32> = (0..camera.width()).filter(|&u| mask.get_pixel(u, v).0[0] == 255).collect();
            f64::from(row[0] + row[row.len() - 1]) / 2.0
        };
        let rows_far_to_near = [camera.project(&Point3::new(20.0, 0.0, 0.0)).unwrap().y as u32, 180, 220, 300];
        let centres: Vec<f64> = rows_far_to_near.iter().map(|&v| centre_column(v)).collect();
        assert!(centres.windows(2).all(|w| w[0] < w[1]), "farther rows lie farther left: {centres:?}");
        assert!(centres[0] < 324.0 - 50.0, "{centres:?}");
    }

    #[test]
    fn segments_are_clipped_at_the_near_plane() {
        let camera = Camera::default_front();
        let behind = Point3::new(0.0, 0.0, -1.0);
        let ahead = Point3::new(0.0, 0.5, 5.0);
        let [a, b] = project_segment_clipped(&camera, &behind, &ahead).unwrap();
        // The segment meets depth 0.05 m at 1.05 / 6 of its way, at y = 0.5 · 1.05 / 6.
        let crossing = camera.project_camera(&Point3::new(0.0, 0.5 * 1.05 / 6.0, 0.05)).unwrap();
        assert!((a - crossing).norm() < 1e-9 && (b - camera.project_camera(&ahead).unwrap()).norm() < 1e-9);
        assert!(project_segment_clipped(&camera, &behind, &Point3::new(1.0, 0.0, -3.0)).is_none());
    }
}
