//! The observation's layout, defined once: which entry sits where, in what unit, and how it
//! is scaled. The env writes through these indices, the bindings export the table, and the
//! Python side (policies, evaluation, spaces, docs) reads it from there.

use crate::physics::sensor::{ANGLE_READ_LIMIT, PRESSURE_READ_RANGE};
use crate::task::config::EnvConfig;
use crate::task::target::MAX_TARGET_ANGLE;

/// Observation scales, fixed so that one policy reads every rig alike.
pub const ANGLE_SCALE: f64 = 0.5; // [rad]
pub const VELOCITY_SCALE: f64 = 5.0; // [rad/s]
pub const PRESSURE_SCALE: f64 = 500e3; // [Pa]

/// Weight of the newest finite difference in the velocity estimate (first-order low-pass):
/// `velocity += VELOCITY_SMOOTHING * (raw difference - velocity)`.
pub const VELOCITY_SMOOTHING: f64 = 0.5;

/// Where each entry sits in the observation vector.
pub mod index {
    pub const MEASURED_ANGLE: usize = 0;
    pub const TARGET: usize = 1;
    pub const ERROR: usize = 2;
    pub const VELOCITY: usize = 3;
    pub const MEASURED_PRESSURE1: usize = 4;
    pub const MEASURED_PRESSURE2: usize = 5;
    /// The four valve states applied in the last step, in action order.
    pub const VALVES: usize = 6;
    /// The target preview: entry `PREVIEW + k` is the target `k + 1` steps after `TARGET`'s.
    pub const PREVIEW: usize = 10;

    /// The error integral, when the env has one (`EnvConfig::error_integral_seconds` > 0): the
    /// entry after the preview's.
    pub const fn error_integral(preview_steps: usize) -> usize {
        PREVIEW + preview_steps
    }
}

/// Scale of the error integral [rad s]: an offset of `ANGLE_SCALE` held for one second.
pub const ERROR_INTEGRAL_SCALE: f64 = ANGLE_SCALE * 1.0;

/// Entries before the optional target preview.
pub const OBSERVATION_BASE_SIZE: usize = index::PREVIEW;

/// One entry of the observation: `value = physical quantity / scale`.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationEntry {
    pub name: String,
    pub index: usize,
    /// Unit of the physical quantity before scaling.
    pub unit: &'static str,
    /// The physical quantity is `value * scale`.
    pub scale: f64,
    pub description: &'static str,
    /// Bounds of the entry's value (not the physical quantity): every observation lies within
    /// them, because the sensors saturate (`physics::sensor`) and targets are validated to
    /// +-`MAX_TARGET_ANGLE`. Widened by one float32 step so that rounding stays inside.
    pub low: f32,
    pub high: f32,
}

/// Bounds of a value in `[-limit, limit] / scale`, as float32 with a step of margin.
fn symmetric(limit: f64, scale: f64) -> (f32, f32) {
    let high = ((limit / scale) as f32).next_up();
    (-high, high)
}

/// The entries before the preview: (name, index, unit, scale, description).
const BASE_ENTRIES: [(&str, usize, &str, f64, &str); OBSERVATION_BASE_SIZE] = [
    (
        "measured_angle",
        index::MEASURED_ANGLE,
        "rad",
        ANGLE_SCALE,
        "measured joint angle",
    ),
    (
        "target",
        index::TARGET,
        "rad",
        ANGLE_SCALE,
        "target angle for the next step",
    ),
    (
        "error",
        index::ERROR,
        "rad",
        ANGLE_SCALE,
        "target - measured angle",
    ),
    (
        "velocity",
        index::VELOCITY,
        "rad/s",
        VELOCITY_SCALE,
        "angular velocity estimate: low-pass filtered finite difference of measured angles",
    ),
    (
        "measured_pressure1",
        index::MEASURED_PRESSURE1,
        "Pa",
        PRESSURE_SCALE,
        "measured gauge pressure of muscle 1",
    ),
    (
        "measured_pressure2",
        index::MEASURED_PRESSURE2,
        "Pa",
        PRESSURE_SCALE,
        "measured gauge pressure of muscle 2",
    ),
    (
        "inlet1",
        index::VALVES,
        "-",
        1.0,
        "inlet 1 open in the last step (1) or shut (0)",
    ),
    (
        "exhaust1",
        index::VALVES + 1,
        "-",
        1.0,
        "exhaust 1 open in the last step",
    ),
    (
        "inlet2",
        index::VALVES + 2,
        "-",
        1.0,
        "inlet 2 open in the last step",
    ),
    (
        "exhaust2",
        index::VALVES + 3,
        "-",
        1.0,
        "exhaust 2 open in the last step",
    ),
];

/// Bounds of base entry `index` under `config` (see `ObservationEntry::low`).
fn base_bounds(index: usize, config: &EnvConfig) -> (f32, f32) {
    match index {
        index::MEASURED_ANGLE => symmetric(ANGLE_READ_LIMIT, ANGLE_SCALE),
        index::TARGET => symmetric(MAX_TARGET_ANGLE, ANGLE_SCALE),
        index::ERROR => symmetric(MAX_TARGET_ANGLE + ANGLE_READ_LIMIT, ANGLE_SCALE),
        // A low-pass filter of differences of readings within +-ANGLE_READ_LIMIT.
        index::VELOCITY => symmetric(2.0 * ANGLE_READ_LIMIT / config.control_dt, VELOCITY_SCALE),
        index::MEASURED_PRESSURE1 | index::MEASURED_PRESSURE2 => (
            ((PRESSURE_READ_RANGE.0 / PRESSURE_SCALE) as f32).next_down(),
            ((PRESSURE_READ_RANGE.1 / PRESSURE_SCALE) as f32).next_up(),
        ),
        _ => (0.0, 1.0),
    }
}

/// Every entry of `config`'s observation, in order: the base entries, `preview_steps` preview
/// targets (entry k, 1-based, named `preview_k`), and the error integral's entry when
/// `config` has one.
pub fn layout(config: &EnvConfig) -> Vec<ObservationEntry> {
    let base = BASE_ENTRIES
        .iter()
        .map(|&(name, index, unit, scale, description)| {
            let (low, high) = base_bounds(index, config);
            ObservationEntry {
                name: name.to_string(),
                index,
                unit,
                scale,
                description,
                low,
                high,
            }
        });
    let (target_low, target_high) = symmetric(MAX_TARGET_ANGLE, ANGLE_SCALE);
    let preview = (1..=config.preview_steps).map(|k| ObservationEntry {
        name: format!("preview_{k}"),
        index: index::PREVIEW + k - 1,
        unit: "rad",
        scale: ANGLE_SCALE,
        description: "target k steps after the next step's target",
        low: target_low,
        high: target_high,
    });
    let integral = config.has_error_integral().then(|| {
        // |integral| <= max |error| * control_dt * (1 + decay + decay^2 + ...).
        let decay = config.error_integral_decay();
        let limit = (MAX_TARGET_ANGLE + ANGLE_READ_LIMIT) * config.control_dt / (1.0 - decay);
        let (low, high) = symmetric(limit, ERROR_INTEGRAL_SCALE);
        ObservationEntry {
            name: "error_integral".to_string(),
            index: index::error_integral(config.preview_steps),
            unit: "rad s",
            scale: ERROR_INTEGRAL_SCALE,
            description: "leaky integral of (target - measured angle) over the episode, \
                          forgetting with the time constant error_integral_seconds",
            low,
            high,
        }
    });
    base.chain(preview).chain(integral).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_indices_are_the_positions_in_order() {
        let config = EnvConfig {
            preview_steps: 3,
            error_integral_seconds: 2.0,
            ..EnvConfig::default()
        };
        let entries = layout(&config);
        assert_eq!(entries.len(), config.observation_size());
        for (position, entry) in entries.iter().enumerate() {
            assert_eq!(entry.index, position, "{}", entry.name);
        }
        assert_eq!(entries[index::PREVIEW + 2].name, "preview_3");
        assert_eq!(entries[index::error_integral(3)].name, "error_integral");
        let without = EnvConfig {
            error_integral_seconds: 0.0,
            ..config
        };
        assert_eq!(layout(&without).len(), OBSERVATION_BASE_SIZE + 3);
    }
}
