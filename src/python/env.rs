//! The `EnvCore` class: one RL environment.

use super::actions::{single_action, ActionMode};
use super::config::{config_from_settings, reward_weights_over, PyEnvConfig};
use super::convert::seed_argument;
use super::parameters::{PyNoise, PyRig};
use super::simulator::{measurement_array, state_dict};
use super::IntoPy;
use crate::task::env::{Env, EnvConfig, InfoValue, StepInfo, StepOutcome, STEP_INFO_KEYS};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyFloat, PyString};
use std::sync::Arc;

/// The config of a core: `config` (default `EnvConfig()`) with `settings` laid over it.
pub(crate) fn resolve_config(
    py: Python<'_>,
    config: Option<&Bound<'_, PyAny>>,
    settings: Option<&Bound<'_, PyDict>>,
) -> PyResult<EnvConfig> {
    let base = match config.filter(|c| !c.is_none()) {
        Some(config) => Some(
            super::convert::class_argument::<PyEnvConfig>("config", "EnvConfig", config)?
                .get()
                .inner
                .clone(),
        ),
        None => None,
    };
    match (base, settings) {
        (Some(base), None) => Ok(base),
        (base, settings) => config_from_settings(py, base.as_ref(), settings),
    }
}

/// The per-step info keys as interned Python strings, made once.
fn info_keys(py: Python<'_>) -> &[Py<PyString>; STEP_INFO_KEYS.len()] {
    static KEYS: PyOnceLock<[Py<PyString>; STEP_INFO_KEYS.len()]> = PyOnceLock::new();
    KEYS.get_or_init(py, || {
        std::array::from_fn(|i| PyString::intern(py, STEP_INFO_KEYS[i]).unbind())
    })
}

pub(crate) fn info_value<'py>(py: Python<'py>, value: InfoValue) -> PyResult<Bound<'py, PyAny>> {
    Ok(match value {
        InfoValue::Float(x) => PyFloat::new(py, x).into_any(),
        InfoValue::Count(n) => n.into_pyobject(py)?.into_any(),
    })
}

/// The info of one step: the per-step entries, plus the episode-end entries when `outcome`
/// ended the episode.
pub(crate) fn info_dict<'py>(
    py: Python<'py>,
    info: &StepInfo,
    outcome: Option<&StepOutcome>,
) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    for (key, (_, value)) in info_keys(py).iter().zip(info.step_entries()) {
        dict.set_item(key.bind(py), info_value(py, value)?)?;
    }
    if let Some(reason) = outcome.and_then(|o| o.reason.name()) {
        dict.set_item(pyo3::intern!(py, "termination_reason"), reason)?;
        dict.set_item(pyo3::intern!(py, "episode_return"), info.episode_return)?;
        dict.set_item(pyo3::intern!(py, "episode_length"), info.episode_length)?;
    }
    Ok(dict)
}

/// What `EnvCore.step` returns: (observation float32, reward, terminated, truncated, info).
type Step<'py> = (
    Bound<'py, PyArray1<f32>>,
    f64,
    bool,
    bool,
    Bound<'py, PyDict>,
);

/// One RL environment (the engine behind `mckibben_env.McKibbenEnv`).
#[pyclass(module = "mckibben_env._core", name = "EnvCore")]
pub struct PyEnvCore {
    pub(crate) inner: Env,
    observation: Vec<f32>,
    action_mode: ActionMode,
}

#[pymethods]
impl PyEnvCore {
    /// An environment of `config` (default `EnvConfig()`), with `settings` (EnvConfig's
    /// field names) laid over it.
    #[new]
    #[pyo3(signature = (config = None, **settings))]
    fn new(
        py: Python<'_>,
        config: Option<&Bound<'_, PyAny>>,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let config = resolve_config(py, config, settings)?;
        let size = config.observation_size();
        let action_mode = config.action_mode;
        Ok(PyEnvCore {
            inner: Env::new(Arc::new(config)).py_err()?,
            observation: vec![0.0; size],
            action_mode,
        })
    }
    /// Lays `weights` (names of `reward_weights`' fields) over the reward weights from the next
    /// step on; the episode goes on. Invalid weights raise `ParameterError` naming the field
    /// and leave the weights as they were.
    #[pyo3(signature = (**weights))]
    fn set_reward_weights(
        &mut self,
        py: Python<'_>,
        weights: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<()> {
        let weights = reward_weights_over(py, self.inner.config(), weights)?;
        self.inner.set_reward_weights(weights).py_err()
    }
    /// Starts an episode; returns (observation, info).
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>)> {
        let seed = seed_argument(seed)?;
        let info = self.inner.reset(seed, &mut self.observation).py_err()?;
        Ok((
            PyArray1::from_slice(py, &self.observation),
            info_dict(py, &info, None)?,
        ))
    }
    /// One control step; returns (observation, reward, terminated, truncated, info).
    fn step<'py>(&mut self, py: Python<'py>, action: &Bound<'_, PyAny>) -> PyResult<Step<'py>> {
        let valves = single_action(action, self.action_mode)?;
        let outcome = self.inner.step(valves, &mut self.observation).py_err()?;
        Ok((
            PyArray1::from_slice(py, &self.observation),
            outcome.reward,
            outcome.terminated,
            outcome.truncated,
            info_dict(py, &outcome.info, Some(&outcome))?,
        ))
    }
    /// The current episode's target angles, one per control step [rad].
    #[getter]
    fn targets<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.targets())
    }
    /// The last reading (the reset's or the last step's): [angle rad, p1 Pa, p2 Pa], float64.
    #[getter]
    fn measurement<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        measurement_array(py, self.inner.measurement())
    }
    /// The targets the next observation shows: the next step's and the preview [rad].
    #[getter]
    fn targets_ahead<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.targets_ahead())
    }
    /// True state: dict(theta, omega, p1, p2).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        state_dict(py, self.inner.simulator().state())
    }
    /// Test hook: poisons the state so the next step ends with termination_reason "numerical_error".
    fn force_nonfinite(&mut self) {
        self.inner.force_nonfinite();
    }
}

getters!(PyEnvCore, |env| {
    /// The environment's settings.
    config: PyEnvConfig => PyEnvConfig::from(env.inner.config().clone());
    observation_size: usize => env.inner.config().observation_size();
    episode_steps: usize => env.inner.config().episode_steps();
    control_dt: f64 => env.inner.config().control_dt;
    /// The current episode's rig (after randomisation).
    rig: PyRig => PyRig::from(env.inner.simulator().geometry().rig);
    noise: PyNoise => PyNoise::from(*env.inner.simulator().noise());
    time: f64 => env.inner.simulator().time();
    step_index: usize => env.inner.step_index();
    /// Current valve states (as applied during the last step).
    valves: [bool; 4] => env.inner.simulator().valves().0;
});
