//! The settings of the two-PID controller (everything but its gains), named, documented and
//! defaulted once: `PidCore`, `PIDPolicy`, `PIDCandidates` and `tune_pid` take their defaults
//! and their checks from `ControllerSettings`.

use super::{Modulation, PidSettings, Preview};
use crate::error::Result;
use serde::{Deserialize, Serialize};

/// How the duty cycles become valve states, by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModulationName {
    /// Pulse-width modulation over `pwm_period` control steps (the thesis's controller).
    Pwm,
    /// First-order sigma-delta modulation.
    SigmaDelta,
}

impl ModulationName {
    pub fn as_str(self) -> &'static str {
        match self {
            ModulationName::Pwm => "pwm",
            ModulationName::SigmaDelta => "sigma_delta",
        }
    }
}

/// Every setting of a two-PID controller but its gains (MODEL.md section 6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerSettings {
    /// `"pwm"` or `"sigma_delta"`.
    pub modulation: ModulationName,
    /// PWM period [control steps], >= 1; unused by sigma-delta.
    pub pwm_period: usize,
    /// Time constant of the derivative's first-order low-pass [s]; 0 = unfiltered.
    pub derivative_filter: f64,
    /// Anti-windup bound on |integral of error| [rad s], > 0.
    pub integral_limit: f64,
    /// Errors smaller than this count as zero [rad], >= 0.
    pub dead_band: f64,
    /// Controller period [s]; must equal the env's control_dt.
    pub control_dt: f64,
    /// Setpoint shift [control steps past the next step's target]; 0 = the thesis's
    /// controller. The env must have at least that many preview entries.
    pub preview_steps: usize,
}

impl Default for ControllerSettings {
    fn default() -> Self {
        ControllerSettings {
            modulation: ModulationName::Pwm,
            pwm_period: 5,
            derivative_filter: 0.02,
            integral_limit: 1.0,
            dead_band: 0.0,
            control_dt: 0.01,
            preview_steps: 0,
        }
    }
}

/// (name, meaning with unit) of every field of `ControllerSettings`, in order.
pub const FIELD_DOCS: [(&str, &str); 7] = [
    (
        "modulation",
        "how duty cycles become valve states: \"pwm\" (over pwm_period control steps, the \
         thesis) or \"sigma_delta\"",
    ),
    ("pwm_period", "PWM period [control steps], >= 1"),
    (
        "derivative_filter",
        "time constant of the derivative's low-pass [s]; 0 = unfiltered",
    ),
    (
        "integral_limit",
        "anti-windup bound on |integral of error| [rad s], > 0",
    ),
    ("dead_band", "errors smaller than this count as zero [rad]"),
    (
        "control_dt",
        "controller period [s]; must equal the env's control_dt",
    ),
    (
        "preview_steps",
        "setpoint shift [control steps past the next step's target]; the env needs as many \
         preview entries",
    ),
];

impl ControllerSettings {
    /// Checks every field; the error names the field, the value and the range.
    pub fn validate(&self) -> Result<()> {
        self.pid_settings()?;
        self.preview()?;
        Ok(())
    }

    /// The settings a `PidMemory` acts with, validated.
    pub fn pid_settings(&self) -> Result<PidSettings> {
        let settings = PidSettings {
            control_dt: self.control_dt,
            modulation: Modulation::parse(self.modulation.as_str(), self.pwm_period)?,
            derivative_filter: self.derivative_filter,
            integral_limit: self.integral_limit,
            dead_band: self.dead_band,
        };
        settings.validate()?;
        Ok(settings)
    }

    /// The setpoint shift, validated.
    pub fn preview(&self) -> Result<Preview> {
        Preview::new(self.preview_steps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    crate::testing::field_docs_test!(ControllerSettings, FIELD_DOCS);

    #[test]
    fn the_defaults_are_the_thesis_controller_and_valid() {
        let settings = ControllerSettings::default();
        settings.validate().expect("the defaults are valid");
        assert_eq!(
            settings.pid_settings().expect("valid").modulation,
            Modulation::Pwm { period: 5 }
        );
    }

    /// A change of a default value, one case of a table of invalid values.
    type Change<T> = fn(&mut T);

    #[test]
    fn out_of_range_settings_are_named() {
        let cases: [(Change<ControllerSettings>, &str); 4] = [
            (|s| s.pwm_period = 0, "pwm_period"),
            (|s| s.integral_limit = 0.0, "integral_limit"),
            (|s| s.derivative_filter = f64::NAN, "derivative_filter"),
            (|s| s.preview_steps = 1 << 40, "preview_steps"),
        ];
        for (change, field) in cases {
            let mut settings = ControllerSettings::default();
            change(&mut settings);
            let message = settings.validate().expect_err("invalid").to_string();
            assert!(message.starts_with(field), "{message}");
        }
    }
}
