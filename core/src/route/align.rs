//! DTW alignment of a drive to its global route (paper §Data preparation, "Global route
//! alignment"): the vehicle poses T_r are warped onto the route discretized every metre, R_d,
//! by the recurrence γ(i, j) = w(i, j) + min{γ(i−1, j−1), γ(i−1, j), γ(i, j−1)} with w the
//! Euclidean distance, and DTW(T_r, R_d) = (1/K)·sqrt(Σ w_k) over the K cells of the path.
//!
//! Only a band of the n × m matrix is kept: one byte per band cell records which neighbour
//! each cell came from, and two rows of costs roll down it, so memory is O(band), not O(n·m).

use crate::drive::Drive;
use crate::map::{GeoOrigin, MapError, discretize};
use nalgebra::Point2;
use std::fmt;
use std::str::FromStr;
use thiserror::Error;

/// Which cells of the cost matrix the warping path may visit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Window {
    /// Every cell: the paper's DTW, n·m bytes of directions.
    Full,
    /// A Sakoe–Chiba band of half-width W route points around the diagonal scaled to unequal
    /// lengths, j ≈ i·(m−1)/(n−1) ± W, widened where needed so a path always exists.
    ///
    /// It gives the full DTW's result whenever an optimal full path lies inside the band;
    /// always when W ≥ max(n, m). Stores about n·(2W+1) cells.
    Band(usize),
}

/// A warping path with its costs.
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// The matched (pose index, route index) pairs, from (0, 0) on, each step one of (1, 0),
    /// (0, 1), (1, 1).
    pub path: Vec<(usize, usize)>,
    /// The local cost w_k of each path cell: the Euclidean pose–route distance, metres.
    pub step_m: Vec<f64>,
    /// The normalised DTW distance (1/K)·sqrt(Σ w_k), K = `path.len()`.
    pub distance: f64,
    /// Matrix cells the band held (one direction byte each).
    pub cells: usize,
}

/// Why an alignment could not be computed.
#[derive(Debug, Error)]
pub enum AlignError {
    /// One side has no points.
    #[error("{input}: no points to align")]
    Empty {
        /// Which input.
        input: &'static str,
    },
    /// A point holds NaN or infinity.
    #[error("{input}: point {index} is not finite ({x}, {y})")]
    NotFinite {
        /// Which input.
        input: &'static str,
        /// The point's index in that input.
        index: usize,
        /// Its x, metres.
        x: f64,
        /// Its y, metres.
        y: f64,
    },
    /// The coordinates are so large that the accumulated cost overflowed.
    #[error("the accumulated DTW cost overflowed (coordinates too large)")]
    Overflow,
    /// The drive's route could not be discretized.
    #[error("route: {0}")]
    Route(MapError),
    /// The aligned route stays far from the track: it is not this drive's route (another
    /// area, another map frame), and any alignment would be garbage.
    #[error(
        "the route is {mean_m:.0} m from the {input} on average after alignment (more than {limit_m:.0} m): is it this drive's route, in the same map frame?"
    )]
    TooFar {
        /// Which track was aligned.
        input: &'static str,
        /// Mean distance from each track point to its route point, metres.
        mean_m: f64,
        /// The limit.
        limit_m: f64,
    },
}

/// The farthest a drive's track may lie from its aligned route on average, metres: GPS noise,
/// lane offsets and corner cutting stay within a few metres; more means the wrong route.
pub const MAX_MEAN_ROUTE_DISTANCE_M: f64 = 25.0;

/// Which track of a drive is aligned to its route.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The vehicle poses (map frame).
    Poses,
    /// The GPS fixes, converted to the map frame through the drive's map origin.
    Gps,
}

impl fmt::Display for Source {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Source::Poses => "poses",
            Source::Gps => "gps",
        })
    }
}

impl FromStr for Source {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "poses" => Ok(Source::Poses),
            "gps" => Ok(Source::Gps),
            _ => Err(format!("unknown source {s:?}; expected poses or gps")),
        }
    }
}

/// A drive aligned to its discretized route.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveAlignment {
    /// The route discretized at the requested spacing, map frame, metres.
    pub route_m: Vec<Point2<f64>>,
    /// Arc length of each point of `route_m` from the route's start, metres.
    pub route_s_m: Vec<f64>,
    /// For each frame, the index into `route_m` it is matched to.
    pub frame_route_index: Vec<usize>,
    /// For each frame, the arc length of its route point, metres.
    pub frame_s_m: Vec<f64>,
    /// The warping path of the aligned track (poses or GPS fixes) against `route_m`.
    pub alignment: Alignment,
}

impl DriveAlignment {
    /// The normalised DTW distance of the alignment.
    pub fn distance(&self) -> f64 {
        self.alignment.distance
    }
}

/// Direction codes of the backtracking matrix: where a cell's minimum came from.
const FROM_DIAGONAL: u8 = 0;
const FROM_ABOVE: u8 = 1;
const FROM_LEFT: u8 = 2;

/// The band's column range per row and where each row starts in the direction bytes.
struct Band {
    lo: Vec<usize>,
    hi: Vec<usize>,
    start: Vec<usize>,
    cells: usize,
}

impl Band {
    fn new(n: usize, m: usize, window: Window) -> Band {
        let half_width = match window {
            Window::Full => m,
            Window::Band(w) => w,
        };
        let centre = |i: usize| -> usize {
            if n == 1 {
                return 0;
            }
            // Rounded i·(m−1)/(n−1); u128 so huge inputs cannot overflow.
            ((i as u128 * (m as u128 - 1) + (n as u128 - 1) / 2) / (n as u128 - 1)) as usize
        };
        let mut lo: Vec<usize> = (0..n).map(|i| centre(i).saturating_sub(half_width)).collect();
        let mut hi: Vec<usize> = (0..n).map(|i| centre(i).saturating_add(half_width).min(m - 1)).collect();
        lo[0] = 0;
        hi[n - 1] = m - 1;
        // A row must reach the next row's first column by a diagonal step, or the band falls
        // apart where the route is much longer than the track (slope > 2W+1).
        for i in 0..n - 1 {
            hi[i] = hi[i].max(lo[i + 1].saturating_sub(1));
        }
        let mut start = Vec::with_capacity(n);
        let mut cells = 0;
        for (l, h) in lo.iter().zip(&hi) {
            start.push(cells);
            cells += h - l + 1;
        }
        Band { lo, hi, start, cells }
    }
}

/// Fills the band of γ row by row with local cost `cost` and returns the last row's γ over its
/// band. With `TRACE` it records each cell's direction in `dirs` (`band.cells` bytes).
fn accumulate<const TRACE: bool>(
    a: &[Point2<f64>],
    b: &[Point2<f64>],
    band: &Band,
    cost: impl Fn(&Point2<f64>, &Point2<f64>) -> f64,
    dirs: &mut [u8],
) -> Vec<f64> {
    let m = b.len();
    // Column j lives at index j + 1; index 0 is column −1, so γ(−1, −1) = 0 starts every path
    // at (0, 0), and cells outside the band read as ∞. A row only ever reads the previous
    // row from its own first column − 1 on, and bands never move left, so stale values left
    // of that are harmless.
    let mut above_row = vec![f64::INFINITY; m + 1];
    let mut row = vec![f64::INFINITY; m + 1];
    above_row[0] = 0.0;
    for (i, p) in a.iter().enumerate() {
        let (lo, width) = (band.lo[i], band.hi[i] - band.lo[i] + 1);
        row[lo] = f64::INFINITY;
        let above = &above_row[lo..lo + width + 1];
        let out = &mut row[lo + 1..lo + 1 + width];
        let route = &b[lo..lo + width];
        let row_dirs: &mut [u8] = if TRACE { &mut dirs[band.start[i]..band.start[i] + width] } else { &mut [] };
        let mut left = f64::INFINITY;
        for k in 0..width {
            let (mut best, mut dir) = (above[k], FROM_DIAGONAL);
            if above[k + 1] < best {
                (best, dir) = (above[k + 1], FROM_ABOVE);
            }
            if left < best {
                (best, dir) = (left, FROM_LEFT);
            }
            left = cost(p, &route[k]) + best;
            out[k] = left;
            if TRACE {
                row_dirs[k] = dir;
            }
        }
        std::mem::swap(&mut above_row, &mut row);
    }
    let last = a.len() - 1;
    above_row[band.lo[last] + 1..band.hi[last] + 2].to_vec()
}

/// Refuses an empty input or one with a NaN or infinite coordinate.
fn check(points: &[Point2<f64>], input: &'static str) -> Result<(), AlignError> {
    if points.is_empty() {
        return Err(AlignError::Empty { input });
    }
    match points.iter().position(|p| !(p.x.is_finite() && p.y.is_finite())) {
        Some(index) => Err(AlignError::NotFinite { input, index, x: points[index].x, y: points[index].y }),
        None => Ok(()),
    }
}

fn euclidean_m(p: &Point2<f64>, q: &Point2<f64>) -> f64 {
    (p - q).norm()
}

/// The Euclidean DTW path from (0, 0) to (n−1, `last_route_index`), or to whichever last-row
/// cell is cheapest when `open_end`.
fn align(
    poses: &[Point2<f64>],
    route: &[Point2<f64>],
    window: Window,
    open_end: bool,
) -> Result<Alignment, AlignError> {
    check(poses, "poses")?;
    check(route, "route")?;
    let (n, m) = (poses.len(), route.len());
    let band = Band::new(n, m, window);
    let mut dirs = vec![FROM_DIAGONAL; band.cells];
    let last_row = accumulate::<true>(poses, route, &band, euclidean_m, &mut dirs);
    let end = if open_end {
        // The first minimum: a drive that stopped is matched to where it stopped.
        let (k, _) = last_row
            .iter()
            .enumerate()
            .fold((last_row.len() - 1, f64::INFINITY), |best, (k, &g)| if g < best.1 { (k, g) } else { best });
        k
    } else {
        last_row.len() - 1
    };
    let total = last_row[end];
    if !total.is_finite() {
        return Err(AlignError::Overflow);
    }
    let (mut i, mut j) = (n - 1, band.lo[n - 1] + end);
    let mut path = Vec::with_capacity(n + j + 1);
    path.push((i, j));
    // Every cell on the way back has a finite γ, so its recorded neighbour lies inside the
    // band and inside the matrix; (0, 0) is the only cell without one.
    while i > 0 || j > 0 {
        match dirs[band.start[i] + j - band.lo[i]] {
            FROM_DIAGONAL => (i, j) = (i - 1, j - 1),
            FROM_ABOVE => i -= 1,
            _ => j -= 1,
        }
        path.push((i, j));
    }
    path.reverse();
    let step_m: Vec<f64> = path.iter().map(|&(i, j)| euclidean_m(&poses[i], &route[j])).collect();
    let distance = total.sqrt() / path.len() as f64;
    Ok(Alignment { path, step_m, distance, cells: band.cells })
}

/// The paper's DTW of `poses` against `route`: the path runs from (0, 0) to (n−1, m−1).
pub fn dtw(poses: &[Point2<f64>], route: &[Point2<f64>], window: Window) -> Result<Alignment, AlignError> {
    align(poses, route, window, false)
}

/// Like [`dtw`], but the path may end at any route point (open-end DTW): for a track that
/// stops before the route's end. A band is still laid out to (n−1, m−1).
pub fn dtw_open_end(poses: &[Point2<f64>], route: &[Point2<f64>], window: Window) -> Result<Alignment, AlignError> {
    align(poses, route, window, true)
}

/// sqrt(γ(n−1, m−1)) of the same recurrence with squared Euclidean local cost, without a path:
/// what `dtaidistance.dtw_ndim.distance` computes, for cross-checking (`scripts/bench-dtw.sh`).
pub fn dtw_squared_distance(a: &[Point2<f64>], b: &[Point2<f64>], window: Window) -> Result<f64, AlignError> {
    check(a, "a")?;
    check(b, "b")?;
    let band = Band::new(a.len(), b.len(), window);
    let last_row = accumulate::<false>(a, b, &band, |p, q| (p - q).norm_squared(), &mut []);
    let total = last_row[last_row.len() - 1];
    if !total.is_finite() {
        return Err(AlignError::Overflow);
    }
    Ok(total.sqrt())
}

/// For each of `n_poses` poses, the route index it is matched to; the last one where the path
/// matches a pose to several route points. Poses past the path's end take its last index.
pub fn route_index_per_pose(a: &Alignment, n_poses: usize) -> Vec<usize> {
    let mut index = vec![None; n_poses];
    for &(i, j) in &a.path {
        if let Some(slot) = index.get_mut(i) {
            *slot = Some(j);
        }
    }
    let mut last = 0;
    index
        .into_iter()
        .map(|j| {
            last = j.unwrap_or(last);
            last
        })
        .collect()
}

/// Track points closer than this to the last counted one are not counted in the track's
/// length, so GPS noise does not lengthen it.
const TRACK_STEP_M: f64 = 10.0;
/// The route is cut this much beyond the track's length (relative, then absolute), to cover
/// the track being shorter than the route (lane offset, chords on turns).
const ROUTE_REACH_RELATIVE: f64 = 0.05;
const ROUTE_REACH_M: f64 = 20.0;

/// Length of a track counted in steps of at least [`TRACK_STEP_M`], metres.
fn track_length_m(track: &[Point2<f64>]) -> f64 {
    let Some(&first) = track.first() else { return 0.0 };
    let (mut kept, mut length_m) = (first, 0.0);
    for p in track {
        let d = (p - kept).norm();
        if d >= TRACK_STEP_M {
            (kept, length_m) = (*p, length_m + d);
        }
    }
    track.last().map_or(length_m, |last| length_m + (last - kept).norm())
}

/// Arc length of each point of a polyline from its first, metres.
fn arc_length_m(points: &[Point2<f64>]) -> Vec<f64> {
    let mut s = 0.0;
    let mut prev = points.first().copied();
    points
        .iter()
        .map(|p| {
            s += prev.map_or(0.0, |q| (p - q).norm());
            prev = Some(*p);
            s
        })
        .collect()
}

/// The drive's GPS fixes in its map frame.
pub fn gps_track_m(drive: &Drive) -> Vec<Point2<f64>> {
    let origin: &GeoOrigin = &drive.meta().map_origin;
    drive.gps().iter().map(|fix| origin.to_enu(fix.lat_deg, fix.lon_deg)).collect()
}

/// For each time in `frame_t_s`, the index of the GPS fix nearest in time.
fn nearest_fix(fix_t_s: &[f64], frame_t_s: impl Iterator<Item = f64>) -> Vec<usize> {
    let mut order: Vec<usize> = (0..fix_t_s.len()).collect();
    order.sort_by(|&a, &b| fix_t_s[a].total_cmp(&fix_t_s[b]));
    frame_t_s
        .map(|t| {
            let k = order.partition_point(|&f| fix_t_s[f] < t);
            let after = order.get(k);
            let before = k.checked_sub(1).map(|k| &order[k]);
            match (before, after) {
                (Some(&b), Some(&a)) if (t - fix_t_s[b]).abs() <= (fix_t_s[a] - t).abs() => b,
                (_, Some(&a)) => a,
                (Some(&b), None) => b,
                (None, None) => 0,
            }
        })
        .collect()
}

/// Aligns a drive's poses or GPS track to its route discretized every `route_spacing_m`.
///
/// The drive starts at the route's start but may stop before its end (a drive cut short), so
/// the route is cut a little beyond the track's length and the path's end is open
/// ([`dtw_open_end`]). With [`Source::Gps`] the GPS track is aligned and each frame takes the
/// route point of the fix nearest to it in time. A [`Window::Band`] runs straight from the
/// route's start to the cut route's end, so W must cover how far the drive strays from a
/// constant pace along it (stops, a drive cut short); [`Window::Full`] has no such limit.
pub fn align_drive(
    drive: &Drive,
    source: Source,
    window: Window,
    route_spacing_m: f64,
) -> Result<DriveAlignment, AlignError> {
    let route_m = discretize(drive.route(), route_spacing_m).map_err(AlignError::Route)?;
    let route_s_m = arc_length_m(&route_m);
    let (track, input) = match source {
        Source::Poses => (drive.poses().iter().map(|p| Point2::new(p.pose.x_m, p.pose.y_m)).collect(), "poses"),
        Source::Gps => (gps_track_m(drive), "GPS fixes"),
    };
    check(&track, input)?;
    let reach_m = track_length_m(&track) * (1.0 + ROUTE_REACH_RELATIVE) + ROUTE_REACH_M;
    let used = route_s_m.partition_point(|&s| s <= reach_m).max(1);
    let alignment = dtw_open_end(&track, &route_m[..used], window)?;
    let track_route_index = route_index_per_pose(&alignment, track.len());
    let mean_m =
        track.iter().zip(&track_route_index).map(|(p, &j)| (p - route_m[j]).norm()).sum::<f64>() / track.len() as f64;
    if mean_m > MAX_MEAN_ROUTE_DISTANCE_M {
        return Err(AlignError::TooFar { input, mean_m, limit_m: MAX_MEAN_ROUTE_DISTANCE_M });
    }
    let frame_route_index: Vec<usize> = match source {
        Source::Poses => track_route_index,
        Source::Gps => {
            let fix_t_s: Vec<f64> = drive.gps().iter().map(|f| f.t_s).collect();
            nearest_fix(&fix_t_s, drive.poses().iter().map(|p| p.t_s))
                .into_iter()
                .map(|f| track_route_index[f])
                .collect()
        }
    };
    let frame_s_m = frame_route_index.iter().map(|&j| route_s_m[j]).collect();
    Ok(DriveAlignment { route_m, route_s_m, frame_route_index, frame_s_m, alignment })
}

/// Mean and max over frames of |s_a − s_b|, the distance along the route between two
/// alignments of the same drive, metres; (0, 0) when there are no frames.
pub fn alignment_error_m(a: &DriveAlignment, b: &DriveAlignment) -> (f64, f64) {
    let errors: Vec<f64> = a.frame_s_m.iter().zip(&b.frame_s_m).map(|(sa, sb)| (sa - sb).abs()).collect();
    if errors.is_empty() {
        return (0.0, 0.0);
    }
    let mean_m = errors.iter().sum::<f64>() / errors.len() as f64;
    (mean_m, errors.iter().copied().fold(0.0, f64::max))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// γ over the whole n × m matrix, cells outside `inside` at ∞: the reference.
    fn brute_force_gamma(
        a: &[Point2<f64>],
        b: &[Point2<f64>],
        cost: impl Fn(&Point2<f64>, &Point2<f64>) -> f64,
        inside: impl Fn(usize, usize) -> bool,
    ) -> Vec<Vec<f64>> {
        let (n, m) = (a.len(), b.len());
        let mut g = vec![vec![f64::INFINITY; m]; n];
        for i in 0..n {
            for j in 0..m {
                if !inside(i, j) {
                    continue;
                }
                let best = if i == 0 && j == 0 {
                    0.0
                } else {
                    let diag = if i > 0 && j > 0 { g[i - 1][j - 1] } else { f64::INFINITY };
                    let up = if i > 0 { g[i - 1][j] } else { f64::INFINITY };
                    let left = if j > 0 { g[i][j - 1] } else { f64::INFINITY };
                    diag.min(up).min(left)
                };
                g[i][j] = cost(&a[i], &b[j]) + best;
            }
        }
        g
    }

    /// The demo drive's files, with `route.csv` replaced by `route`.
    fn demo_with_route(route: &[Point2<f64>]) -> crate::drive::Drive {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/demo");
        let mut files = std::collections::BTreeMap::new();
        for dir in ["", "frames", "laser"] {
            for entry in std::fs::read_dir(root.join(dir)).unwrap().flatten() {
                if entry.file_type().unwrap().is_file() {
                    let key = if dir.is_empty() {
                        entry.file_name().to_string_lossy().into_owned()
                    } else {
                        format!("{dir}/{}", entry.file_name().to_string_lossy())
                    };
                    files.insert(key, std::fs::read(entry.path()).unwrap());
                }
            }
        }
        let csv: String = std::iter::once("x_m,y_m\n".to_string())
            .chain(route.iter().map(|p| format!("{},{}\n", p.x, p.y)))
            .collect();
        files.insert("route.csv".into(), csv.into_bytes());
        crate::drive::Drive::from_memory("demo with another route", files).unwrap()
    }

    #[test]
    fn a_route_far_from_the_drive_is_refused_with_the_distance() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/demo");
        let text = std::fs::read_to_string(root.join("route.csv")).unwrap();
        let route: Vec<Point2<f64>> = text
            .lines()
            .skip(1)
            .map(|l| {
                let (x, y) = l.split_once(',').unwrap();
                Point2::new(x.parse().unwrap(), y.parse().unwrap())
            })
            .collect();
        // Its own route aligns, within a metre or two.
        assert!(align_drive(&demo_with_route(&route), Source::Poses, Window::Full, 1.0).is_ok());
        // The same route 400 m east is somebody else's.
        let shifted: Vec<Point2<f64>> = route.iter().map(|p| Point2::new(p.x + 400.0, p.y)).collect();
        let error = align_drive(&demo_with_route(&shifted), Source::Poses, Window::Full, 1.0).unwrap_err();
        assert!(matches!(error, AlignError::TooFar { mean_m, .. } if mean_m > 300.0), "{error}");
        assert!(error.to_string().contains("from the poses"), "{error}");
    }

    fn points(max_len: usize) -> impl Strategy<Value = Vec<Point2<f64>>> {
        prop::collection::vec((-50.0..50.0f64, -50.0..50.0f64).prop_map(|(x, y)| Point2::new(x, y)), 1..max_len)
    }

    fn assert_path_is_a_warping_path(path: &[(usize, usize)], n: usize, m: usize) {
        assert_eq!(path.first(), Some(&(0, 0)));
        assert_eq!(path.last(), Some(&(n - 1, m - 1)));
        for pair in path.windows(2) {
            let step = (pair[1].0 - pair[0].0, pair[1].1 - pair[0].1);
            assert!([(1, 0), (0, 1), (1, 1)].contains(&step), "step {:?} → {:?}", pair[0], pair[1]);
        }
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
    }

    proptest! {
        #[test]
        fn full_dtw_equals_the_brute_force_recurrence(a in points(12), b in points(12)) {
            let al = dtw(&a, &b, Window::Full).unwrap();
            let g = brute_force_gamma(&a, &b, euclidean_m, |_, _| true);
            let total = g[a.len() - 1][b.len() - 1];
            prop_assert!(close(al.step_m.iter().sum::<f64>(), total));
            prop_assert!(close(al.distance, total.sqrt() / al.path.len() as f64));
            prop_assert_eq!(al.cells, a.len() * b.len());
            assert_path_is_a_warping_path(&al.path, a.len(), b.len());
        }

        #[test]
        fn a_band_equals_the_brute_force_recurrence_restricted_to_it(
            a in points(16), b in points(16), w in 0usize..5,
        ) {
            let band = Band::new(a.len(), b.len(), Window::Band(w));
            let al = dtw(&a, &b, Window::Band(w)).unwrap();
            let g = brute_force_gamma(&a, &b, euclidean_m, |i, j| (band.lo[i]..=band.hi[i]).contains(&j));
            prop_assert!(close(al.step_m.iter().sum::<f64>(), g[a.len() - 1][b.len() - 1]));
            assert_path_is_a_warping_path(&al.path, a.len(), b.len());
            for &(i, j) in &al.path {
                prop_assert!((band.lo[i]..=band.hi[i]).contains(&j), "({}, {}) outside the band", i, j);
            }
            let full = dtw(&a, &b, Window::Full).unwrap();
            prop_assert!(al.step_m.iter().sum::<f64>() >= full.step_m.iter().sum::<f64>() - 1e-9);
        }

        #[test]
        fn a_band_at_least_as_wide_as_the_inputs_is_the_full_dtw(a in points(20), b in points(20)) {
            let w = a.len().max(b.len());
            let (banded, full) = (dtw(&a, &b, Window::Band(w)).unwrap(), dtw(&a, &b, Window::Full).unwrap());
            prop_assert_eq!(&banded.path, &full.path);
            prop_assert_eq!(banded.distance, full.distance);
            prop_assert_eq!(
                dtw_squared_distance(&a, &b, Window::Band(w)).unwrap(),
                dtw_squared_distance(&a, &b, Window::Full).unwrap()
            );
        }

        #[test]
        fn the_squared_distance_is_the_root_of_the_squared_cost_recurrence(
            a in points(12), b in points(12), w in 0usize..4,
        ) {
            let band = Band::new(a.len(), b.len(), Window::Band(w));
            let g = brute_force_gamma(&a, &b, |p, q| (p - q).norm_squared(), |i, j| (band.lo[i]..=band.hi[i]).contains(&j));
            let d = dtw_squared_distance(&a, &b, Window::Band(w)).unwrap();
            prop_assert!(close(d, g[a.len() - 1][b.len() - 1].sqrt()));
        }

        #[test]
        fn an_open_end_path_ends_at_the_cheapest_last_row_cell(a in points(12), b in points(12)) {
            let al = dtw_open_end(&a, &b, Window::Full).unwrap();
            let g = brute_force_gamma(&a, &b, euclidean_m, |_, _| true);
            let cheapest = g[a.len() - 1].iter().copied().fold(f64::INFINITY, f64::min);
            prop_assert!(close(al.step_m.iter().sum::<f64>(), cheapest));
            let &(i, j) = al.path.last().unwrap();
            prop_assert_eq!(i, a.len() - 1);
            assert_path_is_a_warping_path(&al.path, a.len(), j + 1);
        }
    }

    #[test]
    fn a_band_stays_connected_when_the_route_is_much_longer_than_the_track() {
        let poses: Vec<Point2<f64>> = (0..5).map(|i| Point2::new(i as f64 * 25.0, 0.0)).collect();
        let route: Vec<Point2<f64>> = (0..101).map(|j| Point2::new(j as f64, 0.0)).collect();
        let al = dtw(&poses, &route, Window::Band(0)).unwrap();
        assert_path_is_a_warping_path(&al.path, 5, 101);
        assert!(al.cells <= 5 + 101, "{} cells", al.cells);
    }

    /// A 400 m square loop driven twice round its bottom edge: start (0, 0), east, north, west,
    /// south, then east again to (100, 0). Points every `step_m` of arc length.
    fn twice_round_the_bottom_edge(step_m: f64) -> Vec<Point2<f64>> {
        let corners = [(0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 100.0), (0.0, 0.0), (100.0, 0.0)];
        let corners: Vec<Point2<f64>> = corners.iter().map(|&(x, y)| Point2::new(x, y)).collect();
        discretize(&corners, step_m).unwrap()
    }

    #[test]
    fn a_route_that_passes_a_place_twice_is_aligned_in_order() {
        let route = twice_round_the_bottom_edge(1.0);
        let route_s_m = arc_length_m(&route);
        // The poses drive the loop at 2.5 m per pose, 1.5 m to the side of the route.
        let poses: Vec<Point2<f64>> =
            twice_round_the_bottom_edge(2.5).iter().map(|p| p + nalgebra::Vector2::new(0.7, -0.7) * 1.5).collect();
        for window in [Window::Full, Window::Band(40)] {
            let al = dtw(&poses, &route, window).unwrap();
            for (i, &j) in route_index_per_pose(&al, poses.len()).iter().enumerate() {
                let pose_s_m = (i as f64 * 2.5).min(500.0);
                assert!(
                    (route_s_m[j] - pose_s_m).abs() < 4.0,
                    "{window:?}: pose {i} at s {pose_s_m} → s {}",
                    route_s_m[j]
                );
            }
        }
    }

    #[test]
    fn empty_and_non_finite_inputs_are_refused_by_name() {
        let ok = [Point2::new(0.0, 0.0), Point2::new(1.0, 0.0)];
        assert!(matches!(dtw(&[], &ok, Window::Full), Err(AlignError::Empty { input: "poses" })));
        assert!(matches!(dtw(&ok, &[], Window::Full), Err(AlignError::Empty { input: "route" })));
        let bad = [Point2::new(0.0, 0.0), Point2::new(f64::NAN, 0.0)];
        assert!(matches!(dtw(&bad, &ok, Window::Band(3)), Err(AlignError::NotFinite { input: "poses", index: 1, .. })));
        let inf = [Point2::new(f64::INFINITY, 0.0)];
        assert!(matches!(dtw(&ok, &inf, Window::Full), Err(AlignError::NotFinite { input: "route", index: 0, .. })));
        assert!(matches!(dtw_squared_distance(&ok, &bad, Window::Full), Err(AlignError::NotFinite { input: "b", .. })));
        let huge = [Point2::new(1e200, 0.0), Point2::new(-1e200, 0.0)];
        assert!(matches!(dtw(&huge, &ok, Window::Full), Err(AlignError::Overflow)));
    }

    #[test]
    fn twenty_thousand_poses_align_in_a_band_of_the_matrix() {
        let (n, w) = (20_000, 200);
        let route: Vec<Point2<f64>> = (0..n).map(|j| Point2::new(j as f64, (j as f64 * 0.01).sin() * 30.0)).collect();
        let poses: Vec<Point2<f64>> = route.iter().map(|p| p + nalgebra::Vector2::new(0.4, 1.0)).collect();
        let al = dtw(&poses, &route, Window::Band(w)).unwrap();
        assert!(al.cells <= n * (2 * w + 1), "{} cells", al.cells);
        assert_path_is_a_warping_path(&al.path, n, n);
        let index = route_index_per_pose(&al, n);
        assert!(index.iter().enumerate().all(|(i, &j)| i.abs_diff(j) <= 1), "poses match their own route point");
    }

    #[test]
    fn the_route_index_of_a_pose_is_its_last_match() {
        let al = Alignment {
            path: vec![(0, 0), (0, 1), (1, 2), (1, 3), (2, 3)],
            step_m: vec![0.0; 5],
            distance: 0.0,
            cells: 0,
        };
        assert_eq!(route_index_per_pose(&al, 4), vec![1, 3, 3, 3]);
    }

    #[test]
    fn frames_take_the_gps_fix_nearest_in_time() {
        let fix_t_s = [0.0, 1.0, 3.0, 2.0];
        assert_eq!(nearest_fix(&fix_t_s, [-1.0, 0.4, 0.6, 2.4, 2.6, 9.0].into_iter()), vec![0, 0, 1, 3, 2, 2]);
    }

    #[test]
    fn a_simulated_drive_aligns_to_its_route_from_poses_and_from_gps() {
        use crate::map::layout::{GridSpec, grid_layout};
        use crate::sim::world::World;
        use crate::sim::{Scenario, SimConfig, plan_drives, simulate_drive};

        let map = grid_layout(&GridSpec::default());
        let config = SimConfig::default();
        let world = World::build(&map, &config.world, 3);
        let spec = plan_drives(&map, Scenario::Random, 1, 3, Some(30), None).unwrap().remove(0);
        let out = tempfile::tempdir().unwrap();
        let dir = simulate_drive(&world, &map, &config, &spec, &out.path().join("d"), &mut |_, _| {}).unwrap();
        let drive = Drive::open(&dir).unwrap();

        let poses = align_drive(&drive, Source::Poses, Window::Full, 1.0).unwrap();
        assert_eq!(poses.frame_route_index.len(), drive.len());
        for (i, (&j, p)) in poses.frame_route_index.iter().zip(drive.poses()).enumerate() {
            let d_m = (poses.route_m[j] - Point2::new(p.pose.x_m, p.pose.y_m)).norm();
            assert!(d_m < 4.0, "frame {i} is {d_m:.2} m from its route point");
        }
        assert!(poses.frame_s_m.windows(2).all(|s| s[0] <= s[1]), "the route is followed in order");

        let gps = align_drive(&drive, Source::Gps, Window::Full, 1.0).unwrap();
        let (mean_m, max_m) = alignment_error_m(&gps, &poses);
        assert!(mean_m < 5.0 && max_m < 15.0, "GPS vs poses: mean {mean_m:.2} m, max {max_m:.2} m");
        let banded = align_drive(&drive, Source::Poses, Window::Band(50), 1.0).unwrap();
        assert_eq!(banded.frame_route_index, poses.frame_route_index);
    }
}
