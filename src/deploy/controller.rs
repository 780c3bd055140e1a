//! One exported controller driving one rig: raw readings and the targets ahead in, four valve
//! states out, through the env's observation pipeline.

use crate::control::{validate_gains, Gains, PidMemory, PidSettings, Preview};
use crate::deploy::artefact::{Artefact, ControllerSpec, PidSpec};
use crate::deploy::network::Network;
use crate::error::{Error, Result};
use crate::physics::rig::Rig;
use crate::physics::sensor::Measurement;
use crate::physics::valve::Valves;
use crate::task::config::EnvConfig;
use crate::task::pipeline::ObservationPipeline;

#[derive(Debug, Clone, PartialEq)]
enum Policy {
    Mlp(Network),
    Pid {
        gains: Gains,
        settings: PidSettings,
        preview: Preview,
        memory: PidMemory,
    },
}

/// A controller loaded from an `Artefact`. `step` is called once per control period with the
/// period's readings and the targets ahead; `reset` starts an episode (the next `step` is its
/// first, as after the env's `reset`).
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    artefact: Artefact,
    pipeline: ObservationPipeline,
    policy: Policy,
    observation: Vec<f32>,
    /// The valve states of the last step (closed before an episode's first).
    valves: Valves,
    /// The target the last step's valves tracked; `None` before an episode's first step.
    tracked_target: Option<f64>,
}

impl Controller {
    /// Loads and checks an artefact given as JSON text.
    pub fn from_json(text: &str) -> Result<Self> {
        Controller::new(Artefact::from_json(text)?)
    }

    /// Checks `artefact` (its env settings as `EnvConfig::validate` does, the network's sizes
    /// against the observation, the PID's settings as `PIDPolicy` does).
    pub fn new(artefact: Artefact) -> Result<Self> {
        let config = &artefact.env;
        config.validate()?;
        let mut pipeline = ObservationPipeline::new(config);
        pipeline.set_rig(&config.rig.geometry()?);
        let policy = match &artefact.controller {
            ControllerSpec::Mlp(spec) => {
                Policy::Mlp(Network::new(spec, pipeline.size(), config.action_mode)?)
            }
            ControllerSpec::Pid(spec) => pid_policy(spec, config)?,
        };
        Ok(Controller {
            observation: vec![0.0; pipeline.size()],
            pipeline,
            policy,
            valves: Valves::default(),
            tracked_target: None,
            artefact,
        })
    }

    pub fn artefact(&self) -> &Artefact {
        &self.artefact
    }
    /// The env settings the controller was made for.
    pub fn config(&self) -> &EnvConfig {
        &self.artefact.env
    }
    /// `"mlp"` or `"pid"`.
    pub fn kind(&self) -> &'static str {
        match self.policy {
            Policy::Mlp(_) => "mlp",
            Policy::Pid { .. } => "pid",
        }
    }
    /// Targets each `step` needs: the next step's target and the preview.
    pub fn targets_needed(&self) -> usize {
        self.pipeline.targets_needed()
    }
    /// The last step's observation, in the env's layout.
    pub fn observation(&self) -> &[f32] {
        &self.observation
    }
    /// The last step's valve states.
    pub fn valves(&self) -> Valves {
        self.valves
    }

    /// Shows `rig` in the observation's rig entries (`observe_rig`) from the next step on:
    /// the rig driven, when it is not the artefact's.
    pub fn set_rig(&mut self, rig: &Rig) -> Result<()> {
        self.pipeline.set_rig(&rig.geometry()?);
        Ok(())
    }

    /// Starts an episode: the pipeline's, the PID's and the LSTM's memory are cleared and the valves
    /// count as closed.
    pub fn reset(&mut self) {
        self.tracked_target = None;
        self.valves = Valves::default();
        match &mut self.policy {
            Policy::Mlp(network) => network.reset(),
            Policy::Pid { memory, .. } => *memory = PidMemory::default(),
        }
    }

    /// One control period: the valve states to apply from `reading` (measured at the end of the
    /// last period) and `targets`, the next period's target followed by at least
    /// `preview_steps` targets after it [rad]. Refused, changing nothing, when `targets` is
    /// short or a value is not finite.
    pub fn step(&mut self, reading: &Measurement, targets: &[f64]) -> Result<Valves> {
        let needed = self.targets_needed();
        if targets.len() < needed {
            return Err(Error::parameter(
                "targets",
                format!("{} values", targets.len()),
                format!("at least {needed} (the next target and preview_steps after it)"),
            ));
        }
        let targets = &targets[..needed];
        for (name, value) in [
            ("angle", reading.angle),
            ("pressure1", reading.pressure1),
            ("pressure2", reading.pressure2),
        ]
        .into_iter()
        .chain(targets.iter().map(|&target| ("targets", target)))
        {
            if !value.is_finite() {
                return Err(Error::parameter(name, value, "finite"));
            }
        }
        match self.tracked_target {
            None => self
                .pipeline
                .start(reading, self.valves, targets, &mut self.observation),
            Some(tracked) => {
                self.pipeline.track(reading, tracked);
                self.pipeline
                    .observe(reading, self.valves, targets, &mut self.observation);
            }
        }
        self.tracked_target = Some(targets[0]);
        self.valves = match &mut self.policy {
            Policy::Mlp(network) => network.act(&self.observation),
            Policy::Pid {
                gains,
                settings,
                preview,
                memory,
            } => {
                // The PID reads the observation's float32 entries, as `PIDPolicy` does.
                let feedback = preview.read(&self.observation);
                memory.act(gains, settings, feedback.measured_angle, feedback.setpoint)
            }
        };
        Ok(self.valves)
    }
}

/// The PID of `spec`, checked as `PIDPolicy` checks it and against `config`'s observation.
fn pid_policy(spec: &PidSpec, config: &EnvConfig) -> Result<Policy> {
    let file = &spec.settings;
    let gains = spec.gains.as_array();
    validate_gains(&gains)?;
    let settings = file.pid_settings()?;
    if file.control_dt != config.control_dt {
        return Err(Error::parameter(
            "controller.settings.control_dt",
            file.control_dt,
            format!("the env's control_dt = {}", config.control_dt),
        ));
    }
    let preview = file.preview()?;
    preview.check_fits(config.observation_size())?;
    Ok(Policy::Pid {
        gains,
        settings,
        preview,
        memory: PidMemory::default(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::settings::ControllerSettings;
    use crate::deploy::artefact::{PidGains, FORMAT, VERSION};
    use crate::task::env::Env;
    use crate::task::randomize::Randomization;
    use std::sync::Arc;

    fn pid_artefact(env: EnvConfig) -> Artefact {
        Artefact {
            format: FORMAT.into(),
            version: VERSION,
            controller: ControllerSpec::Pid(PidSpec {
                gains: PidGains::from_array([1.5, 0.2, 0.12, 0.9, 0.23, 0.09]),
                settings: ControllerSettings {
                    control_dt: env.control_dt,
                    pwm_period: 10,
                    preview_steps: 3,
                    ..ControllerSettings::default()
                },
            }),
            env,
        }
    }

    #[test]
    fn the_controller_observes_exactly_as_the_env_from_raw_readings() {
        let config = EnvConfig {
            randomize: Some(Randomization::default()),
            episode_seconds: 2.0,
            ..crate::testing::config_with_every_block()
        };
        let mut env = Env::new(Arc::new(config.clone())).expect("valid");
        let mut controller = Controller::new(pid_artefact(config.clone())).expect("valid");
        let mut observation = vec![0.0_f32; config.observation_size()];
        for episode in 0..3 {
            env.reset(Some(episode), &mut observation).expect("reset");
            controller.reset();
            controller
                .set_rig(&env.simulator().geometry().rig)
                .expect("a valid rig");
            while !env.is_done() {
                let valves = controller
                    .step(env.measurement(), env.targets_ahead())
                    .expect("finite");
                assert_eq!(controller.observation(), &observation[..]);
                env.step(valves, &mut observation).expect("running");
            }
        }
    }

    #[test]
    fn an_artefact_round_trips_through_json() {
        let artefact = pid_artefact(EnvConfig {
            preview_steps: 3,
            ..EnvConfig::default()
        });
        let back = Artefact::from_json(&artefact.to_json()).expect("reads back");
        assert_eq!(back, artefact);
    }

    #[test]
    fn a_pid_shift_beyond_the_preview_is_refused() {
        let error = Controller::new(pid_artefact(EnvConfig::default())).expect_err("no preview");
        assert!(error.to_string().contains("preview_steps"), "{error}");
    }
}
