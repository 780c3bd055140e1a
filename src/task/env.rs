//! One environment: a simulator, a target, the observation and the reward.
//! `reset(seed)` / `step(valves)` write the observation into a caller's buffer, so the
//! single env and every lane of a batch run exactly this code.

use crate::error::{Error, Result};
use crate::physics::gas::standard_litres;
use crate::physics::plant::State;
use crate::physics::sensor::Measurement;
use crate::physics::simulator::{generator, Generator, Simulator};
use crate::physics::valve::Valves;
pub use crate::task::config::EnvConfig;
use crate::task::pipeline::ObservationPipeline;
use crate::task::reward::{RewardTerms, RewardWeights};
use rand::RngCore;
use std::sync::Arc;

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(i8)]
pub enum EndReason {
    #[default]
    None = 0,
    TimeLimit = 1,
    NumericalError = 2,
}

impl EndReason {
    pub fn name(self) -> Option<&'static str> {
        match self {
            EndReason::None => None,
            EndReason::TimeLimit => Some("time_limit"),
            EndReason::NumericalError => Some("numerical_error"),
        }
    }
}

/// Truth and costs of one step (the env's `info`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepInfo {
    pub theta: f64,
    pub omega: f64,
    pub pressure1: f64,
    pub pressure2: f64,
    pub target: f64,
    pub abs_error: f64,
    /// Air used this episode [standard litres].
    pub air_used: f64,
    pub valve_switches: u32,
    pub terms: RewardTerms,
    pub episode_return: f64,
    pub episode_length: usize,
}

/// One value of the env's info: a quantity or a count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InfoValue {
    Float(f64),
    Count(i64),
}

/// The per-step info keys, in the order `StepInfo::step_entries` gives them.
pub const STEP_INFO_KEYS: [&str; 12] = [
    "theta",
    "omega",
    "p1",
    "p2",
    "target",
    "abs_error",
    "air_used",
    "valve_switches",
    "reward_tracking",
    "reward_switch",
    "reward_air",
    "reward_pressure",
];

impl StepInfo {
    /// The per-step info as (key, value) pairs: the truth [rad, rad/s, Pa gauge], the step's
    /// target and |error| [rad], air used this episode [standard litres], valves switched this
    /// step, and the reward terms. Episode-end keys come from `StepOutcome`.
    pub fn step_entries(&self) -> [(&'static str, InfoValue); STEP_INFO_KEYS.len()] {
        std::array::from_fn(|position| (STEP_INFO_KEYS[position], self.entry(position)))
    }

    /// The value of `STEP_INFO_KEYS[position]` (a column of a batch's info reads one key of
    /// every lane).
    pub fn entry(&self, position: usize) -> InfoValue {
        use InfoValue::{Count, Float};
        match position {
            0 => Float(self.theta),
            1 => Float(self.omega),
            2 => Float(self.pressure1),
            3 => Float(self.pressure2),
            4 => Float(self.target),
            5 => Float(self.abs_error),
            6 => Float(self.air_used),
            7 => Count(i64::from(self.valve_switches)),
            8 => Float(self.terms.tracking),
            9 => Float(self.terms.switch),
            10 => Float(self.terms.air),
            _ => Float(self.terms.pressure),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepOutcome {
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    pub reason: EndReason,
    pub info: StepInfo,
}

#[derive(Debug, Clone)]
pub struct Env {
    config: Arc<EnvConfig>,
    simulator: Simulator,
    /// The episode-level generator: rigs, targets, and the seed of each episode's sensor noise.
    rng: Generator,
    targets: Vec<f64>,
    step_index: usize,
    measurement: Measurement,
    /// The observation's memory and rig entries, shared with `deploy::Controller`.
    pipeline: ObservationPipeline,
    episode_return: f64,
    done: bool,
    /// `config.episode_steps()`, computed once.
    episode_steps: usize,
    /// Price of a standard litre of air on the current episode's rig.
    air_price: f64,
    /// The state after the last step that ended finite (or the reset's): what the info of a
    /// `numerical_error` step reports, so that no NaN reaches an info dict either.
    last_finite_state: State,
}

impl Env {
    pub fn new(config: Arc<EnvConfig>) -> Result<Self> {
        config.validate()?;
        let simulator = Simulator::new(
            &config.rig,
            config.valve_model,
            config.noise,
            config.control_dt,
            config.substep,
            Some(0),
        )?
        .with_delays(config.delays)?;
        Ok(Env {
            simulator,
            rng: generator(None),
            targets: Vec::new(),
            step_index: 0,
            measurement: Measurement::default(),
            pipeline: ObservationPipeline::new(&config),
            episode_return: 0.0,
            done: true,
            episode_steps: config.episode_steps(),
            air_price: config.reward_weights.air_price(&config.rig),
            last_finite_state: State::default(),
            config,
        })
    }

    pub fn config(&self) -> &EnvConfig {
        &self.config
    }
    /// Replaces the reward weights from the next step on; the episode goes on. Why: a price
    /// that changes during training without a new environment, which would cut the episode
    /// short. Invalid weights are refused by field name and the weights stay as they were.
    pub fn set_reward_weights(&mut self, weights: RewardWeights) -> Result<()> {
        let config = self.config.with_reward_weights(weights)?;
        self.set_reward_config(Arc::new(config));
        Ok(())
    }
    /// Replaces the settings by `config`, which differs from them in its reward weights alone
    /// (`Batch::set_reward_weights` and `set_reward_weights` make it so), from the next step
    /// on: the episode goes on, and the current rig's air price follows the new weights.
    pub(crate) fn set_reward_config(&mut self, config: Arc<EnvConfig>) {
        self.air_price = config
            .reward_weights
            .air_price(&self.simulator.geometry().rig);
        self.config = config;
    }
    pub fn simulator(&self) -> &Simulator {
        &self.simulator
    }
    pub fn step_index(&self) -> usize {
        self.step_index
    }
    pub fn is_done(&self) -> bool {
        self.done
    }
    /// The current episode's targets, one per control step; empty before the first reset.
    pub fn targets(&self) -> &[f64] {
        &self.targets[..self.episode_steps.min(self.targets.len())]
    }
    /// The last reading: the reset's or the last step's (what a controller on a rig reads).
    pub fn measurement(&self) -> &Measurement {
        &self.measurement
    }
    /// The targets the next observation shows: the next step's target and the preview
    /// (`deploy::Controller::step` takes them); empty before the first reset.
    pub fn targets_ahead(&self) -> &[f64] {
        let end = self.step_index + 1 + self.config.preview_steps;
        self.targets.get(self.step_index..end).unwrap_or(&[])
    }
    /// The smaller stop magnitude of the current rig [rad]; scales the tracking reward.
    pub fn stop_angle(&self) -> f64 {
        let joint = &self.simulator.geometry().joint;
        joint.theta_max.min(-joint.theta_min)
    }

    /// The current rig's supply pressure [Pa gauge] (the pressure term's scale).
    fn supply_pressure(&self) -> f64 {
        self.simulator.geometry().rig.supply_pressure
    }

    /// Starts an episode. A seed restarts the episode generator; without one it continues,
    /// so a sequence of unseeded resets is reproducible from the first seed.
    pub fn reset(&mut self, seed: Option<u64>, observation: &mut [f32]) -> Result<StepInfo> {
        if let Some(seed) = seed {
            self.rng = generator(Some(seed));
        }
        let config = Arc::clone(&self.config);
        if let Some(randomization) = &config.randomize {
            let valve_model = randomization.draw_valve_model(config.valve_model, &mut self.rng);
            self.simulator.set_valve_model(valve_model);
            // Randomisation keeps the configured valve delay, which EnvConfig::validate checked.
            let (geometry, noise) = randomization.sample_resolved(
                &config.rig,
                &config.noise,
                valve_model,
                config.substep,
                &mut self.rng,
            )?;
            self.air_price = config.reward_weights.air_price(&geometry.rig);
            self.simulator.set_rig(geometry, noise);
        }
        self.pipeline.set_rig(self.simulator.geometry());
        let stop_angle = self.stop_angle();
        let count = self.episode_steps + config.preview_steps + 1;
        config.target.generate(
            count,
            config.control_dt,
            stop_angle,
            &mut self.rng,
            &mut self.targets,
        );
        let noise_seed = self.rng.next_u64();
        self.measurement = self.simulator.reset(Some(noise_seed));
        self.step_index = 0;
        self.episode_return = 0.0;
        self.done = false;
        self.pipeline.start(
            &self.measurement,
            self.simulator.valves(),
            &self.targets,
            observation,
        );
        let state = *self.simulator.state();
        self.last_finite_state = state;
        Ok(StepInfo {
            theta: state.theta,
            omega: state.omega,
            pressure1: state.pressure1,
            pressure2: state.pressure2,
            target: self.targets[0],
            abs_error: (self.targets[0] - state.theta).abs(),
            ..StepInfo::default()
        })
    }

    /// Applies `valves` for one control step. Stepping a finished episode is an error.
    pub fn step(&mut self, valves: Valves, observation: &mut [f32]) -> Result<StepOutcome> {
        self.step_with(valves, observation, Simulator::step)
    }

    /// An error unless an episode is running (a step needs one).
    pub(crate) fn ensure_running(&self) -> Result<()> {
        if self.done {
            return Err(Error::Usage(
                "step() called on an episode that has ended (or never started); call reset() first"
                    .into(),
            ));
        }
        Ok(())
    }

    /// A step whose physics `physics` runs: given the simulator and `valves`, it applies them
    /// for one control step and returns the measurement at its end. `step` passes
    /// `Simulator::step`; a batch, which advances a group of lanes' physics together, passes
    /// `Simulator::step_to` with the lane's new state. The rest of the step (the episode's
    /// checks, the reward, the observation, the episode's end) is the env's, the same for both.
    pub(crate) fn step_with(
        &mut self,
        valves: Valves,
        observation: &mut [f32],
        physics: impl FnOnce(&mut Simulator, Valves) -> Measurement,
    ) -> Result<StepOutcome> {
        self.ensure_running()?;
        let previous_valves = self.simulator.valves();
        let air_before = self.simulator.state().air_mass;
        self.measurement = physics(&mut self.simulator, valves);
        let target = self.targets[self.step_index];
        self.step_index += 1;
        let state = *self.simulator.state();
        let switches = valves.switches_from(&previous_valves);
        // A state past a physical bound (MODEL.md section 9) ends the episode before it is NaN.
        let (reward, terms, reason) = if self.simulator.state_is_physical() {
            self.pipeline.track(&self.measurement, target);
            let air_litres = standard_litres(state.air_mass - air_before);
            let terms = RewardTerms::compute(
                &self.config.reward_weights,
                (target - state.theta).abs(),
                self.stop_angle(),
                switches,
                air_litres,
                self.air_price,
                (state.pressure1 + state.pressure2) / (2.0 * self.supply_pressure()),
            );
            let reason = if self.step_index >= self.episode_steps {
                EndReason::TimeLimit
            } else {
                EndReason::None
            };
            self.last_finite_state = state;
            (terms.total(), terms, reason)
        } else {
            // A non-finite or unphysical state must not leak into a training batch: end with a
            // zero reward and a finite observation; the autoreset gives a fresh state.
            (0.0, RewardTerms::default(), EndReason::NumericalError)
        };
        self.episode_return += reward;
        self.done = reason != EndReason::None;
        self.pipeline.observe(
            &self.measurement,
            self.simulator.valves(),
            &self.targets[self.step_index..],
            observation,
        );
        // The info shows the last finite state where this one is not (a numerical error).
        let (state, air_used) = if reason == EndReason::NumericalError {
            let last = self.last_finite_state;
            (last, standard_litres(last.air_mass))
        } else {
            (state, self.simulator.air_used())
        };
        Ok(StepOutcome {
            reward,
            terminated: reason == EndReason::NumericalError,
            truncated: reason == EndReason::TimeLimit,
            reason,
            info: StepInfo {
                theta: state.theta,
                omega: state.omega,
                pressure1: state.pressure1,
                pressure2: state.pressure2,
                target,
                abs_error: (target - state.theta).abs(),
                air_used,
                valve_switches: switches,
                terms,
                episode_return: self.episode_return,
                episode_length: self.step_index,
            },
        })
    }

    /// This step's command delay, for a batch that runs this lane's physics with others'
    /// (`Simulator::draw_command_delay`).
    pub(crate) fn draw_command_delay(&mut self) -> f64 {
        self.simulator.draw_command_delay()
    }

    /// Test hook: poisons the state so that the next step ends with a numerical error.
    pub fn force_nonfinite(&mut self) {
        self.simulator.force_nonfinite();
    }
}
