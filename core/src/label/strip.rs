//! The intention strip: the vehicle's future track over a horizon, dilated by the vehicle
//! width, in the current vehicle frame (paper, "Driving intention annotation": future poses
//! projected and dilated with the vehicle width).

use nalgebra::{Point2, Vector2};

use super::LabelError;
use super::config::positive;
use crate::geometry::Pose2;

/// Chords shorter than this (a standing vehicle) carry no travel, metres.
const MIN_CHORD_M: f64 = 1e-6;

/// The ground strip the vehicle sweeps over its future track, in the vehicle frame of the
/// track's first pose: left and right edge points, one pair per centre-line sample.
#[derive(Debug, Clone, PartialEq)]
pub struct IntentionStrip {
    left: Vec<Point2<f64>>,
    right: Vec<Point2<f64>>,
    length_m: f64,
    horizon_m: f64,
}

impl IntentionStrip {
    /// Samples `track` (map-frame poses, the current one first) every `step_m` of travel up
    /// to `horizon_m` and dilates it to `width_m`. Between poses the centre line is the cubic
    /// Hermite curve whose tangents are the poses' headings, so curves stay smooth; a track
    /// shorter than the horizon (the end of a drive) gives a shorter strip.
    pub fn from_track(track: &[Pose2], horizon_m: f64, width_m: f64, step_m: f64) -> Result<Self, LabelError> {
        positive("horizon_m", horizon_m)?;
        positive("vehicle_width_m", width_m)?;
        positive("sample_step_m", step_m)?;
        let Some(current) = track.first() else {
            return Ok(Self { left: Vec::new(), right: Vec::new(), length_m: 0.0, horizon_m });
        };
        let local: Vec<(Point2<f64>, Vector2<f64>)> = track
            .iter()
            .map(|p| {
                let (s, c) = (p.yaw_rad - current.yaw_rad).sin_cos();
                (current.inverse_transform_point(p.position()), Vector2::new(c, s))
            })
            .collect();
        let segments: Vec<Segment> = local
            .windows(2)
            .filter_map(|w| Segment::new(w[0], w[1]))
            .scan(0.0, |start_m, mut segment| {
                segment.start_m = *start_m;
                *start_m += segment.length_m;
                Some(segment)
            })
            .take_while(|segment| segment.start_m < horizon_m)
            .collect();
        let total_m = segments.last().map_or(0.0, |s| s.start_m + s.length_m);
        let length_m = total_m.min(horizon_m);

        let half_width_m = width_m / 2.0;
        let mut strip = Self { left: Vec::new(), right: Vec::new(), length_m, horizon_m };
        let mut push = |centre: Point2<f64>, tangent: Vector2<f64>| {
            let normal = Vector2::new(-tangent.y, tangent.x) * half_width_m;
            strip.left.push(centre + normal);
            strip.right.push(centre - normal);
        };
        if segments.is_empty() {
            push(local[0].0, local[0].1);
            return Ok(strip);
        }
        let samples = (length_m / step_m).ceil() as usize;
        let mut segment = 0;
        for k in 0..=samples {
            let s_m = (k as f64 * step_m).min(length_m);
            while segment + 1 < segments.len() && s_m > segments[segment].start_m + segments[segment].length_m {
                segment += 1;
            }
            let (centre, tangent) = segments[segment].at(s_m);
            push(centre, tangent);
        }
        Ok(strip)
    }

    /// Travel the strip covers, metres: the horizon, or less at the end of a drive.
    pub fn length_m(&self) -> f64 {
        self.length_m
    }

    /// Whether the track was long enough for the full horizon.
    pub fn reaches_horizon(&self) -> bool {
        self.length_m >= self.horizon_m - 1e-9
    }

    /// Left edge points (vehicle frame, metres), one per centre-line sample.
    pub fn left_edge(&self) -> &[Point2<f64>] {
        &self.left
    }

    /// Right edge points (vehicle frame, metres), one per centre-line sample.
    pub fn right_edge(&self) -> &[Point2<f64>] {
        &self.right
    }

    /// The quads between consecutive samples, corners in order left, next left, next right,
    /// right; neighbours share an edge, so their union has no gaps.
    pub fn quads(&self) -> impl Iterator<Item = [Point2<f64>; 4]> + '_ {
        self.left.windows(2).zip(self.right.windows(2)).map(|(l, r)| [l[0], l[1], r[1], r[0]])
    }
}

/// One chord of the track between two poses with non-zero travel.
struct Segment {
    p0: Point2<f64>,
    p1: Point2<f64>,
    /// Tangents at both ends, scaled to the chord length (Hermite form).
    m0: Vector2<f64>,
    m1: Vector2<f64>,
    start_m: f64,
    length_m: f64,
}

impl Segment {
    /// The chord from `a` to `b` (position, unit heading), or `None` when it has no length. A
    /// heading against the direction of travel (reversing) is replaced by the chord's.
    fn new(a: (Point2<f64>, Vector2<f64>), b: (Point2<f64>, Vector2<f64>)) -> Option<Self> {
        let chord = b.0 - a.0;
        let length_m = chord.norm();
        if length_m.is_nan() || length_m <= MIN_CHORD_M {
            return None;
        }
        let along = chord / length_m;
        let tangent = |heading: Vector2<f64>| if heading.dot(&along) > 0.0 { heading } else { along };
        Some(Self {
            p0: a.0,
            p1: b.0,
            m0: tangent(a.1) * length_m,
            m1: tangent(b.1) * length_m,
            start_m: 0.0,
            length_m,
        })
    }

    /// Position and unit tangent at travel `s_m` (chord length stands in for arc length).
    fn at(&self, s_m: f64) -> (Point2<f64>, Vector2<f64>) {
        let t = ((s_m - self.start_m) / self.length_m).clamp(0.0, 1.0);
        let (t2, t3) = (t * t, t * t * t);
        let (p0, p1) = (self.p0.coords, self.p1.coords);
        let position = p0 * (2.0 * t3 - 3.0 * t2 + 1.0)
            + self.m0 * (t3 - 2.0 * t2 + t)
            + p1 * (3.0 * t2 - 2.0 * t3)
            + self.m1 * (t3 - t2);
        let derivative =
            (p0 - p1) * (6.0 * t2 - 6.0 * t) + self.m0 * (3.0 * t2 - 4.0 * t + 1.0) + self.m1 * (3.0 * t2 - 2.0 * t);
        let norm = derivative.norm();
        let tangent = if norm > 1e-12 { derivative / norm } else { (p1 - p0) / self.length_m };
        (Point2::from(position), tangent)
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// Poses along a circle of `radius_m` turning left, `spacing_m` apart, starting at the
    /// origin heading +x.
    pub(in crate::label) fn left_turn(radius_m: f64, spacing_m: f64, count: usize) -> Vec<Pose2> {
        (0..count)
            .map(|i| {
                let angle = i as f64 * spacing_m / radius_m;
                Pose2::new(radius_m * angle.sin(), radius_m * (1.0 - angle.cos()), angle)
            })
            .collect()
    }

    #[test]
    fn a_straight_track_gives_a_straight_strip_of_the_horizon_length() {
        let track: Vec<Pose2> = (0..40).map(|i| Pose2::new(10.0 + f64::from(i), 5.0, 0.0)).collect();
        let strip = IntentionStrip::from_track(&track, 25.0, 2.0, 0.25).unwrap();
        assert!(strip.reaches_horizon());
        assert_eq!(strip.left_edge().len(), 101);
        for (i, (l, r)) in strip.left_edge().iter().zip(strip.right_edge()).enumerate() {
            let x = 0.25 * i as f64;
            assert!((l - Point2::new(x, 1.0)).norm() < 1e-9 && (r - Point2::new(x, -1.0)).norm() < 1e-9, "{i}");
        }
        assert_eq!(strip.quads().count(), 100);
    }

    #[test]
    fn the_strip_is_expressed_in_the_current_vehicle_frame() {
        // Driving north from (3, 4): forward is map +y, left is map −x.
        let track: Vec<Pose2> =
            (0..30).map(|i| Pose2::new(3.0, 4.0 + f64::from(i), std::f64::consts::FRAC_PI_2)).collect();
        let strip = IntentionStrip::from_track(&track, 10.0, 1.8, 0.5).unwrap();
        let last = strip.left_edge().len() - 1;
        assert!((strip.left_edge()[last] - Point2::new(10.0, 0.9)).norm() < 1e-9);
    }

    #[test]
    fn a_left_turn_stays_on_the_circle_between_poses() {
        let radius_m = 12.0;
        let strip = IntentionStrip::from_track(&left_turn(radius_m, 1.5, 30), 25.0, 2.0, 0.25).unwrap();
        for (l, r) in strip.left_edge().iter().zip(strip.right_edge()) {
            let centre = Point2::new(0.0, radius_m);
            // Hermite between 1.5 m chords of a 12 m circle is within millimetres of it.
            assert!(((l - centre).norm() - (radius_m - 1.0)).abs() < 0.01, "{l}");
            assert!(((r - centre).norm() - (radius_m + 1.0)).abs() < 0.01, "{r}");
        }
        assert!(strip.left_edge().last().unwrap().y > 10.0, "25 m along a 12 m circle turns past 90°");
    }

    #[test]
    fn the_end_of_a_drive_gives_a_shorter_strip_and_a_standing_vehicle_none() {
        let track: Vec<Pose2> = (0..6).map(|i| Pose2::new(f64::from(i) * 2.0, 0.0, 0.0)).collect();
        let strip = IntentionStrip::from_track(&track, 25.0, 2.0, 0.25).unwrap();
        assert!(!strip.reaches_horizon());
        assert!((strip.length_m() - 10.0).abs() < 1e-9);
        assert!((strip.left_edge().last().unwrap().x - 10.0).abs() < 1e-9);

        let standing = vec![Pose2::new(1.0, 2.0, 0.3); 5];
        let strip = IntentionStrip::from_track(&standing, 25.0, 2.0, 0.25).unwrap();
        assert_eq!((strip.length_m(), strip.quads().count()), (0.0, 0));
        assert_eq!(IntentionStrip::from_track(&[], 25.0, 2.0, 0.25).unwrap().quads().count(), 0);
    }

    #[test]
    fn bad_parameters_are_refused_naming_them() {
        let track = [Pose2::default(), Pose2::new(1.0, 0.0, 0.0)];
        let err = IntentionStrip::from_track(&track, 25.0, 2.0, 0.0).unwrap_err();
        assert!(err.to_string().contains("sample_step_m"), "{err}");
        let err = IntentionStrip::from_track(&track, 25.0, -2.0, 0.25).unwrap_err();
        assert!(err.to_string().contains("vehicle_width_m"), "{err}");
    }
}
