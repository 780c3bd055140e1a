//! The `BatchCore` class: N environments stepped in Rust with the GIL released.

use super::actions::{batch_actions, ActionMode};
use super::config::{reward_weights_over, PyEnvConfig};
use super::convert::{
    array_argument, count_argument, describe, seed_argument, text_argument, text_or,
};
use super::env::{info_dict, resolve_config};
use super::parameters::PyRig;
use super::{IntoPy, ParameterError};
use crate::task::batch::{Autoreset, Batch, LaneOutcome};
use crate::task::env::{InfoValue, STEP_INFO_KEYS};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyInt, PyList};

/// What `BatchCore.step` returns: fresh arrays of every lane's observation (N, D) float32,
/// reward (N,) float64, terminated (N,) and truncated (N,).
type LaneSteps<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
);

/// N environments stepped in Rust (the engine behind the vector envs).
#[pyclass(module = "mckibben_env._core", name = "BatchCore")]
pub struct PyBatchCore {
    pub(crate) inner: Batch,
    action_mode: ActionMode,
}

pub(crate) fn observations_array<'py>(
    py: Python<'py>,
    data: &[f32],
    rows: usize,
    columns: usize,
) -> Bound<'py, PyArray2<f32>> {
    Array2::from_shape_vec((rows, columns), data.to_vec())
        .expect("shape matches")
        .into_pyarray(py)
}

pub(crate) fn lane_column<'py, T: numpy::Element>(
    py: Python<'py>,
    outcomes: &[LaneOutcome],
    pick: impl Fn(&LaneOutcome) -> T,
) -> Bound<'py, PyArray1<T>> {
    Array1::from_iter(outcomes.iter().map(pick)).into_pyarray(py)
}

#[pymethods]
impl PyBatchCore {
    /// `num_envs` environments of `config` (default `EnvConfig()`), with `settings`
    /// (EnvConfig's field names) laid over it.
    #[new]
    #[pyo3(
        signature = (num_envs, config = None, autoreset_mode = None, **settings),
        text_signature = "(num_envs, config=None, autoreset_mode='next_step', **settings)"
    )]
    fn new(
        py: Python<'_>,
        num_envs: &Bound<'_, PyAny>,
        config: Option<&Bound<'_, PyAny>>,
        autoreset_mode: Option<&Bound<'_, PyAny>>,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let num_envs = count_argument("num_envs", num_envs)?;
        let config = resolve_config(py, config, settings)?;
        let action_mode = config.action_mode;
        let autoreset =
            Autoreset::parse(&text_or("autoreset_mode", autoreset_mode, "next_step")?).py_err()?;
        Ok(PyBatchCore {
            inner: Batch::new(num_envs, config, autoreset).py_err()?,
            action_mode,
        })
    }

    /// Replaces the reward weights of every lane from the next step on: `weights` (names of
    /// `reward_weights`' fields) laid over the current ones, checked as `EnvConfig` checks them.
    /// The episodes in progress go on (a price that changes during training).
    #[pyo3(signature = (**weights))]
    fn set_reward_weights(
        &mut self,
        py: Python<'_>,
        weights: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<()> {
        let weights = reward_weights_over(py, self.inner.lanes()[0].config(), weights)?;
        self.inner.set_reward_weights(weights).py_err()
    }

    /// Resets lanes: `seeds` None (unseeded), an int s (lane i gets s + i), or a list of N
    /// ints/None; `mask` (N,) bools restricts the reset to some lanes. Returns observations (N, D).
    #[pyo3(signature = (seeds = None, mask = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<&Bound<'_, PyAny>>,
        mask: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.inner.num_envs();
        let seeds: Vec<Option<u64>> = match seeds {
            None => vec![None; n],
            Some(object) if object.is_none() => vec![None; n],
            // A Python or numpy integer (not a bool, which seed_argument refuses).
            Some(object)
                if object.is_instance_of::<PyInt>()
                    || (!object.is_instance_of::<PyList>() && object.hasattr("__index__")?) =>
            {
                let base = seed_argument(Some(object))?.ok_or_else(|| {
                    ParameterError::new_err("seeds = None given as an integer is invalid")
                })?;
                (0..n as u64).map(|i| Some(base.wrapping_add(i))).collect()
            }
            Some(object) => {
                let items: Vec<Bound<'_, PyAny>> = object
                    .try_iter()
                    .and_then(|it| it.collect())
                    .map_err(|_| ParameterError::new_err(format!("seeds = {} is invalid: must be None, an int, or a list of {n} ints/None", describe(object))))?;
                if items.len() != n {
                    return Err(ParameterError::new_err(format!(
                        "seeds has {} entries; must have one per lane ({n})",
                        items.len()
                    )));
                }
                items
                    .iter()
                    .map(|item| seed_argument(Some(item)))
                    .collect::<PyResult<_>>()?
            }
        };
        let mask = match mask.filter(|m| !m.is_none()) {
            Some(m) => {
                let m: PyReadonlyArray1<'_, bool> = array_argument("mask", "bool", m)?;
                let values: Vec<bool> = m.as_array().iter().copied().collect();
                if values.len() != n {
                    return Err(ParameterError::new_err(format!(
                        "mask has {} entries; must have one per lane ({n})",
                        values.len()
                    )));
                }
                Some(values)
            }
            None => None,
        };
        self.inner.reset(&seeds, mask.as_deref()).py_err()?;
        Ok(observations_array(
            py,
            &self.inner.observations,
            n,
            self.inner.observation_size(),
        ))
    }

    /// Steps every lane (GIL released); returns fresh arrays (obs (N, D) f32, reward (N,) f64,
    /// terminated (N,) bool, truncated (N,) bool).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'_, PyAny>,
    ) -> PyResult<LaneSteps<'py>> {
        let n = self.inner.num_envs();
        let actions = batch_actions(actions, n, self.action_mode)?;
        let batch = &mut self.inner;
        py.detach(|| batch.step(&actions)).py_err()?;
        let outcomes = &self.inner.outcomes;
        Ok((
            observations_array(
                py,
                &self.inner.observations,
                n,
                self.inner.observation_size(),
            ),
            lane_column(py, outcomes, |o| o.outcome.reward),
            lane_column(py, outcomes, |o| o.outcome.terminated),
            lane_column(py, outcomes, |o| o.outcome.truncated),
        ))
    }

    /// Per-lane details of the last step (or reset) as (N,) arrays; see docs/CORE_API.md.
    fn last_info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let o = &self.inner.outcomes;
        let dict = PyDict::new(py);
        // One pass over the lanes fills a column per per-step key (floats, or counts).
        // A column per per-step key, floats or counts as the key holds (every lane alike).
        for (position, key) in STEP_INFO_KEYS.iter().enumerate() {
            let value = |lane: &LaneOutcome| lane.outcome.info.entry(position);
            match o.first().map(value) {
                Some(InfoValue::Count(_)) => dict.set_item(
                    key,
                    lane_column(py, o, |lane| match value(lane) {
                        InfoValue::Count(n) => n,
                        InfoValue::Float(x) => x as i64,
                    }),
                )?,
                _ => dict.set_item(
                    key,
                    lane_column(py, o, |lane| match value(lane) {
                        InfoValue::Float(x) => x,
                        InfoValue::Count(n) => n as f64,
                    }),
                )?,
            }
        }
        dict.set_item(
            "episode_return",
            lane_column(py, o, |l| l.outcome.info.episode_return),
        )?;
        dict.set_item(
            "episode_length",
            lane_column(py, o, |l| l.outcome.info.episode_length as i64),
        )?;
        dict.set_item(
            "termination_code",
            lane_column(py, o, |l| l.outcome.reason as i8),
        )?;
        dict.set_item("autoreset", lane_column(py, o, |l| l.autoreset))?;
        let n = self.inner.num_envs();
        dict.set_item(
            "final_obs",
            observations_array(
                py,
                &self.inner.final_observations,
                n,
                self.inner.observation_size(),
            ),
        )?;
        Ok(dict)
    }

    /// One dict per lane of the last step's per-step info, with exactly the single env's
    /// per-step keys (what stable-baselines3 wants as `infos`); built here because a Python
    /// loop over lanes cost as much as the physics.
    fn lane_infos<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let dicts: PyResult<Vec<_>> = self
            .inner
            .outcomes
            .iter()
            .map(|lane| info_dict(py, &lane.outcome.info, None))
            .collect();
        PyList::new(py, dicts?)
    }
    #[getter]
    fn autoreset_mode(&self) -> &'static str {
        match self.inner.autoreset {
            Autoreset::NextStep => "next_step",
            Autoreset::SameStep => "same_step",
            Autoreset::Disabled => "disabled",
        }
    }
    /// Changes the autoreset mode ("next_step", "same_step" or "disabled").
    #[setter]
    fn set_autoreset_mode(&mut self, mode: &Bound<'_, PyAny>) -> PyResult<()> {
        self.inner.autoreset =
            Autoreset::parse(&text_argument("autoreset_mode", mode)?).py_err()?;
        Ok(())
    }
    /// The rig of every lane's current episode.
    fn rigs(&self) -> Vec<PyRig> {
        self.inner
            .lanes()
            .iter()
            .map(|l| PyRig::from(l.simulator().geometry().rig))
            .collect()
    }
    /// Target angles of one lane's current episode [rad].
    fn targets<'py>(
        &self,
        py: Python<'py>,
        lane: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let lane = count_argument("lane", lane)?;
        let lanes = self.inner.lanes();
        let env = lanes.get(lane).ok_or_else(|| {
            ParameterError::new_err(format!(
                "lane = {lane} is invalid: must be in [0, {})",
                lanes.len()
            ))
        })?;
        Ok(PyArray1::from_slice(py, env.targets()))
    }
    /// Test hook: poisons one lane's state (see EnvCore.force_nonfinite).
    fn force_nonfinite(&mut self, lane: &Bound<'_, PyAny>) -> PyResult<()> {
        let lane = count_argument("lane", lane)?;
        if lane >= self.inner.num_envs() {
            return Err(ParameterError::new_err(format!(
                "lane = {lane} is invalid: must be in [0, {})",
                self.inner.num_envs()
            )));
        }
        self.inner.force_nonfinite(lane).py_err()?;
        Ok(())
    }
}

getters!(PyBatchCore, |batch| {
    /// The settings every lane shares.
    config: PyEnvConfig => PyEnvConfig::from(batch.inner.lanes()[0].config().clone());
    num_envs: usize => batch.inner.num_envs();
    observation_size: usize => batch.inner.observation_size();
    episode_steps: usize => batch.inner.lanes()[0].config().episode_steps();
    control_dt: f64 => batch.inner.lanes()[0].config().control_dt;
});
