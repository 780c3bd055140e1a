//! The observation pipeline: what turns raw readings (the measured angle and pressures), the
//! valve states last applied and the targets ahead into one observation in the layout of
//! `task::observation`, with its memory (the velocity filter, the error integral, the moving
//! averages, the response estimates), the rig entries and the slack pressures. The env observes
//! through it, and so does an exported controller on a rig (`deploy::Controller`), so that both
//! see exactly the same numbers.

use crate::physics::rig::{Joint, RigGeometry};
use crate::physics::sensor::{Measurement, PRESSURE_READ_RANGE};
use crate::physics::valve::Valves;
use crate::task::config::EnvConfig;
use crate::task::observation::{
    averages_start, index, response_start, rig_start, slack_start, RigShown, ANGLE_SCALE, AVERAGED,
    ERROR_INTEGRAL_SCALE, OBSERVATION_BASE_SIZE, PRESSURE_RATE_SCALE, PRESSURE_SCALE,
    RESPONSE_SMOOTHING, RESPONSE_WINDOW, VELOCITY_SCALE, VELOCITY_SMOOTHING,
};

/// The response estimates' memory (`EnvConfig::observe_response`): what a step needs from the
/// one before it to read how the pressures answered the valves.
#[derive(Debug, Clone, PartialEq)]
struct Response {
    /// The supply pressure [Pa] of the rig driven, which bounds `RESPONSE_WINDOW`.
    supply_pressure: f64,
    /// The measured pressures [Pa] of the last observation.
    previous_pressures: [f64; 2],
    /// The valves applied in the step before the last (at the start, the resting state).
    previous_valves: Valves,
    /// Fill 1, vent 1, fill 2, vent 2 [Pa/s], in `observation::RESPONSE_ENTRIES`' order.
    estimates: [f64; 4],
    /// Whether each estimate has counted a step yet (the first one sets it).
    counted: [bool; 4],
}

impl Response {
    /// The estimates before any step counts: the nominal rig's ramp rates, +-`PRESSURE_RATE_SCALE`.
    const PRIOR: [f64; 4] = [
        PRESSURE_RATE_SCALE,
        -PRESSURE_RATE_SCALE,
        PRESSURE_RATE_SCALE,
        -PRESSURE_RATE_SCALE,
    ];

    fn start(&mut self, reading: &Measurement, valves: Valves) {
        self.previous_pressures = [reading.pressure1, reading.pressure2];
        self.previous_valves = valves;
        self.estimates = Self::PRIOR;
        self.counted = [false; 4];
    }

    /// Counts the step that applied `valves` and ended with `reading`, `control_dt` [s] long.
    /// A muscle's step counts towards its fill (vent) estimate when its inlet (exhaust) alone
    /// was open in it and in the step before, so that a valve's opening delay and a reading's
    /// latency do not reach the estimate, and the pressure before it was inside
    /// `RESPONSE_WINDOW`.
    fn count(&mut self, reading: &Measurement, valves: Valves, control_dt: f64) {
        let pressures = [reading.pressure1, reading.pressure2];
        let (low, high) = RESPONSE_WINDOW;
        for (muscle, (&now, &before)) in pressures.iter().zip(&self.previous_pressures).enumerate()
        {
            let (inlet, exhaust) = (valves.inlet(muscle), valves.exhaust(muscle));
            let held = inlet == self.previous_valves.inlet(muscle)
                && exhaust == self.previous_valves.exhaust(muscle);
            let rate = (now - before) / control_dt;
            let slot = if inlet && !exhaust && before < high * self.supply_pressure {
                2 * muscle
            } else if exhaust && !inlet && before > low * self.supply_pressure {
                2 * muscle + 1
            } else {
                continue;
            };
            if !held || !rate.is_finite() {
                continue;
            }
            let estimate = &mut self.estimates[slot];
            *estimate = if self.counted[slot] {
                *estimate + RESPONSE_SMOOTHING * (rate - *estimate)
            } else {
                rate
            };
            self.counted[slot] = true;
        }
        self.previous_pressures = pressures;
        self.previous_valves = valves;
    }
}

/// The pipeline's settings and memory for one episode at a time.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationPipeline {
    /// Seconds between readings [s] (`EnvConfig::control_dt`).
    control_dt: f64,
    /// Targets after the next one in the observation (`EnvConfig::preview_steps`).
    preview_steps: usize,
    /// Where the error integral sits, when the observation has one.
    integral_index: Option<usize>,
    /// Where the averages and the rig entries start.
    averages_start: usize,
    rig_start: usize,
    /// Entries of one observation.
    size: usize,
    previous_angle: f64,
    velocity: f64,
    /// Leaky integral of (target - measured angle) [rad s] (`EnvConfig::error_integral_seconds`).
    error_integral: f64,
    /// Its factor per control step, `exp(-control_dt / error_integral_seconds)`.
    error_integral_decay: f64,
    /// The observation's moving averages (`EnvConfig::average_seconds`), in its order and scale.
    averages: Vec<f64>,
    /// Their weights of the newest value, `EnvConfig::average_weights`.
    average_weights: Vec<f64>,
    /// The rig entries the observation shows.
    rig_shown: RigShown,
    /// Their values on the rig driven (`set_rig`).
    rig_values: Vec<f64>,
    /// Where the response entries start, and their memory (`EnvConfig::observe_response`).
    response_start: usize,
    response: Option<Response>,
    /// Where the slack entries start, and the joint of the rig driven whose force law gives
    /// them (`EnvConfig::observe_slack`; `None` without it or before `set_rig`).
    slack_start: usize,
    observe_slack: bool,
    joint: Option<Joint>,
}

impl ObservationPipeline {
    /// The pipeline of `config`'s observation (which `EnvConfig::validate` has checked).
    pub fn new(config: &EnvConfig) -> Self {
        ObservationPipeline {
            control_dt: config.control_dt,
            preview_steps: config.preview_steps,
            integral_index: config
                .has_error_integral()
                .then(|| index::error_integral(config.preview_steps)),
            averages_start: averages_start(config),
            rig_start: rig_start(config),
            size: config.observation_size(),
            previous_angle: 0.0,
            velocity: 0.0,
            error_integral: 0.0,
            error_integral_decay: config.error_integral_decay(),
            averages: vec![0.0; config.average_seconds.len() * AVERAGED.len()],
            average_weights: config.average_weights(),
            rig_shown: RigShown::of(config),
            rig_values: Vec::new(),
            response_start: response_start(config),
            response: config.observe_response.then(|| Response {
                supply_pressure: config.rig.supply_pressure,
                previous_pressures: [0.0; 2],
                previous_valves: Valves::default(),
                estimates: Response::PRIOR,
                counted: [false; 4],
            }),
            slack_start: slack_start(config),
            observe_slack: config.observe_slack,
            joint: None,
        }
    }

    /// Entries of one observation.
    pub fn size(&self) -> usize {
        self.size
    }
    /// Targets an observation needs, the next one and the preview: `targets` passed to
    /// `start` and `observe` must hold at least this many.
    pub fn targets_needed(&self) -> usize {
        1 + self.preview_steps
    }

    /// Shows the rig of `geometry` (a validated rig, `Rig::geometry`) in the rig entries from
    /// here on, bounds the response estimates' window by its supply pressure, and computes the
    /// slack pressures on its joint.
    pub fn set_rig(&mut self, geometry: &RigGeometry) {
        let rig = &geometry.rig;
        self.rig_values = self
            .rig_shown
            .entries()
            .map(|entry| entry.value(rig))
            .collect();
        if let Some(response) = &mut self.response {
            response.supply_pressure = rig.supply_pressure;
        }
        if self.observe_slack {
            self.joint = Some(geometry.joint);
        }
    }

    /// An episode's first observation from its first `reading`, with `valves` the state the
    /// valves rest in and `targets` the next step's target followed by the preview.
    pub fn start(
        &mut self,
        reading: &Measurement,
        valves: Valves,
        targets: &[f64],
        observation: &mut [f32],
    ) {
        self.previous_angle = reading.angle;
        self.velocity = 0.0;
        self.error_integral = 0.0;
        if let Some(response) = &mut self.response {
            response.start(reading, valves);
        }
        let values = self.base_values(reading, valves, targets[0]);
        self.update_averages(&values, true);
        self.write(reading, &values, targets, observation);
    }

    /// Moves the velocity filter and the error integral on by the step that ended with
    /// `reading`, which tracked `tracked_target` (the previous observation's next target).
    pub fn track(&mut self, reading: &Measurement, tracked_target: f64) {
        let raw_velocity = (reading.angle - self.previous_angle) / self.control_dt;
        self.velocity += VELOCITY_SMOOTHING * (raw_velocity - self.velocity);
        self.previous_angle = reading.angle;
        self.error_integral = self.error_integral * self.error_integral_decay
            + self.control_dt * (tracked_target - reading.angle);
    }

    /// The observation after a step (`track` called first, unless the step's state was
    /// unphysical), from its `reading`, the `valves` it applied and the `targets` ahead.
    pub fn observe(
        &mut self,
        reading: &Measurement,
        valves: Valves,
        targets: &[f64],
        observation: &mut [f32],
    ) {
        if let Some(response) = &mut self.response {
            response.count(reading, valves, self.control_dt);
        }
        let values = self.base_values(reading, valves, targets[0]);
        self.update_averages(&values, false);
        self.write(reading, &values, targets, observation);
    }

    /// The base entries of the observation (before the preview), scaled, in f64.
    fn base_values(
        &self,
        reading: &Measurement,
        valves: Valves,
        next_target: f64,
    ) -> [f64; OBSERVATION_BASE_SIZE] {
        let mut values = [0.0; OBSERVATION_BASE_SIZE];
        values[index::MEASURED_ANGLE] = reading.angle / ANGLE_SCALE;
        values[index::TARGET] = next_target / ANGLE_SCALE;
        values[index::ERROR] = (next_target - reading.angle) / ANGLE_SCALE;
        values[index::VELOCITY] = self.velocity / VELOCITY_SCALE;
        values[index::MEASURED_PRESSURE1] = reading.pressure1 / PRESSURE_SCALE;
        values[index::MEASURED_PRESSURE2] = reading.pressure2 / PRESSURE_SCALE;
        for (i, open) in valves.0.iter().enumerate() {
            values[index::VALVES + i] = if *open { 1.0 } else { 0.0 };
        }
        values
    }

    /// Moves each average towards its entry's new value in `values` (`base_values`); `start`
    /// sets it to the value (an episode's first observation).
    fn update_averages(&mut self, values: &[f64; OBSERVATION_BASE_SIZE], start: bool) {
        let count = AVERAGED.len();
        for (k, &weight) in self.average_weights.iter().enumerate() {
            for (j, &entry) in AVERAGED.iter().enumerate() {
                let average = &mut self.averages[k * count + j];
                let value = values[entry];
                *average = if start {
                    value
                } else {
                    *average + weight * (value - *average)
                };
            }
        }
    }

    /// Writes the observation after `reading` (whose angle the slack entries are at), its base
    /// entries from `values` (`base_values`, computed once per step for the averages and the
    /// observation).
    fn write(
        &self,
        reading: &Measurement,
        values: &[f64; OBSERVATION_BASE_SIZE],
        targets: &[f64],
        observation: &mut [f32],
    ) {
        // A non-finite measurement is written as 0 so that no NaN reaches a learner.
        let finite = |value: f64| if value.is_finite() { value as f32 } else { 0.0 };
        for (slot, &value) in observation.iter_mut().zip(values) {
            *slot = finite(value);
        }
        for k in 0..self.preview_steps {
            observation[index::PREVIEW + k] = (targets[1 + k] / ANGLE_SCALE) as f32;
        }
        if let Some(position) = self.integral_index {
            observation[position] = finite(self.error_integral / ERROR_INTEGRAL_SCALE);
        }
        for (slot, &average) in observation[self.averages_start..]
            .iter_mut()
            .zip(&self.averages)
        {
            *slot = finite(average);
        }
        for (slot, &value) in observation[self.rig_start..]
            .iter_mut()
            .zip(&self.rig_values)
        {
            *slot = value as f32;
        }
        if let Some(response) = &self.response {
            for (slot, &estimate) in observation[self.response_start..]
                .iter_mut()
                .zip(&response.estimates)
            {
                *slot = (estimate / PRESSURE_RATE_SCALE) as f32;
            }
        }
        if let Some(joint) = &self.joint {
            let (slack1, slack2) = joint.slack_pressures(reading.angle);
            let (low, high) = PRESSURE_READ_RANGE;
            for (k, slack) in [slack1, slack2].into_iter().enumerate() {
                // Near the braid's limit length the force per pascal nears 0 and the quotient
                // grows without bound: the sensors' range bounds it, as it bounds the readings.
                observation[self.slack_start + k] = finite(slack.clamp(low, high) / PRESSURE_SCALE);
            }
        }
    }
}
