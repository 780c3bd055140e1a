//! The one converter between Python values and the core's serde structs (`EnvConfig`, the
//! parameter classes), both ways through the `pythonize` crate: Rust to Python with
//! `pythonize`, Python to Rust with its `Depythonizer` (under `serde_path_to_error`, so that
//! an error names the field's path). What pythonize does not do is here and small: the kind
//! of each value is checked against the field's default first (serde would take `True` as
//! 1.0, and its messages name Rust types, not Python ones), and numpy values become plain
//! Python ones, sizes checked before anything is copied.

use super::convert::{describe, shown};
use super::{kind_error, ParameterError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use pythonize::{pythonize_custom, Depythonizer, PythonizeTypes, PythonizeUnnamedMappingAdapter};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// pythonize's Python types for a frozen parameter object's fields: every sequence a tuple
/// (a range is a `(low, high)` pair, and a frozen object's fields do not change).
pub(crate) struct Frozen;

impl PythonizeTypes for Frozen {
    type Map = PyDict;
    type NamedMap = PythonizeUnnamedMappingAdapter<PyDict>;
    type List = PyTuple;
}

/// The fields of `value` (a core struct) as a dict of plain Python values, sequences as
/// tuples: ints for counts, floats, strings, nested dicts.
pub(crate) fn to_dict<'py, T: Serialize>(
    py: Python<'py>,
    value: &T,
) -> PyResult<Bound<'py, PyDict>> {
    Ok(pythonize_custom::<Frozen, _>(py, value)?.cast_into::<PyDict>()?)
}

/// `Name(field=repr(value), ...)` over `fields`, in order.
pub(crate) fn repr_of(name: &str, fields: &Bound<'_, PyDict>) -> PyResult<String> {
    let parts: PyResult<Vec<String>> = fields
        .iter()
        .map(|(key, value)| Ok(format!("{key}={}", value.repr()?)))
        .collect();
    Ok(format!("{name}({})", parts?.join(", ")))
}

/// A `T` from `fields` (a dict of field names to Python values that have passed
/// `check_kind`): the Depythonizer's error names the field's path below `owner` and becomes
/// the exception `error` makes of the path and the message.
pub(crate) fn from_python<T: DeserializeOwned>(
    owner: &str,
    fields: &Bound<'_, PyAny>,
    error: impl FnOnce(&str, String) -> PyErr,
) -> PyResult<T> {
    let mut deserializer = Depythonizer::from_object(fields);
    serde_path_to_error::deserialize(&mut deserializer).map_err(|failure| {
        let path = failure.path().to_string();
        let message = format!("{owner}.{path}: {}", failure.inner());
        error(
            &path,
            crate::error::cut(&message, crate::error::MAX_MESSAGE_CHARS),
        )
    })
}

/// `ParameterError: Owner has no field "key"; its fields are [...]`.
pub(crate) fn unknown_field(owner: &str, key: &str, defaults: &Bound<'_, PyDict>) -> PyErr {
    let names: Vec<String> = defaults.keys().iter().map(|k| k.to_string()).collect();
    ParameterError::new_err(format!(
        "{owner} has no field {key:?}; its fields are {names:?}"
    ))
}

/// Turns a binding object given for a field (a `Rig`) into the dict of its fields; None for
/// any other value.
pub(crate) type ObjectFields<'py> =
    dyn Fn(&Bound<'py, PyAny>) -> PyResult<Option<Bound<'py, PyAny>>>;

/// A Python value as serde should see it: numpy arrays and scalars become plain lists and
/// numbers, dicts are converted entry by entry, and `object` turns a binding object (a `Rig`
/// given for a field) into the dict of its fields, or says None for any other value. Sizes
/// are checked before anything is copied (`checked_size`).
pub(crate) fn plain<'py>(
    path: &str,
    value: &Bound<'py, PyAny>,
    object: &ObjectFields<'py>,
) -> PyResult<Bound<'py, PyAny>> {
    if let Some(fields) = object(value)? {
        return Ok(fields);
    }
    if let Ok(dict) = value.cast::<PyDict>() {
        checked_size(path, value, dict.len())?;
        let converted = PyDict::new(value.py());
        for (key, item) in dict.iter() {
            converted.set_item(&key, plain(&format!("{path}.{key}"), &item, object)?)?;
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
        "{path} = {} is invalid: must have at most {MAX_SETTING_ENTRIES} entries, not {size}",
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

/// Checks that `value` (at `path`, which starts with the owner's name) has the kind of
/// `default` (the field's default, as pythonize gives it): a bool or a string is not a
/// number, a number is not a string; dicts and lists are checked entry by entry, and where no
/// default shows the kind (a target's parameters, angles) no entry at any depth may be a
/// bool. A real number that is no Python float (an int, a `Fraction`) is given as the float
/// it stands for.
pub(crate) fn check_kind<'py>(
    path: &str,
    value: &Bound<'py, PyAny>,
    default: &Bound<'_, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let invalid = |kind: &str| {
        kind_error(format!(
            "{path} = {} is invalid: must be {kind}",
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
        // Every integer setting is a count: a negative or huge one is a wrong value, not a
        // wrong kind.
        if value.extract::<u64>().is_err() {
            return Err(ParameterError::new_err(format!(
                "{path} = {} is invalid: must be a non-negative integer below 2**64",
                shown(value)
            )));
        }
    } else if default.is_instance_of::<PyFloat>() {
        return real_number(path, value);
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
        if !defaults.is_empty() && items.len() != defaults.len() {
            return Err(ParameterError::new_err(format!(
                "{path} = {} is invalid: must be a (low, high) pair of real numbers",
                shown(value)
            )));
        }
        let numbers: PyResult<Vec<_>> = items
            .iter()
            .enumerate()
            .map(|(index, item)| real_number(&format!("{path}[{index}]"), item))
            .collect();
        return Ok(PyList::new(value.py(), numbers?)?.into_any());
    } else if let (Ok(defaults), Ok(values)) = (default.cast::<PyDict>(), value.cast::<PyDict>()) {
        let checked = PyDict::new(value.py());
        for (key, item) in values.iter() {
            let item_path = format!("{path}.{key}");
            let item = match defaults.get_item(&key)? {
                Some(default_item) => check_kind(&item_path, &item, &default_item)?,
                None => check_no_bools(&item_path, &item).map(|()| item)?,
            };
            checked.set_item(key, item)?;
        }
        return Ok(checked.into_any());
    } else {
        check_no_bools(path, value)?;
    }
    Ok(value.clone())
}

/// A real number (a float, an int, anything with `__float__` but a bool or a string) as a
/// Python float, else a KindError naming `path`.
fn real_number<'py>(path: &str, value: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    if value.is_instance_of::<PyFloat>() && !value.is_instance_of::<PyBool>() {
        return Ok(value.clone());
    }
    let invalid = || {
        kind_error(format!(
            "{path} = {} is invalid: must be a real number",
            shown(value)
        ))
    };
    let number_like = value.is_instance_of::<PyInt>() || value.hasattr("__float__")?;
    if value.is_instance_of::<PyBool>() || value.is_instance_of::<PyString>() || !number_like {
        return Err(invalid());
    }
    // An int beyond a float's range (10**400) is a wrong value.
    let number: f64 = value.extract().map_err(|_| {
        ParameterError::new_err(format!(
            "{path} = {} is invalid: must be a real number of at most 1.8e308",
            shown(value)
        ))
    })?;
    Ok(PyFloat::new(value.py(), number).into_any())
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

/// A KindError for the first bool in `value` (at any depth): no setting without a default to
/// show its kind takes a flag (a target's parameters and angles are numbers).
pub(crate) fn check_no_bools(path: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
    if value.is_instance_of::<PyBool>() {
        return Err(kind_error(format!(
            "{path} = {} is invalid: must be a real number",
            shown(value)
        )));
    }
    if let Ok(dict) = value.cast::<PyDict>() {
        for (key, item) in dict.iter() {
            check_no_bools(&format!("{path}.{key}"), &item)?;
        }
    } else if let Some(items) = sequence(value) {
        for (index, item) in items.iter().enumerate() {
            check_no_bools(&format!("{path}[{index}]"), item)?;
        }
    }
    Ok(())
}

/// A `T` (a parameter class's core struct) built from keyword arguments: each must name a
/// field (the defaults show the names) and have its kind; the fields left out keep their
/// defaults (the structs are `#[serde(default)]`). The struct's own checks come after.
pub(crate) fn build<T: Serialize + DeserializeOwned + Default>(
    py: Python<'_>,
    owner: &str,
    fields: Option<&Bound<'_, PyDict>>,
) -> PyResult<T> {
    let defaults = to_dict(py, &T::default())?;
    let checked = PyDict::new(py);
    for (key, value) in fields.into_iter().flat_map(|fields| fields.iter()) {
        let key: String = key.extract()?;
        let default = defaults
            .get_item(&key)?
            .ok_or_else(|| unknown_field(owner, &key, &defaults))?;
        let path = format!("{owner}.{key}");
        let value = plain(&path, &value, &|_| Ok(None))?;
        checked.set_item(&key, check_kind(&path, &value, &default)?)?;
    }
    from_python(owner, checked.as_any(), |_, message| {
        ParameterError::new_err(message)
    })
}
