//! The observation's layout, defined once: which entry sits where, in what unit, and how it
//! is scaled. The env writes through these indices, the bindings export the table, and the
//! Python side (policies, evaluation, spaces, docs) reads it from there.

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
}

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

/// Every entry of an observation with `preview_steps` preview targets, in order; preview
/// entry k (1-based) is named `preview_k`.
pub fn layout(preview_steps: usize) -> Vec<ObservationEntry> {
    let base =
        BASE_ENTRIES.iter().map(
            |&(name, index, unit, scale, description)| ObservationEntry {
                name: name.to_string(),
                index,
                unit,
                scale,
                description,
            },
        );
    let preview = (1..=preview_steps).map(|k| ObservationEntry {
        name: format!("preview_{k}"),
        index: index::PREVIEW + k - 1,
        unit: "rad",
        scale: ANGLE_SCALE,
        description: "target k steps after the next step's target",
    });
    base.chain(preview).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_indices_are_the_positions_in_order() {
        let entries = layout(3);
        assert_eq!(entries.len(), OBSERVATION_BASE_SIZE + 3);
        for (position, entry) in entries.iter().enumerate() {
            assert_eq!(entry.index, position, "{}", entry.name);
        }
        assert_eq!(entries[index::PREVIEW + 2].name, "preview_3");
    }
}
