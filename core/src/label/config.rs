//! What `deepgoal prepare` reads to draw labels: horizon, vehicle width and the laser
//! thresholds.

use serde::{Deserialize, Serialize};

use super::LabelError;

/// Settings of label generation; the defaults are the paper's setting (docs/design.md#3-conventions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LabelConfig {
    /// Travel along the driven track that the intention strip covers, metres.
    pub horizon_m: f64,
    /// Width of the swept strip, metres; `None` takes the drive's vehicle width.
    pub vehicle_width_m: Option<f64>,
    /// Laser points higher than this above the ground are obstacles, metres.
    pub obstacle_height_m: f64,
    /// Laser points higher than this (overhanging branches, bridges) are not obstacles, metres.
    pub obstacle_max_height_m: f64,
    /// Ground farther than this from the laser is unknown, not free, metres.
    pub free_range_m: f64,
    /// Spacing of the centre-line samples of the strip, metres.
    pub sample_step_m: f64,
}

impl Default for LabelConfig {
    fn default() -> Self {
        Self {
            horizon_m: 25.0,
            vehicle_width_m: None,
            obstacle_height_m: 0.3,
            obstacle_max_height_m: 3.0,
            free_range_m: 40.0,
            sample_step_m: 0.25,
        }
    }
}

impl LabelConfig {
    /// Errors naming the first field that is not finite and positive, or an obstacle height
    /// band that is empty.
    pub fn validate(&self) -> Result<(), LabelError> {
        positive("horizon_m", self.horizon_m)?;
        if let Some(width_m) = self.vehicle_width_m {
            positive("vehicle_width_m", width_m)?;
        }
        positive("obstacle_height_m", self.obstacle_height_m)?;
        positive("obstacle_max_height_m", self.obstacle_max_height_m)?;
        if self.obstacle_max_height_m <= self.obstacle_height_m {
            return Err(LabelError::Config {
                field: "obstacle_max_height_m",
                requirement: "greater than obstacle_height_m",
                value: self.obstacle_max_height_m,
            });
        }
        positive("free_range_m", self.free_range_m)?;
        positive("sample_step_m", self.sample_step_m)?;
        Ok(())
    }
}

/// Errors unless `value` is finite and > 0.
pub(super) fn positive(field: &'static str, value: f64) -> Result<f64, LabelError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(LabelError::Config { field, requirement: "finite and > 0", value })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_valid_and_round_trip_through_toml() {
        let config = LabelConfig::default();
        config.validate().unwrap();
        let text = toml::to_string(&config).unwrap();
        assert_eq!(toml::from_str::<LabelConfig>(&text).unwrap(), config);
        let partial: LabelConfig = toml::from_str("horizon_m = 30.0").unwrap();
        assert_eq!(partial, LabelConfig { horizon_m: 30.0, ..LabelConfig::default() });
    }

    #[test]
    fn each_bad_value_is_refused_naming_its_field() {
        let base = LabelConfig::default();
        let cases = [
            ("horizon_m", LabelConfig { horizon_m: 0.0, ..base.clone() }),
            ("vehicle_width_m", LabelConfig { vehicle_width_m: Some(f64::NAN), ..base.clone() }),
            ("obstacle_height_m", LabelConfig { obstacle_height_m: -0.3, ..base.clone() }),
            ("obstacle_max_height_m", LabelConfig { obstacle_max_height_m: 0.2, ..base.clone() }),
            ("free_range_m", LabelConfig { free_range_m: f64::INFINITY, ..base.clone() }),
            ("sample_step_m", LabelConfig { sample_step_m: 0.0, ..base.clone() }),
            ("horizon_m", LabelConfig { horizon_m: f64::NAN, ..base }),
        ];
        for (field, config) in cases {
            let message = config.validate().unwrap_err().to_string();
            assert!(message.contains(field), "{field}: {message}");
        }
        assert!(toml::from_str::<LabelConfig>("horizon = 3.0").is_err(), "unknown fields are refused");
    }
}
