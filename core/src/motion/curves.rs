//! Candidate driving curves and the command (paper Fig. "Motion generation", (c) and (d));
//! the geometry and the choice of arc length are in the module documentation of `motion`.

use nalgebra::Point2;

use super::config::check_curve_count;
use super::grid::GridSpec;
use super::score::{BilinearTap, ScoreMap, StridedValues};
use super::{MotionConfig, MotionError};

/// N curvatures evenly spaced over a range: a control resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resolution {
    n: usize,
    min_curvature_per_m: f64,
    max_curvature_per_m: f64,
}

impl Resolution {
    /// N (odd, 3…23) curvatures from `min` to `max` 1/m.
    pub fn new(n: usize, min_curvature_per_m: f64, max_curvature_per_m: f64) -> Result<Self, MotionError> {
        MotionConfig { curves: n, min_curvature_per_m, max_curvature_per_m, ..MotionConfig::default() }.validate()?;
        Ok(Self { n, min_curvature_per_m, max_curvature_per_m })
    }

    /// The resolution a configuration asks for.
    pub fn of(config: &MotionConfig) -> Result<Self, MotionError> {
        config.validate()?;
        Ok(Self {
            n: config.curves,
            min_curvature_per_m: config.min_curvature_per_m,
            max_curvature_per_m: config.max_curvature_per_m,
        })
    }

    /// The same range with `n` curvatures.
    pub fn with_n(&self, n: usize) -> Result<Self, MotionError> {
        check_curve_count(n)?;
        Ok(Self { n, ..*self })
    }

    /// Number of curvatures N.
    pub fn n(&self) -> usize {
        self.n
    }

    /// The curvature of candidate `index` (0 = rightmost), 1/m.
    pub fn curvature_per_m(&self, index: usize) -> f64 {
        let f = index.min(self.n - 1) as f64 / (self.n - 1) as f64;
        // Written as a blend so the middle candidate of a symmetric range is exactly 0.
        self.min_curvature_per_m * (1.0 - f) + self.max_curvature_per_m * f
    }

    /// The index of the curvature nearest to `curvature_per_m` (clamped to the range);
    /// `None` for a non-finite curvature.
    pub fn nearest_index(&self, curvature_per_m: f64) -> Option<usize> {
        if !curvature_per_m.is_finite() {
            return None;
        }
        let span = self.max_curvature_per_m - self.min_curvature_per_m;
        let f = (curvature_per_m - self.min_curvature_per_m) / span * (self.n - 1) as f64;
        Some(f.round().clamp(0.0, (self.n - 1) as f64) as usize)
    }
}

/// The chosen steering command: the best candidate's curvature and index at a resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveChoice {
    /// Curvature 1/r, 1/m; positive turns left.
    pub curvature_per_m: f64,
    /// Index among the candidates, 0 = rightmost.
    pub index: usize,
    /// Number of candidates N.
    pub n: usize,
}

/// One scored candidate curve, for drawing and for inspection.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// Index among the candidates, 0 = rightmost.
    pub index: usize,
    /// Curvature, 1/m.
    pub curvature_per_m: f64,
    /// The arc in the vehicle frame from the origin, every `arc_step_m`, up to its length or
    /// to where it leaves the grid, metres. Shared with the curve set (the arcs are fixed),
    /// so a plan costs no copy of them.
    pub points_m: std::sync::Arc<[Point2<f64>]>,
    /// Line integral of the score map along the arc (origin excluded), score · m.
    pub score: f64,
}

/// The candidate arcs of one resolution on one grid, sampled once.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveSet {
    spec: GridSpec,
    resolution: Resolution,
    step_m: f64,
    arcs: Vec<Arc>,
}

#[derive(Debug, Clone, PartialEq)]
struct Arc {
    /// Origin first, then one point per tap.
    points_m: std::sync::Arc<[Point2<f64>]>,
    taps: Vec<BilinearTap>,
}

impl CurveSet {
    /// The arcs of `resolution` with the configuration's length and step, clipped to `spec`.
    pub fn new(spec: &GridSpec, resolution: Resolution, config: &MotionConfig) -> Result<Self, MotionError> {
        config.validate()?;
        let steps = (config.arc_length_m / config.arc_step_m + 1e-9).floor() as usize;
        let arcs = (0..resolution.n())
            .map(|index| {
                let curvature = resolution.curvature_per_m(index);
                let mut points_m = vec![Point2::origin()];
                let mut taps = Vec::with_capacity(steps);
                for k in 1..=steps {
                    let p = arc_point(curvature, k as f64 * config.arc_step_m);
                    if !spec.contains(p.x, p.y) {
                        break;
                    }
                    points_m.push(p);
                    taps.push(BilinearTap::at(spec, p.x, p.y));
                }
                Arc { points_m: points_m.into(), taps }
            })
            .collect();
        Ok(Self { spec: *spec, resolution, step_m: config.arc_step_m, arcs })
    }

    /// The curvatures these arcs follow.
    pub fn resolution(&self) -> &Resolution {
        &self.resolution
    }

    /// Every candidate's score on `map`, index order.
    pub fn scores(&self, map: &ScoreMap) -> Result<Vec<f64>, MotionError> {
        if map.spec() != &self.spec {
            return Err(MotionError::GridMismatch { what: "the score map and the candidate curves" });
        }
        let values = StridedValues::of(map.grid());
        Ok(self
            .arcs
            .iter()
            .map(|arc| self.step_m * arc.taps.iter().map(|t| t.apply_to(&values)).sum::<f64>())
            .collect())
    }

    /// The best-scoring candidate as a command (ties go to the straighter curve), and all
    /// candidates with their points and scores.
    pub fn evaluate(&self, map: &ScoreMap) -> Result<(CurveChoice, Vec<Candidate>), MotionError> {
        let scores = self.scores(map)?;
        let candidates: Vec<Candidate> = self
            .arcs
            .iter()
            .zip(&scores)
            .enumerate()
            .map(|(index, (arc, &score))| Candidate {
                index,
                curvature_per_m: self.resolution.curvature_per_m(index),
                points_m: arc.points_m.clone(),
                score,
            })
            .collect();
        Ok((self.command(&scores), candidates))
    }

    /// The command of a list of scores from [`CurveSet::scores`].
    pub fn command(&self, scores: &[f64]) -> CurveChoice {
        let mut best = self.resolution.n() / 2;
        for (index, &score) in scores.iter().enumerate() {
            let straighter = self.resolution.curvature_per_m(index).abs() < self.resolution.curvature_per_m(best).abs();
            if score > scores[best] || (score == scores[best] && straighter) {
                best = index;
            }
        }
        CurveChoice { curvature_per_m: self.resolution.curvature_per_m(best), index: best, n: self.resolution.n() }
    }
}

/// The point at travel `s_m` along the arc of curvature `curvature_per_m` that leaves the
/// origin heading along +x.
pub fn arc_point(curvature_per_m: f64, s_m: f64) -> Point2<f64> {
    if curvature_per_m.abs() < 1e-12 {
        return Point2::new(s_m, 0.0);
    }
    let (sin, cos) = (curvature_per_m * s_m).sin_cos();
    Point2::new(sin / curvature_per_m, (1.0 - cos) / curvature_per_m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::grid::{Grid, Layout};

    #[test]
    fn curvatures_are_evenly_spaced_from_right_to_left_with_an_exact_straight_middle() {
        let r = Resolution::new(7, -0.2, 0.2).unwrap();
        let expected = [-0.2, -0.4 / 3.0, -0.2 / 3.0, 0.0, 0.2 / 3.0, 0.4 / 3.0, 0.2];
        for (i, e) in expected.iter().enumerate() {
            assert!((r.curvature_per_m(i) - e).abs() < 1e-12, "{i}");
        }
        assert_eq!(r.curvature_per_m(3), 0.0);
        assert_eq!(r.nearest_index(0.0), Some(3));
        assert_eq!(r.nearest_index(0.03), Some(3));
        assert_eq!(r.nearest_index(0.04), Some(4));
        assert_eq!(r.nearest_index(-0.5), Some(0));
        assert_eq!(r.nearest_index(0.5), Some(6));
        assert_eq!(r.nearest_index(f64::NAN), None);
        assert!(Resolution::new(4, -0.2, 0.2).is_err());
        assert!(r.with_n(25).is_err());
    }

    #[test]
    fn a_positive_curvature_arc_turns_left_and_stays_on_its_circle() {
        let p = arc_point(0.1, 5.0);
        assert!(p.y > 0.0);
        assert!(((p - Point2::new(0.0, 10.0)).norm() - 10.0).abs() < 1e-12);
        assert_eq!(arc_point(0.0, 5.0), Point2::new(5.0, 0.0));
        assert!(arc_point(-0.1, 5.0).y < 0.0);
    }

    #[test]
    fn arcs_end_where_they_leave_the_grid() {
        let config = MotionConfig { arc_length_m: 20.0, ..MotionConfig::default() };
        let spec = GridSpec::from_config(&config).unwrap();
        let curves = CurveSet::new(&spec, Resolution::new(7, -0.2, 0.2).unwrap(), &config).unwrap();
        let map = ScoreMap::new(
            &Grid::filled(spec, Layout::RowMajor, true),
            &Grid::filled(spec, Layout::RowMajor, false),
            &config,
        )
        .unwrap();
        let (_, candidates) = curves.evaluate(&map).unwrap();
        let lengths: Vec<usize> = candidates.iter().map(|c| c.points_m.len() - 1).collect();
        assert_eq!(lengths[3], 80, "the straight arc is 20 m at 0.25 m");
        // The 5 m-radius arcs turn back behind the rear axle after half a circle (≈ 15.7 m).
        assert_eq!(lengths[0], 62);
        assert_eq!(lengths[6], 62);
        assert!(candidates.iter().all(|c| c.points_m[1..].iter().all(|p| spec.contains(p.x, p.y))));
        assert!(candidates[0].points_m.iter().all(|p| p.y <= 0.0) && candidates[6].points_m.iter().all(|p| p.y >= 0.0));
    }

    #[test]
    fn equal_scores_choose_the_straightest_curve() {
        let config = MotionConfig::default();
        let spec = GridSpec::from_config(&config).unwrap();
        let curves = CurveSet::new(&spec, Resolution::of(&config).unwrap(), &config).unwrap();
        let empty = Grid::filled(spec, Layout::RowMajor, false);
        let (command, candidates) = curves.evaluate(&ScoreMap::new(&empty, &empty, &config).unwrap()).unwrap();
        assert_eq!((command.index, command.curvature_per_m, command.n), (3, 0.0, 7));
        assert!(candidates.iter().all(|c| c.score == 0.0));
    }
}
