//! The `EnvCore` class: one RL environment.

use super::actions::{single_action, ActionMode};
use super::convert::{describe, float_field, noise_argument, seed_argument};
use super::parameters::{PyNoise, PyRandomization, PyRig};
use super::simulator::state_dict;
use super::{IntoPy, ParameterError, TargetError};
use crate::physics::valve::ValveModel;
use crate::task::env::{Env, EnvConfig, InfoValue, StepInfo, StepOutcome, STEP_INFO_KEYS};
use crate::task::reward::RewardWeights;
use crate::task::target::Target;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyFloat, PyString};
use std::sync::Arc;

pub(crate) fn float_pairs(
    owner: &str,
    dict: Option<&Bound<'_, PyDict>>,
) -> PyResult<Vec<(String, f64)>> {
    let mut pairs = Vec::new();
    if let Some(dict) = dict {
        for (key, value) in dict.iter() {
            let key: String = key.extract().map_err(|_| {
                ParameterError::new_err(format!(
                    "{owner} keys must be strings; got {}",
                    key.repr().map(|r| r.to_string()).unwrap_or_default()
                ))
            })?;
            let number = float_field(&format!("{owner}.{key}"), &value)?;
            pairs.push((key, number));
        }
    }
    Ok(pairs)
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn env_config(
    rig: Option<PyRef<'_, PyRig>>,
    valve_model: &str,
    noise: Option<&Bound<'_, PyAny>>,
    control_dt: f64,
    substep: f64,
    episode_steps: i64,
    target: &str,
    target_kwargs: Option<&Bound<'_, PyDict>>,
    target_array: Option<&Bound<'_, PyAny>>,
    reward_weights: Option<&Bound<'_, PyDict>>,
    randomization: Option<PyRef<'_, PyRandomization>>,
    preview_steps: i64,
) -> PyResult<EnvConfig> {
    if episode_steps < 1 {
        return Err(ParameterError::new_err(format!(
            "episode_steps = {episode_steps} is invalid: must be >= 1"
        )));
    }
    if !(0..=1000).contains(&preview_steps) {
        return Err(ParameterError::new_err(format!(
            "preview_steps = {preview_steps} is invalid: must be in [0, 1000]"
        )));
    }
    let array = match target_array {
        Some(object) if !object.is_none() => {
            let numpy = object.py().import("numpy")?;
            let converted = numpy
                .call_method1("asarray", (object, "float64"))
                .map_err(|_| {
                    TargetError::new_err(format!(
                        "invalid target: target_array must be a 1-D array of angles [rad]; got {}",
                        describe(object)
                    ))
                })?;
            let array = converted.cast::<PyArray1<f64>>().map_err(|_| {
                TargetError::new_err(format!(
                    "invalid target: target_array must be 1-D; got {}",
                    describe(&converted)
                ))
            })?;
            Some(array.to_vec()?)
        }
        _ => None,
    };
    let target =
        Target::named(target, &float_pairs("target_kwargs", target_kwargs)?, array).py_err()?;
    Ok(EnvConfig {
        rig: rig.map(|r| r.inner).unwrap_or_default(),
        valve_model: ValveModel::parse(valve_model).py_err()?,
        noise: noise.map(noise_argument).transpose()?.unwrap_or_default(),
        control_dt,
        substep,
        episode_steps: episode_steps as usize,
        target,
        reward: RewardWeights::from_pairs(&float_pairs("reward_weights", reward_weights)?)
            .py_err()?,
        randomization: randomization.map(|r| r.inner),
        preview_steps: preview_steps as usize,
    })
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

/// One RL environment (the engine behind `mckibben_env.McKibbenEnv`).
#[pyclass(module = "mckibben_env._core", name = "EnvCore")]
pub struct PyEnvCore {
    pub(crate) inner: Env,
    observation: Vec<f32>,
    action_mode: ActionMode,
}

#[pymethods]
impl PyEnvCore {
    #[new]
    #[pyo3(signature = (rig = None, valve_model = "ramp", noise = None, control_dt = 0.01, substep = 0.001, episode_steps = 1000,
        target = "random_steps", target_kwargs = None, target_array = None, reward_weights = None, randomization = None,
        preview_steps = 0, action_mode = "multibinary"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        rig: Option<PyRef<'_, PyRig>>,
        valve_model: &str,
        noise: Option<&Bound<'_, PyAny>>,
        control_dt: f64,
        substep: f64,
        episode_steps: i64,
        target: &str,
        target_kwargs: Option<&Bound<'_, PyDict>>,
        target_array: Option<&Bound<'_, PyAny>>,
        reward_weights: Option<&Bound<'_, PyDict>>,
        randomization: Option<PyRef<'_, PyRandomization>>,
        preview_steps: i64,
        action_mode: &str,
    ) -> PyResult<Self> {
        let config = env_config(
            rig,
            valve_model,
            noise,
            control_dt,
            substep,
            episode_steps,
            target,
            target_kwargs,
            target_array,
            reward_weights,
            randomization,
            preview_steps,
        )?;
        let size = config.observation_size();
        Ok(PyEnvCore {
            inner: Env::new(Arc::new(config)).py_err()?,
            observation: vec![0.0; size],
            action_mode: ActionMode::parse(action_mode)?,
        })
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
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'_, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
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
    #[getter]
    fn observation_size(&self) -> usize {
        self.inner.config().observation_size()
    }
    #[getter]
    fn episode_steps(&self) -> usize {
        self.inner.config().episode_steps
    }
    #[getter]
    fn control_dt(&self) -> f64 {
        self.inner.config().control_dt
    }
    /// The current episode's rig (after randomisation).
    #[getter]
    fn rig(&self) -> PyRig {
        PyRig {
            inner: self.inner.simulator().geometry.rig,
        }
    }
    #[getter]
    fn noise(&self) -> PyNoise {
        PyNoise {
            inner: self.inner.simulator().noise,
        }
    }
    #[getter]
    fn time(&self) -> f64 {
        self.inner.simulator().time()
    }
    #[getter]
    fn step_index(&self) -> usize {
        self.inner.step_index()
    }
    /// The current episode's target angles, one per control step [rad].
    #[getter]
    fn targets<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.targets())
    }
    /// True state: dict(theta, omega, p1, p2).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        state_dict(py, &self.inner.simulator().state)
    }
    /// Current valve states (as applied during the last step).
    #[getter]
    fn valves(&self) -> [bool; 4] {
        self.inner.simulator().valves.0
    }
    /// Test hook: poisons the state so the next step ends with termination_reason "numerical_error".
    fn force_nonfinite(&mut self) {
        self.inner.force_nonfinite();
    }
}
