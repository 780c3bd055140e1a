//! Reference trajectories (targets) for the joint angle.

use crate::error::{check_non_negative, check_positive, Error, Result};
use rand::Rng;
use serde::de::{self, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::f64::consts::PI;

/// Largest target angle magnitude [rad]: half a turn of the pulley.
pub const MAX_TARGET_ANGLE: f64 = std::f64::consts::PI;

/// The fixed evaluation schedule: each level [rad] is held for `hold` seconds.
pub const STEP_LEVELS: [f64; 10] = [0.0, 0.1, 0.35, 0.0, -0.1, -0.35, 0.0, 0.2, -0.2, 0.0];

/// A reference trajectory for the joint angle.
#[derive(Debug, Clone, PartialEq)]
pub enum Target {
    /// `STEP_LEVELS`, each held `hold` seconds.
    Steps { hold: f64 },
    /// A new level every `hold` seconds, uniform in +-`fraction` of the smaller stop angle.
    RandomSteps { hold: f64, fraction: f64 },
    /// The thesis's work cycle (Table 2): a small step, a large step, back to neutral.
    ThesisCycle {
        small: f64,
        large: f64,
        small_hold: f64,
        large_hold: f64,
        neutral_hold: f64,
    },
    /// `offset + amplitude sin(2 pi frequency t)`.
    Sine {
        amplitude: f64,
        frequency: f64,
        offset: f64,
    },
    /// A linear chirp from `start_frequency` to `end_frequency` over the episode.
    Chirp {
        amplitude: f64,
        start_frequency: f64,
        end_frequency: f64,
    },
    /// A triangle wave: `offset` plus a line from 0 up to `amplitude`, down to -`amplitude`
    /// and back to 0 in each period 1 / `frequency` (the sine's phase, straight sides).
    Triangle {
        amplitude: f64,
        frequency: f64,
        offset: f64,
    },
    /// The tracking family (`TrackingRanges`): segments of every shape, drawn anew each episode,
    /// for training a controller on tracking in general.
    Tracking(TrackingRanges),
    /// User-given angles, one per control step; the last value is held past the end.
    Array(Vec<f64>),
}

/// Keyword arguments accepted by each named target, with defaults.
fn target_defaults(name: &str) -> Option<&'static [(&'static str, f64)]> {
    Some(match name {
        "steps" => &[("hold", 1.0)],
        "random_steps" => &[("hold", 1.0), ("fraction", 0.625)],
        "thesis_cycle" => &[
            ("small", 0.1),
            ("large", 0.3),
            ("small_hold", 0.7),
            ("large_hold", 1.4),
            ("neutral_hold", 0.7),
        ],
        "sine" => &[("amplitude", 0.2), ("frequency", 0.5), ("offset", 0.0)],
        "chirp" => &[
            ("amplitude", 0.2),
            ("start_frequency", 0.1),
            ("end_frequency", 2.0),
        ],
        "triangle" => &[("amplitude", 0.2), ("frequency", 0.5), ("offset", 0.0)],
        "tracking" => &[
            ("fraction", 0.625),
            ("min_segment", 2.0),
            ("max_segment", 5.0),
            ("min_frequency", 0.05),
            ("max_frequency", 2.5),
            ("max_speed", 3.0),
        ],
        _ => return None,
    })
}

pub const TARGET_NAMES: [&str; 8] = [
    "steps",
    "random_steps",
    "thesis_cycle",
    "sine",
    "chirp",
    "triangle",
    "tracking",
    "array",
];

impl Target {
    /// Builds a named target from keyword arguments; unknown names or keys are errors.
    pub fn named(name: &str, kwargs: &[(String, f64)], array: Option<Vec<f64>>) -> Result<Target> {
        if name == "array" {
            let values = array.ok_or_else(|| {
                Error::Target("target \"array\" needs its angles [rad], a 1-D sequence".into())
            })?;
            let target = Target::Array(values);
            target.validate()?;
            return Ok(target);
        }
        let defaults = target_defaults(name).ok_or_else(|| {
            Error::Target(format!(
                "unknown target name {name:?}; expected one of {TARGET_NAMES:?}"
            ))
        })?;
        let mut values: Vec<f64> = defaults.iter().map(|(_, v)| *v).collect();
        for (key, value) in kwargs {
            let index = defaults.iter().position(|(k, _)| k == key).ok_or_else(|| {
                let keys: Vec<&str> = defaults.iter().map(|(k, _)| *k).collect();
                Error::Target(format!(
                    "target {name:?} has no argument {key:?}; it takes {keys:?}"
                ))
            })?;
            if !value.is_finite() {
                return Err(Error::parameter(format!("target.{key}"), value, "finite"));
            }
            values[index] = *value;
        }
        let target = match name {
            "steps" => Target::Steps { hold: values[0] },
            "random_steps" => Target::RandomSteps {
                hold: values[0],
                fraction: values[1],
            },
            "thesis_cycle" => Target::ThesisCycle {
                small: values[0],
                large: values[1],
                small_hold: values[2],
                large_hold: values[3],
                neutral_hold: values[4],
            },
            "sine" => Target::Sine {
                amplitude: values[0],
                frequency: values[1],
                offset: values[2],
            },
            "chirp" => Target::Chirp {
                amplitude: values[0],
                start_frequency: values[1],
                end_frequency: values[2],
            },
            "triangle" => Target::Triangle {
                amplitude: values[0],
                frequency: values[1],
                offset: values[2],
            },
            _ => Target::Tracking(TrackingRanges::from_values(&values)),
        };
        target.validate()?;
        Ok(target)
    }

    /// Checks the parameters (holds > 0, frequencies >= 0, fraction in [0, 1], angles finite).
    pub fn validate(&self) -> Result<()> {
        match *self {
            Target::Steps { hold } => check_positive("target.hold", hold),
            Target::RandomSteps { hold, fraction } => {
                check_positive("target.hold", hold)?;
                if !(0.0..=1.0).contains(&fraction) {
                    return Err(Error::parameter("target.fraction", fraction, "in [0, 1]"));
                }
                Ok(())
            }
            Target::ThesisCycle {
                small_hold,
                large_hold,
                neutral_hold,
                ..
            } => {
                check_positive("target.small_hold", small_hold)?;
                check_positive("target.large_hold", large_hold)?;
                check_positive("target.neutral_hold", neutral_hold)
            }
            Target::Sine { frequency, .. } | Target::Triangle { frequency, .. } => {
                check_non_negative("target.frequency", frequency)
            }
            Target::Tracking(ranges) => ranges.validate(),
            Target::Chirp {
                start_frequency,
                end_frequency,
                ..
            } => {
                check_non_negative("target.start_frequency", start_frequency)?;
                check_non_negative("target.end_frequency", end_frequency)
            }
            Target::Array(ref values) => match values.iter().position(|v| !v.is_finite()) {
                _ if values.is_empty() => Err(Error::Target(
                    "the target array is empty; give at least one angle [rad]".into(),
                )),
                Some(index) => Err(Error::Target(format!(
                    "target[{index}] = {} is not finite",
                    values[index]
                ))),
                None => Ok(()),
            },
        }
    }

    /// Checks what depends on the control period and the plausible range of motion: every
    /// frequency below the Nyquist rate 1 / (2 control_dt), and every angle the target can
    /// reach within +-`MAX_TARGET_ANGLE` (a pulley arm that turned further would have muscles
    /// far beyond their model's range).
    pub fn check_resolved_by(&self, control_dt: f64) -> Result<()> {
        let nyquist = 0.5 / control_dt;
        let frequency = |field: &str, value: f64| {
            if value < nyquist {
                Ok(())
            } else {
                Err(Error::parameter(
                    field,
                    value,
                    format!("below the Nyquist rate 1 / (2 control_dt) = {nyquist} Hz"),
                ))
            }
        };
        let angle = |field: &str, value: f64| {
            if value.abs() <= MAX_TARGET_ANGLE {
                Ok(())
            } else {
                Err(Error::parameter(
                    field,
                    value,
                    format!("within +-{MAX_TARGET_ANGLE} rad"),
                ))
            }
        };
        match self {
            Target::Steps { .. } | Target::RandomSteps { .. } => Ok(()),
            // Its angles stay within +-fraction (<= 1) of a stop angle.
            Target::Tracking(ranges) => frequency("target.max_frequency", ranges.max_frequency),
            Target::ThesisCycle { small, large, .. } => {
                angle("target.small", *small)?;
                angle("target.large", *large)
            }
            Target::Sine {
                amplitude,
                frequency: hertz,
                offset,
            }
            | Target::Triangle {
                amplitude,
                frequency: hertz,
                offset,
            } => {
                frequency("target.frequency", *hertz)?;
                angle(
                    "target.amplitude + |target.offset|",
                    amplitude.abs() + offset.abs(),
                )
            }
            Target::Chirp {
                amplitude,
                start_frequency,
                end_frequency,
            } => {
                frequency("target.start_frequency", *start_frequency)?;
                frequency("target.end_frequency", *end_frequency)?;
                angle("target.amplitude", *amplitude)
            }
            Target::Array(values) => values
                .iter()
                .enumerate()
                .try_for_each(|(index, value)| angle(&format!("target[{index}]"), *value)),
        }
    }

    /// The target's name (one of `TARGET_NAMES`) and its parameters in documented order;
    /// no parameters for an array.
    pub fn name_and_parameters(&self) -> (&'static str, Vec<(&'static str, f64)>) {
        let (name, values): (&'static str, Vec<f64>) = match self {
            Target::Steps { hold } => ("steps", vec![*hold]),
            Target::RandomSteps { hold, fraction } => ("random_steps", vec![*hold, *fraction]),
            Target::ThesisCycle {
                small,
                large,
                small_hold,
                large_hold,
                neutral_hold,
            } => (
                "thesis_cycle",
                vec![*small, *large, *small_hold, *large_hold, *neutral_hold],
            ),
            Target::Sine {
                amplitude,
                frequency,
                offset,
            } => ("sine", vec![*amplitude, *frequency, *offset]),
            Target::Chirp {
                amplitude,
                start_frequency,
                end_frequency,
            } => ("chirp", vec![*amplitude, *start_frequency, *end_frequency]),
            Target::Triangle {
                amplitude,
                frequency,
                offset,
            } => ("triangle", vec![*amplitude, *frequency, *offset]),
            Target::Tracking(ranges) => ("tracking", ranges.values().to_vec()),
            Target::Array(_) => return ("array", Vec::new()),
        };
        let keys = target_defaults(name).expect("every named target has defaults");
        (name, keys.iter().map(|(key, _)| *key).zip(values).collect())
    }

    /// Whether generating this target draws random numbers.
    pub fn is_random(&self) -> bool {
        matches!(self, Target::RandomSteps { .. } | Target::Tracking(_))
    }

    /// Angles [rad] for control steps 0..count, where step k's target is judged at time
    /// (k + 1) * control_dt. `stop_angle` is the smaller of the two stop magnitudes.
    pub fn generate(
        &self,
        count: usize,
        control_dt: f64,
        stop_angle: f64,
        rng: &mut impl Rng,
        out: &mut Vec<f64>,
    ) {
        out.clear();
        out.reserve(count);
        let time = |k: usize| k as f64 * control_dt;
        match self {
            Target::Steps { hold } => {
                for k in 0..count {
                    let index =
                        ((time(k) / hold + 1e-9).floor() as usize).min(STEP_LEVELS.len() - 1);
                    out.push(STEP_LEVELS[index]);
                }
            }
            Target::RandomSteps { hold, fraction } => {
                let bound = fraction * stop_angle;
                let mut segment = usize::MAX;
                let mut level = 0.0;
                for k in 0..count {
                    let current = (time(k) / hold + 1e-9).floor() as usize;
                    if current != segment {
                        segment = current;
                        level = if bound > 0.0 {
                            rng.random_range(-bound..=bound)
                        } else {
                            0.0
                        };
                    }
                    out.push(level);
                }
            }
            Target::ThesisCycle {
                small,
                large,
                small_hold,
                large_hold,
                neutral_hold,
            } => {
                let period = small_hold + large_hold + neutral_hold;
                for k in 0..count {
                    let phase = (time(k) + 1e-9) % period;
                    out.push(if phase < *small_hold {
                        *small
                    } else if phase < small_hold + large_hold {
                        *large
                    } else {
                        0.0
                    });
                }
            }
            Target::Sine {
                amplitude,
                frequency,
                offset,
            } => {
                for k in 0..count {
                    out.push(offset + amplitude * (2.0 * PI * frequency * time(k)).sin());
                }
            }
            Target::Chirp {
                amplitude,
                start_frequency,
                end_frequency,
            } => {
                let duration = (count as f64 * control_dt).max(control_dt);
                let sweep = (end_frequency - start_frequency) / duration;
                for k in 0..count {
                    let t = time(k);
                    out.push(
                        amplitude * (2.0 * PI * (start_frequency * t + 0.5 * sweep * t * t)).sin(),
                    );
                }
            }
            Target::Triangle {
                amplitude,
                frequency,
                offset,
            } => {
                for k in 0..count {
                    out.push(offset + amplitude * triangle_wave(frequency * time(k)));
                }
            }
            Target::Tracking(ranges) => ranges.generate(count, control_dt, stop_angle, rng, out),
            Target::Array(values) => {
                let last = *values.last().expect("validated non-empty");
                out.extend((0..count).map(|k| values.get(k).copied().unwrap_or(last)));
            }
        }
    }
}

/// The ranges of the `"tracking"` target: segments of `min_segment` to `max_segment` seconds,
/// each a shape drawn from `TRACKING_SHAPES` with parameters drawn within these ranges: every
/// angle within +-`fraction` of the smaller stop angle, moving no faster than `max_speed`
/// [rad/s] between jumps, frequencies log-uniform in [`min_frequency`, `max_frequency`] Hz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingRanges {
    pub fraction: f64,
    pub min_segment: f64,
    pub max_segment: f64,
    pub min_frequency: f64,
    pub max_frequency: f64,
    pub max_speed: f64,
}

impl TrackingRanges {
    /// From `target_defaults("tracking")`'s order.
    fn from_values(values: &[f64]) -> Self {
        TrackingRanges {
            fraction: values[0],
            min_segment: values[1],
            max_segment: values[2],
            min_frequency: values[3],
            max_frequency: values[4],
            max_speed: values[5],
        }
    }
    /// In `target_defaults("tracking")`'s order.
    fn values(&self) -> [f64; 6] {
        [
            self.fraction,
            self.min_segment,
            self.max_segment,
            self.min_frequency,
            self.max_frequency,
            self.max_speed,
        ]
    }
    /// Fraction in (0, 1], segments and frequencies > 0 with max >= min, speed > 0.
    fn validate(&self) -> Result<()> {
        let TrackingRanges {
            fraction,
            min_segment,
            max_segment,
            min_frequency,
            max_frequency,
            max_speed,
        } = *self;
        if !(fraction > 0.0 && fraction <= 1.0) {
            return Err(Error::parameter("target.fraction", fraction, "in (0, 1]"));
        }
        // A range [min, max]: min > 0 and max >= min, each named.
        let range = |name: &str, min: f64, max: f64, unit: &str| -> Result<()> {
            check_positive(&format!("target.min_{name}"), min)?;
            if max < min {
                return Err(Error::parameter(
                    format!("target.max_{name}"),
                    max,
                    format!(">= target.min_{name} = {min} {unit}"),
                ));
            }
            Ok(())
        };
        range("segment", min_segment, max_segment, "s")?;
        range("frequency", min_frequency, max_frequency, "Hz")?;
        check_positive("target.max_speed", max_speed)
    }
    /// `count` angles of segments drawn from `rng` (see `Target::generate`).
    fn generate(
        &self,
        count: usize,
        control_dt: f64,
        stop_angle: f64,
        rng: &mut impl Rng,
        out: &mut Vec<f64>,
    ) {
        let limits = TrackingLimits {
            bound: self.fraction * stop_angle,
            min_frequency: self.min_frequency,
            max_frequency: self.max_frequency,
            max_speed: self.max_speed,
            control_dt,
        };
        while out.len() < count {
            let seconds = rng.random_range(self.min_segment..=self.max_segment);
            let steps = ((seconds / control_dt).round() as usize)
                .max(1)
                .min(count - out.len());
            TrackingShape::draw(rng).extend(&limits, steps, rng, out);
        }
    }
}

/// A triangle wave of unit amplitude at `cycles` periods: 0 at 0, +1 at 1/4, -1 at 3/4.
fn triangle_wave(cycles: f64) -> f64 {
    let phase = (cycles + 0.25).rem_euclid(1.0);
    1.0 - 4.0 * (phase - 0.5).abs()
}

/// The shapes of the tracking family and how often a segment is each, in that order: steps
/// most (a level to reach and hold is the benchmark's task, and the hardest part of a
/// waveform to track), then the smooth shapes and the piecewise-linear ones.
pub const TRACKING_SHAPES: [(TrackingShape, f64); 7] = [
    (TrackingShape::RandomSteps, 0.30),
    (TrackingShape::ThesisCycle, 0.10),
    (TrackingShape::Sine, 0.15),
    (TrackingShape::Chirp, 0.10),
    (TrackingShape::Triangle, 0.10),
    (TrackingShape::Ramps, 0.10),
    (TrackingShape::Smooth, 0.15),
];

/// Holds of the tracking family's steps and ramps [s].
const TRACKING_HOLD: (f64, f64) = (0.3, 2.0);
/// Sinusoids summed in a smooth random segment.
const SMOOTH_COMPONENTS: usize = 4;

/// One segment shape of the `"tracking"` target. Each draws its parameters within
/// `TrackingLimits`: angles within +-bound, speed at most max_speed (amplitudes are cut to
/// it), frequencies log-uniform in the band.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackingShape {
    /// Levels uniform in +-bound, each held a time uniform in `TRACKING_HOLD`.
    RandomSteps,
    /// The thesis's work cycle (Table 2) with its levels and holds scaled by U(0.5, 1.5)
    /// (levels cut to the bound) and a random sign.
    ThesisCycle,
    /// A sine with a random frequency, amplitude, offset and phase.
    Sine,
    /// A linear chirp between two random frequencies over the segment.
    Chirp,
    /// A triangle wave with a random frequency, amplitude, offset and phase.
    Triangle,
    /// Ramps to random levels alternating with holds (each in `TRACKING_HOLD`).
    Ramps,
    /// A band-limited random waveform: `SMOOTH_COMPONENTS` sines of random frequencies,
    /// phases and amplitudes.
    Smooth,
}

/// What a tracking segment may do (see `Target::Tracking`).
struct TrackingLimits {
    /// Largest angle magnitude [rad].
    bound: f64,
    min_frequency: f64,
    max_frequency: f64,
    /// Largest speed between jumps [rad/s].
    max_speed: f64,
    control_dt: f64,
}

impl TrackingLimits {
    fn frequency(&self, rng: &mut impl Rng) -> f64 {
        let (low, high) = (self.min_frequency.ln(), self.max_frequency.ln());
        if high > low {
            rng.random_range(low..=high).exp()
        } else {
            self.min_frequency
        }
    }
    /// An amplitude in [0.1, 1] x bound, cut so that `amplitude * speed_per_amplitude` stays
    /// within max_speed, and an offset that keeps amplitude + |offset| within the bound.
    fn amplitude_and_offset(&self, speed_per_amplitude: f64, rng: &mut impl Rng) -> (f64, f64) {
        let amplitude =
            (rng.random_range(0.1..=1.0) * self.bound).min(self.max_speed / speed_per_amplitude);
        let room = self.bound - amplitude;
        let offset = if room > 0.0 {
            rng.random_range(-room..=room)
        } else {
            0.0
        };
        (amplitude, offset)
    }
    fn level(&self, rng: &mut impl Rng) -> f64 {
        if self.bound > 0.0 {
            rng.random_range(-self.bound..=self.bound)
        } else {
            0.0
        }
    }
    fn hold_steps(&self, rng: &mut impl Rng) -> usize {
        ((rng.random_range(TRACKING_HOLD.0..=TRACKING_HOLD.1) / self.control_dt).round() as usize)
            .max(1)
    }
}

impl TrackingShape {
    /// A shape drawn with the weights of `TRACKING_SHAPES`.
    pub fn draw(rng: &mut impl Rng) -> TrackingShape {
        let mut pick = rng.random_range(0.0..1.0);
        for (shape, weight) in TRACKING_SHAPES {
            if pick < weight {
                return shape;
            }
            pick -= weight;
        }
        TRACKING_SHAPES[TRACKING_SHAPES.len() - 1].0
    }

    /// Appends `steps` angles of this shape, its parameters drawn from `rng` within `limits`.
    fn extend(self, limits: &TrackingLimits, steps: usize, rng: &mut impl Rng, out: &mut Vec<f64>) {
        let dt = limits.control_dt;
        let start = out.len();
        let end = start + steps;
        let tau = |k: usize| (k - start) as f64 * dt;
        match self {
            TrackingShape::RandomSteps => {
                while out.len() < end {
                    let level = limits.level(rng);
                    let hold = limits.hold_steps(rng).min(end - out.len());
                    out.extend(std::iter::repeat_n(level, hold));
                }
            }
            TrackingShape::ThesisCycle => {
                let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                let scale: f64 = rng.random_range(0.5..=1.5);
                let small = sign * (0.1 * scale).min(limits.bound);
                let large = sign * (0.3 * scale).min(limits.bound);
                let holds = [0.7, 1.4, 0.7].map(|hold: f64| hold * rng.random_range(0.5..=1.5));
                let period = holds.iter().sum::<f64>();
                for k in start..end {
                    let phase = (tau(k) + 1e-9) % period;
                    out.push(if phase < holds[0] {
                        small
                    } else if phase < holds[0] + holds[1] {
                        large
                    } else {
                        0.0
                    });
                }
            }
            TrackingShape::Sine | TrackingShape::Triangle => {
                let frequency = limits.frequency(rng);
                // Peak speed per unit amplitude: 2 pi f for a sine, 4 f for a triangle.
                let speed = if self == TrackingShape::Sine {
                    2.0 * PI * frequency
                } else {
                    4.0 * frequency
                };
                let (amplitude, offset) = limits.amplitude_and_offset(speed, rng);
                let phase = rng.random_range(0.0..1.0);
                for k in start..end {
                    let cycles = frequency * tau(k) + phase;
                    out.push(
                        offset
                            + amplitude
                                * if self == TrackingShape::Sine {
                                    (2.0 * PI * cycles).sin()
                                } else {
                                    triangle_wave(cycles)
                                },
                    );
                }
            }
            TrackingShape::Chirp => {
                let (from, to) = (limits.frequency(rng), limits.frequency(rng));
                let (amplitude, offset) = limits.amplitude_and_offset(2.0 * PI * from.max(to), rng);
                let sweep = (to - from) / (steps as f64 * dt);
                for k in start..end {
                    let t = tau(k);
                    out.push(
                        offset + amplitude * (2.0 * PI * (from * t + 0.5 * sweep * t * t)).sin(),
                    );
                }
            }
            TrackingShape::Ramps => {
                let mut level = limits.level(rng);
                while out.len() < end {
                    let hold = limits.hold_steps(rng).min(end - out.len());
                    out.extend(std::iter::repeat_n(level, hold));
                    let ramp = limits.hold_steps(rng).min(end - out.len());
                    let reach = limits.max_speed * ramp as f64 * dt;
                    let next = limits.level(rng).clamp(level - reach, level + reach);
                    for j in 1..=ramp {
                        out.push(level + (next - level) * j as f64 / ramp as f64);
                    }
                    level = next;
                }
            }
            TrackingShape::Smooth => {
                let components: Vec<(f64, f64, f64)> = (0..SMOOTH_COMPONENTS)
                    .map(|_| {
                        let frequency = limits.frequency(rng);
                        (
                            frequency,
                            rng.random_range(0.1..=1.0),
                            rng.random_range(0.0..1.0),
                        )
                    })
                    .collect();
                // Scaled so that the sum of amplitudes is in [0.3, 1] x bound and the sum of
                // the components' peak speeds within max_speed.
                let weights: f64 = components.iter().map(|(_, weight, _)| weight).sum();
                let speeds: f64 = components
                    .iter()
                    .map(|(frequency, weight, _)| 2.0 * PI * frequency * weight)
                    .sum();
                let scale = (rng.random_range(0.3..=1.0) * limits.bound / weights)
                    .min(limits.max_speed / speeds);
                for k in start..end {
                    let t = tau(k);
                    out.push(
                        components
                            .iter()
                            .map(|(frequency, weight, phase)| {
                                scale * weight * (2.0 * PI * (frequency * t + phase)).sin()
                            })
                            .sum(),
                    );
                }
            }
        }
        out.truncate(end);
    }
}

/// A named target serialises as `{"name": ..., parameter: value, ...}`, an array as its angles.
impl Serialize for Target {
    fn serialize<S: Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        if let Target::Array(values) = self {
            return values.serialize(serializer);
        }
        let (name, parameters) = self.name_and_parameters();
        let mut map = serializer.serialize_map(Some(parameters.len() + 1))?;
        map.serialize_entry("name", name)?;
        for (key, value) in parameters {
            map.serialize_entry(key, &value)?;
        }
        map.end()
    }
}

/// Reads a target name (`"sine"`), a name with parameters (`{"name": "sine", "frequency": 1}`)
/// or a sequence of angles [rad]; validated as `Target::named` does.
impl<'de> Deserialize<'de> for Target {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        struct TargetVisitor;
        impl<'de> Visitor<'de> for TargetVisitor {
            type Value = Target;
            fn expecting(&self, formatter: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(
                    formatter,
                    "a target name (one of {TARGET_NAMES:?}), a dict with \"name\" and its \
                     parameters, or a 1-D sequence of angles [rad]"
                )
            }
            fn visit_str<E: de::Error>(self, name: &str) -> std::result::Result<Target, E> {
                Target::named(name, &[], None).map_err(E::custom)
            }
            fn visit_seq<A: de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> std::result::Result<Target, A::Error> {
                let mut values = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 20));
                while let Some(value) = seq.next_element::<f64>()? {
                    values.push(value);
                }
                Target::named("array", &[], Some(values)).map_err(de::Error::custom)
            }
            fn visit_map<M: de::MapAccess<'de>>(
                self,
                mut map: M,
            ) -> std::result::Result<Target, M::Error> {
                let mut name: Option<String> = None;
                let mut parameters = Vec::new();
                while let Some(key) = map.next_key::<String>()? {
                    if key == "name" {
                        name = Some(map.next_value()?);
                    } else {
                        let value: f64 = map.next_value()?;
                        parameters.push((key, value));
                    }
                }
                let name = name.ok_or_else(|| {
                    de::Error::custom(format!(
                        "a target dict needs \"name\" (one of {TARGET_NAMES:?})"
                    ))
                })?;
                Target::named(&name, &parameters, None).map_err(de::Error::custom)
            }
        }
        deserializer.deserialize_any(TargetVisitor)
    }
}
