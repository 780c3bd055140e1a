//! `EnvConfig` for Python, and the one place where an environment's keyword arguments become
//! the core's settings: `config_from_settings`. Fields go through serde straight from the
//! Python objects (pythonize), so every setting is named once, in `task::config::EnvConfig`.

use super::convert::to_dict;
use super::parameters::{PyMuscle, PyNoise, PyRandomization, PyRig};
use super::{kind_error, IntoPy, ParameterError, TargetError};
use crate::task::config::{EnvConfig, FIELD_DOCS};
use crate::task::reward::RewardWeights;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple, PyType};
use pythonize::{pythonize, Depythonizer};

/// Keyword accepted for compatibility: the named target's parameters, merged into `target`.
const TARGET_KWARGS: &str = "target_kwargs";

/// A Python value as serde should see it: parameter objects become their field dicts, numpy
/// arrays and scalars plain lists and numbers, dicts are converted entry by entry.
fn plain<'py>(value: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let py = value.py();
    if let Ok(rig) = value.cast::<PyRig>() {
        return Ok(to_dict(py, &rig.get().inner)?.into_any());
    }
    if let Ok(muscle) = value.cast::<PyMuscle>() {
        return Ok(to_dict(py, &muscle.get().inner)?.into_any());
    }
    if let Ok(noise) = value.cast::<PyNoise>() {
        return Ok(to_dict(py, &noise.get().inner)?.into_any());
    }
    if let Ok(ranges) = value.cast::<PyRandomization>() {
        return Ok(to_dict(py, &ranges.get().inner)?.into_any());
    }
    if let Ok(config) = value.cast::<PyEnvConfig>() {
        return Ok(pythonize(py, &config.get().inner)?);
    }
    if let Ok(dict) = value.cast::<PyDict>() {
        let converted = PyDict::new(py);
        for (key, item) in dict.iter() {
            converted.set_item(key, plain(&item)?)?;
        }
        return Ok(converted.into_any());
    }
    // numpy arrays and numpy scalars (an int64 is no Python int).
    if !value.is_instance_of::<PyString>() && value.hasattr("tolist")? {
        return value.call_method0("tolist");
    }
    Ok(value.clone())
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
            kwargs.repr().map(|r| r.to_string()).unwrap_or_default()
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

/// Checks that `value` has the kind of `default` (the field's default, as pythonize gives it):
/// a bool or a string is not a number, a number is not a string; dicts are checked entry by
/// entry. Serde would take `True` as 1.0, and its messages name Rust types, not Python ones.
fn check_kind(path: &str, value: &Bound<'_, PyAny>, default: &Bound<'_, PyAny>) -> PyResult<()> {
    let invalid = |kind: &str| {
        kind_error(format!(
            "EnvConfig.{path} = {} is invalid: must be {kind}",
            value.repr().map(|r| r.to_string()).unwrap_or_default()
        ))
    };
    let is_number = |object: &Bound<'_, PyAny>| {
        (object.is_instance_of::<PyFloat>() || object.is_instance_of::<PyInt>())
            && !object.is_instance_of::<PyBool>()
    };
    if default.is_instance_of::<PyBool>() {
        if !value.is_instance_of::<PyBool>() {
            return Err(invalid("True or False"));
        }
    } else if default.is_instance_of::<PyInt>() {
        if !value.is_instance_of::<PyInt>() || value.is_instance_of::<PyBool>() {
            return Err(invalid("an integer"));
        }
        // Every integer setting is a count: a negative one is a wrong value, not a wrong kind.
        if value.lt(0)? {
            return Err(ParameterError::new_err(format!(
                "EnvConfig.{path} = {} is invalid: must be a non-negative integer",
                value.repr()?
            )));
        }
    } else if default.is_instance_of::<PyFloat>() {
        if !is_number(value) {
            return Err(invalid("a real number"));
        }
    } else if default.is_instance_of::<PyString>() && !value.is_instance_of::<PyString>() {
        return Err(invalid("a string"));
    } else if default.is_instance_of::<PyList>() {
        // Every list setting is a list of numbers (`average_seconds`).
        let items = value
            .cast::<PyList>()
            .map(|list| list.iter().collect::<Vec<_>>())
            .or_else(|_| value.cast::<PyTuple>().map(|tuple| tuple.iter().collect()));
        match items {
            Ok(items) if items.iter().all(is_number) => {}
            _ => return Err(invalid("a list of real numbers")),
        }
    } else if let (Ok(defaults), Ok(values)) = (default.cast::<PyDict>(), value.cast::<PyDict>()) {
        for (key, item) in values.iter() {
            if let Some(default_item) = defaults.get_item(&key)? {
                check_kind(&format!("{path}.{key}"), &item, &default_item)?;
            }
        }
    }
    Ok(())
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
            let value = plain(&value)?;
            if let Some(default) = defaults.get_item(&key)? {
                check_kind(&key, &value, &default)?;
            }
            merged.set_item(&key, value)?;
        }
        if let Some(kwargs) = settings.get_item(TARGET_KWARGS)? {
            if !kwargs.is_none() {
                let target = match merged.get_item("target")? {
                    Some(target) => target,
                    None => pythonize(py, &EnvConfig::default().target)?,
                };
                merged.set_item("target", merge_target_kwargs(target, &plain(&kwargs)?)?)?;
            }
        }
    }
    let mut deserializer = Depythonizer::from_object(merged.as_any());
    let config: EnvConfig =
        serde_path_to_error::deserialize(&mut deserializer).map_err(|error| {
            let path = error.path().to_string();
            let message = format!("EnvConfig.{path}: {}", error.inner());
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
    /// The rig, as a `Rig`.
    #[getter]
    fn rig(&self) -> PyRig {
        PyRig::from(self.inner.rig)
    }
    /// The sensor noise, as a `Noise`.
    #[getter]
    fn noise(&self) -> PyNoise {
        PyNoise::from(self.inner.noise)
    }
    /// The randomisation ranges, as a `Randomization`, or None.
    #[getter]
    fn randomize(&self) -> Option<PyRandomization> {
        self.inner.randomize.map(PyRandomization::from)
    }
    /// Control steps per episode: `round(episode_seconds / control_dt)`.
    #[getter]
    fn episode_steps(&self) -> usize {
        self.inner.episode_steps()
    }
    #[getter]
    fn observation_size(&self) -> usize {
        self.inner.observation_size()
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
        let fields = pythonize(py, &self.inner)?.cast_into::<PyDict>()?;
        let parts: PyResult<Vec<String>> = fields
            .iter()
            .map(|(key, value)| Ok(format!("{key}={}", value.repr()?)))
            .collect();
        Ok(format!("EnvConfig({})", parts?.join(", ")))
    }
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyEnvConfig>()
            .map(|o| o.get().inner == self.inner)
            .unwrap_or(false)
    }
    fn __getnewargs_ex__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyTuple>, Bound<'py, PyAny>)> {
        Ok((PyTuple::empty(py), pythonize(py, &self.inner)?))
    }
    fn __copy__(slf: Py<Self>) -> Py<Self> {
        slf
    }
    fn __deepcopy__(slf: Py<Self>, _memo: &Bound<'_, PyAny>) -> Py<Self> {
        slf
    }
}
