//! Branch-following at junctions: for a junction ahead and each available branch k, the network
//! sees k's route image; every branch b is scored by the share of b's *exclusive* label pixels
//! (its intention region minus the other branches') the prediction covers; the frame is correct
//! for k when k scores highest. Chance is the mean of 1 / branches. IoU alone cannot show route
//! conditioning (a model without the route still scores high IoU straight ahead).

use image::GrayImage;
use nalgebra::{Point2, Vector2};

use crate::geometry::{Camera, Pose2};
use crate::label::{IntentionStrip, LabelError, intention_mask};
use crate::route::fake::Branch;

/// Signed distance of `pose` to the right of the line through `a` towards `b`, metres.
pub fn right_of(pose: &Pose2, a: Point2<f64>, b: Point2<f64>) -> f64 {
    let along = (b - a).normalize();
    let here = pose.position() - a;
    -(along.x * here.y - along.y * here.x)
}

/// A centre line moved `right_m` to its right all along (a lane on the right stays on the right
/// after a turn): fake routes follow road centre lines, the demonstrations labels come from
/// drive in a lane.
pub fn lane_path(centre_line: &[Point2<f64>], right_m: f64) -> Vec<Point2<f64>> {
    let last = centre_line.len().saturating_sub(1);
    (0..centre_line.len())
        .map(|i| {
            let d = centre_line[(i + 1).min(last)] - centre_line[i.saturating_sub(1)];
            let n = d.norm();
            if n < 1e-9 { centre_line[i] } else { centre_line[i] + Vector2::new(d.y, -d.x) / n * right_m }
        })
        .collect()
}

/// Pure-pursuit lookahead of the demonstrations' driver at turning speed (~4 m/s), metres.
pub const PURSUIT_LOOKAHEAD_M: f64 = 5.0;
/// The tightest curvature the driver steers, 1/m.
pub const PURSUIT_MAX_CURVATURE_PER_M: f64 = 0.2;

/// Drives a kinematic vehicle from `pose` along `path_m` by pure pursuit (lookahead, curvature
/// limit as the simulator's driver) for `length_m`, one pose every `step_m`: a branch's path as
/// a human would drive it, cutting corners the way the demonstrations do.
pub fn pursue(pose: &Pose2, path_m: &[Point2<f64>], length_m: f64, step_m: f64) -> Vec<Pose2> {
    let mut track = vec![*pose];
    let mut here = *pose;
    let mut progress = 0;
    let steps = (length_m / step_m).ceil() as usize;
    for _ in 0..steps {
        // Nearest path point at or after the last, then the first one a lookahead away.
        while progress + 1 < path_m.len()
            && (path_m[progress + 1] - here.position()).norm() <= (path_m[progress] - here.position()).norm()
        {
            progress += 1;
        }
        let Some(target) = path_m[progress..].iter().find(|p| (*p - here.position()).norm() >= PURSUIT_LOOKAHEAD_M)
        else {
            break;
        };
        let d = target - here.position();
        let (c, s) = (here.yaw_rad.cos(), here.yaw_rad.sin());
        let (x, y) = (d.x * c + d.y * s, -d.x * s + d.y * c);
        let curvature = (2.0 * y / (x * x + y * y)).clamp(-PURSUIT_MAX_CURVATURE_PER_M, PURSUIT_MAX_CURVATURE_PER_M);
        let yaw_mid = here.yaw_rad + 0.5 * curvature * step_m;
        here = Pose2::new(
            here.x_m + step_m * yaw_mid.cos(),
            here.y_m + step_m * yaw_mid.sin(),
            here.yaw_rad + curvature * step_m,
        );
        track.push(here);
    }
    track
}

/// The intention region of a path seen from `pose`: the strip a vehicle of `width_m` sweeps
/// driving it by [`pursue`] for `horizon_m` (the labels' geometry).
pub fn branch_region(
    camera: &Camera,
    pose: &Pose2,
    path_m: &[Point2<f64>],
    horizon_m: f64,
    width_m: f64,
    step_m: f64,
) -> Result<GrayImage, LabelError> {
    let track = pursue(pose, path_m, horizon_m + PURSUIT_LOOKAHEAD_M, step_m);
    // The strip is drawn relative to the first pose, the vehicle's.
    let strip = IntentionStrip::from_track(&track, horizon_m, width_m, step_m)?;
    Ok(intention_mask(camera, &strip))
}

/// Share of each region's exclusive pixels (in no other region) that `prediction` covers;
/// `None` for a region with no exclusive pixel. Masks are 0 / non-zero, all the same size.
pub fn exclusive_cover(prediction: &GrayImage, regions: &[GrayImage]) -> Vec<Option<f64>> {
    (0..regions.len())
        .map(|b| {
            let (mut exclusive, mut covered) = (0usize, 0usize);
            for (i, p) in prediction.as_raw().iter().enumerate() {
                let mine = regions[b].as_raw()[i] != 0;
                let others = regions.iter().enumerate().any(|(o, r)| o != b && r.as_raw()[i] != 0);
                if mine && !others {
                    exclusive += 1;
                    covered += usize::from(*p != 0);
                }
            }
            (exclusive > 0).then(|| covered as f64 / exclusive as f64)
        })
        .collect()
}

/// The outcome of showing the network one branch's route.
#[derive(Debug, Clone, PartialEq)]
pub struct BranchTrial {
    /// Frame of the drive.
    pub frame: usize,
    /// Branches on offer at this junction (on the road).
    pub branches: Vec<Branch>,
    /// The branch whose route the network saw.
    pub shown: Branch,
    /// Each branch's exclusive cover, in `branches` order.
    pub scores: Vec<Option<f64>>,
}

impl BranchTrial {
    /// Whether the shown branch scored highest (ties and missing scores count as wrong).
    pub fn followed(&self) -> bool {
        let Some(k) = self.branches.iter().position(|&b| b == self.shown) else { return false };
        let Some(mine) = self.scores[k] else { return false };
        self.scores.iter().enumerate().all(|(b, s)| b == k || s.is_none_or(|s| s < mine))
    }
}

/// Branch-following share and chance over trials: (followed share, mean of 1 / branches).
pub fn summary(trials: &[BranchTrial]) -> (f64, f64) {
    if trials.is_empty() {
        return (0.0, 0.0);
    }
    let n = trials.len() as f64;
    let followed = trials.iter().filter(|t| t.followed()).count() as f64 / n;
    let chance = trials.iter().map(|t| 1.0 / t.branches.len() as f64).sum::<f64>() / n;
    (followed, chance)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    fn mask(w: u32, cols: std::ops::Range<u32>) -> GrayImage {
        GrayImage::from_fn(w, 2, |x, _| Luma([if cols.contains(&x) { 255 } else { 0 }]))
    }

    #[test]
    fn only_exclusive_pixels_count_and_the_highest_cover_wins() {
        // Left covers columns 0..6, right 4..10: columns 4, 5 are shared and do not count.
        let regions = [mask(10, 0..6), mask(10, 4..10)];
        let prediction = mask(10, 3..10);
        let scores = exclusive_cover(&prediction, &regions);
        assert_eq!(scores, [Some(0.25), Some(1.0)]);
        let trial = |shown| BranchTrial {
            frame: 0,
            branches: vec![Branch::Left, Branch::Right],
            shown,
            scores: scores.clone(),
        };
        assert!(trial(Branch::Right).followed());
        assert!(!trial(Branch::Left).followed());
        let (share, chance) = summary(&[trial(Branch::Right), trial(Branch::Left)]);
        assert_eq!((share, chance), (0.5, 0.5));
    }

    #[test]
    fn the_lane_path_keeps_the_vehicles_offset_right_of_the_centre_line_through_a_turn() {
        // Centre line east along y = 0, then north at x = 10; the vehicle 2 m right of it (y = −2).
        let mut line: Vec<Point2<f64>> = (0..=10).map(|x| Point2::new(f64::from(x), 0.0)).collect();
        line.extend((1..=10).map(|y| Point2::new(10.0, f64::from(y))));
        let pose = Pose2::new(0.0, -2.0, 0.0);
        let right_m = right_of(&pose, line[0], line[1]);
        assert!((right_m - 2.0).abs() < 1e-9);
        let lane = lane_path(&line, right_m);
        assert!((lane[0] - Point2::new(0.0, -2.0)).norm() < 1e-9, "{:?}", lane[0]);
        let last = lane.last().unwrap();
        assert!((last - Point2::new(12.0, 10.0)).norm() < 1e-9, "right of a road heading north is east: {last:?}");
    }

    #[test]
    fn pursuit_follows_a_straight_path_and_cuts_a_right_angle_inside_it() {
        let mut line: Vec<Point2<f64>> = (0..=20).map(|x| Point2::new(f64::from(x), 0.0)).collect();
        let straight = pursue(&Pose2::new(0.0, 0.0, 0.0), &line, 10.0, 0.25);
        assert!(straight.iter().all(|p| p.y_m.abs() < 1e-9) && (straight.last().unwrap().x_m - 10.0).abs() < 1e-6);
        line.extend((1..=20).map(|y| Point2::new(20.0, f64::from(y))));
        let turn = pursue(&Pose2::new(0.0, 0.0, 0.0), &line, 40.0, 0.25);
        let end = turn.last().unwrap();
        assert!((end.yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 0.1, "ends heading north: {end:?}");
        assert!(turn.iter().all(|p| p.x_m < 21.0), "settles back onto the new road");
        assert!(turn.iter().any(|p| p.x_m < 19.0 && p.y_m > 1.0), "cuts the corner");
    }

    #[test]
    fn a_tie_or_a_branch_without_exclusive_pixels_is_not_followed() {
        let tie = BranchTrial {
            frame: 0,
            branches: vec![Branch::Left, Branch::Straight],
            shown: Branch::Left,
            scores: vec![Some(0.5), Some(0.5)],
        };
        assert!(!tie.followed());
        let empty = BranchTrial { scores: vec![None, Some(0.1)], ..tie };
        assert!(!empty.followed());
    }
}
