//! Branch-following at junctions: for a junction ahead and each available branch k, the network
//! sees k's route image; every branch b is scored by the share of b's *exclusive* label pixels
//! (its intention region minus the other branches') the prediction covers; the frame is correct
//! for k when k scores highest. Chance is the mean of 1 / branches. IoU alone cannot show route
//! conditioning (a model without the route still scores high IoU straight ahead).

use image::GrayImage;
use nalgebra::Point2;

use crate::geometry::{Camera, Pose2};
use crate::label::{IntentionStrip, LabelError, intention_mask};
use crate::route::fake::{Branch, FakeRoute};

/// The intention region of a fake route seen from `pose`: the strip a vehicle of `width_m`
/// would sweep following the route's points for `horizon_m` (the labels' geometry).
pub fn branch_region(
    camera: &Camera,
    pose: &Pose2,
    route: &FakeRoute,
    horizon_m: f64,
    width_m: f64,
    step_m: f64,
) -> Result<GrayImage, LabelError> {
    let mut track = vec![*pose];
    let points: Vec<Point2<f64>> =
        route.points_m.iter().copied().filter(|p| (p - pose.position()).norm() > 0.5).collect();
    for (i, p) in points.iter().enumerate() {
        let from = if i == 0 { pose.position() } else { points[i - 1] };
        let d = p - from;
        track.push(Pose2::new(p.x, p.y, d.y.atan2(d.x)));
    }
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
