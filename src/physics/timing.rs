//! Sim-to-real timing effects (docs/MODEL.md section "Sensor latency and command delay"): a
//! controller on a rig reads sensors that are some periods old, and its valve command reaches
//! the valves some time after the period starts, by an amount that varies from period to
//! period. Off by default: the model of ../shared/MODEL.md has neither.

use crate::error::{Error, Result};
use crate::physics::sensor::Measurement;
use crate::physics::valve::ValveModel;
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Longest sensor latency [control steps]: bounds the delay line's memory.
pub const MAX_SENSOR_LATENCY_STEPS: usize = 1000;

/// When readings and commands take effect. All zero (the default): readings of this period,
/// commands at its start, and no random number drawn.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Delays {
    /// The measured angle and pressures a controller sees (with their noise and quantisation)
    /// are those of this many control periods ago; an episode starts with all of them equal to
    /// its first reading. 0 to `MAX_SENSOR_LATENCY_STEPS`.
    pub sensor_latency_steps: usize,
    /// Time from the start of a control period to its valve command reaching the valves [s]:
    /// until then the previous command holds. Added to the orifice model's `Rig.valve_delay`.
    pub command_delay: f64,
    /// Largest random extra of the command delay [s]: each control period adds a uniform draw
    /// in [0, command_jitter] from the episode's sensor generator, as a controller whose loop
    /// is not exactly periodic would.
    pub command_jitter: f64,
}

impl Delays {
    /// Checks the fields for a control period of `control_dt` [s] under `valve_model` with
    /// the rig's `valve_delay` [s]: the valves must switch within the period, so
    /// `valve_delay` (orifice model) + `command_delay` + `command_jitter` < `control_dt` when
    /// either of the last two is set.
    pub fn validate(
        &self,
        control_dt: f64,
        valve_model: ValveModel,
        valve_delay: f64,
    ) -> Result<()> {
        if self.sensor_latency_steps > MAX_SENSOR_LATENCY_STEPS {
            return Err(Error::parameter(
                "delays.sensor_latency_steps",
                self.sensor_latency_steps,
                format!("in [0, {MAX_SENSOR_LATENCY_STEPS}] control steps"),
            ));
        }
        // The valves' own dead time, which only the orifice model has, and how a message names it.
        let (dead_time, dead_time_text) = match valve_model {
            ValveModel::Orifice => (valve_delay, format!(" - Rig.valve_delay = {valve_delay}")),
            ValveModel::Ramp => (0.0, String::new()),
        };
        let jitter = self.command_jitter;
        if !(jitter.is_finite()
            && jitter >= 0.0
            && (jitter == 0.0 || dead_time + jitter < control_dt))
        {
            return Err(Error::parameter(
                "delays.command_jitter",
                jitter,
                format!("finite, >= 0 and < control_dt = {control_dt}{dead_time_text} s"),
            ));
        }
        let delay = self.command_delay;
        let total = dead_time + delay + jitter;
        if !(delay.is_finite() && delay >= 0.0 && (delay + jitter == 0.0 || total < control_dt)) {
            return Err(Error::parameter(
                "delays.command_delay",
                delay,
                format!(
                    "finite, >= 0 and < control_dt = {control_dt}{dead_time_text} - \
                     delays.command_jitter = {jitter} s"
                ),
            ));
        }
        Ok(())
    }

    /// This control period's command delay [s]: `command_delay` plus a uniform draw in
    /// [0, `command_jitter`] from `rng`; without jitter nothing is drawn.
    #[inline]
    pub fn draw_command_delay(&self, rng: &mut impl Rng) -> f64 {
        if self.command_jitter > 0.0 {
            self.command_delay + self.command_jitter * rng.random::<f64>()
        } else {
            self.command_delay
        }
    }
}

/// The readings of the last `steps` control periods, oldest first: what a sensor with a
/// latency of `steps` periods shows.
#[derive(Debug, Clone, Default)]
pub struct DelayLine {
    steps: usize,
    readings: VecDeque<Measurement>,
}

impl DelayLine {
    pub fn new(steps: usize) -> Self {
        DelayLine {
            steps,
            readings: VecDeque::with_capacity(steps + 1),
        }
    }

    /// Forgets every reading: the next `read` fills the line (an episode's start).
    pub fn clear(&mut self) {
        self.readings.clear();
    }

    /// Takes this period's `reading` and returns the one `steps` periods old; the first
    /// reading after `clear` stands for every period before it.
    #[inline]
    pub fn read(&mut self, reading: Measurement) -> Measurement {
        if self.steps == 0 {
            return reading;
        }
        if self.readings.is_empty() {
            self.readings
                .extend(std::iter::repeat_n(reading, self.steps));
            return reading;
        }
        self.readings.push_back(reading);
        self.readings.pop_front().unwrap_or(reading)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::random::generator;

    fn reading(angle: f64) -> Measurement {
        Measurement {
            angle,
            ..Measurement::default()
        }
    }

    #[test]
    fn a_delay_line_of_k_steps_returns_the_reading_k_calls_old_and_starts_full_of_the_first() {
        for steps in [0, 1, 3] {
            let mut line = DelayLine::new(steps);
            for round in 0..2 {
                line.clear();
                let shown: Vec<f64> = (0..8)
                    .map(|n| line.read(reading((10 * round + n) as f64)).angle)
                    .collect();
                let expected: Vec<f64> = (0..8)
                    .map(|n: usize| (10 * round + n.saturating_sub(steps)) as f64)
                    .collect();
                assert_eq!(shown, expected, "{steps} steps, episode {round}");
            }
        }
    }

    // That a jittered delay is drawn within [delay, delay + jitter] and fills it is tested
    // with the simulator's steps (tests/delays.rs).
    #[test]
    fn without_jitter_the_delay_is_the_fixed_one_and_nothing_is_drawn() {
        let fixed = Delays {
            command_delay: 0.002,
            ..Delays::default()
        };
        let (mut a, b) = (generator(Some(3)), generator(Some(3)));
        assert_eq!(fixed.draw_command_delay(&mut a), 0.002);
        assert_eq!(
            a.random::<u64>(),
            b.clone().random::<u64>(),
            "no jitter, no draw"
        );
    }

    #[test]
    fn out_of_range_delays_are_refused_by_field_name() {
        let message = |delays: Delays, model, valve_delay| {
            delays
                .validate(0.01, model, valve_delay)
                .expect_err("refused")
                .to_string()
        };
        let latency = Delays {
            sensor_latency_steps: 1001,
            ..Delays::default()
        };
        assert!(message(latency, ValveModel::Ramp, 0.0).contains("delays.sensor_latency_steps"));
        for bad in [-1e-3, f64::NAN, 0.01, 0.02] {
            let delay = Delays {
                command_delay: bad,
                ..Delays::default()
            };
            let text = message(delay, ValveModel::Ramp, 0.0);
            assert!(
                text.contains("delays.command_delay") && text.contains("control_dt = 0.01"),
                "{text}"
            );
            let jitter = Delays {
                command_jitter: bad,
                ..Delays::default()
            };
            assert!(message(jitter, ValveModel::Ramp, 0.0).contains("delays.command_jitter"));
        }
        // The orifice model's valve delay counts against the period; the ramp model has none.
        let sum = Delays {
            command_delay: 0.004,
            command_jitter: 0.002,
            ..Delays::default()
        };
        assert!(sum.validate(0.01, ValveModel::Ramp, 0.005).is_ok());
        let text = message(sum, ValveModel::Orifice, 0.005);
        assert!(
            text.contains("delays.command_delay") && text.contains("Rig.valve_delay = 0.005"),
            "{text}"
        );
        // Off, a valve delay of a whole period stays allowed (Rig.valve_delay's own range).
        assert!(Delays::default()
            .validate(0.01, ValveModel::Orifice, 0.01)
            .is_ok());
    }
}
