//! What motion generation reads: the ground grid, the laser height band, the Gaussian kernels
//! of the navigation score map, the candidate curves and the human command's lookahead.

use serde::{Deserialize, Serialize};

use super::MotionError;

/// Most cells along one side of the grid; a larger grid is a typo in the cell size.
pub const MAX_CELLS_PER_SIDE: usize = 4096;
/// Fewest candidate curves (right, straight, left).
pub const MIN_CURVES: usize = 3;
/// Most candidate curves (the paper's finest control resolution).
pub const MAX_CURVES: usize = 23;

/// Settings of motion generation; the defaults are the paper's setting (docs/design.md#6-motion-generation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionConfig {
    /// Side of one ground cell, metres (paper: 0.5 m).
    pub cell_size_m: f64,
    /// Extent of the grid ahead of the vehicle origin (rear axle), metres.
    pub ahead_m: f64,
    /// Extent of the grid behind the vehicle origin, metres.
    pub behind_m: f64,
    /// Extent of the grid to each side, metres.
    pub half_width_m: f64,
    /// Laser points at least this high above the ground are obstacles, metres.
    pub obstacle_min_height_m: f64,
    /// Laser points higher than this (branches, bridges) are not obstacles, metres.
    pub obstacle_max_height_m: f64,
    /// Standard deviation of the Gaussian kernel every cell spreads, metres.
    pub sigma_m: f64,
    /// Peak of the positive kernel of an intention cell.
    pub intention_weight: f64,
    /// Peak of the negative kernel of an obstacle cell (a positive number).
    pub obstacle_weight: f64,
    /// Number of candidate curves N (odd, 3…23): the control resolution.
    pub curves: usize,
    /// Curvature of the rightmost candidate (index 0), 1/m.
    pub min_curvature_per_m: f64,
    /// Curvature of the leftmost candidate (index N − 1), 1/m.
    pub max_curvature_per_m: f64,
    /// Length of every candidate arc before clipping to the grid, metres (default 10 m, see
    /// the `motion` module for why not 20 m).
    pub arc_length_m: f64,
    /// Spacing of the score samples along an arc, metres.
    pub arc_step_m: f64,
    /// Travel over which the demonstrated curvature is measured, metres.
    pub human_lookahead_m: f64,
}

impl Default for MotionConfig {
    fn default() -> Self {
        Self {
            cell_size_m: 0.5,
            ahead_m: 30.0,
            behind_m: 0.0,
            half_width_m: 15.0,
            obstacle_min_height_m: 0.3,
            obstacle_max_height_m: 3.0,
            sigma_m: 1.0,
            intention_weight: 1.0,
            obstacle_weight: 4.0,
            curves: 7,
            min_curvature_per_m: -0.2,
            max_curvature_per_m: 0.2,
            arc_length_m: 10.0,
            arc_step_m: 0.25,
            human_lookahead_m: 5.0,
        }
    }
}

impl MotionConfig {
    /// Errors naming the first field out of its range.
    pub fn validate(&self) -> Result<(), MotionError> {
        positive("cell_size_m", self.cell_size_m)?;
        positive("ahead_m", self.ahead_m)?;
        non_negative("behind_m", self.behind_m)?;
        positive("half_width_m", self.half_width_m)?;
        let longest_m = (self.ahead_m + self.behind_m).max(2.0 * self.half_width_m);
        if longest_m / self.cell_size_m > MAX_CELLS_PER_SIDE as f64 {
            return Err(MotionError::Config {
                field: "cell_size_m",
                requirement: "large enough for at most 4096 cells along a side of the grid",
                value: self.cell_size_m,
            });
        }
        non_negative("obstacle_min_height_m", self.obstacle_min_height_m)?;
        positive("obstacle_max_height_m", self.obstacle_max_height_m)?;
        if self.obstacle_max_height_m <= self.obstacle_min_height_m {
            return Err(MotionError::Config {
                field: "obstacle_max_height_m",
                requirement: "greater than obstacle_min_height_m",
                value: self.obstacle_max_height_m,
            });
        }
        positive("sigma_m", self.sigma_m)?;
        positive("intention_weight", self.intention_weight)?;
        non_negative("obstacle_weight", self.obstacle_weight)?;
        check_curve_count(self.curves)?;
        finite("min_curvature_per_m", self.min_curvature_per_m)?;
        finite("max_curvature_per_m", self.max_curvature_per_m)?;
        if self.max_curvature_per_m <= self.min_curvature_per_m {
            return Err(MotionError::Config {
                field: "max_curvature_per_m",
                requirement: "greater than min_curvature_per_m",
                value: self.max_curvature_per_m,
            });
        }
        positive("arc_length_m", self.arc_length_m)?;
        positive("arc_step_m", self.arc_step_m)?;
        if self.arc_step_m > self.arc_length_m {
            return Err(MotionError::Config {
                field: "arc_step_m",
                requirement: "at most arc_length_m",
                value: self.arc_step_m,
            });
        }
        positive("human_lookahead_m", self.human_lookahead_m)?;
        Ok(())
    }
}

/// Errors unless `n` is an odd number of curves in 3…23 (odd, so one curve goes straight).
pub(super) fn check_curve_count(n: usize) -> Result<(), MotionError> {
    if (MIN_CURVES..=MAX_CURVES).contains(&n) && n % 2 == 1 {
        Ok(())
    } else {
        Err(MotionError::Config { field: "curves", requirement: "odd and in 3…23", value: n as f64 })
    }
}

fn finite(field: &'static str, value: f64) -> Result<(), MotionError> {
    if value.is_finite() { Ok(()) } else { Err(MotionError::Config { field, requirement: "finite", value }) }
}

fn positive(field: &'static str, value: f64) -> Result<(), MotionError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(MotionError::Config { field, requirement: "finite and > 0", value })
    }
}

fn non_negative(field: &'static str, value: f64) -> Result<(), MotionError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(MotionError::Config { field, requirement: "finite and ≥ 0", value })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_valid_and_round_trip_through_toml() {
        let config = MotionConfig::default();
        config.validate().unwrap();
        let text = toml::to_string(&config).unwrap();
        assert_eq!(toml::from_str::<MotionConfig>(&text).unwrap(), config);
        let partial: MotionConfig = toml::from_str("curves = 23").unwrap();
        assert_eq!(partial, MotionConfig { curves: 23, ..MotionConfig::default() });
        assert!(toml::from_str::<MotionConfig>("cell_size = 1.0").is_err(), "unknown fields are refused");
    }

    #[test]
    fn each_bad_value_is_refused_naming_its_field() {
        let base = MotionConfig::default();
        let cases = [
            ("cell_size_m", MotionConfig { cell_size_m: 0.0, ..base.clone() }),
            ("cell_size_m", MotionConfig { cell_size_m: -0.5, ..base.clone() }),
            ("cell_size_m", MotionConfig { cell_size_m: 1e-4, ..base.clone() }),
            ("ahead_m", MotionConfig { ahead_m: f64::NAN, ..base.clone() }),
            ("behind_m", MotionConfig { behind_m: -1.0, ..base.clone() }),
            ("half_width_m", MotionConfig { half_width_m: 0.0, ..base.clone() }),
            ("obstacle_max_height_m", MotionConfig { obstacle_max_height_m: 0.2, ..base.clone() }),
            ("sigma_m", MotionConfig { sigma_m: 0.0, ..base.clone() }),
            ("sigma_m", MotionConfig { sigma_m: -1.0, ..base.clone() }),
            ("intention_weight", MotionConfig { intention_weight: 0.0, ..base.clone() }),
            ("obstacle_weight", MotionConfig { obstacle_weight: f64::INFINITY, ..base.clone() }),
            ("curves", MotionConfig { curves: 8, ..base.clone() }),
            ("curves", MotionConfig { curves: 1, ..base.clone() }),
            ("curves", MotionConfig { curves: 25, ..base.clone() }),
            (
                "max_curvature_per_m",
                MotionConfig { min_curvature_per_m: 0.2, max_curvature_per_m: -0.2, ..base.clone() },
            ),
            ("min_curvature_per_m", MotionConfig { min_curvature_per_m: f64::NAN, ..base.clone() }),
            ("arc_length_m", MotionConfig { arc_length_m: 0.0, ..base.clone() }),
            ("arc_step_m", MotionConfig { arc_step_m: 30.0, ..base.clone() }),
            ("human_lookahead_m", MotionConfig { human_lookahead_m: -5.0, ..base }),
        ];
        for (field, config) in cases {
            let message = config.validate().unwrap_err().to_string();
            assert!(message.contains(field), "{field}: {message}");
        }
    }
}
