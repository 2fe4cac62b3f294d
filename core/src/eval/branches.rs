//! Branch-following at junctions: for a junction ahead and each available branch k, the network
//! sees k's route image; every branch b is scored by the share of b's *exclusive* label pixels
//! (its intention region minus the other branches') the prediction covers; the frame is correct
//! for k when k scores highest. Chance is the mean of 1 / branches. IoU alone cannot show route
//! conditioning (a model without the route still scores high IoU straight ahead).
//!
//! A branch's intention region is what a demonstration of it would label: the track the
//! simulator's driver ([`crate::sim::driver::replay`]) drives along the branch's lane path from
//! the vehicle's recorded state, swept to the vehicle's width. Any other turn model (a pursuit
//! with another lookahead, the lane at the vehicle's current offset) disagrees with the
//! demonstrations at some junctions, so even the drive's own labels would not follow the
//! branch it took there.

use image::GrayImage;

use crate::geometry::{Camera, Pose2};
use crate::label::{IntentionStrip, LabelError, intention_mask};
use crate::route::fake::Branch;
use crate::sim::driver::{DriverState, LanePath, wrap_angle};

/// The driver's state at frame `t` of a recorded track (poses with their times, seconds):
/// speed and steered curvature over the step before it (at the first frame, the step after
/// it), joining `path` at its nearest sample.
pub fn recorded_state(poses: &[Pose2], times_s: &[f64], t: usize, path: &LanePath) -> DriverState {
    let pose = poses[t];
    let (a, b) = if t > 0 { (t - 1, t) } else { (t, (t + 1).min(poses.len() - 1)) };
    let moved = (poses[b].position() - poses[a].position()).norm();
    let dt = times_s[b] - times_s[a];
    let speed_mps = if dt > 0.0 { moved / dt } else { 0.0 };
    // Below a few centimetres the yaw change says nothing about the steering.
    let steer_per_m = if moved > 0.05 { wrap_angle(poses[b].yaw_rad - poses[a].yaw_rad) / moved } else { 0.0 };
    DriverState { pose, speed_mps, steer_per_m, progress: path.nearest(pose.position()) }
}

/// The intention region of a driven `track` (the vehicle's pose first): the strip a vehicle of
/// `width_m` sweeps along it for `horizon_m` (the labels' geometry).
pub fn branch_region(
    camera: &Camera,
    track: &[Pose2],
    horizon_m: f64,
    width_m: f64,
    step_m: f64,
) -> Result<GrayImage, LabelError> {
    let strip = IntentionStrip::from_track(track, horizon_m, width_m, step_m)?;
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
    /// Map node of the junction.
    pub junction: usize,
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

/// Followed and total trials over a group of trials.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Tally {
    /// Trials whose shown branch scored highest.
    pub followed: usize,
    /// Trials.
    pub trials: usize,
}

impl Tally {
    fn add(&mut self, trial: &BranchTrial) {
        self.followed += usize::from(trial.followed());
        self.trials += 1;
    }

    /// Trials not followed.
    pub fn missed(&self) -> usize {
        self.trials - self.followed
    }
}

/// The tally per shown branch, in [`Branch::ALL`] order, branches never shown left out.
pub fn by_shown(trials: &[BranchTrial]) -> Vec<(Branch, Tally)> {
    Branch::ALL
        .iter()
        .map(|&b| {
            let mut tally = Tally::default();
            trials.iter().filter(|t| t.shown == b).for_each(|t| tally.add(t));
            (b, tally)
        })
        .filter(|(_, tally)| tally.trials > 0)
        .collect()
}

/// [`by_shown`] in words: `left 47/60, straight 96/120, right 61/68` (followed / trials).
pub fn shown_summary(trials: &[BranchTrial]) -> String {
    let parts: Vec<String> =
        by_shown(trials).iter().map(|(b, t)| format!("{} {}/{}", b.name(), t.followed, t.trials)).collect();
    parts.join(", ")
}

/// One junction's trials: where along the drive it was judged and how it went.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JunctionTally {
    /// Map node of the junction.
    pub junction: usize,
    /// First and last frame judged at it.
    pub frames: (usize, usize),
    /// Its trials.
    pub tally: Tally,
}

/// The tally per junction approach: consecutive trials at the same node (a drive that comes
/// back to a junction later is a new approach), the most missed first, then by frame.
pub fn by_junction(trials: &[BranchTrial]) -> Vec<JunctionTally> {
    let mut sorted: Vec<&BranchTrial> = trials.iter().collect();
    sorted.sort_by_key(|t| t.frame);
    let mut out: Vec<JunctionTally> = Vec::new();
    for t in sorted {
        match out.last_mut() {
            Some(last) if last.junction == t.junction => {
                last.frames.1 = t.frame;
                last.tally.add(t);
            }
            _ => {
                let mut tally = Tally::default();
                tally.add(t);
                out.push(JunctionTally { junction: t.junction, frames: (t.frame, t.frame), tally });
            }
        }
    }
    out.sort_by_key(|j| (std::cmp::Reverse(j.tally.missed()), j.frames.0));
    out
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
            junction: 0,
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
    fn a_replay_from_a_recorded_state_follows_the_recorded_drive() {
        use crate::map::layout::{GridSpec, grid_layout};
        use crate::sim::driver::{DriverConfig, GpsConfig, drive_route, lane_path, replay};
        use crate::sim::world::{World, WorldConfig};
        let map = grid_layout(&GridSpec::default());
        let quiet = WorldConfig {
            moving_cars_per_km: 0.0,
            pedestrians_per_km: 0.0,
            cyclists_per_km: 0.0,
            parked_cars_per_km: 0.0,
            ..WorldConfig::default()
        };
        let world = World::build(&map, &quiet, 1);
        let (min, max) = map.bounds();
        let route = map.route(min, max).unwrap();
        let steady = DriverConfig { wander_sigma_m: 0.0, speed_variation: 0.0, ..DriverConfig::default() };
        let drive = drive_route(&world, &map, &route, &steady, &GpsConfig::default(), 0.1, None, 4);
        let path = LanePath::new(lane_path(&map, &route));
        // Every 20th frame, mid-turn ones included: 30 m replayed from what the poses say.
        let mut worst = 0.0f64;
        for t in (1..drive.poses.len().saturating_sub(400)).step_by(20) {
            let start = recorded_state(&drive.poses, &drive.times_s, t, &path);
            assert!((start.speed_mps - drive.speeds_mps[t]).abs() < 0.2, "frame {t}: {start:?}");
            let track = replay(&path, start, &steady, 0.1, 30.0);
            for (k, p) in track.iter().enumerate() {
                worst = worst.max((p.position() - drive.poses[t + k].position()).norm());
            }
        }
        assert!(worst < 0.3, "a replay strays {worst} m from the drive");
        // A state that is not the driver's (standing, steering hard left) drives elsewhere.
        let t = 200;
        let wrong =
            DriverState { speed_mps: 0.0, steer_per_m: 0.2, ..recorded_state(&drive.poses, &drive.times_s, t, &path) };
        let track = replay(&path, wrong, &steady, 0.1, 30.0);
        let off =
            track.iter().zip(&drive.poses[t..]).map(|(p, q)| (p.position() - q.position()).norm()).fold(0.0, f64::max);
        assert!(off > 1.0, "a wrong state replays the drive too ({off} m)");
    }

    #[test]
    fn a_tie_or_a_branch_without_exclusive_pixels_is_not_followed() {
        let tie = BranchTrial {
            frame: 0,
            junction: 0,
            branches: vec![Branch::Left, Branch::Straight],
            shown: Branch::Left,
            scores: vec![Some(0.5), Some(0.5)],
        };
        assert!(!tie.followed());
        let empty = BranchTrial { scores: vec![None, Some(0.1)], ..tie };
        assert!(!empty.followed());
    }

    #[test]
    fn tallies_group_by_shown_branch_and_by_junction_approach() {
        let trial = |frame, junction, shown, scores: [f64; 2]| BranchTrial {
            frame,
            junction,
            branches: vec![Branch::Straight, Branch::Right],
            shown,
            scores: scores.map(Some).to_vec(),
        };
        // Node 7 at frames 10–15 (one miss), node 9 at 20 (two misses), node 7 again at 30.
        let trials = [
            trial(15, 7, Branch::Right, [0.1, 0.9]),
            trial(10, 7, Branch::Straight, [0.2, 0.8]),
            trial(10, 7, Branch::Right, [0.1, 0.9]),
            trial(20, 9, Branch::Straight, [0.0, 0.5]),
            trial(20, 9, Branch::Right, [0.6, 0.5]),
            trial(30, 7, Branch::Straight, [0.9, 0.1]),
        ];
        assert_eq!(shown_summary(&trials), "straight 1/3, right 2/3");
        let shown = by_shown(&trials);
        assert_eq!(
            shown,
            [(Branch::Straight, Tally { followed: 1, trials: 3 }), (Branch::Right, Tally { followed: 2, trials: 3 })]
        );
        let junctions = by_junction(&trials);
        let got: Vec<_> = junctions.iter().map(|j| (j.junction, j.frames, j.tally.missed(), j.tally.trials)).collect();
        assert_eq!(got, [(9, (20, 20), 2, 2), (7, (10, 15), 1, 3), (7, (30, 30), 0, 1)]);
    }
}
