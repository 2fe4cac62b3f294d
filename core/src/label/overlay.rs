//! Overlays on camera frames, as in the paper's figures: the label tinted over the image, the
//! local route image inset in the top-left corner, a region's smoothed boundaries. Dataset
//! previews, report panels and the GUI draw with them.

use super::Class;
use image::{GrayImage, RgbImage};

/// The camera frame with the label tinted over it (intention green, obstacle red, unknown
/// darkened), a predicted intention mask in magenta, and the route image inset in the top-left
/// corner with a white frame.
pub fn compose(
    camera: &RgbImage,
    label: Option<&GrayImage>,
    intention: Option<&GrayImage>,
    route: Option<&RgbImage>,
) -> RgbImage {
    let mut out = camera.clone();
    if let Some(label) = label {
        tint_label(&mut out, label);
    }
    if let Some(mask) = intention {
        for (u, v, px) in out.enumerate_pixels_mut() {
            if mask.get_pixel_checked(u, v).is_some_and(|m| m.0[0] != 0) {
                px.0 = [0, 1, 2].map(|k| ((u16::from(px.0[k]) + [230u16, 40, 230][k]) / 2) as u8);
            }
        }
    }
    if let Some(route) = route {
        inset(&mut out, route);
    }
    out
}

/// Tints `out` by the class ids in `label`.
fn tint_label(out: &mut RgbImage, label: &GrayImage) {
    for (u, v, px) in out.enumerate_pixels_mut() {
        let Some(id) = label.get_pixel_checked(u, v) else { continue };
        let tint = |c: [u8; 3], t: [f32; 3], a: f32| {
            [0, 1, 2].map(|k| (f32::from(c[k]) * (1.0 - a) + t[k] * a).round().clamp(0.0, 255.0) as u8)
        };
        px.0 = match Class::try_from(id.0[0]) {
            Ok(Class::Intention) => tint(px.0, [40.0, 220.0, 60.0], 0.45),
            Ok(Class::Obstacle) => tint(px.0, [230.0, 40.0, 40.0], 0.35),
            Ok(Class::Unknown) => tint(px.0, [0.0, 0.0, 0.0], 0.25),
            _ => px.0,
        };
    }
}

/// Draws `route` into the top-left corner of `out` with a white frame.
fn inset(out: &mut RgbImage, route: &RgbImage) {
    // Inset: one third of the frame's width, keeping the route image's aspect.
    let inset_w = (out.width() / 3).max(1);
    let inset_h = (u64::from(inset_w) * u64::from(route.height()) / u64::from(route.width().max(1))).max(1) as u32;
    let inset = image::imageops::resize(route, inset_w, inset_h, image::imageops::FilterType::Triangle);
    for (u, v, px) in inset.enumerate_pixels() {
        if let Some(dst) = out.get_pixel_mut_checked(u + 2, v + 2) {
            *dst = *px;
        }
    }
    for u in 0..inset_w + 4 {
        for v in [0, 1, inset_h + 2, inset_h + 3] {
            if let Some(dst) = out.get_pixel_mut_checked(u, v) {
                dst.0 = [255, 255, 255];
            }
        }
    }
    for v in 0..inset_h + 4 {
        for u in [0, 1, inset_w + 2, inset_w + 3] {
            if let Some(dst) = out.get_pixel_mut_checked(u, v) {
                dst.0 = [255, 255, 255];
            }
        }
    }
}

/// The left and right boundaries of a mask's region, smoothed: per row (every 4th), the first
/// and last set pixel, as Catmull–Rom splines sampled 4 times per span. Image pixels.
pub fn boundaries(mask: &GrayImage) -> [Vec<[f32; 2]>; 2] {
    let mut left = Vec::new();
    let mut right = Vec::new();
    for v in (0..mask.height()).step_by(4) {
        let set: Vec<u32> = (0..mask.width()).filter(|&u| mask.get_pixel(u, v).0[0] != 0).collect();
        if let (Some(&a), Some(&b)) = (set.first(), set.last()) {
            left.push([a as f32, v as f32 + 0.5]);
            right.push([b as f32 + 1.0, v as f32 + 0.5]);
        }
    }
    [catmull_rom(&left, 4), catmull_rom(&right, 4)]
}

/// A Catmull–Rom spline through `points` (ends clamped), `per_span` samples per span.
pub fn catmull_rom(points: &[[f32; 2]], per_span: usize) -> Vec<[f32; 2]> {
    if points.len() < 3 {
        return points.to_vec();
    }
    let at = |k: isize| points[k.clamp(0, points.len() as isize - 1) as usize];
    let mut out = Vec::new();
    for k in 0..points.len() as isize - 1 {
        let (p0, p1, p2, p3) = (at(k - 1), at(k), at(k + 1), at(k + 2));
        for s in 0..per_span {
            let t = s as f32 / per_span as f32;
            let (t2, t3) = (t * t, t * t * t);
            let f = |i: usize| {
                0.5 * (2.0 * p1[i]
                    + (-p0[i] + p2[i]) * t
                    + (2.0 * p0[i] - 5.0 * p1[i] + 4.0 * p2[i] - p3[i]) * t2
                    + (-p0[i] + 3.0 * p1[i] - 3.0 * p2[i] + p3[i]) * t3)
            };
            out.push([f(0), f(1)]);
        }
    }
    out.extend(points.last().copied());
    out
}

/// The paper's sample panel: prediction green, demonstration red, both blue, the prediction's
/// boundaries yellow, the route inset top-left.
pub fn sample_panel(camera: &RgbImage, prediction: &GrayImage, label: &GrayImage, route: &RgbImage) -> RgbImage {
    let mut out = camera.clone();
    for (u, v, px) in out.enumerate_pixels_mut() {
        let (p, d) = (prediction.get_pixel(u, v).0[0] != 0, label.get_pixel(u, v).0[0] != 0);
        let tint = match (p, d) {
            (true, true) => Some([40u16, 90, 240]),
            (true, false) => Some([40, 210, 60]),
            (false, true) => Some([230, 40, 40]),
            _ => None,
        };
        if let Some(t) = tint {
            px.0 = [0, 1, 2].map(|k| ((u16::from(px.0[k]) + t[k]) / 2) as u8);
        }
    }
    for line in boundaries(prediction) {
        for w in line.windows(2) {
            for s in 0..=8 {
                let f = s as f32 / 8.0;
                let (u, v) = (w[0][0] + (w[1][0] - w[0][0]) * f, w[0][1] + (w[1][1] - w[0][1]) * f);
                if let Some(px) = out.get_pixel_mut_checked(u as u32, v as u32) {
                    px.0 = [255, 230, 0];
                }
            }
        }
    }
    compose(&out, None, None, Some(route))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boundaries_follow_a_slanted_region() {
        // A band whose left edge runs from column 10 (top) to 30 (bottom), 20 px wide.
        let mask =
            GrayImage::from_fn(64, 40, |u, v| image::Luma([if u >= 10 + v / 2 && u < 30 + v / 2 { 255 } else { 0 }]));
        let [left, right] = boundaries(&mask);
        assert!(left.len() > 10);
        for p in &left {
            assert!((p[0] - (10.0 + p[1] / 2.0)).abs() < 1.5, "{p:?}");
        }
        for p in &right {
            assert!((p[0] - (30.0 + p[1] / 2.0)).abs() < 1.5, "{p:?}");
        }
    }
}
