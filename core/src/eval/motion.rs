//! Motion metrics (docs/design.md#7-evaluation): the share of frames whose chosen command lies within Δg
//! grid steps of the demonstrated one, at each control resolution N, overall and per frame
//! class; and the local error rate along the route (the paper's error-density map).

use nalgebra::Point2;

use crate::dataset::FrameClass;
use crate::motion::{CurveSet, MotionError, Resolution, ScoreMap};

/// The resolutions the paper reports: N = 3, 5, …, 23.
pub const RESOLUTIONS: [usize; 11] = [3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23];

/// The tolerances, in grid steps.
pub const TOLERANCES: [usize; 3] = [0, 1, 2];

/// One judged frame: its class and, for each resolution of [`RESOLUTIONS`], the chosen and the
/// demonstrated candidate index.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionTrial {
    /// Which of the evaluated drives (its index in the evaluation's list).
    pub drive: usize,
    /// The frame of that drive.
    pub frame: usize,
    /// Straight or turning.
    pub class: FrameClass,
    /// The chosen index per resolution.
    pub chosen: Vec<usize>,
    /// The demonstrated index per resolution.
    pub demonstrated: Vec<usize>,
}

impl MotionTrial {
    /// DeepGoal's trial at `frame` of drive `drive`: the best candidate of each curve set on
    /// `map` against the demonstrated curvature. `curves` are in [`RESOLUTIONS`] order.
    pub fn from_score_map(
        drive: usize,
        frame: usize,
        class: FrameClass,
        map: &ScoreMap,
        curves: &[CurveSet],
        human_curvature_per_m: f64,
    ) -> Result<Self, MotionError> {
        let mut chosen = Vec::with_capacity(curves.len());
        let mut demonstrated = Vec::with_capacity(curves.len());
        for set in curves {
            chosen.push(set.command(&set.scores(map)?).index);
            demonstrated.push(nearest(set.resolution(), human_curvature_per_m));
        }
        Ok(Self { drive, frame, class, chosen, demonstrated })
    }

    /// A trial of a method that outputs a curvature (the end-to-end baseline): its curvature
    /// mapped to the same sections as the demonstrated one.
    pub fn from_curvature(
        drive: usize,
        frame: usize,
        class: FrameClass,
        resolutions: &[Resolution],
        curvature_per_m: f64,
        human_curvature_per_m: f64,
    ) -> Self {
        Self {
            drive,
            frame,
            class,
            chosen: resolutions.iter().map(|r| nearest(r, curvature_per_m)).collect(),
            demonstrated: resolutions.iter().map(|r| nearest(r, human_curvature_per_m)).collect(),
        }
    }

    /// Whether the choice at resolution slot `k` is within `dg` steps.
    pub fn hit(&self, k: usize, dg: usize) -> bool {
        self.chosen[k].abs_diff(self.demonstrated[k]) <= dg
    }
}

/// The section of `resolution` a curvature falls in; curvatures beyond the range go to the
/// outermost section, a non-finite one to the middle (straight).
fn nearest(resolution: &Resolution, curvature_per_m: f64) -> usize {
    resolution.nearest_index(curvature_per_m).unwrap_or(resolution.n() / 2)
}

/// Accuracy (share in [0, 1]) at resolution slot `k` and tolerance `dg` over the trials of
/// `class` (all when `None`); `None` when there are no such trials.
pub fn accuracy(trials: &[MotionTrial], class: Option<FrameClass>, k: usize, dg: usize) -> Option<f64> {
    let judged: Vec<&MotionTrial> = trials.iter().filter(|t| class.is_none_or(|c| t.class == c)).collect();
    if judged.is_empty() {
        return None;
    }
    Some(judged.iter().filter(|t| t.hit(k, dg)).count() as f64 / judged.len() as f64)
}

/// For each position along a path, the share of errors among the positions within `radius_m`
/// of it (the paper's error-rate density along the test route).
pub fn local_error_rate(positions: &[Point2<f64>], errors: &[bool], radius_m: f64) -> Vec<f64> {
    positions
        .iter()
        .map(|p| {
            let near: Vec<bool> =
                positions.iter().zip(errors).filter(|(q, _)| (*q - p).norm() <= radius_m).map(|(_, e)| *e).collect();
            near.iter().filter(|e| **e).count() as f64 / near.len().max(1) as f64
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial(class: FrameClass, chosen: usize, demonstrated: usize) -> MotionTrial {
        MotionTrial { drive: 0, frame: 0, class, chosen: vec![chosen], demonstrated: vec![demonstrated] }
    }

    #[test]
    fn accuracy_counts_hits_within_the_tolerance_per_class() {
        let trials = [
            trial(FrameClass::Straight, 3, 3),
            trial(FrameClass::Straight, 3, 4),
            trial(FrameClass::Turning, 0, 2),
            trial(FrameClass::Turning, 6, 3),
        ];
        assert_eq!(accuracy(&trials, None, 0, 0), Some(0.25));
        assert_eq!(accuracy(&trials, None, 0, 1), Some(0.5));
        assert_eq!(accuracy(&trials, None, 0, 2), Some(0.75));
        assert_eq!(accuracy(&trials, Some(FrameClass::Straight), 0, 1), Some(1.0));
        assert_eq!(accuracy(&trials, Some(FrameClass::Turning), 0, 2), Some(0.5));
        assert_eq!(accuracy(&[], None, 0, 0), None);
    }

    #[test]
    fn curvatures_map_to_the_sections_of_each_resolution() {
        let resolutions: Vec<Resolution> = [3, 7].iter().map(|&n| Resolution::new(n, -0.2, 0.2).unwrap()).collect();
        let t = MotionTrial::from_curvature(0, 5, FrameClass::Turning, &resolutions, 0.0, 0.2);
        assert_eq!(t.chosen, vec![1, 3], "straight is the middle section");
        assert_eq!(t.demonstrated, vec![2, 6], "the sharpest left is the last");
        // Beyond the range: the outermost section, not nothing.
        let t = MotionTrial::from_curvature(0, 5, FrameClass::Turning, &resolutions, -0.9, 0.07);
        assert_eq!(t.chosen, vec![0, 0]);
        assert_eq!(t.demonstrated, vec![1, 4], "0.07 1/m: 0.675 and 4.05 sections from the right");
    }

    #[test]
    fn the_local_error_rate_is_the_share_of_errors_nearby() {
        let positions: Vec<Point2<f64>> = (0..10).map(|k| Point2::new(f64::from(k), 0.0)).collect();
        let errors = [true, true, true, false, false, false, false, false, false, false];
        let rate = local_error_rate(&positions, &errors, 1.0);
        assert_eq!(rate[0], 1.0, "positions 0 and 1");
        assert!((rate[3] - 1.0 / 3.0).abs() < 1e-12, "positions 2, 3, 4");
        assert_eq!(rate[8], 0.0);
    }
}
