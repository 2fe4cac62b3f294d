//! Carrying a corrected intention label to later frames: every pixel of the later frame is
//! back-projected to the ground (flat-ground assumption), moved by the ego-motion between the
//! two poses into the earlier vehicle frame and looked up in the earlier label.

use super::{Class, LabelMap};
use crate::geometry::{Camera, Pose2};
use nalgebra::{Point2, Point3};

/// `target` (frame at `pose_to`) with its intention replaced by `source`'s (frame at
/// `pose_from`) warped along the ground plane; other classes of `target` are kept, and its
/// intention pixels the warped region does not cover become free ground.
pub fn propagate_intention(
    source: &LabelMap,
    pose_from: &Pose2,
    target: &LabelMap,
    pose_to: &Pose2,
    camera: &Camera,
) -> LabelMap {
    let mut out = target.clone();
    for v in 0..target.height() {
        for u in 0..target.width() {
            let warped = camera
                .back_project_ground(f64::from(u) + 0.5, f64::from(v) + 0.5)
                .map(|g| pose_from.inverse_transform_point(pose_to.transform_point(Point2::new(g.x, g.y))))
                .and_then(|p| camera.project_in_image(&Point3::new(p.x, p.y, 0.0)))
                .and_then(|uv| source.class_at(uv.x as u32, uv.y as u32))
                == Some(Class::Intention);
            if warped {
                out.set(u, v, Class::Intention);
            } else if target.class_at(u, v) == Some(Class::Intention) {
                out.set(u, v, Class::Free);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strip_label(camera: &Camera, x_range: (f64, f64), y_half: f64) -> LabelMap {
        let mut map = LabelMap::filled(camera.width(), camera.height(), Class::Free);
        for v in 0..camera.height() {
            for u in 0..camera.width() {
                if let Some(g) = camera.back_project_ground(f64::from(u) + 0.5, f64::from(v) + 0.5)
                    && g.x >= x_range.0
                    && g.x <= x_range.1
                    && g.y.abs() <= y_half
                {
                    map.set(u, v, Class::Intention);
                }
            }
        }
        map
    }

    #[test]
    fn standing_still_keeps_the_region_and_driving_on_moves_it_by_the_ego_motion() {
        let camera = Camera::default_front();
        let source = strip_label(&camera, (6.0, 14.0), 1.0);
        let target = LabelMap::filled(camera.width(), camera.height(), Class::Free);
        let here = Pose2::new(10.0, 5.0, 0.3);
        let same = propagate_intention(&source, &here, &target, &here, &camera);
        let diff = (0..camera.height())
            .flat_map(|v| (0..camera.width()).map(move |u| (u, v)))
            .filter(|&(u, v)| same.class_at(u, v) != source.class_at(u, v))
            .count();
        assert!(diff * 100 < source.count(Class::Intention), "{diff} pixels differ");
        // Two metres further along the heading, the strip is 4–12 m ahead.
        let ahead =
            Pose2 { x_m: here.x_m + 2.0 * here.yaw_rad.cos(), y_m: here.y_m + 2.0 * here.yaw_rad.sin(), ..here };
        let moved = propagate_intention(&source, &here, &target, &ahead, &camera);
        let expected = strip_label(&camera, (4.0, 12.0), 1.0);
        let (a, b) = (moved.count(Class::Intention), expected.count(Class::Intention));
        let both = (0..camera.height())
            .flat_map(|v| (0..camera.width()).map(move |u| (u, v)))
            .filter(|&(u, v)| {
                moved.class_at(u, v) == Some(Class::Intention) && expected.class_at(u, v) == Some(Class::Intention)
            })
            .count();
        assert!(both as f64 > 0.95 * a.max(b) as f64, "overlap {both} of {a} / {b}");
    }

    #[test]
    fn the_target_keeps_its_other_classes_and_loses_its_own_intention() {
        let camera = Camera::default_front();
        let source = LabelMap::filled(camera.width(), camera.height(), Class::Free);
        let mut target = LabelMap::filled(camera.width(), camera.height(), Class::Obstacle);
        target.set(3, camera.height() - 2, Class::Intention);
        let pose = Pose2::new(0.0, 0.0, 0.0);
        let out = propagate_intention(&source, &pose, &target, &pose, &camera);
        assert_eq!(out.class_at(3, camera.height() - 2), Some(Class::Free));
        assert_eq!(out.class_at(4, camera.height() - 2), Some(Class::Obstacle));
    }
}
