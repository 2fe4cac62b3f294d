//! Branch-following at junctions: for a junction ahead and each available branch k, the network
//! sees k's route image; every branch b is scored by the share of b's *exclusive* label pixels
//! (its intention region minus the other branches') the prediction covers; the frame is correct
//! for k when k scores highest. Chance is the mean of 1 / branches. IoU alone cannot show route
//! conditioning (a model without the route still scores high IoU straight ahead).
//!
//! The junction frames and each branch's intention region come from
//! [`crate::label::branch`]: what a demonstration of the branch would label.

use image::GrayImage;

use crate::eval::intention::iou;
use crate::label::branch::{Junction, exclusive_cover};
use crate::map::JunctionShape;
use crate::route::fake::Branch;

pub mod trials;

pub use trials::{branch_trials, trial_panel};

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
    /// How much the prediction for the shown branch differs from those for the frame's other
    /// branches ([`responses`]); `None` for a lone prediction (the demonstration's).
    pub response: Option<f64>,
}

impl BranchTrial {
    /// Whether the shown branch scored highest (ties and missing scores count as wrong).
    pub fn followed(&self) -> bool {
        let Some(k) = self.branches.iter().position(|&b| b == self.shown) else { return false };
        let Some(mine) = self.scores[k] else { return false };
        self.scores.iter().enumerate().all(|(b, s)| b == k || s.is_none_or(|s| s < mine))
    }
}

/// How much each of one frame's masks (one per branch) differs from the frame's others: 1 −
/// its mean IoU with them (inside the metrics' border). 0 where the route shown changed
/// nothing; `None` for a lone mask.
pub fn responses(masks: &[&GrayImage]) -> Vec<Option<f64>> {
    let n = masks.len();
    (0..n)
        .map(|i| {
            (n > 1).then(|| {
                let sum: f64 = (0..n).filter(|&j| j != i).map(|j| iou(masks[i], masks[j])).sum();
                1.0 - sum / (n - 1) as f64
            })
        })
        .collect()
}

/// The mean response of `trials` that have one: how much the prediction changes with the
/// route shown.
pub fn mean_response(trials: &[BranchTrial]) -> Option<f64> {
    mean(trials.iter().filter_map(|t| t.response))
}

/// The mean response of the junction frames' own intention regions, one term per branch as in
/// [`mean_response`]: what a network that followed every route shown exactly would score.
pub fn regions_response<'a>(found: impl IntoIterator<Item = &'a Junction>) -> Option<f64> {
    mean(found.into_iter().flat_map(|j| responses(&j.regions.iter().collect::<Vec<_>>())).flatten())
}

fn mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

/// The line under a source's summary: its route response beside the regions' (`possible`).
pub fn response_line(trials: &[BranchTrial], possible: Option<f64>) -> String {
    let fmt = |r: Option<f64>| r.map_or("–".to_owned(), |r| format!("{r:.2}"));
    format!(
        "  route response {} (the branches' own regions: {}): 1 − mean IoU of the predictions for a frame's branches",
        fmt(mean_response(trials)),
        fmt(possible)
    )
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

/// The tally per junction shape (`shapes`: each map node's, [`crate::map::junction_shapes`]),
/// in [`JunctionShape::ALL`] order, shapes without a trial left out; a trial at a node
/// without a shape is counted nowhere.
pub fn by_shape(trials: &[BranchTrial], shapes: &[Option<JunctionShape>]) -> Vec<(JunctionShape, Tally)> {
    JunctionShape::ALL
        .iter()
        .map(|&shape| {
            let mut tally = Tally::default();
            trials
                .iter()
                .filter(|t| shapes.get(t.junction).copied().flatten() == Some(shape))
                .for_each(|t| tally.add(t));
            (shape, tally)
        })
        .filter(|(_, tally)| tally.trials > 0)
        .collect()
}

/// [`by_shape`] in words: `T 40/52, X 12/30, roundabout 3/18` (followed / trials).
pub fn shape_summary(tallies: &[(JunctionShape, Tally)]) -> String {
    let parts: Vec<String> = tallies.iter().map(|(s, t)| format!("{} {}/{}", s.name(), t.followed, t.trials)).collect();
    if parts.is_empty() { "none".to_owned() } else { parts.join(", ") }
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

/// The demonstrated labels scored as a prediction for the branch the drive took, one trial
/// per junction frame where that branch is known. Where labels and branch regions disagree,
/// a network that learned the labels exactly would not follow the branch by this measure
/// either.
pub fn demonstration_trials(found: &[Junction]) -> Vec<BranchTrial> {
    found
        .iter()
        .filter_map(|j| {
            Some(BranchTrial {
                frame: j.frame,
                junction: j.node,
                branches: j.routes.iter().map(|r| r.branch).collect(),
                shown: j.routes[j.taken?].branch,
                scores: exclusive_cover(j.demonstrated.as_ref()?, &j.regions),
                response: None,
            })
        })
        .collect()
}

/// Junction approaches named in [`breakdown`], the most missed first.
const WORST_APPROACHES: usize = 3;

/// The indented line under a summary: followed / trials by the branch shown.
pub fn shown_tally(trials: &[BranchTrial]) -> String {
    format!("  followed by branch shown: {}", shown_summary(trials))
}

/// Two indented lines under one drive's summary: [`shown_tally`], and the junction approaches
/// with the most misses (where to look in the trial panels).
pub fn breakdown(trials: &[BranchTrial]) -> String {
    let worst: Vec<String> = by_junction(trials)
        .iter()
        .filter(|j| j.tally.missed() > 0)
        .take(WORST_APPROACHES)
        .map(|j| {
            let (a, b) = j.frames;
            format!("frames {a}–{b} (node {}) {} of {} missed", j.junction, j.tally.missed(), j.tally.trials)
        })
        .collect();
    let worst = if worst.is_empty() { "none".to_owned() } else { worst.join(", ") };
    format!("{}\n  most missed junction approaches: {worst}", shown_tally(trials))
}

/// The header of [`csv_rows`].
pub const CSV_HEADER: &str = "weights,frame,branches,shown,scores,followed,junction,drive,response\n";

/// The trials as CSV rows under the name `source`, of the drive named `drive`.
pub fn csv_rows(source: &str, drive: &str, trials: &[BranchTrial]) -> String {
    let mut rows = String::new();
    for t in trials {
        let names: Vec<&str> = t.branches.iter().map(|b| b.name()).collect();
        let scores: Vec<String> = t.scores.iter().map(|s| s.map_or(String::new(), |s| format!("{s:.3}"))).collect();
        let response = t.response.map_or(String::new(), |r| format!("{r:.3}"));
        rows.push_str(&format!(
            "{source},{},{},{},{},{},{},{drive},{response}\n",
            t.frame,
            names.join(";"),
            t.shown.name(),
            scores.join(";"),
            t.followed(),
            t.junction
        ));
    }
    rows
}

/// The summary line of one source's trials (`what` names it), `frames` junction frames judged.
pub fn summary_line(what: &str, trials: &[BranchTrial], frames: usize) -> String {
    let (share, chance) = summary(trials);
    format!(
        "{what}: branch-following {:.1} % over {} trials at {frames} junction frames (chance {:.1} %)",
        100.0 * share,
        trials.len(),
        100.0 * chance
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{GrayImage, Luma};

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
            response: None,
        };
        assert!(trial(Branch::Right).followed());
        assert!(!trial(Branch::Left).followed());
        let (share, chance) = summary(&[trial(Branch::Right), trial(Branch::Left)]);
        assert_eq!((share, chance), (0.5, 0.5));
    }

    #[test]
    fn a_response_is_one_minus_the_mean_iou_with_the_frame_s_other_masks() {
        // 20 × 8: a and b alike, c apart from both (the 2 px border is left out).
        let cols = |range: std::ops::Range<u32>| GrayImage::from_fn(20, 8, |x, _| Luma([u8::from(range.contains(&x))]));
        let (a, b, c) = (cols(2..10), cols(2..10), cols(10..18));
        assert_eq!(responses(&[&a, &b, &c]), [Some(0.5), Some(0.5), Some(1.0)]);
        assert_eq!(responses(&[&a, &b]), [Some(0.0), Some(0.0)]);
        assert_eq!(responses(&[&a]), [None]);
        // Half overlap: columns 2..10 against 6..14 share 4 of 12.
        let d = cols(6..14);
        let r = responses(&[&a, &d]);
        assert!((r[0].unwrap() - 2.0 / 3.0).abs() < 1e-12, "{r:?}");
        let trial = |response| BranchTrial {
            frame: 0,
            junction: 0,
            branches: vec![Branch::Left, Branch::Right],
            shown: Branch::Left,
            scores: vec![Some(1.0), Some(0.0)],
            response,
        };
        assert_eq!(mean_response(&[trial(Some(0.2)), trial(None), trial(Some(0.6))]), Some(0.4));
        assert_eq!(mean_response(&[trial(None)]), None);
    }

    #[test]
    fn a_tie_or_a_branch_without_exclusive_pixels_is_not_followed() {
        let tie = BranchTrial {
            frame: 0,
            junction: 0,
            branches: vec![Branch::Left, Branch::Straight],
            shown: Branch::Left,
            scores: vec![Some(0.5), Some(0.5)],
            response: None,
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
            response: None,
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

        // Node 7 is a roundabout entry, node 9 a T; a trial at a node without a shape counts nowhere.
        let mut shapes = vec![None; 10];
        shapes[7] = Some(JunctionShape::Roundabout);
        shapes[9] = Some(JunctionShape::T);
        let mut with_stray = trials.to_vec();
        with_stray.push(trial(40, 3, Branch::Right, [0.1, 0.9]));
        with_stray.push(trial(41, 99, Branch::Right, [0.1, 0.9]));
        let by = by_shape(&with_stray, &shapes);
        assert_eq!(
            by,
            [
                (JunctionShape::T, Tally { followed: 0, trials: 2 }),
                (JunctionShape::Roundabout, Tally { followed: 3, trials: 4 })
            ]
        );
        assert_eq!(shape_summary(&by), "T 0/2, roundabout 3/4");
        assert_eq!(shape_summary(&[]), "none");
    }

    #[test]
    fn the_text_lines_name_the_share_the_misses_and_every_trial() {
        let trial = |frame, shown, scores: [f64; 2]| BranchTrial {
            frame,
            junction: 4,
            branches: vec![Branch::Left, Branch::Right],
            shown,
            scores: scores.map(Some).to_vec(),
            response: None,
        };
        let mut trials = [trial(3, Branch::Left, [0.9, 0.1]), trial(3, Branch::Right, [0.9, 0.2])];
        trials[1].response = Some(0.25);
        assert_eq!(
            response_line(&trials, Some(0.5)),
            "  route response 0.25 (the branches' own regions: 0.50): 1 − mean IoU of the predictions for a frame's branches"
        );
        assert!(response_line(&trials[..1], None).starts_with("  route response – (the branches' own regions: –)"));
        assert_eq!(
            summary_line("m", &trials, 1),
            "m: branch-following 50.0 % over 2 trials at 1 junction frames (chance 50.0 %)"
        );
        assert_eq!(
            breakdown(&trials),
            "  followed by branch shown: left 1/1, right 0/1\n  most missed junction approaches: frames 3–3 (node 4) 1 of 2 missed"
        );
        assert_eq!(breakdown(&trials[..1]).lines().last(), Some("  most missed junction approaches: none"));
        assert_eq!(
            csv_rows("w", "d", &trials),
            "w,3,left;right,left,0.900;0.100,true,4,d,\nw,3,left;right,right,0.900;0.200,false,4,d,0.250\n"
        );
        assert_eq!(CSV_HEADER.split(',').count(), csv_rows("w", "d", &trials[..1]).split(',').count());
    }
}
