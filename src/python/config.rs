//! `EnvConfig` for Python, and the one place where an environment's keyword arguments become
//! the core's settings: `config_from_settings`. Fields go through serde straight from the
//! Python objects (`fields`, pythonize), so every setting is named once, in
//! `task::config::EnvConfig`.

use super::convert::shown;
use super::fields::{check_kind, check_no_bools, from_python, plain, repr_of, to_dict};
use super::parameters::{PyMuscle, PyNoise, PyRandomization, PyRig};
use super::{kind_error, IntoPy, ParameterError, TargetError};
use crate::task::config::{EnvConfig, FIELD_DOCS};
use crate::task::randomize::Randomization;
use crate::task::reward::RewardWeights;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyString, PyType};
use pythonize::pythonize;

/// Keyword accepted for compatibility: the named target's parameters, merged into `target`.
const TARGET_KWARGS: &str = "target_kwargs";

/// A binding object given for a setting (`rig=Rig(...)`) as the dict of its fields; None for
/// any other value.
fn binding_fields<'py>(value: &Bound<'py, PyAny>) -> PyResult<Option<Bound<'py, PyAny>>> {
    let py = value.py();
    let fields = if let Ok(rig) = value.cast::<PyRig>() {
        to_dict(py, &rig.get().inner)?
    } else if let Ok(muscle) = value.cast::<PyMuscle>() {
        to_dict(py, &muscle.get().inner)?
    } else if let Ok(noise) = value.cast::<PyNoise>() {
        to_dict(py, &noise.get().inner)?
    } else if let Ok(ranges) = value.cast::<PyRandomization>() {
        to_dict(py, &ranges.get().inner)?
    } else if let Ok(config) = value.cast::<PyEnvConfig>() {
        return Ok(Some(pythonize(py, &config.get().inner)?));
    } else {
        return Ok(None);
    };
    Ok(Some(fields.into_any()))
}

/// `target` (a name, a dict or angles) with the legacy `target_kwargs` merged in:
/// `{"name": target, **target_kwargs}`.
fn merge_target_kwargs<'py>(
    target: Bound<'py, PyAny>,
    kwargs: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let py = kwargs.py();
    let kwargs = kwargs.cast::<PyDict>().map_err(|_| {
        kind_error(format!(
            "target_kwargs = {} is invalid: must be a dict of the target's parameters",
            shown(kwargs)
        ))
    })?;
    let merged = PyDict::new(py);
    if let Ok(named) = target.cast::<PyDict>() {
        merged.update(named.as_mapping())?;
    } else if target.is_instance_of::<PyString>() {
        merged.set_item("name", target)?;
    } else if kwargs.is_empty() {
        return Ok(target);
    } else {
        return Err(TargetError::new_err(
            "invalid target: target_kwargs applies to a named target, not to an array of angles",
        ));
    }
    merged.update(kwargs.as_mapping())?;
    Ok(merged.into_any())
}

/// The settings given as a bool (`noise=False`, `randomize=True`) besides the bool fields.
const FLAG_SETTINGS: [&str; 2] = ["noise", "randomize"];

/// The kind template `check_kind` compares a setting with: the field's default, or for
/// `randomize` (off, None, by default) the default ranges.
fn kind_template<'py>(
    py: Python<'py>,
    key: &str,
    defaults: &Bound<'py, PyDict>,
) -> PyResult<Option<Bound<'py, PyAny>>> {
    if key == "randomize" {
        return Ok(Some(to_dict(py, &Randomization::default())?.into_any()));
    }
    defaults.get_item(key)
}

/// The reward weights of `current` with `weights` (names of `reward_weights`' fields) laid
/// over them, checked as `EnvConfig` checks them: what `set_reward_weights` of the single env
/// and of the batch take.
pub(crate) fn reward_weights_over(
    py: Python<'_>,
    current: &EnvConfig,
    weights: Option<&Bound<'_, PyDict>>,
) -> PyResult<RewardWeights> {
    let merged = pythonize(py, &current.reward_weights)?.cast_into::<PyDict>()?;
    if let Some(weights) = weights {
        merged.update(weights.as_mapping())?;
    }
    let settings = PyDict::new(py);
    settings.set_item("reward_weights", merged)?;
    Ok(config_from_settings(py, Some(current), Some(&settings))?.reward_weights)
}

/// The settings of `base` (the defaults when `None`) with `settings` (keyword arguments named
/// like `EnvConfig`'s fields) laid over them, converted and validated.
pub(crate) fn config_from_settings(
    py: Python<'_>,
    base: Option<&EnvConfig>,
    settings: Option<&Bound<'_, PyDict>>,
) -> PyResult<EnvConfig> {
    let merged = match base {
        Some(config) => pythonize(py, config)?.cast_into::<PyDict>()?,
        None => PyDict::new(py),
    };
    if let Some(settings) = settings {
        let defaults = pythonize(py, &EnvConfig::default())?.cast_into::<PyDict>()?;
        for (key, value) in settings.iter() {
            let key: String = key.extract().map_err(|_| {
                ParameterError::new_err("setting names must be strings (EnvConfig's field names)")
            })?;
            if key == TARGET_KWARGS {
                continue;
            }
            if value.is_none() {
                // None stands for the field's default (for `randomize` that is "off").
                match defaults.get_item(&key)? {
                    Some(default) => merged.set_item(&key, default)?,
                    None => merged.set_item(&key, value)?, // unknown: serde names it
                }
                continue;
            }
            let path = format!("EnvConfig.{key}");
            let mut value = plain(&path, &value, &binding_fields)?;
            let flag = FLAG_SETTINGS.contains(&key.as_str()) && value.is_instance_of::<PyBool>();
            if let (false, Some(default)) = (flag, kind_template(py, &key, &defaults)?) {
                value = check_kind(&path, &value, &default)?;
            }
            merged.set_item(&key, value)?;
        }
        if let Some(kwargs) = settings.get_item(TARGET_KWARGS)? {
            if !kwargs.is_none() {
                let target = match merged.get_item("target")? {
                    Some(target) => target,
                    None => pythonize(py, &EnvConfig::default().target)?,
                };
                let path = format!("EnvConfig.{TARGET_KWARGS}");
                let kwargs = plain(&path, &kwargs, &binding_fields)?;
                check_no_bools(&path, &kwargs)?;
                merged.set_item("target", merge_target_kwargs(target, &kwargs)?)?;
            }
        }
    }
    let config: EnvConfig = from_python("EnvConfig", merged.as_any(), |path, message| {
        if path.starts_with("target") {
            TargetError::new_err(message)
        } else {
            ParameterError::new_err(message)
        }
    })?;
    config.validate().py_err()?;
    Ok(config)
}

/// Every setting of an environment; keyword arguments named like the fields. See
/// `EnvConfig.field_docs()` and `help(mckibben_env.McKibbenEnv)` for each field's meaning,
/// unit and default.
#[pyclass(frozen, module = "mckibben_env._core", name = "EnvConfig")]
pub struct PyEnvConfig {
    pub(crate) inner: EnvConfig,
}

#[pymethods]
impl PyEnvConfig {
    #[new]
    #[pyo3(signature = (**settings))]
    fn new(py: Python<'_>, settings: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        Ok(PyEnvConfig {
            inner: config_from_settings(py, None, settings)?,
        })
    }
    /// A copy with the given settings changed (validated like the constructor).
    #[pyo3(signature = (**changes))]
    fn replace(&self, py: Python<'_>, changes: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        Ok(PyEnvConfig {
            inner: config_from_settings(py, Some(&self.inner), changes)?,
        })
    }
    /// The settings as plain Python values (JSON-ready): nested dicts for the rig, noise and
    /// randomisation, the target as `{"name": ..., parameters}` or a list of angles.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(pythonize(py, &self.inner)?)
    }
    #[classmethod]
    fn from_dict(
        _cls: &Bound<'_, PyType>,
        py: Python<'_>,
        fields: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let fields = super::convert::dict_argument("EnvConfig.from_dict fields", fields)?;
        Ok(PyEnvConfig {
            inner: config_from_settings(py, None, Some(&fields))?,
        })
    }
    /// (name, meaning with unit) of every field, in order.
    #[staticmethod]
    fn field_docs() -> Vec<(&'static str, &'static str)> {
        FIELD_DOCS.to_vec()
    }
    /// Any other field, as `to_dict` gives it.
    fn __getattr__<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
        let fields = pythonize(py, &self.inner)?.cast_into::<PyDict>()?;
        fields.get_item(name)?.ok_or_else(|| {
            pyo3::exceptions::PyAttributeError::new_err(format!(
                "EnvConfig has no attribute {name:?}"
            ))
        })
    }
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_of(
            "EnvConfig",
            &pythonize(py, &self.inner)?.cast_into::<PyDict>()?,
        )
    }
}
frozen_value_methods!(PyEnvConfig, pythonize);

getters!(PyEnvConfig, |config| {
    /// The rig, as a `Rig`.
    rig: PyRig => PyRig::from(config.inner.rig);
    /// The sensor noise, as a `Noise`.
    noise: PyNoise => PyNoise::from(config.inner.noise);
    /// The randomisation ranges, as a `Randomization`, or None.
    randomize: Option<PyRandomization> => config.inner.randomize.map(PyRandomization::from);
    /// Control steps per episode: `round(episode_seconds / control_dt)`.
    episode_steps: usize => config.inner.episode_steps();
    observation_size: usize => config.inner.observation_size();
});

impl From<EnvConfig> for PyEnvConfig {
    fn from(inner: EnvConfig) -> Self {
        PyEnvConfig { inner }
    }
}
