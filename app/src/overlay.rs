//! Overlays on camera frames, shared by the GUI and `prepare --preview`: the label tinted
//! over the image and the local route image inset in the top-left corner, as in the paper's
//! figures.

use deepgoal_core::label::Class;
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
