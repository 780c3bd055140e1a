//! The environment's settings, defined once: `EnvConfig`. Every front end (the Rust API, the
//! Python single, vector and stable-baselines3 envs, RLlib, training run folders, the CLI)
//! builds this struct, through serde, so adding a setting is adding a field here: its doc
//! comment, its default, and its check in `validate`.

use crate::error::{Error, Result};
use crate::physics::rig::{Noise, Rig};
use crate::physics::simulator::stepping;
use crate::physics::stability::check_substep;
use crate::physics::timing::Delays;
use crate::physics::valve::ValveModel;
use crate::task::randomize::Randomization;
use crate::task::reward::RewardWeights;
use crate::task::target::Target;
use serde::de::{self, Visitor};
use serde::{Deserialize, Deserializer, Serialize};

/// Largest target preview [control steps].
pub const MAX_PREVIEW_STEPS: usize = 1000;
/// Longest episode [control steps] (MODEL.md section 9), checked before targets are allocated.
pub const MAX_EPISODE_STEPS: usize = 1_000_000;
/// Longest memory of the error integral and of the averages [s].
pub const MAX_ERROR_INTEGRAL_SECONDS: f64 = 1000.0;
/// Most time constants in `average_seconds` (each adds `observation::AVERAGED.len()` entries).
pub const MAX_AVERAGES: usize = 8;

/// (field, meaning with unit) for every field of `EnvConfig`, in order, for generated docs
/// (the Python env's docstring). A test checks that it names exactly the struct's fields.
pub const FIELD_DOCS: [(&str, &str); 18] = [
    (
        "rig",
        "the apparatus, a `Rig` (muscles, pulley, supply, valves) or a dict of its fields",
    ),
    (
        "valve_model",
        "`\"ramp\"` (the thesis's pressure ramps) or `\"orifice\"` (compressible flow)",
    ),
    (
        "noise",
        "sensor noise: `True` (the defaults), `False` (measurement = truth) or a `Noise`",
    ),
    (
        "delays",
        "sim-to-real timing, a dict with any of `sensor_latency_steps` (the readings seen are \
         this many control steps old, 0 to 1000), `command_delay` [s] (a step's valve command \
         takes effect this long after the step starts, on top of the orifice model's \
         `Rig.valve_delay`) and `command_jitter` [s] (the largest uniform random extra of that \
         delay, drawn per step); the valves must switch within the step; all 0 (the default): \
         off",
    ),
    ("control_dt", "seconds between valve switchings [s], > 0"),
    ("substep", "RK4 step [s], a whole fraction of `control_dt`"),
    (
        "episode_seconds",
        "episode duration [s], rounded to whole control steps",
    ),
    (
        "target",
        "`\"steps\"`, `\"random_steps\"`, `\"thesis_cycle\"`, `\"sine\"`, `\"chirp\"`, a dict \
         `{\"name\": ..., parameter: value}`, or a 1-D array of angles [rad], one per step (the \
         last is held); parameters: steps `hold` [s]; random_steps `hold` [s], `fraction` (of \
         the stop angle); thesis_cycle `small`, `large` [rad], `small_hold`, `large_hold`, \
         `neutral_hold` [s]; sine `amplitude` [rad], `frequency` [Hz], `offset` [rad]; chirp \
         `amplitude` [rad], `start_frequency`, `end_frequency` [Hz] (`target_kwargs=` is \
         accepted too and merged into a named target)",
    ),
    (
        "reward_weights",
        "dict with any of `tracking`, `switch`, `air` (each >= 0) and \
         `air_per_muscle_volume` (bool: price air relative to the rig's muscle volume)",
    ),
    (
        "randomize",
        "domain randomisation per episode: `None`/`False`, `True` (MODEL.md section 8 ranges) \
         or a `Randomization`",
    ),
    (
        "preview_steps",
        "future targets appended to the observation, 0 to 1000",
    ),
    (
        "error_integral_seconds",
        "0 (no entry) or the time constant [s] of a leaky integral of the measured error \
         appended to the observation, control_dt to 1000",
    ),
    (
        "average_seconds",
        "time constants [s] of exponential moving averages of the measured entries and valve \
         states appended to the observation, increasing, each control_dt to 1000, at most 8 \
         (empty: none)",
    ),
    (
        "observe_rig",
        "append the episode's rig parameters a builder knows (muscle geometry, pulley, \
         precontraction, inertia, supply pressure, valve flow), each over the nominal rig's, to \
         the observation (bool)",
    ),
    (
        "observe_fitted_rig",
        "append the episode's rig parameters a fit of a recording gives (both bladder moduli, \
         the joint damping), each over the nominal rig's, after the builder's ones (bool)",
    ),
    (
        "observe_response",
        "append four running estimates of the measured pressure rate [Pa/s] of each muscle \
         with its inlet alone open and with its exhaust alone open, from the readings and the \
         valves applied, over the nominal rig's ramp rate (bool)",
    ),
    (
        "observe_slack",
        "append each muscle's slack pressure at the measured angle [Pa]: the gauge pressure \
         below which its cord goes slack on the episode's rig (the force law solved for zero \
         tension), over 500 kPa (bool)",
    ),
    (
        "action_mode",
        "`\"multibinary\"` (four valve states) or `\"discrete\"` (one integer, bit i = valve i)",
    ),
];

/// How an agent's action encodes the four valves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ActionMode {
    /// Four valve states in {0, 1}: inlet 1, exhaust 1, inlet 2, exhaust 2.
    #[default]
    MultiBinary,
    /// One integer in [0, 16) whose bit i is valve i.
    Discrete,
}

impl ActionMode {
    pub fn name(self) -> &'static str {
        match self {
            ActionMode::MultiBinary => "multibinary",
            ActionMode::Discrete => "discrete",
        }
    }
}

/// Everything that configures an environment (and is the same for every lane of a batch).
/// Python builds it from keyword arguments with the same names (`EnvConfig(**settings)`,
/// `McKibbenEnv(**settings)`); `to_dict` gives them back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvConfig {
    /// The apparatus: muscles, pulley, supply and valves (MODEL.md sections 1-3).
    pub rig: Rig,
    /// `"ramp"` (the thesis's pressure ramps) or `"orifice"` (ISO 6358 compressible flow).
    pub valve_model: ValveModel,
    /// Sensor noise; `true` = the defaults, `false` = measurements equal the truth.
    #[serde(deserialize_with = "noise_or_flag")]
    pub noise: Noise,
    /// Sensor latency and command delay with its jitter (`timing::Delays`); all zero = off.
    pub delays: Delays,
    /// Seconds between valve switchings [s]; > 0.
    pub control_dt: f64,
    /// RK4 step [s]; a whole fraction of `control_dt`.
    pub substep: f64,
    /// Episode duration [s], rounded to whole control steps (at least one).
    pub episode_seconds: f64,
    /// What the angle must follow: a target name (`"steps"`, `"random_steps"`,
    /// `"thesis_cycle"`, `"sine"`, `"chirp"`, `"triangle"`, or `"tracking"`: segments of
    /// every shape drawn per episode), a name with parameters
    /// (`{"name": "sine", "frequency": 1.0}`), or angles [rad], one per control step.
    pub target: Target,
    /// Weights of the reward's terms (see `RewardWeights`).
    pub reward_weights: RewardWeights,
    /// Domain randomisation per episode: `None` = the fixed rig, `true` = MODEL.md section 8's
    /// ranges, or a `Randomization`.
    #[serde(deserialize_with = "randomization_or_flag")]
    pub randomize: Option<Randomization>,
    /// Future targets appended to the observation [control steps]; 0 to `MAX_PREVIEW_STEPS`.
    pub preview_steps: usize,
    /// 0, or the time constant [s] with which the observation's error integral forgets: each
    /// control step it decays by `exp(-control_dt / error_integral_seconds)` and adds
    /// `control_dt * (target - measured angle)`. Integral action is how a PID removes a steady
    /// offset; a policy that sees the integral can do the same.
    pub error_integral_seconds: f64,
    /// Time constants [s] of exponential moving averages appended to the observation, one block
    /// of `observation::AVERAGED` entries (the measured angle, error, velocity, pressures and
    /// valve states) per time constant T: each control step an average moves by
    /// `1 - exp(-control_dt / T)` of the way to the entry's new value, and starts an episode at
    /// the entry's first value. A memory of how the rig answered the last valve pulses, which a
    /// policy without recurrence cannot otherwise see. Increasing; empty = none.
    pub average_seconds: Vec<f64>,
    /// Append `observation::RIG_ENTRIES` (the episode's muscle geometry, pulley,
    /// precontraction, inertia, supply pressure and valve flow, each over the nominal rig's)
    /// to the observation: a policy trained across randomised rigs can then tell which rig it
    /// drives, as a PID tuned for that rig knows it through its gains. Hidden even so: the
    /// bladder modulus, the damping and the noise.
    pub observe_rig: bool,
    /// Append `observation::FITTED_RIG_ENTRIES` after the builder's: the episode's bladder
    /// moduli and joint damping, which a fit of a recording gives (`mckibben fit`). A PID
    /// re-tuned for a rig in simulation knows them through its gains; a policy that reads them
    /// knows as much. On a real rig they come from the fit, as the rest of the rig does.
    pub observe_fitted_rig: bool,
    /// Append `observation::RESPONSE_ENTRIES`: for each muscle, running estimates of its
    /// measured pressure rate while its inlet alone is open (fill) and while its exhaust alone
    /// is (vent), built from the readings and the valves applied, as a rig's controller can
    /// build them. They show the flow the valves give at the pressure they work at, which the
    /// rig entries cannot: whether they behave like ramps or orifices, and the orifices' fill
    /// of a large muscle (`task::pipeline` says which steps count).
    pub observe_response: bool,
    /// Append `observation::SLACK_ENTRIES`: each muscle's slack pressure at the measured angle,
    /// the gauge pressure below which its tension is negative and its cord slack
    /// (`Joint::slack_pressures` on the episode's whole rig, the fitted parameters included).
    /// Above it a muscle pulls; below it the arm does not answer that muscle at all. It spans
    /// 0-300 kPa over the randomisation ranges, mostly with the bladder modulus.
    pub observe_slack: bool,
    /// `"multibinary"` (four valve states) or `"discrete"` (one integer, bit i = valve i).
    pub action_mode: ActionMode,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            rig: Rig::default(),
            valve_model: ValveModel::Ramp,
            noise: Noise::default(),
            delays: Delays::default(),
            control_dt: 0.01,
            substep: 0.001,
            episode_seconds: 10.0,
            target: Target::RandomSteps {
                hold: 1.0,
                fraction: 0.625,
            },
            reward_weights: RewardWeights::default(),
            randomize: None,
            preview_steps: 0,
            error_integral_seconds: 0.0,
            average_seconds: Vec::new(),
            observe_rig: false,
            observe_fitted_rig: false,
            observe_response: false,
            observe_slack: false,
            action_mode: ActionMode::MultiBinary,
        }
    }
}

impl EnvConfig {
    /// Checks every field (the rig's geometry, noise, time steps, episode length, target,
    /// weights, randomisation ranges, preview, delays) and returns the first problem.
    pub fn validate(&self) -> Result<()> {
        let geometry = self.rig.geometry()?;
        self.noise.validate()?;
        stepping(self.valve_model, self.control_dt, self.substep)?;
        if let Some(randomization) = &self.randomize {
            randomization.validate()?;
            randomization.check_noise(&self.noise)?;
        }
        let valve_models = self.valve_models();
        for &valve_model in &valve_models {
            check_substep(&geometry, valve_model, self.substep)?;
        }
        self.episode_steps_checked()?;
        self.target.validate()?;
        self.target.check_resolved_by(self.control_dt)?;
        self.reward_weights.validate()?;
        if let Some(randomization) = &self.randomize {
            for &valve_model in &valve_models {
                randomization.check_resolved(&self.rig, &self.noise, valve_model, self.substep)?;
            }
        }
        if self.preview_steps > MAX_PREVIEW_STEPS {
            return Err(Error::parameter(
                "preview_steps",
                self.preview_steps,
                format!("in [0, {MAX_PREVIEW_STEPS}]"),
            ));
        }
        let memory = self.error_integral_seconds;
        if !(memory == 0.0 || (self.control_dt..=MAX_ERROR_INTEGRAL_SECONDS).contains(&memory)) {
            return Err(Error::parameter(
                "error_integral_seconds",
                memory,
                format!(
                    "0 (no error integral) or in [control_dt = {}, {MAX_ERROR_INTEGRAL_SECONDS}]",
                    self.control_dt
                ),
            ));
        }
        self.validate_averages()?;
        if valve_models.contains(&ValveModel::Orifice) && self.rig.valve_delay > self.control_dt {
            return Err(Error::parameter(
                "Rig.valve_delay",
                self.rig.valve_delay,
                format!("<= control_dt = {}", self.control_dt),
            ));
        }
        for &valve_model in &valve_models {
            self.delays
                .validate(self.control_dt, valve_model, self.rig.valve_delay)?;
        }
        Ok(())
    }

    /// The valve models an episode can have: `valve_model`, and the orifice one where the
    /// randomisation draws it (`Randomization::orifice_probability`).
    pub fn valve_models(&self) -> Vec<ValveModel> {
        match &self.randomize {
            Some(randomization) => randomization.valve_models(self.valve_model),
            None => vec![self.valve_model],
        }
    }

    fn validate_averages(&self) -> Result<()> {
        let times = &self.average_seconds;
        if times.len() > MAX_AVERAGES {
            return Err(Error::parameter(
                "average_seconds",
                format!("{times:?}"),
                format!("at most {MAX_AVERAGES} time constants"),
            ));
        }
        let allowed = self.control_dt..=MAX_ERROR_INTEGRAL_SECONDS;
        for (k, &seconds) in times.iter().enumerate() {
            let previous = if k == 0 { 0.0 } else { times[k - 1] };
            if !allowed.contains(&seconds) || seconds <= previous {
                return Err(Error::parameter(
                    format!("average_seconds[{k}]"),
                    seconds,
                    format!(
                        "in [control_dt = {}, {MAX_ERROR_INTEGRAL_SECONDS}] and greater than the \
                         time constant before it",
                        self.control_dt
                    ),
                ));
            }
        }
        Ok(())
    }

    fn episode_steps_checked(&self) -> Result<usize> {
        let steps = (self.episode_seconds / self.control_dt).round();
        if !(self.episode_seconds.is_finite() && (1.0..=MAX_EPISODE_STEPS as f64).contains(&steps))
        {
            return Err(Error::parameter(
                "episode_seconds",
                self.episode_seconds,
                format!(
                    "between one and {MAX_EPISODE_STEPS} control steps of {} s",
                    self.control_dt
                ),
            ));
        }
        Ok(steps as usize)
    }

    /// Control steps per episode: `round(episode_seconds / control_dt)`.
    pub fn episode_steps(&self) -> usize {
        self.episode_steps_checked().unwrap_or(1)
    }

    /// A copy with `weights` for its reward weights, checked first (the only settings that
    /// may change while episodes run: `Env::set_reward_weights`, `Batch::set_reward_weights`).
    pub fn with_reward_weights(&self, weights: RewardWeights) -> Result<Self> {
        weights.validate()?;
        Ok(EnvConfig {
            reward_weights: weights,
            ..self.clone()
        })
    }

    /// A copy lasting `steps` control steps.
    pub fn with_episode_steps(mut self, steps: usize) -> Self {
        self.episode_seconds = steps as f64 * self.control_dt;
        self
    }

    /// The averages' weights of the newest value per control step, `1 - exp(-control_dt / T)`
    /// for each time constant T of `average_seconds`.
    pub fn average_weights(&self) -> Vec<f64> {
        self.average_seconds
            .iter()
            .map(|seconds| -(-self.control_dt / seconds).exp_m1())
            .collect()
    }

    /// Whether the observation carries the error integral.
    pub fn has_error_integral(&self) -> bool {
        self.error_integral_seconds > 0.0
    }

    /// The error integral's factor per control step, `exp(-control_dt /
    /// error_integral_seconds)`; 0 without an error integral.
    pub fn error_integral_decay(&self) -> f64 {
        if self.has_error_integral() {
            (-self.control_dt / self.error_integral_seconds).exp()
        } else {
            0.0
        }
    }
}

/// A setting given as a flag or as a parameter struct.
enum FlagOr<T> {
    Flag(bool),
    Struct(T),
}

/// Reads a flag or a struct `T` (a map). A visitor rather than an untagged enum, so that an
/// error inside the struct names its field.
fn flag_or_struct<'de, D, T>(
    deserializer: D,
    expecting: &'static str,
) -> std::result::Result<FlagOr<T>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    struct FlagOrStruct<T> {
        expecting: &'static str,
        marker: std::marker::PhantomData<T>,
    }
    impl<'de, T: Deserialize<'de>> Visitor<'de> for FlagOrStruct<T> {
        type Value = FlagOr<T>;
        fn expecting(&self, formatter: &mut std::fmt::Formatter) -> std::fmt::Result {
            formatter.write_str(self.expecting)
        }
        fn visit_bool<E: de::Error>(self, flag: bool) -> std::result::Result<Self::Value, E> {
            Ok(FlagOr::Flag(flag))
        }
        fn visit_map<M: de::MapAccess<'de>>(
            self,
            map: M,
        ) -> std::result::Result<Self::Value, M::Error> {
            T::deserialize(de::value::MapAccessDeserializer::new(map)).map(FlagOr::Struct)
        }
    }
    deserializer.deserialize_any(FlagOrStruct {
        expecting,
        marker: std::marker::PhantomData,
    })
}

/// `noise`: a flag (`true` = the default noise, `false` = none) or a `Noise`.
fn noise_or_flag<'de, D: Deserializer<'de>>(
    deserializer: D,
) -> std::result::Result<Noise, D::Error> {
    Ok(
        match flag_or_struct(deserializer, "true, false or a Noise")? {
            FlagOr::Flag(true) => Noise::default(),
            FlagOr::Flag(false) => Noise::off(),
            FlagOr::Struct(noise) => noise,
        },
    )
}

/// `randomize`: `None`/`false` (off), `true` (the default ranges) or a `Randomization`.
fn randomization_or_flag<'de, D: Deserializer<'de>>(
    deserializer: D,
) -> std::result::Result<Option<Randomization>, D::Error> {
    let spec: Option<FlagOrRandomization> = Option::deserialize(deserializer)?;
    Ok(spec.and_then(|spec| match spec.0 {
        FlagOr::Flag(on) => on.then(Randomization::default),
        FlagOr::Struct(ranges) => Some(ranges),
    }))
}

/// `Option` needs a `Deserialize` inner type: this one reads a flag or ranges.
struct FlagOrRandomization(FlagOr<Randomization>);

impl<'de> Deserialize<'de> for FlagOrRandomization {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        flag_or_struct(deserializer, "None, a bool or a Randomization").map(FlagOrRandomization)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    crate::testing::field_docs_test!(EnvConfig, FIELD_DOCS);

    #[test]
    fn the_default_config_round_trips_through_serde() {
        let config = EnvConfig::default();
        let json = serde_json::to_value(&config).expect("serialises");
        let back: EnvConfig = serde_json::from_value(json).expect("deserialises");
        assert_eq!(back, config);
    }
}
