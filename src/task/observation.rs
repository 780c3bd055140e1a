//! The observation's layout, defined once: which entry sits where, in what unit, and how it
//! is scaled. The env writes through these indices, the bindings export the table, and the
//! Python side (policies, evaluation, spaces, docs) reads it from there.

use crate::physics::muscle::{
    BLADDER_MODULUS_RANGE, BRAID_ANGLE_RANGE, REST_LENGTH_RANGE, REST_RADIUS_RANGE,
    WALL_THICKNESS_RANGE,
};
use crate::physics::rig::{
    Rig, DAMPING_RANGE, INERTIA_RANGE, PRECONTRACTION_RANGE, PULLEY_RADIUS_RANGE,
    SONIC_CONDUCTANCE_RANGE, SUPPLY_PRESSURE_RANGE, VALVE_RATE_RANGE,
};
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

/// Where the rig entries start (`EnvConfig::observe_rig`): after the averages.
pub fn rig_start(config: &EnvConfig) -> usize {
    averages_start(config) + config.average_seconds.len() * AVERAGED.len()
}

/// Which rig entries an observation shows (`EnvConfig::observe_rig`, `observe_fitted_rig`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RigShown {
    pub builder: bool,
    pub fitted: bool,
}

impl RigShown {
    pub fn of(config: &EnvConfig) -> Self {
        RigShown {
            builder: config.observe_rig,
            fitted: config.observe_fitted_rig,
        }
    }
    /// The entries, in order: `RIG_ENTRIES` if `builder`, then `FITTED_RIG_ENTRIES` if
    /// `fitted`.
    pub fn entries(self) -> impl Iterator<Item = &'static RigEntry> {
        let builder: &'static [RigEntry] = if self.builder { &RIG_ENTRIES } else { &[] };
        let fitted: &'static [RigEntry] = if self.fitted {
            &FITTED_RIG_ENTRIES
        } else {
            &[]
        };
        builder.iter().chain(fitted)
    }
}

/// The rig entries of `config`'s observation, in order (`RigShown::entries`).
pub fn rig_entries(config: &EnvConfig) -> impl Iterator<Item = &'static RigEntry> {
    RigShown::of(config).entries()
}

/// Where the response entries start (`EnvConfig::observe_response`): after the rig entries.
pub fn response_start(config: &EnvConfig) -> usize {
    rig_start(config) + rig_entries(config).count()
}

/// Where the slack entries start (`EnvConfig::observe_slack`): after the response entries.
pub fn slack_start(config: &EnvConfig) -> usize {
    response_start(config)
        + if config.observe_response {
            RESPONSE_ENTRIES.len()
        } else {
            0
        }
}

/// The slack entries (`EnvConfig::observe_slack`), in order: (name, description). Scaled by
/// `PRESSURE_SCALE`, clamped to the pressure sensors' range (`PRESSURE_READ_RANGE`).
pub const SLACK_ENTRIES: [(&str, &str); 2] = [
    (
        "slack_pressure1",
        "muscle 1's slack pressure at the measured angle: below it its cord is slack",
    ),
    (
        "slack_pressure2",
        "muscle 2's slack pressure at the measured angle: below it its cord is slack",
    ),
];

/// Scale of the response entries [Pa/s]: the nominal rig's ramp rate (`Rig::fill_rate` and
/// `Rig::vent_rate` of `Rig::default()`), so that the nominal rig's ramp valves read +-1.
pub const PRESSURE_RATE_SCALE: f64 = 1.0e6;

/// Weight of the newest qualifying step in a response estimate (an exponential average over
/// the steps that qualify, not over time): about five steps of memory, enough to average the
/// sensor noise of a difference of two readings (2.8 kPa against the nominal 10 kPa a step)
/// while following the pressure-dependent flow of orifice valves.
pub const RESPONSE_SMOOTHING: f64 = 0.2;

/// The pressures [fraction of the supply] between which a step counts towards the fill
/// estimate (the reading before it below the upper fraction) and the vent estimate (above the
/// lower one): near the supply or the room the ramp model clamps, and the rate read there says
/// nothing of the valve.
pub const RESPONSE_WINDOW: (f64, f64) = (0.1, 0.9);

/// The response entries (`EnvConfig::observe_response`), in order: (name, description). Each
/// is a muscle's measured pressure rate [Pa/s] over the steps whose valve state qualifies.
pub const RESPONSE_ENTRIES: [(&str, &str); 4] = [
    (
        "response_fill1",
        "running estimate of muscle 1's measured pressure rate with its inlet alone open",
    ),
    (
        "response_vent1",
        "running estimate of muscle 1's measured pressure rate with its exhaust alone open",
    ),
    (
        "response_fill2",
        "running estimate of muscle 2's measured pressure rate with its inlet alone open",
    ),
    (
        "response_vent2",
        "running estimate of muscle 2's measured pressure rate with its exhaust alone open",
    ),
];

/// One rig parameter the observation can show (`EnvConfig::observe_rig`): its value is the
/// parameter over the nominal rig's (`Rig::default()`), the same reference for every env,
/// so one policy reads every rig alike.
pub struct RigEntry {
    pub name: &'static str,
    pub unit: &'static str,
    pub parameter: fn(&Rig) -> f64,
    /// The parameter's plausible range (MODEL.md section 9), which `Rig::geometry` enforces.
    pub range: (f64, f64),
}

/// The rig parameters a builder knows before the first valve switches: each muscle's
/// geometry, the pulley and precontraction, the arm's inertia, the supply pressure and the
/// valves' flow (datasheet or a fill test). Not shown: the bladder modulus, the joint damping
/// and the sensor noise, which take a model fit (`mckibben fit`) to know.
// One line per entry: a table reads better than rustfmt's blocks.
#[rustfmt::skip]
pub const RIG_ENTRIES: [RigEntry; 15] = [
    rig_entry("muscle1_rest_length", "m", |rig| rig.muscle1.rest_length, REST_LENGTH_RANGE),
    rig_entry("muscle1_rest_radius", "m", |rig| rig.muscle1.rest_radius, REST_RADIUS_RANGE),
    rig_entry("muscle1_wall_thickness", "m", |rig| rig.muscle1.wall_thickness, WALL_THICKNESS_RANGE),
    rig_entry("muscle1_rest_braid_angle", "rad", |rig| rig.muscle1.rest_braid_angle, BRAID_ANGLE_RANGE),
    rig_entry("muscle2_rest_length", "m", |rig| rig.muscle2.rest_length, REST_LENGTH_RANGE),
    rig_entry("muscle2_rest_radius", "m", |rig| rig.muscle2.rest_radius, REST_RADIUS_RANGE),
    rig_entry("muscle2_wall_thickness", "m", |rig| rig.muscle2.wall_thickness, WALL_THICKNESS_RANGE),
    rig_entry("muscle2_rest_braid_angle", "rad", |rig| rig.muscle2.rest_braid_angle, BRAID_ANGLE_RANGE),
    rig_entry("pulley_radius", "m", |rig| rig.pulley_radius, PULLEY_RADIUS_RANGE),
    rig_entry("precontraction", "-", |rig| rig.precontraction, PRECONTRACTION_RANGE),
    rig_entry("inertia", "kg m^2", |rig| rig.inertia, INERTIA_RANGE),
    rig_entry("supply_pressure", "Pa", |rig| rig.supply_pressure, SUPPLY_PRESSURE_RANGE),
    rig_entry("fill_rate", "Pa/s", |rig| rig.fill_rate, VALVE_RATE_RANGE),
    rig_entry("vent_rate", "Pa/s", |rig| rig.vent_rate, VALVE_RATE_RANGE),
    rig_entry("sonic_conductance", "m^3/(s Pa)", |rig| rig.sonic_conductance, SONIC_CONDUCTANCE_RANGE),
];

/// The rig parameters a fit of a recording gives (`mckibben fit`) and the parts do not tell:
/// each bladder's modulus (below a pressure that grows with it a muscle's cord goes slack) and
/// the joint's damping (`EnvConfig::observe_fitted_rig`). Not shown even so: the sensor noise.
#[rustfmt::skip]
pub const FITTED_RIG_ENTRIES: [RigEntry; 3] = [
    rig_entry("muscle1_bladder_modulus", "Pa", |rig| rig.muscle1.bladder_modulus, BLADDER_MODULUS_RANGE),
    rig_entry("muscle2_bladder_modulus", "Pa", |rig| rig.muscle2.bladder_modulus, BLADDER_MODULUS_RANGE),
    rig_entry("damping", "N m s/rad", |rig| rig.damping, DAMPING_RANGE),
];

const fn rig_entry(
    name: &'static str,
    unit: &'static str,
    parameter: fn(&Rig) -> f64,
    range: (f64, f64),
) -> RigEntry {
    RigEntry {
        name,
        unit,
        parameter,
        range,
    }
}

impl RigEntry {
    /// The nominal rig's value of the parameter: the entry's scale.
    pub fn scale(&self) -> f64 {
        (self.parameter)(&Rig::default())
    }
    /// The entry's value on `rig`: its parameter over the nominal one.
    pub fn value(&self, rig: &Rig) -> f64 {
        (self.parameter)(rig) / self.scale()
    }
}

// The observation's size is a property of its layout, so it lives here: `config` knows nothing
// of the layout, which reads `config` (one direction, no import circle).
impl EnvConfig {
    /// Entries of the observation: the base entries, the preview, the error integral, the
    /// averages, the rig entries and the response entries.
    pub fn observation_size(&self) -> usize {
        slack_start(self)
            + if self.observe_slack {
                SLACK_ENTRIES.len()
            } else {
                0
            }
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

/// The entries of a table of (name, description) from index `first` on, all in one unit and
/// scale [unit, physical quantity per value] and within the same bounds.
fn named_entries(
    table: &'static [(&'static str, &'static str)],
    first: usize,
    (unit, scale): (&'static str, f64),
    (low, high): (f32, f32),
) -> impl Iterator<Item = ObservationEntry> {
    table
        .iter()
        .enumerate()
        .map(move |(k, &(name, description))| ObservationEntry {
            name: name.to_string(),
            index: first + k,
            unit,
            scale,
            description,
            low,
            high,
        })
}

/// Every entry of `config`'s observation, in order: the base entries, `preview_steps` preview
/// targets (entry k, 1-based, named `preview_k`), the error integral's entry when `config` has
/// one, for each time constant T of `average_seconds` the averages of the `AVERAGED`
/// entries (named `<entry>_average_<T>s`, in the entry's unit and scale), with
/// `observe_rig` the `RIG_ENTRIES` (named `rig_<parameter>`), and with `observe_response`
/// the `RESPONSE_ENTRIES`.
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
    let rig_first = rig_start(config);
    let rig = rig_entries(config).enumerate().map(move |(k, entry)| {
        let scale = entry.scale();
        ObservationEntry {
            name: format!("rig_{}", entry.name),
            index: rig_first + k,
            unit: entry.unit,
            scale,
            description: "the episode's rig parameter over the nominal rig's (observe_rig, \
                              observe_fitted_rig)",
            low: ((entry.range.0 / scale) as f32).next_down(),
            high: ((entry.range.1 / scale) as f32).next_up(),
        }
    });
    // A running average of rates between two readings within PRESSURE_READ_RANGE.
    let span = PRESSURE_READ_RANGE.1 - PRESSURE_READ_RANGE.0;
    let rate_bounds = symmetric(span / config.control_dt, PRESSURE_RATE_SCALE);
    let response = named_entries(
        if config.observe_response {
            &RESPONSE_ENTRIES
        } else {
            &[]
        },
        response_start(config),
        ("Pa/s", PRESSURE_RATE_SCALE),
        rate_bounds,
    );
    let slack = named_entries(
        if config.observe_slack {
            &SLACK_ENTRIES
        } else {
            &[]
        },
        slack_start(config),
        ("Pa", PRESSURE_SCALE),
        base_bounds(index::MEASURED_PRESSURE1, config),
    );
    base.chain(preview)
        .chain(integral)
        .chain(averages)
        .chain(rig)
        .chain(response)
        .chain(slack)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::config_with_every_block;

    #[test]
    fn layout_indices_are_the_positions_in_order() {
        let config = config_with_every_block();
        let entries = layout(&config);
        assert_eq!(entries.len(), config.observation_size());
        assert_eq!(
            entries.len(),
            OBSERVATION_BASE_SIZE
                + 3
                + 1
                + 2 * AVERAGED.len()
                + RIG_ENTRIES.len()
                + FITTED_RIG_ENTRIES.len()
                + RESPONSE_ENTRIES.len()
                + SLACK_ENTRIES.len()
        );
        for (position, entry) in entries.iter().enumerate() {
            assert_eq!(entry.index, position, "{}", entry.name);
        }
        assert_eq!(entries[index::PREVIEW + 2].name, "preview_3");
        assert_eq!(entries[index::error_integral(3)].name, "error_integral");
        let without = EnvConfig {
            error_integral_seconds: 0.0,
            ..config
        };
        assert_eq!(layout(&without).len(), entries.len() - 1);
    }

    #[test]
    fn averages_follow_the_integral_one_block_per_time_constant() {
        let config = config_with_every_block();
        let entries = layout(&config);
        let first = averages_start(&config);
        assert_eq!(first, index::error_integral(3) + 1);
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

    #[test]
    fn rig_entries_follow_the_averages_and_bound_every_plausible_rig() {
        let config = config_with_every_block();
        let entries = layout(&config);
        let first = rig_start(&config);
        assert_eq!(first, averages_start(&config) + 2 * AVERAGED.len());
        let tables: Vec<&RigEntry> = RIG_ENTRIES.iter().chain(&FITTED_RIG_ENTRIES).collect();
        assert_eq!(response_start(&config), first + tables.len());
        for (k, entry) in entries[first..response_start(&config)].iter().enumerate() {
            assert_eq!(entry.index, first + k);
            assert_eq!(entry.name, format!("rig_{}", tables[k].name));
            // The nominal rig reads 1, inside the bounds; the bounds are the plausible range.
            assert!(entry.low < 1.0 && 1.0 < entry.high, "{}", entry.name);
            let (low, high) = tables[k].range;
            assert!((entry.low as f64) <= low / entry.scale, "{}", entry.name);
            assert!((entry.high as f64) >= high / entry.scale, "{}", entry.name);
        }
        assert_eq!(entries[first + 2].name, "rig_muscle1_wall_thickness");
        assert_eq!(entries[first + 2].scale, 0.001);
        let fitted = first + RIG_ENTRIES.len();
        assert_eq!(entries[fitted].name, "rig_muscle1_bladder_modulus");
        assert_eq!(entries[fitted + 2].name, "rig_damping");
        // Either table alone, at the same place.
        let fitted_only = EnvConfig {
            observe_rig: false,
            ..config.clone()
        };
        assert_eq!(
            layout(&fitted_only)[first].name,
            "rig_muscle1_bladder_modulus"
        );
        let builder_only = EnvConfig {
            observe_fitted_rig: false,
            ..config.clone()
        };
        assert_eq!(response_start(&builder_only), first + RIG_ENTRIES.len());
        let without = EnvConfig {
            observe_rig: false,
            observe_fitted_rig: false,
            observe_response: false,
            observe_slack: false,
            ..config
        };
        assert_eq!(layout(&without).len(), first);
    }

    #[test]
    fn response_entries_follow_the_rig_and_bound_any_rate_the_sensors_can_read() {
        let config = config_with_every_block();
        let entries = layout(&config);
        let first = response_start(&config);
        assert_eq!(slack_start(&config), first + RESPONSE_ENTRIES.len());
        let names: Vec<&str> = entries[first..slack_start(&config)]
            .iter()
            .map(|e| e.name.as_str())
            .collect();
        assert_eq!(
            names,
            [
                "response_fill1",
                "response_vent1",
                "response_fill2",
                "response_vent2"
            ]
        );
        // The nominal rig's ramp rates read +-1; the bounds hold a jump across the whole
        // reading range in one step.
        assert_eq!(PRESSURE_RATE_SCALE, Rig::default().fill_rate);
        assert_eq!(PRESSURE_RATE_SCALE, Rig::default().vent_rate);
        let span = (PRESSURE_READ_RANGE.1 - PRESSURE_READ_RANGE.0) / config.control_dt;
        for entry in &entries[first..slack_start(&config)] {
            assert_eq!((entry.unit, entry.scale), ("Pa/s", PRESSURE_RATE_SCALE));
            assert!(f64::from(entry.high) >= span / PRESSURE_RATE_SCALE);
            assert_eq!(entry.low, -entry.high);
        }
        // Without the rig entries the response entries follow the averages.
        let without_rig = EnvConfig {
            observe_rig: false,
            observe_fitted_rig: false,
            ..config.clone()
        };
        assert_eq!(response_start(&without_rig), rig_start(&without_rig));
        assert_eq!(
            layout(&without_rig).len(),
            entries.len() - RIG_ENTRIES.len() - FITTED_RIG_ENTRIES.len()
        );
        let without = EnvConfig {
            observe_response: false,
            ..config
        };
        assert_eq!(
            layout(&without).len(),
            entries.len() - RESPONSE_ENTRIES.len()
        );
    }

    #[test]
    fn slack_entries_close_the_layout_in_the_pressures_scale_and_bounds() {
        let config = config_with_every_block();
        let entries = layout(&config);
        let first = slack_start(&config);
        assert_eq!(entries.len(), first + SLACK_ENTRIES.len());
        let pressure = &entries[index::MEASURED_PRESSURE1];
        for (k, entry) in entries[first..].iter().enumerate() {
            assert_eq!(entry.name, format!("slack_pressure{}", k + 1));
            assert_eq!((entry.unit, entry.scale), ("Pa", PRESSURE_SCALE));
            assert_eq!((entry.low, entry.high), (pressure.low, pressure.high));
        }
        let without = EnvConfig {
            observe_slack: false,
            ..config
        };
        assert_eq!(layout(&without).len(), first);
    }
}
