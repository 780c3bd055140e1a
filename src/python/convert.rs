//! Conversion between Python values and the core's serde types: parameter objects are
//! built from keyword arguments over the Rust defaults, so every field is named once (in the
//! Rust struct) and errors name the field.

use super::{kind_error, ParameterError};
use crate::physics::muscle::Muscle;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyString, PyTuple};
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;

pub(crate) fn value_to_python<'py>(py: Python<'py>, value: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match value {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => PyBool::new(py, *b).to_owned().into_any(),
        // An integer field (a count) stays an int; every other number is a float.
        Value::Number(n) => match n.as_u64() {
            Some(count) => count.into_pyobject(py)?.into_any(),
            None => PyFloat::new(py, n.as_f64().unwrap_or(f64::NAN)).into_any(),
        },
        Value::String(s) => PyString::new(py, s).into_any(),
        Value::Array(items) => {
            let converted: PyResult<Vec<_>> =
                items.iter().map(|v| value_to_python(py, v)).collect();
            PyTuple::new(py, converted?)?.into_any()
        }
        Value::Object(map) => {
            let dict = PyDict::new(py);
            for (key, item) in map {
                dict.set_item(key, value_to_python(py, item)?)?;
            }
            dict.into_any()
        }
    })
}

/// A name (a valve model, a mode): a str, else a ParameterError naming the field.
pub(crate) fn text_argument(field: &str, object: &Bound<'_, PyAny>) -> PyResult<String> {
    match object.cast::<PyString>() {
        Ok(text) => Ok(text.to_str()?.to_owned()),
        Err(_) => Err(kind_error(format!(
            "{field} = {} is invalid: must be a str",
            describe(object)
        ))),
    }
}

/// An optional real argument: `default` when left out (None counts as a value, and is refused).
pub(crate) fn float_or(
    field: &str,
    object: Option<&Bound<'_, PyAny>>,
    default: f64,
) -> PyResult<f64> {
    object.map_or(Ok(default), |object| float_field(field, object))
}

/// An optional name argument: `default` when left out.
pub(crate) fn text_or(
    field: &str,
    object: Option<&Bound<'_, PyAny>>,
    default: &str,
) -> PyResult<String> {
    object.map_or(Ok(default.to_owned()), |object| {
        text_argument(field, object)
    })
}

/// An instance of the Python type `T` (`what` names it), else a ParameterError.
pub(crate) fn class_argument<'py, T: pyo3::type_object::PyTypeCheck>(
    field: &str,
    what: &str,
    object: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, T>> {
    object.cast::<T>().cloned().map_err(|_| {
        kind_error(format!(
            "{field} = {} is invalid: must be a {what}",
            describe(object)
        ))
    })
}

/// A dict, else a ParameterError naming the field.
pub(crate) fn dict_argument<'py>(
    field: &str,
    object: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    class_argument::<PyDict>(field, "dict of field names to values", object)
}

/// A 1-D numpy array of `T` (float64 or bool), else a ParameterError naming the field.
pub(crate) fn array_argument<'py, T: numpy::Element>(
    field: &str,
    what: &str,
    object: &Bound<'py, PyAny>,
) -> PyResult<numpy::PyReadonlyArray1<'py, T>> {
    object
        .extract::<numpy::PyReadonlyArray1<'py, T>>()
        .map_err(|_| {
            kind_error(format!(
                "{field} = {} is invalid: must be a 1-D numpy array of {what}",
                describe(object)
            ))
        })
}

pub(crate) fn float_field(field: &str, object: &Bound<'_, PyAny>) -> PyResult<f64> {
    if object.is_instance_of::<PyBool>()
        || !(object.is_instance_of::<PyFloat>()
            || object.is_instance_of::<PyInt>()
            || object.hasattr("__float__")?)
    {
        return Err(kind_error(format!(
            "{field} = {} is invalid: must be a real number",
            shown(object)
        )));
    }
    object.extract::<f64>().map_err(|_| {
        kind_error(format!(
            "{field} = {} is invalid: must be a real number",
            describe(object)
        ))
    })
}

/// Converts a Python value to JSON shaped like `template` (the default of that field).
pub(crate) fn python_to_value(
    field: &str,
    object: &Bound<'_, PyAny>,
    template: &Value,
) -> PyResult<Value> {
    match template {
        // An integer field (a count): an int, not a float nor a bool; a negative or huge one
        // is a wrong value, named by the field's check.
        Value::Number(number) if number.is_u64() => {
            let count = count_argument(field, object)?;
            Ok(Value::Number(serde_json::Number::from(count as u64)))
        }
        Value::Number(_) => {
            let number = float_field(field, object)?;
            // JSON has no NaN or infinity: carry them as strings, rejected below by validation.
            Ok(serde_json::Number::from_f64(number)
                .map(Value::Number)
                .unwrap_or_else(|| Value::String(format!("{number}"))))
        }
        Value::String(_) => object.extract::<String>().map(Value::String).map_err(|_| {
            kind_error(format!(
                "{field} = {} is invalid: must be a string",
                shown(object)
            ))
        }),
        Value::Array(items) => {
            let sequence: Vec<Bound<'_, PyAny>> = object
                .try_iter()
                .and_then(|it| it.collect::<PyResult<Vec<_>>>())
                .map_err(|_| {
                    ParameterError::new_err(format!(
                        "{field} is invalid: must be a (low, high) pair"
                    ))
                })?;
            if sequence.len() != items.len() || object.is_instance_of::<PyString>() {
                return Err(ParameterError::new_err(format!(
                    "{field} = {} is invalid: must be a (low, high) pair",
                    object.repr()?
                )));
            }
            let converted: PyResult<Vec<Value>> = sequence
                .iter()
                .zip(items)
                .map(|(o, t)| python_to_value(field, o, t))
                .collect();
            Ok(Value::Array(converted?))
        }
        Value::Object(_) => {
            // A nested parameter object (Rig.muscle1) as a dict of its fields: the class
            // that owns the field turns a parameter object into one first
            // (`parameters::nested_as_dicts`), so that this module knows no binding class.
            let dict = object.cast::<PyDict>().map_err(|_| {
                ParameterError::new_err(format!(
                    "{field} is invalid: must be a Muscle or a dict of its fields"
                ))
            })?;
            merge_fields(field, template, Some(dict))
        }
        _ => Err(PyValueError::new_err(format!(
            "{field}: unsupported field type"
        ))),
    }
}

/// Overlays `fields` on `defaults` (a JSON object), checking names and types.
pub(crate) fn merge_fields(
    owner: &str,
    defaults: &Value,
    fields: Option<&Bound<'_, PyDict>>,
) -> PyResult<Value> {
    let mut map = defaults.as_object().cloned().unwrap_or_default();
    if let Some(fields) = fields {
        for (key, object) in fields.iter() {
            let key: String = key.extract()?;
            let template = map.get(&key).cloned().ok_or_else(|| {
                let names: Vec<&String> = defaults
                    .as_object()
                    .map(|m| m.keys().collect())
                    .unwrap_or_default();
                ParameterError::new_err(format!(
                    "{owner} has no field {key:?}; its fields are {names:?}"
                ))
            })?;
            let value = python_to_value(&format!("{owner}.{key}"), &object, &template)?;
            map.insert(key, value);
        }
    }
    Ok(Value::Object(map))
}

pub(crate) fn build<T: Serialize + DeserializeOwned + Default>(
    owner: &str,
    fields: Option<&Bound<'_, PyDict>>,
) -> PyResult<T> {
    let defaults =
        serde_json::to_value(T::default()).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let merged = merge_fields(owner, &defaults, fields)?;
    serde_json::from_value(merged.clone())
        .map_err(|error| ParameterError::new_err(culprit::<T>(owner, &defaults, &merged, &error)))
}

/// Names the field that made deserialisation fail: the non-finite numbers carried as
/// strings, or an unknown enum variant (force_model).
pub(crate) fn culprit<T: DeserializeOwned>(
    owner: &str,
    defaults: &Value,
    merged: &Value,
    error: &serde_json::Error,
) -> String {
    let Some(map) = merged.as_object() else {
        return format!("{owner}: {error}");
    };
    for (key, value) in map {
        let mut single = defaults.clone();
        single[key.as_str()] = value.clone();
        if serde_json::from_value::<T>(single).is_ok() {
            continue;
        }
        return match value {
            Value::String(text) if text.parse::<f64>().is_ok() => {
                format!("{owner}.{key} = {text} is invalid: must be finite")
            }
            Value::Object(_) => culprit::<Muscle>(
                &format!("{owner}.{key}"),
                &defaults[key.as_str()],
                value,
                error,
            ),
            Value::Array(items) => format!(
                "{owner}.{key} = ({}) is invalid: bounds must be finite",
                items
                    .iter()
                    .map(|i| i.to_string().replace('"', ""))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            other => format!(
                "{owner}.{key} = {other} is invalid: {}",
                error.to_string().split(" at line").next().unwrap_or("")
            ),
        };
    }
    format!("{owner}: {error}")
}

pub(crate) fn to_dict<'py, T: Serialize>(
    py: Python<'py>,
    value: &T,
) -> PyResult<Bound<'py, PyDict>> {
    let json = serde_json::to_value(value).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(value_to_python(py, &json)?.cast_into::<PyDict>()?)
}

pub(crate) fn repr_of<T: Serialize>(name: &str, value: &T) -> String {
    let json = serde_json::to_value(value).unwrap_or(Value::Null);
    let fields: Vec<String> = json
        .as_object()
        .map(|m| {
            m.iter()
                .map(|(k, v)| match v {
                    Value::Object(_) => format!("{k}=Muscle({})", repr_of_object(v)),
                    Value::Array(items) => format!(
                        "{k}=({})",
                        items
                            .iter()
                            .map(|i| i.to_string())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                    _ => format!("{k}={v}"),
                })
                .collect()
        })
        .unwrap_or_default();
    format!("{name}({})", fields.join(", "))
}

pub(crate) fn repr_of_object(value: &Value) -> String {
    value
        .as_object()
        .map(|m| {
            m.iter()
                .map(|(k, v)| format!("{k}={v}"))
                .collect::<Vec<_>>()
                .join(", ")
        })
        .unwrap_or_default()
}

/// `repr(object)`, cut to `crate::error::MAX_VALUE_CHARS` characters: an error message shows
/// a value, not a million-entry list.
pub(crate) fn shown(object: &Bound<'_, PyAny>) -> String {
    let text = object
        .repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "an unprintable object".into());
    crate::error::cut(&text, crate::error::MAX_VALUE_CHARS)
}

pub(crate) fn describe(object: &Bound<'_, PyAny>) -> String {
    if let Ok(shape) = object.getattr("shape") {
        let dtype = object
            .getattr("dtype")
            .map(|d| d.to_string())
            .unwrap_or_default();
        return format!(
            "an array of shape {} and dtype {dtype}",
            shape.repr().map(|r| r.to_string()).unwrap_or_default()
        );
    }
    shown(object)
}

pub(crate) fn seed_argument(seed: Option<&Bound<'_, PyAny>>) -> PyResult<Option<u64>> {
    match seed {
        None => Ok(None),
        Some(object) if object.is_none() => Ok(None),
        Some(object) => {
            if object.is_instance_of::<PyBool>() {
                return Err(kind_error(
                    "seed = True/False is invalid: must be None or an integer in [0, 2**64)".into(),
                ));
            }
            object.extract::<u64>().map(Some).map_err(|_| {
                ParameterError::new_err(format!(
                    "seed = {} is invalid: must be None or an integer in [0, 2**64)",
                    object.repr().map(|r| r.to_string()).unwrap_or_default()
                ))
            })
        }
    }
}

/// A count (lanes, steps): a Python or numpy integer >= 0, not a bool; checked before any
/// narrowing so that 2**70 is an error, not a wrap.
pub(crate) fn count_argument(field: &str, object: &Bound<'_, PyAny>) -> PyResult<usize> {
    let message = || {
        format!(
            "{field} = {} is invalid: must be a non-negative integer",
            object.repr().map(|r| r.to_string()).unwrap_or_default()
        )
    };
    if object.is_instance_of::<PyBool>() {
        return Err(kind_error(message()));
    }
    // Not an integer at all is a wrong kind; a negative or huge integer a wrong value.
    let integer = object
        .call_method0("__index__")
        .map_err(|_| kind_error(message()))?;
    integer
        .extract::<usize>()
        .map_err(|_| ParameterError::new_err(message()))
}
