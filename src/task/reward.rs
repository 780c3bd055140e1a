//! The reward: weights and the terms of one step.

use crate::error::{check_non_negative, Error, Result};

/// Weights of the reward's terms (MODEL.md has none; documented in the env's docstring).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardWeights {
    /// Per step, times |target - theta| / theta_max.
    pub tracking: f64,
    /// Per valve that changes state.
    pub switch: f64,
    /// Per standard litre of air drawn from the supply.
    pub air: f64,
}

impl Default for RewardWeights {
    fn default() -> Self {
        RewardWeights {
            tracking: 1.0,
            switch: 0.002,
            air: 0.5,
        }
    }
}

impl RewardWeights {
    pub fn from_pairs(pairs: &[(String, f64)]) -> Result<Self> {
        let mut weights = RewardWeights::default();
        for (key, value) in pairs {
            let slot = match key.as_str() {
                "tracking" => &mut weights.tracking,
                "switch" => &mut weights.switch,
                "air" => &mut weights.air,
                other => {
                    return Err(Error::parameter(
                        format!("reward_weights.{other}"),
                        value,
                        "one of the keys \"tracking\", \"switch\", \"air\"",
                    ))
                }
            };
            check_non_negative(&format!("reward_weights.{key}"), *value)?;
            *slot = *value;
        }
        Ok(weights)
    }
}

/// The reward's components for one step (each <= 0).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RewardTerms {
    pub tracking: f64,
    pub switch: f64,
    pub air: f64,
}

impl RewardTerms {
    pub fn compute(
        weights: &RewardWeights,
        abs_error: f64,
        stop_angle: f64,
        switches: u32,
        air_litres: f64,
    ) -> Self {
        RewardTerms {
            tracking: -weights.tracking * abs_error / stop_angle,
            switch: -weights.switch * switches as f64,
            air: -weights.air * air_litres,
        }
    }
    pub fn total(&self) -> f64 {
        self.tracking + self.switch + self.air
    }
}
