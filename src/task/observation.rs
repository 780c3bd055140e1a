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

/// The base entries that `EnvConfig::average_seconds` averages: every measured quantity and the
/// valve states (not the target, which the preview already shows ahead).
pub const AVERAGED: [usize; 9] = [
    index::MEASURED_ANGLE,
    index::ERROR,
    index::VELOCITY,
    index::MEASURED_PRESSURE1,
    index::MEASURED_PRESSURE2,
    index::VALVES,
    index::VALVES + 1,
    index::VALVES + 2,
    index::VALVES + 3,
];

/// Where the averages start: after the preview and the error integral. Entry `averages_start +
/// k * AVERAGED.len() + j` is `AVERAGED[j]`'s average with time constant `average_seconds[k]`.
pub fn averages_start(config: &EnvConfig) -> usize {
    index::error_integral(config.preview_steps) + usize::from(config.has_error_integral())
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
/// targets (entry k, 1-based, named `preview_k`), the error integral's entry when `config` has
/// one, and for each time constant T of `average_seconds` the averages of the `AVERAGED`
/// entries (named `<entry>_average_<T>s`, in the entry's unit and scale).
pub fn layout(config: &EnvConfig) -> Vec<ObservationEntry> {
    let base_entry = |&(name, index, unit, scale, description): &(
        &'static str,
        usize,
        &'static str,
        f64,
        &'static str,
    )| {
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
    };
    let base = BASE_ENTRIES.iter().map(base_entry);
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
    let start = averages_start(config);
    let averages = config
        .average_seconds
        .iter()
        .enumerate()
        .flat_map(|(k, seconds)| {
            AVERAGED.iter().enumerate().map(move |(j, &averaged)| {
                // An average of values within the entry's bounds stays within them.
                let entry = base_entry(&BASE_ENTRIES[averaged]);
                ObservationEntry {
                    name: format!("{}_average_{seconds}s", entry.name),
                    index: start + k * AVERAGED.len() + j,
                    description: "exponential moving average of the entry, forgetting with \
                                  the time constant in its name (average_seconds)",
                    ..entry
                }
            })
        });
    base.chain(preview)
        .chain(integral)
        .chain(averages)
        .collect()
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

    #[test]
    fn averages_follow_the_integral_one_block_per_time_constant() {
        let config = EnvConfig {
            preview_steps: 2,
            error_integral_seconds: 2.0,
            average_seconds: vec![0.1, 1.0],
            ..EnvConfig::default()
        };
        let entries = layout(&config);
        assert_eq!(entries.len(), config.observation_size());
        assert_eq!(
            entries.len(),
            OBSERVATION_BASE_SIZE + 2 + 1 + 2 * AVERAGED.len()
        );
        for (position, entry) in entries.iter().enumerate() {
            assert_eq!(entry.index, position, "{}", entry.name);
        }
        let first = averages_start(&config);
        assert_eq!(first, index::error_integral(2) + 1);
        assert_eq!(entries[first].name, "measured_angle_average_0.1s");
        assert_eq!(
            entries[first + AVERAGED.len()].name,
            "measured_angle_average_1s"
        );
        let last = &entries[first + 2 * AVERAGED.len() - 1];
        assert_eq!(last.name, "exhaust2_average_1s");
        assert_eq!((last.low, last.high), (0.0, 1.0));
        assert!(
            last.description.starts_with("exponential moving average"),
            "{}",
            last.description
        );
        let pressure = &entries[first + 3];
        assert_eq!(pressure.name, "measured_pressure1_average_0.1s");
        assert_eq!(pressure.scale, PRESSURE_SCALE);
        let base = &entries[index::MEASURED_PRESSURE1];
        assert_eq!((pressure.low, pressure.high), (base.low, base.high));
    }
}
