//! `EnvConfig` for Python, and the one place where an environment's keyword arguments become
//! the core's settings: `config_from_settings`. Fields go through serde straight from the
//! Python objects (pythonize), so every setting is named once, in `task::config::EnvConfig`.

use super::convert::{describe, shown, to_dict};
use super::parameters::{PyMuscle, PyNoise, PyRandomization, PyRig};
use super::{kind_error, IntoPy, ParameterError, TargetError};
use crate::task::config::{EnvConfig, FIELD_DOCS};
use crate::task::randomize::Randomization;
use crate::task::reward::RewardWeights;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple, PyType};
use pythonize::{pythonize, Depythonizer};

/// Keyword accepted for compatibility: the named target's parameters, merged into `target`.
const TARGET_KWARGS: &str = "target_kwargs";

/// A Python value as serde should see it: parameter objects become their field dicts, numpy
/// arrays and scalars plain lists and numbers, dicts are converted entry by entry. Sizes are
/// checked before anything is copied (`checked_size`).
fn plain<'py>(path: &str, value: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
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
        checked_size(path, value, dict.len())?;
        let converted = PyDict::new(py);
        for (key, item) in dict.iter() {
            converted.set_item(&key, plain(&format!("{path}.{key}"), &item)?)?;
        }
        return Ok(converted.into_any());
    }
    if let Ok(list) = value.cast::<PyList>() {
        checked_size(path, value, list.len())?;
    }
    if let Ok(tuple) = value.cast::<PyTuple>() {
        checked_size(path, value, tuple.len())?;
    }
    // numpy arrays and numpy scalars (an int64 is no Python int).
    if !value.is_instance_of::<PyString>() && value.hasattr("tolist")? {
        if let Ok(size) = value
            .getattr("size")
            .and_then(|size| size.extract::<usize>())
        {
            checked_size(path, value, size)?;
        }
        return narrow_floats_as_written(value)?.call_method0("tolist");
    }
    Ok(value.clone())
}

/// The most entries a setting's list or array may hold: the most target angles any
/// environment takes (a batch's, over all its lanes). Checked before a copy, so that an
/// oversized array is an error, not an aborted allocation.
const MAX_SETTING_ENTRIES: usize = crate::task::batch::MAX_BATCH_TARGETS;

fn checked_size(path: &str, value: &Bound<'_, PyAny>, size: usize) -> PyResult<()> {
    if size <= MAX_SETTING_ENTRIES {
        return Ok(());
    }
    Err(ParameterError::new_err(format!(
        "EnvConfig.{path} = {} is invalid: must have at most {MAX_SETTING_ENTRIES} entries, \
         not {size}",
        describe(value)
    )))
}

/// A numpy float narrower than float64 (float32, float16) as the decimal it prints as:
/// `np.float32(0.01)` stands for 0.01, not for its binary value 0.009999999776..., which
/// would no longer be a multiple of the sub-step; a wider one (long double) as the nearest
/// float64. Other values are returned unchanged.
fn narrow_floats_as_written<'py>(value: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let Ok(dtype) = value.getattr("dtype") else {
        return Ok(value.clone());
    };
    let kind: String = dtype
        .getattr("kind")
        .and_then(|kind| kind.extract())
        .unwrap_or_default();
    let width: usize = dtype
        .getattr("itemsize")
        .and_then(|width| width.extract())
        .unwrap_or(8);
    if kind != "f" || width == 8 {
        return Ok(value.clone());
    }
    if width > 8 {
        // A long double: the nearest float64 (its `tolist` would keep the long double).
        return value.call_method1("astype", ("float64",));
    }
    // numpy prints a float as the shortest decimal that reads back as the same value.
    value
        .call_method1("astype", ("U32",))?
        .call_method1("astype", ("float64",))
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

/// Checks that `value` has the kind of `default` (the field's default, as pythonize gives it):
/// a bool or a string is not a number, a number is not a string; dicts and lists are checked
/// entry by entry, and where no default shows the kind (a target's parameters, angles) no
/// entry at any depth may be a bool. Serde would take `True` as 1.0, and its messages name
/// Rust types, not Python ones.
fn check_kind(path: &str, value: &Bound<'_, PyAny>, default: &Bound<'_, PyAny>) -> PyResult<()> {
    let invalid = |kind: &str| {
        kind_error(format!(
            "EnvConfig.{path} = {} is invalid: must be {kind}",
            shown(value)
        ))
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
                shown(value)
            )));
        }
    } else if default.is_instance_of::<PyFloat>() {
        if !is_number(value) {
            return Err(invalid("a real number"));
        }
    } else if default.is_instance_of::<PyString>() {
        if !value.is_instance_of::<PyString>() {
            return Err(invalid("a string"));
        }
    } else if let Some(defaults) = sequence(default) {
        // Every list setting is a list of numbers (`average_seconds`, a range's (low, high)).
        let Some(items) = sequence(value) else {
            return Err(invalid(if defaults.is_empty() {
                "a list of real numbers"
            } else {
                "a (low, high) pair of real numbers"
            }));
        };
        for (index, item) in items.iter().enumerate() {
            if !is_number(item) {
                return Err(kind_error(format!(
                    "EnvConfig.{path}[{index}] = {} is invalid: must be a real number",
                    shown(item)
                )));
            }
        }
    } else if let (Ok(defaults), Ok(values)) = (default.cast::<PyDict>(), value.cast::<PyDict>()) {
        for (key, item) in values.iter() {
            match defaults.get_item(&key)? {
                Some(default_item) => check_kind(&format!("{path}.{key}"), &item, &default_item)?,
                None => check_no_bools(&format!("{path}.{key}"), &item)?,
            }
        }
    } else {
        check_no_bools(path, value)?;
    }
    Ok(())
}

/// The items of a list or a tuple; None for anything else.
fn sequence<'py>(object: &Bound<'py, PyAny>) -> Option<Vec<Bound<'py, PyAny>>> {
    if let Ok(list) = object.cast::<PyList>() {
        return Some(list.iter().collect());
    }
    object
        .cast::<PyTuple>()
        .ok()
        .map(|tuple| tuple.iter().collect())
}

fn is_number(object: &Bound<'_, PyAny>) -> bool {
    (object.is_instance_of::<PyFloat>() || object.is_instance_of::<PyInt>())
        && !object.is_instance_of::<PyBool>()
}

/// A KindError for the first bool in `value` (at any depth): no setting without a default to
/// show its kind takes a flag (a target's parameters and angles are numbers).
fn check_no_bools(path: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
    if value.is_instance_of::<PyBool>() {
        return Err(kind_error(format!(
            "EnvConfig.{path} = {} is invalid: must be a real number",
            shown(value)
        )));
    }
    if let Ok(dict) = value.cast::<PyDict>() {
        for (key, item) in dict.iter() {
            check_no_bools(&format!("{path}.{key}"), &item)?;
        }
    } else if let Ok(list) = value.cast::<PyList>() {
        for (index, item) in list.iter().enumerate() {
            check_no_bools(&format!("{path}[{index}]"), &item)?;
        }
    } else if let Ok(tuple) = value.cast::<PyTuple>() {
        for (index, item) in tuple.iter().enumerate() {
            check_no_bools(&format!("{path}[{index}]"), &item)?;
        }
    }
    Ok(())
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
            let value = plain(&key, &value)?;
            let flag = FLAG_SETTINGS.contains(&key.as_str()) && value.is_instance_of::<PyBool>();
            if let (false, Some(default)) = (flag, kind_template(py, &key, &defaults)?) {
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
                let kwargs = plain(TARGET_KWARGS, &kwargs)?;
                check_no_bools(TARGET_KWARGS, &kwargs)?;
                merged.set_item("target", merge_target_kwargs(target, &kwargs)?)?;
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
}
frozen_value_methods!(PyEnvConfig, pythonize);
