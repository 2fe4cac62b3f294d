//! The human command a frame is judged against (paper §"Motion generation result": the
//! actual trajectory curvature), and the speed that decides whether a frame is judged at all.

use crate::dataset::future_heading_change;
use crate::drive::TimedPose;

/// The demonstrated curvature at frame `t`, 1/m: the heading change from pose `t` to the
/// first pose at least `lookahead_m` of travel later, over the travel between them. `None`
/// when the drive ends before that much travel (or `t` is past its end).
pub fn human_curvature(poses: &[TimedPose], t: usize, lookahead_m: f64) -> Option<f64> {
    let ahead = poses.get(t..)?;
    let mut travelled_m = 0.0;
    let end = ahead.windows(2).position(|w| {
        travelled_m += (w[1].pose.x_m - w[0].pose.x_m).hypot(w[1].pose.y_m - w[0].pose.y_m);
        travelled_m >= lookahead_m
    })?;
    let (change_rad, reached) = *future_heading_change(&ahead[..=end + 1], lookahead_m).first()?;
    (reached && travelled_m > 0.0).then_some(change_rad / travelled_m)
}

/// The planar speed at frame `t` from the poses around it (forward difference, backward at
/// the last frame), m/s; `None` for a drive of fewer than two poses or a non-increasing time.
pub fn speed_mps(poses: &[TimedPose], t: usize) -> Option<f64> {
    let (a, b) = if t + 1 < poses.len() {
        (poses.get(t)?, poses.get(t + 1)?)
    } else {
        (poses.get(t.checked_sub(1)?)?, poses.get(t)?)
    };
    let dt_s = b.t_s - a.t_s;
    (dt_s > 0.0).then(|| (b.pose.x_m - a.pose.x_m).hypot(b.pose.y_m - a.pose.y_m) / dt_s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Pose2, Pose3};

    /// Poses every `spacing_m` along a circle of curvature `k` (straight for 0), 0.3 s apart.
    fn circle(k: f64, spacing_m: f64, count: usize) -> Vec<TimedPose> {
        (0..count)
            .map(|i| {
                let s = i as f64 * spacing_m;
                let p = crate::motion::curves::arc_point(k, s);
                TimedPose { t_s: 0.3 * i as f64, pose: Pose3::planar(Pose2::new(p.x, p.y, k * s)) }
            })
            .collect()
    }

    #[test]
    fn a_circle_gives_its_curvature_and_a_straight_line_zero() {
        for k in [-0.2, -0.05, 0.0, 0.1] {
            let poses = circle(k, 0.5, 40);
            let measured = human_curvature(&poses, 3, 5.0).unwrap();
            // Chords are slightly shorter than the arc: 1 − (k·0.5)²/24 at most 4e-4 off.
            assert!((measured - k).abs() < 1e-3 * k.abs().max(1e-9), "{k}: {measured}");
        }
    }

    #[test]
    fn the_end_of_a_drive_has_no_human_curvature() {
        let poses = circle(0.1, 0.5, 20);
        assert!(human_curvature(&poses, 8, 5.0).is_some(), "9.5 m − 4 m leaves 5.5 m");
        assert!(human_curvature(&poses, 12, 5.0).is_none(), "3.5 m left");
        assert!(human_curvature(&poses, 50, 5.0).is_none());
        let standing = vec![TimedPose::default(); 10];
        assert!(human_curvature(&standing, 0, 5.0).is_none());
    }

    #[test]
    fn speed_is_travel_over_time_between_neighbouring_frames() {
        let poses = circle(0.0, 0.6, 5);
        assert!((speed_mps(&poses, 0).unwrap() - 2.0).abs() < 1e-12);
        assert!((speed_mps(&poses, 4).unwrap() - 2.0).abs() < 1e-12, "backward at the end");
        assert_eq!(speed_mps(&poses[..1], 0), None);
        assert_eq!(speed_mps(&[TimedPose::default(); 3], 1), None, "no time passes");
    }
}
