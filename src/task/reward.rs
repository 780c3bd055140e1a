//! The reward: weights and the terms of one step.

use crate::error::{Error, Result};

/// Largest reward weight (MODEL.md section 9): with terms of order 1 per step, a larger one
/// would only push rewards towards overflow.
pub const MAX_WEIGHT: f64 = 1e6;
use crate::physics::rig::Rig;
use serde::{Deserialize, Serialize};

/// Weights of the reward's terms (MODEL.md has none; documented in the env's docstring).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardWeights {
    /// Per step, times |target - theta| / stop angle; >= 0.
    pub tracking: f64,
    /// Per valve that changes state; >= 0.
    pub switch: f64,
    /// Per standard litre of air drawn from the supply; >= 0.
    pub air: f64,
    /// Per step, times the muscles' mean gauge pressure over the supply pressure, (p1 + p2) /
    /// (2 supply), in [0, 1]; >= 0. A price on co-contraction: why it exists is that PPO,
    /// priced for air alone, mostly settles with both muscles held near the supply, where an
    /// open inlet costs no air but every move is paid back by a refill against a stiff arm
    /// (docs/EXPERIMENTS.md, 2026-12-15). 0 by default.
    pub pressure: f64,
    /// Charge air per muscle volume: the air term is scaled by (the default rig's muscle
    /// volume / this rig's), so that every randomised rig is asked for the same economy
    /// relative to its size, and the default rig pays `air` per standard litre. Why: the air
    /// a move takes grows with the muscles' volume, which randomisation spreads over a factor
    /// of about 12; charged in litres, large rigs' air dominates the return.
    pub air_per_muscle_volume: bool,
}

impl Default for RewardWeights {
    fn default() -> Self {
        RewardWeights {
            tracking: 1.0,
            switch: 0.002,
            air: 0.5,
            pressure: 0.0,
            air_per_muscle_volume: false,
        }
    }
}

impl RewardWeights {
    pub fn validate(&self) -> Result<()> {
        for (field, weight) in [
            ("reward_weights.tracking", self.tracking),
            ("reward_weights.switch", self.switch),
            ("reward_weights.air", self.air),
            ("reward_weights.pressure", self.pressure),
        ] {
            if !(0.0..=MAX_WEIGHT).contains(&weight) {
                return Err(Error::parameter(
                    field,
                    weight,
                    format!("in [0, {MAX_WEIGHT:e}]"),
                ));
            }
        }
        Ok(())
    }

    /// The price of one standard litre of air on `rig`.
    pub fn air_price(&self, rig: &Rig) -> f64 {
        if self.air_per_muscle_volume {
            self.air * (muscle_volume(&Rig::default()) / muscle_volume(rig))
        } else {
            self.air
        }
    }
}

/// Rest volume of both muscles [m^3] (the thesis's bladder volume pi R0^2 L0, summed).
pub fn muscle_volume(rig: &Rig) -> f64 {
    rig.muscle1.geometry().bladder_volume + rig.muscle2.geometry().bladder_volume
}

/// The reward's components for one step (each <= 0).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RewardTerms {
    pub tracking: f64,
    pub switch: f64,
    pub air: f64,
    pub pressure: f64,
}

impl RewardTerms {
    /// The terms for a step with tracking error `abs_error` [rad] on a rig whose smaller stop
    /// is `stop_angle` [rad], `switches` valve changes, `air_litres` standard litres drawn
    /// at `air_price` per litre (`RewardWeights::air_price`), and the muscles' mean gauge
    /// pressure at the step's end as a fraction of the supply, `pressure_fraction`.
    pub fn compute(
        weights: &RewardWeights,
        abs_error: f64,
        stop_angle: f64,
        switches: u32,
        air_litres: f64,
        air_price: f64,
        pressure_fraction: f64,
    ) -> Self {
        RewardTerms {
            tracking: -weights.tracking * abs_error / stop_angle,
            switch: -weights.switch * switches as f64,
            air: -air_price * air_litres,
            pressure: -weights.pressure * pressure_fraction,
        }
    }
    pub fn total(&self) -> f64 {
        self.tracking + self.switch + self.air + self.pressure
    }
}
